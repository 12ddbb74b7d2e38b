"""The babbling agent: smooth random trajectories, its touch memory, recall, its state."""

import numpy as np
import pytest

from mjgoals.agents import agent_class
from mjgoals.agents.babbling import Babbling
from mjgoals.agents.base import BodyAgent, TrainingBody
from mjgoals.benchmark import CoverageCounter, cosine_similarity, load_targets
from mjgoals.config import load_config
from mjgoals.task import make_env


def _setup(*sets, seed=0):
    cfg = load_config(sets=["body.mode=kinematic", "agent.name=babbling", *sets])
    body = TrainingBody(make_env(cfg), coverage=CoverageCounter())
    agent = Babbling.create(cfg, body.spec, np.random.SeedSequence(seed))
    body.reset()
    return cfg, body, agent


def _same_state(a: dict, b: dict) -> bool:
    if a.keys() != b.keys():
        return False
    return all(
        np.array_equal(a[k], b[k]) if isinstance(a[k], np.ndarray) else a[k] == b[k] for k in a
    )


def test_registered_and_satisfies_the_interface():
    assert agent_class("babbling") is Babbling
    _, _, agent = _setup()
    assert isinstance(agent, BodyAgent) and agent.name == "babbling"


def test_trajectory_is_smooth_inside_the_limits_and_remembers_every_touch():
    cfg, body, agent = _setup("babbling.hold=10", "babbling.speed=0.1")
    postures, touched, was_touched = [], 0, False
    for _ in range(3000):
        agent.learn(body, 1)
        p = body.posture
        new = not (was_touched and np.array_equal(p, postures[-1]))
        was_touched = bool(body.task.observe_touch(body.physics).any())
        touched += was_touched and new
        postures.append(p)
    p = np.array(postures)
    assert agent.timestep == body.timestep == 3000
    assert (np.abs(np.diff(p, axis=0)) <= 0.1 + 1e-12).all()  # at most `speed` per joint
    assert (p >= body.spec.lower - 1e-12).all() and (p <= body.spec.upper + 1e-12).all()
    assert p.std(axis=0).min() > 0.1  # it does wander through the joint space
    assert agent.memory_size == touched > 100
    touch, posture = agent.memory
    assert touch.shape == (touched, 30) and posture.shape == (touched, 6)
    assert np.allclose(np.linalg.norm(touch, axis=1), 1.0, atol=1e-5)


def test_learning_in_pieces_equals_learning_at_once():
    _, b1, a1 = _setup("babbling.hold=7")
    _, b2, a2 = _setup("babbling.hold=7")
    a1.learn(b1, 5000)
    for n in (1, 6, 13, 980, 4000):
        a2.learn(b2, n)
    assert _same_state(a1.state_dict(), a2.state_dict())
    assert np.array_equal(b1.posture, b2.posture)


def test_state_dict_continues_identically_and_is_data_only():
    cfg, body, agent = _setup()
    agent.learn(body, 6000)  # past the initial capacity of the memory arrays
    state = agent.state_dict()
    assert all(isinstance(v, np.ndarray | int | float | str | bool) for v in state.values())
    saved_physics = body.physics.get_full_state()
    agent.learn(body, 3000)
    ahead = agent.state_dict()

    _, body2, fresh = _setup()
    fresh.load_state_dict(state)
    body2.physics.set_full_state(saved_physics)
    body2.timestep = 6000
    fresh.learn(body2, 3000)
    assert _same_state(ahead, fresh.state_dict())


def test_load_state_dict_refuses_bad_state():
    _, body, agent = _setup()
    agent.learn(body, 500)
    state = agent.state_dict()
    with pytest.raises(ValueError, match="lacks"):
        agent.load_state_dict({k: v for k, v in state.items() if k != "target"})
    with pytest.raises(ValueError, match="memory_touch"):
        agent.load_state_dict({**state, "memory_touch": state["memory_touch"][:, :5]})
    bad = state["memory_posture"].copy()
    if len(bad):
        bad[0, 0] = np.nan
        with pytest.raises(ValueError, match="non-finite"):
            agent.load_state_dict({**state, "memory_posture": bad})


def test_recall_returns_valid_commands_and_changes_nothing():
    cfg, body, agent = _setup()
    # before any touch: the rest posture once
    first = agent.recall(load_targets().touch[0], max_steps=100)
    assert first.shape == (1, 6) and np.array_equal(first[0], body.spec.rest)
    agent.learn(body, 3000)
    before = agent.state_dict()
    ts = load_targets()
    for k in (1, 5, 100):
        for target in ts.touch[:20]:
            c = agent.recall(target, max_steps=k)
            assert c.dtype == np.float64 and c.ndim == 2 and c.shape[1] == 6
            assert 1 <= c.shape[0] <= k and np.isfinite(c).all()
            assert (c >= body.spec.lower).all() and (c <= body.spec.upper).all()
            assert (c == c[0]).all()  # go to one posture and hold it
    assert _same_state(before, agent.state_dict())
    with pytest.raises(ValueError, match="finite"):
        agent.recall(np.full(30, np.nan), max_steps=10)
    with pytest.raises(ValueError, match="30"):
        agent.recall(np.ones(7), max_steps=10)


@pytest.mark.parametrize("margin", [0.0, 0.05])
def test_recall_takes_the_nearest_stored_touch_and_holds_long_enough(margin):
    cfg, body, agent = _setup(
        "babbling.recall_pace=0.24", "babbling.recall_settle=10", f"babbling.recall_margin={margin}"
    )
    agent.learn(body, 4000)
    touch, posture = agent.memory
    i = len(touch) // 2
    target = touch[i].astype(np.float64) * 3.0  # amplitude does not matter
    c = agent.recall(target, max_steps=100)
    cos = cosine_similarity(touch.astype(np.float64), target).ravel()
    far = np.abs(posture - body.spec.rest).max(axis=1)
    near = cos >= cos.max() - margin - 1e-6
    # the posture nearest rest among the remembered touches within the margin of the best
    j = np.flatnonzero((posture == c[0]).all(axis=1))[0]
    assert near[j] and far[j] <= far[near].min() + 1e-12
    if margin == 0.0:
        assert cos[j] >= cos.max() - 1e-6
    assert c.shape[0] == min(100, int(np.ceil(far[j] / 0.24)) + 10)
    assert agent.recall(target, max_steps=3).shape[0] <= 3
