"""Which benchmark a run evaluates: the ``[benchmark]`` settings (docs/benchmark.md).

``benchmark.version`` 2 (the default): the v2 set ``benchmark.set`` ("dev" | "test") scored
per hand from ``benchmark.starts`` ("all": rest and the set's held-out start postures;
"rest"), ``mjgoals.benchmark.evaluate_v2``; 1: the v1 targets from rest
(``mjgoals.benchmark.evaluate``), the planar body's only. ``has_benchmark`` says which bodies'
runs are evaluated. Both results give ``success_rate`` (v2: per hand, pooled over
the starts), ``steps``, ``success`` and ``by_hand()``, what a benchmark.csv row holds.
"""

from __future__ import annotations

from typing import Any

from mjgoals.benchmark.evaluate import BenchmarkResult, evaluate
from mjgoals.benchmark.evaluate_v2 import BenchmarkResultV2, evaluate_v2
from mjgoals.benchmark.targets import TargetSet, load_targets
from mjgoals.benchmark.targets_v2 import BODIES_V2, TargetSetV2, load_targets_v2


def has_benchmark(body: Any) -> bool:
    """Whether runs on the body of a ``[body]`` config section (``mjgoals.config.BodyConfig``)
    are evaluated on the benchmark: the planar body (v1 and v2) and the upper body without
    its neck (v2: its target sets are postures of the two arms' 10 joints; docs/benchmark.md,
    "Version 2 on the upper body")."""
    name = getattr(body, "name", "planar")
    if name == "planar":
        return True
    return name in BODIES_V2 and not getattr(body, "neck", False)


def targets_for(section: Any, *, body: str = "planar") -> TargetSet | TargetSetV2:
    """The target set of a ``[benchmark]`` config section (``mjgoals.config.BenchmarkConfig``)
    on the body named ``body``."""
    version = int(getattr(section, "version", 1))
    if version == 1:
        if body != "planar":
            raise ValueError(f"benchmark version 1 has no targets on the {body} body")
        return load_targets()
    if version == 2:
        return load_targets_v2(getattr(section, "set", "dev"), body=body)
    raise ValueError(f"unknown benchmark version {version}; expected 1 or 2")


def evaluate_for(
    recall, *, section: Any, env, targets: TargetSet | TargetSetV2
) -> BenchmarkResult | BenchmarkResultV2:
    """Evaluate ``recall(target_touch) -> (T, J)`` on ``targets`` with the section's
    ``max_steps``, ``rule`` and (v2) ``starts``."""
    if isinstance(targets, TargetSetV2):
        return evaluate_v2(
            recall,
            env=env,
            targets=targets,
            max_steps=section.max_steps,
            rule=section.rule,
            starts=getattr(section, "starts", "all"),
        )
    return evaluate(
        recall, env=env, targets=targets, max_steps=section.max_steps, rule=section.rule
    )
