"""The goal-babbling agent (mjgoals/agents/goal_babbling.py): the SAGG-RIAC interest model, the
inverse model's episodes, recall, state round trip, a run against the random floor, resume."""

import json
import os
import signal
import threading
import time

import numpy as np
import pytest

from mjgoals.agents import agent_class
from mjgoals.agents.base import BodyAgent, TrainingBody
from mjgoals.agents.goal_babbling import GoalBabbling, GoalRegions, interest
from mjgoals.agents.memory import TouchMemory
from mjgoals.benchmark import CoverageCounter, cosine_similarity, load_targets
from mjgoals.cli import main
from mjgoals.config import ConfigError, load_config
from mjgoals.run.rundir import checkpoint_info, run_status
from mjgoals.run.runner import run
from mjgoals.task import make_env


def _cfg(*sets):
    return load_config(sets=["body.mode=kinematic", "agent.name=goal-babbling", *sets])


def _setup(*sets, seed=0):
    cfg = _cfg(*sets)
    body = TrainingBody(make_env(cfg), coverage=CoverageCounter())
    agent = GoalBabbling.create(cfg, body.spec, np.random.SeedSequence(seed))
    body.reset()
    return cfg, body, agent


def _same_state(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], np.ndarray):
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
            assert a[k].dtype == b[k].dtype, k
        else:
            assert a[k] == b[k] and type(a[k]) is type(b[k]), k


def test_registered_and_satisfies_the_interface():
    assert agent_class("goal-babbling") is GoalBabbling
    _, _, agent = _setup()
    assert isinstance(agent, BodyAgent) and agent.name == "goal-babbling"


def test_interest_is_the_absolute_change_of_competence_over_the_window():
    assert interest(np.array([0.5]), window=5) == 0.0
    assert interest(np.full(10, 0.7), window=5) == 0.0
    assert interest(np.r_[np.zeros(5), np.ones(5)], window=5) == pytest.approx(1.0)
    assert interest(np.r_[np.ones(5), np.zeros(5)], window=5) == pytest.approx(1.0)  # |.|
    # only the last 2 x window competences count
    assert interest(np.r_[np.zeros(50), np.full(10, 0.3)], window=5) == 0.0


def test_regions_split_when_full_and_sampling_prefers_progress():
    rng = np.random.default_rng(0)
    reg = GoalRegions(np.zeros(1), np.array([29.0]), max_goals=40, window=10, min_width=1.0)
    # left half: competence rising with practice; right half: flat, whatever the practice
    for k in range(200):
        g = rng.random(1) * 29.0
        reg.add(g, min(1.0, k / 200) if g[0] < 14.5 else 0.5)
    assert reg.splits >= 3 and reg.n_leaves == reg.splits + 1
    lo, hi = np.array(reg.lo)[:, 0], np.array(reg.hi)[:, 0]
    order = np.argsort(lo)
    assert lo[order][0] == 0.0 and hi[order][-1] == 29.0
    assert np.array_equal(hi[order][:-1], lo[order][1:])  # a partition of the goal space
    assert (hi - lo >= 1.0 - 1e-12).all()
    assert all(len(c) <= 40 for c in reg.comps)
    for i, goals in enumerate(reg.goals):  # every goal is in its leaf
        assert all(lo[i] <= g[0] <= hi[i] for g in goals)
    w = reg.interests()
    assert w[lo < 14.0].min() > 0.0 and w[lo >= 15.0].max() == 0.0
    draws = np.array([reg.choose(rng, epsilon=0.2)[0] for _ in range(4000)])
    left = float((draws < 14.5).mean())
    # interest-driven (80%) goals all go left; the epsilon share of leaves is uniform
    n_left = (hi <= 14.5 + 1e-9).sum()
    assert left > 0.8 + 0.2 * n_left / reg.n_leaves - 0.05, left
    # with epsilon = 1 (no interest) the leaves are drawn uniformly
    uniform = np.array([reg.leaf_of(reg.choose(rng, epsilon=1.0)) for _ in range(4000)])
    counts = np.bincount(uniform, minlength=reg.n_leaves) / 4000
    assert np.abs(counts - 1 / reg.n_leaves).max() < 0.05


def test_a_region_too_narrow_to_split_keeps_a_sliding_window():
    reg = GoalRegions(np.zeros(1), np.array([1.5]), max_goals=10, window=3, min_width=1.0)
    for k in range(50):
        reg.add(np.array([k % 15 / 10.0]), float(k))
    assert reg.n_leaves == 1 and reg.splits == 0
    assert reg.comps[0] == [float(k) for k in range(40, 50)]


def test_episodes_follow_the_inverse_model_and_competence_is_recorded():
    cfg, body, agent = _setup()
    postures = []
    for _ in range(4000):
        agent.learn(body, 1)
        postures.append(body.posture)
    p = np.array(postures)
    assert agent.timestep == body.timestep == 4000
    assert (np.abs(np.diff(p, axis=0)) <= 0.24 + 1e-9).max(axis=1).mean() > 0.9  # paced moves
    assert (p >= body.spec.lower - 1e-12).all() and (p <= body.spec.upper + 1e-12).all()
    assert agent.episodes > 300 and agent.memory_size > 500
    comps = np.concatenate([np.array(c) for c in agent.regions.comps])
    # about motor_babbling = 10% of episodes have no goal; the others were all recorded
    assert 0.8 * agent.episodes < len(comps) <= agent.episodes
    assert ((comps >= 0.0) & (comps <= 1.0 + 1e-9)).all() and comps.mean() > 0.2


def test_learning_in_pieces_equals_learning_at_once():
    _, b1, a1 = _setup()
    _, b2, a2 = _setup()
    a1.learn(b1, 3000)
    for n in (1, 2, 7, 990, 2000):
        a2.learn(b2, n)
    _same_state(a1.state_dict(), a2.state_dict())
    assert np.array_equal(b1.posture, b2.posture)


def test_state_dict_continues_identically_and_is_data_only():
    _, body, agent = _setup()
    agent.learn(body, 9001)  # past the memory's initial capacity, mid-episode
    state = agent.state_dict()
    assert all(isinstance(v, np.ndarray | int | float | str | bool) for v in state.values())
    assert all(v.dtype != object for v in state.values() if isinstance(v, np.ndarray))
    saved = body.physics.get_full_state()
    agent.learn(body, 2000)
    ahead = agent.state_dict()

    _, body2, fresh = _setup()
    fresh.load_state_dict(state)
    body2.physics.set_full_state(saved)
    fresh.learn(body2, 2000)
    _same_state(ahead, fresh.state_dict())


def test_load_state_dict_refuses_bad_state():
    _, body, agent = _setup()
    agent.learn(body, 2000)
    state = agent.state_dict()
    with pytest.raises(ValueError, match="lacks 'plan'"):
        agent.load_state_dict({k: v for k, v in state.items() if k != "plan"})
    with pytest.raises(ValueError, match="memory_touch"):
        agent.load_state_dict({**state, "memory_touch": state["memory_touch"][:, :5]})
    with pytest.raises(ValueError, match="regions_leaf"):
        agent.load_state_dict({**state, "regions_leaf": state["regions_leaf"] + 1000})
    bad = state["memory_posture"].copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        agent.load_state_dict({**state, "memory_posture": bad})


def test_recall_is_the_memory_rule_valid_and_changes_nothing():
    cfg, body, agent = _setup()
    ts = load_targets()
    first = agent.recall(ts.touch[0], max_steps=100)  # nothing remembered: rest, once
    assert first.shape == (1, 6) and np.array_equal(first[0], body.spec.rest)
    agent.learn(body, 3000)
    before = agent.state_dict()
    touch = before["memory_touch"]
    posture = before["memory_posture"]
    memory = TouchMemory(body.spec.n_sensors, body.spec.rest)
    memory.load(touch, posture)
    s = cfg.goal_babbling
    for k in (1, 5, 100):
        for target in ts.touch[:20]:
            c = agent.recall(target, max_steps=k)
            assert c.dtype == np.float64 and c.ndim == 2 and c.shape[1] == 6
            assert 1 <= c.shape[0] <= k and np.isfinite(c).all()
            assert (c >= body.spec.lower).all() and (c <= body.spec.upper).all()
            same = memory.recall(
                target,
                max_steps=k,
                pace=s.recall_pace,
                settle=s.recall_settle,
                margin=s.recall_margin,
            )
            assert np.array_equal(c, same)
    # the answer's touch is among the best remembered ones
    cos = cosine_similarity(touch.astype(np.float64), ts.touch[3]).ravel()
    j = np.flatnonzero((posture == agent.recall(ts.touch[3], max_steps=100)[0]).all(axis=1))[0]
    assert cos[j] >= cos.max() - s.recall_margin - 1e-6
    _same_state(before, agent.state_dict())  # memory, regions and the generator's state
    with pytest.raises(ValueError, match="finite"):
        agent.recall(np.full(30, np.nan), max_steps=10)
    with pytest.raises(ValueError, match="30"):
        agent.recall(np.ones(7), max_steps=10)


def test_bad_settings_are_one_line_errors(capsys):
    with pytest.raises(ConfigError, match="goal_babbling.explore_sigma"):
        _cfg("goal_babbling.explore_sigma=-1")
    with pytest.raises(ConfigError, match="goal_babbling.region_goals"):
        _cfg("goal_babbling.region_goals=2")
    assert main(["run", "--agent", "goal-babbling", "--set", "goal_babbling.window=0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "goal_babbling.window" in err[0]


def _summary(path):
    return json.loads((path / "summary.json").read_text())


def test_run_beats_the_random_floor_on_the_same_seed(tmp_path):
    for agent in ("goal-babbling", "random"):
        args = ["run", "--agent", agent, "--mode", "kinematic", "--timesteps", "20000"]
        assert main([*args, "--out", str(tmp_path / agent)]) == 0
    gb, rnd = _summary(tmp_path / "goal-babbling"), _summary(tmp_path / "random")
    assert gb["finished"] and gb["timesteps"] == 20000 and gb["agent"] == "goal-babbling"
    for name in ("benchmark.csv", "coverage.npz", "summary.json", "config.toml"):
        assert (tmp_path / "goal-babbling" / name).is_file(), name
    assert "[goal_babbling]" in (tmp_path / "goal-babbling/config.toml").read_text()
    assert gb["benchmark_success"] > rnd["benchmark_success"] + 0.3, (gb, rnd)
    gb_cov = gb["coverage"]["left"] + gb["coverage"]["right"]
    assert gb_cov > rnd["coverage"]["left"] + rnd["coverage"]["right"], (gb, rnd)
    assert gb["memory_entries"] > 1000


def _interrupt_at_a_checkpoint(cfg, out):
    def killer():  # SIGTERM once a checkpoint after timestep 0 exists
        while (checkpoint_info(out) or {}).get("timestep", 0) == 0:
            time.sleep(0.005)
        os.kill(os.getpid(), signal.SIGTERM)

    th = threading.Thread(target=killer, daemon=True)
    th.start()
    with pytest.raises(KeyboardInterrupt):
        run(cfg, out, progress=False)
    th.join()


def _checkpoint_arrays(out):
    info = json.loads((out / "checkpoint.json").read_text())
    with np.load(out / info["arrays"], allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def test_resume_gives_identical_files(tmp_path):
    sets = ["run.timesteps=12000", "run.seed=3", "benchmark.evaluations=4"]
    run(_cfg(*sets), tmp_path / "whole", progress=False)
    out = tmp_path / "cut"
    _interrupt_at_a_checkpoint(_cfg(*sets, "run.checkpoint_seconds=0"), out)
    assert run_status(out) == "interrupted"
    assert 0 < _summary(out)["timesteps"] < 12000
    run(None, out, resume=True, progress=False)
    for name in ("benchmark.csv", "coverage.npz"):
        assert (out / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), name
    a, b = _checkpoint_arrays(tmp_path / "whole"), _checkpoint_arrays(out)
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    sa, sb = _summary(tmp_path / "whole"), _summary(out)
    for k in ("timesteps", "benchmark_success", "coverage", "memory_entries", "finished"):
        assert sa[k] == sb[k], k
