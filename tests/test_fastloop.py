"""The compiled trial loop (mjgoals.run.fastloop) against the runner's Python loop.

The Python loop (``run(..., fast_loop=False)``) is the reference: the same config and seed must
give byte-identical run-directory files through both, in both body modes, with the collision
restart on and off, in random mode and with either trial reset; wall-clock fields aside.
"""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from numba import njit

from mjgoals.agent.agent import Agent
from mjgoals.agent.motor_controller import recurrent_drive, reservoir_step, reservoir_weights
from mjgoals.body.collision import ContactSelfCollision, make_self_collision
from mjgoals.body.compiled import CompiledBody, body_step, contacts_collide
from mjgoals.body.kinematics import body_line_into
from mjgoals.body.model import JOINT_RANGES, clip_angles, forward_kinematics
from mjgoals.body.physics import check_action
from mjgoals.config import load_config
from mjgoals.run.fastloop import CHUNK_TIMESTEPS, FastLoop
from mjgoals.run.job import benchmark_points
from mjgoals.run.runner import run
from mjgoals.run.state import Logs
from mjgoals.task import make_env

WALL_CLOCK = {"wall_seconds", "timesteps_per_second", "created", "when", "versions", "command"}


def _strip(obj):
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k not in WALL_CLOCK}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


def _npz(data: bytes) -> dict:
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _files(out) -> dict:
    """{name: comparable content} of a run directory: raw bytes, except JSON (wall-clock
    fields dropped) and npz archives whose arrays hold a wall-clock entry."""
    got = {}
    for path in sorted(out.iterdir()):
        if not path.is_file() or path.name.endswith(".lock") or path.name == "meta.json":
            continue
        data = path.read_bytes()
        name = "checkpoint.npz" if path.name.startswith("checkpoint-") else path.name
        if path.suffix == ".json":
            got[name] = _strip(json.loads(data))
        elif path.suffix == ".npz" and name == "checkpoint.npz":
            arrays = _npz(data)
            got[name] = {k: v for k, v in arrays.items() if k not in WALL_CLOCK}
        else:
            got[name] = data
    return got


def _assert_same(a: dict, b: dict) -> None:
    assert sorted(a) == sorted(b)
    for name in a:
        x, y = a[name], b[name]
        if isinstance(x, dict) and name.endswith(".npz"):
            assert sorted(x) == sorted(y), name
            for k in x:
                assert x[k].dtype == y[k].dtype and x[k].shape == y[k].shape, (name, k)
                assert x[k].tobytes() == y[k].tobytes(), (name, k)
        else:
            assert x == y, name


def _both(tmp_path, sets: list[str], monkeypatch, *, compiled: bool = True) -> dict:
    cfg = load_config(sets=sets)
    calls = []
    original = FastLoop.run_trials

    def counted(self, left, logs=None, **kw):
        if left:  # not the warm-up call, which runs no timestep
            calls.append(left)
        return original(self, left, logs, **kw)

    monkeypatch.setattr(FastLoop, "run_trials", counted)
    ref = run(cfg, tmp_path / "python", progress=False, fast_loop=False)
    assert not calls
    new = run(cfg, tmp_path / "compiled", progress=False, fast_loop=True)
    if compiled:
        # many trials per compiled call: it returns for a snapshot, a benchmark evaluation, a
        # chunk of CHUNK_TIMESTEPS, or, when a checkpoint is due at every trial end, each trial
        if cfg.run.checkpoint_seconds <= 0:
            assert new["trials"] <= len(calls) <= new["trials"] + 1
        else:
            most = (
                new["trials"] // cfg.run.snapshot_every
                + len(benchmark_points(cfg))
                + new["timesteps"] // CHUNK_TIMESTEPS
                + 2
            )
            assert 1 <= len(calls) <= most
            if new["trials"] > 100:
                assert len(calls) < new["trials"] / 5
    else:
        assert not calls  # no compiled form: the Python loop
    assert _strip(ref) == _strip(new)
    _assert_same(_files(tmp_path / "python"), _files(tmp_path / "compiled"))
    return new


CASES = {
    "kinematic": ["body.mode=kinematic", "run.timesteps=30000"],
    "kinematic-no-restart": [
        "body.mode=kinematic",
        "run.timesteps=30000",
        "motor_controller.collision_restart=false",
    ],
    "kinematic-random": ["body.mode=kinematic", "run.timesteps=30000", "run.random=true"],
    "physics": ["body.mode=physics", "run.timesteps=30000"],
    "physics-no-restart": [
        "body.mode=physics",
        "run.timesteps=20000",
        "motor_controller.collision_restart=false",
    ],
    "physics-random": ["body.mode=physics", "run.timesteps=15000", "run.random=true"],
    "physics-move": ["body.mode=physics", "run.timesteps=15000", "body.trial_reset=move"],
    "physics-contact-touch": ["body.mode=physics", "run.timesteps=8000", "touch.model=contact"],
}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(CASES))
def test_compiled_loop_gives_the_python_loops_run(tmp_path, monkeypatch, case):
    sets = [*CASES[case], "run.seed=3", "run.stop_when_converged=false"]
    s = _both(tmp_path, sets, monkeypatch, compiled="contact" not in case)
    assert s["trials"] > 100


def test_short_runs_agree_with_checkpoints_and_snapshots_on_the_way(tmp_path, monkeypatch):
    # checkpoints every trial end, snapshots every 5 trials: the per-trial Python part runs
    # with the compiled loop in between, and the restart flag is exercised in kinematic mode
    sets = [
        "body.mode=kinematic",
        "run.timesteps=4000",
        "run.seed=1",
        "run.checkpoint_seconds=0",
        "run.snapshot_every=5",
    ]
    s = _both(tmp_path, sets, monkeypatch)
    assert s["trials"] > 20


def test_trials_limit_paths_agree(tmp_path, monkeypatch):
    sets = ["body.mode=kinematic", "run.trials=57", "run.seed=2", "run.timesteps=0"]
    assert _both(tmp_path, sets, monkeypatch)["trials"] == 57


def test_compiled_form_exists_for_gaussian_touch_only():
    cfg = load_config(sets=["body.mode=physics"])
    env = make_env(cfg)
    agent = Agent.for_env(cfg, 0, env)
    test = make_self_collision(env.physics)
    assert FastLoop.build(agent, env, test, threshold=0.1) is not None
    assert FastLoop.build(agent, env, None, threshold=0.1) is not None
    cfg = load_config(sets=["body.mode=physics", "touch.model=contact"])
    env = make_env(cfg)
    assert FastLoop.build(agent, env, make_self_collision(env.physics), threshold=0.1) is None


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_body_step_equals_task_fast_step_and_collision_test(mode):
    """One compiled body step against task.fast_step + the self-collision test, from the same
    state, over random targets (many collide, some outside the joint limits)."""
    cfg = load_config(sets=[f"body.mode={mode}"])
    env_a, env_b = make_env(cfg), make_env(cfg)
    env_a.reset()
    env_b.reset()
    test_a = make_self_collision(env_a.physics)
    body = CompiledBody.build(
        env_b.physics, env_b.task.touch_model, make_self_collision(env_b.physics)
    )
    touch_b = np.zeros(env_b.physics.n_sensors)
    rng = np.random.default_rng(0)
    hits = 0
    steps = 1000
    for _ in range(steps):
        target = rng.uniform(-0.3, 3.5, 6)
        touch_a = env_a.task.fast_step(env_a.physics, target)
        hit_a = test_a()
        hit_b = body_step(target, touch_b, body.buffers)
        assert touch_a.tobytes() == touch_b.tobytes()
        assert env_a.physics.get_state().tobytes() == env_b.physics.get_state().tobytes()
        assert env_a.physics.data.site_xpos.tobytes() == env_b.physics.data.site_xpos.tobytes()
        assert bool(hit_b) == hit_a
        hits += hit_a
    assert 5 < hits < steps - 5  # both outcomes occur (physics: ~99 % of steps collide)
    assert body_step(np.full(6, np.nan), touch_b, body.buffers) < 0  # refused, nothing done


@njit(cache=True, fastmath={"reassoc", "contract"})
def _reservoir_step_before_blocking(W_T, W_gr, goal, pot, a, h, drive):
    # verbatim the reservoir step before recurrent_drive (the reference for bit equality)
    n = pot.shape[0]
    drive[:] = 0.0
    for k in range(n):
        ak = a[k]
        if ak != 0.0:
            row = W_T[k]
            for i in range(n):
                drive[i] += ak * row[i]
    if goal >= 0:
        gin = W_gr[goal]
        for i in range(n):
            pot[i] += h * (-pot[i] + drive[i] + gin[i])
    else:
        for i in range(n):
            pot[i] += h * (-pot[i] + drive[i])
    for i in range(n):
        v = pot[i]
        a[i] = np.tanh(v) if v > 0.0 else 0.0


@pytest.mark.parametrize("n", [8, 9, 15, 16, 17, 150, 200, 203, 1000])
def test_blocked_reservoir_step_is_bit_identical_to_the_plain_loop(n):
    rng = np.random.default_rng(n)
    W_T = reservoir_weights(n, 0.5, 0.1, 0.01, rng).T.copy()
    W_gr = rng.standard_normal((4, n))
    pot = rng.standard_normal(n)
    a = np.where(pot > 0, np.tanh(pot), 0.0)
    pot_ref, a_ref = pot.copy(), a.copy()
    drive, drive_ref = np.zeros(n), np.zeros(n)
    for t in range(200):  # a trajectory of the reservoir, goals switching on and off
        goal = (t // 50) - 1
        reservoir_step(W_T, W_gr, goal, pot, a, 0.1, drive)
        _reservoir_step_before_blocking(W_T, W_gr, goal, pot_ref, a_ref, 0.1, drive_ref)
        assert drive.tobytes() == drive_ref.tobytes()
        assert pot.tobytes() == pot_ref.tobytes() and a.tobytes() == a_ref.tobytes()
    assert 0 < np.count_nonzero(a) < n  # both branches of the active-unit test ran
    # all units active, and none
    ones, out = np.ones(n), np.zeros(n)
    recurrent_drive(W_T, ones, out)
    ref = np.zeros(n)
    for k in range(n):
        ref += W_T[k]
    np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-12)
    recurrent_drive(W_T, np.zeros(n), out)
    assert not out.any()


def _fk_numpy(a):
    """A plain-numpy statement of the body line (docs/model.md): the oracle of the kernel."""
    th = np.minimum(np.maximum(a, JOINT_RANGES[:, 0]), JOINT_RANGES[:, 1])
    right = np.array([1.0, 0.0]) + np.cumsum(
        np.stack([np.cos(np.cumsum(th[3:])), np.sin(np.cumsum(th[3:]))], axis=1), axis=0
    )
    phi = -th[:3]
    phi[0] += np.pi
    left = np.array([-1.0, 0.0]) + np.cumsum(
        np.stack([np.cos(np.cumsum(phi)), np.sin(np.cumsum(phi))], axis=1), axis=0
    )
    return np.concatenate([left[::-1], [[-1.0, 0.0], [1.0, 0.0]], right])


def test_forward_kinematics_is_the_one_kernel_and_matches_its_statement():
    """forward_kinematics (Python callers) is the kernel the compiled loop records its match
    chains with (one code, so the same bits on every path), and agrees with a plain numpy
    statement of the body line to rounding."""
    rng = np.random.default_rng(0)
    angles = rng.uniform(-1.0, 5.5, (5000, 6))  # many outside the joint limits
    angles[::7] = np.where(rng.random((len(angles[::7]), 6)) < 0.5, -0.0, 0.0)
    angles[1::7] = JOINT_RANGES[:, 1]
    lo, hi = JOINT_RANGES[:, 0].copy(), JOINT_RANGES[:, 1].copy()
    pts = np.empty((8, 2))
    for a in angles:
        got = forward_kinematics(a)
        body_line_into(a, lo, hi, pts)
        assert got.tobytes() == pts.tobytes()
        np.testing.assert_allclose(got, _fk_numpy(a), rtol=0, atol=1e-13)
    assert np.isnan(forward_kinematics(np.full(6, np.nan))[0]).all()


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_compiled_set_posture_equals_physics_set_posture(mode):
    cfg = load_config(sets=[f"body.mode={mode}"])
    env_a, env_b = make_env(cfg), make_env(cfg)
    body = CompiledBody.build(env_b.physics, env_b.task.touch_model, None)
    rng = np.random.default_rng(1)
    for _ in range(20):
        for _ in range(5):  # move somewhere (velocities, warm start, servo memory non-zero)
            target = rng.uniform(0.0, 3.5, 6)
            env_a.task.fast_step(env_a.physics, target)
            env_b.task.fast_step(env_b.physics, target)
        rest = rng.uniform(-0.5, 4.5, 6)
        env_a.physics.set_posture(rest)
        body.set_posture(clip_angles(check_action(rest)))
        for name in ("qpos", "qvel", "qacc_warmstart", "ctrl", "userdata", "site_xpos", "qacc"):
            a, b = getattr(env_a.physics.data, name), getattr(env_b.physics.data, name)
            assert a.tobytes() == b.tobytes(), name
        assert env_a.physics.get_state().tobytes() == env_b.physics.get_state().tobytes()


def _loop_for(mode: str):
    cfg = load_config(sets=[f"body.mode={mode}"])
    env = make_env(cfg)
    agent = Agent.for_env(cfg, 0, env)
    return agent, env, FastLoop.build(agent, env, make_self_collision(env.physics), threshold=0.1)


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_a_non_finite_command_is_refused_like_the_python_path(mode):
    agent, env, fast = _loop_for(mode)
    agent.params[0]["rest"][2] = np.nan  # the reset window commands a NaN
    before = env.physics.get_state().copy()
    with pytest.raises(ValueError, match="action must be 6 finite numbers") as got:
        fast.run(10)
    assert env.physics.get_state().tobytes() == before.tobytes()  # the body did not step
    agent2, env2, _ = _loop_for(mode)
    agent2.params[0]["rest"][2] = np.nan
    assert agent2.step(np.zeros(30), env2.physics.data.qpos[:6]) == 0
    with pytest.raises(ValueError) as want:
        env2.task.fast_step(env2.physics, agent2.action)
    assert str(got.value) == str(want.value)


def test_random_statistics_buffers_are_checked():
    agent, env, fast = _loop_for("kinematic")
    logs = Logs(n_sensors=30)
    logs.touched_count = np.zeros(30)  # float, not int64
    with pytest.raises(ValueError, match="touched_count"):
        fast.run(10, logs)
    logs = Logs(n_sensors=30)
    logs.touch_sum = np.zeros(29)
    with pytest.raises(ValueError, match="touch_sum"):
        fast.run(10, logs)
    assert agent.timestep == 0  # refused before any timestep


def test_coverage_buffer_is_checked():
    agent, env, fast = _loop_for("kinematic")
    for bad in (np.zeros((2, 30)), np.zeros((2, 29), dtype=np.int64), np.zeros(60, np.int64)):
        with pytest.raises(ValueError, match="coverage"):
            fast.run(10, coverage=bad)
    assert agent.timestep == 0


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_compiled_coverage_equals_hand_touch_at_every_body_step(mode):
    """The compiled loop's coverage, one timestep per call, against hand_touch of the
    body's positions after each body step (the reference loop's computation)."""
    from mjgoals.benchmark import COVERAGE_THRESHOLD, hand_touch

    agent, env, fast = _loop_for(mode)
    physics, tm = env.physics, env.task.touch_model
    mine = np.zeros((2, 30), dtype=np.int64)
    want = np.zeros((2, 30), dtype=np.int64)
    touched = 0
    for _ in range(3000):
        code = fast.run(1, coverage=mine)
        if code >= 2:  # TRIAL_END: no body step
            fast.set_clipped_posture(clip_angles(check_action(agent.body.rest)))
            continue
        if fast.touch.any():
            touched += 1
            sens, hands = physics.fast_positions()
            terms = hand_touch(sens, hands, tm)
            assert fast.cov_hand.tobytes() == terms.tobytes()  # each hand's term, bit for bit
            want += terms >= COVERAGE_THRESHOLD
        assert np.array_equal(mine, want)
    assert touched > 50 and (want > 0).sum() > 10


@pytest.mark.parametrize("tolerance", [0.0, 0.02])
def test_compiled_contact_test_answers_like_contact_self_collision(tolerance):
    """Teleported random postures (touching, crossing, apart): the compiled "contacts" test
    with its bounding-sphere pre-check gives the answer of ContactSelfCollision."""
    env = make_env(load_config(sets=["body.mode=physics"]))
    physics = env.physics
    test = ContactSelfCollision(physics, tolerance=tolerance)
    body = CompiledBody.build(physics, env.task.touch_model, test).buffers
    rng = np.random.default_rng(2)
    hits = 0
    near = 0
    for _ in range(3000):
        physics.set_posture(rng.uniform(0.0, 4.4, 6))
        want = test()
        got = contacts_collide(body.ints, body.pairs, body.limit, body.geom_xpos, body.geom_rbound)
        assert got == want
        hits += want
        near += min(test.distances()) < 0.05
    assert 100 < hits < 2900 and near > hits


def test_the_per_timestep_loop_is_compiled_without_reference_counting():
    # docs: mjgoals/run/fastloop.py; the refcount pairs cost ~10% of a timestep
    from mjgoals.body import touch
    from mjgoals.run.fastloop import trial_loop

    assert trial_loop.targetoptions.get("_nrt") is False
    assert body_step.targetoptions.get("_nrt") is False
    # the body's touch kernels are compiled on their own (their own flags): without the flag
    # they made ~20 refcount pairs per timestep (3.6% of it in scripts/perf_profile.py)
    for kernel in (
        touch.gaussian_observe_kernel,
        touch.gaussian_touch_kernel,
        touch.gather_xy,
        touch.touch_one_hand,
    ):
        assert kernel.targetoptions.get("_nrt") is False, kernel


def _agent_state(agent) -> dict:
    return {k: v.tobytes() for k, v in agent.state_dict().items()}


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_the_reservoir_memo_changes_no_bit_of_a_learning_run(mode):
    """Two agents of one config and seed, with and without the reservoir memo
    (mjgoals.agent.motor_controller.ReservoirMemo), each on its own body: the whole agent
    state, scratch included, is the same bytes at every trial end."""
    cfg = load_config(sets=[f"body.mode={mode}"])
    loops = []
    for memo_bytes in (None, 0):
        env = make_env(cfg)
        kw = {} if memo_bytes is None else {"memo_bytes": memo_bytes}
        agent = Agent.for_env(cfg, 3, env, **kw)
        fast = FastLoop.build(agent, env, make_self_collision(env.physics), threshold=0.1)
        loops.append((agent, env, fast))
    (with_memo, env_a, fast_a), (without, env_b, fast_b) = loops
    assert without.memo.pot.shape[1] == 0 and with_memo.memo.pot.shape[1] == 99
    rest = clip_angles(np.zeros(6))
    timesteps = 20_000 if mode == "kinematic" else 4_000
    trials = 0
    while with_memo.timestep < timesteps:
        code_a, code_b = fast_a.run(timesteps), fast_b.run(timesteps)
        assert code_a == code_b
        assert _agent_state(with_memo) == _agent_state(without), with_memo.timestep
        assert env_a.physics.get_state().tobytes() == env_b.physics.get_state().tobytes()
        fast_a.set_clipped_posture(rest)
        fast_b.set_clipped_posture(rest)
        trials += 1
    assert trials > 50
    assert (with_memo.memo.length > 0).sum() >= 4  # goals were pursued and replayed
    assert without.memo.length.sum() == 0
