"""Goal Generator (paper §4.1.1): touch-change encoding and the competence-modulated SOM.

The S touch activations are drawn onto a rows x cols "touch retina" (paper Fig. 13): column =
sensor identity, row = activation amplitude. The positive change of that image is the SOM input.
The SOM's thresholded winner ``o`` is the goal-outcome representation that the trial loop
compares with the selected goal (paper eq. 17). Equations: ``docs/model.md``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mjgoals.agent.state import (
    INPUT_FIRST_DIFFERENCE,
    INPUT_SECOND_DIFFERENCE,
    RULE_CODE,
    RULE_PAPER,
)
from mjgoals.config import GoalGeneratorConfig

SOM_TIE = 1e-12  # activations closer than this to the best one tie; the lowest index wins

__all__ = [
    "SOM_TIE",
    "INPUT_FIRST_DIFFERENCE",
    "INPUT_SECOND_DIFFERENCE",
    "RULE_CODE",
    "RULE_PAPER",
    "encode_touch",
    "init_goal_generator",
    "observe_touch",
    "som_input",
    "som_learn",
    "som_step",
]


@njit(cache=True)
def encode_touch(touch, sensor_col_x, col_x, row_y, sensor_row_y, sx, sy, threshold, image, ex):
    """Touch retina (paper Fig. 13): a sum of unnormalised 2-D gaussians, one per touched sensor.

    touch (S,); sensor_col_x (S,), sensor_row_y (S,) retina x and y of each sensor (the
    paper's: all sensors on one row, ``retina_sensor_y``; a body map places them in 2-D,
    :func:`init_goal_generator`); col_x (C,), row_y (R,) retina grid;
    image (R*C,) output, row major; ex (C,) scratch. A sensor contributes only if
    touch > threshold; its blob exp(-dx^2 / 2 sigma_x^2) exp(-dy^2 / 2 sigma_y^2) has
    sigma_x = 1e-5 + sx*touch, sigma_y = 1e-5 + sy*touch (computed as the product of a row
    factor and a column factor).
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
        for c in range(n_cols):
            dx = col_x[c] - sensor_col_x[i]
            ex[c] = np.exp(-dx * dx / (2.0 * gx * gx))
        sensor_y = sensor_row_y[i]
        for r in range(n_rows):
            dy = row_y[r] - sensor_y
            ey = np.exp(-dy * dy / (2.0 * gy * gy))
            if ey < 1e-300:
                continue
            base = r * n_cols
            for c in range(n_cols):
                image[base + c] += ey * ex[c]


@njit(cache=True)
def observe_touch(p, s, touch):
    """One body step's encoding (docs/model.md, Goal Generator): T_t = retina(touch),
    delta <- T_t - T_{t-1}, image_prev <- T_t. ``p``/``s``: the parameter and state records."""
    image, prev, delta = s.image, s.image_prev, s.delta
    encode_touch(
        touch,
        p.sensor_col_x,
        p.col_x,
        p.row_y,
        p.sensor_row_y,
        p.retina_sigma_x,
        p.retina_sigma_y,
        p.touch_threshold,
        image,
        s.col_scratch,
    )
    for j in range(prev.shape[0]):
        delta[j] = image[j] - prev[j]
        prev[j] = image[j]


@njit(cache=True)
def som_input(delta, raw_last, x, mode):
    """SOM input x from the last touch change; returns True if any element is non-zero.

    INPUT_SECOND_DIFFERENCE (code): x = [delta - delta_prev]^+; INPUT_FIRST_DIFFERENCE (paper
    §4.1.1, "positive change"): x = [delta]^+. ``raw_last`` keeps the previous call's delta.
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


@njit(cache=True, fastmath={"reassoc", "contract"})
def som_step(W, x, xhat, y, out, o, grid, sigma, threshold):
    """SOM activation (paper eq. 4) and thresholded winner; returns the winner or -1.

    W (N, D) prototypes; x (D,) input. If x == 0 the output is all zero (no winner).
    y_j = w_j . xhat - |w_j|^2 / 2 with xhat = x/|x|; out_j = exp(-|r_j - r_win|^2 / 2 sigma^2);
    o_win = 1 if y_win > threshold. ``grid`` (N, 2) holds each unit's map coordinates. The winner
    is the first unit whose activation is within SOM_TIE of the largest: the paper's rule (eq. 6)
    can make prototypes equal, and such ties must not be broken by rounding. The sums may be
    reassociated (vectorised): their rounding differs from a sequential sum by ~1e-16.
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
    top = -np.inf
    for j in range(n_units):
        s = 0.0
        ww = 0.0
        for k in range(dim):
            w = W[j, k]
            s += w * xhat[k]
            ww += w * w
        y[j] = s - 0.5 * ww
        if y[j] > top:
            top = y[j]
    win = 0
    for j in range(n_units):  # the first unit within SOM_TIE of the best
        if y[j] >= top - SOM_TIE:
            win = j
            break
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

    rule RULE_CODE (the authors' code): dw_j = rate * (1 - psi_j) * out_j * (xhat - w_j), with
      rate = eta_som * (1 - psi_selected) and out the gaussian neighbourhood.
    rule RULE_PAPER (paper eq. 6): dw_j = rate * (1 - psi_j) * [d(win, j) <= radius] *
      (xhat - w_j), with rate = 1 - mean(psi) and radius = scale * (1 - mean(psi)) map units.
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


def init_goal_generator(
    cfg: GoalGeneratorConfig,
    p: np.void,
    s: np.void,
    *,
    n_sensors: int,
    rng: np.random.Generator,
    sensor_map: np.ndarray | None = None,
) -> None:
    """Fill the Goal Generator's fields of the records ``p`` (params) and ``s`` (state).

    SOM weights ``init_scale * N(0, 1)`` from ``rng``; unit j sits at map coordinates
    (j // side, j % side). Sensors on the retina: ``sensor_map`` None (the paper's), the
    n_sensors sensors spread evenly by index over the retina's x range on the row
    ``retina_sensor_y``; a body map (n_sensors, 2) in [0, 1]^2 (``BodySpec.sensor_map``,
    docs/bodies.md "The body map"): sensor i at (u, v) goes to x = x_lo + u (x_hi - x_lo),
    y = y_lo + v (y_hi - y_lo) of the retina's ``retina_x`` and ``retina_y`` ranges.
    """
    side = cfg.grid_side
    n, d = side * side, cfg.retina_rows * cfg.retina_cols
    s["W_som"] = cfg.init_scale * rng.standard_normal((n, d))
    p["grid"] = np.array([[j // side, j % side] for j in range(n)], dtype=np.float64)
    p["col_x"] = np.linspace(*cfg.retina_x, cfg.retina_cols)
    p["row_y"] = np.linspace(*cfg.retina_y, cfg.retina_rows)
    if sensor_map is None:
        p["sensor_col_x"] = np.linspace(*cfg.retina_x, n_sensors)
        p["sensor_row_y"] = cfg.retina_sensor_y
    else:
        (x_lo, x_hi), (y_lo, y_hi) = cfg.retina_x, cfg.retina_y
        p["sensor_col_x"] = x_lo + sensor_map[:, 0] * (x_hi - x_lo)
        p["sensor_row_y"] = y_lo + sensor_map[:, 1] * (y_hi - y_lo)
    p["retina_sensor_y"] = cfg.retina_sensor_y
    p["retina_sigma_x"] = cfg.retina_sigma_x
    p["retina_sigma_y"] = cfg.retina_sigma_y
    p["touch_threshold"] = cfg.touch_threshold
    p["som_rate"] = cfg.learning_rate
    p["sigma_base"] = cfg.neighbourhood_baseline
    p["sigma_scale"] = cfg.neighbourhood_scale
    p["match_threshold"] = cfg.match_threshold
