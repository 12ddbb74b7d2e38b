"""Benchmarks of mjgoals. Run: ``python scripts/bench.py [SECTION ...]``.

Sections (default: all):

* ``env``: environment steps per second, both modes, fast path (``task.fast_step``, touch
  included) and ``Environment.step``; in physics mode also the floor, MuJoCo's own
  ``mj_step(model, data, nstep=substeps)`` on the shipped model, and the ratio; and where a
  fast-path step's time goes.
* ``tracking``: tracking error (commanded vs reached joint angles) on a smooth random
  trajectory and on the reset manoeuvre, the contact-policy comparison and the joint-limit
  overshoot under the three probes (``mjgoals.body.probes``), in physics mode.
* ``render``: off-screen render frames per second.
* ``agent``: end to end, agent + body timesteps per second of ``mjgoals run`` (the runner's
  hot loop with logging, no progress bar), both modes, one process, the compiled loop and the
  Python reference loop in alternating runs, and in physics mode the ratio to the bare
  ``mj_step`` floor; then a profile of one
  kinematic timestep: the agent kernel alone (replaying recorded real inputs), the body's fast
  step alone, the rest (the runner's loop), and the kernel's parts. For a sampling profile of
  a whole run, function by function, see ``scripts/perf_profile.py``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

# One core, as the targets are stated: BLAS threads (the agent's construction calls LAPACK
# once) only contend with the loop on a busy machine; set before numpy loads BLAS.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

import mjgoals.body  # noqa: E402, F401  (selects the GL backend first)
from mjgoals.body import probes  # noqa: E402
from mjgoals.body.model import JOINT_RANGES, SCENE_XML  # noqa: E402
from mjgoals.task import load  # noqa: E402

LO, HI = JOINT_RANGES[:, 0], JOINT_RANGES[:, 1]
smooth_trajectory = probes.smooth_trajectory


def _rate(fn, n: int) -> float:
    """Calls per second of fn(k) for k in range(n)."""
    t0 = time.perf_counter()
    for k in range(n):
        fn(k)
    return n / (time.perf_counter() - t0)


def _profile_fast_step(env, traj, n: int) -> None:
    """Microseconds per call of each part of a physics-mode ``task.fast_step``."""
    import mujoco

    task, physics = env.task, env.physics
    m, d = physics.model.ptr, physics.data.ptr
    touch_out = np.zeros(physics.n_sensors)
    env.reset()
    parts = {
        "task.fast_step (all of it)": lambda k: task.fast_step(physics, traj[k]),
        "  physics.fast_step": lambda k: physics.fast_step(traj[k]),
        "    mj_step(nstep=substeps)": lambda k: mujoco.mj_step(m, d, physics.substeps),
        "    mj_kinematics": lambda k: mujoco.mj_kinematics(m, d),
        "    servo + action check": lambda k: physics.apply_target(traj[k]),
        "  touch model observe": lambda k: task.touch_model.observe(physics, touch_out),
        "  touch -> sensordata": lambda k: physics.touch_sensordata().__setitem__(
            slice(None), touch_out
        ),
    }
    for name, fn in parts.items():
        print(f"    {name:32s} {1e6 / _rate(fn, n):7.2f} us")


def bench_env(n: int = 30000) -> None:
    import mujoco

    print("== env: steps per second (one core) ==")
    traj = smooth_trajectory(n)
    for mode in ("kinematic", "physics"):
        env = load(mode)
        env.reset()
        task, physics = env.task, env.physics
        for k in range(200):  # warm up numba and caches
            task.fast_step(physics, traj[k])
        fast = _rate(lambda k, t=task, p=physics: t.fast_step(p, traj[k]), n)
        env.reset()
        slow = _rate(lambda k, e=env: e.step(traj[k]), n // 5)
        print(
            f"{mode:9s}  fast path (task.fast_step, touch incl.): {fast:9.0f} steps/s   "
            f"Environment.step: {slow:7.0f} steps/s"
        )
    # The floor: MuJoCo's own step on the shipped model, ctrl set from numpy, nothing else.
    # Measured in alternating blocks with the fast path (best block of each), so that a
    # change of machine load between the two does not skew the ratio.
    m = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    d = mujoco.MjData(m)
    env = load("physics")
    env.reset()
    substeps = env.physics.substeps

    def bare(k):
        d.ctrl[:] = traj[k]
        mujoco.mj_step(m, d, substeps)

    def fast_step(k, t=env.task, p=env.physics):
        t.fast_step(p, traj[k])

    for k in range(200):
        bare(k)
        fast_step(k)
    floor, fast = 0.0, 0.0
    for _ in range(5):
        floor = max(floor, _rate(bare, n // 5))
        fast = max(fast, _rate(fast_step, n // 5))
    print(
        f"physics floor: bare mujoco.mj_step(model, data, nstep={substeps}): {floor:9.0f} "
        f"steps/s; fast path (same blocks) {fast:9.0f} steps/s; fast path / floor = "
        f"{fast / floor:.2f}"
    )
    print(f"  where a physics fast-path step goes ({n // 3} calls each):")
    _profile_fast_step(load("physics"), traj, n // 3)


def _contacts(physics) -> tuple[int, float]:
    d = physics.data.ptr
    if d.ncon == 0:
        return 0, 0.0
    return d.ncon, float(-min(0.0, d.contact.dist[: d.ncon].min()))


def tracking(contacts: str, n: int = 20000, seed: int = 0) -> dict:
    env = load("physics", contacts=contacts)
    env.reset()
    task, physics = env.task, env.physics
    traj = smooth_trajectory(n, seed)
    err = np.empty((n, 6))
    ncon_steps = 0
    max_pen = 0.0
    touched = 0
    for k in range(n):
        touch = task.fast_step(physics, traj[k])
        err[k] = physics.data.qpos[:6] - traj[k]
        c, pen = _contacts(physics)
        ncon_steps += c > 0
        max_pen = max(max_pen, pen)
        touched += touch.max() > 0.1
    a = np.abs(err)
    per_step = a.max(axis=1)
    return {
        "contacts": contacts,
        "median_abs_err": float(np.median(a)),
        "p95_abs_err": float(np.percentile(a, 95)),
        "median_worst_joint": float(np.median(per_step)),
        "frac_steps_contact": ncon_steps / n,
        "max_penetration": max_pen,
        "frac_steps_touched": touched / n,
        "warnings": int(sum(w.number for w in physics.data.ptr.warning)),
    }


def random_targets(contacts: str, n: int = 300, seed: int = 1) -> float:
    """Median distance [rad] between uniformly random postures held for 50 steps and the
    reached posture (the issue's probe)."""
    env = load("physics", contacts=contacts)
    env.reset()
    rng = np.random.default_rng(seed)
    d = []
    for _ in range(n):
        target = rng.uniform(LO, HI)
        for _ in range(50):
            env.task.fast_step(env.physics, target)
        d.append(np.linalg.norm(env.physics.data.qpos[:6] - target))
    return float(np.median(d))


def reset_error(contacts: str = "hands", seed: int = 2, n: int = 200) -> np.ndarray:
    """Worst-joint |theta| after k = 1..10 steps of commanding theta = 0 from random postures;
    returns (10,) medians and the fraction within 0.05 rad after 10 steps."""
    env = load("physics", contacts=contacts)
    env.reset()
    rng = np.random.default_rng(seed)
    res = np.empty((n, 10))
    for i in range(n):
        target = rng.uniform(LO, HI)
        for _ in range(60):
            env.task.fast_step(env.physics, target)
        for k in range(10):
            env.task.fast_step(env.physics, np.zeros(6))
            res[i, k] = np.abs(env.physics.data.qpos[:6]).max()
    return res


def limit_overshoot(contacts: str) -> dict:
    """Joint-limit overshoot [rad] (max, p99 after each env step, max over all substeps) under
    the probes of mjgoals.body.probes."""
    env = load("physics", contacts=contacts)
    runs = (
        ("random", probes.random_target_probe, 3000, (0, 1)),
        ("corner", probes.corner_target_probe, 20000, (0, 1, 2)),
        ("smooth", probes.smooth_probe, 20000, (0, 1)),
    )
    out = {}
    for name, probe, n, seeds in runs:
        values = np.concatenate([probe(env, n, seed=s) for s in seeds])
        within = max(probe(env, n, seed=s, within_step=True).max() for s in seeds)
        out[name] = (float(values.max()), float(np.percentile(values, 99)), float(within))
    values = probes.push_probe(env)
    within = probes.push_probe(env, within_step=True)
    out["push"] = (float(values.max()), float(np.percentile(values, 99)), float(within.max()))
    return out


def raw_model_random_ctrl(seconds: float = 20.0, seed: int = 0) -> tuple[int, float]:
    """(MuJoCo warnings, max overshoot [rad]) of the shipped MJCF stepped with uniformly random
    ctrl in ctrlrange, changed every 20 ms."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(seed)
    worst = 0.0
    for k in range(int(seconds / m.opt.timestep)):
        if k % 10 == 0:
            d.ctrl[:] = rng.uniform(m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1])
        mujoco.mj_step(m, d)
        worst = max(worst, probes.overshoot(d.qpos[:6]))
    return int(sum(w.number for w in d.warning)), worst


def bench_tracking() -> None:
    print("== tracking: physics mode, smooth random trajectory (20000 steps) ==")
    for contacts in ("none", "hands", "all"):
        r = tracking(contacts)
        rt = random_targets(contacts)
        print(
            f"contacts={contacts:5s} |err| median {r['median_abs_err']:.4f} rad, "
            f"p95 {r['p95_abs_err']:.4f}, worst-joint median {r['median_worst_joint']:.4f}; "
            f"steps with contact {100 * r['frac_steps_contact']:.1f}%, max penetration "
            f"{r['max_penetration']:.4f}; steps touched {100 * r['frac_steps_touched']:.1f}%; "
            f"random-posture probe: median |reached - target| {rt:.3f} rad; "
            f"warnings {r['warnings']}"
        )
    res = reset_error("hands")
    med = np.median(res, axis=0)
    print(
        "reset (command theta=0 from random postures, contacts=hands): median worst-joint "
        "|theta| after k steps: " + " ".join(f"{v:.3f}" for v in med)
    )
    print(
        f"  within 0.05 rad after 10 steps: {100 * np.mean(res[:, -1] < 0.05):.0f}%, "
        f"within 0.2 rad: {100 * np.mean(res[:, -1] < 0.2):.0f}%"
    )
    print("joint-limit overshoot [rad], max / p99 after env steps / max within steps (random:")
    print("2 x 3000 steps of a new random target each step; corner: 3 x 20000 steps of a new")
    print("random corner of the action spec; smooth: 2 x 20000 steps full range; push: a hand")
    print("presses a link):")
    for contacts in ("none", "hands", "all"):
        o = limit_overshoot(contacts)
        print(
            f"  contacts={contacts:5s} "
            + "  ".join(f"{k} {v[0]:.4f} / {v[1]:.4f} / {v[2]:.4f}" for k, v in o.items())
        )
    for contacts in ("hands", "all"):
        env = load("physics", contacts=contacts)
        smooth = sum(
            probes.hand_link_crossings(env, probes.smooth_trajectory(3000, s)) for s in range(4)
        )
        rng = np.random.default_rng(0)
        rand = sum(probes.hand_link_crossings(env, rng.uniform(LO, HI, (3000, 6))) for _ in "ab")
        print(
            f"hands through links (contacts={contacts}): {smooth} in 4 x 3000 smooth steps, "
            f"{rand} in 2 x 3000 random-target steps"
        )
    warn, worst = raw_model_random_ctrl()
    print(
        f"shipped MJCF, 20 s of random ctrl in ctrlrange (no servo bounds): MuJoCo warnings "
        f"{warn}, max overshoot {worst:.4f} rad"
    )


def bench_render(n: int = 200, width: int = 320, height: int = 240) -> None:
    print(f"== render: {width}x{height} off-screen ==")
    from mjgoals.body.rendering import Renderer, gl_available

    ok, why = gl_available()
    if not ok:
        print("skipped:", why)
        return
    env = load("kinematic")
    env.reset()
    traj = smooth_trajectory(n)
    with Renderer(env.physics, width, height) as r:
        r.render(np.zeros(30))
        t0 = time.perf_counter()
        for k in range(n):
            touch = env.task.fast_step(env.physics, traj[k])
            r.render(touch)
        print(f"{n / (time.perf_counter() - t0):.0f} frames/s ({why})")


def _run_ctrls(n: int) -> np.ndarray:
    """(n, nu) the servo's ctrl after each body step of the first n body steps of a physics
    learning run (seed 0): the run's own workload for the floor."""
    from mjgoals.agent.agent import TRIAL_END, Agent
    from mjgoals.config import load_config
    from mjgoals.task import make_env

    cfg = load_config(sets=["body.mode=physics", "run.seed=0"])
    env = make_env(cfg)
    agent = Agent.for_env(cfg, 0, env)
    physics = env.physics
    physics.set_posture(agent.body.rest)
    touch, posture = np.zeros(physics.n_sensors), physics.data.qpos[:6]
    out = []
    while len(out) < n:
        if agent.step(touch, posture) == TRIAL_END:
            physics.set_posture(agent.body.rest)
            continue
        touch = env.task.fast_step(physics, agent.action)
        out.append(physics.data.ctrl.copy())
    return np.array(out)


def _floor_rate(ctrls: np.ndarray, repeats: int = 3) -> float:
    """Bare ``mujoco.mj_step(model, data, nstep=substeps)`` per second on the run's model,
    replaying ``ctrls`` (n, nu) from rest (ctrl set from numpy each step, nothing else): the
    physics floor. Best of ``repeats``."""
    import mujoco

    physics = load("physics").physics  # the run's own model (as built, flags included)
    m = physics.model.ptr
    substeps = physics.substeps
    best = 0.0
    for _ in range(repeats):
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        best = max(best, _rate(lambda k, d=d: _bare_step(m, d, ctrls[k], substeps), len(ctrls)))
    return best


def _bare_step(m, d, ctrl, substeps: int) -> None:
    import mujoco

    d.ctrl[:] = ctrl
    mujoco.mj_step(m, d, substeps)


def bench_agent(timesteps: int = 200_000, repeats: int = 3) -> None:
    """End-to-end timesteps/s of the learning run (compilation excluded by a warm-up run).

    Both loops of the runner: the compiled one (the default, ``run(fast_loop=True)``) and the
    Python reference loop (``fast_loop=False``), in alternating runs (median of ``repeats``
    each), so that a change of machine load hits both alike; in physics mode also the bare
    ``mj_step`` floor, measured between the runs, and the ratio. "loop" is the run's own
    rate (``timesteps_per_second`` of its summary: the trial loop and its logs, without the
    run's setup). The benchmark evaluations along learning are off here
    (``benchmark.schedule=linear``, ``benchmark.evaluations=0``: only the final one, after the
    clock stops for "loop"): this measures learning; an evaluation's own cost is printed
    after."""
    import tempfile

    from mjgoals.config import load_config
    from mjgoals.run.runner import run

    print(
        f"agent + body, end to end ({timesteps:,} timesteps, seed 0, early stop off; "
        f"median of {repeats} alternating runs):"
    )
    rates = {}
    with tempfile.TemporaryDirectory() as tmp:
        for mode in ("kinematic", "physics"):
            sets = [
                f"body.mode={mode}",
                "run.stop_when_converged=false",
                "run.seed=0",
                "benchmark.schedule=linear",
                "benchmark.evaluations=0",
            ]
            n = timesteps if mode == "kinematic" else timesteps // 2
            for fast in (True, False):
                t0 = time.perf_counter()
                run(
                    load_config(sets=[*sets, "run.timesteps=2000"]),
                    f"{tmp}/warm-{mode}-{fast}",
                    progress=False,
                    fast_loop=fast,
                )
                if fast:
                    print(
                        f"  {mode}: first run in this process (compile / cache load) "
                        f"{time.perf_counter() - t0:.2f} s"
                    )
            ctrls = _run_ctrls(n // 10) if mode == "physics" else None
            got = {True: [], False: []}
            loop = {True: [], False: []}
            floors = []
            summ = None
            for r in range(repeats):
                for fast in (True, False):
                    t0 = time.perf_counter()
                    summ = run(
                        load_config(sets=[*sets, f"run.timesteps={n}"]),
                        f"{tmp}/{mode}-{fast}-{r}",
                        progress=False,
                        fast_loop=fast,
                    )
                    got[fast].append(n / (time.perf_counter() - t0))
                    loop[fast].append(summ["timesteps_per_second"])
                if mode == "physics":
                    floors.append(_floor_rate(ctrls, 1))
            fast_rate = float(np.median(got[True]))
            slow_rate = float(np.median(got[False]))
            rates[mode] = fast_rate
            print(
                f"  {mode:9s}: compiled loop {fast_rate:10,.0f} timesteps/s   Python loop "
                f"{slow_rate:10,.0f} timesteps/s   (x{fast_rate / slow_rate:.2f}; "
                f"{summ['trials']} trials, {summ['goals_competent']} goals competent)"
            )
            print(
                f"  {'':9s}  loop only: {np.median(loop[True]):10,.0f}"
                f"{'':17s}{np.median(loop[False]):10,.0f}"
            )
            t0 = time.perf_counter()
            _evaluate_once(f"{tmp}/{mode}-True-0")
            print(f"  {'':9s}  one benchmark evaluation: {time.perf_counter() - t0:.2f} s")
            if mode == "physics":
                floor = float(np.median(floors))
                print(
                    f"  physics floor: bare mj_step(nstep=substeps), the run's own ctrl replayed "
                    f"{floor:10,.0f} steps/s;\n  "
                    f"compiled loop / floor = {fast_rate / floor:.2f}, "
                    f"Python loop / floor = {slow_rate / floor:.2f}"
                )
    profile_agent(timesteps // 2, rates["kinematic"])


def _evaluate_once(run_dir: str) -> None:
    """One self-touch benchmark evaluation of a finished run's agent (its own mode)."""
    from mjgoals.agents.intrinsic_goals import paper_agent
    from mjgoals.benchmark import evaluate
    from mjgoals.run.checkpoint import load_agent
    from mjgoals.run.rundir import RunDir
    from mjgoals.task import make_env

    cfg = RunDir(run_dir).config()
    agent = paper_agent(cfg, load_agent(run_dir), np.random.SeedSequence(cfg.run.seed))
    k = cfg.benchmark.max_steps
    evaluate(lambda t: agent.recall(t, max_steps=k), env=make_env(cfg), max_steps=k)


def _best_of(fn, repeats: int = 5) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def profile_agent(n: int = 100_000, e2e_rate: float | None = None) -> None:
    """Where a kinematic timestep goes (microseconds, best of 5 repeats)."""
    from numba import njit

    from mjgoals.agent.agent import TRIAL_END, Agent
    from mjgoals.agent.goal_generator import observe_touch, som_learn, som_step
    from mjgoals.agent.motor_controller import readout, reservoir_step, reservoir_step_memo
    from mjgoals.config import load_config
    from mjgoals.task import make_env

    cfg = load_config(sets=["body.mode=kinematic"])
    env = make_env(cfg)
    agent = Agent.for_env(cfg, 0, env)
    physics, task = env.physics, env.task
    touch, posture = np.zeros(30), physics.data.qpos[:6]
    inputs, actions = [], []
    for _ in range(n):  # record n real timesteps of a learning run from its start
        inputs.append((touch.copy(), posture.copy()))
        if agent.step(touch, posture) == TRIAL_END:
            physics.set_posture(np.zeros(6))
        else:
            actions.append(agent.action.copy())
            touch = task.fast_step(physics, agent.action)
    start = Agent.for_env(cfg, 0, env).state_dict()
    replay = Agent.for_env(cfg, 0, env)

    from mjgoals.agent.kernel import trial_step
    from mjgoals.body.collision import make_self_collision
    from mjgoals.body.compiled import CompiledBody, body_step

    T = np.array([t for t, _ in inputs])
    Q = np.array([p for _, p in inputs])
    A = np.array(actions)
    compiled_body = CompiledBody.build(physics, task.touch_model, make_self_collision(physics))
    touch_buf = np.zeros(T.shape[1])

    @njit
    def kernel_loop(params, state, memo, T, Q):
        for i in range(T.shape[0]):
            trial_step(params, state, memo, T[i], Q[i], False)

    @njit
    def body_loop(A, touch, buffers):
        for i in range(A.shape[0]):
            body_step(A[i], touch, buffers)

    def kernel():
        replay.load_state_dict(start)
        step = replay.stepper
        for t, p in inputs:
            step(t, p, False)

    def kernel_compiled():
        replay.load_state_dict(start)
        kernel_loop(replay.params, replay.state, replay.memo, T, Q)

    def body():
        for a in actions:
            task.fast_step(physics, a)

    def body_compiled():
        body_loop(A, touch_buf, compiled_body.buffers)

    kernel_compiled()
    body_compiled()
    k_us = _best_of(kernel) / n * 1e6
    b_us = _best_of(body) / len(actions) * 1e6 * len(actions) / n
    kc_us = _best_of(kernel_compiled) / n * 1e6
    bc_us = _best_of(body_compiled) / n * 1e6
    print(f"profile, kinematic, {n:,} recorded timesteps of a learning run (best of 5):")
    print("  Python loop (one call per timestep):")
    print(f"    agent kernel        {k_us:6.2f} us/timestep (dispatch of its 5 arguments included)")
    print(f"    body fast_step      {b_us:6.2f} us/timestep (MuJoCo kinematics + touch)")
    print("  compiled loop (calls inside one numba function):")
    print(f"    agent trial_step    {kc_us:6.2f} us/timestep")
    print(
        f"    body_step           {bc_us:6.2f} us/timestep (kinematics, touch, self-collision test)"
    )
    if e2e_rate:
        rest = 1e6 / e2e_rate - kc_us - bc_us
        print(
            f"    the rest            {rest:6.2f} us/timestep (end to end minus the two above: "
            "the trial loop and its logs, Python between compiled calls, run setup, checkpoints)"
        )

    P, S = agent.params, agent.state

    @njit
    def dispatch_only(P, S, touch, posture, collided):
        return 0

    t_, p_ = inputs[-1]
    m = 200_000
    d_us = _best_of(lambda: [dispatch_only(P, S, t_, p_, False) for _ in range(m)]) / m * 1e6

    M = agent.memo
    g_memo = int(np.argmax(M.length))  # a goal whose first steps the run memoised

    @njit
    def parts(P, S, M, g_memo, touch, reps, which):
        p, s = P[0], S[0]
        for _ in range(reps):
            if which == 0:
                reservoir_step(p.W_rr_T, p.W_gr, 3, s.pot, s.a, p.h, s.drive)
            elif which == 5:  # from rest, so that the memo's first step applies
                s.pot[:] = 0.0
                s.a[:] = 0.0
                reservoir_step_memo(p.W_rr_T, p.W_gr, g_memo, s.pot, s.a, p.h, s.drive, 0, M)
            elif which == 1:
                readout(s.W_out, s.a, s.z, False)
            elif which == 2:
                observe_touch(p, s, touch)
            elif which == 3:
                som_step(s.W_som, s.x_hat, s.x, s.y, s.neighbourhood, s.o, p.grid, 1.0, 0.1)
            else:
                som_learn(s.W_som, s.x_hat, s.neighbourhood, p.grid, s.psi, 1e-9, 0, 0, 0.0)

    touched = next(t for t, _ in inputs if (t > 0.1).sum() >= 3)
    names = (
        "reservoir step (computed)",
        "readout",
        "touch retina (3+ sensors)",
        "SOM step",
        "SOM learn",
        "reservoir step (memo replay)",
    )
    print(f"  kernel parts (in isolation): empty call with the same arguments {d_us:.2f} us")
    for which, name in enumerate(names):
        parts(P, S, M, g_memo, touched, 1, which)
        us = _best_of(lambda w=which: parts(P, S, M, g_memo, touched, 5000, w)) / 5000 * 1e6
        print(f"    {name:26s} {us:6.2f} us per call")


SECTIONS = {
    "env": bench_env,
    "tracking": bench_tracking,
    "render": bench_render,
    "agent": bench_agent,
    "profile": profile_agent,
}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("sections", nargs="*", choices=[*SECTIONS, []], default=[])
    args = p.parse_args(argv)
    for name in args.sections or list(SECTIONS):
        SECTIONS[name]()
    return 0


if __name__ == "__main__":
    sys.exit(main())
