"""Goal Selector (paper §4.1.2): softmax over competence improvement, once per trial."""

from __future__ import annotations

import numpy as np
from numba import njit

from mjgoals.config import GoalSelectorConfig


@njit(cache=True)
def select_goal(xi, discovered, discovered_only, temperature, coin):
    """Sample a goal with p_j = softmax(xi_j / temperature) (paper eq. 7); -1 if none.

    Only goals with ``discovered`` set take part when ``discovered_only`` (ref §2.2). ``coin``
    is a uniform [0, 1) draw: the winner is the first j whose cumulative probability >= coin.
    """
    n = xi.shape[0]
    top = -np.inf
    count = 0
    for j in range(n):
        if discovered[j] or not discovered_only:
            count += 1
            if xi[j] > top:
                top = xi[j]
    if count == 0:
        return -1
    total = 0.0
    p = np.zeros(n)
    for j in range(n):
        if discovered[j] or not discovered_only:
            p[j] = np.exp((xi[j] - top) / temperature)
            total += p[j]
    acc = 0.0
    last = -1
    for j in range(n):
        if p[j] > 0.0:
            acc += p[j] / total
            last = j
            if coin <= acc:
                return j
    return last


class GoalSelector:
    """Discovered-goal mask (N,) bool: a goal is selectable once its SOM unit has been an
    above-threshold winner during an active step (ref §2.2)."""

    def __init__(self, cfg: GoalSelectorConfig, n_goals: int):
        self.cfg = cfg
        self.discovered = np.zeros(n_goals, dtype=np.bool_)
