"""The second touch model: touch where MuJoCo's contacts say a hand meets the body."""

import numpy as np
import pytest

import mjgoals
from mjgoals.body.contact_touch import ContactTouch, contact_touch_kernel
from mjgoals.body.model import forward_kinematics, sensor_positions_fk
from mjgoals.body.touch import GaussianTouch
from mjgoals.config import load_config
from mjgoals.run.runner import run

# left hand pressed on the chest near x = -0.2 (found by search over forward kinematics)
CHEST = np.array([1.97305403, 1.2997157, 2.08783445, 0.0, 0.0, 0.0])


def test_posture_puts_the_left_hand_on_the_chest():
    hand = forward_kinematics(CHEST)[0]
    assert abs(hand[0] + 0.22) < 0.01 and abs(hand[1]) < 0.01


@pytest.mark.parametrize("mode", ["physics", "kinematic"])
def test_hand_on_chest_through_the_unchanged_task(mode):
    env = mjgoals.load(mode, touch_model=ContactTouch())
    env.reset()
    for _ in range(30):
        ts = env.step(CHEST)
    touch = ts.observation["touch"]
    assert 13 <= int(np.argmax(touch)) <= 15  # chest sensors around x = -0.2
    assert touch[:7].sum() == 0  # the left hand never feels its own nearest sensors
    assert touch[19:].sum() < 1e-3
    ts = env.step(np.zeros(6))
    for _ in range(15):
        ts = env.step(np.zeros(6))
    assert ts.observation["touch"].sum() == 0  # at rest nothing touches


def test_kernel_gaussian_in_arc_length_and_hands_add_up():
    sensors = sensor_positions_fk(np.zeros(6))  # straight body along x, 8 link units
    point = sensors[15]
    out = np.zeros(30)
    contact_touch_kernel(sensors, point[None], np.array([0]), 7, 0.36, out)
    assert out.argmax() == 15 and np.isclose(out[15], 1.0)
    spacing = 8 / 29
    assert np.isclose(out[16], np.exp(-(spacing**2) / (2 * 0.36**2)))
    assert out[:7].sum() == 0
    both = np.zeros(30)
    contact_touch_kernel(sensors, np.array([point, point]), np.array([0, 1]), 7, 0.36, both)
    assert np.allclose(both, 2 * out)
    none = np.ones(30)
    contact_touch_kernel(sensors, np.zeros((0, 2)), np.zeros(0, np.int64), 7, 0.36, none)
    assert not none.any()


def test_a_run_uses_the_contact_model(tmp_path, monkeypatch):
    calls = {"contact": 0, "gaussian": 0}
    for cls, key in ((ContactTouch, "contact"), (GaussianTouch, "gaussian")):
        original = cls.observe

        def counted(self, physics, out, _original=original, _key=key):
            calls[_key] += 1
            return _original(self, physics, out)

        monkeypatch.setattr(cls, "observe", counted)
    cfg = load_config(sets=["touch.model=contact", "body.mode=physics", "run.timesteps=3000"])
    s = run(cfg, tmp_path / "r", progress=False)
    assert s["finished"] and s["timesteps"] == 3000
    assert calls["contact"] >= 2500 and calls["gaussian"] == 0  # (nearly) every step
