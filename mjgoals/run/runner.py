"""The main job: run the agent on the body, log every trial, checkpoint, and summarise.

One timestep is one agent step plus, unless the trial ended, one body step (its touch and
self-collision test). Where the body has a compiled form (the gaussian touch) whole trials
and their logs run in one compiled call (:mod:`mjgoals.run.fastloop`), returning to Python for
snapshots, benchmark points, checkpoints and signals; otherwise the hot loop talks to the
body through the task's documented fast path (``task.fast_step(physics, action) -> touch``)
instead of ``dm_env`` time steps. Both loops give byte-identical run directories. Every body
step also counts the self-touch coverage (``coverage.npz``), and the self-touch benchmark is
evaluated along learning and at the end (``benchmark.csv``) through the agent interface's
recall (:mod:`mjgoals.agents.intrinsic_goals`), on copies of the agent and environments of its
own, so evaluating does not change learning.

A run holds its directory's lock (:mod:`mjgoals.run.lock`) from start to end, writes its first
checkpoint at timestep 0 and then one every ``run.checkpoint_seconds``; a SIGINT/SIGTERM
checkpoints at the next trial end and stops. Files and their schema: ``docs/rundir.md``.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from mjgoals.agent.agent import ACTIVE_STEP, BAD_INPUT, TRIAL_END, Agent, change_since
from mjgoals.agent.predictor import COMPETENT
from mjgoals.agents import PAPER_AGENTS
from mjgoals.agents.intrinsic_goals import paper_agent
from mjgoals.benchmark import COVERAGE_THRESHOLD, evaluate, hand_touch, load_targets
from mjgoals.body import Body, body_from_config, line_drawing
from mjgoals.body.compiled import quiet_timers
from mjgoals.body.physics import check_action
from mjgoals.body.touch import GaussianTouch
from mjgoals.config import Config
from mjgoals.errors import UserError
from mjgoals.run.checkpoint import check_physics_state, load_checkpoint, save_checkpoint
from mjgoals.run.derived import benchmark_row, derived_files, summary
from mjgoals.run.fastloop import FastLoop
from mjgoals.run.loader import make_env
from mjgoals.run.lock import DirLock
from mjgoals.run.progress import Progress
from mjgoals.run.rundir import (
    RunDir,
    atomic_write_bytes,
)
from mjgoals.run.session import (
    StopSignals,
    open_for_resume,
    package_versions,
    prepare_new_run,
    record_resume,
    repair_finished,
    rewrite_changed,
    run_interrupted,
)
from mjgoals.run.state import Logs, RunState, take_snapshot

__all__ = ["make_env", "package_versions", "repair", "run"]


# ----------------------------------------------------------------------------- public API
def run(
    cfg: Config | None,
    out: str | Path,
    *,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    command: list[str] | None = None,
    fast_loop: bool = True,
) -> dict:
    """Run (or, with ``resume``, continue) the job described by ``cfg`` into ``out``.

    Returns the summary (also ``out/summary.json``). A new run refuses a non-empty ``out``
    unless ``force``, and ``force`` replaces only an mjgoals run or sweep directory or an
    empty one. ``resume`` continues an interrupted run (``cfg`` is ignored: the run's own
    config.toml is used) with results identical to an uninterrupted run; on a finished run
    whose derived files are missing or damaged it regenerates them (the returned dict then
    has ``"repaired"``: the file names). A second process on the same ``out`` is refused.
    On SIGINT/SIGTERM it checkpoints and raises :class:`RunInterrupted`.

    ``fast_loop`` (default True) runs whole trials with their logs in one compiled call
    (:mod:`mjgoals.run.fastloop`) where the body and its touch model have a compiled form (the
    gaussian touch); False, or another touch model, keeps the Python loop. Both give
    byte-identical run directories (``tests/test_fastloop.py``).
    """
    out = Path(out)
    name = RunDir(out).config().agent.name if resume else cfg.agent.name if cfg else None
    if name is not None and name not in PAPER_AGENTS:  # the generic loop (docs/agents.md)
        from mjgoals.run.agent_runner import run_agent

        return run_agent(cfg, out, resume=resume, force=force, progress=progress, command=command)
    lock = DirLock(out)
    state: RunState | None = None
    with StopSignals() as stop, quiet_timers():
        try:
            if resume:
                state, cfg, repaired = _open_resume(out, lock)
                if repaired is not None:
                    return {**summary(cfg, state), "repaired": repaired}
            else:
                if cfg is None:
                    raise ValueError("run() needs a config for a new run")
                prepare_new_run(out, cfg, force=force, lock=lock, command=command)
            env = make_env(cfg)
            body = body_from_config(cfg)
            if state is None:
                agent = Agent.for_env(cfg, cfg.run.seed, env)
                state = RunState(agent=agent, logs=Logs(n_sensors=agent.body.n_sensors))
            physics = env.physics
            physics.set_posture(body.rest_posture)
            if state.physics is not None:
                check_physics_state(state.physics, physics.get_full_state())
                physics.set_full_state(state.physics)
            if state.touch is None:
                state.touch = np.zeros(body.n_sensors)
            if not resume:  # the first checkpoint, at timestep 0: resumable from the start
                state.physics = physics.get_full_state()
                _checkpoint(cfg, state, out, stop)
                if stop.requested:
                    raise KeyboardInterrupt
            bar = Progress(cfg, state.agent.timestep, state.trial, enabled=progress)
            try:
                _loop(cfg, state, env, out, stop, bar, fast_loop=fast_loop)
            finally:
                bar.close()
        except KeyboardInterrupt:
            raise run_interrupted(out, lock) from None
        finally:
            lock.release()
    return summary(cfg, state)


def repair(out: str | Path) -> list[str]:
    """Regenerate a finished run's missing or damaged derived files from its checkpoint,
    byte-identical to the originals; returns the names rewritten (empty: all intact)."""
    out = Path(out)
    if RunDir(out).config().agent.name not in PAPER_AGENTS:
        from mjgoals.run.agent_runner import repair_agent

        return repair_agent(out)
    return repair_finished(out, load_checkpoint, derived_files)


# ----------------------------------------------------------------------------- internals
def _open_resume(out: Path, lock: DirLock):
    """Lock ``out`` and load its checkpoint. Returns (state, cfg, repaired): ``repaired`` is
    None for a run to continue, else the derived files rewritten for a finished run."""
    state, cfg = open_for_resume(out, lock, load_checkpoint)
    if state.finished:
        repaired = _rewrite_derived(cfg, state, out)
        if not repaired:
            raise UserError(f"{out}: the run has already finished (its files are intact)")
        return state, cfg, repaired
    record_resume(out, timestep=state.agent.timestep, agent=cfg.agent.name)
    return state, cfg, None


def _rewrite_derived(cfg: Config, st: RunState, out: Path) -> list[str]:
    return rewrite_changed(out, derived_files(cfg, st))


def _checkpoint(cfg: Config, st: RunState, out: Path, stop: StopSignals) -> None:
    """Save the checkpoint, then the derived files (summary last); a second signal waits."""
    with stop.writing():
        save_checkpoint(out, cfg, st)
        for name, data in derived_files(cfg, st).items():
            atomic_write_bytes(out / name, data)


def _loop(
    cfg: Config,
    st: RunState,
    env,
    out: Path,
    stop: StopSignals,
    bar: Progress,
    *,
    fast_loop: bool = True,
) -> None:
    agent, logs = st.agent, st.logs
    task, physics = env.task, env.physics
    posture = physics.data.qpos[:6]  # a view: always the last body step's joint angles
    W, W_out = agent.som_weights, agent.readout_weights  # live views
    psi, xi = agent.competence, agent.improvement
    if st.som_prev is None:
        st.som_prev, st.readout_prev = W.copy(), W_out.copy()
    max_t = cfg.run.timesteps if cfg.run.trials == 0 else np.iinfo(np.int64).max
    max_trials = cfg.run.trials if cfg.run.trials > 0 else np.iinfo(np.int64).max
    hold = cfg.run.converged_hold
    random_mode = cfg.run.random
    threshold = cfg.goal_generator.touch_threshold
    rest_between_trials = cfg.body.trial_reset == "rest"
    rest = agent.body.rest
    step, fast_step, action = agent.stepper, task.fast_step, agent.action
    # the body's self-collision after each body step: the exploration restart's trigger
    # (docs/self_collision.md); a constant False when the switch is off
    body = body_from_config(cfg)
    drawing = line_drawing(body)  # the match records' body line
    collision_test = (
        body.self_collision(physics) if cfg.motor_controller.collision_restart else None
    )
    self_collision = collision_test if collision_test is not None else _never
    touch = st.touch
    agent.check_inputs(touch, posture)  # the kernel itself refuses wrong shapes (BAD_INPUT)
    # the compiled loop (one call per trial), where the body has a compiled form
    fast = FastLoop.build(agent, env, collision_test, threshold=threshold) if fast_loop else None
    if fast is not None:
        fast.touch[:] = touch
        touch = fast.touch
        rest_clipped = body.clip(check_action(rest))
    random_logs = logs if random_mode else None
    coverage = logs.coverage
    cover = _coverage_model(cfg, task, body)  # the reference loop's per-hand touch (coverage)
    bench = _Benchmark(cfg, st)
    if fast is not None:
        # load (or compile) the compiled loop before the clock starts: a call that may run
        # 0 timesteps does nothing but type-dispatch, so summary.json's speed and the progress
        # bar's measure the loop, not numba's cache load (docs/rundir.md)
        fast.warm_up(coverage=coverage, som_prev=st.som_prev, readout_prev=st.readout_prev)
    bench.warm_up()
    bar.restart_clock(agent.timestep)
    t0 = time.perf_counter()
    wall0 = st.wall_seconds
    last_ckpt = t0
    done = agent.timestep >= max_t or st.trial >= max_trials
    while not done:
        ended = False
        code = -1
        left = max_t - agent.timestep
        if fast is not None:
            # ---- whole trials in one compiled call, with their trial-end bookkeeping (the
            # same as the reference loop's below), up to the next trial end where Python
            # has work: a snapshot, a benchmark evaluation, the run's end, or a checkpoint
            chunk = fast.run_trials(
                left,
                random_logs,
                coverage=coverage,
                trial=st.trial,
                max_trials=min(
                    max_trials - st.trial,
                    cfg.run.snapshot_every - st.trial % cfg.run.snapshot_every,
                    bench.trials_to_due(),
                    1 if cfg.run.checkpoint_seconds <= 0 else max_trials,
                ),
                stop_timestep=bench.timestep_due(),
                som_prev=st.som_prev,
                readout_prev=st.readout_prev,
                rest=rest_clipped if rest_between_trials else None,
                convergence=None
                if random_mode
                else (st.conv_since, st.conv_since_trial, st.first_converged),
                hold=hold,
                stop_when_converged=cfg.run.stop_when_converged,
            )
            code = chunk.code
            if chunk.trials:
                _log_chunk(logs, chunk)
                st.trial += chunk.trials
                if not random_mode:
                    st.conv_since, st.conv_since_trial = chunk.conv_since, chunk.conv_since_trial
                    st.first_converged = chunk.first_converged
                    if chunk.stopped_early:
                        st.stopped_early = True
                        done = True
                bar.update(agent.timestep, st.trial, psi)
            ended = code == TRIAL_END
        else:  # the reference loop over the task's fast path (any touch model)
            collided = False  # a trial starts at rest (a rest step's flag is ignored anyway)
            for _ in range(left):
                code = step(touch, posture, collided)
                if code >= TRIAL_END:
                    break
                touch = fast_step(physics, action)
                collided = self_collision()
                if touch.any():
                    sens, hands = physics.fast_positions()
                    coverage += hand_touch(sens, hands, cover) >= COVERAGE_THRESHOLD
                if random_mode and code == ACTIVE_STEP:
                    _random_stats(logs, touch, threshold)
            ended = code == TRIAL_END
        if code == BAD_INPUT:
            raise ValueError("the body's touch or posture does not fit the agent's body spec")
        now_t = agent.timestep
        if ended and fast is None:
            # ---- the trial end (trials_loop does the same for the compiled loop)
            last = agent.last_trial()
            goal, matched, start = last.goal, last.matched, last.start
            som_change = change_since(W, st.som_prev)  # and som_prev <- W
            ro_change = change_since(W_out, st.readout_prev)
            g_psi = psi[goal] if goal >= 0 else np.nan
            g_xi = xi[goal] if goal >= 0 else np.nan
            logs.trials.append(
                (
                    st.trial,
                    start,
                    now_t,
                    goal,
                    int(matched),
                    now_t - start + 1,
                    g_psi,
                    g_xi,
                    som_change,
                    ro_change,
                )
            )
            if matched:
                logs.match_timestep.append(now_t)
                logs.match_trial.append(st.trial)
                logs.match_goal.append(goal)
                logs.match_touch.append(touch.copy())
                logs.match_posture.append(posture.copy())
                logs.match_chain.append(drawing.forward_kinematics(posture))
                logs.match_psi.append(agent.competence_before_last_trial.copy())
            st.trial += 1
            if rest_between_trials:
                physics.set_posture(rest)
            if not random_mode:
                if psi.min() >= COMPETENT:
                    if st.conv_since is None:
                        st.conv_since, st.conv_since_trial = now_t, st.trial
                    if st.first_converged is None:
                        st.first_converged = now_t
                    if cfg.run.stop_when_converged and now_t - st.conv_since >= hold:
                        st.stopped_early = True
                        done = True
                else:
                    st.conv_since = st.conv_since_trial = None
            bar.update(now_t, st.trial, psi)
        if ended:  # the work at a trial end that the compiled loop returns for
            if st.trial % cfg.run.snapshot_every == 0:
                take_snapshot(st, now_t)
            if bench.due(now_t):
                bench.evaluate(now_t)
        if now_t >= max_t or st.trial >= max_trials:
            done = True
        if done and bench.last_timestep() != now_t:  # always a row at the end of the run
            bench.evaluate(now_t)
        clock = time.perf_counter()
        if done:
            st.finished = True
        if done or stop.requested or clock - last_ckpt >= cfg.run.checkpoint_seconds:
            st.wall_seconds = wall0 + (clock - t0)
            st.touch = touch.copy()
            st.physics = physics.get_full_state()
            _checkpoint(cfg, st, out, stop)
            last_ckpt = clock
            if stop.requested and not done:
                raise KeyboardInterrupt


def _log_chunk(logs: Logs, chunk) -> None:
    """Append a compiled chunk's trial rows and matches to ``logs`` (copies of its buffers)."""
    logs.trials.extend(chunk.rows.copy())
    if chunk.match_goal.shape[0]:
        logs.match_timestep.extend(chunk.match_timestep.tolist())
        logs.match_trial.extend(chunk.match_trial.tolist())
        logs.match_goal.extend(chunk.match_goal.tolist())
        logs.match_touch.extend(chunk.match_touch.copy())
        logs.match_posture.extend(chunk.match_posture.copy())
        logs.match_chain.extend(chunk.match_chain.copy())
        logs.match_psi.extend(chunk.match_psi.copy())


class _Benchmark:
    """The self-touch benchmark along learning (docs/rundir.md, benchmark.csv): due at the
    first trial end at or after each k * T / evaluations (T = run.timesteps, or run.trials
    counted in trials), and at the end of the run. The recall runs on copies of the agent and
    on environments of its own, so an evaluation does not change learning."""

    def __init__(self, cfg: Config, st: RunState) -> None:
        self.cfg, self.st = cfg, st
        self.evaluations = cfg.benchmark.evaluations
        self.by_trials = cfg.run.trials > 0
        self.total = cfg.run.trials if self.by_trials else cfg.run.timesteps
        self._recall = None
        self._env = None
        self._targets = None

    def warm_up(self) -> None:
        """Build the recall agent and its environment, and load the recall's compiled kernels
        with one recall step of goal 0 (the agent is left unchanged), so that
        the first evaluation does not put numba's cache load into the run's speed."""
        if self.evaluations <= 0 or self._recall is not None:
            return
        self._ensure()
        self.st.agent.recall(0, self._env, max_steps=1)  # leaves the agent unchanged

    def _ensure(self) -> None:
        if self._recall is None:
            cfg, st = self.cfg, self.st
            self._recall = paper_agent(cfg, st.agent, np.random.SeedSequence(cfg.run.seed))
            self._env = make_env(cfg)
            self._targets = load_targets()

    def due(self, now_t: int) -> bool:
        """Whether a trial end at ``now_t`` is an evaluation point (advances past it)."""
        st = self.st
        measure = st.trial if self.by_trials else now_t
        due = False
        while st.bench_next <= self.evaluations and (
            measure * self.evaluations >= st.bench_next * self.total
        ):
            st.bench_next += 1
            due = True
        return due

    def _next_point(self) -> int | None:
        """The measure (timestep, or trial count) at or after which the next evaluation is due;
        None when no more are."""
        if self.st.bench_next > self.evaluations:
            return None
        return -(-(self.st.bench_next * self.total) // self.evaluations)  # ceil

    def timestep_due(self) -> int:
        """The timestep at or after which a trial end is the next evaluation point (a very
        large number if none is: counted in trials, or no more evaluations)."""
        point = None if self.by_trials else self._next_point()
        return np.iinfo(np.int64).max if point is None else point

    def trials_to_due(self) -> int:
        """Trials until the next evaluation point, when they are counted in trials (>= 1;
        a very large number otherwise)."""
        point = self._next_point() if self.by_trials else None
        return np.iinfo(np.int64).max if point is None else max(1, point - self.st.trial)

    def last_timestep(self) -> int | None:
        rows = self.st.logs.benchmark
        return int(rows[-1][0]) if rows else None

    def evaluate(self, now_t: int) -> None:
        cfg, st = self.cfg, self.st
        self._ensure()
        k = cfg.benchmark.max_steps
        recall = self._recall
        res = evaluate(
            lambda target: recall.recall(target, max_steps=k),
            env=self._env,
            targets=self._targets,
            max_steps=k,
            rule=cfg.benchmark.rule,
        )
        st.logs.benchmark.append(benchmark_row(now_t, res))


def _coverage_model(cfg: Config, task, body: Body) -> GaussianTouch:
    """The gaussian touch whose per-hand terms define coverage (docs/benchmark.md): the run's
    own, or, with the contact touch model, the body's gaussian one of the run's touch
    settings."""
    if type(task.touch_model) is GaussianTouch:
        return task.touch_model
    return body.touch_model(dataclasses.replace(cfg.touch, model="gaussian"))


def _never() -> bool:
    return False


def _random_stats(logs: Logs, touch: np.ndarray, threshold: float) -> None:
    logs.steps += 1
    logs.touch_sum += touch
    if touch.sum() > 0.0:
        logs.touched_steps += 1
        logs.touch_sum_touched += touch
        logs.touched_count += touch > threshold
