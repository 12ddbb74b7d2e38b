"""Self-collision of the body: is one part of the body passing through (or pressed onto) another?

The agent restarts its random exploration trajectory whenever the body collides with itself
during an active step (see ``docs/self_collision.md``). This module only answers the question
"does the body collide with itself now?", once per body step; what to do about it is the
agent's business.

Two definitions, one per body mode (``make_self_collision`` picks by ``physics.mode``):

``"chain"`` (kinematic mode): the test of the original model on the 8-point body line
``[L hand, L elbow2, L elbow1, L shoulder, R shoulder, R elbow1, R elbow2, R hand]`` of the
posture (``mjgoals.body.model.forward_kinematics``). Over every ordered pair (i, j), i != j, of
its 7 segments ``P_i -> P_i+1`` and ``Q_j -> Q_j+1``, with r = P_i+1 - P_i, s = Q_j+1 - Q_j and
eps = 0.1 (a length^2, since the crosses below are products of two lengths):

1. skip the pair if the two segments share an end point (``P_i == Q_j+1`` or ``Q_j == P_i+1``,
   exact equality): adjacent segments meet at their joint and never count;
2. if ``|r x s| < eps`` the segments are treated as parallel. They collide only if they are
   also collinear, ``|(Q_j - P_i) x r| < eps``, and overlap: with t0 = (Q_j - P_i).r / r.r and
   t1 = t0 + s.r / r.r, ``max(t0, 0) < min(t1, 1)``;
3. otherwise they collide if they intersect, end points included: t = (Q_j - P_i) x s / (r x s)
   and u = (Q_j - P_i) x r / (r x s) both in [0, 1].

Consequences worth knowing (they are the original test's, kept on purpose): a point of one
segment touching another non-adjacent segment counts (closed intervals in 3.); two segments
crossing at a small angle (``|r x s| < 0.1``, about 5.7 degrees for two unit links) go to the
parallel branch, where they in practice pass the collinear test; but segments there that point
in opposite directions never count (t1 < t0 in 2., in both orders), so a shallow crossing counts
only when the two segments run the same way along the body line; a zero-length segment never
collides. The test sees only the body line, so the rest posture (all 7 segments on the x axis,
end to end) is free.

``"contacts"`` (physics mode): MuJoCo's collision geometry of the body. The body collides with
itself when any pair of NON-ADJACENT body geoms overlaps, i.e. ``mujoco.mj_geomDistance`` < 0
(MuJoCo would generate a contact for the pair at geom margin 0). The geoms are the 7 link
capsules (torso included) and the two hand spheres; a hand belongs to its distal link, and two
geoms are adjacent when their links are the same or consecutive along the body line (the pairs
the chain test skips). ``mj_geomDistance`` ignores contype/conaffinity, so the definition is the
same under every contact policy: with the default policy (``hands``) links pass through each
other and the overlap of two capsules is the physical counterpart of two crossing segments; a
hand cannot pass through a link, and a hand pressed onto one (a contact the solver is resolving)
is the counterpart of a hand crossing it in the kinematic body. A hand near, but not on, a link
can touch (the touch model's range is wider than the geoms) without colliding.

Units: link lengths and radians, as everywhere in ``mjgoals.body``.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np
from numba import njit

from mjgoals.body import model as body_model
from mjgoals.body.kinematics import body_line_into

CHAIN_EPSILON = 0.1
"""Tolerance of the chain test's parallel and collinear checks (a cross product, length^2)."""

METHODS = ("chain", "contacts")
DEFAULT_METHOD = {"kinematic": "chain", "physics": "contacts"}

# Link geoms in body-line order (segment index 0..6) and the hands with their segment.
LINK_GEOMS = (
    "left_distal_link",
    "left_middle_link",
    "left_upper_link",
    "torso",
    "right_upper_link",
    "right_middle_link",
    "right_distal_link",
)
HAND_SEGMENT = {"left_hand": 0, "right_hand": 6}

_LO = np.ascontiguousarray(body_model.JOINT_RANGES[:, 0])
_HI = np.ascontiguousarray(body_model.JOINT_RANGES[:, 1])
_LO.setflags(write=False)
_HI.setflags(write=False)


# ----------------------------------------------------------------------------- chain test
@njit(cache=True)
def chain_collides(pts, eps):
    """The chain test (module docstring) on an (n, 2) float64 polyline; True at the first hit."""
    n = pts.shape[0] - 1
    for i in range(n):
        px, py = pts[i, 0], pts[i, 1]
        rx, ry = pts[i + 1, 0] - px, pts[i + 1, 1] - py
        rr = rx * rx + ry * ry
        for j in range(n):
            if j == i:
                continue
            qx, qy = pts[j, 0], pts[j, 1]
            if (px == pts[j + 1, 0] and py == pts[j + 1, 1]) or (
                qx == pts[i + 1, 0] and qy == pts[i + 1, 1]
            ):
                continue  # a shared joint: adjacent segments
            sx, sy = pts[j + 1, 0] - qx, pts[j + 1, 1] - qy
            rxs = rx * sy - ry * sx
            dx, dy = qx - px, qy - py
            qpxr = dx * ry - dy * rx
            if abs(rxs) < eps:
                if abs(qpxr) < eps and rr > 0.0:
                    t0 = (dx * rx + dy * ry) / rr
                    t1 = t0 + (sx * rx + sy * ry) / rr
                    if max(t0, 0.0) < min(t1, 1.0):
                        return True
            else:
                t = (dx * sy - dy * sx) / rxs
                u = qpxr / rxs
                if 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0:
                    return True
    return False


@njit(cache=True)
def posture_collides(angles, lo, hi, pts, eps):
    """Chain test on the body line of (6,) angles [rad] (clipped); pts is an (8, 2) scratch."""
    body_line_into(angles, lo, hi, pts)
    return chain_collides(pts, eps)


def _checked_points(points) -> np.ndarray:
    p = np.ascontiguousarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 2:
        raise ValueError(f"a body line must be an (n >= 2, 2) array of points, got {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError("a body line has non-finite coordinates")
    return p


def chain_self_collides(points, *, eps: float = CHAIN_EPSILON) -> bool:
    """The chain test on an (n, 2) polyline (e.g. ``forward_kinematics(posture)``), checked."""
    return bool(chain_collides(_checked_points(points), float(eps)))


def posture_self_collides(angles, *, eps: float = CHAIN_EPSILON) -> bool:
    """The chain test on the body line of a (6,) posture [rad] (clipped to the joint limits)."""
    a = np.ascontiguousarray(angles, dtype=np.float64)
    if a.shape != (body_model.N_JOINTS,) or not np.isfinite(a).all():
        raise ValueError(f"a posture must be 6 finite joint angles [rad], got shape {a.shape}")
    return bool(posture_collides(a, _LO, _HI, np.empty((8, 2)), float(eps)))


# ----------------------------------------------------------------------------- callables
class ChainSelfCollision:
    """``__call__() -> bool``: the chain test on the physics' current joint angles (qpos[:6]).

    Reads a view of MuJoCo's qpos taken at construction and writes an own (8, 2) scratch; no
    allocation per call. In physics mode the reached posture is tested, not the command."""

    method = "chain"

    def __init__(self, physics, *, eps: float = CHAIN_EPSILON):
        self._qpos = physics.data.ptr.qpos[:6]
        self._lo, self._hi = _LO, _HI
        self._pts = np.zeros((8, 2))
        self._eps = float(eps)

    def __call__(self) -> bool:
        return posture_collides(self._qpos, self._lo, self._hi, self._pts, self._eps)

    def kernel_buffers(self) -> dict:
        """What ``__call__`` passes to :func:`posture_collides` (for compiled loops):
        ``qpos`` (6,) view, ``lo``, ``hi`` (6,), ``pts`` (8, 2) scratch, ``eps``."""
        return {
            "qpos": self._qpos,
            "lo": self._lo,
            "hi": self._hi,
            "pts": self._pts,
            "eps": self._eps,
        }


@njit(cache=True)
def spheres_apart(a, b, geom_xpos, geom_rbound):
    """True when geoms ``a`` and ``b``'s bounding spheres (centres geom_xpos (ngeom, 3),
    radii geom_rbound (ngeom,)) are clearly apart: their distance is then > 0, for which
    ``mj_geomDistance(m, d, a, b, 0, NULL)`` returns distmax = 0, never < a limit <= 0, so the
    contact test skips the pair uncalled."""
    dx = geom_xpos[a, 0] - geom_xpos[b, 0]
    dy = geom_xpos[a, 1] - geom_xpos[b, 1]
    dz = geom_xpos[a, 2] - geom_xpos[b, 2]
    reach = (geom_rbound[a] + geom_rbound[b]) * (1.0 + 1e-9) + 1e-9
    return dx * dx + dy * dy + dz * dz > reach * reach


@njit(cache=True)
def near_pairs(pairs, geom_xpos, geom_rbound, near):
    """near[k] = the geoms of pairs[k] (P, 2) are not :func:`spheres_apart` (P,) bool."""
    for k in range(pairs.shape[0]):
        near[k] = not spheres_apart(pairs[k, 0], pairs[k, 1], geom_xpos, geom_rbound)


def contact_pairs(model: mujoco.MjModel) -> np.ndarray:
    """(P, 2) int32 geom id pairs of non-adjacent body geoms (module docstring), P = 26."""
    seg = {geom_id(model, g): k for k, g in enumerate(LINK_GEOMS)}
    for g, k in HAND_SEGMENT.items():
        seg[geom_id(model, g)] = k
    ids = sorted(seg)
    pairs = [(a, b) for i, a in enumerate(ids) for b in ids[i + 1 :] if abs(seg[a] - seg[b]) >= 2]
    return np.array(pairs, dtype=np.int32)


def geom_id(model: mujoco.MjModel, name: str) -> int:
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
    if gid < 0:
        raise ValueError(f"the body model has no geom {name!r}")
    return int(gid)


class ContactSelfCollision:
    """``__call__() -> bool``: any non-adjacent pair of body geoms overlapping
    (``mj_geomDistance < -tolerance``, tolerance 0 by default), on the current geom poses
    (valid after any ``BodyPhysics`` step, which ends with ``mj_kinematics``)."""

    method = "contacts"

    def __init__(self, physics, *, tolerance: float = 0.0):
        if not tolerance >= 0.0:
            raise ValueError(f"tolerance must be >= 0, got {tolerance}")
        self._m, self._d = physics.model.ptr, physics.data.ptr
        self.pairs = contact_pairs(self._m)
        self._list = [(int(a), int(b)) for a, b in self.pairs]
        self._limit = -float(tolerance)
        self._xpos = self._d.geom_xpos  # a view: the current geom centres
        self._rbound = np.ascontiguousarray(self._m.geom_rbound, dtype=np.float64)
        self._near = np.zeros(len(self._list), dtype=np.bool_)

    def distances(self) -> np.ndarray:
        """(P,) signed distances of ``pairs`` (capped at 0: only overlaps are resolved)."""
        m, d = self._m, self._d
        return np.array([mujoco.mj_geomDistance(m, d, a, b, 0.0, None) for a, b in self._list])

    def kernel_buffers(self) -> dict:
        """What ``__call__`` uses (for compiled loops): ``model``, ``data`` (the MuJoCo
        objects), ``pairs`` (P, 2) int32, tested in order, and ``limit``: a pair collides when
        ``mj_geomDistance(model, data, a, b, 0.0, None) < limit``."""
        return {"model": self._m, "data": self._d, "pairs": self.pairs, "limit": self._limit}

    def __call__(self) -> bool:
        """True at the first pair (in order) with ``mj_geomDistance < limit``; pairs whose
        bounding spheres are clearly apart are skipped uncalled (:func:`spheres_apart`), as
        the compiled test does."""
        m, d, lim = self._m, self._d, self._limit
        near_pairs(self.pairs, self._xpos, self._rbound, self._near)
        for k, (a, b) in enumerate(self._list):
            if self._near[k] and mujoco.mj_geomDistance(m, d, a, b, 0.0, None) < lim:
                return True
        return False


def make_self_collision(physics, *, method: str | None = None) -> Callable[[], bool]:
    """The self-collision test for a ``BodyPhysics``, to call once after every body step.

    method: ``"chain"`` | ``"contacts"``; default by ``physics.mode`` (kinematic -> chain,
    physics -> contacts), fixed at construction.
    """
    if method is None:
        method = DEFAULT_METHOD.get(getattr(physics, "mode", ""), None)
        if method is None:
            raise ValueError(f"unknown body mode {getattr(physics, 'mode', None)!r}")
    if method == "chain":
        return ChainSelfCollision(physics)
    if method == "contacts":
        return ContactSelfCollision(physics)
    raise ValueError(f"unknown self-collision method {method!r}; expected one of {METHODS}")
