"""Goal Selector (paper §4.1.2): softmax over competence improvement, once per trial.

``goal_selector.rule = "uniform"`` is the ablation without the competence-improvement signal
(docs/agents.md, ``uniform-goals``): every eligible goal equally likely, from the same single
U[0, 1) draw per trial, so the random streams of a run do not depend on the rule.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mjgoals.agent.state import SELECT_SOFTMAX, SELECT_UNIFORM


@njit(cache=True)
def select_goal(xi, discovered, discovered_only, temperature, coin, rule=SELECT_SOFTMAX):
    """Sample a goal with p_j = softmax(xi_j / temperature) (paper eq. 7); -1 if none.

    xi (N,); discovered (N,) nonzero = discovered. Only discovered goals take part when
    ``discovered_only`` (the authors' code). ``coin`` is a U[0, 1) draw: the winner is the
    first j whose cumulative probability is >= coin. With ``rule`` SELECT_UNIFORM, every
    eligible goal has p_j = 1 / count: the winner is eligible goal number floor(coin * count)
    (0-based, in index order).
    """
    n = xi.shape[0]
    if rule == SELECT_UNIFORM:
        count = 0
        for j in range(n):
            if discovered[j] or not discovered_only:
                count += 1
        if count == 0:
            return -1
        pick = min(int(coin * count), count - 1)
        for j in range(n):
            if discovered[j] or not discovered_only:
                if pick == 0:
                    return j
                pick -= 1
        return -1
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
    for j in range(n):
        if discovered[j] or not discovered_only:
            total += np.exp((xi[j] - top) / temperature)
    acc = 0.0
    last = -1
    for j in range(n):
        if discovered[j] or not discovered_only:
            acc += np.exp((xi[j] - top) / temperature) / total
            last = j
            if coin <= acc:
                return j
    return last


@njit(cache=True)
def update_discovered(discovered, o):
    """A goal becomes selectable once its SOM unit was an above-threshold winner (o_j > 0)."""
    for j in range(o.shape[0]):
        if o[j] > 0.0:
            discovered[j] = 1
