"""The paper's agents behind the agent interface (mjgoals.agents.intrinsic_goals) and the
paper runner's benchmark rows and coverage (docs/rundir.md: benchmark.csv, coverage.npz)."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from mjgoals.agent.state import STREAM_EXPLORATION, STREAM_RESTART, STREAM_SELECTION
from mjgoals.agents.base import BodyAgent, TrainingBody
from mjgoals.agents.intrinsic_goals import (
    AGENT,
    AGENTS_HERE,
    IntrinsicGoals,
    RandomAgent,
    UniformGoals,
    paper_agent,
)
from mjgoals.benchmark import CoverageCounter, load_targets
from mjgoals.benchmark.targets_v2 import load_targets_v2
from mjgoals.body.collision import make_self_collision
from mjgoals.body.touch import GaussianTouch
from mjgoals.config import ConfigError, load_config
from mjgoals.errors import UserError
from mjgoals.run.checkpoint import load_checkpoint
from mjgoals.run.runner import run
from mjgoals.task import make_env

NAMES = sorted(AGENTS_HERE)


def _cfg(name: str, *sets: str):
    return load_config(sets=["body.mode=kinematic", f"agent.name={name}", *sets])


def _body(cfg) -> TrainingBody:
    env = make_env(cfg)
    t = cfg.touch
    tm = GaussianTouch(sigma=t.sigma, contact_distance=t.contact_distance, gap=t.gap)
    collide = make_self_collision(env.physics) if cfg.motor_controller.collision_restart else None
    body = TrainingBody(env, coverage=CoverageCounter(touch_model=tm), self_collision=collide)
    body.reset()
    return body


def _same_state(a: dict, b: dict) -> bool:
    return sorted(a) == sorted(b) and all(
        np.asarray(a[k]).tobytes() == np.asarray(b[k]).tobytes() for k in a
    )


@pytest.fixture(scope="module")
def learnt():
    """Each agent, created and learnt for 6000 body steps on a TrainingBody."""
    out = {}
    for name in NAMES:
        cfg = _cfg(name)
        body = _body(cfg)
        agent = AGENTS_HERE[name].create(cfg, body.spec, np.random.SeedSequence(0))
        agent.learn(body, 6000)
        out[name] = (cfg, agent, body)
    return out


def test_registry_names_and_protocol():
    assert AGENT is IntrinsicGoals
    assert {n: c.name for n, c in AGENTS_HERE.items()} == {n: n for n in AGENTS_HERE}
    assert set(AGENTS_HERE) == {"intrinsic-goals", "uniform-goals", "random"}
    for cls in AGENTS_HERE.values():
        cfg = _cfg(cls.name)
        agent = cls.create(cfg, _body(cfg).spec, np.random.SeedSequence(0))
        assert isinstance(agent, BodyAgent) and agent.timestep == 0


def test_create_applies_the_implied_settings_and_refuses_a_contradiction():
    cfg = load_config(sets=["body.mode=kinematic"])  # agent.name intrinsic-goals
    spec = _body(cfg).spec
    u = UniformGoals.create(cfg, spec, np.random.SeedSequence(0))
    assert u.cfg.goal_selector.rule == "uniform" and u.agent.params[0]["selector_rule"] == 1
    r = RandomAgent.create(cfg, spec, np.random.SeedSequence(0))
    assert r.cfg.run.random and r.agent.state[0]["learning"] == 0
    with pytest.raises(ConfigError, match="intrinsic-goals"):
        IntrinsicGoals.create(_cfg("uniform-goals"), spec, np.random.SeedSequence(0))


@pytest.mark.parametrize("name", NAMES)
def test_recall_returns_valid_commands(learnt, name):
    cfg, agent, _ = learnt[name]
    spec = agent.spec
    targets = load_targets().touch
    for k in (100, 7, 1):
        for target in (*targets[:12], np.zeros(spec.n_sensors)):
            c = agent.recall(target, max_steps=k)
            assert c.dtype == np.float64 and c.ndim == 2 and c.shape[1] == spec.n_joints
            assert 1 <= c.shape[0] <= k
            assert np.isfinite(c).all()
            assert (c >= spec.lower).all() and (c <= spec.upper).all()
    with pytest.raises(ValueError, match="max_steps"):
        agent.recall(targets[0], max_steps=0)
    with pytest.raises(ValueError, match="target_touch"):
        agent.recall(np.zeros(spec.n_sensors - 1), max_steps=10)


@pytest.mark.parametrize("name", NAMES)
def test_recall_leaves_the_agent_unchanged(learnt, name):
    cfg, agent, _ = learnt[name]
    before = agent.state_dict()
    params = agent.agent.params.tobytes()
    for target in load_targets().touch[::7]:
        agent.recall(target, max_steps=100)
    assert _same_state(before, agent.state_dict())
    assert agent.agent.params.tobytes() == params


def test_goal_recall_rest_for_no_touch_and_cache_follows_learning():
    cfg = _cfg("intrinsic-goals")
    body = _body(cfg)
    agent = IntrinsicGoals.create(cfg, body.spec, np.random.SeedSequence(0))
    agent.learn(body, 4000)
    rest = agent.recall(np.zeros(body.spec.n_sensors), max_steps=100)
    assert np.array_equal(rest, body.spec.rest[None, :])
    targets = load_targets().touch
    agent.recall(targets[3], max_steps=100)  # fills the cache
    agent.learn(body, 8000)
    fresh = paper_agent(cfg, copy.deepcopy(agent.agent), np.random.SeedSequence(0))
    for t in targets[:20]:
        assert np.array_equal(agent.recall(t, max_steps=100), fresh.recall(t, max_steps=100))


def test_random_recall_is_exploration_independent_of_target_and_learning_streams(learnt):
    cfg, agent, _ = learnt["random"]
    targets = load_targets().touch
    first = agent.recall(targets[0], max_steps=100)
    assert first.shape == (100, agent.spec.n_joints)
    assert np.ptp(first, axis=0).max() > 0.1  # it moves: random exploration, not a posture
    for t in targets[1:30:3]:
        assert np.array_equal(agent.recall(t, max_steps=100), first)
    assert np.array_equal(agent.recall(targets[0], max_steps=40), first[:40])
    # the learning streams do not enter the recall: change their keys, same recall
    other = paper_agent(cfg, copy.deepcopy(agent.agent), np.random.SeedSequence(0))
    keys = other.agent.state[0]["rng_key"]
    for stream in (STREAM_SELECTION, STREAM_EXPLORATION, STREAM_RESTART):
        keys[stream] ^= np.uint64(0x5DEECE66D)
    assert np.array_equal(other.recall(targets[5], max_steps=100), first)
    # its own streams do: another run seed explores differently
    seed1 = paper_agent(cfg, copy.deepcopy(agent.agent), np.random.SeedSequence(1))
    assert not np.array_equal(seed1.recall(targets[5], max_steps=100), first)


@pytest.mark.parametrize("name", NAMES)
def test_learn_on_training_body_equals_mjgoals_run(tmp_path, name):
    """The interface's learn loop and the paper runner's compiled loop learn the same, and
    the run's coverage.npz equals TrainingBody's hand_touch coverage of the same steps."""
    timesteps = 9000
    cfg = _cfg(name, f"run.timesteps={timesteps}", "run.seed=4", "benchmark.evaluations=1")
    summary = run(cfg, tmp_path / "run", progress=False)
    st, _ = load_checkpoint(tmp_path / "run")
    body = _body(cfg)
    agent = AGENTS_HERE[name].create(cfg, body.spec, np.random.SeedSequence(4))
    agent.learn(body, timesteps - summary["trials"])  # a trial end is a timestep, no body step
    assert agent.timestep == body.timestep == timesteps - summary["trials"]
    a, b = agent.agent, st.agent
    assert abs(a.timestep - b.timestep) <= 1
    assert np.array_equal(a.som_weights, b.som_weights)
    assert np.array_equal(a.readout_weights, b.readout_weights)
    assert np.array_equal(a.competence, b.competence)
    with np.load(tmp_path / "run" / "coverage.npz", allow_pickle=False) as z:
        counts = z["counts"]
    assert counts.dtype == np.int64 and counts.shape == (2, 30)
    assert np.array_equal(counts, body.coverage.counts)
    assert (counts > 0).sum() > 10
    cov = json.loads((tmp_path / "run" / "summary.json").read_text())["coverage"]
    assert cov == {"left": int((counts[0] > 0).sum()), "right": int((counts[1] > 0).sum())}


def test_state_dict_round_trip_continues_identically(learnt):
    cfg, agent, body = learnt["uniform-goals"]
    d = agent.state_dict()
    assert all(isinstance(k, str) for k in d)
    twin = UniformGoals.create(cfg, body.spec, np.random.SeedSequence(0))
    twin.load_state_dict(d)
    body2 = _body(cfg)
    body2.physics.set_full_state(body.physics.get_full_state())
    agent.learn(body, 3000)
    twin.learn(body2, 3000)
    assert _same_state(agent.state_dict(), twin.state_dict())
    bad = dict(d)
    del bad["learn/touch"]
    with pytest.raises(ValueError, match="learn/touch"):
        twin.load_state_dict(bad)


# ----------------------------------------------------------------------------- the runner
def _rows(path) -> np.ndarray:
    text = (path / "benchmark.csv").read_text().splitlines()
    assert text[0] == (
        "timestep,success_rate,reached_any_rate,n_targets,success_left,success_right"
    )
    return np.array([[float(v) for v in line.split(",")] for line in text[1:]]).reshape(-1, 6)


def _trial_ends(path) -> np.ndarray:
    return np.loadtxt(path / "trials.csv", delimiter=",", skiprows=1, usecols=2).astype(int)


def test_evaluations_do_not_perturb_learning_and_fall_at_trial_ends(tmp_path):
    t = 20000
    sets = [f"run.timesteps={t}", "run.seed=2"]
    run(_cfg("intrinsic-goals", *sets), tmp_path / "e10", progress=False)  # log schedule
    once = ["benchmark.schedule=linear", "benchmark.evaluations=0"]  # only at the end
    run(_cfg("intrinsic-goals", *sets, *once), tmp_path / "e0", progress=False)
    for name in ("trials.csv", "matches.npz", "snapshots.npz", "coverage.npz"):
        assert (tmp_path / "e10" / name).read_bytes() == (tmp_path / "e0" / name).read_bytes()
    a, _ = load_checkpoint(tmp_path / "e10")
    b, _ = load_checkpoint(tmp_path / "e0")
    assert _same_state(a.agent.state_dict(), b.agent.state_dict())
    rows10, rows0 = _rows(tmp_path / "e10"), _rows(tmp_path / "e0")
    assert rows0.shape == (1, 6) and rows10.shape == (5, 6)
    assert np.array_equal(rows10[-1], rows0[0])  # the same agent, the same evaluation
    ends = _trial_ends(tmp_path / "e10")
    # the same points as every other agent's (1k, 2k, 5k, 10k, then the end), each at the
    # first trial end at or after it
    want = [int(ends[ends >= p].min()) for p in (1000, 2000, 5000, 10_000)] + [t]
    assert rows10[:, 0].astype(int).tolist() == want
    assert (rows10[:, 3] == len(load_targets_v2("dev"))).all() and (
        (rows10[:, 1:3] >= 0) & (rows10[:, 1:3] <= 1)
    ).all()
    summary = json.loads((tmp_path / "e10" / "summary.json").read_text())
    assert summary["agent"] == "intrinsic-goals"
    assert summary["benchmark_success"] == rows10[-1, 1]


def test_evaluation_points_in_trials(tmp_path):
    cfg = _cfg("uniform-goals", "run.trials=60", "run.timesteps=0")
    run(cfg, tmp_path / "r", progress=False)
    ends = _trial_ends(tmp_path / "r")
    assert len(ends) == 60
    # the log schedule counted in trials: from 10 trials, 1-2-5 per decade, then the end
    assert _rows(tmp_path / "r")[:, 0].astype(int).tolist() == [
        ends[9],
        ends[19],
        ends[49],
        ends[59],
    ]
    cfg = _cfg(
        "uniform-goals",
        "run.trials=60",
        "run.timesteps=0",
        "benchmark.schedule=linear",
        "benchmark.evaluations=4",
    )
    run(cfg, tmp_path / "lin", progress=False)
    ends = _trial_ends(tmp_path / "lin")
    assert _rows(tmp_path / "lin")[:, 0].astype(int).tolist() == [
        ends[14],
        ends[29],
        ends[44],
        ends[59],
    ]


def test_repair_regenerates_benchmark_and_coverage_byte_identically(tmp_path):
    out = tmp_path / "r"
    run(
        _cfg("intrinsic-goals", "run.timesteps=6000", "benchmark.evaluations=3"),
        out,
        progress=False,
    )
    saved = {n: (out / n).read_bytes() for n in ("benchmark.csv", "coverage.npz")}
    for n in saved:
        (out / n).unlink()
    got = run(None, out, resume=True, progress=False)
    assert sorted(got["repaired"]) == sorted(saved)
    for n, data in saved.items():
        assert (out / n).read_bytes() == data


def test_a_format_3_checkpoint_is_refused_in_one_line(tmp_path):
    out = tmp_path / "r"
    run(_cfg("intrinsic-goals", "run.timesteps=2000"), out, progress=False)
    info = json.loads((out / "checkpoint.json").read_text())
    info["format_version"] = 3
    info["finished"] = False
    (out / "checkpoint.json").write_text(json.dumps(info))
    with pytest.raises(UserError) as err:
        run(None, out, resume=True, progress=False)
    msg = str(err.value)
    assert "format 3" in msg and "\n" not in msg


def test_intrinsic_goals_learns_something_measurable(tmp_path):
    out = tmp_path / "r"
    cfg = _cfg("intrinsic-goals", "run.timesteps=200000", "run.seed=1")
    summary = run(cfg, out, progress=False)
    rows = _rows(out)
    assert len(rows) == 8 and rows[-1, 0] == 200000  # 1k, 2k, 5k, ..., 100k, 200k
    assert rows[-1, 1] > rows[0, 1] + 0.05, rows[:, 1]
    assert summary["coverage"]["left"] > 10 and summary["coverage"]["right"] > 10


def test_random_learns_nothing(tmp_path):
    out = tmp_path / "r"
    cfg = _cfg("random", "run.timesteps=20000", "benchmark.evaluations=4")
    summary = run(cfg, out, progress=False)
    rows = _rows(out)
    assert len(rows) == 5 and (rows[:, 1] <= 0.03).all(), rows[:, 1]  # the floor
    st, _ = load_checkpoint(out)
    fresh = RandomAgent.create(cfg, st.agent.body, np.random.SeedSequence(cfg.run.seed))
    assert np.array_equal(st.agent.som_weights, fresh.agent.som_weights)
    assert np.array_equal(st.agent.readout_weights, fresh.agent.readout_weights)
    assert not st.agent.discovered.any() and not st.agent.has_target.any()
    assert summary["agent"] == "random" and summary["coverage"]["left"] > 0


def test_summary_names_the_agent_that_ran(tmp_path):
    cfg = load_config(sets=["body.mode=kinematic", "run.random=true", "run.timesteps=1500"])
    assert cfg.agent.name == "intrinsic-goals"  # as `mjgoals run --random` makes it
    assert run(cfg, tmp_path / "r", progress=False)["agent"] == "random"
