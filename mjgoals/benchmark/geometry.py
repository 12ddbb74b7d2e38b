"""Body geometry the benchmark needs: self-intersection of the body line and per-hand touch.

Both work on the closed-form body line of a body that has one (the planar body's
``forward_kinematics``, :class:`mjgoals.body.LineDrawing`: 8 points, 7 segments: left distal,
left middle, left upper, torso, right upper, right middle, right distal), in body-plane link
units.
"""

from __future__ import annotations

import numpy as np

from mjgoals.body import Body, get_body, line_drawing
from mjgoals.body.touch import GaussianTouch

HANDS = ("left", "right")

# Non-adjacent segment pairs (i, j) of the 7-segment body line, i < j - 1.
_PAIRS = tuple((i, j) for i in range(7) for j in range(i + 2, 7))


def _orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))


def segments_intersect(p1, p2, q1, q2, *, tol: float = 1e-12) -> bool:
    """True if the closed segments p1-p2 and q1-q2 (each (2,)) share a point.

    Proper crossings, an endpoint lying on the other segment and collinear overlaps all count.
    """
    p1, p2, q1, q2 = (np.asarray(v, dtype=np.float64) for v in (p1, p2, q1, q2))
    d1, d2 = _orient(q1, q2, p1), _orient(q1, q2, p2)
    d3, d4 = _orient(p1, p2, q1), _orient(p1, p2, q2)
    if ((d1 > tol and d2 < -tol) or (d1 < -tol and d2 > tol)) and (
        (d3 > tol and d4 < -tol) or (d3 < -tol and d4 > tol)
    ):
        return True

    def on_segment(a, b, c, d):  # c collinear with a-b (|d| <= tol) and inside its box
        return (
            abs(d) <= tol
            and min(a[0], b[0]) - tol <= c[0] <= max(a[0], b[0]) + tol
            and min(a[1], b[1]) - tol <= c[1] <= max(a[1], b[1]) + tol
        )

    return (
        on_segment(q1, q2, p1, d1)
        or on_segment(q1, q2, p2, d2)
        or on_segment(p1, p2, q1, d3)
        or on_segment(p1, p2, q2, d4)
    )


def chain_self_intersects(chain: np.ndarray) -> bool:
    """True if any two non-adjacent segments of an (8, 2) body line intersect.

    Adjacent segments share their joint point and never count; the arms crossing each other,
    a hand passing through the torso or through its own arm all do.
    """
    c = np.asarray(chain, dtype=np.float64)
    if c.shape != (8, 2):
        raise ValueError(f"body line must be (8, 2), got {c.shape}")
    return any(segments_intersect(c[i], c[i + 1], c[j], c[j + 1]) for i, j in _PAIRS)


def posture_self_intersects(posture, *, body: Body | None = None) -> bool:
    """``chain_self_intersects`` of the (6,) posture's body line (angles in rad, clipped) on
    ``body`` (default: the planar body)."""
    return chain_self_intersects(line_drawing(body or get_body()).forward_kinematics(posture))


def hand_touch(
    sensor_xy: np.ndarray, hand_xy: np.ndarray, touch_model: GaussianTouch
) -> np.ndarray:
    """Each hand's own contribution to the touch, (2, n_sensors) [left, right].

    The gaussian touch (``GaussianTouch``) is a sum of one term per hand
    (``GaussianTouch.hand_terms``, the kernel the compiled loop's coverage uses too); the two
    rows add up to the ``touch`` observation. sensor_xy (n, 2), hand_xy (2, 2) [left, right],
    link units.
    """
    sens = np.ascontiguousarray(sensor_xy, dtype=np.float64)
    hands = np.ascontiguousarray(hand_xy, dtype=np.float64)
    d = sens.shape[-1] if sens.ndim == 2 else 2  # 2 in the plane, 3 in space
    if sens.shape != (touch_model.n_sensors, d) or hands.shape != (2, d):
        raise ValueError(
            f"hand_touch: sensor_xy must be ({touch_model.n_sensors}, {d}) and hand_xy "
            f"(2, {d}), got {sens.shape} and {hands.shape}"
        )
    if not (np.isfinite(sens).all() and np.isfinite(hands).all()):
        raise ValueError("hand_touch: non-finite sensor or hand positions")
    return touch_model.hand_terms(sens, hands)


def posture_hand_touch(
    posture, touch_model: GaussianTouch | None = None, *, body: Body | None = None
) -> np.ndarray:
    """``hand_touch`` of a (6,) posture [rad] from the closed-form kinematics of ``body``
    (default: the planar body), (2, n_sensors); ``touch_model`` default: the body's.

    The hand tips are the body line's end points; the sensors sit on it at their arc lengths.
    """
    b = body or get_body()
    line = line_drawing(b)
    tm = touch_model if touch_model is not None else b.touch_model()
    chain = line.forward_kinematics(posture)
    sens = line.line_points_at(chain, line.sensor_arclength)
    return hand_touch(sens, chain[[0, -1]], tm)
