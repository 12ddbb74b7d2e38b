"""Goal Selector (paper §4.1.2): softmax over competence improvement, once per trial."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def select_goal(xi, discovered, discovered_only, temperature, coin):
    """Sample a goal with p_j = softmax(xi_j / temperature) (paper eq. 7); -1 if none.

    xi (N,); discovered (N,) nonzero = discovered. Only discovered goals take part when
    ``discovered_only`` (the authors' code). ``coin`` is a U[0, 1) draw: the winner is the
    first j whose cumulative probability is >= coin.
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
