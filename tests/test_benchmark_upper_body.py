"""The self-touch benchmark v2 on the upper body: its surface, its shipped sets, per-hand
scoring, and the runner / config wiring (docs/benchmark.md, "Version 2 on the upper body")."""

import dataclasses
import hashlib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from mjgoals.benchmark import evaluate_v2, load_targets_v2
from mjgoals.benchmark.choose import has_benchmark, targets_for
from mjgoals.benchmark.skin_surface import UpperBodySurface
from mjgoals.benchmark.skin_targets import solve_cell
from mjgoals.body import get_body
from mjgoals.body.upper_body.skin import capsule_signed_distance
from mjgoals.compare.rundata import read_benchmark
from mjgoals.config import ConfigError, from_dict, load_config, to_dict
from mjgoals.run.runner import run

PACKAGE = Path(__file__).resolve().parents[1] / "mjgoals" / "benchmark"


@pytest.fixture(scope="module")
def body():
    return get_body("upper-body")


@pytest.fixture(scope="module")
def surf(body):
    return UpperBodySurface.of(body, body.touch_model())


@pytest.fixture(scope="module")
def dev():
    return load_targets_v2("dev", body="upper-body")


@pytest.fixture(scope="module")
def test_set():
    return load_targets_v2("test", body="upper-body")


def _posture_recall(ts):
    """recall(touch) -> the posture of the target with that touch (an oracle)."""
    table = {ts.touch[i].tobytes(): ts.posture[i] for i in range(len(ts))}
    return lambda q: table[np.asarray(q, dtype=np.float64).tobytes()][None, :]


def test_points_lie_on_the_skin_and_normals_point_outward(body, surf):
    g = body.touch_model().kinematic.geometry
    m = body.skin_model
    import mujoco

    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    lo, hi = body.joint_ranges.T
    for _ in range(3):
        theta = rng.uniform(lo, hi)
        d.qpos[surf.kin[2]] = theta
        mujoco.mj_kinematics(m, d)
        g.update(d)
        sens, _ = surf.positions(theta)
        skin = g.skin
        for i in range(0, surf.n_locations, 5):
            p, nrm = surf.point(sens, float(i))
            k = surf.point_part[i]
            gi = np.searchsorted(g.skin_start, np.flatnonzero(skin.part == k)[0], side="right")
            a, b = g.seg[gi - 1]
            r = g.radius[gi - 1]
            # on the surface, and a step along the normal goes out of the part, not in
            assert abs(capsule_signed_distance(p[None], a, b, r)[0]) < 1e-9
            assert capsule_signed_distance((p + 0.005 * nrm)[None], a, b, r)[0] > 0.0049
            assert abs(np.linalg.norm(nrm) - 1.0) < 1e-12
    # finer than a taxel: taxels and the midpoints between them
    assert surf.n_locations > 2 * body.n_sensors
    assert surf.is_taxel.sum() == body.n_sensors


def test_a_hand_feels_neither_its_own_arm_nor_the_other_hand_alone(body, surf):
    parts = list(body.body_parts)
    for h, side in enumerate(("left", "right")):
        other = "right" if side == "left" else "left"
        felt = {parts[k] for k in np.flatnonzero(surf.felt_parts[h])}
        assert f"{side}_hand" not in felt and f"{side}_forearm" not in felt
        assert f"{other}_hand" not in felt
        assert {"face", "head", "chest", "belly", f"{other}_forearm"} <= felt


def test_dev_and_test_share_no_location(surf, dev, test_set):
    for h in range(2):
        a = set(surf.locations(h, phase=0.0).tolist())
        b = set(surf.locations(h, phase=0.5).tolist())
        assert a and b and not a & b
        used_dev = set(dev.location[dev.hands[:, h], h].tolist())
        used_test = set(test_set.location[test_set.hands[:, h], h].tolist())
        assert used_dev <= a and used_test <= b


def test_set_sizes_and_balance(dev, test_set):
    for ts in (dev, test_set):
        assert 120 <= len(ts) <= 320
        assert ts.meta["body"]["name"] == "upper-body"
        single = ts.hands.sum(axis=1) == 1
        assert 50 <= (~single).sum() <= 100
        assert single.sum() >= 75  # arm skin included (75-81 in the shipped sets)
        for h in range(2):
            per_part = np.bincount(ts.part[single & ts.hands[:, h], h], minlength=12)
            assert per_part.max() <= ts.meta["generation"]["per_part"]


@pytest.mark.parametrize("name", ["dev", "test"])
def test_each_target_posture_reproduces_its_touch_in_kinematic_mode(body, name):
    ts = load_targets_v2(name, body="upper-body")
    env = body.environment("kinematic")
    res = evaluate_v2(_posture_recall(ts), env=env, targets=ts, starts="rest")
    assert res.success.all() and res.blind.all()  # the kinematic ceiling is 1


def test_a_target_answered_by_the_wrong_hand_fails_per_hand(body, dev):
    # the same touch asked of the other hand: hand-blind it matches, per hand it does not
    i = int(np.flatnonzero(dev.hands[:, 0] & ~dev.hands[:, 1])[0])
    one = dev.subset([i])
    a = one.arrays()
    swapped = dict(a)
    for k in ("hands", "hand_touch", "location", "part", "side"):
        swapped[k] = a[k][:, ::-1].copy()
    env = body.environment("kinematic")
    for arrays, per_hand in ((a, True), (swapped, False)):
        ts = dataclasses.replace(one, **arrays)
        res = evaluate_v2(_posture_recall(ts), env=env, targets=ts, starts="rest")
        assert bool(res.success[0, 0]) is per_hand
        assert bool(res.blind[0, 0])


def test_arm_skin_has_one_hand_cells(body, dev, test_set):
    # the other arm moves in the one-hand solver, so its upper arm and forearm are presented
    # to the touching hand (with the other arm at rest they had no cell)
    parts = list(body.body_parts)
    arm = [
        parts.index(n)
        for n in ("left_upper_arm", "left_forearm", "right_upper_arm", "right_forearm")
    ]
    for ts in (dev, test_set):
        single = ts.hands.sum(axis=1) == 1
        for h, other in enumerate(("right", "left")):
            on = ts.part[single & ts.hands[:, h], h]
            assert np.isin(on, arm).sum() >= 4
            assert np.isin(on, [parts.index(f"{other}_forearm")]).any()
            # the other arm is not at rest in the arm cells
            rows = np.flatnonzero(single & ts.hands[:, h])[np.isin(on, arm)]
            oj = [k for k, n in enumerate(body.joint_names) if n.startswith(other)]
            rest = np.asarray(body.rest_posture)[oj]
            assert all(not np.allclose(ts.posture[i, oj], rest) for i in rows)


def test_no_location_is_skipped(surf, dev, test_set):
    # a (hand, part) short of per_part solved cells tried every location it had, up to
    # max_part_tries: none is skipped for want of a pool posture near it
    from mjgoals.benchmark.skin_targets import cell_order

    for name, ts in (("dev", dev), ("test", test_set)):
        g = ts.meta["generation"]
        order = cell_order(surf, name)
        names = ts.meta["body_parts"]
        for (h, k), locs in order.items():
            solved, tried = ts.meta["single_cells_by_hand_part"][
                f"{ts.meta['hands'][h]}/{names[k]}"
            ]
            if solved < g["per_part"]:
                assert tried == min(len(locs), g["max_part_tries"])


def test_regenerating_one_cell_is_deterministic(dev):
    i = int(np.flatnonzero(dev.hands.sum(axis=1) == 1)[0])
    h = int(np.flatnonzero(dev.hands[i])[0])
    cell = [(h, float(dev.location[i, h]))]
    theta = solve_cell("dev", cell, int(dev.seed[i]))
    again = solve_cell("dev", cell, int(dev.seed[i]))
    # deterministic on this machine; the shipped posture itself is reproduced bit for bit only
    # on the CPU that made the set (scipy's least squares on the machine's BLAS kernels,
    # docs/benchmark.md, "Seeds")
    assert theta is not None and again is not None and theta.tobytes() == again.tobytes()


def test_physics_ceiling_is_recorded(dev, test_set):
    for ts in (dev, test_set):
        assert ts.reach.shape == (len(ts), 1 + len(ts.starts)) and len(ts.starts) == 4
        assert 0.3 < ts.reach.mean() <= 1.0
        assert ts.meta["generation"]["reach_checked"]


def test_version_1_is_refused_on_the_upper_body():
    with pytest.raises(ConfigError, match="benchmark.version = 1 is the planar body's"):
        load_config(sets=["body.name=upper-body", "benchmark.version=1"])
    # a recorded upper-body config without benchmark.version reads as 2 (it never had v1)
    recorded = to_dict(load_config(sets=["body.name=upper-body"]))
    del recorded["benchmark"]["version"]
    assert from_dict(recorded).benchmark.version == 2
    with pytest.raises(ValueError, match="version 1 has no targets on the upper-body body"):
        targets_for(load_config().benchmark.__class__(version=1), body="upper-body")


def test_which_bodies_have_the_benchmark():
    assert has_benchmark(load_config().body)
    assert has_benchmark(load_config(sets=["body.name=upper-body"]).body)
    assert not has_benchmark(SimpleNamespace(name="upper-body", neck=True))


def test_the_runner_writes_benchmark_rows_on_the_upper_body(tmp_path):
    cfg = load_config(
        sets=[
            "body.name=upper-body",
            "body.mode=kinematic",
            "run.timesteps=1000",
            "run.seed=1",
            "benchmark.starts=rest",
        ]
    )
    s = run(cfg, tmp_path / "r", progress=False)
    rows = read_benchmark(tmp_path / "r" / "benchmark.csv")
    assert list(rows["timestep"]) == [1000]
    assert 0.0 <= rows["success_rate"][0] <= 1.0
    assert s["benchmark_success"] == rows["success_rate"][0]


PLANAR_SHA256 = {
    "selftouch_v1.json": "aae0bf229e1d31e1e94fffb0ddfb42eaf176a37eaab729ff563813d01b6ed9cb",
    "selftouch_v1.npz": "1b7cd88a38442e3c03f3b84a2b3101d44fbf01ec3e93f4bb96623f19a2b747f2",
    "selftouch_v2_dev.json": "67918e326fe92cde439f59598b55a18f7c931d35c75bf80fbde097d9e05c8512",
    "selftouch_v2_dev.npz": "1c3707eebcbea9199b6a1948a591bf021bc3c78429f5b1a30b011e7fd269f685",
    "selftouch_v2_test.json": "3edb9cc4ebbc3934ad887c853076732a4989d56cb69367f67e26533282e1c480",
    "selftouch_v2_test.npz": "1de089713fbd33f51fa6ef3ee14505f8d4535e1c883af3fd4fb1bb9cc7dabf1a",
}


def test_the_planar_sets_are_unchanged():
    for name, digest in PLANAR_SHA256.items():
        assert hashlib.sha256((PACKAGE / name).read_bytes()).hexdigest() == digest, name
    assert load_targets_v2("dev").meta["body"]["name"] == "planar"
    with pytest.raises(ValueError, match="no target sets on the nobody body"):
        load_targets_v2("dev", body="nobody")
