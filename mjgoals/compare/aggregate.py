"""Aggregating a comparison from its run directories alone (docs/compare.md).

Per agent: the benchmark success at the nominal evaluation points, the runs' own
(:func:`mjgoals.run.schedule.evaluation_points`: with ``benchmark.schedule`` "log" 1,000, 2,000,
5,000, 10,000, ... then T; "linear" ``k * T // E``), as mean, sd, min, max and every seed's
values, the timesteps to 50 % and 90 % success, and each hand's coverage at the end of learning
(sensors covered per seed, and per sensor the fraction of seeds whose hand covered it).

Alignment: ``benchmark.csv`` holds one row per evaluation at the agent's own timestep. The
generic runner evaluates exactly at each point; the paper's runner evaluates at the first
trial end at or after it, so its timesteps differ slightly from seed to seed. Each
nominal point ``t_k`` takes, in order, the first row at or after it not already taken by
``t_(k-1)``; the timesteps actually used are kept (``evaluated_at``). A run without a row at
or after some ``t_k`` is reported as failed, never padded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mjgoals.compare.rundata import RunData, read_run
from mjgoals.compare.stats import BUDGETS, auc_log_timesteps, budget_points
from mjgoals.config import Config
from mjgoals.errors import UserError
from mjgoals.run.rundir import recorded_differences, run_status
from mjgoals.run.schedule import LOG_FIRST_TIMESTEPS, evaluation_points

COMPARE_FORMAT = "mjgoals-compare/1"
COMPARE_JSON = "compare.json"
COMPARE_CSV = "compare.csv"
COMPARE_MD = "compare.md"
FIG_SUCCESS = "success_vs_timesteps.png"
FIG_COVERAGE = "coverage.png"
THRESHOLDS = (0.5, 0.9)  # success levels of the "timesteps to" columns
HANDS = ("left", "right")
ALIGNMENT = (
    "nominal points t_k, the runs' own: schedule log, 1-2-5 per decade from 1,000 timesteps "
    "(1,000, 2,000, 5,000, 10,000, ...) then T; schedule linear, k*T//E (k = 1..E; E = 0: "
    "only T); each takes the first evaluation at or after it not taken by t_(k-1) (the "
    "paper's agent evaluates at the first trial end at or after t_k); 'evaluated_at' has the "
    "timesteps used"
)

TABLE_COLUMNS = (
    "agent",
    "seeds",
    "final_success_mean",
    "final_success_sd",
    "timesteps_to_50",
    "timesteps_to_90",
    "auc_log_timesteps_mean",
    *(f"success_at_{b}_mean" for b in BUDGETS),
    "coverage_left_mean",
    "coverage_right_mean",
)


@dataclass(frozen=True)
class RunRef:
    """A run the comparison planned: its directory and what it must be."""

    name: str
    path: Path
    agent: str
    seed_index: int
    seed: int


def nominal_points(timesteps: int, evaluations: int, *, schedule: str = "log") -> list[int]:
    """The evaluation points of a run of ``timesteps``, the runner's own
    (:func:`mjgoals.run.schedule.evaluation_points`): ``schedule`` "log" (the default of
    ``benchmark.schedule``): 1,000, 2,000, 5,000, ... below ``timesteps``, then
    ``timesteps`` (``evaluations`` does not apply); "linear": ``[k * timesteps //
    evaluations for k = 1..evaluations]``, or ``[timesteps]`` if 0 (a UserError if
    ``timesteps`` < ``evaluations``: two evaluations would share a timestep)."""
    if timesteps < 1:
        raise UserError(f"timesteps must be >= 1, got {timesteps}")
    if evaluations < 0:
        raise UserError(f"evaluations must be >= 0, got {evaluations}")
    if schedule == "linear" and timesteps < evaluations:
        raise UserError(
            f"--timesteps {timesteps} is fewer than --evaluations {evaluations}: "
            "two evaluations would share a timestep"
        )
    try:
        return evaluation_points(
            timesteps, schedule=schedule, evaluations=evaluations, first=LOG_FIRST_TIMESTEPS
        )
    except ValueError as exc:
        raise UserError(f"benchmark.schedule: {exc}") from None


def align(evaluated: np.ndarray, points: list[int]) -> np.ndarray:
    """Row index of ``evaluated`` (R,) increasing timesteps used for each nominal point:
    (len(points),) int64. A UserError if some point has no row at or after it."""
    ts = np.asarray(evaluated, dtype=np.int64)
    out = np.empty(len(points), dtype=np.int64)
    start = 0
    for k, t in enumerate(points):
        j = start + int(np.searchsorted(ts[start:], t, side="left"))
        if j >= len(ts):
            raise UserError(f"no benchmark evaluation at or after timestep {t}")
        out[k] = j
        start = j + 1
    return out


def _stats(rows: np.ndarray) -> dict[str, Any]:
    """Mean / sd (ddof 1; None with one seed) / min / max over seeds of (n_seeds, P)."""
    n = rows.shape[0]
    if n == 0:
        return {"mean": None, "sd": None, "min": None, "max": None}
    return {
        "mean": rows.mean(axis=0).tolist(),
        "sd": rows.std(axis=0, ddof=1).tolist() if n > 1 else None,
        "min": rows.min(axis=0).tolist(),
        "max": rows.max(axis=0).tolist(),
    }


def first_reaching(points: list[int], mean: list[float] | None, level: float) -> int | None:
    """The first nominal point at which the seed-mean success reaches ``level``; None: never."""
    if mean is None:
        return None
    for t, m in zip(points, mean, strict=True):
        if m >= level:
            return t
    return None


def _check(
    run: RunData,
    ref: RunRef,
    timesteps: int,
    evaluations: int,
    planned: Config | None,
    *,
    schedule: str,
) -> None:
    """A one-line UserError if ``run`` is not the run ``ref`` planned: its agent, seed, length,
    evaluation schedule and evaluations, then (``planned``: the planned config) every
    recorded setting."""
    cfg = run.cfg
    if run.agent != ref.agent:
        raise UserError(f"config.toml has agent.name {run.agent!r}, expected {ref.agent!r}")
    if run.seed != ref.seed:
        raise UserError(f"config.toml has run.seed {run.seed}, expected {ref.seed}")
    if cfg.run.timesteps != timesteps or cfg.run.trials != 0 or run.timesteps != timesteps:
        raise UserError(
            f"the run learnt for {run.timesteps} timesteps (run.timesteps "
            f"{cfg.run.timesteps}, run.trials {cfg.run.trials}), expected {timesteps}"
        )
    if cfg.benchmark.schedule != schedule:
        raise UserError(
            f"config.toml has benchmark.schedule {cfg.benchmark.schedule!r}, expected {schedule!r}"
        )
    if cfg.benchmark.evaluations != evaluations:
        raise UserError(
            f"config.toml has benchmark.evaluations {cfg.benchmark.evaluations}, "
            f"expected {evaluations}"
        )
    differences = recorded_differences(run.path, planned) if planned is not None else []
    if differences:
        more = f"; and {len(differences) - 4} more" if len(differences) > 4 else ""
        raise UserError(f"not the planned run: {'; '.join(differences[:4])}{more}")


def aggregate_runs(
    refs: list[RunRef],
    *,
    agents: list[str],
    timesteps: int,
    evaluations: int,
    errors: dict[str, str] | None = None,
    planned: dict[str, Config] | None = None,
    schedule: str = "log",
) -> dict[str, dict[str, Any]]:
    """Per agent (in ``agents`` order) the comparison's numbers, from the run directories of
    ``refs`` (read through :func:`mjgoals.compare.rundata.read_run`). ``errors``: a known
    error per run name (e.g. from the sweep) reported for runs that are not usable.
    ``planned``: the planned config per run name; a run that records another is not used.
    ``schedule``: the comparison's ``benchmark.schedule`` (:func:`nominal_points`)."""
    planned = planned or {}
    errors = errors or {}
    points = nominal_points(timesteps, evaluations, schedule=schedule)
    out: dict[str, dict[str, Any]] = {}
    for agent in agents:
        used: list[tuple[RunRef, RunData, np.ndarray]] = []
        failed: list[dict[str, Any]] = []
        for ref in sorted((r for r in refs if r.agent == agent), key=lambda r: r.seed_index):
            try:
                run = read_run(ref.path)
                _check(run, ref, timesteps, evaluations, planned.get(ref.name), schedule=schedule)
                if len(run.benchmark["timestep"]):
                    idx = align(run.benchmark["timestep"], points)
                else:  # a body without the benchmark's target sets: coverage and timing only
                    idx = np.zeros(0, dtype=np.int64)
            except UserError as exc:
                try:
                    status = run_status(ref.path)
                except UserError:  # e.g. a file of the run that is not a regular file
                    status = "unreadable"
                error = errors.get(ref.name) if status != "finished" else None
                failed.append(
                    {
                        "name": ref.name,
                        "seed_index": ref.seed_index,
                        "seed": ref.seed,
                        "status": status,
                        "error": error or " ".join(str(exc).split()),
                    }
                )
                continue
            used.append((ref, run, idx))
        benchmarked = all(len(run.benchmark["timestep"]) for _, run, _ in used)
        out[agent] = _agent_numbers(used, failed, points if benchmarked else [])
    return out


def _agent_numbers(used, failed, points: list[int]) -> dict[str, Any]:
    """One agent's numbers of ``compare.json`` (docs/compare.md) from its usable runs ``used``
    ((RunRef, RunData, indices of ``points`` in its benchmark.csv) per seed) and the entries of
    the ``failed`` ones; ``points``: the nominal evaluation timesteps."""
    seeds = [str(ref.seed) for ref, _, _ in used]
    success = np.array(
        [run.benchmark["success_rate"][idx] for _, run, idx in used], dtype=np.float64
    ).reshape(len(used), len(points))
    stats = _stats(success)
    coverage = _coverage(used, seeds)
    return {
        "timesteps": list(points),
        "seeds": [int(s) for s in seeds],
        "runs": [ref.name for ref, _, _ in used],
        "failed": failed,
        "benchmark_success": {
            **stats,
            # none on a body without the benchmark (no points): nothing to test per seed
            "per_seed": {s: success[i].tolist() for i, s in enumerate(seeds)} if points else {},
            "evaluated_at": {
                s: run.benchmark["timestep"][idx].tolist()
                for s, (_, run, idx) in zip(seeds, used, strict=True)
            },
        },
        "final_success_by_hand": _final_success_by_hand(used, seeds),
        "coverage": coverage,
        "timing": _timing(used, seeds),
        "summary": _summary(len(used), stats, coverage, points),
    }


def _mean_if_all(values: list[float | None]) -> float | None:
    """The mean of ``values`` if every one is known (not None, not NaN) and there is one."""
    known = [v for v in values if v is not None and not math.isnan(v)]
    return float(np.mean(known)) if known and len(known) == len(values) else None


def _final_success_by_hand(used, seeds: list[str]) -> dict[str, Any]:
    """Per hand: each seed's success at the last evaluation on the targets of that hand, and
    their mean (None if some seed has none)."""
    by_hand: dict[str, Any] = {}
    for hand in HANDS:
        finals = [
            float(run.benchmark[f"success_{hand}"][idx[-1]]) if len(idx) else None
            for _, run, idx in used
        ]
        by_hand[hand] = {
            "mean": _mean_if_all(finals),
            "per_seed": dict(zip(seeds, finals, strict=True)),
        }
    return by_hand


def _coverage(used, seeds: list[str]) -> dict[str, Any]:
    """Per hand: how many sensors each seed's hand touched during learning (mean, sd, per
    seed), and per sensor the fraction of seeds that touched it (n_sensors,)."""
    coverage: dict[str, Any] = {}
    for h, hand in enumerate(HANDS):
        covered = np.array([run.covered()[h] for _, run, _ in used], dtype=bool)
        counts = covered.sum(axis=1) if used else np.zeros(0, np.int64)
        coverage[hand] = {
            "mean": float(counts.mean()) if used else None,
            "sd": float(counts.std(ddof=1)) if len(used) > 1 else None,
            "per_seed": dict(zip(seeds, (int(c) for c in counts), strict=True)),
            "fraction": covered.mean(axis=0).tolist() if used else None,
            "n_sensors": int(covered.shape[1]) if used else None,
        }
    return coverage


def _timing(used, seeds: list[str]) -> dict[str, Any]:
    """Each seed's wall time, benchmark time (s) and speed (timesteps/s) as its summary.json
    gives them, and their means (None if some seed has none)."""
    timing: dict[str, Any] = {}
    for key in ("wall_seconds", "benchmark_seconds", "timesteps_per_second"):
        values = [_number(run.summary.get(key)) for _, run, _ in used]
        timing[key] = {
            "mean": _mean_if_all(values),
            "per_seed": dict(zip(seeds, values, strict=True)),
        }
    return timing


def _summary(
    n_seeds: int, stats: dict[str, Any], coverage: dict[str, Any], points: list[int]
) -> dict[str, Any]:
    """The headline numbers of the comparison table: the final seed-mean success and its sd,
    the first point reaching each level of ``THRESHOLDS``, the mean coverage per hand."""
    mean = stats["mean"]
    return {
        "seeds": n_seeds,
        "final_success_mean": mean[-1] if mean else None,
        "final_success_sd": stats["sd"][-1] if stats["sd"] else None,
        **{
            f"timesteps_to_{round(level * 100)}": first_reaching(points, mean, level)
            for level in THRESHOLDS
        },
        "coverage_left_mean": coverage["left"]["mean"],
        "coverage_right_mean": coverage["right"]["mean"],
    }


def _number(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return None
    return float(v)


def log_axis_numbers(a: dict[str, Any]) -> dict[str, float | None]:
    """One agent's (``per_agent`` entry's) seed-mean AUC on the log-timestep axis
    (:func:`mjgoals.compare.stats.auc_log_timesteps`) and seed-mean success at each budget of
    :data:`mjgoals.compare.stats.BUDGETS` below the end (at the last point at or below it,
    :func:`mjgoals.compare.stats.budget_points`: the budget itself with the log schedule):
    ``{"auc_log_timesteps_mean": ..., "success_at_<budget>_mean": ...}``, None where there is
    none."""
    per_seed = a["benchmark_success"]["per_seed"]
    points = a["timesteps"]
    aucs = [auc_log_timesteps(points, curve) for curve in per_seed.values()]
    out: dict[str, float | None] = {"auc_log_timesteps_mean": _mean_if_all(aucs) if aucs else None}
    at = {bp["budget"]: bp["timestep"] for bp in budget_points(points, BUDGETS)}
    for b in BUDGETS:
        t = at.get(b)
        values = [curve[points.index(t)] for curve in per_seed.values()] if t else []
        out[f"success_at_{b}_mean"] = float(np.mean(values)) if values else None
    return out


def table_rows(per_agent: dict[str, dict[str, Any]], *, planned: dict[str, int]) -> list[list]:
    """The comparison table, one row per agent (TABLE_COLUMNS): numbers, ``"never"`` for a
    success level the seed-mean never reached, None where there is no finished run or no
    benchmark success (a body without the benchmark), or no such point (the log axis' AUC
    needs two points from 1,000 timesteps on, a budget column an evaluation point at that
    budget before the end)."""
    rows = []
    for agent, a in per_agent.items():
        s = a["summary"]
        # "never": measured, not reached; None: not measured (no run, or no benchmark)
        measured = s["seeds"] > 0 and s["final_success_mean"] is not None
        log_axis = log_axis_numbers(a)
        rows.append(
            [
                agent,
                f"{s['seeds']}/{planned.get(agent, s['seeds'])}",
                s["final_success_mean"],
                s["final_success_sd"],
                *(
                    (s[f"timesteps_to_{round(lv * 100)}"] or "never") if measured else None
                    for lv in THRESHOLDS
                ),
                *(log_axis[c] for c in TABLE_COLUMNS if c in log_axis),
                s["coverage_left_mean"],
                s["coverage_right_mean"],
            ]
        )
    return rows
