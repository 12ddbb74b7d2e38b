"""Which parts of the upper body can meet, how far apart they are, and self-collision.

:class:`BodyGeometry` binds a compiled upper-body model: its collision geoms (each a capsule or
a sphere, each carrying one part's skin, in skin order), the pairs of them that can collide
(the pairs MuJoCo's collision filter lets through: not the same rigid body, not parent and
child, not ``<exclude>``d, contype/conaffinity compatible), and which of those pairs are
*touch pairs* (a hand on one side, by default). ``update(data)`` computes every pair's signed
surface distance [m] from ``data``'s kinematics (one compiled call, ~1 us).

Self-collision (models/upper_body.md, "Self-collision"), the question the agent's exploration
restart asks in kinematic mode: some non-adjacent pair of parts overlaps, i.e. its signed
distance is < 0, except that a touch pair (a hand on the skin) may overlap by up to
``tolerance`` [m] (default 1 cm): that is the hand at the skin's surface, touching, not
passing through it. The same test runs in physics mode, where the solver keeps overlaps to
millimetres and only an arm jammed into the body trips it.
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjgoals.body.upper_body import kernels
from mjgoals.body.upper_body import model as ub_model

TOUCHERS = ("hands", "all")
DEFAULT_TOLERANCE = 0.01
"""m: how far a hand may sink into the skin and still be touching, not colliding."""


def _weld_parent(model: mujoco.MjModel, body: int) -> int:
    return int(model.body_weldid[model.body_parentid[model.body_weldid[body]]])


def can_collide(model: mujoco.MjModel, g1: int, g2: int) -> bool:
    """Whether MuJoCo's collision filter lets geoms ``g1`` and ``g2`` collide: different
    rigid bodies (weld ids), not parent and child (unless one is welded to the world, which
    MuJoCo does not filter), not excluded, and contype/conaffinity compatible."""
    b1, b2 = int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])
    w1, w2 = int(model.body_weldid[b1]), int(model.body_weldid[b2])
    if w1 == w2:
        return False
    filterparent = not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT
    if (
        filterparent
        and w1
        and w2
        and (w1 == _weld_parent(model, b2) or w2 == _weld_parent(model, b1))
    ):
        return False
    signature = {(b1 << 16) + b2, (b2 << 16) + b1}
    if any(int(s) in signature for s in model.exclude_signature):
        return False
    ct1, ca1 = model.geom_contype[g1], model.geom_conaffinity[g1]
    ct2, ca2 = model.geom_contype[g2], model.geom_conaffinity[g2]
    return bool((ct1 & ca2) or (ct2 & ca1))


class BodyGeometry:
    """The upper body's collision geoms and their pair distances (see the module docstring).

    Attributes: ``skin`` (the model's :class:`~mjgoals.body.upper_body.skin.Skin`);
    ``geoms`` (k,) geom ids in skin order; ``radius``, ``half`` (k,) [m]; ``skin_start``
    (k + 1,) so that geom i's taxels are ``skin_start[i]..skin_start[i+1]-1``; ``pairs`` (P, 2)
    indices into ``geoms``; ``touch_pair`` (P,) bool; ``seg`` (k, 2, 3) and ``dist`` (P,): the
    segments and signed distances [m] of the last :meth:`update`.
    """

    def __init__(self, model: mujoco.MjModel, *, touchers: str = "hands"):
        if touchers not in TOUCHERS:
            raise ValueError(f"unknown touchers {touchers!r}; expected one of {TOUCHERS}")
        self.touchers = touchers
        self.skin = ub_model.skin(model)
        body = self.skin.body
        edges = np.flatnonzero(np.diff(body)) + 1
        starts = [0, *edges.tolist(), self.skin.n]
        order = [int(body[s]) for s in starts[:-1]]
        if len(set(order)) != len(order):
            raise ValueError("the taxels of each skin body must be contiguous")
        geoms = []
        for b in order:
            gids = [
                g for g in range(model.ngeom) if model.geom_bodyid[g] == b and _collides(model, g)
            ]
            if len(gids) != 1:
                raise ValueError(f"skin body {model.body(b).name!r} needs one collision geom")
            geoms.append(gids[0])
        for g in range(model.ngeom):
            if _collides(model, g) and g not in geoms:
                raise ValueError(f"collision geom {model.geom(g).name!r} carries no skin")
        self.geoms = np.array(geoms, dtype=np.int64)
        self.skin_start = np.array(starts, dtype=np.int64)
        types = model.geom_type[self.geoms]
        capsule = types == mujoco.mjtGeom.mjGEOM_CAPSULE
        if not (capsule | (types == mujoco.mjtGeom.mjGEOM_SPHERE)).all():
            raise ValueError("every collision geom of the upper body must be a capsule or sphere")
        self.radius = model.geom_size[self.geoms, 0].copy()
        self.half = np.where(capsule, model.geom_size[self.geoms, 1], 0.0)
        hand = np.array(
            [model.body(int(model.geom_bodyid[g])).name in ub_model.HAND_BODIES for g in geoms]
        )
        pairs = [
            (i, j)
            for i in range(len(geoms))
            for j in range(i + 1, len(geoms))
            if can_collide(model, geoms[i], geoms[j])
        ]
        self.pairs = np.array(pairs, dtype=np.int64).reshape(-1, 2)
        if touchers == "all":
            self.touch_pair = np.ones(len(pairs), dtype=np.bool_)
        else:
            self.touch_pair = hand[self.pairs].any(axis=1)
        self.is_hand = hand
        self.seg = np.zeros((len(geoms), 2, 3))
        self.dist = np.zeros(len(pairs))

    def update(self, data: mujoco.MjData) -> np.ndarray:
        """Segments and signed pair distances [m] from ``data``'s current kinematics (after
        ``mj_kinematics`` / ``mj_step``); returns ``self.dist`` (P,)."""
        kernels.geom_segments(data.geom_xpos, data.geom_xmat, self.geoms, self.half, self.seg)
        kernels.pair_distances(self.seg, self.radius, self.pairs, self.dist)
        return self.dist

    def pair_names(self, model: mujoco.MjModel, p: int) -> tuple[str, str]:
        """The geom names of pair ``p``."""
        i, j = self.pairs[p]
        return model.geom(int(self.geoms[i])).name, model.geom(int(self.geoms[j])).name


def _collides(model: mujoco.MjModel, g: int) -> bool:
    return bool(model.geom_contype[g] or model.geom_conaffinity[g]) and (
        model.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE
    )


class SelfCollision:
    """Does the upper body collide with itself now? (module docstring; ``tolerance`` [m]).

    ``check(data)`` updates the geometry and returns the index of the first colliding pair or
    -1; :meth:`from_distances` does the test on distances already computed (the kinematic
    touch computes them each step: ``KinematicTouch.geometry``)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        tolerance: float = DEFAULT_TOLERANCE,
        geometry: BodyGeometry | None = None,
    ):
        if not tolerance >= 0:
            raise ValueError(f"tolerance must be >= 0 m, got {tolerance!r}")
        self.tolerance = float(tolerance)
        self.geometry = BodyGeometry(model) if geometry is None else geometry

    def from_distances(self) -> int:
        """First colliding pair of the geometry's last ``update``, or -1."""
        g = self.geometry
        return int(kernels.first_collision(g.dist, g.touch_pair, self.tolerance))

    def check(self, data: mujoco.MjData) -> int:
        """Update the distances from ``data`` and return the first colliding pair, or -1."""
        self.geometry.update(data)
        return self.from_distances()
