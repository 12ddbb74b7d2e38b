"""BodyPhysics as a normal dm_control Physics: copies, pickles, state replay, checked actions,
joint limits, the one model on disk, touch in MuJoCo's sensordata, other sensor counts."""

import copy
import os
import pickle
import subprocess
import sys
import zipfile
from pathlib import Path

import mujoco
import numpy as np
import pytest

import mjgoals
from mjgoals.body import model as bm
from mjgoals.body import probes
from mjgoals.body.physics import BodyPhysics

MODES = ["kinematic", "physics"]
RNG_ACTS = np.random.default_rng(11).uniform(bm.JOINT_RANGES[:, 0], bm.JOINT_RANGES[:, 1], (25, 6))


def _roll(env, acts):
    """(touch, qpos, hand xy) after each action, through the fast path."""
    out = []
    for a in acts:
        touch = env.task.fast_step(env.physics, a)
        out.append((touch.copy(), env.physics.data.qpos.copy(), env.physics.hand_positions()))
    return out


def _assert_same(r1, r2):
    for a, b in zip(r1, r2, strict=True):
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x, y)


def _warm(mode):
    env = mjgoals.load(mode)
    env.reset()
    _roll(env, RNG_ACTS[:10])
    return env


# ---------------------------------------------------------------- copy / pickle / deepcopy
@pytest.mark.parametrize("mode", MODES)
def test_physics_copy_and_pickle_step_like_the_original(mode):
    env = _warm(mode)
    p = env.physics
    clones = [p.copy(), p.copy(share_model=True), pickle.loads(pickle.dumps(p)), copy.deepcopy(p)]
    ref = [(p.data.qpos.copy(),)]
    for _ in range(10):
        p.fast_step(RNG_ACTS[12])
    ref = p.data.qpos.copy()
    for c in clones:
        assert isinstance(c, BodyPhysics) and c.mode == mode and c.substeps == p.substeps
        for _ in range(10):
            c.fast_step(RNG_ACTS[12])
        np.testing.assert_array_equal(c.data.qpos, ref)


@pytest.mark.parametrize("mode", MODES)
def test_deepcopy_env_steps_like_the_original(mode):
    env = _warm(mode)
    twin = copy.deepcopy(env)
    assert twin.physics.mode == mode and twin.physics is not env.physics
    _assert_same(_roll(env, RNG_ACTS[10:]), _roll(twin, RNG_ACTS[10:]))
    ts1, ts2 = env.step(RNG_ACTS[0]), twin.step(RNG_ACTS[0])
    for k in ts1.observation:
        np.testing.assert_array_equal(ts1.observation[k], ts2.observation[k])


def test_contact_touch_env_survives_deepcopy():
    from mjgoals.body.contact_touch import ContactTouch

    env = mjgoals.load("physics", touch_model=ContactTouch())
    env.reset()
    _roll(env, RNG_ACTS[:5])
    twin = copy.deepcopy(env)
    _assert_same(_roll(env, RNG_ACTS[5:]), _roll(twin, RNG_ACTS[5:]))


def test_shimmy_compatibility_env_deep_copies_the_env():
    gymnasium = pytest.importorskip("gymnasium")
    try:
        import shimmy  # noqa: F401
    except ImportError as exc:  # shimmy, or one of its own imports (imageio), is missing
        pytest.skip(f"shimmy unavailable: {exc}")
    env = gymnasium.make("dm_control/compatibility-env-v0", env=mjgoals.load("kinematic"))
    env.reset(seed=0)
    obs, *_ = env.step(env.action_space.sample())
    assert obs["touch"].shape == (30,)


# ---------------------------------------------------------------- state replay
@pytest.mark.parametrize("mode", MODES)
def test_get_state_set_state_replay_is_bit_identical(mode):
    env = _warm(mode)
    p = env.physics
    saved = p.get_state()
    first = _roll(env, RNG_ACTS[10:])
    _roll(env, RNG_ACTS[:7])  # wander off
    p.set_state(saved)
    _assert_same(first, _roll(env, RNG_ACTS[10:]))
    # and into a fresh physics of the same body
    other = mjgoals.load(mode)
    other.reset()
    other.physics.set_state(saved)
    _assert_same(first, _roll(other, RNG_ACTS[10:]))


def test_full_state_is_a_flat_dict_of_arrays_and_str_and_restores_the_mode():
    env = _warm("physics")
    full = env.physics.get_full_state()
    assert all(isinstance(v, np.ndarray | str) for v in full.values())
    first = _roll(env, RNG_ACTS[10:])
    other = mjgoals.load("kinematic")
    other.reset()
    other.physics.set_full_state(full)
    assert other.physics.mode == "physics"
    _assert_same(first, _roll(other, RNG_ACTS[10:]))
    with pytest.raises(ValueError, match="shape"):
        env.physics.set_state(np.zeros(3))


# ---------------------------------------------------------------- checked actions
BAD_ACTIONS = [
    (np.zeros(5), "shape \\(5,\\)"),
    (np.zeros(7), "shape \\(7,\\)"),
    (np.zeros((2, 6)), "shape \\(2, 6\\)"),
    (0.5, "shape \\(\\)"),
    (None, "NoneType"),
    ("abcdef", "str"),
    ([0.1] * 5, "shape \\(5,\\)"),
    (np.array([0.1, 0.2, np.nan, 0.1, 0.1, 0.1]), "non-finite"),
    (np.array([0.1, 0.2, 0.3, np.inf, 0.1, 0.1]), "non-finite"),
    ([0.1, 0.2, 0.3, 0.4, 0.5, -np.inf], "non-finite"),
]


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("action,what", BAD_ACTIONS)
def test_bad_actions_are_a_value_error_and_change_nothing(mode, action, what):
    env = _warm(mode)
    before = env.physics.get_state()
    calls = [
        env.step,
        lambda a: env.task.fast_step(env.physics, a),
        env.physics.fast_step,
        env.physics.set_posture,
    ]
    for call in calls:
        with pytest.raises(ValueError, match=what) as exc:
            call(action)
        assert "(6,)" in str(exc.value) or "finite" in str(exc.value)
        assert "\n" not in str(exc.value)
    np.testing.assert_array_equal(env.physics.get_state(), before)


@pytest.mark.parametrize("mode", MODES)
def test_actions_as_lists_ints_and_float32_work(mode):
    env = mjgoals.load(mode)
    env.reset()
    ref = copy.deepcopy(env)
    for a in ([1, 1, 1, 1, 1, 1], np.ones(6, np.float32), np.ones(12)[::2], (1.0,) * 6):
        env.task.fast_step(env.physics, a)
        ref.task.fast_step(ref.physics, np.ones(6))
        np.testing.assert_array_equal(env.physics.data.qpos, ref.physics.data.qpos)


def test_out_of_range_actions_are_clipped_to_the_joint_range():
    env = mjgoals.load("kinematic")
    env.reset()
    a = np.array([-3.0, 9.0, 1.0, 20.0, -0.1, 2.0])
    obs = env.step(a).observation
    np.testing.assert_array_equal(
        obs["joint_angles"], np.clip(a, bm.JOINT_RANGES[:, 0], bm.JOINT_RANGES[:, 1])
    )
    env = mjgoals.load("physics", contacts="none")  # (that posture crosses the arms)
    env.reset()
    for _ in range(60):
        env.task.fast_step(env.physics, a)
    q = env.physics.data.qpos[:6]
    target = np.clip(a, bm.JOINT_RANGES[:, 0], bm.JOINT_RANGES[:, 1])
    assert probes.overshoot(q) < 0.05
    assert np.abs(q - target).max() < 0.05


# ---------------------------------------------------------------- joint limits
@pytest.mark.parametrize("contacts", ["hands", "none"])  # the default, and no contacts
def test_joint_limits_hold_under_the_three_probes(contacts):
    env = mjgoals.load("physics", contacts=contacts)
    rnd = probes.random_target_probe(env, 1500, seed=3)
    smooth = probes.smooth_probe(env, 4000, seed=4)
    push = probes.push_probe(env)
    assert rnd.max() < 0.05, rnd.max()
    assert smooth.max() < 0.05, smooth.max()
    assert push.max() < 0.05, push.max()
    assert sum(w.number for w in env.physics.data.warning) == 0


@pytest.mark.parametrize("contacts", ["hands", "none"])
def test_joint_limits_hold_with_margin_when_every_joint_swings_to_a_limit(contacts):
    """Corner targets (each joint to a random one of its limits, every step) are the hardest
    case: one joint's torque flings the next joint of its arm into a limit. The promise is
    0.05 rad; observations stay within 0.035 and even the worst MuJoCo substep within 0.05."""
    env = mjgoals.load("physics", contacts=contacts)
    observed = np.concatenate([probes.corner_target_probe(env, 3000, seed=s) for s in (0, 4)])
    within = probes.corner_target_probe(env, 1500, seed=3, within_step=True)
    assert observed.max() < 0.035, observed.max()
    assert within.max() < 0.05, within.max()
    assert sum(w.number for w in env.physics.data.warning) == 0


def test_joint_angles_stay_in_their_own_spec_on_corner_targets():
    env = mjgoals.load("physics")
    spec = env.observation_spec()["joint_angles"]
    env.reset()
    for a in probes.corner_targets(400, seed=1):
        spec.validate(env.step(a).observation["joint_angles"])


def test_hands_stop_on_links_instead_of_passing_through_them():
    """Under the default contact policy a hand lands on the other arm or the torso; the
    servo's error bound keeps the hand slow enough not to tunnel through a 0.08-thick link
    within a substep (``none``, where nothing collides, shows the probe sees crossings)."""
    smooth = probes.smooth_trajectory(3000, seed=1)
    random = np.random.default_rng(1).uniform(probes.LO, probes.HI, (3000, 6))
    hands = mjgoals.load("physics")
    assert [probes.hand_link_crossings(hands, t) for t in (smooth, random)] == [0, 0]
    passing = mjgoals.load("physics", contacts="none")
    assert probes.hand_link_crossings(passing, smooth[:500]) > 10


def test_within_step_probe_steps_the_same_physics_as_fast_step():
    env, twin = mjgoals.load("physics"), mjgoals.load("physics")
    probes.corner_target_probe(env, 30, seed=5)
    probes.corner_target_probe(twin, 30, seed=5, within_step=True)
    np.testing.assert_array_equal(env.physics.get_state(), twin.physics.get_state())


def test_push_probe_really_pushes_the_link():
    env = mjgoals.load("physics")
    probes.push_probe(env, xs=(1.5,))
    hand = env.physics.hand_positions()[0]
    assert abs(hand[0] - 1.5) < 0.3 and 0.0 < hand[1] < 0.15  # resting on the link from above
    assert env.physics.data.ncon >= 1


def test_raw_mjcf_steps_warning_free_with_random_ctrl_in_ctrlrange():
    m = mujoco.MjModel.from_xml_path(str(bm.SCENE_XML))
    d = mujoco.MjData(m)
    np.testing.assert_array_equal(m.actuator_ctrlrange, m.jnt_range[:6])
    rng = np.random.default_rng(0)
    for k in range(6000):
        if k % 10 == 0:
            d.ctrl[:] = rng.uniform(m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1])
        mujoco.mj_step(m, d)
    assert [w.number for w in d.warning] == [0] * len(d.warning)
    assert np.isfinite(d.qpos).all()


# ---------------------------------------------------------------- one model
def test_the_shipped_mjcf_is_the_model_the_default_env_runs():
    disk = mujoco.MjModel.from_xml_path(str(bm.SCENE_XML))
    run = mjgoals.load().physics.model.ptr
    for field in (
        "geom_contype",
        "geom_conaffinity",
        "geom_size",
        "site_pos",
        "jnt_range",
        "jnt_solref",
        "jnt_solimp",
        "actuator_ctrlrange",
        "actuator_gainprm",
        "actuator_biasprm",
        "actuator_dynprm",
        "actuator_forcerange",
        "dof_damping",
        "sensor_type",
        "sensor_objid",
        "body_mass",
    ):
        np.testing.assert_array_equal(getattr(disk, field), getattr(run, field), err_msg=field)
    assert disk.na == run.na == 6  # the servos' commanded targets
    assert disk.opt.timestep == run.opt.timestep


@pytest.mark.parametrize("mode", MODES)
def test_touch_is_in_mujocos_sensordata(mode):
    env = mjgoals.load(mode)
    env.reset()
    a = np.array([1.97305403, 1.2997157, 2.08783445, 0.0, 0.0, 0.0])  # left hand on the chest
    for _ in range(30):
        touch = env.task.fast_step(env.physics, a)
    assert touch.max() > 0.1
    np.testing.assert_array_equal(env.physics.data.sensordata, touch)
    named = env.physics.named.data.sensordata
    assert named["touch_14"][0] == touch[14]
    obs = env.step(a).observation
    np.testing.assert_array_equal(env.physics.data.sensordata, obs["touch"])


# ---------------------------------------------------------------- other sensor counts, specs
@pytest.mark.parametrize("layout", bm.SENSOR_LAYOUTS)
def test_a_body_with_40_sensors(layout):
    env = mjgoals.load("kinematic", sensor_layout=layout, n_sensors=40)
    assert env.observation_spec()["touch"].shape == (40,)
    ts = env.reset()
    assert ts.observation["touch"].shape == (40,)
    assert ts.observation["sensor_positions"].shape == (40, 2)
    np.testing.assert_allclose(
        ts.observation["sensor_positions"],
        bm.sensor_positions_fk(np.zeros(6), layout, 40),
        atol=1e-12,
    )
    left, err = probes.left_hand_ik((0.5, 0.02))  # the left hand on the torso at x = 0.5
    assert err < 0.02
    assert env.step(np.concatenate([left, np.zeros(3)])).observation["touch"].max() > 0.1
    with pytest.raises(ValueError, match="n_sensors == 40"):
        from mjgoals.body.touch import GaussianTouch

        mjgoals.load("kinematic", n_sensors=40, touch_model=GaussianTouch())
    with pytest.raises(ValueError, match="n_sensors"):
        mjgoals.load("kinematic", n_sensors=2)


@pytest.mark.parametrize("mode", MODES)
def test_specs_are_bounded_with_the_real_bounds(mode):
    env = mjgoals.load(mode)
    spec = env.action_spec()
    np.testing.assert_array_equal(spec.minimum, bm.JOINT_RANGES[:, 0])
    np.testing.assert_array_equal(spec.maximum, bm.JOINT_RANGES[:, 1])
    obs_spec = env.observation_spec()
    assert obs_spec["touch"].minimum.min() == 0.0
    assert np.isfinite(obs_spec["touch"].maximum).all()
    assert obs_spec["hand_positions"].maximum.max() == 4.0
    env.reset()
    for a in RNG_ACTS:
        for k, v in env.step(a).observation.items():
            obs_spec[k].validate(v)


# ---------------------------------------------------------------- packaging
@pytest.mark.slow
def test_the_wheel_holds_the_mjcf_and_loads_from_anywhere(tmp_path):
    root = Path(__file__).resolve().parents[1]
    if not (root / "pyproject.toml").is_file():
        pytest.skip("not in a source checkout (e.g. the installed-wheel check of .ci/run)")
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q"]
        + ["-w", str(tmp_path / "dist"), str(root)],
        capture_output=True,
        text=True,
    )
    if build.returncode != 0 and "setuptools" in build.stderr:
        pytest.skip(f"cannot build a wheel offline here: {build.stderr.strip()[-200:]}")
    assert build.returncode == 0, build.stderr
    (wheel,) = (tmp_path / "dist").glob("mjgoals-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "mjgoals/body/mjcf/body.xml" in names and "mjgoals/body/mjcf/scene.xml" in names
    site = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site)]
        + [str(wheel)],
        check=True,
    )
    code = (
        f"import mjgoals, numpy as np; assert mjgoals.__file__.startswith({str(site)!r}); "
        "e = mjgoals.load('physics'); e.reset(); e.step(np.ones(6)); print('ok')"
    )
    env = {**os.environ, "PYTHONPATH": str(site)}
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
