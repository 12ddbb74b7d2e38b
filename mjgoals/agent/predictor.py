"""Predictor (paper §4.1.4): linear competence psi and its leaky improvement xi."""

from __future__ import annotations

import numpy as np
from numba import njit

from mjgoals.config import PredictorConfig


@njit(cache=True)
def predictor_update(psi, xi, goal, match, pred, rate, xi_rate):
    """End-of-trial updates for the selected goal (paper eqs. 19-20, ref §2.4-2.5).

    psi_g += rate (match - pred); xi_g += xi_rate (-xi_g + [match - pred]^+), with
    xi_rate = 1 / tau_xi (tau_xi = 1: xi_g = the last positive prediction error).
    """
    err = match - pred
    psi[goal] += rate * err
    pos = err if err > 0.0 else 0.0
    xi[goal] += xi_rate * (-xi[goal] + pos)


class Predictor:
    """psi (N,) competence (probability of matching each goal); xi (N,) competence improvement."""

    def __init__(self, cfg: PredictorConfig, n_goals: int):
        self.cfg = cfg
        self.psi = np.zeros(n_goals)
        self.xi = np.zeros(n_goals)

    @property
    def xi_rate(self) -> float:
        return 1.0 / self.cfg.tau_xi
