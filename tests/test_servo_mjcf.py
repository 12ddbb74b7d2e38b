"""The body's servo lives in the model (MuJoCo pid actuators, mjgoals.body.model.set_servo):
MuJoCo's own tools, driven with the environment's actions as ctrl, reproduce the environment."""

import copy
import pickle
import warnings

import mujoco
import numpy as np
import pytest
from mujoco import rollout

import mjgoals
from mjgoals.body import model as bm
from mjgoals.body.upper_body import model as ub_model
from mjgoals.body.upper_body.sim import UpperBody

N_STEPS = 200


def _actions(n: int, lo: np.ndarray, hi: np.ndarray, seed: int) -> np.ndarray:
    """(n, len(lo)) random targets, a quarter of them outside the ranges (clipped by both)."""
    rng = np.random.default_rng(seed)
    span = hi - lo
    return rng.uniform(lo - 0.25 * span, hi + 0.25 * span, (n, len(lo)))


def _env_trajectory(env, actions: np.ndarray) -> np.ndarray:
    """(n, nq) qpos after each env step of the fast path."""
    out = []
    for a in actions:
        env.task.fast_step(env.physics, a)
        out.append(env.physics.data.qpos.copy())
    return np.array(out)


def _raw_start(env) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The shipped MJCF loaded by MuJoCo alone, in the env's current state."""
    m = mujoco.MjModel.from_xml_path(str(bm.SCENE_XML))
    d = mujoco.MjData(m)
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    mujoco.mj_setState(m, d, env.physics.get_state(), spec)
    return m, d


@pytest.mark.parametrize("contacts", ["hands", "none"])
def test_raw_mj_step_with_the_action_as_ctrl_is_the_env_step(contacts):
    env = mjgoals.load("physics", contacts=contacts)
    env.reset()
    m = env.physics.model.ptr
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, env.physics.get_state(), mujoco.mjtState.mjSTATE_INTEGRATION)
    acts = _actions(N_STEPS, bm.JOINT_RANGES[:, 0], bm.JOINT_RANGES[:, 1], seed=1)
    for a in acts:
        env.task.fast_step(env.physics, a)
        d.ctrl[:] = a
        mujoco.mj_step(m, d, env.physics.substeps)
        np.testing.assert_array_equal(d.qpos, env.physics.data.qpos)
        np.testing.assert_array_equal(d.qvel, env.physics.data.qvel)
        np.testing.assert_array_equal(d.act, env.physics.data.act)


def test_the_shipped_mjcf_alone_reproduces_the_dm_env_steps():
    """dm_env's ``env.step`` (the task's before_step + physics.step) against MuJoCo alone."""
    env = mjgoals.load("physics")
    env.reset()
    m, d = _raw_start(env)
    for a in _actions(60, bm.JOINT_RANGES[:, 0], bm.JOINT_RANGES[:, 1], seed=2):
        env.step(a)
        d.ctrl[:] = a
        mujoco.mj_step(m, d, env.physics.substeps)
        np.testing.assert_array_equal(d.qpos, env.physics.data.qpos)


def test_mujoco_rollout_of_the_actions_is_the_env_trajectory():
    env = mjgoals.load("physics")
    env.reset()
    m, d = _raw_start(env)
    state0 = np.empty(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(m, d, state0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    acts = _actions(100, bm.JOINT_RANGES[:, 0], bm.JOINT_RANGES[:, 1], seed=3)
    ctrl = np.repeat(acts, env.physics.substeps, axis=0)  # held for each env step's substeps
    state, _ = rollout.rollout(m, d, state0, ctrl[None])
    qpos = state[0, env.physics.substeps - 1 :: env.physics.substeps, 1 : 1 + m.nq]
    np.testing.assert_array_equal(qpos, _env_trajectory(env, acts))


def test_the_servo_state_is_in_act_and_survives_copy_pickle_and_state_replay():
    env = mjgoals.load("physics")
    env.reset()
    acts = _actions(40, bm.JOINT_RANGES[:, 0], bm.JOINT_RANGES[:, 1], seed=4)
    _env_trajectory(env, acts[:20])
    assert not np.array_equal(env.physics.data.act, env.physics.data.qpos[:6])  # mid-ramp
    saved = env.physics.get_state()
    twins = [env.physics.copy(), pickle.loads(pickle.dumps(env.physics))]
    twins.append(copy.deepcopy(env.physics))
    want = []
    for a in acts[20:]:
        env.physics.fast_step(a)
        want.append(env.physics.data.qpos.copy())
    env.physics.set_state(saved)
    twins.append(env.physics)
    for twin in twins:
        got = []
        for a in acts[20:]:
            twin.fast_step(a)
            got.append(twin.data.qpos.copy())
        np.testing.assert_array_equal(np.array(got), np.array(want))


def test_a_target_jump_is_a_ramp_at_the_servo_speed():
    env = mjgoals.load("physics", contacts="none")
    env.reset()
    env.physics.set_posture(np.zeros(6))
    top = bm.JOINT_RANGES[:, 1]
    dt = env.physics.substeps * env.physics.model.opt.timestep
    env.physics.fast_step(top)
    np.testing.assert_allclose(env.physics.data.act, bm.MAX_TARGET_SPEED * dt, rtol=1e-12)
    for _ in range(40):
        env.physics.fast_step(top)
    np.testing.assert_array_equal(env.physics.data.act, top)


def test_the_servo_never_pulls_harder_than_its_error_bound():
    env = mjgoals.load("physics", contacts="none")
    env.reset()
    m, d = env.physics.model.ptr, env.physics.data.ptr
    kp = -m.actuator_biasprm[:, 1]
    for a in _actions(50, bm.JOINT_RANGES[:, 0], bm.JOINT_RANGES[:, 1], seed=5):
        env.physics.fast_step(a)
        assert (np.abs(d.actuator_force) <= kp * bm.MAX_SERVO_ERROR + 1e-9).all()
    np.testing.assert_array_equal(m.actuator_forcerange[:, 1], kp * bm.MAX_SERVO_ERROR)


def test_the_shipped_mjcf_servo_is_what_set_servo_builds():
    """body.xml's hand-written pid actuators equal the one servo builder's."""
    spec = mujoco.MjSpec.from_file(str(bm.SCENE_XML))
    shipped = spec.compile()
    for k, name in enumerate(bm.JOINT_NAMES):
        bm.set_servo(
            spec,
            name,
            kp=float(-shipped.actuator_biasprm[k, 1]),
            kv=float(shipped.dof_damping[k]),
            ctrlrange=bm.JOINT_RANGES[k],
            max_error=bm.MAX_SERVO_ERROR,
        )
    built = spec.compile()
    for field in (
        "actuator_dyntype",
        "actuator_gaintype",
        "actuator_biastype",
        "actuator_dynprm",
        "actuator_gainprm",
        "actuator_biasprm",
        "actuator_ctrlrange",
        "actuator_forcerange",
        "actuator_forcelimited",
        "actuator_ctrlspec",
        "actuator_actnum",
        "dof_damping",
    ):
        np.testing.assert_array_equal(getattr(built, field), getattr(shipped, field), err_msg=field)


@pytest.mark.parametrize("xml", [bm.SCENE_XML, ub_model.UPPER_BODY_XML], ids=["planar", "upper"])
def test_the_models_load_and_step_warning_free(xml):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = mujoco.MjModel.from_xml_path(str(xml))
    d = mujoco.MjData(m)
    assert m.na == m.nu and (m.actuator_dyntype == mujoco.mjtDyn.mjDYN_PID).all()
    rng = np.random.default_rng(6)
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    for _ in range(300):
        d.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(m, d, 10)
    assert sum(w.number for w in d.warning) == 0
    assert np.isfinite(d.qpos).all()


def test_raw_mj_step_with_the_target_as_ctrl_is_the_upper_body_step():
    body = UpperBody("physics", twin=False)
    m = body.model
    d = mujoco.MjData(m)
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, body.data, state, spec)
    mujoco.mj_setState(m, d, state, spec)
    for t in _actions(60, body.ranges[:, 0], body.ranges[:, 1], seed=7):
        body.step(t)
        d.ctrl[:] = t
        mujoco.mj_step(m, d, body.substeps)
        np.testing.assert_array_equal(d.qpos, body.data.qpos)
        np.testing.assert_array_equal(d.act, body.data.act)


def test_mujoco_rollout_of_the_targets_is_the_upper_body_trajectory():
    body = UpperBody("physics")  # steps its skinless twin (the same dynamics)
    m = body.model
    d = mujoco.MjData(m)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(body.model, body.data, state0, spec)
    targets = _actions(40, body.ranges[:, 0], body.ranges[:, 1], seed=8)
    want = []
    for t in targets:
        body.step(t)
        want.append(body.data.qpos.copy())
    ctrl = np.repeat(targets, body.substeps, axis=0)
    state, _ = rollout.rollout(m, d, state0, ctrl[None])
    qpos = state[0, body.substeps - 1 :: body.substeps, 1 : 1 + m.nq]
    np.testing.assert_array_equal(qpos, np.array(want))
