"""The runner's hot loop compiled: whole trials, with their logs, in one numba call.

:func:`trial_loop` runs the agent's ``trial_step`` and, after every REST_STEP/ACTIVE_STEP, one
body step with its touch and self-collision test (:func:`mjgoals.body.compiled.body_step`),
until the trial ends or ``left`` timesteps are done, exactly as the runner's Python loop does
(same calls, same order, same arithmetic), so both give byte-identical runs. Random-behaviour
statistics (``run.random``) and the self-touch coverage are accumulated in the same loop.

:func:`trials_loop` runs trial after trial of it and does the runner's trial-end bookkeeping
in compiled code too: the trials.csv row, the match record, the body back to rest, the
convergence test. It returns to Python only where Python has work: a snapshot, a benchmark
evaluation point, the run's end or early stop, a full buffer, or every
:data:`CHUNK_TIMESTEPS` timesteps (for signals, checkpoints and the progress bar).

:func:`trial_loop`, and every kernel it calls (the agent's timestep, the body step), is compiled
without numba's runtime (``_nrt=False``): nothing under it allocates, so no array needs
reference counting, and the incref/decref pair that numba otherwise makes for each array
argument and record-field view (about 10% of a kinematic timestep, ``scripts/profile.py``) is
gone. A kernel that allocates (``np.empty``, ``a @ b``, ``x[:] = y``) fails to compile there:
write into a preallocated buffer instead (e.g. ``motor_controller.matvec_into``).

:class:`FastLoop` builds them for an environment, or returns None from :meth:`FastLoop.build`
when the body or its touch model has no compiled form (then the runner keeps its Python loop).

Compilation: ~4 s once (numba's disk cache keeps it, ~0.1 s to load). numba keys a cached
function on its own source file only: after editing a kernel in another module (the agent's or
the body's), delete the ``__pycache__/*.nbi`` files, or this loop keeps the old code (the Python
loop would not, and ``tests/test_fastloop.py`` then fails). A fresh install has no stale cache.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from mjgoals.agent.agent import ACTIVE_STEP, TRIAL_END
from mjgoals.agent.kernel import change_since, trial_step
from mjgoals.benchmark.coverage import COVERAGE_THRESHOLD
from mjgoals.benchmark.geometry import FAR
from mjgoals.body.compiled import I_GAP, NON_FINITE, CompiledBody, body_step, set_posture
from mjgoals.body.model import JOINT_RANGES
from mjgoals.body.physics import BodyPhysics
from mjgoals.body.touch import gaussian_touch_kernel
from mjgoals.run.rundir import COMPETENT
from mjgoals.task import BodyTask

__all__ = [
    "BODY_NON_FINITE",
    "CHUNK_TIMESTEPS",
    "Chunk",
    "FastLoop",
    "body_line",
    "hand_coverage",
    "trial_loop",
    "trials_loop",
]

BODY_NON_FINITE = -2
"""trial_loop's code when the agent's action held a NaN or inf (the body did not step)."""

CHUNK_TIMESTEPS = 4096
"""A :meth:`FastLoop.run_trials` call returns at the first trial end after this many timesteps
(~40 ms kinematic, ~0.2 s physics), so that signals, checkpoints and the progress bar are
served between calls."""

NONE = -1  # "None" of RunState's optional integers (conv_since, ...) in the int64 arrays

# slots of trials_loop's ``limits`` (int64): what ends a call, and the run's settings
L_LEFT, L_TRIALS, L_STOP_T, L_CHUNK, L_TRIAL, L_REST, L_CONV, L_STOP_CONV, L_HOLD = range(9)
N_LIMITS = 9
# slots of ``conv`` (int64): RunState.conv_since, conv_since_trial, first_converged,
# stopped_early (0/1)
C_SINCE, C_SINCE_TRIAL, C_FIRST, C_STOPPED = range(4)


@njit(cache=True)
def hand_coverage(sensor_xy, hand_xy, touch_prm, gap, chain_u, tp, one, per_hand, counts, level):
    """Self-touch coverage of one body step (docs/benchmark.md): for each hand h [left,
    right], its own gaussian touch term (the touch with the other hand moved to ``FAR``, as
    ``mjgoals.benchmark.geometry.hand_touch`` computes it, into ``per_hand[h]``), and
    ``counts[h, k] += 1`` where it is >= ``level``. sensor_xy (S, 2), hand_xy (2, 2) link
    units; touch_prm (sigma, contact_distance), gap: the touch model's; chain_u, tp, one
    (2, 2), per_hand (2, S): scratch; counts (2, S) int64."""
    for h in range(2):
        for i in range(2):
            one[i, 0] = hand_xy[i, 0]
            one[i, 1] = hand_xy[i, 1]
        one[1 - h, 0] = FAR
        one[1 - h, 1] = FAR
        gaussian_touch_kernel(
            sensor_xy, one, touch_prm[0], touch_prm[1], gap, per_hand[h], chain_u, tp
        )
        for k in range(counts.shape[1]):
            if per_hand[h, k] >= level:
                counts[h, k] += 1


@njit(cache=True, _nrt=False)
def trial_loop(
    params,
    state,
    touch,
    posture,
    left,
    random_stats,
    threshold,
    stat_counts,
    touch_sum,
    touch_sum_touched,
    touched_count,
    coverage,
    cov_one,
    cov_hand,
    ints,
    prm,
    qpos6,
    qvel6,
    prev_target,
    ctrl,
    site_xpos,
    sensor_ids,
    hand_ids,
    sensor_buf,
    hand_buf,
    touch_prm,
    chain_u,
    tp,
    sensordata,
    lo,
    hi,
    pts,
    eps,
    pairs,
    limit,
    geom_xpos,
    geom_rbound,
):
    """At most ``left`` timesteps of the trial loop, stopping after a TRIAL_END (or BAD_INPUT).

    touch (S,): the last body step's touch on entry, overwritten by every body step;
    posture (6,): a view of MuJoCo's qpos. Returns the last ``trial_step`` code (-1 if
    ``left`` is 0) or BODY_NON_FINITE. With ``random_stats``, every ACTIVE_STEP's body step
    adds to stat_counts (steps, touched steps), touch_sum, touch_sum_touched and touched_count
    (touch > threshold), as the runner's random-behaviour statistics do. Every body step with
    a nonzero touch adds to ``coverage`` (2, S) int64 (:func:`hand_coverage`; cov_one (2, 2)
    and cov_hand (2, S) are its scratch). The arguments from ``ints`` on are
    :meth:`mjgoals.body.compiled.CompiledBody.args`."""
    code = -1
    collided = False  # a trial starts at rest (the flag of a rest step is ignored anyway)
    action = state[0].action
    for _ in range(left):
        code = trial_step(params, state, touch, posture, collided)
        if code >= TRIAL_END:
            break
        hit = body_step(
            action,
            touch,
            ints,
            prm,
            qpos6,
            qvel6,
            prev_target,
            ctrl,
            site_xpos,
            sensor_ids,
            hand_ids,
            sensor_buf,
            hand_buf,
            touch_prm,
            chain_u,
            tp,
            sensordata,
            lo,
            hi,
            pts,
            eps,
            pairs,
            limit,
            geom_xpos,
            geom_rbound,
        )
        if hit == NON_FINITE:
            return BODY_NON_FINITE
        collided = hit == 1
        for k in range(touch.shape[0]):
            if touch[k] != 0.0:
                hand_coverage(
                    sensor_buf,
                    hand_buf,
                    touch_prm,
                    ints[I_GAP],
                    chain_u,
                    tp,
                    cov_one,
                    cov_hand,
                    coverage,
                    COVERAGE_THRESHOLD,
                )
                break
        if random_stats and code == ACTIVE_STEP:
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
    return code


@njit(cache=True)
def trials_loop(
    params,
    state,
    touch,
    posture,
    limits,
    conv,
    counts,
    rows,
    match_ints,
    match_touch,
    match_posture,
    match_chain,
    match_psi,
    som_prev,
    readout_prev,
    rest,
    ranges,
    qvel,
    qacc_warmstart,
    random_stats,
    threshold,
    stat_counts,
    touch_sum,
    touch_sum_touched,
    touched_count,
    coverage,
    cov_one,
    cov_hand,
    ints,
    prm,
    qpos6,
    qvel6,
    prev_target,
    ctrl,
    site_xpos,
    sensor_ids,
    hand_ids,
    sensor_buf,
    hand_buf,
    touch_prm,
    chain_u,
    tp,
    sensordata,
    lo,
    hi,
    pts,
    eps,
    pairs,
    limit,
    geom_xpos,
    geom_rbound,
):
    """Whole trials of :func:`trial_loop`, each with the runner's trial-end bookkeeping,
    exactly as the runner's Python loop does it (``mjgoals.run.runner``), until one of the
    ``limits`` (int64, slots ``L_*``) ends the call:

    - L_LEFT timesteps are done (the run's end; possibly inside a trial);
    - L_TRIALS trials have ended (the rows' capacity, the run's trial count, the next snapshot);
    - a trial ends at timestep >= L_STOP_T (the next benchmark evaluation point);
    - a trial ends after L_CHUNK timesteps of this call;
    - the run stops early (convergence held for L_HOLD timesteps, with L_STOP_CONV).

    At each trial end: its row of ``rows`` (B, 10) float64 (trials.csv's columns: trial,
    start, end, goal, matched, steps, psi and xi of the goal or NaN, the SOM's and readout's
    weight change since the last trial end, with ``som_prev`` and ``readout_prev`` updated); on
    a match, ``match_ints`` (B, 3) int64 (timestep, trial, goal), ``match_touch`` (B, S),
    ``match_posture`` (B, 6) rad, ``match_chain`` (B, 8, 2) (:func:`body_line` with
    ``ranges``) and ``match_psi`` (B, N) (psi before the trial's update); then the trial
    counter (L_TRIAL on entry) + 1, the body back to ``rest`` (6,) rad (already checked and
    clipped) if L_REST, and, if L_CONV, the convergence bookkeeping in ``conv`` (slots ``C_*``,
    -1 for None). ``counts`` (2,) int64 gets the numbers of trials and matches recorded.
    Returns the last :func:`trial_loop` code: TRIAL_END if the call ended at a trial end."""
    s = state[0]
    t_begin = s.timestep
    n_trials = 0
    n_matches = 0
    trial = limits[L_TRIAL]
    code = -1
    counts[0] = 0
    counts[1] = 0
    while True:
        remaining = limits[L_LEFT] - (s.timestep - t_begin)
        if remaining <= 0:
            break
        code = trial_loop(
            params,
            state,
            touch,
            posture,
            remaining,
            random_stats,
            threshold,
            stat_counts,
            touch_sum,
            touch_sum_touched,
            touched_count,
            coverage,
            cov_one,
            cov_hand,
            ints,
            prm,
            qpos6,
            qvel6,
            prev_target,
            ctrl,
            site_xpos,
            sensor_ids,
            hand_ids,
            sensor_buf,
            hand_buf,
            touch_prm,
            chain_u,
            tp,
            sensordata,
            lo,
            hi,
            pts,
            eps,
            pairs,
            limit,
            geom_xpos,
            geom_rbound,
        )
        if code != TRIAL_END:  # the run's timesteps are used up, or an error
            break
        # ---- the trial end: the runner's per-trial logs (trials.csv, matches.npz)
        now_t = s.timestep
        goal = s.ended_goal
        start = s.trial_start
        row = rows[n_trials]
        row[0] = trial
        row[1] = start
        row[2] = now_t
        row[3] = goal
        row[4] = s.ended_matched
        row[5] = now_t - start + 1
        row[6] = s.psi[goal] if goal >= 0 else np.nan
        row[7] = s.xi[goal] if goal >= 0 else np.nan
        row[8] = change_since(s.W_som, som_prev)
        row[9] = change_since(s.W_out, readout_prev)
        if s.ended_matched == 1:
            match_ints[n_matches, 0] = now_t
            match_ints[n_matches, 1] = trial
            match_ints[n_matches, 2] = goal
            match_touch[n_matches, :] = touch
            match_posture[n_matches, :] = posture
            match_chain[n_matches, :, :] = body_line(posture, ranges)
            match_psi[n_matches, :] = s.psi_before
            n_matches += 1
        n_trials += 1
        trial += 1
        if limits[L_REST] == 1:
            set_posture(rest, ints, qpos6, qvel, qacc_warmstart, ctrl, prev_target)
        stop = False
        if limits[L_CONV] == 1:  # all goals competent: since when, and for how long
            if s.psi.min() >= COMPETENT:
                if conv[C_SINCE] == NONE:
                    conv[C_SINCE] = now_t
                    conv[C_SINCE_TRIAL] = trial
                if conv[C_FIRST] == NONE:
                    conv[C_FIRST] = now_t
                if limits[L_STOP_CONV] == 1 and now_t - conv[C_SINCE] >= limits[L_HOLD]:
                    conv[C_STOPPED] = 1
                    stop = True
            else:
                conv[C_SINCE] = NONE
                conv[C_SINCE_TRIAL] = NONE
        if (
            stop
            or n_trials >= limits[L_TRIALS]
            or now_t >= limits[L_STOP_T]
            or now_t - t_begin >= limits[L_CHUNK]
        ):
            break
    counts[0] = n_trials
    counts[1] = n_matches
    return code


@njit(cache=True)
def body_line(angles, ranges):
    """(8, 2) body line of (6,) angles [rad]: ``mjgoals.body.model.forward_kinematics``
    operation for operation (clip to ``ranges`` (6, 2), running sums of the angles, then
    running sums of their cosines and sines added to the shoulder), so the same bits, at a
    small fraction of the cost of its numpy calls."""
    th = np.empty(6)
    for j in range(6):
        v = angles[j]
        lo, hi = ranges[j, 0], ranges[j, 1]
        v = v if v >= lo else lo  # np.maximum, then np.minimum
        v = v if v <= hi else hi
        th[j] = v
    pts = np.empty((8, 2))
    pts[4, 0], pts[4, 1] = 1.0, 0.0  # right arm: phi = theta from (1, 0)
    cum, cx, cy = 0.0, 0.0, 0.0
    for k in range(3):
        cum = th[3] if k == 0 else cum + th[3 + k]
        cx = np.cos(cum) if k == 0 else cx + np.cos(cum)
        cy = np.sin(cum) if k == 0 else cy + np.sin(cum)
        pts[5 + k, 0] = 1.0 + cx
        pts[5 + k, 1] = 0.0 + cy
    pts[3, 0], pts[3, 1] = -1.0, 0.0  # left arm: phi = -theta, phi_0 += pi, from (-1, 0)
    for k in range(3):
        phi = -th[k] + np.pi if k == 0 else -th[k]
        cum = phi if k == 0 else cum + phi
        cx = np.cos(cum) if k == 0 else cx + np.cos(cum)
        cy = np.sin(cum) if k == 0 else cy + np.sin(cum)
        pts[2 - k, 0] = -1.0 + cx
        pts[2 - k, 1] = 0.0 + cy
    return pts


@dataclass
class Chunk:
    """What one :meth:`FastLoop.run_trials` call did. The arrays are views of the loop's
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


@dataclass
class FastLoop:
    """The compiled loop bound to one agent and one environment; see :meth:`run` (one
    trial) and :meth:`run_trials` (many, with the runner's per-trial logs)."""

    params: np.ndarray
    state: np.ndarray
    touch: np.ndarray  # (S,) the loop's touch buffer
    posture: np.ndarray  # (6,) view of qpos
    body: CompiledBody
    threshold: float
    stat_counts: np.ndarray  # (2,) int64: steps, touched steps (since the last run call)
    cov_one: np.ndarray  # (2, 2) scratch of hand_coverage
    cov_hand: np.ndarray  # (2, S) scratch of hand_coverage
    cov_sink: np.ndarray  # (2, S) int64: coverage counted when the caller passes none
    capacity: int = 1024  # trials per run_trials call at most (the buffers' rows)
    buffers: dict = field(default_factory=dict, repr=False)  # run_trials' (made on first use)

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
        return cls(
            agent.params,
            agent.state,
            np.zeros(physics.n_sensors),
            physics.data.qpos[:6],
            body,
            float(threshold),
            np.zeros(2, dtype=np.int64),
            np.zeros((2, 2)),
            np.zeros((2, physics.n_sensors)),
            np.zeros((2, physics.n_sensors), dtype=np.int64),
        )

    def set_clipped_posture(self, clipped: np.ndarray) -> None:
        """``physics.set_posture(angles)``, compiled, for ``clipped`` =
        ``clip_angles(check_action(angles))`` (6,) [rad] computed once by the caller."""
        self.body.set_posture(clipped)

    def body_line(self) -> np.ndarray:
        """(8, 2) body line of the current posture, equal to ``forward_kinematics``'s."""
        return body_line(self.posture, JOINT_RANGES)

    def run(self, left: int, logs=None, *, coverage: np.ndarray | None = None) -> int:
        """At most ``left`` timesteps (see :func:`trial_loop`), touch in ``self.touch``; with
        ``logs`` (a :class:`mjgoals.run.state.Logs`), the random-behaviour statistics are
        added to it; every body step's self-touch coverage is added to ``coverage`` (2, S)
        int64 (None: counted into a scratch buffer and dropped). Returns the last code;
        ValueError if the agent's action was not finite."""
        if coverage is None:
            coverage = self.cov_sink
        self._check(coverage, logs)
        stats = logs is not None
        if stats:
            ts, tst, tc = logs.touch_sum, logs.touch_sum_touched, logs.touched_count
        else:
            ts, tst, tc = self.touch, self.touch, self.stat_counts
        code = trial_loop(
            self.params,
            self.state,
            self.touch,
            self.posture,
            left,
            stats,
            self.threshold,
            self.stat_counts,
            ts,
            tst,
            tc,
            coverage,
            self.cov_one,
            self.cov_hand,
            *self.body.args(),
        )
        if stats:
            logs.steps += int(self.stat_counts[0])
            logs.touched_steps += int(self.stat_counts[1])
            self.stat_counts[:] = 0
        if code == BODY_NON_FINITE:
            self._non_finite()
        return int(code)

    def _check(self, coverage, logs) -> None:
        """ValueError unless ``coverage`` and ``logs``' statistics fit the compiled loop."""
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
            return
        n = self.touch.shape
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

    def _non_finite(self) -> None:
        a = self.state[0]["action"]
        raise ValueError(
            "action must be 6 finite numbers (target joint angles, rad, shape (6,)); "
            f"got non-finite values {a.tolist()}"
        )

    def _buffers(self) -> dict:
        b = self.buffers
        if not b:
            k, s_n = self.capacity, self.touch.shape[0]
            n_goals = self.state[0]["psi"].shape[0]
            b.update(
                {
                    "limits": np.zeros(N_LIMITS, dtype=np.int64),
                    "conv": np.zeros(4, dtype=np.int64),
                    "counts": np.zeros(2, dtype=np.int64),
                    "rows": np.zeros((k, 10)),
                    "match_ints": np.zeros((k, 3), dtype=np.int64),
                    "match_touch": np.zeros((k, s_n)),
                    "match_posture": np.zeros((k, 6)),
                    "match_chain": np.zeros((k, 8, 2)),
                    "match_psi": np.zeros((k, n_goals)),
                    "rest": np.zeros(6),
                }
            )
        return b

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
        """Whole trials with the runner's trial-end bookkeeping in one compiled call
        (:func:`trials_loop`): at most ``left`` timesteps and ``max_trials`` trials (at most
        :attr:`capacity`), ending at the first trial end at timestep >= ``stop_timestep`` or
        after ``chunk`` timesteps. ``trial``: the number of the next trial to end; ``som_prev``
        (N, D) and ``readout_prev`` (6, R): the weights at the last trial end (updated);
        ``rest``: (6,) rad checked and clipped, the posture the body takes after each trial, or
        None to leave it; ``convergence``: RunState's (conv_since, conv_since_trial,
        first_converged) to continue, or None for none (random behaviour). ``logs`` and
        ``coverage`` are as for :meth:`run`. ValueError if the agent's action was not finite."""
        b = self._buffers()
        self._check(coverage, logs)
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
        big = np.iinfo(np.int64).max
        lim = b["limits"]
        lim[L_LEFT] = max(0, min(int(left), big))
        lim[L_TRIALS] = max(1, min(int(max_trials), self.capacity))
        lim[L_STOP_T] = min(int(stop_timestep), big)
        lim[L_CHUNK] = max(1, int(chunk))
        lim[L_TRIAL] = int(trial)
        lim[L_REST] = 0 if rest is None else 1
        lim[L_CONV] = 0 if convergence is None else 1
        lim[L_STOP_CONV] = int(bool(stop_when_converged))
        lim[L_HOLD] = int(hold)
        if rest is not None:
            b["rest"][:] = rest
        conv = b["conv"]
        for k, v in enumerate(convergence or (None, None, None)):
            conv[k] = NONE if v is None else int(v)
        conv[C_STOPPED] = 0
        stats = logs is not None
        ts, tst, tc = (
            (logs.touch_sum, logs.touch_sum_touched, logs.touched_count)
            if stats
            else (self.touch, self.touch, self.stat_counts)
        )
        code = trials_loop(
            self.params,
            self.state,
            self.touch,
            self.posture,
            lim,
            conv,
            b["counts"],
            b["rows"],
            b["match_ints"],
            b["match_touch"],
            b["match_posture"],
            b["match_chain"],
            b["match_psi"],
            som_prev,
            readout_prev,
            b["rest"],
            JOINT_RANGES,
            self.body.qvel,
            self.body.qacc_warmstart,
            stats,
            self.threshold,
            self.stat_counts,
            ts,
            tst,
            tc,
            coverage,
            self.cov_one,
            self.cov_hand,
            *self.body.args(),
        )
        if stats:
            logs.steps += int(self.stat_counts[0])
            logs.touched_steps += int(self.stat_counts[1])
            self.stat_counts[:] = 0
        if code == BODY_NON_FINITE:
            self._non_finite()
        n, m = int(b["counts"][0]), int(b["counts"][1])
        mi = b["match_ints"][:m]

        def opt(v):
            return None if v == NONE else int(v)

        return Chunk(
            int(code),
            b["rows"][:n],
            mi[:, 0],
            mi[:, 1],
            mi[:, 2],
            b["match_touch"][:m],
            b["match_posture"][:m],
            b["match_chain"][:m],
            b["match_psi"][:m],
            opt(conv[C_SINCE]),
            opt(conv[C_SINCE_TRIAL]),
            opt(conv[C_FIRST]),
            bool(conv[C_STOPPED]),
        )
