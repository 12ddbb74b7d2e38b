"""The one runner of every agent: run it on the body, checkpoint, evaluate, summarise.

:func:`run` owns everything around the hot loop, once for every agent: a new run directory,
a resume and a repair, the directory's lock (:mod:`mjgoals.run.lock`), SIGINT/SIGTERM (a
checkpoint at the next stopping point, then :class:`mjgoals.errors.RunInterrupted`), the
checkpoint cadence (one at timestep 0, then every ``run.checkpoint_seconds`` and at the end),
the self-touch benchmark along learning (``benchmark.csv``: due at the first stopping point at
or after each point of ``benchmark.schedule``, log-spaced 1-2-5 per decade from 1,000 timesteps
or linear, and at the end, evaluated on copies of the agent and on an environment of its own,
so evaluating does not change learning), the progress bar and the summary.

The hot loop is the agent's (:class:`mjgoals.run.job.Learner`): "learn up to the next stopping
point". The family of agents a run belongs to (:class:`mjgoals.run.job.Job`) supplies it, with
the run state, the checkpoint format and the derived files: the paper's agents
(:mod:`mjgoals.run.paper_job`: whole trials and their per-trial records in one call of the
compiled loop, or of its Python form, byte-identical), every other agent
(:mod:`mjgoals.run.agent_job`: its own ``learn``). Files and their schema: ``docs/rundir.md``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from mjgoals.agents import PAPER_AGENTS
from mjgoals.benchmark.choose import evaluate_for as evaluate  # the config's benchmark
from mjgoals.benchmark.choose import has_benchmark, targets_for
from mjgoals.blas import one_blas_thread
from mjgoals.body.compiled import quiet_timers
from mjgoals.config import Config
from mjgoals.errors import UserError
from mjgoals.run.derived import benchmark_row
from mjgoals.run.job import Job, Learner, benchmark_points
from mjgoals.run.lock import DirLock
from mjgoals.run.progress import Progress
from mjgoals.run.rundir import RunDir, atomic_write_bytes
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
from mjgoals.task import make_env

__all__ = ["job_for", "package_versions", "repair", "run"]

_BIG = np.iinfo(np.int64).max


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

    ``fast_loop`` (default True) runs a paper agent's whole trials with their logs in one
    compiled call (:mod:`mjgoals.run.fastloop`) where the body and its touch model have a
    compiled form (the gaussian touch); False, or another touch model, runs the same loop in
    Python. Both give byte-identical run directories (``tests/test_fastloop.py``).

    BLAS runs on one thread for the whole run (:mod:`mjgoals.blas`), so a run is the same
    bytes whether it runs here, in a sweep worker or resumed.
    """
    out = Path(out)
    if not resume and cfg is None:
        raise ValueError("run() needs a config for a new run")
    job = job_for(RunDir(out).config().agent.name if resume else cfg.agent.name)
    lock = DirLock(out)
    st = None
    with StopSignals() as stop, quiet_timers(), one_blas_thread():
        try:
            if resume:
                st, cfg, repaired = _open_resume(job, out, lock)
                if repaired is not None:
                    return {**job.summary(cfg, st), "repaired": repaired}
            else:
                job.check_config(cfg)
                job.agent_class(cfg)  # a missing optional package fails before any file
                prepare_new_run(out, cfg, force=force, lock=lock, command=command)
            st, learner = job.start(cfg, st, fast_loop=fast_loop)
            if not resume:  # the first checkpoint, at timestep 0: resumable from the start
                _checkpoint(job, cfg, st, learner, out, stop)
                if stop.requested:
                    raise KeyboardInterrupt
            _loop(job, cfg, st, learner, out, stop, progress=progress)
        except KeyboardInterrupt:
            raise run_interrupted(out, lock) from None
        finally:
            lock.release()
    return job.summary(cfg, st)


def repair(out: str | Path) -> list[str]:
    """Regenerate a finished run's missing or damaged derived files from its checkpoint,
    byte-identical to the originals; returns the names rewritten (empty: all intact)."""
    out = Path(out)
    job = job_for(RunDir(out).config().agent.name)
    return repair_finished(out, job.load, job.derived_files)


def job_for(agent_name: str) -> Job:
    """The family of agents ``agent_name`` belongs to (:class:`mjgoals.run.job.Job`): the
    paper's (mjgoals.agents.PAPER_AGENTS) or every other agent's."""
    if agent_name in PAPER_AGENTS:
        from mjgoals.run.paper_job import PAPER_JOB

        return PAPER_JOB
    from mjgoals.run.agent_job import AGENT_JOB

    return AGENT_JOB


# ----------------------------------------------------------------------------- internals
def _open_resume(job: Job, out: Path, lock: DirLock):
    """Lock ``out`` and load its checkpoint. Returns (state, cfg, repaired): ``repaired`` is
    None for a run to continue, else the derived files rewritten for a finished run."""
    st, cfg = open_for_resume(out, lock, job.load)
    if st.finished:
        repaired = rewrite_changed(out, job.derived_files(cfg, st))
        if not repaired:
            raise UserError(f"{out}: the run has already finished (its files are intact)")
        return st, cfg, repaired
    record_resume(out, timestep=job.timestep(st), agent=cfg.agent.name)
    return st, cfg, None


def _checkpoint(job: Job, cfg: Config, st, learner: Learner, out: Path, stop) -> None:
    """Save the checkpoint, then the derived files (summary last); a second signal waits."""
    learner.sync()
    with stop.writing():
        job.save(out, cfg, st)
        for name, data in job.derived_files(cfg, st).items():
            atomic_write_bytes(out / name, data)


def _loop(job: Job, cfg: Config, st, learner: Learner, out: Path, stop, *, progress: bool) -> None:
    """Learn to the run's end, stopping point by stopping point (:func:`_advance`), with a
    checkpoint where the cadence, a signal or the end asks for one."""
    ends = _Ends(cfg)
    bench = _Benchmark(job, cfg, st)
    bar = Progress(
        cfg, learner.timestep, learner.trials, enabled=progress, desc=_progress_name(cfg)
    )
    try:
        learner.warm_up()  # compiled code loaded before the clock starts (docs/rundir.md)
        bench.warm_up()
        bar.restart_clock(learner.timestep)
        t0 = time.perf_counter()
        wall0, last_ckpt = st.wall_seconds, t0
        done = ends.reached(learner)
        while not done:
            done = _advance(learner, bench, ends, stop)
            bar.update(learner.timestep, learner.trials, learner.status())
            clock = time.perf_counter()
            st.finished = done
            if done or stop.requested or clock - last_ckpt >= cfg.run.checkpoint_seconds:
                st.wall_seconds = wall0 + (clock - t0)
                _checkpoint(job, cfg, st, learner, out, stop)
                last_ckpt = clock
                if stop.requested and not done:
                    raise KeyboardInterrupt
    finally:
        bar.close()


class _Ends:
    """Where a run ends: ``run.timesteps``, or ``run.trials`` trials when > 0; ``per_call``:
    the most trials one learn call may end (1 when every stopping point is checkpointed,
    ``run.checkpoint_seconds`` <= 0)."""

    def __init__(self, cfg: Config) -> None:
        self.by_trials = cfg.run.trials > 0
        self.timesteps = _BIG if self.by_trials else cfg.run.timesteps
        self.trials = cfg.run.trials if self.by_trials else _BIG
        self.per_call = 1 if cfg.run.checkpoint_seconds <= 0 else _BIG

    def reached(self, learner: Learner) -> bool:
        return learner.timestep >= self.timesteps or learner.trials >= self.trials


def _advance(learner: Learner, bench: _Benchmark, ends: _Ends, stop: StopSignals) -> bool:
    """One learn call up to the next stopping point, then the benchmark evaluations due
    there (always one at the run's end), which a signal stops at once (they change no run
    state: a resume redoes them). True if the run ends here."""
    outcome = learner.learn(
        until_timestep=ends.timesteps,
        max_trials=min(ends.trials - learner.trials, bench.trials_to_due(), ends.per_call),
        stop_timestep=bench.timestep_due(),
    )
    now_t = learner.timestep
    if outcome.at_stop and bench.due(learner.trials if ends.by_trials else now_t):
        with stop.immediate():
            bench.evaluate(now_t)
    done = outcome.stopped_early or ends.reached(learner)
    if done and bench.last_timestep() != now_t:
        with stop.immediate():
            bench.evaluate(now_t)
    return done


def _progress_name(cfg: Config) -> str:
    if cfg.agent.name in PAPER_AGENTS:
        return "random" if cfg.run.random else "learning"
    return cfg.agent.name


class _Benchmark:
    """The self-touch benchmark along learning (docs/rundir.md, benchmark.csv): due at the
    first stopping point at which the run's measure (timesteps, or trials with
    ``run.trials``) reaches the next of the run's evaluation points, the same for every
    family of agents (:func:`mjgoals.run.schedule.benchmark_points`), and at the end of the run.
    The recall runs on copies of the agent and on an environment of its own, so an evaluation
    does not change learning. The benchmark's target sets are the planar body's (v1, v2) and
    the upper body's without a neck (v2; ``mjgoals.benchmark.choose.has_benchmark``): on
    another body there is nothing to evaluate and benchmark.csv stays empty (docs/bodies.md)."""

    def __init__(self, job: Job, cfg: Config, st) -> None:
        self.job, self.cfg, self.st = job, cfg, st
        self.by_trials = cfg.run.trials > 0
        self.enabled = has_benchmark(cfg.body)  # a body with target sets
        total = cfg.run.trials if self.by_trials else cfg.run.timesteps
        self.points = benchmark_points(cfg) if self.enabled else [total]
        self._recall = None
        self._env = None
        self._targets = None

    def warm_up(self) -> None:
        """Build the recall and its environment and load the recall's compiled code, so that
        the first evaluation does not put numba's cache load into the run's speed."""
        if self.points and self._recall is None:
            self._ensure()
            self.job.warm_up_recall(self.st, self._env)

    def _ensure(self) -> None:
        if self._recall is None:
            self._recall = self.job.recaller(self.cfg, self.st)
            self._env = make_env(self.cfg)
            self._targets = targets_for(self.cfg.benchmark, body=self.cfg.body.name)

    def _next_point(self) -> int | None:
        k = self.st.bench_next
        return self.points[k - 1] if k <= len(self.points) else None

    def due(self, measure: int) -> bool:
        """Whether a stopping point at ``measure`` is an evaluation point (advances past every
        point it reaches)."""
        due = False
        point = self._next_point()
        while point is not None and measure >= point:
            self.st.bench_next += 1
            due = True
            point = self._next_point()
        return due

    def timestep_due(self) -> int:
        """The timestep at or after which a stopping point is the next evaluation point (a very
        large number if none is: counted in trials, or no more evaluations)."""
        point = None if self.by_trials else self._next_point()
        return _BIG if point is None else point

    def trials_to_due(self) -> int:
        """Trials until the next evaluation point, when they are counted in trials (>= 1;
        a very large number otherwise)."""
        point = self._next_point() if self.by_trials else None
        return _BIG if point is None else max(1, point - self.st.trial)

    def last_timestep(self) -> int | None:
        rows = self.job.rows(self.st)
        return int(rows[-1][0]) if rows else None

    def evaluate(self, now_t: int) -> None:
        if not self.enabled:
            return
        self._ensure()
        k = self.cfg.benchmark.max_steps
        recall = self._recall
        e0 = time.perf_counter()
        res = evaluate(
            lambda target: recall(target, max_steps=k),
            section=self.cfg.benchmark,
            env=self._env,
            targets=self._targets,
        )
        self.job.add_row(self.st, benchmark_row(now_t, res), time.perf_counter() - e0)
