"""The paper agent's hot loop: whole trials, with their per-trial records, in one call.

:func:`trial_loop` runs the agent's ``trial_step`` and, after every REST_STEP/ACTIVE_STEP, one
body step with its touch and self-collision test (:func:`mjgoals.body.compiled.body_step`),
until the trial ends or ``left`` timesteps are done. Random-behaviour statistics
(``run.random``, :func:`add_random_stats`) and the self-touch coverage (:func:`hand_coverage`)
are accumulated in the same loop.

:func:`trials_loop` runs trial after trial of it; every trial end goes through
:func:`end_trial`, the one function that writes the per-trial records (the trials.csv row, the
match record) and does the convergence bookkeeping. It returns to Python only where Python has
work: a snapshot, a benchmark evaluation point, the run's end or early stop, a full buffer, or
every :data:`CHUNK_TIMESTEPS` timesteps (for signals, checkpoints and the progress bar).

Two forms of the same loop, with the same :meth:`TrialLoop.run_trials` and the same records:

* :class:`FastLoop`, compiled: where the body and its touch model have a compiled form
  (:meth:`FastLoop.build` returns None otherwise);
* :class:`PythonLoop`: the trial loop in Python over the body's documented fast path
  (:func:`mjgoals.agents.intrinsic_goals.trial_on_body`, the loop of ``PaperAgent.learn``),
  for any touch model (the contact touch) and for ``run(..., fast_loop=False)``. Its trial
  ends still go through the compiled :func:`end_trial`, its statistics through
  :func:`add_random_stats`, so both forms give byte-identical run directories
  (``tests/test_fastloop.py``).

:func:`trial_loop`, and every kernel it calls (the agent's timestep, the body step), is compiled
without numba's runtime (``_nrt=False``): nothing under it allocates, so no array needs
reference counting, and the incref/decref pair that numba otherwise makes for each array
argument and record-field view (about 10% of a kinematic timestep, ``scripts/perf_profile.py``) is
gone. A kernel that allocates (``np.empty``, ``a @ b``, ``x[:] = y``) fails to compile there:
write into a preallocated buffer instead (e.g. ``motor_controller.matvec_into``).

Compilation: about 30 s of CPU once, then loaded from the disk cache in a fraction of a
second; the cache is keyed on every source file of the package, so an edited kernel anywhere
(the agent's, the body's) is compiled again on the next run, never run stale
(docs/compiled_cache.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from mjgoals.agent.agent import ACTIVE_STEP, TRIAL_END
from mjgoals.agent.kernel import change_since, trial_step
from mjgoals.agent.predictor import COMPETENT
from mjgoals.agents.base import TrainingBody
from mjgoals.agents.intrinsic_goals import LoopCarry, trial_on_body
from mjgoals.benchmark.coverage import COVERAGE_THRESHOLD, CoverageCounter
from mjgoals.body.compiled import I_GAP, NON_FINITE, CompiledBody, body_step, set_posture
from mjgoals.body.kinematics import body_line_into
from mjgoals.body.physics import BodyPhysics
from mjgoals.body.touch import hand_touch_kernel
from mjgoals.task import BodyTask

__all__ = [
    "BODY_NON_FINITE",
    "CHUNK_LIMITS",
    "CHUNK_STATE",
    "CHUNK_TIMESTEPS",
    "Chunk",
    "FastLoop",
    "LoopBuffers",
    "PythonLoop",
    "TrialLoop",
    "TrialRecords",
    "add_random_stats",
    "end_trial",
    "hand_coverage",
    "trial_loop",
    "trials_loop",
]

BODY_NON_FINITE = -2
"""trial_loop's code when the agent's action held a NaN or inf (the body did not step)."""

CHUNK_TIMESTEPS = 4096
"""A :meth:`TrialLoop.run_trials` call returns at the first trial end after this many
timesteps (~40 ms kinematic, ~0.2 s physics), so that signals, checkpoints and the progress bar
are served between calls."""

NONE = -1  # "None" of RunState's optional integers (conv_since, ...) in the records below

CHUNK_LIMITS = np.dtype(
    [
        ("left", "i8"),  # timesteps the call may run (the run's end; possibly inside a trial)
        ("max_trials", "i8"),  # trials the call may end (rows' capacity, the run's, a snapshot)
        ("stop_timestep", "i8"),  # end at the first trial end at or after it (benchmark point)
        ("chunk", "i8"),  # end at the first trial end after this many timesteps of the call
        ("trial", "i8"),  # the number of the next trial to end
        ("rest", "i8"),  # 1: the body back to rest after each trial
        ("convergence", "i8"),  # 1: the convergence bookkeeping (not in random behaviour)
        ("stop_when_converged", "i8"),
        ("hold", "i8"),  # run.converged_hold
    ]
)
"""What ends a :func:`trials_loop` call, and the run's settings it needs (one record)."""

CHUNK_STATE = np.dtype(
    [
        ("conv_since", "i8"),  # RunState.conv_since, NONE for None
        ("conv_since_trial", "i8"),
        ("first_converged", "i8"),
        ("stopped_early", "i8"),  # 1 if the call ended by stopping early
        ("trials", "i8"),  # trials recorded in TrialRecords by the call
        ("matches", "i8"),  # matches recorded
    ]
)
"""The convergence bookkeeping carried across :func:`trials_loop` calls, and its counts."""


class LoopBuffers(NamedTuple):
    """What :func:`trial_loop` accumulates besides the agent and the body."""

    stat_counts: np.ndarray  # (2,) int64: random-behaviour steps, touched steps
    touch_sum: np.ndarray  # (S,) float64
    touch_sum_touched: np.ndarray  # (S,) float64
    touched_count: np.ndarray  # (S,) int64: steps with touch > threshold
    coverage: np.ndarray  # (2, S) int64: self-touch coverage counts [left, right hand]
    cov_hand: np.ndarray  # (2, S) scratch of hand_coverage: each hand's touch term


class TrialRecords(NamedTuple):
    """The per-trial logs :func:`end_trial` writes (B rows: its capacity)."""

    rows: np.ndarray  # (B, 10) float64: trials.csv rows
    match_ints: np.ndarray  # (B, 3) int64: timestep, trial, goal of each match
    match_touch: np.ndarray  # (B, S)
    match_posture: np.ndarray  # (B, J) rad
    match_chain: np.ndarray  # (B, 8, 2) body line; (B, 0, 2) for a body that is not a line
    match_psi: np.ndarray  # (B, N) psi before the trial's update
    som_prev: np.ndarray  # (N, D) SOM weights at the last trial end
    readout_prev: np.ndarray  # (J, R) readout weights at the last trial end
    rest: np.ndarray  # (J,) rad, checked and clipped
    lo: np.ndarray  # (J,) joint limits of the body line [rad]
    hi: np.ndarray


@njit(cache=True)
def hand_coverage(sensor_xy, hand_xy, touch_prm, gap, chain_u, tp, per_hand, counts, level):
    """Self-touch coverage of one body step (docs/benchmark.md): each hand h's [left, right]
    own gaussian touch term into ``per_hand[h]``
    (:func:`mjgoals.body.touch.hand_touch_kernel`, the code of the benchmark's ``hand_touch``),
    and ``counts[h, k] += 1`` where it is >= ``level``. sensor_xy (S, 2), hand_xy (2, 2) link
    units; touch_prm (sigma, contact_distance), gap: the touch model's; chain_u, tp, per_hand
    (2, S): scratch; counts (2, S) int64."""
    hand_touch_kernel(sensor_xy, hand_xy, touch_prm[0], touch_prm[1], gap, per_hand, chain_u, tp)
    for h in range(2):
        for k in range(counts.shape[1]):
            if per_hand[h, k] >= level:
                counts[h, k] += 1


@njit(cache=True, _nrt=False)
def add_random_stats(touch, threshold, stat_counts, touch_sum, touch_sum_touched, touched_count):
    """The random-behaviour statistics of one ACTIVE_STEP's body step (random_touch.npz,
    docs/rundir.md): stat_counts (2,) int64 += (1 step, 1 if touched); touch (S,) added to
    touch_sum (S,), and, if anything was touched, to touch_sum_touched (S,), with
    touched_count (S,) int64 += touch > threshold."""
    stat_counts[0] += 1
    total = 0.0
    for k in range(touch.shape[0]):
        touch_sum[k] += touch[k]
        total += touch[k]
    if total > 0.0:
        stat_counts[1] += 1
        for k in range(touch.shape[0]):
            touch_sum_touched[k] += touch[k]
            if touch[k] > threshold:
                touched_count[k] += 1


@njit(cache=True, _nrt=False)
def trial_loop(params, state, memo, touch, posture, left, random_stats, threshold, acc, body):
    """At most ``left`` timesteps of the trial loop, stopping after a TRIAL_END (or BAD_INPUT).

    touch (S,): the last body step's touch on entry, overwritten by every body step;
    posture (6,): a view of MuJoCo's qpos; ``acc``: the :class:`LoopBuffers`; ``body``: the
    :class:`mjgoals.body.compiled.BodyBuffers`. Returns the last ``trial_step`` code (-1 if
    ``left`` is 0) or BODY_NON_FINITE. With ``random_stats``, every ACTIVE_STEP's body step
    goes to :func:`add_random_stats`. Every body step with a nonzero touch adds to
    ``acc.coverage`` (:func:`hand_coverage`)."""
    code = -1
    collided = False  # a trial starts at rest (the flag of a rest step is ignored anyway)
    action = state[0].action
    for _ in range(left):
        code = trial_step(params, state, memo, touch, posture, collided)
        if code >= TRIAL_END:
            break
        hit = body_step(action, touch, body)
        if hit == NON_FINITE:
            return BODY_NON_FINITE
        collided = hit == 1
        for k in range(touch.shape[0]):
            if touch[k] != 0.0:
                hand_coverage(
                    body.sensor_buf,
                    body.hand_buf,
                    body.touch_prm,
                    body.ints[I_GAP],
                    body.chain_u,
                    body.tp,
                    acc.cov_hand,
                    acc.coverage,
                    COVERAGE_THRESHOLD,
                )
                break
        if random_stats and code == ACTIVE_STEP:
            add_random_stats(
                touch,
                threshold,
                acc.stat_counts,
                acc.touch_sum,
                acc.touch_sum_touched,
                acc.touched_count,
            )
    return code


@njit(cache=True)
def end_trial(state, limits, chunk, rec, touch, posture, t_begin):
    """The trial end just reached: its records and bookkeeping, the one code that writes them.

    ``state``: the agent's state record (array of one), at the TRIAL_END; ``limits`` a
    :data:`CHUNK_LIMITS` and ``chunk`` a :data:`CHUNK_STATE` record array of one (``chunk``'s
    ``trials`` and ``matches`` count the rows written since the call began); ``rec``: the
    :class:`TrialRecords`; touch (S,) and posture (6,) [rad]: the last body step's; t_begin:
    the timestep at which the call began.

    Writes the trial's row of ``rec.rows`` (trials.csv's columns: trial, start, end, goal,
    matched, steps, psi and xi of the goal or NaN, the SOM's and readout's weight change since
    the last trial end, with ``rec.som_prev`` and ``rec.readout_prev`` updated); on a match,
    the match record (timestep, trial, goal; touch, posture, the body line of
    :func:`mjgoals.body.kinematics.body_line_into`, psi before the trial's update); then, if
    ``limits.convergence``, the convergence bookkeeping in ``chunk``. Returns True if the call
    ends here: an early stop (convergence held for ``hold`` timesteps), ``max_trials`` trials
    ended, a trial end at or after ``stop_timestep``, or ``chunk`` timesteps done."""
    s = state[0]
    lim = limits[0]
    c = chunk[0]
    now_t = s.timestep
    goal = s.ended_goal
    start = s.trial_start
    trial = lim.trial + c.trials
    row = rec.rows[c.trials]
    row[0] = trial
    row[1] = start
    row[2] = now_t
    row[3] = goal
    row[4] = s.ended_matched
    row[5] = now_t - start + 1
    row[6] = s.psi[goal] if goal >= 0 else np.nan
    row[7] = s.xi[goal] if goal >= 0 else np.nan
    row[8] = change_since(s.W_som, rec.som_prev)
    row[9] = change_since(s.W_out, rec.readout_prev)
    if s.ended_matched == 1:
        m = c.matches
        rec.match_ints[m, 0] = now_t
        rec.match_ints[m, 1] = trial
        rec.match_ints[m, 2] = goal
        rec.match_touch[m, :] = touch
        rec.match_posture[m, :] = posture
        if rec.match_chain.shape[1] > 0:  # a body drawn as a line (the planar body)
            body_line_into(posture, rec.lo, rec.hi, rec.match_chain[m])
        rec.match_psi[m, :] = s.psi_before
        c.matches = m + 1
    c.trials += 1
    trial += 1
    stop = False
    if lim.convergence == 1:  # all goals competent: since when, and for how long
        if s.psi.min() >= COMPETENT:
            if c.conv_since == NONE:
                c.conv_since = now_t
                c.conv_since_trial = trial
            if c.first_converged == NONE:
                c.first_converged = now_t
            if lim.stop_when_converged == 1 and now_t - c.conv_since >= lim.hold:
                c.stopped_early = 1
                stop = True
        else:
            c.conv_since = NONE
            c.conv_since_trial = NONE
    return (
        stop
        or c.trials >= lim.max_trials
        or now_t >= lim.stop_timestep
        or now_t - t_begin >= lim.chunk
    )


@njit(cache=True)
def trials_loop(
    params, state, memo, touch, posture, limits, chunk, rec, random_stats, threshold, acc, body
):
    """Whole trials of :func:`trial_loop`, each ended by :func:`end_trial` (and, if
    ``limits.rest``, the body back to ``rec.rest``), until ``limits.left`` timesteps are done
    or :func:`end_trial` ends the call. ``limits``, ``chunk``: record arrays of one
    (:data:`CHUNK_LIMITS`, :data:`CHUNK_STATE`, whose ``trials`` and ``matches`` must be 0 on
    entry). Returns the last :func:`trial_loop` code: TRIAL_END if the call ended at a trial
    end."""
    s = state[0]
    lim = limits[0]
    t_begin = s.timestep
    code = -1
    while True:
        remaining = lim.left - (s.timestep - t_begin)
        if remaining <= 0:
            break
        code = trial_loop(
            params, state, memo, touch, posture, remaining, random_stats, threshold, acc, body
        )
        if code != TRIAL_END:  # the run's timesteps are used up, or an error
            break
        last = end_trial(state, limits, chunk, rec, touch, posture, t_begin)
        if lim.rest == 1:
            set_posture(rec.rest, body)
        if last:
            break
    return code


@dataclass
class Chunk:
    """What one :meth:`TrialLoop.run_trials` call did. The arrays are views of the loop's
    buffers, valid until its next call: ``rows`` (k, 10) trials.csv rows; ``match_*`` one
    entry per matched trial (m of them); ``conv`` the RunState's convergence fields after the
    call (None for unset)."""

    code: int
    rows: np.ndarray
    match_timestep: np.ndarray
    match_trial: np.ndarray
    match_goal: np.ndarray
    match_touch: np.ndarray
    match_posture: np.ndarray
    match_chain: np.ndarray
    match_psi: np.ndarray
    conv_since: int | None
    conv_since_trial: int | None
    first_converged: int | None
    stopped_early: bool

    @property
    def trials(self) -> int:
        return self.rows.shape[0]


class TrialLoop:
    """The paper agent's trial loop bound to one agent and one environment, with its per-trial
    records: :meth:`run_trials` (many trials), :meth:`run` (at most one). Made by
    :meth:`FastLoop.build` (compiled) or :meth:`PythonLoop.build`; both give the same bytes.

    ``touch`` (S,): the last body step's touch (set it before the first call of a resumed
    run); ``posture`` (6,): a view of qpos [rad]; ``ranges`` (6, 2): the joint ranges [rad]."""

    capacity = 1024
    """Trials per :meth:`run_trials` call at most (the records' rows)."""

    def __init__(self, agent, env, *, threshold: float) -> None:
        physics = env.physics
        spec = env.task.action_spec(physics)
        self.agent = agent
        self.params, self.state, self.memo = agent.params, agent.state, agent.memo
        self.physics = physics
        self.touch = np.zeros(physics.n_sensors)
        view = getattr(physics, "posture_view", None)  # a body's own (J,) posture buffer
        self.posture = physics.data.qpos[:6] if view is None else view()
        self.line_points = 8 if isinstance(physics, BodyPhysics) else 0  # match_chain's
        self.threshold = float(threshold)
        self.stat_counts = np.zeros(2, dtype=np.int64)  # steps, touched steps (one call's)
        self.cov_hand = np.zeros((2, physics.n_sensors))  # scratch of hand_coverage
        self.cov_sink = np.zeros((2, physics.n_sensors), dtype=np.int64)  # coverage to drop
        self.stat_sinks = (np.zeros(physics.n_sensors), np.zeros(physics.n_sensors, np.int64))
        self.ranges = np.stack([spec.minimum, spec.maximum], axis=1).astype(np.float64)
        self.limits = np.zeros(1, CHUNK_LIMITS)
        self.chunk = np.zeros(1, CHUNK_STATE)
        self.records: TrialRecords | None = None  # made on first use

    def run(self, left: int, logs=None, *, coverage: np.ndarray | None = None) -> int:
        """At most ``left`` timesteps, stopping after a trial end (no records, the body left
        where the trial ended); touch in ``self.touch``; with ``logs`` (a
        :class:`mjgoals.run.state.Logs`), the random-behaviour statistics are added to it;
        every body step's self-touch coverage is added to ``coverage`` (2, S) int64 (None:
        counted into a scratch buffer and dropped). Returns the last code; ValueError if the
        agent's action was not finite."""
        acc = self._accumulators(self.cov_sink if coverage is None else coverage, logs)
        code = self._one_trial(left, logs is not None, acc)
        self._finish(code, logs)
        return int(code)

    def run_trials(
        self,
        left: int,
        logs=None,
        *,
        coverage: np.ndarray,
        trial: int,
        max_trials: int,
        stop_timestep: int,
        som_prev: np.ndarray,
        readout_prev: np.ndarray,
        rest: np.ndarray | None,
        convergence: tuple[int | None, int | None, int | None] | None,
        hold: int,
        stop_when_converged: bool,
        chunk: int = CHUNK_TIMESTEPS,
    ) -> Chunk:
        """Whole trials, each ended by :func:`end_trial`: at most ``left`` timesteps and
        ``max_trials`` trials (at most :attr:`capacity`), ending at the first trial end at
        timestep >= ``stop_timestep`` or after ``chunk`` timesteps. ``trial``: the number of
        the next trial to end; ``som_prev`` (N, D) and ``readout_prev`` (6, R): the weights at
        the last trial end (updated); ``rest``: (6,) rad checked and clipped, the posture the
        body takes after each trial, or None to leave it; ``convergence``: RunState's
        (conv_since, conv_since_trial, first_converged) to continue, or None for none (random
        behaviour). ``logs`` and ``coverage`` are as for :meth:`run`. ValueError if the
        agent's action was not finite."""
        acc = self._accumulators(coverage, logs)
        rec = self._records(som_prev, readout_prev)
        big = np.iinfo(np.int64).max
        lim = self.limits[0]
        lim["left"] = max(0, min(int(left), big))
        lim["max_trials"] = max(1, min(int(max_trials), self.capacity))
        lim["stop_timestep"] = min(int(stop_timestep), big)
        lim["chunk"] = max(1, int(chunk))
        lim["trial"] = int(trial)
        lim["rest"] = 0 if rest is None else 1
        lim["convergence"] = 0 if convergence is None else 1
        lim["stop_when_converged"] = int(bool(stop_when_converged))
        lim["hold"] = int(hold)
        if rest is not None:
            rec.rest[:] = rest
        c = self.chunk[0]
        since, since_trial, first = convergence or (None, None, None)
        c["conv_since"] = NONE if since is None else int(since)
        c["conv_since_trial"] = NONE if since_trial is None else int(since_trial)
        c["first_converged"] = NONE if first is None else int(first)
        c["stopped_early"] = 0
        c["trials"] = c["matches"] = 0
        code = self._trials(rec, logs is not None, acc)
        self._finish(code, logs)
        n, m = int(c["trials"]), int(c["matches"])
        mi = rec.match_ints[:m]

        def opt(name):
            v = int(c[name])
            return None if v == NONE else v

        return Chunk(
            int(code),
            rec.rows[:n],
            mi[:, 0],
            mi[:, 1],
            mi[:, 2],
            rec.match_touch[:m],
            rec.match_posture[:m],
            rec.match_chain[:m],
            rec.match_psi[:m],
            opt("conv_since"),
            opt("conv_since_trial"),
            opt("first_converged"),
            bool(c["stopped_early"]),
        )

    def warm_up(
        self, *, coverage: np.ndarray, som_prev: np.ndarray, readout_prev: np.ndarray
    ) -> None:
        """Load (or compile) the loop's kernels for this loop's argument types, running no
        timestep (nothing changes): afterwards the first real call costs no compile or cache
        load."""
        scratch = np.zeros_like(coverage)
        self.run_trials(
            0,
            None,
            coverage=scratch,
            trial=0,
            max_trials=1,
            stop_timestep=0,
            som_prev=som_prev.copy(),
            readout_prev=readout_prev.copy(),
            rest=None,
            convergence=None,
            hold=0,
            stop_when_converged=False,
        )

    # -- the two forms -------------------------------------------------------------------
    def _one_trial(self, left: int, random_stats: bool, acc: LoopBuffers) -> int:
        raise NotImplementedError

    def _trials(self, rec: TrialRecords, random_stats: bool, acc: LoopBuffers) -> int:
        raise NotImplementedError

    # -- shared ----------------------------------------------------------------------------
    def _accumulators(self, coverage, logs) -> LoopBuffers:
        """The :class:`LoopBuffers` of a call: ``coverage`` and ``logs``' random-behaviour
        statistics (or scratch sinks without logs); ValueError if one does not fit."""
        s_n = self.touch.shape[0]
        if not (
            isinstance(coverage, np.ndarray)
            and coverage.shape == (2, s_n)
            and coverage.dtype == np.int64
            and coverage.flags.c_contiguous
            and coverage.flags.writeable
        ):
            raise ValueError(f"coverage must be a writable int64 array of shape (2, {s_n})")
        if logs is None:
            (ts, tc), tst = self.stat_sinks, self.stat_sinks[0]  # written only with logs
        else:
            n = (s_n,)
            for name, dtype in (
                ("touch_sum", np.float64),
                ("touch_sum_touched", np.float64),
                ("touched_count", np.int64),
            ):
                arr = getattr(logs, name)
                if not (
                    isinstance(arr, np.ndarray)
                    and arr.shape == n
                    and arr.dtype == dtype
                    and arr.flags.c_contiguous
                ):
                    raise ValueError(f"logs.{name} must be a {np.dtype(dtype)} array of shape {n}")
            ts, tst, tc = logs.touch_sum, logs.touch_sum_touched, logs.touched_count
        return LoopBuffers(self.stat_counts, ts, tst, tc, coverage, self.cov_hand)

    def _records(self, som_prev: np.ndarray, readout_prev: np.ndarray) -> TrialRecords:
        """The :class:`TrialRecords` (made once) with the caller's previous weights."""
        w_som, w_out = self.state[0]["W_som"], self.state[0]["W_out"]
        for name, arr, like in (
            ("som_prev", som_prev, w_som),
            ("readout_prev", readout_prev, w_out),
        ):
            if not (
                isinstance(arr, np.ndarray)
                and arr.shape == like.shape
                and arr.dtype == np.float64
                and arr.flags.c_contiguous
                and arr.flags.writeable
            ):
                raise ValueError(f"{name} must be a writable float64 array of shape {like.shape}")
        if self.records is None:
            k, s_n = self.capacity, self.touch.shape[0]
            self.records = TrialRecords(
                rows=np.zeros((k, 10)),
                match_ints=np.zeros((k, 3), dtype=np.int64),
                match_touch=np.zeros((k, s_n)),
                match_posture=np.zeros((k, self.posture.shape[0])),
                match_chain=np.zeros((k, self.line_points, 2)),
                match_psi=np.zeros((k, self.state[0]["psi"].shape[0])),
                som_prev=som_prev,
                readout_prev=readout_prev,
                rest=np.zeros(self.posture.shape[0]),
                lo=np.ascontiguousarray(self.ranges[:, 0], dtype=np.float64),
                hi=np.ascontiguousarray(self.ranges[:, 1], dtype=np.float64),
            )
        return self.records._replace(som_prev=som_prev, readout_prev=readout_prev)

    def _finish(self, code: int, logs) -> None:
        """After a call: move the random-behaviour step counts into ``logs``; ValueError if
        the agent's action was not finite (the body did not step)."""
        if logs is not None:
            logs.steps += int(self.stat_counts[0])
            logs.touched_steps += int(self.stat_counts[1])
        self.stat_counts[:] = 0
        if code == BODY_NON_FINITE:
            a = self.state[0]["action"]
            raise ValueError(
                "action must be 6 finite numbers (target joint angles, rad, shape (6,)); "
                f"got non-finite values {a.tolist()}"
            )


class FastLoop(TrialLoop):
    """The compiled form: :func:`trials_loop` over :func:`mjgoals.body.compiled.body_step`."""

    def __init__(self, agent, env, body: CompiledBody, *, threshold: float) -> None:
        super().__init__(agent, env, threshold=threshold)
        self.body = body

    @classmethod
    def build(cls, agent, env, self_collision, *, threshold: float) -> FastLoop | None:
        """For ``agent`` on ``env`` (a body environment of :func:`mjgoals.task.load`) with
        ``self_collision`` (the test after each body step, None for none); None if the
        environment's task, physics or touch model has no compiled form or its layout does
        not fit the agent."""
        task, physics = env.task, env.physics
        if type(task) is not BodyTask or not isinstance(physics, BodyPhysics):
            return None
        if (
            type(physics).fast_step is not BodyPhysics.fast_step
            or type(physics).set_posture is not BodyPhysics.set_posture
        ):
            return None
        body = CompiledBody.build(physics, task.touch_model, self_collision)
        if body is None or agent.dims.n_joints != 6:
            return None
        if agent.dims.n_sensors != physics.n_sensors:
            return None
        return cls(agent, env, body, threshold=threshold)

    def set_clipped_posture(self, clipped: np.ndarray) -> None:
        """``physics.set_posture(angles)``, compiled, for ``clipped`` =
        ``clip_angles(check_action(angles))`` (6,) [rad] computed once by the caller."""
        self.body.set_posture(clipped)

    def _one_trial(self, left: int, random_stats: bool, acc: LoopBuffers) -> int:
        return trial_loop(
            self.params,
            self.state,
            self.memo,
            self.touch,
            self.posture,
            left,
            random_stats,
            self.threshold,
            acc,
            self.body.buffers,
        )

    def _trials(self, rec: TrialRecords, random_stats: bool, acc: LoopBuffers) -> int:
        return trials_loop(
            self.params,
            self.state,
            self.memo,
            self.touch,
            self.posture,
            self.limits,
            self.chunk,
            rec,
            random_stats,
            self.threshold,
            acc,
            self.body.buffers,
        )


class PythonLoop(TrialLoop):
    """The Python form: the trial loop of ``PaperAgent.learn``
    (:func:`mjgoals.agents.intrinsic_goals.trial_on_body`) on a
    :class:`mjgoals.agents.base.TrainingBody` of the environment, whose coverage counter
    counts with ``coverage_model`` (a gaussian touch: docs/benchmark.md); every trial end goes
    through the compiled :func:`end_trial`. Works with any touch model."""

    def __init__(self, agent, env, self_collision, *, threshold: float, coverage_model) -> None:
        super().__init__(agent, env, threshold=threshold)
        counter = CoverageCounter(touch_model=coverage_model)
        self.body = TrainingBody(env, coverage=counter, self_collision=self_collision)

    @classmethod
    def build(cls, agent, env, self_collision, *, threshold: float, coverage_model) -> PythonLoop:
        """For ``agent`` on ``env`` with ``self_collision`` (None for none)."""
        return cls(agent, env, self_collision, threshold=threshold, coverage_model=coverage_model)

    def set_clipped_posture(self, clipped: np.ndarray) -> None:
        """``physics.set_posture(clipped)`` (6,) [rad]."""
        self.physics.set_posture(clipped)

    def _stepping(self, random_stats: bool, acc: LoopBuffers):
        """(carry, on_active) of a call: the loop's touch carried in, the coverage counted into
        ``acc.coverage`` and the statistics by :func:`add_random_stats`."""
        self.body.coverage.counts = acc.coverage
        on_active = None
        if random_stats:

            def on_active(touch: np.ndarray) -> None:
                add_random_stats(
                    touch,
                    self.threshold,
                    acc.stat_counts,
                    acc.touch_sum,
                    acc.touch_sum_touched,
                    acc.touched_count,
                )

        return LoopCarry(self.touch), on_active

    def _one_trial(self, left: int, random_stats: bool, acc: LoopBuffers) -> int:
        carry, on_active = self._stepping(random_stats, acc)
        try:
            return trial_on_body(self.agent, self.body, left, carry, on_active=on_active)
        finally:
            self.touch = carry.touch

    def _trials(self, rec: TrialRecords, random_stats: bool, acc: LoopBuffers) -> int:
        carry, on_active = self._stepping(random_stats, acc)
        s = self.state[0]
        left = int(self.limits[0]["left"])
        rest = int(self.limits[0]["rest"]) == 1
        t_begin = int(s["timestep"])
        code = -1
        try:
            while True:
                remaining = left - (int(s["timestep"]) - t_begin)
                if remaining <= 0:
                    break
                carry.collided = False  # a trial starts at rest
                code = trial_on_body(self.agent, self.body, remaining, carry, on_active=on_active)
                if code != TRIAL_END:
                    break
                last = end_trial(
                    self.state, self.limits, self.chunk, rec, carry.touch, self.posture, t_begin
                )
                if rest:
                    self.physics.set_posture(rec.rest)
                if last:
                    break
        finally:
            self.touch = carry.touch
        return code
