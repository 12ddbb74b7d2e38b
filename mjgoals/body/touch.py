"""Touch: a sensor layer on top of the body model.

A touch model maps the current body state to n_sensors (30) non-negative sensor activations
(the ``touch`` observation). The task only talks to it through :class:`TouchModel`, so a different
implementation (e.g. MuJoCo's native contact ``touch`` sensors in physics mode) can be swapped in
without changing the task.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numba import njit


@runtime_checkable
class TouchModel(Protocol):
    """Protocol for touch layers.

    ``observe(physics, out)`` is what the task calls each step; it must write the
    (n_sensors,) float64 activations (in [0, max_activation]) into ``out`` and return it.
    ``compute(sensor_xy, hand_xy, out=None)`` is the pure geometric form (optional for models
    that need the physics, e.g. contact-based ones).
    """

    n_sensors: int
    max_activation: float  # upper bound of every activation (may be inf)

    def observe(self, physics, out: np.ndarray) -> np.ndarray: ...


@njit(cache=True, nogil=True, _nrt=False)
def touch_one_hand(sensor_xy, hand_x, hand_y, lo, hi, eps, inv2s2, out, chain_u, tp):
    """One hand's term of :func:`gaussian_touch_kernel`, added into ``out`` (n,): the hand at
    (hand_x, hand_y) on the partial chain through sensors lo..hi-1. chain_u (n,), tp: scratch."""
    m = hi - lo
    total = 0.0
    chain_u[0] = 0.0
    for k in range(m - 1):
        dx = sensor_xy[lo + k + 1, 0] - sensor_xy[lo + k, 0]
        dy = sensor_xy[lo + k + 1, 1] - sensor_xy[lo + k, 1]
        total += np.sqrt(dx * dx + dy * dy)
        chain_u[k + 1] = total
    if total <= 0.0:
        return
    inv_total = 1.0 / total
    ntp = 0
    for k in range(m - 1):
        ax = sensor_xy[lo + k, 0]
        ay = sensor_xy[lo + k, 1]
        dx = sensor_xy[lo + k + 1, 0] - ax
        dy = sensor_xy[lo + k + 1, 1] - ay
        px = hand_x - ax
        py = hand_y - ay
        cross = dx * py - dy * px
        if cross < 0.0:
            cross = -cross
        if cross >= eps:
            continue
        len2 = dx * dx + dy * dy
        if len2 <= 0.0:
            continue
        t = (dx * px + dy * py) / len2
        if t < 0.0 or t > 1.0:
            continue
        u = (chain_u[k] + t * (chain_u[k + 1] - chain_u[k])) * inv_total
        dup = False
        for j in range(ntp):
            if abs(tp[j] - u) < 1e-12:
                dup = True
                break
        if not dup and ntp < tp.shape[0]:
            tp[ntp] = u
            ntp += 1
    for j in range(ntp):
        u = tp[j]
        for k in range(m):
            d = u - chain_u[k] * inv_total
            out[lo + k] += np.exp(-d * d * inv2s2)


@njit(cache=True, nogil=True, _nrt=False)
def felt_sensors(hand, n, gap):
    """(lo, hi): hand 0 (left, on the sensor-0 side) feels sensors gap..n-1, hand 1 (right)
    feels 0..n-1-gap; hi is exclusive."""
    return (gap, n) if hand == 0 else (0, n - gap)


@njit(cache=True, nogil=True, _nrt=False)
def gaussian_touch_kernel(sensor_xy, hand_xy, sigma, eps, gap, out, chain_u, tp):
    """Reference section 1.3 touch, written into ``out`` (n,). See :class:`GaussianTouch`."""
    n = sensor_xy.shape[0]
    for i in range(n):
        out[i] = 0.0
    inv2s2 = 1.0 / (2.0 * sigma * sigma)
    for h in range(2):  # the left hand's term, then the right hand's
        lo, hi = felt_sensors(h, n, gap)
        touch_one_hand(
            sensor_xy, hand_xy[h, 0], hand_xy[h, 1], lo, hi, eps, inv2s2, out, chain_u, tp
        )


@njit(cache=True, nogil=True, _nrt=False)
def hand_touch_kernel(sensor_xy, hand_xy, sigma, eps, gap, per_hand, chain_u, tp):
    """Each hand's own term of :func:`gaussian_touch_kernel`, into ``per_hand`` (2, n) [left,
    right] (the two rows add up to the touch, bit for bit when one of them is zero): the one
    code behind ``GaussianTouch.hand_terms``, the benchmark's ``hand_touch`` and the compiled
    loop's self-touch coverage. sensor_xy (n, 2), hand_xy (2, 2) link units; chain_u (n,), tp:
    scratch."""
    n = sensor_xy.shape[0]
    inv2s2 = 1.0 / (2.0 * sigma * sigma)  # as gaussian_touch_kernel computes it
    for h in range(2):
        out = per_hand[h]
        for k in range(n):
            out[k] = 0.0
        lo, hi = felt_sensors(h, n, gap)
        touch_one_hand(
            sensor_xy, hand_xy[h, 0], hand_xy[h, 1], lo, hi, eps, inv2s2, out, chain_u, tp
        )


@njit(cache=True, nogil=True, _nrt=False)
def gather_xy(site_xpos, ids, out):
    """out[k, :] = site_xpos[ids[k], :2] (no allocation)."""
    for k in range(ids.shape[0]):
        out[k, 0] = site_xpos[ids[k], 0]
        out[k, 1] = site_xpos[ids[k], 1]


@njit(cache=True, nogil=True, _nrt=False)
def gaussian_observe_kernel(
    site_xpos, sensor_ids, hand_ids, sensor_buf, hand_buf, prm, gap, out, chain_u, tp
):
    """Gather the sensor / hand sites' (x, y) into the buffers and compute the touch into
    ``out`` in one call. prm = (sigma, contact_distance)."""
    gather_xy(site_xpos, sensor_ids, sensor_buf)
    gather_xy(site_xpos, hand_ids, hand_buf)
    gaussian_touch_kernel(sensor_buf, hand_buf, prm[0], prm[1], gap, out, chain_u, tp)


class GaussianTouch:
    """The authors' hand-driven gaussian touch (docs/model.md, "The body, as the agent sees it").

    For each hand, the sensors it can feel are all but the ``gap`` sensors nearest to it (left
    hand: sensors gap..29; right hand: 0..29-gap). Along the polyline through those sensors, a
    touch point is registered at normalised arc length ``u`` of the hand's orthogonal projection
    on every chord (a, b) with ``|cross(b - a, hand - a)| < contact_distance`` and projection
    parameter ``0 <= t <= 1`` (a tolerant test; the authors' exact float equality rejected
    ~30% of valid projections). Note that, as in the authors' code, ``contact_distance`` bounds the
    *cross product*, i.e. chord length times perpendicular distance: with uniform sensors
    (chords ~0.276) the hand touches within ~0.18 link units of the chord. Exact duplicate
    touch points are merged. Each felt sensor y gets ``sum_u exp(-(u - u_y)^2 / (2 sigma^2))``,
    with ``u_y`` its own normalised arc length on the partial chain; both hands add up, so values
    are >= 0 and not bounded by 1.

    Parameters: ``sigma`` in normalised partial-chain units (0.06), ``contact_distance`` (0.05,
    cross-product units, see above), ``gap`` (7 = int(30/4)).
    """

    def __init__(
        self,
        sigma: float = 0.06,
        contact_distance: float = 0.05,
        gap: int = 7,
        n_sensors: int = 30,
    ):
        self.sigma = float(sigma)
        self.contact_distance = float(contact_distance)
        self.gap = int(gap)
        self.n_sensors = int(n_sensors)
        if self.n_sensors < 2 or not 0 <= self.gap < self.n_sensors - 1:
            raise ValueError(f"need n_sensors >= 2 and 0 <= gap < n_sensors - 1, got {self!r}")
        if not (self.sigma > 0 and self.contact_distance > 0):
            raise ValueError(f"sigma and contact_distance must be > 0, got {self!r}")
        # Each hand registers at most one touch point per chord of its partial chain, each
        # adding at most 1 to a sensor: an upper bound of every activation.
        self.max_activation = 2.0 * (self.n_sensors - 1 - self.gap)
        self._chain_u = np.empty(self.n_sensors)
        self._tp = np.empty(4 * self.n_sensors)
        self._prm = np.array([self.sigma, self.contact_distance])

    def _positions(self, sensor_xy, hand_xy) -> tuple[np.ndarray, np.ndarray]:
        """sensor_xy (n_sensors, 2) and hand_xy (2, 2) as C-contiguous float64 arrays
        (``ValueError`` naming the shapes otherwise)."""
        sensor_xy = np.ascontiguousarray(sensor_xy, dtype=np.float64)
        hand_xy = np.ascontiguousarray(hand_xy, dtype=np.float64)
        if sensor_xy.shape != (self.n_sensors, 2) or hand_xy.shape != (2, 2):
            raise ValueError(
                f"expected sensor_xy ({self.n_sensors}, 2) and hand_xy (2, 2), got "
                f"{sensor_xy.shape} and {hand_xy.shape}"
            )
        return sensor_xy, hand_xy

    def compute(self, sensor_xy, hand_xy, out: np.ndarray | None = None) -> np.ndarray:
        """Touch activations.

        sensor_xy: (30, 2) float64 sensor positions (body-plane link units); hand_xy: (2, 2)
        float64 [left, right] hand positions. Returns ``out`` (30,) float64 if given, else a new
        array. C-contiguous float64 inputs are fastest (~1 us per call).
        """
        sensor_xy, hand_xy = self._positions(sensor_xy, hand_xy)
        if out is None:
            out = np.empty(self.n_sensors)
        elif out.shape != (self.n_sensors,) or out.dtype != np.float64:
            raise ValueError(f"out must be a ({self.n_sensors},) float64 array")
        gaussian_touch_kernel(
            sensor_xy,
            hand_xy,
            self.sigma,
            self.contact_distance,
            self.gap,
            out,
            self._chain_u,
            self._tp,
        )
        return out

    def hand_terms(self, sensor_xy, hand_xy, out: np.ndarray | None = None) -> np.ndarray:
        """Each hand's own term of :meth:`compute`, (2, n_sensors) [left, right]: the touch is
        their sum. Same inputs as :meth:`compute` (finite, else ``ValueError``); returns ``out``
        (2, n_sensors) float64 if given, else a new array."""
        sensor_xy, hand_xy = self._positions(sensor_xy, hand_xy)
        if not (np.isfinite(sensor_xy).all() and np.isfinite(hand_xy).all()):
            raise ValueError("non-finite sensor or hand positions")
        if out is None:
            out = np.empty((2, self.n_sensors))
        elif out.shape != (2, self.n_sensors) or out.dtype != np.float64:
            raise ValueError(f"out must be a (2, {self.n_sensors}) float64 array")
        hand_touch_kernel(
            sensor_xy,
            hand_xy,
            self.sigma,
            self.contact_distance,
            self.gap,
            out,
            self._chain_u,
            self._tp,
        )
        return out

    def observe(self, physics, out: np.ndarray) -> np.ndarray:
        """Touch from a :class:`mjgoals.body.physics.BodyPhysics`' current sensor/hand sites,
        written into ``out`` (n_sensors,) (the task's preallocated buffer); one compiled call.
        Also refreshes ``physics.fast_positions()``'s buffers."""
        gaussian_observe_kernel(
            *physics.fast_position_sources(), self._prm, self.gap, out, self._chain_u, self._tp
        )
        return out

    def observe_buffers(self, physics) -> dict:
        """The arguments :meth:`observe` passes to :func:`gaussian_observe_kernel` for
        ``physics`` (for compiled loops doing the same call): ``site_xpos``, ``sensor_ids``,
        ``hand_ids``, ``sensor_buf``, ``hand_buf`` (``physics.fast_position_sources()``),
        ``prm`` (sigma, contact_distance), ``gap``, ``chain_u``, ``tp`` (scratch)."""
        site_xpos, sensor_ids, hand_ids, sensor_buf, hand_buf = physics.fast_position_sources()
        return {
            "site_xpos": site_xpos,
            "sensor_ids": sensor_ids,
            "hand_ids": hand_ids,
            "sensor_buf": sensor_buf,
            "hand_buf": hand_buf,
            "prm": self._prm,
            "gap": self.gap,
            "chain_u": self._chain_u,
            "tp": self._tp,
        }

    def __repr__(self) -> str:
        return (
            f"GaussianTouch(sigma={self.sigma}, contact_distance={self.contact_distance}, "
            f"gap={self.gap})"
        )
