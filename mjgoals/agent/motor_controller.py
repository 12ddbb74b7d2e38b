"""Motor Controller (paper §4.1.3): echo-state network, random trajectory generator and the
associative memory of goal postures, mixed by competence.

Units: the controller works in *command units* u; joint j of the body receives
theta_j = lower_j + u_j * scale_j, with lower the joint's lower limit and scale its range (the
code) or pi (paper eq. 14). Both come from the environment's action spec. Equations:
``docs/model.md``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.core.typing import signature
from numba.extending import intrinsic
from numba.np import linalg as numba_linalg

from mjgoals.agent.state import NOISE_COSINE, NOISE_LEAKY_TANH, uniform
from mjgoals.blas import kernel_blas_one_thread

__all__ = [
    "NOISE_COSINE",
    "NOISE_LEAKY_TANH",
    "MEMO_BYTES",
    "ReservoirMemo",
    "goal_input_weights",
    "noise_step",
    "readout",
    "readout_learn",
    "recurrent_drive",
    "reservoir_step",
    "reservoir_step_memo",
    "reservoir_weights",
    "restart_noise",
    "update_target",
]


def reservoir_weights(
    n: int, symmetric_share: float, h: float, epsilon: float, rng: np.random.Generator
) -> np.ndarray:
    """Recurrent weights W_rr (n, n) satisfying paper eq. 10.

    M ~ N(0,1), M <- s (M + M^T) + (1 - s)(M - M^T), W = M / rho(M), then W is scaled by the
    largest factor c for which rho(h c W + (1 - h) I) <= 1 - epsilon/2, h = dt/tau.
    """
    m = rng.standard_normal((n, n))
    m = symmetric_share * (m + m.T) + (1.0 - symmetric_share) * (m - m.T)
    lam = np.linalg.eigvals(m)
    w = m / np.max(np.abs(lam))
    lam = lam / np.max(np.abs(lam))
    target = 1.0 - epsilon / 2.0
    # |h c lam + (1 - h)|^2 = target^2  ->  a c^2 + b c + k = 0 for each eigenvalue
    a = h * h * np.abs(lam) ** 2
    b = 2.0 * lam.real * h * (1.0 - h)
    k = (1.0 - h) ** 2 - target**2
    roots = (-b + np.sqrt(b * b - 4.0 * a * k)) / (2.0 * a)
    return w * np.min(roots)


def goal_input_weights(n: int, n_goals: int, gain: float, grid_side: int) -> np.ndarray:
    """Goal-to-reservoir weights W_gr (n, n_goals): gain * G2E * GF (the authors' code).

    GF is a gaussian (sigma 0.3 map units) over the goal map; G2E lets goal block p inhibit
    k reservoir units of the first half (-1/n_goals) and excite k of the second (+1/n_goals),
    with k = (n // 2) // n_goals. Goal k drives block k; the authors' code drives the transposed
    block 5(k % 5) + k // 5, a mere relabelling of units in an i.i.d. random reservoir.
    """
    coords = np.array([[j // grid_side, j % grid_side] for j in range(n_goals)], float)
    d2 = ((coords[:, None, :] - coords[None, :, :]) ** 2).sum(-1)
    gf = np.exp(-d2 / (2 * 0.3**2))
    half = n // 2
    k = half // n_goals
    g2e = np.zeros((n, n_goals))
    for p in range(n_goals):
        g2e[p * k : (p + 1) * k, p] = -1.0 / n_goals
        g2e[half + p * k : half + (p + 1) * k, p] = 1.0 / n_goals
    return gain * g2e @ gf


@njit(cache=True, fastmath={"contract"})
def recurrent_drive(W_T, a, drive):
    """drive (n,) = W a = sum over active units k (a_k != 0), in increasing k, of a_k W_T[k].

    Each drive_i is accumulated in exactly that order, one fused multiply-add per unit, as
    the plain loop ``for k: drive += a_k W_T[k]`` would; the work is only blocked eight
    active units at a time, so that drive_i stays in a register across eight rows instead of
    being loaded and stored for each (same bits, about half the memory traffic)."""
    n = drive.shape[0]
    drive[:] = 0.0
    k = 0
    while True:
        start = k
        c = 0
        k0 = k1 = k2 = k3 = k4 = k5 = k6 = k7 = 0
        while k < n and c < 8:  # the next eight active units
            if a[k] != 0.0:
                if c == 0:
                    k0 = k
                elif c == 1:
                    k1 = k
                elif c == 2:
                    k2 = k
                elif c == 3:
                    k3 = k
                elif c == 4:
                    k4 = k
                elif c == 5:
                    k5 = k
                elif c == 6:
                    k6 = k
                else:
                    k7 = k
                c += 1
            k += 1
        if c < 8:  # fewer than eight left: one unit at a time
            for kk in range(start, n):
                ak = a[kk]
                if ak != 0.0:
                    for i in range(n):
                        drive[i] += ak * W_T[kk, i]
            return
        a0, a1, a2, a3, a4, a5, a6, a7 = a[k0], a[k1], a[k2], a[k3], a[k4], a[k5], a[k6], a[k7]
        for i in range(n):  # W_T[k, i], not row views W_T[k]: a view costs a refcount pair
            d = drive[i]
            d += a0 * W_T[k0, i]
            d += a1 * W_T[k1, i]
            d += a2 * W_T[k2, i]
            d += a3 * W_T[k3, i]
            d += a4 * W_T[k4, i]
            d += a5 * W_T[k5, i]
            d += a6 * W_T[k6, i]
            d += a7 * W_T[k7, i]
            drive[i] = d


@njit(cache=True, fastmath={"reassoc", "contract"})
def reservoir_step(W_T, W_gr, goal, pot, a, h, drive):
    """Leaky ESN step (paper eqs. 8-9): pot += h(-pot + W a + W_gr g); a = [tanh(pot)]^+.

    W_T (n, n) the recurrent weights *transposed* (W_T[k] is column k of W); W_gr (N, n) one
    row of goal input per goal; goal: the one-hot g's index, -1 for g = 0; pot, a (n,);
    drive (n,) scratch. Since a >= 0, W a sums only the columns of active units, and tanh is
    only evaluated where pot > 0 (elsewhere a = 0). Multiply-adds may be fused (rounding
    differs from numpy's by ~1e-16).
    """
    n = pot.shape[0]
    recurrent_drive(W_T, a, drive)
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


#: the most memory (bytes) an agent's :class:`ReservoirMemo` takes; later steps are computed
MEMO_BYTES = 64 * 2**20


class ReservoirMemo(NamedTuple):
    """The reservoir's trajectory under each goal, memoised (``docs/model.md``, Motor Controller).

    Within a trial the reservoir is a closed system: it starts at rest (pot = a = 0, set at
    every trial end) and its only input is the trial's goal (eqs. 8-9), so its k-th step is a
    pure function of (W_rr, W_gr, h, goal, k). The memo keeps, for each goal g, the state after
    each of the first ``length[g]`` steps from rest; :func:`reservoir_step_memo` replays a
    step from it instead of computing it again. Replay copies the very bits the computation
    gave, so a run is identical with or without the memo. It is a cache of fixed parameters,
    not agent state: never checkpointed, and rebuilt empty when an agent is unpickled.

    pot, a, drive: (N, K, n) float64, the fields of the same name after each step; length
    (N,) int64, steps filled per goal (0..K).
    """

    pot: np.ndarray
    a: np.ndarray
    drive: np.ndarray
    length: np.ndarray

    @classmethod
    def empty(
        cls, n_goals: int, n_units: int, *, steps: int, max_bytes: int = MEMO_BYTES
    ) -> ReservoirMemo:
        """A memo for ``steps`` steps per goal (fewer if it would exceed ``max_bytes``; 0
        turns it off). The arrays are zeros, so their memory is only taken as steps fill."""
        per_step = 3 * 8 * n_goals * n_units
        k = max(0, min(int(steps), max_bytes // max(per_step, 1)))
        shape = (n_goals, k, n_units)
        return cls(np.zeros(shape), np.zeros(shape), np.zeros(shape), np.zeros(n_goals, np.int64))


@njit(cache=True)
def _memo_at(memo_pot, memo_a, g, k, pot, a):
    """True if (pot, a) is the state the memo starts step k of goal g from: rest for k = 0,
    else the memo's state after step k - 1."""
    n = pot.shape[0]
    if k == 0:
        for i in range(n):
            if pot[i] != 0.0 or a[i] != 0.0:
                return False
        return True
    for i in range(n):
        if pot[i] != memo_pot[g, k - 1, i] or a[i] != memo_a[g, k - 1, i]:
            return False
    return True


@njit(cache=True)
def reservoir_step_memo(W_T, W_gr, goal, pot, a, h, drive, k, memo):
    """:func:`reservoir_step` as the k-th step (0-based) of the trial under ``goal``, through
    the :class:`ReservoirMemo` ``memo``: if (pot, a) is the memo's state before that step
    (checked element by element), the step is copied from the memo, or computed and added to
    it when it is the next one to fill; otherwise (no goal, a step beyond the memo, a state
    that did not start at rest) it is computed as usual. The result is the same bits either
    way. ``n`` = pot.shape[0]: a memo of another reservoir size is ignored."""
    mp, ma, md, length = memo.pot, memo.a, memo.drive, memo.length
    n = pot.shape[0]
    if (
        goal < 0
        or goal >= length.shape[0]
        or k < 0
        or k >= mp.shape[1]
        or k > length[goal]
        or mp.shape[2] != n
        or not _memo_at(mp, ma, goal, k, pot, a)
    ):
        reservoir_step(W_T, W_gr, goal, pot, a, h, drive)
        return
    if k < length[goal]:  # replay
        for i in range(n):
            pot[i] = mp[goal, k, i]
            a[i] = ma[goal, k, i]
            drive[i] = md[goal, k, i]
        return
    reservoir_step(W_T, W_gr, goal, pot, a, h, drive)
    for i in range(n):
        mp[goal, k, i] = pot[i]
        ma[goal, k, i] = a[i]
        md[goal, k, i] = drive[i]
    length[goal] = k + 1


# matvec_into's BLAS on one thread: the same bits whatever the process (mjgoals/blas.py)
kernel_blas_one_thread()


@intrinsic
def matvec_into(typingctx, m, v, out):
    """``out[:] = m @ v`` for C-contiguous float64 m (J, n), v (n,), out (J,): numba's own
    lowering of ``np.dot(m, v, out)`` (the BLAS gemv call that ``m @ v`` makes, so the same
    bits), without allocating the result (kernels compiled without NRT can call it)."""
    ok = all(
        isinstance(t, types.Array) and t.dtype == types.float64 and t.layout == "C"
        for t in (m, v, out)
    )
    if not ok or (m.ndim, v.ndim, out.ndim) != (2, 1, 1):
        return None
    numba_linalg.ensure_blas()
    sig = signature(out, m, v, out)

    def codegen(context, builder, signature, args):
        return numba_linalg.dot_3_vm(context, builder, signature, args)

    return sig, codegen


@njit(cache=True)
def readout(W_out, a, z, rectify):
    """z = tanh(W_out a) (code) or [tanh(W_out a)]^+ (paper eq. 11). W_out a is BLAS's
    matrix-vector product (as ``W_out @ a``), written into z and squashed in place."""
    matvec_into(W_out, a, z)
    for j in range(z.shape[0]):
        t = np.tanh(z[j])
        z[j] = t if (t > 0.0 or not rectify) else 0.0


@njit(cache=True)
def readout_learn(W_out, a, z, target, rate, rectify):
    """Paper eq. 12: W_out += rate * ((d - z) * z') a^T, z' = 1 - z^2 (0 where rectified)."""
    for j in range(z.shape[0]):
        deriv = 1.0 - z[j] * z[j]
        if rectify and z[j] <= 0.0:
            deriv = 0.0
        e = rate * (target[j] - z[j]) * deriv
        if e == 0.0:
            continue
        for i in range(a.shape[0]):
            W_out[j, i] += e * a[i]


@njit(cache=True)
def noise_step(n, freqs, t, beta, kind):
    """Random trajectory generator, advanced one step at phase index t.

    NOISE_LEAKY_TANH (code): n <- tanh(n + 0.01 (-n - 5 sin(2 pi f t / beta + pi))), i.e.
    tanh(0.99 n + 0.05 sin(2 pi f t / beta)), |n| <~ 0.49. NOISE_COSINE (paper eq. 13):
    n = cos(2 pi f t / beta + pi), in [-1, 1].
    """
    for j in range(n.shape[0]):
        phase = 2.0 * np.pi * freqs[j] * t / beta
        if kind == NOISE_LEAKY_TANH:
            n[j] = np.tanh(n[j] + 0.01 * (-n[j] - 5.0 * np.sin(phase + np.pi)))
        else:
            n[j] = np.cos(phase + np.pi)


@njit(cache=True)
def update_target(targets, has_target, goal, posture, rate):
    """Associative memory (eqs. 15-16): first match d = p, later d += rate (p - d)."""
    if not has_target[goal]:
        for j in range(posture.shape[0]):
            targets[goal, j] = posture[j]
        has_target[goal] = True
    else:
        for j in range(posture.shape[0]):
            targets[goal, j] += rate * (posture[j] - targets[goal, j])


@njit(cache=True)
def restart_noise(noise, freqs, start, s, stream, phases):
    """Restart the random trajectory at a self-collision (the authors' code; docs/model.md):
    noise <- start (command units), a random phase index t in [0, phases), new frequencies
    U[0, 1), all drawn from counter stream ``stream`` of state record ``s``. Returns t."""
    t = int(uniform(s, stream) * phases)
    if t >= phases:
        t = phases - 1
    for j in range(noise.shape[0]):
        freqs[j] = uniform(s, stream)
        noise[j] = start[j]
    return t


def init_motor_controller(
    cfg, p: np.void, s: np.void, *, n_goals: int, grid_side: int, reservoir_rng, readout_rng
) -> None:
    """Fill the Motor Controller's fields of the records: W_rr (eq. 10) from ``reservoir_rng``,
    W_gr, and W_out = readout_init * N(0, 1) from ``readout_rng``; no goal has a target yet."""
    n = cfg.reservoir_size
    h = 1.0 / cfg.tau
    p["h"] = h
    p["W_rr_T"] = reservoir_weights(n, cfg.symmetric_share, h, cfg.epsilon, reservoir_rng).T
    p["W_gr"] = goal_input_weights(n, n_goals, cfg.goal_gain, grid_side).T
    s["W_out"] = cfg.readout_init * readout_rng.standard_normal(s["W_out"].shape)
    s["targets"] = np.nan
    p["readout_rate"] = cfg.readout_learning_rate
    p["readout_stop"] = cfg.readout_stop_competence
    p["readout_learn_start"] = cfg.readout_learn_start
    p["readout_rectify"] = int(cfg.readout_rectify)
    p["beta"] = cfg.noise_period_scale
    p["match_decay"] = cfg.match_decay
    p["collision_restart"] = int(cfg.collision_restart)
    p["restart_phases"] = cfg.collision_restart_phases
