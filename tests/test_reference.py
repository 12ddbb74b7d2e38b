"""The compiled trial loop against the plain-numpy reference (mjgoals.agent.reference)."""

import numpy as np
import pytest

from mjgoals.agent.agent import TRIAL_END, Agent
from mjgoals.agent.reference import reference_state, reference_step
from mjgoals.config import load_config
from mjgoals.task import make_env

SCRATCH = {"image", "col_scratch", "drive", "remembered"}


def _collided(t):
    """A scripted self-collision flag, on about 10% of timesteps."""
    return (t * 2654435761) % 97 < 10


def lockstep(sets, preset=None, steps=4000, seed=0):
    """Drive the kernel agent on the kinematic body, feed the reference the same inputs;
    return the largest action difference and the final (kernel, reference) states."""
    cfg = load_config(sets=["body.mode=kinematic", *sets], preset=preset)
    env = make_env(cfg)
    agent = Agent.for_env(cfg, seed, env)
    p, s = reference_state(agent)
    physics, task = env.physics, env.task
    touch, posture = np.zeros(30), physics.data.qpos[:6]
    worst, codes = 0.0, []
    for t in range(steps):
        col = _collided(t)
        ref_posture = posture.copy()
        code = agent.step(touch, posture, col)
        ref = reference_step(p, s, touch.copy(), ref_posture, col)
        assert code == ref, f"step {t}: kernel {code}, reference {ref}"
        codes.append(code)
        if code == TRIAL_END:
            physics.set_posture(np.zeros(6))
        else:
            worst = max(worst, float(np.abs(agent.action - s["action"]).max()))
            touch = task.fast_step(physics, agent.action)
    return worst, agent, s, codes


def _assert_states_close(agent, s):
    k = agent.state_dict()
    for name, v in k.items():
        if name in SCRATCH:
            continue
        assert np.allclose(v, s[name], rtol=1e-7, atol=1e-9, equal_nan=True), name


SWITCHES = [
    [],
    ["goal_generator.input_change=first_difference"],
    ["goal_generator.learning_rule=paper"],
    ["goal_selector.discovered_only=false"],
    ["goal_selector.rule=uniform"],
    ["goal_selector.rule=uniform", "goal_selector.discovered_only=false"],
    ["motor_controller.readout_rectify=true"],
    ["motor_controller.noise=cosine"],
    ["motor_controller.mix_weight=competence"],
    ["motor_controller.command_scale=pi"],
    ["motor_controller.target_rate=competence"],
    ["motor_controller.readout_learn_start=0"],
    ["motor_controller.readout_stop_competence=0.3"],
    ["motor_controller.posture_memory=reached"],
    ["motor_controller.collision_restart=false"],
    ["predictor.tau_xi=1"],
]


@pytest.mark.parametrize("sets", SWITCHES, ids=lambda s: s[0] if s else "default")
def test_kernel_equals_reference(sets):
    worst, agent, s, codes = lockstep(sets)
    assert worst < 1e-9
    _assert_states_close(agent, s)
    # the run did learn something, so the comparison covered the learning paths
    assert codes.count(TRIAL_END) > 20 and agent.has_target.any() and agent.discovered.any()
    if "motor_controller.collision_restart=false" not in sets:
        assert agent.restarts > 0


@pytest.mark.slow
def test_kernel_equals_reference_paper_preset():
    worst, agent, s, codes = lockstep([], preset="paper", steps=3000)
    assert worst < 1e-9
    _assert_states_close(agent, s)
    assert agent.has_target.any()


def _anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    kept = "".join(c for c in heading.strip().lower() if c.isalnum() or c in " -_")
    return kept.replace(" ", "-")


def test_the_reference_cites_sections_of_docs_model():
    """Every ``docs/model.md#anchor`` the package cites is a heading of docs/model.md, and
    every part of the reference cites one."""
    import inspect
    import re
    from pathlib import Path

    from mjgoals.agent import reference

    root = Path(__file__).resolve().parents[1]
    doc = (root / "docs" / "model.md").read_text()
    anchors = {_anchor(h) for h in re.findall(r"^#+ (.+)$", doc, flags=re.M)}
    cited = set()
    for path in (root / "mjgoals").rglob("*.py"):
        cited |= set(re.findall(r"docs/model\.md#([a-z0-9_-]+)", path.read_text()))
    assert "goal-generator" in anchors and cited
    assert cited <= anchors, sorted(cited - anchors)
    parts = [
        f
        for name, f in inspect.getmembers(reference, inspect.isfunction)
        if f.__module__ == reference.__name__ and name not in ("reference_state",)
    ]
    assert len(parts) > 20
    for f in parts:
        assert "docs/model.md#" in (f.__doc__ or ""), f.__name__


def _splitmix_oracle(key: int, counter: int) -> float:
    """The agent's random draw (docs/model.md) in Python integers: an independent statement
    of SplitMix64 that the one compiled implementation is held to."""
    m = (1 << 64) - 1
    z = (key + counter * 0x9E3779B97F4A7C15) & m
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & m
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & m
    z = z ^ (z >> 31)
    return (z >> 11) / 2.0**53


def test_the_random_draw_is_splitmix64():
    from mjgoals.agent.state import splitmix_draw

    rng = np.random.default_rng(5)
    keys = [0, 1, (1 << 64) - 1, *(int(k) for k in rng.integers(0, 2**63, 50, dtype=np.int64))]
    for key in keys:
        for counter in (1, 2, 3, 1000, (1 << 40) + 7):
            got = splitmix_draw(np.uint64(key), np.uint64(counter))
            assert got == _splitmix_oracle(key, counter)
            assert 0.0 <= got < 1.0
