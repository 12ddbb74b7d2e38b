"""Motor Controller (paper §4.1.3): echo-state network, random trajectory generator and the
associative memory of goal postures, mixed by competence.

Units: the controller works in *scaled* angles u; the body receives theta = u * scale, with
scale = the joint ranges (1.4pi, 1.2pi, 1.2pi per arm; reference §2.3) or pi (paper eq. 14).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mjgoals.body.model import JOINT_RANGES
from mjgoals.config import MotorControllerConfig

NOISE_LEAKY_TANH = 0  # reference code, §6 row 5
NOISE_COSINE = 1  # paper eq. 13

JOINT_SPAN = JOINT_RANGES[:, 1] - JOINT_RANGES[:, 0]  # (6,) rad; lo = 0, so theta = u * span


def reservoir_weights(
    n: int, symmetric_share: float, h: float, epsilon: float, rng: np.random.Generator
) -> np.ndarray:
    """Recurrent weights W_rr (n, n) satisfying paper eq. 10.

    M ~ N(0,1), M <- s (M + M^T) + (1 - s)(M - M^T), W = M / rho(M), then W is scaled by the
    largest factor c for which rho(h c W + (1 - h) I) <= 1 - epsilon/2 (ref §2.3), h = dt/tau.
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
    """Goal-to-reservoir weights W_gr (n, n_goals) (ref §2.3): gain * G2E * GF.

    GF is a gaussian (sigma 0.3 map units) over the goal map; G2E lets goal block p inhibit
    k reservoir units of the first half (-1/n_goals) and excite k of the second (+1/n_goals),
    with k = (n // 2) // n_goals. Goal k drives block k; the reference drives the transposed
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


@njit(cache=True)
def reservoir_step(W, w_in_col, pot, a, h):
    """Leaky ESN step (paper eqs. 8-9): pot += h(-pot + W a + in); a = [tanh(pot)]^+.

    ``w_in_col`` (n,) is the goal input column (zeros when no goal is selected).
    """
    n = pot.shape[0]
    drive = W @ a
    for i in range(n):
        pot[i] += h * (-pot[i] + drive[i] + w_in_col[i])
    for i in range(n):
        t = np.tanh(pot[i])
        a[i] = t if t > 0.0 else 0.0


@njit(cache=True)
def readout(W_out, a, z, rectify):
    """z = tanh(W_out a) (code) or [tanh(W_out a)]^+ (paper eq. 11)."""
    v = W_out @ a
    for j in range(z.shape[0]):
        t = np.tanh(v[j])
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

    kind 0 (code, ref §2.3): n <- tanh(0.99 n + 0.05 sin(2 pi f t / beta)), |n| <~ 0.49.
    kind 1 (paper eq. 13): n = cos(2 pi f t / beta + pi), in [-1, 1].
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
        targets[goal, :] = posture
        has_target[goal] = True
    else:
        for j in range(posture.shape[0]):
            targets[goal, j] += rate * (posture[j] - targets[goal, j])


class MotorController:
    """ESN + readout + noise + target memory. Arrays (n reservoir units, N goals):

    W (n, n) recurrent weights; W_in_t (N, n) goal input rows; pot, a (n,) potential and
    activation;
    W_out (6, n) readout; z (6,) readout output; noise (6,) random trajectory; freqs (6,);
    targets (N, 6) goal postures in scaled units; has_target (N,) bool; match_mean (N,);
    scale (6,) radians per scaled unit.
    """

    def __init__(
        self, cfg: MotorControllerConfig, n_goals: int, grid_side: int, rng: np.random.Generator
    ):
        self.cfg = cfg
        n = cfg.reservoir_size
        self.h = 1.0 / cfg.tau
        self.W = reservoir_weights(n, cfg.symmetric_share, self.h, cfg.epsilon, rng)
        # (N, n): one row per goal, the goal's input column of W_gr
        self.W_in_t = np.ascontiguousarray(
            goal_input_weights(n, n_goals, cfg.goal_gain, grid_side).T
        )
        self.zero_in = np.zeros(n)
        self.pot = np.zeros(n)
        self.a = np.zeros(n)
        self.W_out = cfg.readout_init * rng.standard_normal((6, n))
        self.z = np.zeros(6)
        self.noise = np.zeros(6)
        self.freqs = np.zeros(6)
        self.targets = np.full((n_goals, 6), np.nan)
        self.has_target = np.zeros(n_goals, dtype=np.bool_)
        self.match_mean = np.zeros(n_goals)
        self.scale = JOINT_SPAN.copy() if cfg.command_scale == "joint_range" else np.full(6, np.pi)
        self.noise_kind = NOISE_LEAKY_TANH if cfg.noise == "leaky_tanh" else NOISE_COSINE

    def arrays(self) -> tuple:
        """State arrays in the order the trial-loop kernel takes them."""
        return (
            self.W,
            self.W_in_t,
            self.zero_in,
            self.pot,
            self.a,
            self.W_out,
            self.z,
            self.noise,
            self.freqs,
            self.targets,
            self.has_target,
            self.match_mean,
            self.scale,
        )

    def target_postures(self) -> np.ndarray:
        """(N, 6) goal postures in radians (nan where a goal has no target yet)."""
        return self.targets * self.scale
