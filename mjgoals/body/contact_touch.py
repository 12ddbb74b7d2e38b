"""A second touch model: touch from MuJoCo's own contacts (physics mode).

Where :class:`mjgoals.body.touch.GaussianTouch` decides from geometry alone whether a hand is
close enough to the body line, :class:`ContactTouch` lets the physics decide: a hand touches
only where MuJoCo reports a contact between the hand's geom and the body (a link, the torso or
the other hand). Each contact point is projected onto the chain of the sensors that hand can
feel (all but the ``gap`` sensors nearest to it, as in the gaussian touch, docs/model.md)
and spread over them as a gaussian in arc length. It plugs into the task unchanged
(``load(touch_model=ContactTouch())``).
In kinematic mode, where no dynamics run, it asks MuJoCo for the collisions of the posture
(``mj_collision``), so overlapping geoms count as contacts there.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numba import njit

from mjgoals.body.model import HAND_GEOMS, N_SENSORS


@njit(cache=True)
def _project(sensor_xy, lo, hi, px, py):
    """Arc length (link units, from sensor ``lo``) of the point of the sensor chain lo..hi
    nearest to (px, py), and that arc length for every sensor of the chain."""
    best_d2, best_s, s = np.inf, 0.0, 0.0
    for k in range(lo, hi):
        ax, ay = sensor_xy[k, 0], sensor_xy[k, 1]
        bx, by = sensor_xy[k + 1, 0], sensor_xy[k + 1, 1]
        ex, ey = bx - ax, by - ay
        ll = ex * ex + ey * ey
        t = 0.0 if ll == 0.0 else ((px - ax) * ex + (py - ay) * ey) / ll
        t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
        dx, dy = ax + t * ex - px, ay + t * ey - py
        d2 = dx * dx + dy * dy
        seg = np.sqrt(ll)
        if d2 < best_d2:
            best_d2, best_s = d2, s + t * seg
        s += seg
    return best_s


@njit(cache=True)
def contact_touch_kernel(sensor_xy, points, hands, gap, sigma, out):
    """out (30,) = sum over contact points of a gaussian (sigma, link units of arc length)
    around the point's projection on the chain its hand can feel. points (K, 2); hands (K,)
    0 = left hand, 1 = right hand."""
    n = sensor_xy.shape[0]
    out[:] = 0.0
    inv = 1.0 / (2.0 * sigma * sigma)
    for c in range(points.shape[0]):
        lo, hi = (gap, n - 1) if hands[c] == 0 else (0, n - 1 - gap)
        u = _project(sensor_xy, lo, hi, points[c, 0], points[c, 1])
        s = 0.0
        for k in range(lo, hi + 1):
            if k > lo:
                dx = sensor_xy[k, 0] - sensor_xy[k - 1, 0]
                dy = sensor_xy[k, 1] - sensor_xy[k - 1, 1]
                s += np.sqrt(dx * dx + dy * dy)
            out[k] += np.exp(-((s - u) ** 2) * inv)


@njit(cache=True)
def gather_hand_contacts(geom, pos, hand_geoms, skip, points, hands):
    """Copy the body-plane positions of hand contacts into ``points`` (K, 2) and which hand
    into ``hands`` (K,); returns K. geom (ncon, 2), pos (ncon, 3) from MuJoCo's contacts;
    ``skip`` (ngeom,) marks geoms that are not the body (floor, visual-only)."""
    k = 0
    for c in range(geom.shape[0]):
        for h in range(hand_geoms.shape[0]):
            for side in range(2):
                if geom[c, side] == hand_geoms[h] and not skip[geom[c, 1 - side]]:
                    if k < points.shape[0]:
                        points[k, 0] = pos[c, 0]
                        points[k, 1] = pos[c, 1]
                        hands[k] = h
                    k += 1
    return k


class ContactTouch:
    """Touch where MuJoCo's contacts say a hand meets the body (physics mode).

    Parameters: ``sigma`` (link units of arc length; 0.36 is the authors' 0.06 of the
    partial chain, which is ~6 link units long) and ``gap`` (7). Activations are >= 0 and add
    up over contacts, like the authors' code's.
    """

    def __init__(self, sigma: float = 0.36, gap: int = 7, n_sensors: int = N_SENSORS):
        self.sigma = float(sigma)
        self.gap = int(gap)
        self.n_sensors = int(n_sensors)
        if self.n_sensors < 2 or not 0 <= self.gap < self.n_sensors - 1 or not self.sigma > 0:
            raise ValueError(f"need sigma > 0, n_sensors >= 2, 0 <= gap < n_sensors - 1: {self!r}")
        # A hand sphere meets at most 8 body geoms (6 links, the torso, the other hand) with
        # one contact each (condim 1); each contact adds at most 1 to a sensor.
        self.max_activation = 16.0
        self._hand_geoms: np.ndarray | None = None
        self._model_id = None

    def _bind(self, physics) -> None:
        m = physics.model.ptr
        self._hand_geoms = np.array([m.geom(name).id for name in HAND_GEOMS], dtype=np.int64)
        self._skip = np.array(
            [
                m.geom(i).name == "floor" or m.geom(i).name.endswith("_visual")
                for i in range(m.ngeom)
            ],
            dtype=np.bool_,
        )
        self._points = np.zeros((16, 2))
        self._hands = np.zeros(16, dtype=np.int64)
        self._model_id = id(m)

    def contact_points(self, physics) -> tuple[np.ndarray, np.ndarray]:
        """(points (K, 2) body-plane contact positions, hands (K,) 0 left / 1 right) of the
        current hand-body contacts; a contact between the two hands counts for both. The
        arrays are views of buffers reused by the next call."""
        if self._model_id != id(physics.model.ptr):
            self._bind(physics)
        d = physics.data.ptr
        if physics.mode == "kinematic":  # no mj_step ran: detect this posture's contacts
            mujoco.mj_collision(physics.model.ptr, d)
        if d.ncon == 0:
            return self._points[:0], self._hands[:0]
        contact = d.contact
        geom, pos = contact.geom, contact.pos
        k = gather_hand_contacts(geom, pos, self._hand_geoms, self._skip, self._points, self._hands)
        if k > self._points.shape[0]:  # more contacts than ever before: grow and redo
            self._points = np.zeros((2 * k, 2))
            self._hands = np.zeros(2 * k, dtype=np.int64)
            gather_hand_contacts(geom, pos, self._hand_geoms, self._skip, self._points, self._hands)
        return self._points[:k], self._hands[:k]

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_model_id"] = None  # rebind to whatever physics it observes after unpickling
        return state

    def observe(self, physics, out: np.ndarray) -> np.ndarray:
        """(30,) activations from the physics' current contacts and sensor sites."""
        sensor_xy, _ = physics.fast_positions()
        points, hands = self.contact_points(physics)
        contact_touch_kernel(sensor_xy, points, hands, self.gap, self.sigma, out)
        np.minimum(out, self.max_activation, out=out)
        return out

    def __repr__(self) -> str:
        return f"ContactTouch(sigma={self.sigma}, gap={self.gap})"
