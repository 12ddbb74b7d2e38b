"""Kinematic mode against physics mode: posture tracking, touch, and recalled skills."""

import numpy as np
import pytest

from mjgoals.body.model import JOINT_RANGES
from mjgoals.config import load_config
from mjgoals.run.evaluate import evaluate
from mjgoals.run.runner import run
from mjgoals.task import load

LO, HI = JOINT_RANGES[:, 0], JOINT_RANGES[:, 1]


def _smooth_targets(n, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None]
    u = 0.5 + sum(
        0.2 * np.sin(2 * np.pi * t / rng.uniform(50, 100, 6) + rng.uniform(0, 2 * np.pi, 6))
        for _ in range(2)
    )
    return LO + (HI - LO) * np.clip(u, 0.05, 0.95)


def test_physics_without_contacts_tracks_the_kinematic_posture_while_moving():
    targets = _smooth_targets(3000)
    kin, phy = load("kinematic"), load("physics", contacts="none")
    kin.reset()
    phy.reset()
    err = []
    for k, target in enumerate(targets):
        kin.task.fast_step(kin.physics, target)
        phy.task.fast_step(phy.physics, target)
        if k >= 50:  # after the start-up transient from the rest posture
            err.append(phy.physics.data.qpos[:6] - kin.physics.data.qpos[:6])
    err = np.abs(np.array(err))
    assert np.median(err) < 0.05, np.median(err)
    assert np.percentile(err, 95) < 0.2


def test_touch_agrees_at_settled_contact_free_postures():
    kin, phy = load("kinematic"), load("physics", contacts="none")
    rng = np.random.default_rng(4)
    touched = 0
    for _ in range(40):
        target = rng.uniform(LO + 0.05, HI - 0.05)
        kin.reset()
        phy.reset()
        tk = kin.task.fast_step(kin.physics, target).copy()
        for _ in range(150):  # settle
            tp = phy.task.fast_step(phy.physics, target)
        assert np.abs(phy.physics.data.qpos[:6] - target).max() < 0.02
        assert np.allclose(tp, tk, atol=0.05), (tp - tk).max()
        touched += tk.max() > 0.1
    assert touched >= 3  # the comparison covered touching postures too


@pytest.mark.slow
def test_skills_learnt_in_kinematic_mode_are_recalled_in_physics(tmp_path):
    out = tmp_path / "kin"
    s = run(
        load_config(sets=["body.mode=kinematic", "run.timesteps=120000", "run.seed=0"]),
        out,
        progress=False,
    )
    competent = np.array(s["competence"]) >= 0.9
    assert competent.sum() >= 15
    kin = evaluate(out, repeats=2, start_noise=0.0)
    phy = evaluate(out, repeats=2, start_noise=0.0, mode="physics")
    rate_kin = np.array([r[5] for r in kin["rows"]])[competent].mean()
    rate_phy = np.array([r[5] for r in phy["rows"]])[competent].mean()
    print(f"recall success of competent goals: kinematic {rate_kin:.2f}, physics {rate_phy:.2f}")
    assert rate_kin >= 0.8
    assert rate_phy >= 0.5  # measured and reported; physics smooths the learnt trajectories
    assert (out / "evaluation-physics.csv").is_file()
