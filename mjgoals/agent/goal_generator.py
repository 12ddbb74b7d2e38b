"""Goal Generator: touch-change encoding and the competence-modulated SOM (paper §4.1.1).

The 30 touch activations are drawn onto a 20x20 "touch retina" (reference §1.4, paper Fig. 13):
column = sensor identity, row = activation amplitude. The positive change of that image is the
SOM input. The SOM's thresholded winner ``o`` is the goal-outcome representation that the trial
loop compares with the selected goal (paper eq. 17).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mjgoals.config import GoalGeneratorConfig

INPUT_SECOND_DIFFERENCE = 0  # reference code, §6 row 7
INPUT_FIRST_DIFFERENCE = 1  # paper text
RULE_CODE = 0  # reference code, §6 row 6
RULE_PAPER = 1  # paper eq. 6


@njit(cache=True)
def encode_touch(touch, sensor_col_x, col_x, row_y, sensor_y, sx, sy, threshold, image):
    """Touch retina (ref §1.4): sum of unnormalised 2-D gaussians, one per touched sensor.

    touch (30,); sensor_col_x (30,) retina x of each sensor; col_x (C,), row_y (R,) retina grid;
    image (R*C,) output, row major. A sensor contributes only if touch > threshold; its blob has
    sigma_x = 1e-5 + sx*touch, sigma_y = 1e-5 + sy*touch.
    """
    n_rows = row_y.shape[0]
    n_cols = col_x.shape[0]
    image[:] = 0.0
    for i in range(touch.shape[0]):
        t = touch[i]
        if t <= threshold:
            continue
        gx = 1e-5 + sx * t
        gy = 1e-5 + sy * t
        for r in range(n_rows):
            dy = row_y[r] - sensor_y
            ey = np.exp(-dy * dy / (2.0 * gy * gy))
            if ey < 1e-300:
                continue
            base = r * n_cols
            for c in range(n_cols):
                dx = col_x[c] - sensor_col_x[i]
                image[base + c] += ey * np.exp(-dx * dx / (2.0 * gx * gx))


@njit(cache=True)
def observe_touch(touch, sensor_col_x, col_x, row_y, enc, image_prev, delta, scratch):
    """One body step's encoding: delta <- T_t - T_{t-1}; image_prev <- T_t (ref §1.4).

    enc = [sensor_y, sigma_x scale, sigma_y scale, touch threshold].
    """
    encode_touch(touch, sensor_col_x, col_x, row_y, enc[0], enc[1], enc[2], enc[3], scratch)
    for j in range(image_prev.shape[0]):
        delta[j] = scratch[j] - image_prev[j]
        image_prev[j] = scratch[j]


@njit(cache=True)
def som_input(delta, raw_last, x, mode):
    """SOM input x from the last touch change; returns True if any element is non-zero.

    mode 0 (code): x = [delta - delta_prev]^+ (second difference); mode 1 (paper): x = [delta]^+.
    ``raw_last`` keeps the previous call's delta.
    """
    nonzero = False
    for j in range(delta.shape[0]):
        if mode == INPUT_SECOND_DIFFERENCE:
            v = delta[j] - raw_last[j]
        else:
            v = delta[j]
        raw_last[j] = delta[j]
        x[j] = v if v > 0.0 else 0.0
        if x[j] != 0.0:
            nonzero = True
    return nonzero


@njit(cache=True)
def som_step(W, x, xhat, y, out, o, grid, sigma, threshold):
    """SOM activation (paper eq. 4) and thresholded winner; returns the winner or -1.

    W (N, D) prototypes; x (D,) input. If x == 0 the output is all zero (no winner).
    y_j = w_j . xhat - |w_j|^2 / 2 with xhat = x/|x|; out_j = exp(-|r_j - r_win|^2 / 2 sigma^2);
    o_win = 1 if y_win > threshold. ``grid`` (N, 2) holds each unit's map coordinates.
    """
    n_units, dim = W.shape
    norm = 0.0
    for k in range(dim):
        norm += x[k] * x[k]
    o[:] = 0.0
    if norm == 0.0:
        out[:] = 0.0
        return -1
    norm = np.sqrt(norm)
    for k in range(dim):
        xhat[k] = x[k] / norm
    win = 0
    for j in range(n_units):
        s = 0.0
        ww = 0.0
        for k in range(dim):
            w = W[j, k]
            s += w * xhat[k]
            ww += w * w
        y[j] = s - 0.5 * ww
        if y[j] > y[win]:
            win = j
    for j in range(n_units):
        d0 = grid[j, 0] - grid[win, 0]
        d1 = grid[j, 1] - grid[win, 1]
        out[j] = np.exp(-(d0 * d0 + d1 * d1) / (2.0 * sigma * sigma))
    if y[win] > threshold:
        o[win] = 1.0
    return win


@njit(cache=True)
def som_learn(W, xhat, out, grid, psi, rate, rule, win, radius):
    """SOM prototype update, modulated by competence.

    rule 0 (code, ref §2.1): dw_j = rate * (1 - psi_j) * out_j * (xhat - w_j), with
      rate = eta_som * (1 - psi_selected) and out the gaussian neighbourhood.
    rule 1 (paper eq. 6): dw_j = rate * (1 - psi_j) * [d(win, j) <= radius] * (xhat - w_j), with
      rate = 1 - mean(psi) and radius = scale * (1 - mean(psi)) map units.
    """
    n_units, dim = W.shape
    if win < 0:
        return
    for j in range(n_units):
        if rule == RULE_CODE:
            h = out[j]
        else:
            d0 = grid[j, 0] - grid[win, 0]
            d1 = grid[j, 1] - grid[win, 1]
            h = 1.0 if d0 * d0 + d1 * d1 <= radius * radius else 0.0
        f = rate * (1.0 - psi[j]) * h
        if f == 0.0:
            continue
        for k in range(dim):
            W[j, k] += f * (xhat[k] - W[j, k])


class GoalGenerator:
    """SOM state and parameters. Arrays (N goals, D = rows*cols retina pixels):

    weights (N, D); image_prev (D,) last touch retina; delta (D,) its last change; raw_last (D,);
    x, xhat (D,) last input and its normalised copy; y (N,) activations; out (N,) neighbourhood;
    o (N,) thresholded winner (the goal-outcome pattern).
    """

    def __init__(self, cfg: GoalGeneratorConfig, rng: np.random.Generator, n_sensors: int = 30):
        self.cfg = cfg
        n = cfg.grid_side**2
        d = cfg.retina_rows * cfg.retina_cols
        self.weights = cfg.init_scale * rng.standard_normal((n, d))
        self.image_prev = np.zeros(d)
        self.delta = np.zeros(d)
        self.raw_last = np.zeros(d)
        self.x = np.zeros(d)
        self.xhat = np.zeros(d)
        self.y = np.zeros(n)
        self.out = np.zeros(n)
        self.o = np.zeros(n)
        self.scratch = np.zeros(d)
        side = cfg.grid_side
        self.grid = np.array([[j // side, j % side] for j in range(n)], dtype=np.float64)
        self.col_x = np.linspace(*cfg.retina_x, cfg.retina_cols)
        self.row_y = np.linspace(*cfg.retina_y, cfg.retina_rows)
        self.sensor_col_x = np.linspace(*cfg.retina_x, n_sensors)  # by sensor identity
        self.encoding = np.array(
            [cfg.retina_sensor_y, cfg.retina_sigma_x, cfg.retina_sigma_y, cfg.touch_threshold]
        )
        self.input_mode = (
            INPUT_SECOND_DIFFERENCE
            if cfg.input_change == "second_difference"
            else INPUT_FIRST_DIFFERENCE
        )
        self.rule = RULE_CODE if cfg.learning_rule == "code" else RULE_PAPER

    def arrays(self) -> tuple:
        """State arrays in the order the trial-loop kernel takes them."""
        return (
            self.weights,
            self.image_prev,
            self.delta,
            self.raw_last,
            self.x,
            self.xhat,
            self.y,
            self.out,
            self.o,
            self.scratch,
            self.grid,
            self.sensor_col_x,
            self.col_x,
            self.row_y,
            self.encoding,
        )
