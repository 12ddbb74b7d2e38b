"""The MJCF model files, sensor placement and forward kinematics."""

import mujoco
import numpy as np
import pytest

import mjgoals.body  # noqa: F401
from mjgoals.body import model as bm
from mjgoals.body.physics import BodyPhysics

MODEL_FILES = sorted(bm.MODELS_DIR.glob("*.xml"))


@pytest.mark.parametrize("path", MODEL_FILES, ids=lambda p: p.name)
def test_model_file_loads_and_steps_1s_without_warnings(path):
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    d.ctrl[:] = rng.uniform(bm.JOINT_RANGES[:, 0], bm.JOINT_RANGES[:, 1])
    mujoco.mj_step(m, d, int(round(1.0 / m.opt.timestep)))
    assert d.time == pytest.approx(1.0)
    assert [w.number for w in d.warning] == [0] * len(d.warning)
    assert np.isfinite(d.qpos).all()


@pytest.mark.parametrize("contacts", bm.CONTACT_POLICIES)
@pytest.mark.parametrize("layout", bm.SENSOR_LAYOUTS)
def test_built_models_step_without_warnings(layout, contacts):
    m = bm.build_model(layout, contacts)
    d = mujoco.MjData(m)
    d.ctrl[:] = [2.5, 2.0, 2.0, 2.5, 2.0, 2.0]
    mujoco.mj_step(m, d, 500)
    assert sum(w.number for w in d.warning) == 0


def test_sensor_arclengths():
    u = bm.sensor_arclengths("uniform")
    np.testing.assert_allclose(u, 8 * np.arange(30) / 29)
    for layout in ("uneven", "uneven_text"):
        s = bm.sensor_arclengths(layout)
        assert s.shape == (30,) and s[0] == 0 and s[-1] == pytest.approx(8)
        assert np.all(np.diff(s) > 0)
    s = bm.sensor_arclengths("uneven") / 8
    assert np.sum(s <= 0.75 + 1e-12) == 15
    np.testing.assert_allclose(np.diff(s[15:]), 1 / 60)


def test_joint_ranges_and_names():
    assert bm.JOINT_NAMES[0] == "left_shoulder" and bm.JOINT_NAMES[5] == "right_wrist"
    np.testing.assert_allclose(bm.JOINT_RANGES[:, 1], np.pi * np.array([1.4, 1.2, 1.2] * 2))
    m = bm.build_model()
    for k, name in enumerate(bm.JOINT_NAMES):
        np.testing.assert_array_equal(m.joint(name).range, bm.JOINT_RANGES[k])


def test_forward_kinematics_rest_and_mirror():
    p = bm.forward_kinematics(np.zeros(6))
    np.testing.assert_allclose(p[:, 0], [-4, -3, -2, -1, 1, 2, 3, 4], atol=1e-12)
    np.testing.assert_allclose(p[:, 1], 0, atol=1e-12)
    p = bm.forward_kinematics([0.5, 0.3, 0.2, 0.5, 0.3, 0.2])
    np.testing.assert_allclose(p[:4, 0], -p[:3:-1, 0], atol=1e-12)  # mirror image
    np.testing.assert_allclose(p[:4, 1], p[:3:-1, 1], atol=1e-12)
    assert p[0, 1] > 0 and p[7, 1] > 0  # positive angles move both arms up


@pytest.mark.parametrize("layout", bm.SENSOR_LAYOUTS)
def test_kinematic_matches_closed_form(layout):
    physics = BodyPhysics.from_body("kinematic", sensor_layout=layout)
    rng = np.random.default_rng(1)
    for _ in range(100):
        a = rng.uniform(bm.JOINT_RANGES[:, 0] - 0.3, bm.JOINT_RANGES[:, 1] + 0.3)
        physics.fast_step(a)
        fk = bm.forward_kinematics(a)
        np.testing.assert_allclose(physics.hand_positions(), fk[[0, 7]], atol=1e-9, rtol=0)
        np.testing.assert_allclose(
            physics.sensor_positions(), bm.sensor_positions_fk(a, layout), atol=1e-9, rtol=0
        )
        np.testing.assert_allclose(physics.joint_angles(), bm.clip_angles(a), atol=0)


@pytest.mark.parametrize("layout", bm.SENSOR_LAYOUTS)
def test_sensor_sites_at_arclengths_on_their_bodies(layout):
    physics = BodyPhysics.from_body("kinematic", sensor_layout=layout)
    physics.set_posture([0.7, 1.1, 0.4, 0.9, 0.6, 1.3])
    pts = bm.forward_kinematics([0.7, 1.1, 0.4, 0.9, 0.6, 1.3])
    seg_len = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    cum = np.concatenate([[0], np.cumsum(seg_len)])
    m = physics.model.ptr
    for i, s in enumerate(bm.sensor_arclengths(layout)):
        x = physics.sensor_positions()[i]
        k = min(np.searchsorted(cum, s, side="right") - 1, 6)
        t = (s - cum[k]) / seg_len[k]
        np.testing.assert_allclose(x, pts[k] + t * (pts[k + 1] - pts[k]), atol=1e-9)
        body = m.body(m.site(bm.sensor_name(i)).bodyid[0]).name
        assert body == bm.sensor_placement(s)[0]
