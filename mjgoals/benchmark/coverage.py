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
from mjgoals.body.model import N_SENSORS
from mjgoals.body.touch import GaussianTouch

COVERAGE_THRESHOLD = 0.5
COVERAGE_FILE = "coverage.npz"
"""What a run directory would log for coverage over all of learning: ``counts`` (2, 30) int64,
the steps at which each hand [left, right] touched each sensor (``CoverageCounter.counts``)."""


class CoverageCounter:
    """Accumulates, over a stream of postures, how often each hand touched each sensor.

    ``counts`` (2, 30) int64 [left, right] x sensor. ``update(posture)`` per body step (or
    ``update_hand_touch`` with a precomputed (2, 30) per-hand touch).
    """

    def __init__(
        self,
        *,
        touch_model: GaussianTouch | None = None,
        sensor_layout: str = "uniform",
        threshold: float = COVERAGE_THRESHOLD,
    ):
        if not threshold > 0.0:
            raise ValueError(f"coverage threshold must be > 0, got {threshold}")
        self.touch_model = touch_model if touch_model is not None else GaussianTouch()
        self.sensor_layout = sensor_layout
        self.threshold = float(threshold)
        self.counts = np.zeros((2, self.touch_model.n_sensors), dtype=np.int64)
        self.steps = 0

    def update_hand_touch(self, per_hand: np.ndarray) -> None:
        """Count one step from its (2, n) per-hand touch."""
        self.counts += per_hand >= self.threshold
        self.steps += 1

    def update(self, posture) -> None:
        """Count one step from its (6,) posture [rad]."""
        p = np.asarray(posture, dtype=np.float64)
        if p.shape != (6,) or not np.isfinite(p).all():
            raise ValueError(f"posture must be 6 finite joint angles, got shape {p.shape}")
        self.update_hand_touch(
            posture_hand_touch(p, self.touch_model, sensor_layout=self.sensor_layout)
        )

    def covered(self) -> dict[str, np.ndarray]:
        """{"left": (n,) bool, "right": (n,) bool}: touched at least once."""
        return {h: self.counts[i] > 0 for i, h in enumerate(HANDS)}


def coverage_from_stream(
    postures: np.ndarray,
    *,
    touches: np.ndarray | None = None,
    touch_model: GaussianTouch | None = None,
    sensor_layout: str = "uniform",
    threshold: float = COVERAGE_THRESHOLD,
) -> dict[str, np.ndarray]:
    """Coverage of a stream of body steps: postures (N, 6) rad; touches (N, 30), optional, the
    observed touch of the same steps (rows with no touch at all are skipped without
    computing). Returns {"left": (30,) bool, "right": (30,) bool}."""
    p = np.asarray(postures, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 6:
        raise ValueError(f"postures must be (N, 6), got {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError("postures contain non-finite joint angles")
    keep = np.ones(p.shape[0], dtype=bool)
    if touches is not None:
        t = np.asarray(touches, dtype=np.float64)
        if t.shape != (p.shape[0], N_SENSORS):
            raise ValueError(f"touches must be ({p.shape[0]}, {N_SENSORS}), got {t.shape}")
        keep = t.any(axis=1)
    counter = CoverageCounter(
        touch_model=touch_model, sensor_layout=sensor_layout, threshold=threshold
    )
    for row in p[keep]:
        counter.update(row)
    return counter.covered()
