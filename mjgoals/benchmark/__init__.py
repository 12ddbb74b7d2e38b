"""An agent-independent self-touch benchmark for the body (docs/benchmark.md).

Version 2 (the default of runs and ``mjgoals compare``): targets in outcome space, one per
(hand, location) cell and per two-hand cell, scored per hand from rest and held-out starts;
a development and a test set (``load_targets_v2("dev" | "test")``, ``evaluate_v2``,
``random_memory_curve``; ``mjgoals.benchmark.choose`` picks the benchmark of a config).

Version 1:

* ``load_targets()``: the shipped, seeded set of ~100 target touch patterns (package data).
* ``evaluate(recall, env=..., targets=..., max_steps=K)``: from the rest posture, can
  ``recall(target_touch) -> (T, 6) joint-angle commands`` produce a touch that matches each
  target (``matches``: cosine similarity >= 0.9) within K steps?
* Coverage: which sensors each hand touched at least once (``CoverageCounter``,
  ``coverage_from_stream``; a run directory's: ``mjgoals.compare.rundata.coverage_from_run``).
"""

from mjgoals.benchmark.coverage import (
    COVERAGE_THRESHOLD,
    CoverageCounter,
    coverage_from_stream,
)
from mjgoals.benchmark.criterion import COSINE_THRESHOLD, CRITERION, cosine_similarity, matches
from mjgoals.benchmark.evaluate import (
    DEFAULT_MAX_STEPS,
    RULES,
    BenchmarkResult,
    evaluate,
    random_posture_match_rate,
)
from mjgoals.benchmark.evaluate_v2 import (
    BenchmarkResultV2,
    evaluate_v2,
    nearest_recall,
    random_memory,
    random_memory_curve,
)
from mjgoals.benchmark.geometry import (
    chain_self_intersects,
    chains_self_intersect,
    hand_touch,
    posture_hand_touch,
)
from mjgoals.benchmark.targets import (
    REGIONS,
    VERSION,
    TargetSet,
    generate_targets,
    load_targets,
    read_targets,
    save_targets,
)
from mjgoals.benchmark.targets_v2 import (
    SETS,
    TargetSetV2,
    generate_targets_v2,
    load_targets_v2,
    read_targets_v2,
    save_targets_v2,
)

__all__ = [
    "SETS",
    "BenchmarkResultV2",
    "TargetSetV2",
    "chains_self_intersect",
    "evaluate_v2",
    "generate_targets_v2",
    "load_targets_v2",
    "nearest_recall",
    "random_memory",
    "random_memory_curve",
    "read_targets_v2",
    "save_targets_v2",
    "COSINE_THRESHOLD",
    "COVERAGE_THRESHOLD",
    "CRITERION",
    "DEFAULT_MAX_STEPS",
    "REGIONS",
    "RULES",
    "VERSION",
    "BenchmarkResult",
    "CoverageCounter",
    "TargetSet",
    "chain_self_intersects",
    "cosine_similarity",
    "coverage_from_stream",
    "evaluate",
    "generate_targets",
    "hand_touch",
    "load_targets",
    "matches",
    "posture_hand_touch",
    "random_posture_match_rate",
    "read_targets",
    "save_targets",
]
