"""Where a hand can touch the body: the outcome space of the self-touch benchmark v2.

The v2 targets (docs/benchmark.md, "Version 2") are cells of outcome space: (hand, location on
the skin). A :class:`Surface` gives, for a body, the locations a hand can feel and the point
(and outward direction) of each location for a posture, so that an optimiser can put a hand
there. Everything is in arrays of ``H`` hands and ``D = body.position_dim`` coordinates, so a
body in space provides its own surface with the same members; the planar body's is
:class:`PlanarSurface`.

Planar body (``LineDrawing``): the sensors sit on the body line at fixed fractions of its
length, so each sensor is an affine function of two consecutive body-line points (which segment
and how far along it: fixed, because the links are rigid). The gaussian touch
(``mjgoals.body.touch.GaussianTouch``) registers a hand on a chord between two consecutive
sensors of the hand's partial chain, at the hand's orthogonal projection. A location is a
place ``x`` on the sensor polyline, in sensor-index units (``x = k + t``: the point a fraction
``t`` along the chord from sensor ``k`` to sensor ``k + 1``); a hand can feel ``x`` when ``x``
lies on its partial chain (``felt_sensors``: all but the ``gap`` sensors nearest the hand).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from mjgoals.benchmark.geometry import chain_self_intersects, chains_self_intersect
from mjgoals.body import Body, LineDrawing, line_drawing
from mjgoals.body.touch import GaussianTouch

FAR = 1.0e6
"""A coordinate far from the body: where a hand is put to compute another hand's touch alone."""


@runtime_checkable
class Surface(Protocol):
    """What the v2 generator needs of a body's outcome space (``H`` hands, ``n`` sensors,
    ``D`` coordinates, ``J`` joints; model units, rad). A location is a float naming a place
    on the skin (the planar body: sensor-index units along the sensor polyline).

    * ``n_hands``; ``locations(hand, *, resolution, phase) -> (L,)`` the grid of places hand
      ``hand`` can feel; ``part_of(x) -> int`` its index into ``body.body_parts``.
    * ``positions(angles (J,)) -> (sensors (n, D), hands (H, D))``;
      ``batch_positions(postures (N, J)) -> ((N, n, D), (N, H, D))``.
    * ``point(sensors, x) -> (point (D,), normal (D,))``: the place and its outward unit normal
      on the skin of a posture; ``batch_goal_distance(sensors (N, n, D), hands (N, H, D),
      hand, x, standoff) -> (distance (2, N), sides (2,))``: each posture's distance from hand
      ``hand`` to ``standoff`` off the place, on each of two sides.
    * ``self_intersects(angles) -> bool`` and ``batch_self_intersects(postures (N, J)) ->
      (N,) bool``: the body through itself.
    * ``ideal_touch(sensors, hand, x, touch_model) -> (n,)``: the touch of hand ``hand`` alone
      exactly at the place.
    """

    n_hands: int

    def locations(self, hand: int, *, resolution: int, phase: float) -> np.ndarray: ...

    def part_of(self, x: float) -> int: ...

    def positions(self, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def batch_positions(self, postures: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def point(self, sens: np.ndarray, x: float) -> tuple[np.ndarray, np.ndarray]: ...

    def batch_goal_distance(
        self, sens: np.ndarray, hands: np.ndarray, hand: int, x: float, standoff: float
    ) -> tuple[np.ndarray, np.ndarray]: ...

    def self_intersects(self, angles: np.ndarray) -> bool: ...

    def batch_self_intersects(self, postures: np.ndarray) -> np.ndarray: ...

    def ideal_touch(self, sens: np.ndarray, hand: int, x: float, tm: Any) -> np.ndarray: ...


def surface_of(body: Body, touch_model: Any) -> Surface:
    """The outcome space of ``body`` felt through ``touch_model``: :class:`PlanarSurface` for a
    body drawn as a body line with the gaussian touch; a one-line ValueError otherwise (a body
    in space provides its own :class:`Surface`)."""
    if isinstance(body, LineDrawing) and isinstance(touch_model, GaussianTouch):
        return PlanarSurface.of(body, touch_model)
    raise ValueError(f"the self-touch benchmark v2 has no outcome space for the {body.name} body")


@dataclass(frozen=True)
class PlanarSurface:
    """The outcome space of a planar body (module docstring).

    ``seg`` (n,) int64 and ``frac`` (n,) float64: sensor ``i`` sits ``frac[i]`` of the way
    along body-line segment ``seg[i]``; ``felt`` (H, 2) int64 [lo, hi) the sensors each hand
    feels; ``hand_points`` (H,) int64 the body-line point of each hand; ``line`` the body's
    :class:`mjgoals.body.LineDrawing` (the body itself).
    """

    body: Body
    line: LineDrawing
    seg: np.ndarray
    frac: np.ndarray
    felt: np.ndarray
    hand_points: np.ndarray

    @classmethod
    def of(cls, body: Body, touch_model: GaussianTouch) -> PlanarSurface:
        """The surface of ``body`` (a :class:`mjgoals.body.LineDrawing`) felt through
        ``touch_model`` (a gaussian touch: its ``gap`` says what each hand feels)."""
        line = line_drawing(body)
        rest = line.forward_kinematics(np.asarray(body.rest_posture, dtype=np.float64))
        lengths = np.linalg.norm(np.diff(rest, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(lengths)])
        s = np.asarray(line.sensor_arclength, dtype=np.float64) * cum[-1]
        seg = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(lengths) - 1)
        frac = (s - cum[seg]) / lengths[seg]
        n, gap = body.n_sensors, int(touch_model.gap)
        felt = np.array([[gap, n], [0, n - gap]], dtype=np.int64)
        hand_points = np.array([0, line.line_points - 1], dtype=np.int64)
        return cls(body=body, line=line, seg=seg, frac=frac, felt=felt, hand_points=hand_points)

    @property
    def n_hands(self) -> int:
        return int(self.felt.shape[0])

    def positions(self, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(sensors (n, 2), hands (H, 2)) of a (J,) posture [rad], model units (the same
        values as ``body.sensor_positions``, without its per-call overhead)."""
        chain = self.line.forward_kinematics(angles)
        a = chain[self.seg]
        sens = a + self.frac[:, None] * (chain[self.seg + 1] - a)
        return sens, chain[self.hand_points]

    def batch_positions(self, postures: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(sensors (N, n, 2), hands (N, H, 2)) of (N, J) postures [rad]."""
        chains = np.array([self.line.forward_kinematics(p) for p in postures])  # (N, K, 2)
        a = chains[:, self.seg]
        return a + self.frac[None, :, None] * (chains[:, self.seg + 1] - a), chains[
            :, self.hand_points
        ]

    def self_intersects(self, angles: np.ndarray) -> bool:
        """Whether the posture's body line intersects itself (``chain_self_intersects``)."""
        return chain_self_intersects(self.line.forward_kinematics(angles))

    def batch_self_intersects(self, postures: np.ndarray) -> np.ndarray:
        """(N,) bool :meth:`self_intersects` of (N, J) postures."""
        chains = np.array([self.line.forward_kinematics(p) for p in postures])
        return chains_self_intersect(chains)

    def batch_goal_distance(
        self, sens: np.ndarray, hands: np.ndarray, hand: int, x: float, standoff: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """(distance (2, N), sides (2,) = (+1, -1)): for each of N postures' sensors (N, n, 2)
        and hands (N, H, 2), the distance from hand ``hand`` to the point ``standoff`` off
        location ``x`` along the chord's normal on each side."""
        k = min(int(np.floor(x)), sens.shape[1] - 2)
        t = x - k
        a, b = sens[:, k], sens[:, k + 1]
        d = b - a
        nrm = np.stack([-d[:, 1], d[:, 0]], axis=1) / np.linalg.norm(d, axis=1)[:, None]
        p = a + t * d
        sides = np.array([1, -1])
        dist = np.stack(
            [np.linalg.norm(hands[:, hand] - (p + side * standoff * nrm), axis=1) for side in sides]
        )
        return dist, sides

    def locations(self, hand: int, *, resolution: int, phase: float) -> np.ndarray:
        """(L,) locations ``x`` [sensor-index units] hand ``hand`` can feel, on the grid
        ``k / resolution + phase`` (``phase`` in [0, 1 / resolution))."""
        lo, hi = self.felt[hand]
        grid = np.arange(lo * resolution, (hi - 1) * resolution + 1) / resolution + phase
        return grid[grid <= hi - 1 + 1e-12]

    def point(self, sens: np.ndarray, x: float) -> tuple[np.ndarray, np.ndarray]:
        """(point (2,), unit normal (2,)) of location ``x`` on the sensor polyline ``sens``
        (n, 2): the point a fraction ``x - k`` along the chord from sensor ``k = floor(x)``,
        and the chord's left-hand normal."""
        k = min(int(np.floor(x)), sens.shape[0] - 2)
        t = x - k
        a, b = sens[k], sens[k + 1]
        d = b - a
        nrm = np.array([-d[1], d[0]]) / np.linalg.norm(d)
        return a + t * d, nrm

    def part_of(self, x: float) -> int:
        """Index into ``body.body_parts`` of the part location ``x`` lies on (its nearest
        sensor's)."""
        return int(self.body.sensor_parts[int(np.rint(x))])

    def ideal_touch(self, sens: np.ndarray, hand: int, x: float, tm: GaussianTouch) -> np.ndarray:
        """(n,) the touch of hand ``hand`` alone, placed exactly at location ``x`` of ``sens``
        (n, 2): one contact there (the other hands far away)."""
        hands = np.full((self.n_hands, 2), FAR)
        hands[hand] = self.point(sens, x)[0]
        return tm.hand_terms(sens, hands)[hand]
