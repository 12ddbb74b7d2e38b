"""One recall protocol (docs/agents.md, "Recall rules"): the ``[recall]`` settings, the paper
agent's two rules on a trained tiny run, the shared touch memory and its capacity reduction,
and the benchmark under other recall settings on a finished run (evaluate_recall)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mjgoals.agents.memory import TouchMemory, reduce_memory
from mjgoals.benchmark import cosine_similarity, load_targets
from mjgoals.config import RECALL_RULES, ConfigError, load_config
from mjgoals.errors import UserError
from mjgoals.run.evaluate import evaluate_recall, recall_agent
from mjgoals.run.rundir import RunDir
from mjgoals.run.runner import run
from mjgoals.task import make_env

TIMESTEPS = 30_000


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    """A finished tiny run of the paper's agent (kinematic, 30k timesteps)."""
    out = tmp_path_factory.mktemp("recall") / "paper"
    cfg = load_config(
        sets=[
            "body.mode=kinematic",
            f"run.timesteps={TIMESTEPS}",
            "run.trials=0",
            "run.stop_when_converged=false",
            "benchmark.evaluations=0",
        ]
    )
    run(cfg, out, progress=False)
    return out


@pytest.fixture(scope="module")
def babbling_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("recall") / "babbling"
    cfg = load_config(
        sets=[
            "agent.name=babbling",
            "body.mode=kinematic",
            "run.timesteps=5000",
            "benchmark.evaluations=0",
        ]
    )
    run(cfg, out, progress=False)
    return out


# ----------------------------------------------------------------------------- settings
def test_rule_is_resolved_per_agent_and_recorded():
    for agent, rules in RECALL_RULES.items():
        cfg = load_config(sets=[f"agent.name={agent}"])
        assert cfg.recall.rule == rules[0]
    # a base config of one agent switched to another: the default rule follows the agent
    base = load_config()
    assert load_config(sets=["agent.name=babbling"], base=base).recall.rule == "nearest-touch"
    chosen = load_config(sets=["recall.rule=nearest-match"])
    assert load_config(sets=["agent.name=uniform-goals"], base=chosen).recall.rule == (
        "nearest-match"
    )


@pytest.mark.parametrize(
    ("sets", "match"),
    [
        (["agent.name=babbling", "recall.rule=som-winner"], "does not apply to agent babbling"),
        (["recall.rule=nearest-touch"], "does not apply to agent intrinsic-goals"),
        (["recall.capacity=25"], "only to the memory agents"),
        (["agent.name=knowledge", "recall.capacity=25"], "only to the memory agents"),
        (["agent.name=babbling", "recall.capacity=-1"], "recall.capacity"),
        (["recall.rule=bogus"], "its rules: som-winner, nearest-match"),
    ],
)
def test_bad_recall_settings_are_one_line(sets, match):
    with pytest.raises(ConfigError, match=match) as info:
        load_config(sets=sets)
    assert "\n" not in str(info.value)


# ----------------------------------------------------------------------------- the paper agent
def test_paper_agent_rules_answer_differ_and_are_deterministic(paper_run):
    assert json.loads((paper_run / "summary.json").read_text())["finished"]
    base = RunDir(paper_run).config()
    assert base.recall.rule == "som-winner"
    som, _ = recall_agent(paper_run, base)
    near_cfg = load_config(sets=["recall.rule=nearest-match"], base=base)
    near, _ = recall_agent(paper_run, near_cfg)
    again, _ = recall_agent(paper_run, near_cfg)
    ts = load_targets()
    goals, match_touch = near.match_memory()
    assert len(goals) >= 2, "the tiny run should have found several goals"
    spec = near.spec
    differ = 0
    for target in ts.touch:
        a = som.recall(target, max_steps=100)
        assert 1 <= len(a) <= 100 and np.isfinite(a).all()
        b = near.recall(target, max_steps=100)
        assert np.array_equal(b, again.recall(target, max_steps=100))  # deterministic
        assert 1 <= len(b) <= 100 and (b >= spec.lower).all() and (b <= spec.upper).all()
        # nearest-match: the held posture of the goal whose match touch is nearest the target
        g = near.nearest_match_goal(target)
        cos = cosine_similarity(match_touch, target).ravel()
        assert g == goals[int(np.argmax(cos))]
        posture = np.clip(near.agent.target_postures()[g], spec.lower, spec.upper)
        assert (b == posture).all()
        differ += int(som.agent.goal_for_touch(target) != g)
    # the two rules pick different goals for some targets (the rule matters)
    assert differ > 0
    # the recorded match touch is the touch felt at the goal's remembered posture
    env = make_env(near_cfg)
    env.physics.set_posture(np.clip(near.agent.target_postures()[goals[0]], spec.lower, spec.upper))
    assert np.allclose(env.task.observe_touch(env.physics), match_touch[0])


def test_evaluate_recall_reproduces_the_run_and_writes_its_file(paper_run):
    own = evaluate_recall(paper_run, [])
    last = (paper_run / "benchmark.csv").read_text().splitlines()[-1].split(",")
    assert own["success_rate"] == float(last[1])  # the run's own recall, at its end
    near = evaluate_recall(paper_run, ["recall.rule=nearest-match"])
    f = paper_run / "recall-nearest-match-k0.json"
    assert f.is_file() and json.loads(f.read_text())["recall"]["rule"] == "nearest-match"
    assert near["timestep"] == TIMESTEPS and np.shape(near["success"])[-1] == near["n_targets"]
    assert evaluate_recall(paper_run, ["recall.rule=nearest-match"], reuse=False) == near


@pytest.mark.parametrize(
    ("sets", "match"),
    [
        (["run.seed=3"], "only the recall settings"),
        (["recall.capacity=25"], "only to the memory agents"),
        (["recall.rule=nearest-touch"], "does not apply to agent intrinsic-goals"),
    ],
)
def test_evaluate_recall_bad_settings(paper_run, sets, match):
    with pytest.raises(UserError, match=match):
        evaluate_recall(paper_run, sets)


def test_babbling_capacity_on_a_run(babbling_run):
    full = evaluate_recall(babbling_run, [])
    small = evaluate_recall(babbling_run, ["recall.capacity=5"])
    assert small["recall"]["capacity"] == 5 and full["recall"]["capacity"] == 0
    assert small["success_rate"] <= full["success_rate"]
    assert (babbling_run / "recall-nearest-touch-k5.json").is_file()


# ----------------------------------------------------------------------------- the memory
def _unit_rows(n: int, seed: int = 0) -> np.ndarray:
    x = np.random.default_rng(seed).random((n, 30)) ** 4
    return (x / np.linalg.norm(x, axis=1)[:, None]).astype(np.float32)


def test_capacity_reduction_keeps_k_original_entries_deterministically():
    touch = _unit_rows(500)
    for k in (1, 25, 100):
        keep = reduce_memory(touch, capacity=k, seed=0)
        assert keep.shape == (k,) and len(set(keep.tolist())) == k
        assert (np.diff(keep) > 0).all() and keep.min() >= 0 and keep.max() < 500
        assert np.array_equal(keep, reduce_memory(touch, capacity=k, seed=0))
    assert not np.array_equal(
        reduce_memory(touch, capacity=25, seed=0), reduce_memory(touch, capacity=25, seed=1)
    )
    assert np.array_equal(reduce_memory(touch[:10], capacity=25, seed=0), np.arange(10))
    # duplicates: clusters still get distinct rows
    dup = np.repeat(touch[:3], 20, axis=0)
    keep = reduce_memory(dup, capacity=10, seed=0)
    assert len(set(keep.tolist())) == 10
    with pytest.raises(ValueError, match="capacity"):
        reduce_memory(touch, capacity=0, seed=0)


def test_reduced_recall_answers_with_a_kept_posture():
    rest = np.zeros(6)
    mem = TouchMemory(30, rest)
    touch = _unit_rows(300, seed=2)
    posture = np.random.default_rng(3).random((300, 6))
    for t, p in zip(touch, posture, strict=True):
        assert mem.add(t * 3.0, p)
    assert len(mem) == 300 and not mem.add(touch[0], posture[-1])  # held still: skipped
    keep = mem.reduce(25, seed=0)
    kept = {tuple(posture[i]) for i in keep}
    for target in _unit_rows(20, seed=4):
        c = mem.recall(target, max_steps=100, pace=0.24, settle=10, capacity=25)
        assert tuple(c[0]) in kept
        cos = touch[keep] @ target
        assert np.array_equal(c[0], posture[keep[int(np.argmax(cos))]])
        full = mem.recall(target, max_steps=100, pace=0.24, settle=10)
        assert np.array_equal(full[0], posture[int(np.argmax(touch @ target))])
    # a memory rebuilt from its arrays answers the same
    other = TouchMemory(30, rest)
    other.load(mem.touch, mem.posture)
    t = _unit_rows(1, seed=9)[0]
    assert np.array_equal(
        other.recall(t, max_steps=50, pace=0.24, settle=10, capacity=25),
        mem.recall(t, max_steps=50, pace=0.24, settle=10, capacity=25),
    )


def test_resolution_memory_keeps_one_row_per_near_duplicate():
    mem = TouchMemory(30, np.zeros(6), resolution=0.99)
    t = _unit_rows(1)[0]
    assert mem.add(t, np.zeros(6))
    assert not mem.add(t * 2.0, np.ones(6))  # same direction, same peak: already represented
    other = np.roll(t, 7)
    assert mem.add(other, np.ones(6))
    rebuilt = TouchMemory(30, np.zeros(6), resolution=0.99)
    rebuilt.load(mem.touch, mem.posture)
    assert not rebuilt.add(t, np.full(6, 2.0)) and len(rebuilt) == 2
