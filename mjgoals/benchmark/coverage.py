"""Self-touch coverage, after BabyBench's self-touch measure: which sensors each hand has
touched at least once (docs/benchmark.md).

The ``touch`` observation sums both hands, so a hand's share is computed from the posture: the
gaussian touch (``mjgoals.body.touch.GaussianTouch``) is a sum of one term per hand, and
``geometry.hand_touch`` evaluates each term alone on the closed-form body line. Sensor ``s``
counts as touched by hand ``h`` at a step when that hand's own activation there is at least
``COVERAGE_THRESHOLD`` (0.5: half the peak of a single contact's bump, i.e. the 2-3 sensors
nearest the contact point, not the bump's tails). In physics mode the sites are rigid on the
links, so the posture gives the same positions as the simulation; with the contact touch model
(``touch.model = "contact"``) coverage still uses this geometric definition. The coverage of a
run directory: ``mjgoals.compare.rundata.coverage_from_run`` (this package reads no run
directories).
"""

from __future__ import annotations

import numpy as np

from mjgoals.benchmark.geometry import HANDS, posture_hand_touch
from mjgoals.body import Body, get_body
from mjgoals.body.touch import GaussianTouch

COVERAGE_THRESHOLD = 0.5
COVERAGE_FILE = "coverage.npz"
"""What a run directory would log for coverage over all of learning: ``counts`` (2, 30) int64,
the steps at which each hand [left, right] touched each sensor (``CoverageCounter.counts``)."""


class CoverageCounter:
    """Accumulates, over a stream of postures, how often each hand touched each sensor.

    ``counts`` (2, n) int64 [left, right] x sensor. ``update(posture)`` per body step (or
    ``update_hand_touch`` with a precomputed (2, n) per-hand touch). ``body``: the body of the
    postures (default: the planar body); ``touch_model``: its gaussian touch (default: the
    body's).
    """

    def __init__(
        self,
        *,
        touch_model: GaussianTouch | None = None,
        body: Body | None = None,
        threshold: float = COVERAGE_THRESHOLD,
    ):
        if not threshold > 0.0:
            raise ValueError(f"coverage threshold must be > 0, got {threshold}")
        self.body = body if body is not None else get_body()
        self.touch_model = touch_model if touch_model is not None else self.body.touch_model()
        self.threshold = float(threshold)
        self.counts = np.zeros((2, self.touch_model.n_sensors), dtype=np.int64)
        self.steps = 0

    def update_hand_touch(self, per_hand: np.ndarray) -> None:
        """Count one step from its (2, n) per-hand touch."""
        self.counts += per_hand >= self.threshold
        self.steps += 1

    def update(self, posture) -> None:
        """Count one step from its (J,) posture [rad]."""
        p = np.asarray(posture, dtype=np.float64)
        j = len(self.body.joint_names)
        if p.shape != (j,) or not np.isfinite(p).all():
            raise ValueError(f"posture must be {j} finite joint angles, got shape {p.shape}")
        self.update_hand_touch(posture_hand_touch(p, self.touch_model, body=self.body))

    def covered(self) -> dict[str, np.ndarray]:
        """{"left": (n,) bool, "right": (n,) bool}: touched at least once."""
        return {h: self.counts[i] > 0 for i, h in enumerate(HANDS)}


def coverage_from_stream(
    postures: np.ndarray,
    *,
    touches: np.ndarray | None = None,
    touch_model: GaussianTouch | None = None,
    body: Body | None = None,
    threshold: float = COVERAGE_THRESHOLD,
) -> dict[str, np.ndarray]:
    """Coverage of a stream of body steps of ``body`` (default: the planar body): postures
    (N, J) rad; touches (N, n), optional, the observed touch of the same steps (rows with no
    touch at all are skipped without computing). Returns {"left": (n,) bool, "right": (n,)
    bool}."""
    counter = CoverageCounter(touch_model=touch_model, body=body, threshold=threshold)
    j, n = len(counter.body.joint_names), counter.touch_model.n_sensors
    p = np.asarray(postures, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != j:
        raise ValueError(f"postures must be (N, {j}), got {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError("postures contain non-finite joint angles")
    keep = np.ones(p.shape[0], dtype=bool)
    if touches is not None:
        t = np.asarray(touches, dtype=np.float64)
        if t.shape != (p.shape[0], n):
            raise ValueError(f"touches must be ({p.shape[0]}, {n}), got {t.shape}")
        keep = t.any(axis=1)
    for row in p[keep]:
        counter.update(row)
    return counter.covered()
