"""The knowledge agent (mjgoals/agents/knowledge.py): forward model, regions, learning, recall,
state round trip."""

import numpy as np
import pytest

from mjgoals.agents import agent_class
from mjgoals.agents.base import BodyAgent, TrainingBody
from mjgoals.agents.knowledge import ForwardModel, KnowledgeAgent, Regions
from mjgoals.benchmark import CoverageCounter, evaluate, load_targets
from mjgoals.config import ConfigError, load_config
from mjgoals.task import make_env


def _cfg(*sets):
    return load_config(sets=["body.mode=kinematic", "agent.name=knowledge", *sets])


def _setup(*sets, seed=0):
    cfg = _cfg(*sets)
    body = TrainingBody(make_env(cfg), coverage=CoverageCounter())
    agent = KnowledgeAgent.create(cfg, body.spec, np.random.SeedSequence(seed))
    body.reset()
    return cfg, body, agent


def _same_state(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], np.ndarray):
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
        else:
            assert a[k] == b[k], k


def _held_out(cfg, n=1500, seed=7):
    """Uniform random postures (n, 6) rad and their touch (n, 30) from a separate body."""
    env = make_env(cfg)
    env.reset()
    spec = TrainingBody(env, coverage=CoverageCounter()).spec
    p = spec.lower + (spec.upper - spec.lower) * np.random.default_rng(seed).random((n, 6))
    touch = np.array([env.task.fast_step(env.physics, q).copy() for q in p])
    return p, touch


def test_registry_and_interface():
    assert agent_class("knowledge") is KnowledgeAgent
    _, _, agent = _setup()
    assert isinstance(agent, BodyAgent)
    assert agent.timestep == 0


def test_forward_model_neighbours_match_brute_force():
    rng = np.random.default_rng(0)
    m = ForwardModel(6, 30, capacity=10_000, neighbours=4, bandwidth=0.05)
    for _ in range(5):  # several additions: main tree plus recent tree
        m.add(rng.random((700, 6)), rng.random((700, 30)))
    assert 0 < m.n_main < m.size == 3500
    q = rng.random((50, 6))
    d, i = m.neighbours(q)
    full = np.linalg.norm(q[:, None, :] - m.pos[None, : m.size], axis=2)
    np.testing.assert_allclose(d, np.sort(full, axis=1)[:, :4], rtol=1e-12)
    np.testing.assert_array_equal(i, np.argsort(full, axis=1)[:, :4])
    # far-apart samples: the prediction at a stored posture is its own touch
    m2 = ForwardModel(6, 30, capacity=10, neighbours=3, bandwidth=0.01)
    x = np.eye(6)[:3]
    y = rng.random((3, 30))
    m2.add(x, y)
    np.testing.assert_allclose(m2.predict(x), y, atol=1e-12)
    assert ForwardModel(6, 30, capacity=5, neighbours=2, bandwidth=0.1).predict(x).sum() == 0
    assert m2.add(rng.random((20, 6)), rng.random((20, 30))) == 7  # capacity 10
    assert m2.size == 10


def test_regions_split_partition_and_progress():
    rng = np.random.default_rng(1)
    r = Regions(6, window=10, split_samples=50, min_width=0.01, interest="progress")
    x = rng.random((2000, 6))
    err = np.where(x[:, 0] > 0.5, 1.0, 0.0) * np.linspace(1.0, 0.1, 2000)
    for k in range(0, 2000, 200):
        r.record(x[k : k + 200], err[k : k + 200])
    leaves = r.leaves
    assert len(leaves) > 10
    # the leaves partition the unit cube: every point lies in the box of its leaf
    q = rng.random((500, 6))
    leaf = r.leaf_of(q)
    assert np.isin(leaf, leaves).all()
    assert ((q >= r.lo[leaf]) & (q <= r.hi[leaf])).all()
    vol = np.prod(r.hi[leaves] - r.lo[leaves], axis=1).sum()
    assert vol == pytest.approx(1.0)
    # splits separate the erring half (x0 > 0.5) from the predictable one
    assert r.cut[0] == pytest.approx(0.5, abs=0.1) and r.dim[0] == 0
    # learning progress: leaves with falling errors are interesting, constant ones are not
    lv, interest = r.interest()
    hot = r.lo[lv, 0] >= 0.5
    assert interest[hot].mean() > 0 and interest[r.hi[lv, 0] <= 0.5].max() == 0
    e = Regions(6, window=10, split_samples=10**6, min_width=0.01, interest="error")
    e.record(x[:30], np.full(30, 0.25))
    assert e.interest()[1][0] == pytest.approx(0.25)


def _match_fraction(agent, p, touch):
    """Fraction of the touching postures whose predicted touch matches the actual one (cosine
    >= 0.9, the benchmark's criterion)."""
    t = touch.sum(axis=1) > 1e-3
    pred, actual = agent.predict_touch(p[t]), touch[t]
    norm = np.linalg.norm(pred, axis=1) * np.linalg.norm(actual, axis=1)
    cos = (pred * actual).sum(axis=1) / np.where(norm > 0, norm, 1.0)
    return float((cos >= 0.9).mean())


def test_short_run_learns_the_body():
    cfg, body, agent = _setup("knowledge.batch=500")
    p, touch = _held_out(cfg)
    assert _match_fraction(agent, p, touch) == 0.0  # empty model: predicts no touch
    agent.learn(body, 3_000)
    early = _match_fraction(agent, p, touch)
    agent.learn(body, 37_000)
    assert agent.timestep == body.timestep == 40_000
    late = _match_fraction(agent, p, touch)
    # the forward model predicts the touch of unseen postures better with experience
    assert late > early + 0.08 and late > 0.3, (early, late)
    assert agent.model.size > 1000 and len(agent.regions.leaves) > 20
    assert (body.coverage.counts > 0).sum() > 30
    ts = load_targets()
    res = evaluate(lambda t: agent.recall(t, max_steps=100), env=make_env(cfg), targets=ts)
    # random postures match about 2% of the targets (docs/benchmark.md)
    assert res.success_rate >= 0.15


@pytest.mark.parametrize("rounds", [0, 3])
def test_recall_valid_deterministic_and_leaves_agent_unchanged(rounds):
    cfg, body, agent = _setup("knowledge.batch=500", f"knowledge.recall_rounds={rounds}")
    ts = load_targets()
    fresh = agent.recall(ts.touch[0], max_steps=100)  # empty model: still valid commands
    assert fresh.ndim == 2 and fresh.shape[1] == 6 and 1 <= len(fresh) <= 100
    agent.learn(body, 3_300)
    before = agent.state_dict()
    rng_before = agent.rng.bit_generator.state
    for i in range(0, 100, 9):
        for k in (1, 7, 100):
            c = agent.recall(ts.touch[i], max_steps=k)
            assert c.shape[1] == 6 and 1 <= c.shape[0] <= k
            assert np.isfinite(c).all()
            assert (c >= body.spec.lower).all() and (c <= body.spec.upper).all()
        np.testing.assert_array_equal(c, agent.recall(ts.touch[i], max_steps=100))
    assert agent.rng.bit_generator.state == rng_before
    _same_state(before, agent.state_dict())
    with pytest.raises(ValueError, match="target_touch"):
        agent.recall(np.ones(5), max_steps=10)
    with pytest.raises(ValueError, match="target_touch"):
        agent.recall(np.full(30, np.nan), max_steps=10)
    with pytest.raises(ValueError, match="max_steps"):
        agent.recall(ts.touch[0], max_steps=0)


@pytest.mark.parametrize("interest", ["progress", "decrease", "error"])
def test_state_round_trip_continues_identically(interest):
    sets = ("knowledge.batch=400", "knowledge.split_samples=60", f"knowledge.interest={interest}")
    n, m = 2_345, 1_777  # not multiples of the batch: a partial batch is in the state
    _, body_a, a = _setup(*sets, seed=3)
    a.learn(body_a, n + m)
    cfg, body_b, b = _setup(*sets, seed=3)
    b.learn(body_b, n)
    state = b.state_dict()
    for k, v in state.items():
        assert isinstance(v, np.ndarray | int | float | str | bool), k
    c = KnowledgeAgent.create(cfg, body_b.spec, np.random.SeedSequence(99))
    c.load_state_dict({k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in state.items()})
    c.learn(body_b, m)
    _same_state(a.state_dict(), c.state_dict())
    t = load_targets().touch[5]
    np.testing.assert_array_equal(a.recall(t, max_steps=100), c.recall(t, max_steps=100))


def test_bad_state_and_config_are_clear_errors():
    _, body, agent = _setup("knowledge.batch=400")
    agent.learn(body, 500)
    state = agent.state_dict()
    bad = dict(state)
    del bad["model_pos"]
    with pytest.raises(ValueError, match="missing 'model_pos'"):
        agent.load_state_dict(bad)
    bad = dict(state, regions_left=state["regions_left"][:-1])
    with pytest.raises(ValueError, match="region tree"):
        agent.load_state_dict(bad)
    with pytest.raises(ConfigError, match="knowledge.interest"):
        _cfg("knowledge.interest=novelty")
    with pytest.raises(ConfigError, match="knowledge.epsilon"):
        _cfg("knowledge.epsilon=1.5")
    with pytest.raises(ValueError, match="timesteps"):
        agent.learn(body, -1)


class _StuckBody:
    """A body that never follows its commands (a locked arm) and counts resets."""

    def __init__(self, spec):
        self.spec, self.resets, self.timestep = spec, 0, 0
        self.posture = spec.upper.copy()

    def step(self, command):
        self.timestep += 1
        return np.zeros(self.spec.n_sensors)

    def reset(self):
        self.resets += 1
        self.posture = self.spec.upper.copy()  # still stuck
        return np.zeros(self.spec.n_sensors)


def test_body_that_does_not_follow_is_put_back_at_rest():
    _, body, agent = _setup("knowledge.batch=500")
    agent.learn(body, 3_000)
    assert agent.resets == 0  # kinematic mode: the body always follows
    stuck = _StuckBody(body.spec)
    agent.learn(stuck, 3_000)
    assert stuck.timestep == 3_000
    assert stuck.resets == agent.resets > 50  # about one per target
