"""The 3D upper body on its own: model, skin, touch in both modes, self-collision, kernels."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from mjgoals.body.physics import servo_command
from mjgoals.body.upper_body import kernels, reference
from mjgoals.body.upper_body import model as ub
from mjgoals.body.upper_body.collision import BodyGeometry, can_collide
from mjgoals.body.upper_body.sim import MAX_SERVO_ERROR, UpperBody
from mjgoals.body.upper_body.skin import capsule_signed_distance
from mjgoals.body.upper_body.touch import KinematicTouch, PhysicsTouch


@pytest.fixture(scope="module")
def model():
    return ub.build_model()


@pytest.fixture(scope="module")
def kin():
    return UpperBody("kinematic")


@pytest.fixture(scope="module")
def phy():
    return UpperBody("physics")


def _warnings(data) -> list[int]:
    return [w.number for w in data.warning]


def _random_postures(body, n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(body.ranges[:, 0], body.ranges[:, 1], size=(n, body.model.nu))


def _resting_postures(kin, phy, *, n=10, seed=1):
    """Postures where one hand rests on a part (settled in physics), at most 3 per pair:
    random targets that put exactly one hand 3-20 mm into a part and nothing else within
    1 cm, held for 100 physics steps from there. Returns (settled posture, pair, physics
    touch, target) tuples."""
    g = kin.touch_model.geometry
    rng = np.random.default_rng(seed)
    found, per_pair = [], {}
    for _ in range(20000):
        if len(found) == n:
            break
        q = rng.uniform(kin.ranges[:, 0], kin.ranges[:, 1])
        kin.reset(q)
        pen = np.flatnonzero(g.touch_pair & (g.dist < -0.003) & (g.dist > -0.02))
        if len(pen) != 1 or per_pair.get(pen[0], 0) >= 3:
            continue
        if (np.delete(g.dist, pen) < 0.01).any():
            continue
        phy.reset(q)
        for _ in range(100):
            phy.step(q)
        if phy.collision >= 0 or np.abs(phy.data.qvel).max() > 0.05 or phy.touch.max() < 0.1:
            continue
        per_pair[pen[0]] = per_pair.get(pen[0], 0) + 1
        found.append((phy.posture(), int(pen[0]), phy.touch.copy(), q))
    return found


# ---------------------------------------------------------------- the model


def test_shipped_xml_is_the_default_build(model):
    shipped = mujoco.MjModel.from_xml_path(str(ub.UPPER_BODY_XML))
    for field in (
        "body_pos", "body_quat", "body_gravcomp", "geom_size", "geom_pos", "geom_quat",
        "geom_contype", "geom_conaffinity", "site_pos", "site_quat", "jnt_axis", "jnt_range",
        "dof_armature", "actuator_gainprm", "actuator_biasprm", "actuator_forcerange",
        "actuator_ctrlrange", "exclude_signature", "sensor_objid",
    ):  # fmt: skip
        a, b = getattr(shipped, field), getattr(model, field)
        assert a.shape == b.shape, field
        np.testing.assert_allclose(a, b, atol=1e-5, err_msg=field)  # the XML keeps 6 digits
    assert shipped.opt.timestep == model.opt.timestep == ub.TIMESTEP
    assert [shipped.sensor(i).name for i in range(shipped.nsensor)] == [
        model.sensor(i).name for i in range(model.nsensor)
    ]


def test_joints_ranges_actuators_and_gravity(model):
    names = ub.joint_names()
    assert len(names) == 10 and model.nu == 10 and model.njnt == 10
    assert [model.actuator(a).name for a in range(model.nu)] == list(names)
    for a, name in enumerate(names):
        j = model.actuator_trnid[a, 0]
        assert model.joint(j).name == name
        np.testing.assert_allclose(model.jnt_range[j], ub.joint_ranges()[a])
        np.testing.assert_allclose(model.actuator_ctrlrange[a], ub.joint_ranges()[a])
        assert -model.actuator_biasprm[a, 1] > 0 and model.actuator_biasprm[a, 2] < 0  # kp, kv
        # the torque limit bounds the pull more tightly than the servo's error bound would
        assert model.actuator_forcerange[a, 1] <= -model.actuator_biasprm[a, 1] * MAX_SERVO_ERROR
    # both arms: a 3-axis shoulder (three orthogonal hinges), an elbow, a wrist
    for side in ub.SIDES:
        axes = [model.joint(f"{side}_shoulder_{k}").axis for k in ("flex", "abd", "rot")]
        np.testing.assert_allclose(np.abs(np.array(axes) @ np.array(axes).T), np.eye(3), atol=1e-12)
    np.testing.assert_allclose(model.opt.gravity, [0.0, 0.0, -9.81])
    arm = [model.body(f"{s}_{p}").id for s in ub.SIDES for p in ("upper_arm", "forearm", "hand")]
    assert (model.body_gravcomp[arm] == 1.0).all()  # gravity loads no joint, as in the planar body
    neck = ub.build_model(neck=True)
    assert neck.nu == 12 and [neck.actuator(a).name for a in range(12)] == list(
        ub.joint_names(neck=True)
    )


def test_steps_warning_free_under_random_ctrl():
    m = ub.build_model(neck=True)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    for k in range(3000):  # 6 s, a new random ctrl in ctrlrange every 20 ms
        if k % 10 == 0:
            d.ctrl[:] = rng.uniform(m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1])
        mujoco.mj_step(m, d)
    assert _warnings(d) == [0] * len(d.warning)
    assert np.isfinite(d.qpos).all()


def test_joint_limits_hold_under_random_targets(phy):
    """Physics mode, through the servo: a new uniformly random target every env step, and
    random targets held for 15 steps; no joint more than 0.05 rad outside its range."""
    lo, hi = phy.ranges[:, 0], phy.ranges[:, 1]
    worst = 0.0
    for hold, seed in ((1, 3), (15, 4)):
        phy.reset()
        targets = _random_postures(phy, 1200 // hold, seed)
        for target in np.repeat(targets, hold, axis=0):
            phy.step(target)
            q = phy.posture()
            worst = max(worst, float(np.max(np.maximum(lo - q, q - hi))))
    assert worst <= 0.05, worst
    assert _warnings(phy.data) == [0] * len(phy.data.warning)


def test_collision_pairs_follow_mujocos_filter(model, kin):
    """Every contact MuJoCo finds between body geoms is one of the geometry's pairs, at the
    distance the compiled kernel computes, and the pairs exclude parent and child."""
    g = kin.touch_model.geometry
    names = {
        (model.geom(int(g.geoms[i])).name, model.geom(int(g.geoms[j])).name) for i, j in g.pairs
    }
    assert ("left_hand", "left_forearm") not in names and ("left_forearm", "left_hand") not in names
    assert not can_collide(model, model.geom("chest").id, model.geom("left_upper_arm").id)
    assert can_collide(model, model.geom("belly").id, model.geom("left_hand").id)
    seen = 0
    for q in _random_postures(kin, 300, 5):
        kin.reset(q)
        d = kin.data
        mujoco.mj_collision(kin.model, d)
        pair_of = {frozenset(g.geoms[[i, j]].tolist()): p for p, (i, j) in enumerate(g.pairs)}
        for c in range(d.ncon):
            p = pair_of[frozenset(d.contact.geom[c].tolist())]
            assert g.dist[p] <= 1e-9  # MuJoCo's contact => the pair overlaps
            seen += 1
        for p in range(0, len(g.pairs), 7):
            i, j = g.pairs[p]
            ref = mujoco.mj_geomDistance(kin.model, d, int(g.geoms[i]), int(g.geoms[j]), 1.0, None)
            assert abs(ref - g.dist[p]) < 1e-9 or (g.dist[p] < 0 and ref < 0)
    assert seen > 50


# ---------------------------------------------------------------- skin


def test_skin_covers_every_part_denser_on_hands_and_face(model):
    skin = ub.skin(model)
    counts = skin.counts()
    assert skin.n >= 100 and set(counts) == set(ub.PARTS)
    assert min(counts.values()) >= 10, counts
    names = [model.sensor(i).name for i in range(model.nsensor)]
    assert (
        list(skin.names)
        == names
        == [ub.touch_sensor_name(p, k) for p in ub.PARTS for k in range(counts[p])]
    )
    assert model.sensor_type[0] == mujoco.mjtSensor.mjSENS_USER
    # each taxel on its geom's surface, its normal the outward one, positions in body frames
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    world = reference.taxel_world_ref(d.xpos, d.xmat, skin.body, skin.pos)
    np.testing.assert_allclose(world, d.site_xpos[skin.site], atol=1e-12)
    for k, part in enumerate(ub.PARTS):
        sel = skin.part == k
        a, b, r = ub.geom_segment(model, d, model.geom(ub.PART_BODY[part]).id)
        np.testing.assert_allclose(capsule_signed_distance(world[sel], a, b, r), 0.0, atol=1e-9)
        rot = d.xmat[skin.body[sel]].reshape(-1, 3, 3)
        outward = capsule_signed_distance(
            world[sel] + 1e-4 * np.einsum("nij,nj->ni", rot, skin.normal[sel]), a, b, r
        )
        np.testing.assert_allclose(outward, 1e-4, atol=1e-8)
    # density [taxels / m^2]: hands and face above every other part
    area = {}
    for part in ub.PARTS:
        gid = model.geom(ub.PART_BODY[part]).id
        r, h = model.geom_size[gid, :2]
        full = 4 * np.pi * r * r + (4 * np.pi * r * h if model.geom_type[gid] == 3 else 0.0)
        cap = 2 * np.pi * r * r * (1 - np.cos(ub.FACE_HALF_ANGLE))
        area[part] = cap if part == "face" else (full - cap if part == "head" else full)
    density = {p: counts[p] / area[p] for p in ub.PARTS}
    dense = min(density[p] for p in ("face", "left_hand", "right_hand"))
    assert dense > 1.5 * max(
        v for p, v in density.items() if p not in ("face", "left_hand", "right_hand")
    )


def test_skin_scale_changes_the_density():
    assert ub.skin(ub.build_model(skin_scale=0.7)).n > 1.6 * ub.skin(ub.build_model()).n
    with pytest.raises(ValueError, match="skin_scale"):
        ub.build_spec(skin_scale=0.0)


# ---------------------------------------------------------------- touch and self-collision


def test_rest_posture_touches_nothing_and_collides_with_nothing(kin, phy):
    for body in (kin, phy):
        body.reset()
        for _ in range(20):
            body.step(body.rest)
        assert body.touch.max() == 0.0 and body.collision == -1
        assert body.data.ncon == 0


def test_touch_in_both_modes_agrees_on_resting_postures(kin, phy):
    """Static postures where a hand rests on a part (settled in physics): kinematic touch at
    the same posture lights the same taxels (those above 0.1 in either mode: Jaccard >= 0.8)
    with correlated values (Pearson >= 0.9 over them), on the same parts; nothing collides."""
    postures = _resting_postures(kin, phy)
    assert len(postures) >= 8
    g = kin.touch_model.geometry
    touched_pairs = set()
    for q, p, touch_phy, _ in postures:
        touch_kin = kin.reset(q).copy()
        assert kin.collision == -1
        on_p, on_k = touch_phy > 0.1, touch_kin > 0.1
        jaccard = (on_p & on_k).sum() / (on_p | on_k).sum()
        corr = np.corrcoef(touch_phy[on_p | on_k], touch_kin[on_p | on_k])[0, 1]
        assert jaccard >= 0.8 and corr >= 0.9, (g.pair_names(kin.model, p), jaccard, corr)
        skin = kin.touch_model.skin
        assert set(skin.part[on_p]) == set(skin.part[on_k])
        assert len(set(skin.body[on_k])) == 2  # the hand's own skin and the touched body's
        touched_pairs.add(p)
    assert len(touched_pairs) >= 3


def test_kinematic_self_collision_on_known_postures(kin):
    def posture(**angles):
        q = kin.rest.copy()
        for name, value in angles.items():
            q[kin.joint_names.index(name)] = value
        return q

    kin.reset(posture())
    assert kin.collision == -1
    # the left arm swung across into the chest: forearm and hand inside the torso
    kin.reset(posture(left_shoulder_flex=0.3, left_shoulder_abd=-0.78, left_elbow=2.4))
    assert kin.collision >= 0
    hit = kin.touch_model.geometry.pair_names(kin.model, kin.collision)
    assert "left_forearm" in hit or "left_hand" in hit
    # a hand resting at the surface of a part is touch, not collision; deep inside it is both
    g = kin.touch_model.geometry
    at_surface = deep = 0
    for q in _random_postures(kin, 4000, 2):
        kin.reset(q)
        touch_pairs = np.flatnonzero(g.touch_pair & (g.dist < 0.01))
        if len(touch_pairs) != 1 or (np.delete(g.dist, touch_pairs) < 0).any():
            continue
        depth = g.dist[touch_pairs[0]]
        if -0.008 < depth < 0.0:
            assert kin.collision == -1 and kin.touch.max() > 0.1
            at_surface += 1
        elif depth < -0.012:
            assert kin.collision == touch_pairs[0]
            deep += 1
    assert at_surface >= 3 and deep >= 3


def test_touchers_all_also_feels_arm_on_arm():
    m = ub.build_model()
    hands = KinematicTouch(m)
    everything = KinematicTouch(m, touchers="all")
    assert everything.geometry.touch_pair.all() and not hands.geometry.touch_pair.all()
    assert hands.geometry.touch_pair.sum() < everything.geometry.touch_pair.sum()
    with pytest.raises(ValueError, match="touchers"):
        KinematicTouch(m, touchers="feet")


def test_same_inputs_give_the_same_bytes():
    for mode in ("kinematic", "physics"):
        runs = []
        for _ in range(2):
            body = UpperBody(mode)
            touch, qpos = [], []
            for target in np.repeat(_random_postures(body, 20, 9), 10, axis=0):
                touch.append(body.step(target).copy())
                qpos.append(body.data.qpos.copy())
            runs.append((np.array(touch).tobytes(), np.array(qpos).tobytes()))
        assert runs[0] == runs[1], mode
        assert np.frombuffer(runs[0][0]).max() > 0  # the sequence touched something


def test_bad_input_is_a_clear_error(kin):
    with pytest.raises(ValueError, match="mode"):
        UpperBody("dynamic")
    with pytest.raises(ValueError, match="finite joint angles"):
        kin.step(np.full(10, np.nan))
    with pytest.raises(ValueError, match="finite joint angles"):
        kin.step(np.zeros(6))
    with pytest.raises(ValueError, match="out must be"):
        kin.touch_model.observe(kin.model, kin.data, np.zeros(3))
    with pytest.raises(ValueError, match="force_scale"):
        PhysicsTouch(kin.skin_model, force_scale=-1.0)


# ---------------------------------------------------------------- compiled kernels


def test_geometry_kernels_match_their_references(kin):
    g = kin.touch_model.geometry
    for q in _random_postures(kin, 100, 11):
        kin.reset(q)
        d = kin.data
        seg = reference.geom_segments_ref(d.geom_xpos, d.geom_xmat, g.geoms, g.half)
        np.testing.assert_allclose(g.seg, seg, atol=1e-15)
        np.testing.assert_allclose(
            g.dist, reference.pair_distances_ref(seg, g.radius, g.pairs), atol=1e-12
        )
        tol = kin.collision_test.tolerance
        assert kernels.first_collision(g.dist, g.touch_pair, tol) == reference.first_collision_ref(
            g.dist, g.touch_pair, tol
        )
    # degenerate and parallel segments
    seg = np.array(
        [
            [[0, 0, 0], [0, 0, 0]],
            [[1, 0, 0], [1, 0, 0]],
            [[0, 1, 0], [1, 1, 0]],
            [[0, 2, 0], [1, 2, 0]],
        ],
        float,
    )
    pairs = np.array([[0, 1], [0, 2], [2, 3], [1, 3]])
    out = np.zeros(4)
    kernels.pair_distances(seg, np.zeros(4), pairs, out)
    np.testing.assert_allclose(out, reference.pair_distances_ref(seg, np.zeros(4), pairs))
    np.testing.assert_allclose(out, [1.0, 1.0, 1.0, 2.0])


def test_touch_kernels_match_their_references(kin, phy):
    t = kin.touch_model
    g = t.geometry
    checked = 0
    for q in _random_postures(kin, 200, 12):
        touch = kin.reset(q)
        d = kin.data
        ref = reference.kinematic_touch_ref(
            d.xpos, d.xmat, t.skin.body, t.skin.pos, g.skin_start, g.seg, g.radius, g.pairs,
            g.touch_pair, g.dist, t.gate, t.inv2s2, t.cutoff,
        )  # fmt: skip
        np.testing.assert_allclose(touch, ref, atol=1e-12)
        checked += touch.max() > 0.1
    assert checked >= 10
    pt = phy.touch_model
    checked = 0
    resting = _resting_postures(kin, phy, n=4, seed=13)
    for force_scale, everything in ((pt.force_scale, False), (0.0, True)):
        for _, _, _, target in resting:
            phy.reset(target)
            for _ in range(30):
                phy.step(target)
            d = phy.data
            out = np.zeros(pt.n_taxels)
            kernels.contact_touch(
                d.contact.geom, d.contact.pos, d.contact.frame, d.contact.dist,
                d.contact.efc_address, d.contact.dim, d.efc_force, pt.pyramidal, pt.geom_skin,
                pt.geom_toucher, everything, d.xpos, d.xmat, pt.skin.body, pt.skin.pos,
                pt.geometry.skin_start, pt.inv2s2, pt.cutoff, force_scale, np.inf, out,
            )  # fmt: skip
            ref = reference.contact_touch_ref(
                phy.model, d, pt.geom_skin, pt.geom_toucher, everything, pt.skin.body, pt.skin.pos,
                pt.geometry.skin_start, pt.inv2s2, pt.cutoff, force_scale, np.inf,
            )  # fmt: skip
            np.testing.assert_allclose(out, ref, rtol=1e-9, atol=1e-12)
            checked += out.max() > 0.1
    assert checked >= 6


def test_servo_kernel_matches_its_reference(phy):
    rng = np.random.default_rng(14)
    n = phy.model.nu
    prm = np.ascontiguousarray(phy.ranges.T)
    for _ in range(200):
        target = rng.uniform(-4, 4, n)
        ctrl = np.zeros(n)
        assert servo_command(target, prm, ctrl)
        np.testing.assert_array_equal(ctrl, reference.servo_command_ref(target, prm))
    assert not servo_command(np.full(n, np.nan), prm, ctrl)


def test_geometry_rejects_a_model_without_skin():
    with pytest.raises(ValueError, match="skin"):
        BodyGeometry(ub.build_model(skin=False))


def test_the_skinless_twin_steps_the_same_bytes_as_the_skinned_model():
    full = ub.build_model()
    for mode in ("physics", "kinematic"):
        twin, skinned = UpperBody(mode), UpperBody(mode, model=full)
        assert twin.model.nsite == 0 and skinned.model is skinned.skin_model is full
        touched = 0.0
        for target in np.repeat(_random_postures(twin, 15, 21), 8, axis=0):
            a, b = twin.step(target), skinned.step(target)
            touched = max(touched, a.max())
            assert a.tobytes() == b.tobytes() and twin.collision == skinned.collision
            assert twin.data.qpos.tobytes() == skinned.data.qpos.tobytes()
        d = twin.skin_data()
        np.testing.assert_array_equal(d.site_xpos, skinned.data.site_xpos)
        np.testing.assert_array_equal(d.sensordata, skinned.data.sensordata)
        np.testing.assert_array_equal(d.sensordata[twin.touch_model.skin.sensordata], twin.touch)
        assert touched > 0.1
    with pytest.raises(ValueError, match="twin"):
        UpperBody(model=full, twin=True)
