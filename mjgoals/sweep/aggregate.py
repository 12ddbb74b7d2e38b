"""Aggregating a sweep: per grid point, converged fraction, time to convergence, final
competence and wall time, from the run directories alone."""

from __future__ import annotations

from typing import Any

import numpy as np

from mjgoals.run.rundir import read_summary, run_status
from mjgoals.sweep.plan import SPEC_FORMAT, PlannedRun, Point, Sweep


def quantiles(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"n": 0, "median": None, "q25": None, "q75": None}
    q25, med, q75 = np.percentile(np.asarray(values, float), [25, 50, 75])
    return {"n": len(values), "median": float(med), "q25": float(q25), "q75": float(q75)}


def paired_by_seed(runs_a: list[dict], runs_b: list[dict]) -> list[tuple]:
    """Runs of two grid points paired by seed index (grid points share seeds):
    ``(seed_index, seed, converged_timestep at a, at b)`` (None: did not converge / not done)
    for every seed index in both, in order."""
    a = {r["seed_index"]: r for r in runs_a}
    b = {r["seed_index"]: r for r in runs_b}
    return [
        (i, a[i].get("seed"), a[i].get("converged_timestep"), b[i].get("converged_timestep"))
        for i in sorted(set(a) & set(b))
    ]


def _run_record(sweep: Sweep, run: PlannedRun, result: dict | None) -> dict[str, Any]:
    rec: dict[str, Any] = {
        "name": run.name,
        "point": run.point,
        "seed_index": run.seed_index,
        "seed": run.seed,
    }
    run_dir = sweep.run_dir(run)
    status = run_status(run_dir)
    summary = read_summary(run_dir) if status == "finished" else None
    if summary is not None:
        comp = summary.get("competence") or []
        rec.update(
            status="finished",
            converged=bool(summary.get("converged")),
            converged_timestep=summary.get("converged_timestep"),
            converged_trial=summary.get("converged_trial"),
            final_mean_competence=float(np.mean(comp)) if len(comp) else None,
            timesteps=summary.get("timesteps"),
            trials=summary.get("trials"),
            wall_seconds=summary.get("wall_seconds"),
        )
    elif result is not None and result["status"] == "failed":
        rec.update(status="failed", error=result.get("error"))
    elif status in ("interrupted", "damaged"):
        rec["status"] = status
    else:
        rec["status"] = "pending"
    return rec


def aggregate(sweep: Sweep, results: dict[str, dict] | None = None) -> dict[str, Any]:
    """Per grid point: runs, converged fraction, time to convergence, final psi, wall time."""
    results = results or {}
    records = [_run_record(sweep, r, results.get(r.name)) for r in sweep.runs]
    points = [_point_entry(p, [r for r in records if r["point"] == p.index]) for p in sweep.points]
    return {
        "format": SPEC_FORMAT,
        "complete": all(r["status"] == "finished" for r in records),
        "points": points,
        "runs": records,
    }


def _point_entry(p: Point, recs: list[dict[str, Any]]) -> dict[str, Any]:
    """One grid point ``p`` of ``sweep.json`` from the records of its runs: how many finished,
    failed and converged, the time to convergence (quantiles, timesteps), the final mean
    competence (mean, std over finished runs) and the wall time (s)."""
    fin = [r for r in recs if r["status"] == "finished"]
    conv = [r for r in fin if r["converged"] and r["converged_timestep"] is not None]
    comps = [r["final_mean_competence"] for r in fin if r["final_mean_competence"] is not None]
    walls = [float(r["wall_seconds"]) for r in fin if r.get("wall_seconds") is not None]
    return {
        "index": p.index,
        "label": p.label,
        "title": p.title,
        "values": p.values,
        "runs": len(recs),
        "finished": len(fin),
        "failed": sum(r["status"] == "failed" for r in recs),
        "converged": len(conv),
        "converged_fraction": len(conv) / len(fin) if fin else None,
        "time_to_convergence": quantiles([float(r["converged_timestep"]) for r in conv]),
        "final_mean_competence": _mean_std(comps),
        "wall_seconds": _wall_seconds(walls),
    }


def _mean_std(values: list[float]) -> dict[str, float | None]:
    """Mean and (population) std of ``values``; None if there are none."""
    if not values:
        return {"mean": None, "std": None}
    return {"mean": float(np.mean(values)), "std": float(np.std(values))}


def _wall_seconds(walls: list[float]) -> dict[str, float | None]:
    """Total (0 if none) and mean (None if none) of the runs' wall times ``walls`` (s)."""
    if not walls:
        return {"total": 0.0, "mean": None}
    return {"total": float(np.sum(walls)), "mean": float(np.mean(walls))}


def _fmt_steps(v: float | None) -> str:
    return "-" if v is None else f"{v:,.0f}"


def format_table(agg: dict[str, Any]) -> str:
    header = (
        "grid point",
        "runs",
        "done",
        "failed",
        "conv",
        "t_conv median [q25, q75]",
        "final psi",
        "wall s",
    )
    rows = []
    for p in agg["points"]:
        t = p["time_to_convergence"]
        tc = (
            "-"
            if not t["n"]
            else (f"{_fmt_steps(t['median'])} [{_fmt_steps(t['q25'])}, {_fmt_steps(t['q75'])}]")
        )
        frac = p["converged_fraction"]
        psi = p["final_mean_competence"]["mean"]
        rows.append(
            (
                p["title"],
                str(p["runs"]),
                str(p["finished"]),
                str(p["failed"]),
                "-" if frac is None else f"{p['converged']}/{p['finished']} ({frac:.0%})",
                tc,
                "-" if psi is None else f"{psi:.3f}",
                f"{p['wall_seconds']['total']:.0f}",
            )
        )
    return aligned_text(header, rows)


def aligned_text(header, rows) -> str:
    """A text table for a terminal: ``header`` and each of ``rows`` (sequences of str of one
    length), the first column left-aligned, the others right-aligned, a rule under the
    header."""
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    lines = [
        "  ".join(
            c.ljust(w) if i == 0 else c.rjust(w)
            for i, (c, w) in enumerate(zip(r, widths, strict=True))
        )
        for r in [header, *rows]
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)
