"""The dm_control task: specs, modes, determinism, physics vs kinematic, dm_env conformance."""

import numpy as np
import pytest
from absl.testing import absltest
from dm_env import test_utils

import mjgoals.body  # noqa: F401
from mjgoals.body import model as bm
from mjgoals.body.touch import GaussianTouch
from mjgoals.task import load

# A reachable posture free of self-contact: both arms raised and bent inward a little.
POSTURE = np.array([0.9, 0.6, 0.5, 0.8, 0.7, 0.4])
SETTLE_TOL = 1e-3  # link units: physics settles onto the kinematic sensor positions


def test_specs_and_observations():
    env = load("kinematic")
    spec = env.action_spec()
    assert spec.shape == (6,)
    np.testing.assert_array_equal(spec.minimum, bm.JOINT_RANGES[:, 0])
    np.testing.assert_array_equal(spec.maximum, bm.JOINT_RANGES[:, 1])
    ts = env.reset()
    shapes = {k: v.shape for k, v in ts.observation.items()}
    assert shapes == {
        "joint_angles": (6,),
        "touch": (30,),
        "hand_positions": (2, 2),
        "sensor_positions": (30, 2),
    }
    assert all(v.dtype == np.float64 for v in ts.observation.values())
    np.testing.assert_array_equal(ts.observation["joint_angles"], np.zeros(6))
    np.testing.assert_allclose(ts.observation["hand_positions"], [[-4, 0], [4, 0]], atol=1e-12)


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_fast_step_equals_env_step(mode):
    a, b = load(mode), load(mode)
    a.reset()
    b.reset()
    rng = np.random.default_rng(3)
    for _ in range(30):
        act = rng.uniform(bm.JOINT_RANGES[:, 0], bm.JOINT_RANGES[:, 1])
        obs = a.step(act).observation
        touch = b.task.fast_step(b.physics, act)
        np.testing.assert_array_equal(obs["touch"], touch)
        np.testing.assert_array_equal(obs["joint_angles"], b.physics.data.qpos[:6])
        sens, hands = b.physics.fast_positions()
        np.testing.assert_array_equal(obs["sensor_positions"], sens)
        np.testing.assert_array_equal(obs["hand_positions"], hands)


def test_kinematic_step_is_closed_form():
    env = load("kinematic")
    env.reset()
    obs = env.step(POSTURE).observation
    fk = bm.forward_kinematics(POSTURE)
    np.testing.assert_allclose(obs["hand_positions"], fk[[0, 7]], atol=1e-9)


def test_physics_settles_to_kinematic_posture():
    kin, phy = load("kinematic"), load("physics")
    kin.reset()
    phy.reset()
    ref = kin.step(POSTURE).observation["sensor_positions"]
    for _ in range(40):
        obs = phy.step(POSTURE).observation
    np.testing.assert_allclose(obs["sensor_positions"], ref, atol=SETTLE_TOL)
    np.testing.assert_allclose(obs["joint_angles"], POSTURE, atol=SETTLE_TOL)


def test_reset_returns_near_rest_within_10_steps():
    env = load("physics")
    env.reset()
    for _ in range(50):
        env.task.fast_step(env.physics, POSTURE)
    for _ in range(10):
        env.task.fast_step(env.physics, np.zeros(6))
    assert np.abs(env.physics.data.qpos[:6]).max() < 0.05


def test_hands_stop_at_the_body_surface():
    # The right hand sweeping down onto the torso stops on it with contacts, passes without.
    target = np.array([0, 0, 0, 1.0, np.pi - 1.0, np.pi / 2])  # hand aimed at (0.54, -0.16)
    low = {}
    for contacts in ("hands", "none"):
        env = load("physics", contacts=contacts)
        env.reset()
        start = target.copy()
        start[5] = 0.3  # hand above the torso first, then lower it smoothly onto it
        env.physics.set_posture(start)  # (a jump from rest could tunnel through the torso)
        ys = []
        for k in range(110):
            a = start + (target - start) * np.clip((k - 30) / 60, 0, 1)
            env.task.fast_step(env.physics, a)
            if k >= 30:
                ys.append(env.physics.hand_positions()[1, 1])
        low[contacts] = min(ys)
    assert bm.forward_kinematics(target)[7, 1] < -0.15
    assert low["none"] < -0.15
    assert low["hands"] > 0.04  # hand radius 0.045 + torso radius 0.04, minus penetration


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_determinism(mode):
    rng = np.random.default_rng(5)
    acts = rng.uniform(bm.JOINT_RANGES[:, 0], bm.JOINT_RANGES[:, 1], size=(40, 6))
    runs = []
    for _ in range(2):
        env = load(mode, seed=7)
        env.reset()
        runs.append([env.step(a).observation for a in acts])
    for o1, o2 in zip(*runs, strict=True):
        for k in o1:
            np.testing.assert_array_equal(o1[k], o2[k])


def test_touch_model_is_swappable():
    class Constant:
        n_sensors = 30

        def observe(self, physics, out):
            out[:] = 0.5
            return out

    env = load("kinematic", touch_model=Constant())
    np.testing.assert_array_equal(env.reset().observation["touch"], 0.5)
    chest = np.array([1.97305403, 1.2997157, 2.08783445, 0.0, 0.0, 0.0])  # left hand on chest
    spread = {}
    for sigma in (0.06, 0.2):
        env = load("kinematic", touch_model=GaussianTouch(sigma=sigma))
        env.reset()
        spread[sigma] = int((env.step(chest).observation["touch"] > 0.05).sum())
    assert spread[0.2] > spread[0.06] > 0  # the task uses the model it was given
    with pytest.raises(ValueError, match="n_sensors == 30"):
        load("kinematic", touch_model=GaussianTouch(n_sensors=20))
    with pytest.raises(ValueError, match="observe"):
        load("kinematic", touch_model=object())


def test_step_limit():
    env = load("kinematic", step_limit=5)
    env.reset()
    for _ in range(4):
        assert not env.step(np.zeros(6)).last()
    assert env.step(np.zeros(6)).last()


class KinematicConformance(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return load("kinematic", step_limit=20)


class PhysicsConformance(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return load("physics", step_limit=20)
