"""The self-touch benchmark: targets, match criterion, evaluation of a recall, coverage."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

import mjgoals
from mjgoals.benchmark import (
    REGIONS,
    CoverageCounter,
    chain_self_intersects,
    cosine_similarity,
    coverage_from_stream,
    evaluate,
    hand_touch,
    load_targets,
    matches,
    posture_hand_touch,
    random_posture_match_rate,
    read_targets,
    save_targets,
)
from mjgoals.benchmark.geometry import segments_intersect
from mjgoals.benchmark.targets import sensor_regions
from mjgoals.body.model import JOINT_RANGES, REST_POSTURE, forward_kinematics
from mjgoals.compare.rundata import coverage_from_run
from mjgoals.config import load_config, to_toml
from mjgoals.errors import UserError

ROOT = Path(__file__).resolve().parents[1]


def _script(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def targets():
    return load_targets()


@pytest.fixture(scope="module")
def kin_env():
    return mjgoals.load("kinematic")


def _own_posture_recall(ts, repeat=1):
    it = iter(range(len(ts)))
    return lambda touch: np.repeat(ts.posture[next(it)][None], repeat, axis=0)


# ----------------------------------------------------------------------------- targets
def test_targets_are_deterministic(targets):
    regenerated = _script("make_benchmark").build()
    for name, a in targets.arrays().items():
        b = getattr(regenerated, name)
        assert a.shape == b.shape, name
        assert np.allclose(a, b, rtol=0, atol=1e-12), name
    assert json.loads(json.dumps(regenerated.meta)) == targets.meta


def test_target_set_covers_each_hand_and_region(targets):
    assert 90 <= len(targets) <= 110
    meta = targets.meta
    assert meta["version"] == "selftouch_v1" and meta["n_targets"] == len(targets)
    # every (hand, peak sensor) cell found reachable has at least one target
    for h, hand in enumerate(("left", "right")):
        peaks = set(targets.peak[targets.hand == h].tolist())
        assert peaks == set(meta["cells_reachable"][hand])
        # a hand feels every sensor but the gap (7) next to it: all 23 are reachable
        assert len(peaks) == 23
    counts = targets.counts()
    assert counts["left"]["torso"] > 0 and counts["right"]["torso"] > 0
    assert counts["left"]["left_distal"] == 0  # the left hand cannot feel its own forearm
    assert sum(sum(c.values()) for c in counts.values()) == len(targets)
    assert np.array_equal(targets.region, sensor_regions()[targets.peak])
    assert len(REGIONS) == 7


def test_each_target_is_a_clean_one_hand_touch(targets, kin_env):
    tm = kin_env.task.touch_model
    for i in range(len(targets)):
        p = targets.posture[i]
        assert (p >= JOINT_RANGES[:, 0]).all() and (p <= JOINT_RANGES[:, 1]).all()
        assert not chain_self_intersects(forward_kinematics(p))
        per_hand = posture_hand_touch(p, tm)
        h = targets.hand[i]
        assert per_hand[h].any() and not per_hand[1 - h].any()
        assert int(np.argmax(per_hand[h])) == targets.peak[i]
        assert np.allclose(per_hand.sum(axis=0), targets.touch[i], atol=1e-9)


def test_targets_file_round_trip_and_errors(targets, tmp_path):
    npz, js = save_targets(targets, tmp_path / "t")
    back = read_targets(npz)
    assert np.array_equal(back.touch, targets.touch) and back.meta == targets.meta
    js.unlink()
    with pytest.raises(ValueError, match="cannot read benchmark targets"):
        read_targets(npz)
    with pytest.raises(ValueError, match="unknown benchmark version"):
        load_targets("selftouch_v0")


# ----------------------------------------------------------------------------- criterion
def test_criterion_in_touch_space(targets):
    t = targets.touch[0]
    assert matches(t, t) and matches(3.0 * t, t)  # amplitude is ignored
    assert not matches(np.zeros_like(t), t)
    shifted = np.roll(t, 2)
    assert not matches(shifted, t)  # two sensors along the body is another place
    c = cosine_similarity(targets.touch, targets.touch)
    assert c.shape == (len(targets), len(targets)) and np.allclose(np.diag(c), 1.0)
    with pytest.raises(ValueError, match="sensors"):
        cosine_similarity(np.ones(5), t)


def test_false_positive_rate_is_low(targets):
    fp = random_posture_match_rate(targets, n_postures=4000, seed=2)
    assert 0.0 < fp["pair_rate"] < 0.03  # not vacuous, and random postures usually fail
    assert fp["worst_target_rate"] < 0.1
    assert fp["touching_rate"] > 0.2  # touch is frequent on this body
    shipped = targets.meta["false_positive"]
    assert shipped["n_postures"] == 20000 and shipped["pair_rate"] < 0.03


# ----------------------------------------------------------------------------- evaluate
def test_own_generating_posture_passes_in_kinematic_mode(targets, kin_env):
    res = evaluate(_own_posture_recall(targets), env=kin_env, targets=targets)
    assert res.success.all() and (res.steps == 1).all()
    assert res.success_rate == 1.0 and np.allclose(res.final_cosine, 1.0)
    d = res.to_dict()
    assert d["by_hand"] == {"left": 1.0, "right": 1.0} and d["rule"] == "final"


def test_physics_mode_holds_generating_postures(targets):
    env = mjgoals.load("physics")
    task, physics = env.task, env.physics
    held = 0
    for i in range(len(targets)):
        env.reset()
        physics.set_posture(targets.posture[i])
        for _ in range(20):
            touch = task.fast_step(physics, targets.posture[i])
        held += matches(touch, targets.touch[i])
    # measured: all 100 held; from rest, a direct command for 20 steps ends in 25 with the
    # rate-limited servo (hands blocked by links on the way; docs/benchmark.md)
    assert held >= 0.95 * len(targets)
    res = evaluate(_own_posture_recall(targets, 20), env=env, targets=targets, max_steps=20)
    print(f"physics: {held} held, {res.success.sum()} reached from rest by direct command")
    assert 0.15 <= res.success_rate < 1.0


def test_random_recall_usually_fails(targets, kin_env):
    lo, hi = JOINT_RANGES[:, 0], JOINT_RANGES[:, 1]
    rng = np.random.default_rng(3)
    res = evaluate(lambda t: lo + (hi - lo) * rng.random((100, 6)), env=kin_env, targets=targets)
    assert res.success_rate <= 0.1
    # under the "any step" rule the same sweep reaches many targets: why "final" is the default
    rng = np.random.default_rng(3)
    res_any = evaluate(
        lambda t: lo + (hi - lo) * rng.random((100, 6)), env=kin_env, targets=targets, rule="any"
    )
    assert res_any.success_rate > 0.3
    assert (res_any.steps[res_any.success] >= 1).all()


def test_evaluate_rejects_bad_commands(targets, kin_env):
    sub = type(targets)(**targets.arrays(), meta={})
    with pytest.raises(ValueError, match=r"expected \(T, 6\)"):
        evaluate(lambda t: np.zeros((3, 5)), env=kin_env, targets=sub)
    with pytest.raises(ValueError, match="expected 1..10"):
        evaluate(lambda t: np.zeros((11, 6)), env=kin_env, targets=sub, max_steps=10)
    with pytest.raises(ValueError, match="non-finite"):
        evaluate(lambda t: np.full((2, 6), np.nan), env=kin_env, targets=sub)
    with pytest.raises(ValueError, match="unknown success rule"):
        evaluate(lambda t: np.zeros(6), env=kin_env, targets=sub, rule="best")
    res = evaluate(lambda t: REST_POSTURE, env=kin_env, targets=sub)  # (6,) is T = 1
    assert res.success_rate == 0.0 and (res.n_commands == 1).all()


# ----------------------------------------------------------------------------- geometry
def test_self_intersection():
    assert not segments_intersect((0, 0), (1, 0), (0, 1), (1, 1))
    assert segments_intersect((0, 0), (1, 1), (0, 1), (1, 0))
    assert segments_intersect((0, 0), (1, 0), (0.5, 0), (0.5, 1))  # endpoint on a segment
    assert not chain_self_intersects(forward_kinematics(REST_POSTURE))
    # right shoulder up 90 deg, elbow folded back toward the torso: the arm crosses the torso
    assert chain_self_intersects(forward_kinematics([0, 0, 0, np.pi / 2, np.pi * 0.9, 0.0]))
    with pytest.raises(ValueError):
        chain_self_intersects(np.zeros((7, 2)))


def test_hand_touch_adds_up_to_the_observation(kin_env):
    task, physics = kin_env.task, kin_env.physics
    rng = np.random.default_rng(0)
    lo, hi = JOINT_RANGES[:, 0], JOINT_RANGES[:, 1]
    seen = 0
    for p in lo + (hi - lo) * rng.random((300, 6)):
        touch = task.fast_step(physics, p).copy()
        sens, hands = physics.fast_positions()
        per_hand = hand_touch(sens, hands, task.touch_model)
        assert np.allclose(per_hand.sum(axis=0), touch, atol=1e-12)
        assert np.allclose(posture_hand_touch(p, task.touch_model), per_hand, atol=1e-9)
        seen += touch.any()
    assert seen > 50
    with pytest.raises(ValueError, match="hand_xy"):
        hand_touch(np.zeros((30, 2)), np.zeros(2), task.touch_model)
    with pytest.raises(ValueError, match="non-finite"):
        hand_touch(np.full((30, 2), np.nan), np.zeros((2, 2)), task.touch_model)


# ----------------------------------------------------------------------------- coverage
def test_coverage_on_a_synthetic_stream(targets):
    left = np.flatnonzero(targets.hand == 0)[:3]
    right = np.flatnonzero(targets.hand == 1)[:2]
    stream = np.vstack([REST_POSTURE, targets.posture[left], targets.posture[right]])
    cov = coverage_from_stream(stream)
    assert set(cov) == {"left", "right"} and cov["left"].shape == (30,)
    for i in left:
        assert cov["left"][targets.peak[i]]
    for i in right:
        assert cov["right"][targets.peak[i]]
    # the sensors counted are near the peaks only, not the bumps' tails
    assert cov["left"].sum() <= 4 * len(left) and cov["right"].sum() <= 4 * len(right)
    # only the left-hand postures: the right hand touched nothing
    assert not coverage_from_stream(targets.posture[left])["right"].any()
    assert not any(v.any() for v in coverage_from_stream(REST_POSTURE[None]).values())
    # with the observed touch given, untouched steps are skipped but the result is the same
    touches = np.vstack([np.zeros(30), targets.touch[left], targets.touch[right]])
    same = coverage_from_stream(stream, touches=touches)
    assert all(np.array_equal(same[h], cov[h]) for h in cov)
    counter = CoverageCounter()
    for p in stream:
        counter.update(p)
    assert counter.steps == len(stream) and np.array_equal(counter.covered()["left"], cov["left"])
    with pytest.raises(ValueError, match="postures must be"):
        coverage_from_stream(np.zeros((3, 5)))
    with pytest.raises(ValueError, match="touches must be"):
        coverage_from_stream(stream, touches=np.zeros((2, 30)))
    with pytest.raises(ValueError, match="posture must be"):
        counter.update([np.nan] * 6)


def _fake_run(path, postures):
    path.mkdir()
    (path / "config.toml").write_text(to_toml(load_config(sets=["body.mode=kinematic"])))
    m = len(postures)
    np.savez(
        path / "matches.npz",
        timestep=np.arange(m),
        trial=np.arange(m),
        goal=np.zeros(m, dtype=np.int64),
        touch=np.zeros((m, 30)),
        posture=np.asarray(postures),
        chain=np.array([forward_kinematics(p) for p in postures]).reshape(m, 8, 2),
        psi=np.zeros((m, 25)),
    )
    return path


def test_coverage_from_run(targets, tmp_path):
    postures = targets.posture[:6]
    run = _fake_run(tmp_path / "run", postures)
    cov = coverage_from_run(run)
    expected = coverage_from_stream(postures)
    assert all(np.array_equal(cov[h], expected[h]) for h in ("left", "right"))
    counts = np.zeros((2, 30), dtype=np.int64)
    counts[1, 4] = 7
    np.savez(run / "coverage.npz", counts=counts)
    logged = coverage_from_run(run)
    assert logged["right"].sum() == 1 and logged["right"][4] and not logged["left"].any()
    assert np.array_equal(coverage_from_run(run, source="matches")["left"], expected["left"])
    np.savez(run / "coverage.npz", counts=np.zeros(3))
    with pytest.raises(UserError, match="counts is float64, the format says int64"):
        coverage_from_run(run)
    with pytest.raises(UserError, match="not found"):
        coverage_from_run(tmp_path / "nope")
    with pytest.raises(ValueError, match="unknown coverage source"):
        coverage_from_run(run, source="all")


# ----------------------------------------------------------------------------- a learnt agent
def test_agent_adapter_on_a_short_run(targets, kin_env, tmp_path):
    from mjgoals.run.checkpoint import load_agent
    from mjgoals.run.runner import run

    cfg = load_config(sets=["body.mode=kinematic", "run.timesteps=20000", "run.seed=1"])
    run(cfg, tmp_path / "r", progress=False)
    adapter = _script("benchmark_agent")
    agent = load_agent(tmp_path / "r")
    sub = type(targets)(**{k: v[::10] for k, v in targets.arrays().items()}, meta={})
    recall = adapter.make_recall(cfg, agent, 50)
    for t in sub.touch:
        c = recall(t)
        assert c.ndim == 2 and c.shape[1] == 6 and 1 <= len(c) <= 50
        assert np.isfinite(c).all()
    res = evaluate(recall, env=kin_env, targets=sub, max_steps=50)
    assert 0.0 <= res.success_rate <= 1.0 and len(recall.goals) == 2 * len(sub)
    # the goal chosen for a target is the SOM winner on the target's retina image
    g = agent.goal_for_touch(sub.touch[0])
    x = agent.retina_image(sub.touch[0])
    W = agent.som_weights
    y = W @ (x / np.linalg.norm(x)) - 0.5 * (W**2).sum(axis=1)
    assert g == int(np.argmax(y))
