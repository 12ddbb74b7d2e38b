"""Statistics of a factorial comparison (``mjgoals compare --factor``; docs/compare.md,
"Factorial"): exploration (the agent) x recall (its settings).

Each arm is the benchmark at T on every run of its agent under the arm's recall settings, so
the arms of one agent share its runs and every arm is paired by seed with every other
(docs/compare.md). Two families of comparisons, tested together per metric with the paired
tests of :mod:`mjgoals.compare.stats` (:func:`~mjgoals.compare.stats.paired_family`: the
test exact for the n, Holm's correction over the family, the paired bootstrap interval, the
verdict), never with a copy of them:

* **recall** (within one agent): every arm of the agent against the agent's own arm, the
  effect of the recall setting on that agent's runs;
* **exploration** (between two agents at matched recall): for every pair of agents, their arms
  whose recall is the same (:func:`recall_class`), the effect of what the agents learnt with
  the way they answer held equal.

**Matched recall.** Two arms are matched when their recall classes are equal: the same rule
with the same capacity, or the rule that answers with the remembered posture whose touch is
nearest the target on a memory of the same size. The paper's agents' ``nearest-match`` and the
memory agents' ``nearest-touch`` are that same rule on two memories (docs/agents.md, "Recall
rules"); the paper agent's memory holds at most its goal count (``goal_generator.grid_side``
squared, 25 by default), so ``nearest-match`` is matched with ``nearest-touch`` at
``recall.capacity`` equal to that count, and a memory agent's whole memory (capacity 0) only
with another memory agent's whole memory.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mjgoals.compare.stats import (
    ALPHA,
    MIN_SEEDS,
    TESTS,
    bootstrap_mean_ci,
    paired_family,
)
from mjgoals.config import RECALL_RULES

FIG_FACTORIAL = "factorial.png"
#: the factorial's metrics (each its own family of comparisons) -> the key of a run's row
FACTORIAL_METRICS = {
    "success": "success_rate",
    "success_left": "success_left",
    "success_right": "success_right",
}
#: the metrics in words
FACTORIAL_METRIC_NAMES = {
    "success": "success at T (all targets)",
    "success_left": "success at T (left-hand targets)",
    "success_right": "success at T (right-hand targets)",
}
RECALL = "recall"  # a comparison's kind: an arm against its agent's own arm
EXPLORATION = "exploration"  # a comparison's kind: two agents' arms at matched recall


def matched_text(goal_count: int) -> str:
    """The rule of matched recall (module docstring), in words, with the paper agent's goal
    count ``goal_count``."""
    return (
        "two agents' arms are matched when their recall is the same: the same rule at the same "
        "capacity, or the nearest-touch rule (the posture of the remembered touch nearest the "
        "target) on a memory of the same size; the paper's agents' nearest-match is that rule "
        f"on their at most {goal_count} goals (goal_generator.grid_side squared), so it is "
        f"matched with the memory agents' nearest-touch at recall.capacity = {goal_count}; a "
        "whole memory (capacity 0) only with another whole memory"
    )


def recall_class(agent: str, sets: list[str] | tuple[str, ...], *, goal_count: int) -> str:
    """The recall an arm of ``agent`` answers with, in words, equal for matched arms (module
    docstring): ``sets`` the arm's ``recall.KEY=VALUE`` settings (a key not set: the agent's
    own, its first rule and capacity 0), ``goal_count`` the paper agent's goals (the size of
    its ``nearest-match`` memory)."""
    settings = dict(s.split("=", 1) for s in sets)
    rule = settings.get("recall.rule", "default")
    if rule == "default":
        rule = RECALL_RULES[agent][0]
    capacity = int(settings.get("recall.capacity", "0"))
    if rule == "nearest-match":
        return f"nearest-touch, memory of {goal_count}"
    if rule == "nearest-touch":
        return (
            "nearest-touch, whole memory"
            if capacity == 0
            else f"nearest-touch, memory of {capacity}"
        )
    return rule if capacity == 0 else f"{rule}, capacity {capacity}"


def factorial_pairs(
    arms: dict[str, dict[str, Any]], agents: list[str]
) -> list[tuple[str, str, dict[str, Any]]]:
    """The factorial's comparisons (a, b, what) of ``arms`` ({name: {agent, recall_class}}, in
    plan order) and ``agents`` (in order): per agent, each of its arms against its own arm
    (kind :data:`RECALL`, ``recall`` "<the arm's class> vs <the own arm's>"); per pair of
    agents (agents[i], agents[j]), i < j, each arm of the first with the arm of the second of
    the same recall class (kind :data:`EXPLORATION`, ``recall`` that class)."""
    pairs: list[tuple[str, str, dict[str, Any]]] = []
    for agent in agents:
        if agent not in arms:
            continue
        for name, arm in arms.items():
            if arm["agent"] == agent and name != agent:
                recall = f"{arm['recall_class']} vs {arms[agent]['recall_class']}"
                what = {"kind": RECALL, "agent": agent, "recall": recall}
                pairs.append((name, agent, what))
    for i, x in enumerate(agents):
        for y in agents[i + 1 :]:
            of_y = {a["recall_class"]: n for n, a in arms.items() if a["agent"] == y}
            for name, arm in arms.items():
                if arm["agent"] == x and arm["recall_class"] in of_y:
                    what = {"kind": EXPLORATION, "agents": [x, y], "recall": arm["recall_class"]}
                    pairs.append((name, of_y[arm["recall_class"]], what))
    return pairs


def arm_values(arm: dict[str, Any], key: str) -> dict[str, float]:
    """An arm's per-seed value of the run rows' ``key`` ({seed (str): value}), for the runs
    that have one (a run not finished or not evaluated has none)."""
    return {
        str(r["seed"]): float(r[key])
        for r in arm["runs"]
        if r.get(key) is not None and "error" not in r
    }


def factorial_statistics(
    arms: dict[str, dict[str, Any]], agents: list[str], *, goal_count: int, alpha: float = ALPHA
) -> dict[str, Any]:
    """``factorial.json``'s ``statistics`` from its ``arms`` ({name: {agent, recall_class,
    runs: [{seed, success_rate, success_left, success_right} | {seed, error}]}}) and the
    comparison's ``agents`` (in order).

    Per arm and metric (:data:`FACTORIAL_METRICS`): n, the seed mean and its bootstrap 95 %
    interval, the per-seed values. Per metric, the family of :func:`factorial_pairs` tested by
    :func:`mjgoals.compare.stats.paired_family` (paired by seed, Holm over the family); a
    metric no arm has a value of is left out."""
    values = {
        metric: {name: arm_values(arm, key) for name, arm in arms.items()}
        for metric, key in FACTORIAL_METRICS.items()
    }
    values = {m: v for m, v in values.items() if any(v.values())}
    per_arm: dict[str, Any] = {}
    for name, arm in arms.items():
        entry: dict[str, Any] = {"agent": arm["agent"], "recall": arm["recall_class"]}
        for metric, by_arm in values.items():
            per_seed = by_arm[name]
            x = np.array(list(per_seed.values()), dtype=np.float64)
            ci = bootstrap_mean_ci(x) if x.size else None
            entry[metric] = {
                "n": int(x.size),
                "mean": float(x.mean()) if x.size else None,
                "ci95": list(ci) if ci else None,
                "per_seed": per_seed,
            }
        per_arm[name] = entry
    pairs = factorial_pairs(arms, agents)
    return {
        "alpha": alpha,
        "tests": TESTS,
        "family": (
            "per metric, every comparison below together (an arm against its agent's own, and "
            "two agents' arms at matched recall): Holm over them, apart from the agents' own "
            "statistics of compare.json"
        ),
        "matched": matched_text(goal_count),
        "goal_count": goal_count,
        "min_seeds": MIN_SEEDS,
        "metrics": {m: FACTORIAL_METRIC_NAMES[m] for m in values},
        "per_arm": per_arm,
        "comparisons": {
            metric: paired_family(by_arm, pairs, alpha=alpha) for metric, by_arm in values.items()
        },
    }


def _mean(values: list) -> float | None:
    v = [x for x in values if x is not None]
    return float(sum(v) / len(v)) if v else None


def factorial_record(
    arms: dict[str, dict[str, Any]],
    *,
    agents: list[str],
    factors: tuple[tuple[str, tuple[str, ...]], ...] | list,
    not_made: list[str],
    goal_count: int,
) -> dict[str, Any]:
    """``factorial.json``'s content from the evaluated ``arms`` ({name: {agent, sets,
    recall_class, runs}}, in plan order; runs in seed order): per arm the mean success at T
    and, for an arm that is not its agent's own, the paired differences from the agent's own
    arm seed by seed and their mean; the ``factors``, the arms ``not_made`` (one line each) and
    the paired tests (:func:`factorial_statistics`)."""
    for name, a in arms.items():
        own = arms.get(a["agent"])
        vals = [r.get("success_rate") for r in a["runs"]]
        a["mean"] = _mean(vals)
        if own is not None and name != a["agent"]:
            diff = [
                None if x is None or y.get("success_rate") is None else x - y["success_rate"]
                for x, y in zip(vals, own["runs"], strict=True)
            ]
            a["paired_difference"] = {"vs": a["agent"], "per_seed": diff, "mean": _mean(diff)}
    return {
        "factors": [{"key": k, "values": list(v)} for k, v in factors],
        "what": (
            "each arm: the benchmark on every run's final agent (timestep T) under the arm's "
            "recall settings; the arms of one agent share its runs (paired by seed)"
        ),
        "not_made": not_made,
        "arms": arms,
        "statistics": factorial_statistics(arms, agents, goal_count=goal_count),
    }
