"""The upper body through the body interface: the body, its physics and environment, touch,
the run loop on it (determinism, resume, learning), Gymnasium and ``mjgoals.load``."""

import os
import pickle
import signal
import threading
import time
import warnings

import dm_env
import numpy as np
import pytest
from absl.testing import absltest
from dm_env import test_utils

import mjgoals
from mjgoals.agent.agent import Agent, BodySpec
from mjgoals.body import Body, get_body
from mjgoals.body.upper_body.body import UpperBodyBody
from mjgoals.body.upper_body.physics import UpperBodyPhysics
from mjgoals.config import BODY_DEFAULTS, ConfigError, load_config, to_toml
from mjgoals.run.rundir import RunDir, checkpoint_info
from mjgoals.run.runner import run
from mjgoals.task import load

MODES = ("kinematic", "physics")


@pytest.fixture(scope="module")
def body():
    return get_body("upper-body")


# ---------------------------------------------------------------------------- the body
def test_the_body_implements_the_interface(body):
    assert isinstance(body, Body) and isinstance(body, UpperBodyBody)
    assert get_body(body.name, **body.params) == body
    assert body.position_dim == 3 and body.hands == ("left_hand", "right_hand")
    assert len(body.body_parts) == 12 and body.n_sensors == 376
    assert body.sensor_parts.shape == (376,) and set(body.sensor_parts) == set(range(12))
    assert len(body.sensor_names) == 376 and body.sensor_names[0].startswith("taxel_")
    j = len(body.joint_names)
    assert j == 10 and body.joint_ranges.shape == (j, 2) and body.rest_posture.shape == (j,)
    assert body.camera.width == 1280 and body.camera.height == 720
    assert body.camera.camera in [
        body.skin_model.camera(i).name for i in range(body.skin_model.ncam)
    ]
    pos = body.sensor_positions(body.rest_posture)
    assert pos.shape == (376, 3) and np.isfinite(pos).all()
    lo, hi = (np.asarray(b) for b in body.position_bounds)
    assert (pos >= lo).all() and (pos <= hi).all()


@pytest.mark.parametrize(
    "params, message",
    [
        ({"substeps": 0}, "substeps"),
        ({"substeps": True}, "substeps"),
        ({"neck": "yes"}, "neck"),
        ({"colour": 1}, "unknown parameter 'colour'"),
    ],
)
def test_bad_parameters_are_one_line_config_errors(params, message):
    with pytest.raises(ConfigError, match=message) as exc:
        get_body("upper-body", **params)
    assert "\n" not in str(exc.value)


def test_the_body_map_is_somatotopic(body):
    smap = body.sensor_map
    assert smap.shape == (376, 2) and (smap >= 0).all() and (smap <= 1).all()
    part = dict(zip(body.body_parts, range(12), strict=True))

    def centre(name):
        return smap[body.sensor_parts == part[name]].mean(axis=0)

    # the head above the chest above the belly above the thighs; the hands at the edges
    assert centre("head")[1] > centre("chest")[1] > centre("belly")[1] > centre("left_thigh")[1]
    assert centre("left_hand")[0] > centre("left_forearm")[0] > centre("left_upper_arm")[0]
    assert centre("right_hand")[0] < centre("right_forearm")[0] < centre("right_upper_arm")[0]
    # neighbouring taxels on the body are near on the map
    pos = body.sensor_positions(body.rest_posture)
    d3 = np.linalg.norm(pos[:, None] - pos[None], axis=2)
    d2 = np.linalg.norm(smap[:, None] - smap[None], axis=2)
    np.fill_diagonal(d3, np.inf)
    nearest = d3.argmin(axis=1)
    assert np.median(d2[np.arange(376), nearest]) < 0.05
    spec = body.agent_spec()
    assert np.array_equal(spec.sensor_map, smap)


def test_the_retina_places_sensors_by_the_body_map(body):
    cfg = load_config(sets=["body.name=upper-body"])
    agent = Agent(cfg, 0, body.agent_spec())
    p = agent.params[0]
    g = cfg.goal_generator
    assert np.allclose(p["sensor_col_x"], g.retina_x[0] + body.sensor_map[:, 0] * 10.0)
    assert np.allclose(p["sensor_row_y"], g.retina_y[0] + body.sensor_map[:, 1] * 6.0)
    # the planar body (no map): the paper's retina, the sensors along one row by index
    planar = Agent(load_config(), 0, get_body().agent_spec())
    q = planar.params[0]
    assert np.array_equal(q["sensor_col_x"], np.linspace(-5.0, 5.0, 30))
    assert (q["sensor_row_y"] == 1.0).all()
    with pytest.raises(ValueError, match="sensor map"):
        BodySpec(n_sensors=3, lower=[0.0], upper=[1.0], rest=[0.5], sensor_map=np.ones((2, 2)))


def test_the_goal_map_default_is_the_bodys_and_recorded(monkeypatch, tmp_path):
    cfg = load_config(sets=["body.name=upper-body"])
    assert cfg.goal_generator.grid_side == UpperBodyBody.grid_side == 5
    # a body default applies where nothing sets the key, and the resolved config records it
    monkeypatch.setitem(BODY_DEFAULTS, "upper-body", {("goal_generator", "grid_side"): 6})
    assert load_config(sets=["body.name=upper-body"]).goal_generator.grid_side == 6
    assert "grid_side = 6" in to_toml(load_config(sets=["body.name=upper-body"]))
    given = ["body.name=upper-body", "goal_generator.grid_side=4"]
    assert load_config(sets=given).goal_generator.grid_side == 4
    toml = tmp_path / "c.toml"
    toml.write_text('[body]\nname = "upper-body"\n[goal_generator]\ngrid_side = 3\n')
    assert load_config(toml).goal_generator.grid_side == 3
    assert load_config().goal_generator.grid_side == 5  # the planar body has none


# ---------------------------------------------------------------------------- physics
@pytest.mark.parametrize("mode", MODES)
def test_physics_copies_pickles_and_replays(body, mode):
    p = body.physics(mode)
    assert isinstance(p, UpperBodyPhysics)
    rng = np.random.default_rng(1)
    lo, hi = body.joint_ranges.T
    for _ in range(5):
        p.fast_step(rng.uniform(lo, hi))
    state = p.get_state()
    copies = [p.copy(), pickle.loads(pickle.dumps(p))]
    targets = rng.uniform(lo, hi, size=(10, 10))
    for t in targets:
        p.fast_step(t)
    end = p.get_state()
    for c in copies:
        for t in targets:
            c.fast_step(t)
        assert np.array_equal(c.get_state(), end)
    p.set_state(state)
    for t in targets:
        p.fast_step(t)
    assert np.array_equal(p.get_state(), end)
    assert p.joint_angles().shape == (10,) and p.hand_positions().shape == (2, 3)
    assert np.allclose(p.sensor_positions(), body.sensor_positions(p.joint_angles()))


def test_physics_refuses_bad_targets(body):
    p = body.physics("kinematic")
    for bad in (np.zeros(6), [np.nan] * 10, "ten"):
        with pytest.raises(ValueError, match="10 finite numbers"):
            p.fast_step(bad)


def test_physics_renders_through_dm_control(body):
    p = body.physics("kinematic")
    img = p.render(72, 128, camera_id=body.camera.camera)
    assert img.shape == (72, 128, 3) and img.std() > 5


def test_kinematic_touch_and_collision_and_hand_terms(body):
    env = body.environment("kinematic")
    env.reset()
    p, task = env.physics, env.task
    lo, hi = body.joint_ranges.T
    rng = np.random.default_rng(4)
    touched = 0
    for _ in range(300):
        touch = task.fast_step(p, rng.uniform(lo, hi))
        if touch.max() > 0.5:
            touched += 1
            sens, hands = p.fast_positions()
            terms = task.touch_model.hand_terms(sens, hands)
            assert terms.shape == (2, 376) and (terms >= 0).all() and (terms <= 1).all()
    assert touched > 10
    assert isinstance(body.self_collision(p)(), bool)


# ---------------------------------------------------------------------------- dm_env
class KinematicConformance(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return load("kinematic", body="upper-body", seed=3, step_limit=20)


class PhysicsConformance(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return load("physics", body="upper-body", seed=3, step_limit=20)


@pytest.mark.parametrize("mode", MODES)
def test_environment_specs_and_bounds(body, mode):
    env = mjgoals.load(body="upper-body", mode=mode, seed=0)
    assert env.action_spec().shape == (10,)
    spec = env.observation_spec()
    assert spec["joint_angles"].shape == (10,) and spec["touch"].shape == (376,)
    assert spec["hand_positions"].shape == (2, 3) and spec["sensor_positions"].shape == (376, 3)
    ts = env.reset()
    assert ts.step_type == dm_env.StepType.FIRST
    rng = np.random.default_rng(0)
    for _ in range(40):
        ts = env.step(rng.uniform(env.action_spec().minimum, env.action_spec().maximum))
        for k, v in ts.observation.items():
            spec[k].validate(v)


# ---------------------------------------------------------------------------- runs
def _cfg(mode, *sets):
    return load_config(
        sets=["body.name=upper-body", f"body.mode={mode}", "run.timesteps=1500", *sets]
    )


def _same_files(a, b):
    for name in ("trials.csv", "matches.npz", "snapshots.npz", "coverage.npz", "config.toml"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


@pytest.mark.parametrize("mode", MODES)
def test_same_seed_same_files(tmp_path, mode):
    s = run(_cfg(mode, "run.seed=4"), tmp_path / "a", progress=False)
    run(_cfg(mode, "run.seed=4"), tmp_path / "b", progress=False)
    _same_files(tmp_path / "a", tmp_path / "b")
    assert s["finished"] and s["timesteps"] == 1500
    rd = RunDir(tmp_path / "a")
    assert rd.body() == get_body("upper-body")
    m = rd.matches()
    assert m["touch"].shape[1:] == (376,) and m["posture"].shape[1:] == (10,)
    # the upper body's v2 set is evaluated at 1,000 timesteps and at the end
    assert (tmp_path / "a" / "benchmark.csv").read_text().count("\n") == 3


def test_a_short_run_discovers_goals(tmp_path):
    s = run(_cfg("kinematic", "run.seed=1", "run.timesteps=4000"), tmp_path / "r", progress=False)
    assert s["goals_discovered"] >= 5
    assert len(s["competence"]) == 25  # the body's 5 x 5 goal map
    assert s["coverage"]["left"] > 0 and s["coverage"]["right"] > 0


@pytest.mark.slow
@pytest.mark.parametrize("mode", MODES)
def test_resume_after_sigterm_equals_uninterrupted(tmp_path, mode):
    # long enough (several checkpoint intervals of 0.5 s) that the SIGTERM lands mid-run
    steps = 60000 if mode == "kinematic" else 30000
    sets = [f"run.timesteps={steps}", "run.seed=2", "run.stop_when_converged=false"]
    run(_cfg(mode, *sets), tmp_path / "whole", progress=False)
    out = tmp_path / "cut"

    def killer():
        while (checkpoint_info(out) or {}).get("timestep", 0) == 0:
            time.sleep(0.01)
        os.kill(os.getpid(), signal.SIGTERM)

    th = threading.Thread(target=killer, daemon=True)
    th.start()
    with pytest.raises(KeyboardInterrupt):
        run(_cfg(mode, *sets, "run.checkpoint_seconds=0.5"), out, progress=False)
    th.join()
    cut = RunDir(out).summary()
    assert not cut["finished"] and cut["timesteps"] < steps
    final = run(None, out, resume=True, progress=False)
    assert final["finished"] and final["timesteps"] == steps
    for name in ("trials.csv", "matches.npz", "snapshots.npz", "coverage.npz"):
        assert (out / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), name


@pytest.mark.parametrize("agent", ["babbling", "knowledge", "goal-babbling"])
def test_other_agents_learn_on_the_body(tmp_path, agent):
    s = run(_cfg("kinematic", f"agent.name={agent}", "run.timesteps=1000"), tmp_path / "r")
    assert s["finished"] and s["timesteps"] == 1000


# ---------------------------------------------------------------------------- gymnasium
@pytest.mark.parametrize("env_id", ["mjgoals/UpperBody-v0", "mjgoals/UpperBodyKinematic-v0"])
def test_gymnasium_check_env_without_warnings(env_id):
    gymnasium = pytest.importorskip("gymnasium")
    from gymnasium.utils.env_checker import check_env

    import mjgoals.gym  # noqa: F401

    env = gymnasium.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert not caught, [str(w.message) for w in caught]
    obs, _ = env.reset(seed=0)
    assert obs["touch"].shape == (376,) and env.action_space.shape == (10,)


def test_position_and_hand_term_kernels_match_their_references(body):
    from mjgoals.body.upper_body import kernels, reference

    p = body.physics("kinematic")
    touch = body.touch_model()
    rng = np.random.default_rng(2)
    lo, hi = body.joint_ranges.T
    for _ in range(20):
        p.fast_step(rng.uniform(lo, hi))
        sens, hands = p.fast_positions()
        d = p.data.ptr
        ref = reference.taxel_positions_ref(d.xpos, d.xmat, p._taxel_body, p._taxel_pos)
        assert np.allclose(sens, ref, atol=1e-12)
        got = touch.hand_terms(sens, hands)
        want = reference.hand_terms_ref(
            sens, hands, touch._reach, touch._inv2s2, touch._gate, touch._own
        )
        assert np.allclose(got, want, atol=1e-12)
    out = np.zeros(3)
    with pytest.raises(ValueError, match="hand_terms"):
        touch.hand_terms(np.zeros((376, 2)), np.zeros((2, 2)))
    assert kernels.EPS > 0 and out.sum() == 0


def test_run_and_evaluate_from_the_command_line(tmp_path, capsys):
    from mjgoals.cli import main

    out = tmp_path / "r"
    argv = ["run", "--body", "upper-body", "--mode", "kinematic", "--timesteps", "600"]
    assert main([*argv, "--out", str(out), "--no-progress"]) == 0
    assert RunDir(out).config().body.name == "upper-body"
    capsys.readouterr()
    assert main(["evaluate", str(out)]) == 0
    assert main(["run", "--body", "nobody", "--out", str(tmp_path / "x")]) == 2
    assert "unknown body 'nobody'" in capsys.readouterr().err
