"""The runner's hot loop compiled: the timesteps of one trial in one numba call.

:func:`trial_loop` runs the agent's ``trial_step`` and, after every REST_STEP/ACTIVE_STEP, one
body step with its touch and self-collision test (:func:`mjgoals.body.compiled.body_step`),
until the trial ends or ``left`` timesteps are done, exactly as the runner's Python loop does
(same calls, same order, same arithmetic), so both give byte-identical runs; Python then runs
only once per trial, for the logs. Random-behaviour statistics (``run.random``) are
accumulated in the same loop.

:class:`FastLoop` builds it for an environment, or returns None from :meth:`FastLoop.build`
when the body or its touch model has no compiled form (then the runner keeps its Python loop).

Compilation: ~4 s once (numba's disk cache keeps it, ~0.1 s to load). numba keys a cached
function on its own source file only: after editing a kernel in another module (the agent's or
the body's), delete the ``__pycache__/*.nbi`` files, or this loop keeps the old code (the Python
loop would not, and ``tests/test_fastloop.py`` then fails). A fresh install has no stale cache.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from mjgoals.agent.agent import ACTIVE_STEP, TRIAL_END
from mjgoals.agent.kernel import trial_step
from mjgoals.benchmark.coverage import COVERAGE_THRESHOLD
from mjgoals.benchmark.geometry import FAR
from mjgoals.body.compiled import I_GAP, NON_FINITE, CompiledBody, body_step
from mjgoals.body.model import JOINT_RANGES
from mjgoals.body.physics import BodyPhysics
from mjgoals.body.touch import gaussian_touch_kernel
from mjgoals.task import BodyTask

__all__ = ["BODY_NON_FINITE", "FastLoop", "body_line", "hand_coverage", "trial_loop"]

BODY_NON_FINITE = -2
"""trial_loop's code when the agent's action held a NaN or inf (the body did not step)."""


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


@njit(cache=True)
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
class FastLoop:
    """The compiled loop bound to one agent and one environment; see :meth:`run`."""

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
        s_n = self.touch.shape[0]
        if coverage is None:
            coverage = self.cov_sink
        if not (
            isinstance(coverage, np.ndarray)
            and coverage.shape == (2, s_n)
            and coverage.dtype == np.int64
            and coverage.flags.c_contiguous
            and coverage.flags.writeable
        ):
            raise ValueError(f"coverage must be a writable int64 array of shape (2, {s_n})")
        stats = logs is not None
        if stats:
            ts, tst, tc = logs.touch_sum, logs.touch_sum_touched, logs.touched_count
            n = self.touch.shape
            for name, arr, dtype in (
                ("touch_sum", ts, np.float64),
                ("touch_sum_touched", tst, np.float64),
                ("touched_count", tc, np.int64),
            ):
                if not (
                    isinstance(arr, np.ndarray)
                    and arr.shape == n
                    and arr.dtype == dtype
                    and arr.flags.c_contiguous
                ):
                    raise ValueError(f"logs.{name} must be a {np.dtype(dtype)} array of shape {n}")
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
            a = self.state[0]["action"]
            raise ValueError(
                "action must be 6 finite numbers (target joint angles, rad, shape (6,)); "
                f"got non-finite values {a.tolist()}"
            )
        return int(code)
