"""The outcome space of the upper body's skin: where a hand can touch the 3D body.

The v2 benchmark's targets are cells of outcome space (docs/benchmark.md, "Version 2"): (hand,
location on the skin). This is the :class:`~mjgoals.benchmark.surface.Surface` of the upper
body (``mjgoals.body.upper_body``, 376 taxels on 12 parts), what the planar body's
:class:`~mjgoals.benchmark.surface.PlanarSurface` is to the body line
(docs/benchmark.md, "Version 2 on the upper body").

**Locations** are finer than a taxel: every taxel, plus the point midway between each two
neighbouring taxels of the same part (closer than 1.5 times the part's taxel spacing), moved
onto the part's surface (its collision capsule or sphere). A location is a float naming one of
these ``L`` fine points by index (``0 .. L - 1``; a part's points are contiguous: its taxels
in skin order, then its midpoints). Each point rides rigidly on its part's body, so its place
is an affine combination of the positions of that body's taxels (weights summing to 1) and its
outward normal a combination with weights summing to 0: ``point(sens, x)`` and ``normal`` are
exact functions of the taxel positions of any posture, as the planar surface's are of the body
line.

**Which hand feels what.** Hand ``h`` can feel the parts it has a touch pair with
(``KinematicTouch.geometry``: the pairs MuJoCo lets collide with a hand on one side): never its
own hand or forearm. The other hand is a touch pair too, but a hand touching the other hand is
touched back by it (the other hand's own term, ``BodyTouch.hand_terms``, is not zero), so the
other hand's skin is a place of two-hand cells only and is left out of each hand's one-hand
locations (``felt_parts``).

**Splitting the locations.** ``locations(hand, phase=0.0)`` gives the even-numbered points of
each part (counted within the part), ``phase=0.5`` the odd-numbered ones: the development and
the test set share no location, and each has taxels and midpoints of every part.

**Goals.** The goal of a hand at location ``x`` is its centre ``standoff`` metres off the point
along its outward normal (``batch_goal_distance``); the generator
(:mod:`mjgoals.benchmark.skin_targets`) also draws its fingertip (``frame``) toward the same
line, so that the hand touches the place pointing at it as far as the arm allows.
``ideal_touch`` is the hand's term (``BodyTouch.hand_terms``) with its centre ``R - PRESS``
off the point (``R`` the radius of the sphere that holds the hand, the touch term's own reach;
``PRESS`` 7 mm): the hand's sphere pressed 7 mm into the skin exactly at the location. (The term
drops to 0 where a taxel is beyond the touch's 1 cm gate, so a centre 2 mm further off can
switch a taxel from 0.9 to 0: the goal is the ideal's own centre.)

Units: metres, radians; world frame (x forward, y to the infant's left, z up).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from mjgoals.body import Body

FAR = 1.0e6
"""A coordinate far from the body [m]: where a hand is put to compute another hand's touch."""
PRESS = 0.007
"""m: how far into the skin the ideal touch's hand sphere is pressed (:meth:`ideal_touch`)."""
NEIGHBOUR = 1.5
"""Two taxels of a part are neighbours when closer than this many taxel spacings."""
SPLIT_PHASES = (0.0, 0.5)
"""``phase`` of :meth:`UpperBodySurface.locations`: 0.0 the even points of each part (the
development set's), 0.5 the odd ones (the test set's)."""


def _surface_point(q: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float):
    """(point (3,), outward unit normal (3,)): ``q`` (3,) moved onto the surface of the
    capsule of segment ``a``-``b`` and ``radius`` (a sphere: a == b), along the direction from
    the segment's closest point."""
    ab = b - a
    ll = float(ab @ ab)
    t = 0.0 if ll == 0.0 else float(np.clip((q - a) @ ab / ll, 0.0, 1.0))
    c = a + t * ab
    u = q - c
    u = u / np.linalg.norm(u)
    return c + radius * u, u


def _geom_axis(model: mujoco.MjModel, gid: int) -> np.ndarray:
    """(3,) geom ``gid``'s local z axis in its body's frame."""
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[gid])
    return rot.reshape(3, 3)[:, 2].copy()


def _affine_weights(taxels: np.ndarray, q: np.ndarray, total: float) -> np.ndarray:
    """(m,) minimum-norm weights w with ``w @ taxels == q`` and ``w.sum() == total``
    (``taxels`` (m, 3) of one rigid body, not coplanar)."""
    a = np.vstack([taxels.T, np.ones(len(taxels))])  # (4, m)
    w, *_ = np.linalg.lstsq(a, np.append(q, total), rcond=None)
    if not np.allclose(a @ w, np.append(q, total), atol=1e-10):
        raise ValueError("the taxels of a skin body do not span 3D space")
    return w


@dataclass(frozen=True, eq=False)
class UpperBodySurface:
    """The outcome space of the upper body (module docstring), ``L`` fine points, ``n``
    taxels, ``H`` = 2 hands, ``J`` joints.

    ``body`` the :class:`mjgoals.body.upper_body.UpperBodyBody`; ``tm`` its kinematic
    :class:`~mjgoals.body.upper_body.touch.BodyTouch`; ``point_part`` (L,) int64 index into
    ``body.body_parts``; ``is_taxel`` (L,) bool; ``taxel`` (L,) int64 the taxel a point is
    (-1 for a midpoint); ``local`` (L, 3) and ``local_normal`` (L, 3) the points and normals
    in their body's frame [m]; ``w_point`` (L, n) and ``w_normal`` (L, n) the weights that
    give them from taxel positions; ``felt_parts`` (H, parts) bool; ``sensed`` (L,) bool
    whether any taxel feels a hand at the point (:meth:`ideal_touch` at rest is not all
    zero: a few midpoints far from every taxel are not, and are no location); ``reach`` (H,)
    [m] the radius of each hand's touch sphere; ``half`` (H,) [m] each hand capsule's half
    length and ``tip_sign`` (H,) +1 / -1 which way along its axis the fingertip is.
    """

    body: Body
    tm: object
    point_part: np.ndarray
    is_taxel: np.ndarray
    taxel: np.ndarray
    rank: np.ndarray
    local: np.ndarray
    local_normal: np.ndarray
    w_point: np.ndarray
    w_normal: np.ndarray
    felt_parts: np.ndarray
    sensed: np.ndarray
    reach: np.ndarray
    half: np.ndarray
    tip_sign: np.ndarray
    kin: tuple

    @classmethod
    def of(cls, body: Body, touch_model) -> UpperBodySurface:
        """The surface of the upper body ``body`` felt through ``touch_model`` (its
        :class:`~mjgoals.body.upper_body.touch.BodyTouch`, kinematic or auto)."""
        kt = touch_model.kinematic
        if kt is None:
            raise ValueError("the upper body's surface needs a touch model with a kinematic touch")
        g = kt.geometry
        m = body.skin_model
        skin = g.skin
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        parts = tuple(body.body_parts)
        hand_geom = [int(np.flatnonzero(g.is_hand)[k]) for k in range(int(g.is_hand.sum()))]
        if len(hand_geom) != 2:
            raise ValueError("the upper body's surface needs two hands")
        reach = np.array([g.radius[i] + g.half[i] for i in hand_geom])
        geom_of_part = np.zeros(len(parts), dtype=np.int64)
        for k in range(len(parts)):
            idx = np.flatnonzero(skin.part == k)
            geom_of_part[k] = int(np.searchsorted(g.skin_start, idx[0], side="right") - 1)
        # which parts each hand may touch alone (module docstring)
        felt = np.zeros((2, len(parts)), dtype=bool)
        for p, (i, j) in enumerate(g.pairs):
            if not g.touch_pair[p]:
                continue
            for h, hg in enumerate(hand_geom):
                other = j if i == hg else (i if j == hg else -1)
                if other >= 0 and not g.is_hand[other]:
                    felt[h] |= geom_of_part == other
        rows = []  # (part, is_taxel, taxel, local point, local normal)
        for k in range(len(parts)):
            idx = np.flatnonzero(skin.part == k)
            gi = int(geom_of_part[k])
            gid = int(g.geoms[gi])
            axis = _geom_axis(m, gid)
            a = m.geom_pos[gid] - g.half[gi] * axis
            b = m.geom_pos[gid] + g.half[gi] * axis
            for t in idx:
                rows.append((k, True, int(t), skin.pos[t].copy(), skin.normal[t].copy()))
            pos = skin.pos[idx]
            lim = NEIGHBOUR * float(skin.spacing[idx[0]])
            for u in range(len(idx)):
                for v in range(u + 1, len(idx)):
                    if np.linalg.norm(pos[u] - pos[v]) < lim:
                        q, nrm = _surface_point(0.5 * (pos[u] + pos[v]), a, b, g.radius[gi])
                        rows.append((k, False, -1, q, nrm))
        n_pts = len(rows)
        w_point = np.zeros((n_pts, skin.n))
        w_normal = np.zeros((n_pts, skin.n))
        rank = np.zeros(n_pts, dtype=np.int64)
        seen: dict[int, int] = {}
        for r, (k, _, _, q, nrm) in enumerate(rows):
            rank[r] = seen.get(k, 0)
            seen[k] = rank[r] + 1
            # every taxel of the point's rigid body (the head's sphere carries head and face)
            on_body = np.flatnonzero(skin.body == skin.body[np.flatnonzero(skin.part == k)[0]])
            w_point[r, on_body] = _affine_weights(skin.pos[on_body], q, 1.0)
            w_normal[r, on_body] = _affine_weights(skin.pos[on_body], nrm, 0.0)
        qpos = np.array([m.jnt_qposadr[m.actuator_trnid[a, 0]] for a in range(m.nu)])
        hand_ids = np.array([int(g.geoms[i]) for i in hand_geom], dtype=np.int64)
        # the fingertip: the end of the hand capsule away from the wrist (its body's origin)
        tip_sign = np.array(
            [
                1.0 if (m.geom_pos[gid] @ _geom_axis(m, gid)) > 0 else -1.0
                for gid in hand_ids.tolist()
            ]
        )
        surf = cls(
            body=body,
            tm=touch_model,
            point_part=np.array([r[0] for r in rows], dtype=np.int64),
            is_taxel=np.array([r[1] for r in rows], dtype=bool),
            taxel=np.array([r[2] for r in rows], dtype=np.int64),
            rank=rank,
            local=np.array([r[3] for r in rows]),
            local_normal=np.array([r[4] for r in rows]),
            w_point=w_point,
            w_normal=w_normal,
            felt_parts=felt,
            sensed=np.ones(n_pts, dtype=bool),
            reach=reach,
            half=np.array([g.half[i] for i in hand_geom]),
            tip_sign=tip_sign,
            kin=(m, d, qpos, skin.site.copy(), hand_ids, kt.collision),
        )
        sens, _ = surf.positions(np.asarray(body.rest_posture, dtype=np.float64))
        for r in range(n_pts):
            feel = np.flatnonzero(felt[:, surf.point_part[r]])
            if feel.size:
                surf.sensed[r] = bool(surf.ideal_touch(sens, int(feel[0]), float(r)).any())
        return surf

    # ------------------------------------------------------------------ the protocol
    @property
    def n_hands(self) -> int:
        return int(self.felt_parts.shape[0])

    @property
    def n_locations(self) -> int:
        """L, the number of fine points."""
        return int(self.point_part.size)

    def locations(self, hand: int, *, resolution: int = 2, phase: float = 0.0) -> np.ndarray:
        """(L_h,) float64 locations (fine-point indices) hand ``hand`` can feel alone, in the
        half ``phase`` (``SPLIT_PHASES``: 0.0 the even points of each part, 0.5 the odd ones);
        ``resolution`` 2: taxels and midpoints, 1: taxels only."""
        if resolution not in (1, 2):
            raise ValueError(f"the upper body's resolution is 1 or 2, got {resolution}")
        if phase not in SPLIT_PHASES:
            raise ValueError(f"the upper body's phase is one of {SPLIT_PHASES}, got {phase}")
        keep = self.felt_parts[hand][self.point_part] & (self.rank % 2 == int(phase * 2))
        keep &= self.sensed
        if resolution == 1:
            keep &= self.is_taxel
        return np.flatnonzero(keep).astype(np.float64)

    def part_of(self, x: float) -> int:
        """Index into ``body.body_parts`` of the part location ``x`` lies on."""
        return int(self.point_part[self._index(x)])

    def _index(self, x: float) -> int:
        i = int(round(float(x)))
        if not (0 <= i < self.n_locations and i == float(x)):
            raise ValueError(f"no location {x!r} on the upper body (0 .. {self.n_locations - 1})")
        return i

    def frame(self, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(sensors (n, 3), hands (H, 3), tips (H, 3)) [m] of a (J,) posture [rad] (clipped
        to the ranges): taxel positions, hand centres and the centres of the hands' fingertip
        spheres (the capsule's end away from the wrist), world frame, from the model's
        kinematics (``mj_kinematics``)."""
        m, d, qpos, sites, hand_ids, _ = self.kin
        lo, hi = self.body.joint_ranges[:, 0], self.body.joint_ranges[:, 1]
        d.qpos[qpos] = np.clip(angles, lo, hi)
        mujoco.mj_kinematics(m, d)
        axes = d.geom_xmat[hand_ids].reshape(-1, 3, 3)[:, :, 2]
        hands = d.geom_xpos[hand_ids].copy()
        tips = hands + (self.tip_sign * self.half)[:, None] * axes
        return d.site_xpos[sites].copy(), hands, tips

    def positions(self, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(sensors (n, 3), hands (H, 3)) [m] of a (J,) posture [rad]: the values of
        ``body.sensor_positions`` / ``body.hand_positions``."""
        sens, hands, _ = self.frame(angles)
        return sens, hands

    def batch_positions(self, postures: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(sensors (N, n, 3), hands (N, H, 3)) [m] of (N, J) postures [rad]."""
        out = [self.positions(p) for p in np.asarray(postures, dtype=np.float64)]
        return np.array([o[0] for o in out]), np.array([o[1] for o in out])

    def point(self, sens: np.ndarray, x: float) -> tuple[np.ndarray, np.ndarray]:
        """(point (3,), outward unit normal (3,)) [m] of location ``x`` on a posture's skin,
        from its taxel positions ``sens`` (n, 3)."""
        i = self._index(x)
        nrm = self.w_normal[i] @ sens
        return self.w_point[i] @ sens, nrm / np.linalg.norm(nrm)

    def batch_goal_distance(
        self, sens: np.ndarray, hands: np.ndarray, hand: int, x: float, standoff: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """(distance (2, N) [m], sides (2,) = (+1, -1)): for N postures' taxels (N, n, 3) and
        hands (N, H, 3), the distance from hand ``hand``'s centre to the point ``standoff`` m
        off location ``x`` along its outward normal (side +1) and inward (side -1, inside the
        body: no target uses it; kept for the protocol's two sides)."""
        i = self._index(x)
        p = np.einsum("n,Nnd->Nd", self.w_point[i], sens)
        nrm = np.einsum("n,Nnd->Nd", self.w_normal[i], sens)
        nrm /= np.linalg.norm(nrm, axis=1)[:, None]
        sides = np.array([1, -1])
        dist = np.stack(
            [np.linalg.norm(hands[:, hand] - (p + s * standoff * nrm), axis=1) for s in sides]
        )
        return dist, sides

    def self_intersects(self, angles: np.ndarray) -> bool:
        """Whether the posture collides with itself (the upper body's test,
        :class:`mjgoals.body.upper_body.collision.SelfCollision`: a hand may sink 1 cm into
        the skin)."""
        m, d, qpos, _, _, collision = self.kin
        lo, hi = self.body.joint_ranges[:, 0], self.body.joint_ranges[:, 1]
        d.qpos[qpos] = np.clip(angles, lo, hi)
        mujoco.mj_kinematics(m, d)
        return bool(collision.check(d) >= 0)

    def batch_self_intersects(self, postures: np.ndarray) -> np.ndarray:
        """(N,) bool :meth:`self_intersects` of (N, J) postures."""
        return np.array([self.self_intersects(p) for p in postures], dtype=bool)

    def ideal_touch(self, sens: np.ndarray, hand: int, x: float, tm=None) -> np.ndarray:
        """(n,) the term of hand ``hand`` alone (``BodyTouch.hand_terms``) with its touch
        sphere pressed ``PRESS`` into the skin at location ``x`` of the taxel positions
        ``sens`` (n, 3): its centre ``reach[hand] - PRESS`` m off the point along the normal,
        the other hand far."""
        touch = self.tm if tm is None else tm
        p, nrm = self.point(sens, x)
        hands = np.full((self.n_hands, 3), FAR)
        hands[hand] = p + (self.reach[hand] - PRESS) * nrm
        return touch.hand_terms(sens, hands)[hand]
