"""The body interface (mjgoals.body, docs/bodies.md): the registry, the planar body's fields
against its MJCF model, the body built from a config, and the body a run directory records."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjgoals.analysis.data import load_run
from mjgoals.body import (
    BODIES,
    Body,
    LineDrawing,
    PlanarBody,
    body_from_config,
    body_from_record,
    body_record,
    get_body,
    line_drawing,
)
from mjgoals.config import CHOICES, ConfigError, load_config
from mjgoals.errors import UserError
from mjgoals.run.checkpoint import load_checkpoint
from mjgoals.run.rundir import CHECKPOINT, FORMAT_VERSION, MARKER, META, RunDir
from mjgoals.run.runner import run

ROOT = Path(__file__).resolve().parents[1]


def _cfg(*sets: str):
    return load_config(sets=["body.mode=kinematic", "run.timesteps=400", *sets])


# ----------------------------------------------------------------------------- registry
def test_registry_names_and_config_choices():
    assert BODIES == ("planar", "upper-body")
    assert CHOICES[("body", "name")] == BODIES  # the config accepts exactly the known bodies
    assert load_config().body.name == "planar"
    body = get_body()
    assert isinstance(body, PlanarBody) and body.name == "planar"
    assert isinstance(body, Body) and isinstance(body, LineDrawing)
    assert get_body("planar") == body == PlanarBody()


def test_unknown_body_or_parameter_is_one_line():
    with pytest.raises(ConfigError) as err:
        get_body("upper-torso")
    msg = str(err.value)
    assert "\n" not in msg and "'upper-torso'" in msg and "known bodies: planar, upper-body" in msg
    with pytest.raises(ConfigError, match="body.name must be one of planar, upper-body, got 'nobody'"):
        load_config(sets=["body.name=nobody"])
    with pytest.raises(ConfigError, match="unknown parameter 'arms'.*sensor_layout"):
        get_body("planar", arms=3)
    for bad in ({"n_sensors": 3}, {"sensor_layout": "spiral"}, {"contacts": "some"}):
        with pytest.raises(ConfigError, match="planar body"):
            get_body("planar", **bad)
    with pytest.raises(ConfigError, match="body record"):
        body_from_record({"name": 3})


# ----------------------------------------------------------------------------- the planar body
@pytest.mark.parametrize("params", [{}, {"n_sensors": 40, "sensor_layout": "uneven"}])
def test_planar_fields_match_the_mjcf_model(params):
    body = get_body("planar", **params)
    physics = body.physics("kinematic")
    m = physics.model.ptr
    assert body.joint_ranges.shape == (6, 2) and not body.joint_ranges.flags.writeable
    for j, name in enumerate(body.joint_names):
        assert np.array_equal(m.joint(name).range, body.joint_ranges[j])
        assert m.actuator(j).trnid[0] == m.joint(name).id  # action order = joint order
    touch = [
        m.sensor(i).name
        for i in range(m.nsensor)
        if m.sensor_type[i] == mujoco.mjtSensor.mjSENS_USER and m.sensor(i).name.startswith("touch")
    ]
    assert len(touch) == body.n_sensors == len(body.sensor_names)
    assert body.n_sensors == params.get("n_sensors", 30)
    parts = {b: i for i, b in enumerate(body.body_parts)}
    for i, site in enumerate(body.sensor_names):
        part = m.body(m.site(site).bodyid[0]).name
        expect = {"world": "torso"}.get(part, part)
        expect = (
            expect.replace("_distal", "_hand").replace("_middle", "_arm").replace("_upper", "_arm")
        )
        assert body.sensor_parts[i] == parts[expect], (i, part)
    assert body.hands == ("left_hand", "right_hand")
    assert all(m.site(h).id >= 0 for h in body.hands)
    env = body.environment("kinematic")
    obs = env.reset().observation
    assert np.array_equal(obs["joint_angles"], body.rest_posture)
    assert obs["touch"].shape == (body.n_sensors,)
    assert env.task.touch_model.n_sensors == body.n_sensors
    assert m.camera(body.camera.camera).id >= 0
    spec = body.agent_spec()
    assert spec.n_sensors == body.n_sensors and np.array_equal(spec.lower, body.joint_ranges[:, 0])
    # sensor positions and the body line without a simulation = the simulated sites
    rng = np.random.default_rng(0)
    lo, hi = body.joint_ranges[:, 0], body.joint_ranges[:, 1]
    for angles in lo + (hi - lo) * rng.random((5, 6)):
        physics.set_posture(angles)
        sens, hands = physics.fast_positions()
        assert np.allclose(body.sensor_positions(angles), sens, atol=1e-12)
        line = line_drawing(body).forward_kinematics(angles)
        assert np.allclose(line[[0, -1]], hands, atol=1e-12)
    frac = body.sensor_arclength
    assert frac[0] == 0.0 and frac[-1] == 1.0 and (np.diff(frac) > 0).all()


def test_body_from_config_and_its_touch_model():
    cfg = load_config(sets=["body.sensor_layout=uneven", "body.contacts=all", "body.substeps=5"])
    body = body_from_config(cfg)
    assert body == PlanarBody(sensor_layout="uneven", contacts="all", substeps=5)
    assert body.params == {
        "sensor_layout": "uneven",
        "n_sensors": 30,
        "contacts": "all",
        "substeps": 5,
    }
    assert get_body(body.name, **body.params) == body
    physics = body.physics("physics")
    assert physics.sensor_layout == "uneven" and physics.contacts == "all"
    assert physics.substeps == 5
    wide = get_body("planar", n_sensors=40, sensor_layout="uneven")
    assert body_from_record(json.loads(json.dumps(body_record(wide)))) == wide
    tm = wide.touch_model(cfg.touch)
    assert tm.n_sensors == 40 and tm.gap == cfg.touch.gap
    contact = wide.touch_model(load_config(sets=["touch.model=contact"]).touch)
    assert type(contact).__name__ == "ContactTouch" and contact.n_sensors == 40
    with pytest.raises(ConfigError, match="touch.gap = 20 must be < half the 40 sensors"):
        wide.touch_model(load_config(sets=["touch.gap=20"]).touch)


def test_line_drawing_is_an_optional_capability():
    class NoLine:
        name = "blob"

    with pytest.raises(ConfigError, match="the blob body has no planar body-line drawing"):
        line_drawing(NoLine())


# ----------------------------------------------------------------------------- run directories
@pytest.fixture(scope="module")
def uneven_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("body") / "run"
    run(_cfg("body.sensor_layout=uneven", "run.seed=3"), out, progress=False)
    return out


def test_a_run_directory_records_its_body(uneven_run):
    want = {"name": "planar", "params": PlanarBody(sensor_layout="uneven").params}
    meta = json.loads((uneven_run / META).read_text())
    info = json.loads((uneven_run / CHECKPOINT).read_text())
    assert meta["body"] == want and info["body"] == want
    assert meta["format_version"] == info["format_version"] == FORMAT_VERSION == 5
    rd = RunDir(uneven_run)
    assert rd.body() == body_from_config(rd.config()) == PlanarBody(sensor_layout="uneven")
    assert load_run(uneven_run).body == rd.body()
    assert np.array_equal(load_run(uneven_run).sensor_fractions, rd.body().sensor_arclength)


def test_the_recorded_body_is_the_one_read_back(uneven_run, tmp_path):
    import shutil

    d = tmp_path / "run"
    shutil.copytree(uneven_run, d)
    meta = json.loads((d / META).read_text())
    meta["body"] = body_record(get_body("planar", n_sensors=40))
    (d / META).write_text(json.dumps(meta))
    assert RunDir(d).body() == get_body("planar", n_sensors=40)
    meta["body"] = {"name": "octopus", "params": {}}
    (d / META).write_text(json.dumps(meta))
    with pytest.raises(UserError) as err:
        RunDir(d).body()
    assert "meta.json: body: unknown body 'octopus'" in str(err.value)
    assert "\n" not in str(err.value)


def test_an_older_run_directory_reads_as_the_planar_body(uneven_run, tmp_path):
    """Format 4 recorded no body: its body is the planar one of its config.toml, and its
    checkpoint still loads."""
    import shutil

    d = tmp_path / "old"
    shutil.copytree(uneven_run, d)
    for name in (META, CHECKPOINT, MARKER):
        data = json.loads((d / name).read_text())
        data.pop("body", None)
        data["format_version"] = 4
        (d / name).write_text(json.dumps(data))
    rd = RunDir(d)
    assert "body" not in rd.meta()
    assert rd.body() == PlanarBody(sensor_layout="uneven")
    assert load_run(d).body == PlanarBody(sensor_layout="uneven")
    st, cfg = load_checkpoint(d)
    assert st.agent.body.n_sensors == 30 and cfg.body.sensor_layout == "uneven"
