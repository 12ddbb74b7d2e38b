"""The planar body's closed-form kinematics, computed in exactly one place.

:func:`body_line_into` is the only code in the package that turns joint angles into body-line
points (docs/model.md, "The body, as the agent sees it"). Every caller uses it: the compiled
trial loop's match records, the chain self-collision test, the Python ``forward_kinematics``
that figures, videos, the benchmark and the comparison call. A quantity computed by two codes
(numpy's vectorised ``sin``/``cos`` on one path, the scalar C library's on another) can differ
in its last bits from one path to the other; with one kernel the bits cannot depend on the path
a run takes.

Points: ``[L hand, L elbow2, L elbow1, L shoulder, R shoulder, R elbow1, R elbow2, R hand]``
in link-length units; right arm ``phi = theta`` from (1, 0), left arm mirrored
(``phi = -theta``, ``phi_0 += pi``) from (-1, 0). Each point is its shoulder plus the running
sums of the cosines and sines of the running sums of the (clipped) angles.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["body_line_into"]


@njit(cache=True, _nrt=False)
def body_line_into(angles, lo, hi, pts):
    """pts (8, 2) = the body line of (6,) ``angles`` [rad] clipped to [lo, hi] ((6,) each).

    The clip is ``min(max(angle, lo), hi)`` with a NaN angle left NaN (as numpy's
    ``np.minimum(np.maximum(...))``). Allocates nothing (callable from kernels compiled without
    numba's runtime)."""
    th0 = 0.0
    cum, cx, cy = 0.0, 0.0, 0.0
    pts[4, 0], pts[4, 1] = 1.0, 0.0  # right arm: phi = theta from (1, 0)
    for k in range(3):
        v = angles[3 + k]
        v = lo[3 + k] if v < lo[3 + k] else v
        v = hi[3 + k] if v > hi[3 + k] else v
        cum = v if k == 0 else cum + v
        cx = np.cos(cum) if k == 0 else cx + np.cos(cum)
        cy = np.sin(cum) if k == 0 else cy + np.sin(cum)
        pts[5 + k, 0] = 1.0 + cx
        pts[5 + k, 1] = 0.0 + cy
    pts[3, 0], pts[3, 1] = -1.0, 0.0  # left arm: phi = -theta, phi_0 += pi, from (-1, 0)
    for k in range(3):
        v = angles[k]
        v = lo[k] if v < lo[k] else v
        v = hi[k] if v > hi[k] else v
        th0 = -v + np.pi if k == 0 else -v
        cum = th0 if k == 0 else cum + th0
        cx = np.cos(cum) if k == 0 else cx + np.cos(cum)
        cy = np.sin(cum) if k == 0 else cy + np.sin(cum)
        pts[2 - k, 0] = -1.0 + cx
        pts[2 - k, 1] = 0.0 + cy
