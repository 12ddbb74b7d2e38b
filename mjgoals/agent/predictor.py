"""Predictor (paper §4.1.4): linear competence psi and its leaky improvement xi."""

from __future__ import annotations

from numba import njit

COMPETENT = 0.9
"""A goal is competent when its competence psi (the predictor's output) is >= 0.9; learning has
converged when every goal is competent."""


@njit(cache=True)
def predictor_update(psi, xi, goal, match, pred, rate, xi_rate):
    """End-of-trial updates for the selected goal (paper eqs. 19-20).

    psi_g += rate (match - pred); xi_g += xi_rate (-xi_g + [match - pred]^+), with
    xi_rate = 1 / tau_xi (tau_xi = 1: xi_g = the last positive prediction error).
    """
    err = match - pred
    psi[goal] += rate * err
    pos = err if err > 0.0 else 0.0
    xi[goal] += xi_rate * (-xi[goal] + pos)
