"""The self-touch benchmark v2 (docs/benchmark.md, "Version 2"): targets in outcome space,
per-hand scoring, development and test sets."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import mjgoals
from mjgoals.benchmark.choose import evaluate_for, targets_for
from mjgoals.benchmark.criterion import cosine_similarity
from mjgoals.benchmark.evaluate_v2 import (
    evaluate_v2,
    nearest_recall,
    random_memory,
    random_memory_curve,
)
from mjgoals.benchmark.geometry import chain_self_intersects, chains_self_intersect
from mjgoals.benchmark.surface import PlanarSurface
from mjgoals.benchmark.targets_v2 import (
    ARRAYS,
    PAIR_SEED_OFFSET,
    SEED_RANGES,
    VERSION,
    generate_targets_v2,
    load_targets_v2,
    read_targets_v2,
    save_targets_v2,
)
from mjgoals.body import get_body
from mjgoals.config import ConfigError, load_config


@pytest.fixture(scope="module")
def dev():
    return load_targets_v2("dev")


@pytest.fixture(scope="module")
def test_set():
    return load_targets_v2("test")


@pytest.fixture(scope="module")
def kin_env():
    return mjgoals.load("kinematic")


def _oracle(ts):
    table = {ts.touch[i].tobytes(): ts.posture[i] for i in range(len(ts))}
    return lambda q: table[q.tobytes()]


def test_shipped_sets_are_version_2_and_described(dev, test_set):
    for name, ts in (("dev", dev), ("test", test_set)):
        assert ts.meta["version"] == VERSION == 2 and ts.meta["set"] == name
        k = ts.hands.sum(axis=1)
        assert len(ts) > 200 and (k == 1).sum() > 120 and (k == 2).sum() == 100
        # every body part a hand can feel has one-hand targets of that hand, rare cells too
        counts = ts.meta["counts"]["single"]
        assert counts["left_hand"]["right_hand"] > 5 and counts["right_hand"]["left_hand"] > 5
        assert counts["left_hand"]["left_hand"] == 0  # a hand cannot feel its own distal link
        assert ts.meta["ceiling"]["kinematic"] == 1.0
        assert 0.0 < ts.ceiling()["pooled"] < ts.ceiling()["rest"] <= 1.0
        assert ts.starts.shape == (4, 6)


def test_targets_regenerate_deterministically_cell_by_cell(dev):
    """A cell's result depends only on its seed (and the set's pool): regenerating a few
    one-hand cells and the first two-hand cells twice gives the same bytes, and the same cells
    (hands, location, body part) as the shipped rows. The shipped postures themselves are
    reproduced bit for bit only on the CPU that made them: scipy's least squares runs on the
    machine's BLAS / LAPACK kernels, and on another CPU a cell can land on another valid
    solution (docs/benchmark.md, "Seeds"), so the shipped files are the benchmark."""
    sel = {"single_cells": slice(29, 134, 58), "n_pairs": 1, "reach": False}
    part = generate_targets_v2("dev", **sel)
    again = generate_targets_v2("dev", **sel)
    assert len(part) == len(again) == 3
    for k in ("posture", "touch", "hand_touch", "hands", "location", "part", "side", "seed"):
        assert getattr(part, k).tobytes() == getattr(again, k).tobytes(), k
    for i in range(len(part)):
        j = int(np.flatnonzero(dev.seed == part.seed[i])[0])
        for k in ("hands", "location", "part"):
            assert getattr(part, k)[i].tobytes() == getattr(dev, k)[j].tobytes(), (k, i)
    assert part.starts.tobytes() == dev.starts.tobytes()


def test_save_and_read_round_trip_bytes(tmp_path, dev):
    npz, js = save_targets_v2(dev, tmp_path / "copy")
    back = read_targets_v2(npz)
    for k in ARRAYS:
        assert getattr(back, k).tobytes() == getattr(dev, k).tobytes()
    # writing what was read gives the same files again
    npz2, js2 = save_targets_v2(back, tmp_path / "again")
    assert npz2.read_bytes() == npz.read_bytes() and js2.read_text() == js.read_text()


def test_every_target_posture_reproduces_its_touch_kinematically(dev, test_set, kin_env):
    tm = get_body().touch_model()
    for ts in (dev, test_set):
        for i in range(len(ts)):
            touch = kin_env.task.fast_step(kin_env.physics, ts.posture[i])
            sens, hands = kin_env.physics.fast_positions()
            terms = tm.hand_terms(sens, hands)
            assert np.allclose(touch, ts.touch[i], atol=1e-12)
            assert np.allclose(terms[ts.hands[i]], ts.hand_touch[i][ts.hands[i]], atol=1e-12)
            assert not terms[~ts.hands[i]].any()  # the other hand touches nothing
            assert not chain_self_intersects(get_body().forward_kinematics(ts.posture[i]))
        res = evaluate_v2(_oracle(ts), env=kin_env, targets=ts)
        assert res.success.all() and res.blind.all() and res.success_rate == 1.0


def test_targets_put_the_named_hand_at_their_location(dev):
    body = get_body()
    surf = PlanarSurface.of(body, body.touch_model())
    for i in range(0, len(dev), 7):
        sens, hands = surf.positions(dev.posture[i])
        assert np.allclose(sens, body.sensor_positions(dev.posture[i]), atol=1e-12)
        for h in np.flatnonzero(dev.hands[i]):
            p, nrm = surf.point(sens, dev.location[i, h])
            goal = p + dev.side[i, h] * dev.meta["generation"]["standoff"] * nrm
            assert np.linalg.norm(hands[h] - goal) < 1e-5


def test_dev_and_test_share_no_seed_location_or_target(dev, test_set):
    lo, hi = SEED_RANGES["dev"]
    assert ((dev.seed >= lo) & (dev.seed < hi)).all()
    lo, hi = SEED_RANGES["test"]
    assert ((test_set.seed >= lo) & (test_set.seed < hi)).all()
    assert set(dev.seed.tolist()).isdisjoint(test_set.seed.tolist())
    assert dev.meta["seed_range"] == [0, 1000] and test_set.meta["seed_range"] == [1000, 2000]
    locs_dev = set(np.round(dev.location[dev.location >= 0], 9).tolist())
    locs_test = set(np.round(test_set.location[test_set.location >= 0], 9).tolist())
    assert locs_dev.isdisjoint(locs_test)
    rows = {r.tobytes() for r in dev.posture} | {r.tobytes() for r in dev.touch}
    assert not any(r.tobytes() in rows for r in test_set.posture)
    assert not any(r.tobytes() in rows for r in test_set.touch)
    assert dev.starts.tobytes() != test_set.starts.tobytes()
    assert (test_set.seed[test_set.hands.sum(axis=1) == 2] >= 1000 + PAIR_SEED_OFFSET).all()


def test_per_hand_scoring_refuses_the_wrong_hand(dev, kin_env):
    """A left-hand target answered by the right hand touching the same place: the hand-blind
    criterion passes, the per-hand one does not."""
    single = dev.hands.sum(axis=1) == 1
    left = np.flatnonzero(single & dev.hands[:, 0])
    right = np.flatnonzero(single & dev.hands[:, 1])
    pairs = [
        (i, j)
        for i in left
        for j in right
        if abs(dev.location[i, 0] - dev.location[j, 1]) < 1e-9
        and cosine_similarity(dev.touch[j], dev.touch[i])[0] >= 0.95
    ]
    assert len(pairs) >= 5
    i, j = pairs[0]
    sub = dev.subset([i])
    res = evaluate_v2(lambda q: dev.posture[j], env=kin_env, targets=sub, starts="rest")
    assert res.blind.all() and not res.success.any()
    res = evaluate_v2(lambda q: dev.posture[i], env=kin_env, targets=sub, starts="rest")
    assert res.blind.all() and res.success.all()
    # a two-hand target needs both hands: one hand's posture alone fails
    torso = dev.meta["body_parts"].index("torso")
    two = int(np.flatnonzero((dev.hands.sum(axis=1) == 2) & (dev.part[:, 0] == torso))[0])
    half = dev.posture[two].copy()
    half[3:] = 0.0  # the right arm back at rest
    res = evaluate_v2(lambda q: half, env=kin_env, targets=dev.subset([two]), starts="rest")
    assert not res.success.any() and res.cosine[0, 0, 0] >= 0.9


def test_kinematic_outcome_does_not_depend_on_the_start(dev):
    env = mjgoals.load("kinematic")
    tm = get_body().touch_model()
    for i in range(0, len(dev), 23):
        outs = []
        for start in [np.zeros(6), *dev.starts]:
            env.reset()
            env.physics.set_posture(start)
            touch = env.task.fast_step(env.physics, dev.posture[i]).copy()
            outs.append((touch, tm.hand_terms(*env.physics.fast_positions())))
        assert all(np.array_equal(o[0], outs[0][0]) for o in outs)
        assert all(np.array_equal(o[1], outs[0][1]) for o in outs)


def test_physics_evaluation_scores_starts_and_the_ceiling_is_the_oracle(dev):
    """Commanding each target's posture from rest in physics reproduces exactly the targets
    the set marks reachable from rest (the ceiling)."""
    sub = dev.subset(list(range(0, len(dev), 15)))
    env = mjgoals.load("physics")
    table = {sub.touch[i].tobytes(): sub.posture[i] for i in range(len(sub))}
    res = evaluate_v2(
        lambda q: np.repeat(table[q.tobytes()][None, :], 40, axis=0),
        env=env,
        targets=sub,
        starts="rest",
    )
    assert np.array_equal(res.success[0], sub.reach[:, 0])
    assert res.origins == ("rest",) and res.rates("ceiling")["rest"] == sub.reach[:, 0].mean()


def test_random_memory_curve_is_monotone_and_below_one(dev, kin_env):
    curve = random_memory_curve(dev, sizes=(30, 300, 3000), seed=5)
    for q in ("touch_query", "hands_query"):
        s = curve[q]["success"]
        assert s[0] <= s[1] <= s[2] < 0.9, curve
    # per hand is harder than hand-blind for a memory asked by touch alone
    assert curve["touch_query"]["success"][2] < curve["touch_query"]["blind"][2]
    # the closed-form curve is what evaluate_v2 measures
    mem = random_memory(300, seed=5)
    for q in ("touch", "hands"):
        res = evaluate_v2(nearest_recall(mem, query=q), env=kin_env, targets=dev, query=q)
        assert res.success_rate == curve[f"{q}_query"]["success"][1]
        assert res.rates("blind")["rest"] == curve[f"{q}_query"]["blind"][1]


def _write_bad(tmp_path, dev, **changes):
    arrays = dev.arrays()
    arrays.update(changes)
    arrays = {k: v for k, v in arrays.items() if v is not None}
    shutil.copy(
        Path(mjgoals.benchmark.__path__[0]) / "selftouch_v2_dev.json", tmp_path / "bad.json"
    )
    np.savez(tmp_path / "bad.npz", **arrays)
    return tmp_path / "bad.npz"


@pytest.mark.parametrize(
    "change, message",
    [
        ({"posture": None}, "missing array 'posture'"),
        ({"hands": "int"}, "hands has dtype"),
        ({"touch": "nan"}, "non-finite values in touch"),
        ({"touch": "nudge"}, "do not match the digest"),
        ({"reach": "short"}, "reach must be"),
        ({"extra": np.zeros(3)}, "unexpected arrays"),
        ({"side": "zero"}, "side must be"),
    ],
)
def test_reader_refuses_malformed_data_in_one_line(tmp_path, dev, change, message):
    ((key, val),) = change.items()
    if isinstance(val, str):
        a = getattr(dev, key).copy()
        if val == "int":
            a = a.astype(np.int64)
        elif val == "nan":
            a[0, 0] = np.nan
        elif val == "nudge":
            a[0, 0] += 1e-9
        elif val == "short":
            a = a[:, :2]
        elif val == "zero":
            a[0] = 0
        val = a
    path = _write_bad(tmp_path, dev, **{key: val})
    with pytest.raises(ValueError, match=message) as e:
        read_targets_v2(path)
    assert "\n" not in str(e.value) and "bad.npz" in str(e.value)


def test_reader_refuses_other_versions_pickles_and_garbage(tmp_path, dev):
    path = _write_bad(tmp_path, dev)
    meta = json.loads((tmp_path / "bad.json").read_text())
    (tmp_path / "bad.json").write_text(json.dumps(dict(meta, version=1)))
    with pytest.raises(ValueError, match="not a version 2 target set"):
        read_targets_v2(path)
    np.savez(tmp_path / "p.npz", posture=np.array([{"a": 1}], dtype=object))
    shutil.copy(tmp_path / "bad.json", tmp_path / "p.json")
    with pytest.raises(ValueError, match="cannot read benchmark targets"):
        read_targets_v2(tmp_path / "p.npz")
    (tmp_path / "g.npz").write_bytes(b"not a zip")
    shutil.copy(tmp_path / "bad.json", tmp_path / "g.json")
    with pytest.raises(ValueError, match="cannot read benchmark targets") as e:
        read_targets_v2(tmp_path / "g.npz")
    assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="unknown benchmark set"):
        load_targets_v2("train")


def test_config_chooses_the_benchmark(dev):
    cfg = load_config(None)
    assert (cfg.benchmark.version, cfg.benchmark.set, cfg.benchmark.starts) == (2, "dev", "all")
    assert len(targets_for(cfg.benchmark)) == len(dev)
    test_cfg = load_config(None, sets=["benchmark.set=test"])
    assert targets_for(test_cfg.benchmark).meta["set"] == "test"
    v1 = load_config(None, sets=["benchmark.version=1"])
    assert len(targets_for(v1.benchmark)) == 100
    for bad in ("benchmark.version=3", "benchmark.set=train", "benchmark.starts=some"):
        with pytest.raises(ConfigError):
            load_config(None, sets=[bad])
    res = evaluate_for(
        _oracle(dev), section=cfg.benchmark, env=mjgoals.load("kinematic"), targets=dev
    )
    assert res.success_rate == 1.0 and res.n_targets == len(dev)


def test_evaluation_refuses_bad_recalls(dev, kin_env):
    sub = dev.subset([0, 1])
    for out, msg in (
        (np.zeros((2, 5)), "shape"),
        (np.full(6, np.nan), "non-finite"),
        (np.zeros((101, 6)), "commands"),
    ):
        with pytest.raises(ValueError, match=msg):
            evaluate_v2(lambda q, out=out: out, env=kin_env, targets=sub)
    with pytest.raises(ValueError, match="unknown query"):
        evaluate_v2(lambda q: np.zeros(6), env=kin_env, targets=sub, query="hand")


def test_vectorised_self_intersection_matches_the_scalar_one():
    body = get_body()
    rng = np.random.default_rng(0)
    p = body.joint_ranges[:, 1] * rng.random((500, 6))
    chains = np.array([body.forward_kinematics(x) for x in p])
    want = np.array([chain_self_intersects(c) for c in chains])
    assert np.array_equal(chains_self_intersect(chains), want) and 0 < want.mean() < 1


def test_mjgoals_evaluate_set_writes_the_v2_breakdown(tmp_path, test_set, capsys):
    from mjgoals.cli import main
    from mjgoals.run.evaluate import BENCHMARK_COLUMNS
    from mjgoals.run.runner import run

    cfg = load_config(sets=["body.mode=kinematic", "run.timesteps=3000", "benchmark.evaluations=0"])
    run(cfg, tmp_path / "r", progress=False)
    rows = (tmp_path / "r" / "benchmark.csv").read_text().splitlines()
    assert rows[1].split(",")[3] == str(len(load_targets_v2("dev")))  # v2 dev by default
    assert main(["evaluate", str(tmp_path / "r"), "--set", "test"]) == 0
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert printed["set"] == "test" and printed["mode"] == "kinematic"
    lines = (tmp_path / "r" / "evaluation-benchmark_test.csv").read_text().splitlines()
    assert tuple(lines[0].split(",")) == BENCHMARK_COLUMNS
    assert [ln.split(",")[0] for ln in lines[1:]] == [
        "rest",
        *(f"start_{k}" for k in range(len(test_set.starts))),
        "pooled",
    ]
    pooled = lines[-1].split(",")
    assert float(pooled[1]) == printed["success"]["pooled"] and pooled[-1] == str(len(test_set))
    assert float(pooled[4]) == 1.0  # the kinematic ceiling
    saved = json.loads((tmp_path / "r" / "evaluation-benchmark_test.json").read_text())
    assert saved["set"] == "test" and saved["n_targets"] == len(test_set)


def test_planar_surface_is_a_surface_and_its_batches_agree(dev):
    from mjgoals.benchmark.surface import Surface, surface_of

    body = get_body()
    surf = surface_of(body, body.touch_model())
    assert isinstance(surf, Surface) and isinstance(surf, PlanarSurface) and surf.n_hands == 2
    p = dev.posture[:20]
    sens, hands = surf.batch_positions(p)
    for k in range(p.shape[0]):
        s1, h1 = surf.positions(p[k])
        assert np.array_equal(sens[k], s1) and np.array_equal(hands[k], h1)
    x = 12.5
    dist, sides = surf.batch_goal_distance(sens, hands, 0, x, 0.1)
    for k in range(p.shape[0]):
        pt, nrm = surf.point(sens[k], x)
        for j, side in enumerate(sides):
            assert np.isclose(dist[j, k], np.linalg.norm(hands[k, 0] - (pt + side * 0.1 * nrm)))
    assert not surf.batch_self_intersects(dev.posture).any()
    assert list(surf.locations(0, resolution=3, phase=0.0))[:3] == [7.0, 7 + 1 / 3, 7 + 2 / 3]
    assert surf.locations(1, resolution=3, phase=0.0)[-1] == 22.0
