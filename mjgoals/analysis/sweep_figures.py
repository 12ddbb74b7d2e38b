"""Across-seed figures of a sweep directory (``mjgoals figures SWEEP_DIR``).

Into ``SWEEP_DIR/figures/``, each PNG with its numbers next to it:

- ``competence_curves.png`` + ``.csv``: mean competence (mean psi over goals) against timestep,
  per grid point: the mean over seeds, the interquartile band and the min-max band;
- ``convergence_times.png`` + ``.json``: the distribution over seeds of the time to
  convergence per grid point (box + one dot per converged run; the count that did not converge);
- with exactly two grid points, ``paired_convergence.png`` + ``.csv``: seed by seed (grid points
  share seeds), the time to convergence at one point against the other.

Only finished runs are drawn. A run's curve comes from its ``trials.csv`` (psi of every goal
after every trial, starting from psi = 0), or from ``snapshots.npz`` if the trials are missing;
a run that stopped early (converged) keeps its last value up to the longest run.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from mjgoals.agent.predictor import COMPETENT  # noqa: E402
from mjgoals.analysis.figures import save_figure  # noqa: E402
from mjgoals.errors import UserError  # noqa: E402
from mjgoals.run.rundir import (  # noqa: E402
    TRIALS,
    RunDir,
    output_dir,
    read_summary,
    run_status,
    write_json,
    write_table,
)
from mjgoals.sweep import paired_by_seed, quantiles, read_spec, spec_run_dir  # noqa: E402

CURVE_POINTS = 400  # samples of the common timestep axis


def _run_curve(run_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """(timesteps, mean psi) of one finished run, starting at (0, 0); the goal count is the
    run's own (grid points may change ``goal_generator.grid_side``)."""
    rd = RunDir(run_dir)
    n_goals = rd.config().n_goals
    if rd.has(TRIALS):
        tr = rd.trials()
        psi = np.zeros(n_goals)
        ts, mean = [0], [0.0]
        for goal, value, end in zip(tr["goal"], tr["psi"], tr["end_timestep"], strict=True):
            if goal >= 0 and np.isfinite(value):
                psi[goal] = value
            ts.append(int(end))
            mean.append(float(psi.mean()))
        return np.asarray(ts, float), np.asarray(mean)
    snaps = rd.snapshots()
    ts = np.concatenate([[0], snaps["timestep"]]).astype(float)
    return ts, np.concatenate([[0.0], snaps["psi"].mean(axis=1)])


def _spec_entries(sweep_dir: Path) -> tuple[dict, list[dict], list[dict]]:
    """sweep_spec.json with its points and runs checked; malformed is a one-line UserError."""
    spec = read_spec(sweep_dir)
    try:
        points, runs = spec["points"], spec["runs"]
        for p in points:
            str(p["label"]), str(p["title"])
        for r in runs:
            spec_run_dir(sweep_dir, r["name"]), int(r["seed_index"]), r["seed"]
            if not 0 <= int(r["point"]) < len(points):
                raise IndexError(f"run {r['name']} has point {r['point']}")
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        what = f"no {exc}" if isinstance(exc, KeyError) else str(exc)
        raise UserError(f"{sweep_dir / 'sweep_spec.json'} is malformed ({what})") from None
    return spec, points, runs


def _load(sweep_dir: Path):
    spec, points, runs = _spec_entries(sweep_dir)
    per_point: list[list[dict]] = [[] for _ in points]
    for r in runs:
        d = spec_run_dir(sweep_dir, r["name"])
        if run_status(d) != "finished":
            continue
        summary = read_summary(d) or {}
        ts, mean = _run_curve(d)
        per_point[int(r["point"])].append(
            {
                "name": r["name"],
                "seed_index": r["seed_index"],
                "seed": r["seed"],
                "converged": bool(summary.get("converged")),
                "converged_timestep": summary.get("converged_timestep")
                if summary.get("converged")
                else None,
                "timesteps": summary.get("timesteps"),
                "t": ts,
                "psi": mean,
            }
        )
    if not any(per_point):
        raise UserError(f"{sweep_dir}: no finished runs to draw")
    return spec, points, per_point


def _colours(n: int):
    cmap = matplotlib.colormaps["tab10"]
    return [cmap(i % 10) for i in range(n)]


def _save(fig: Figure, path: Path) -> None:
    save_figure(fig, path, bbox_inches="tight")


def _curves(out: Path, points, per_point) -> list[Path]:
    t_max = max(float(r["t"][-1]) for runs in per_point for r in runs)
    grid = np.linspace(0.0, t_max, CURVE_POINTS)
    fig = Figure(figsize=(7.5, 4.5))
    ax = fig.add_subplot()
    header = ["timestep"]
    columns = [grid]
    for p, runs, colour in zip(points, per_point, _colours(len(points)), strict=True):
        if not runs:
            continue
        ys = np.array([np.interp(grid, r["t"], r["psi"]) for r in runs])
        mean = ys.mean(axis=0)
        q25, q75 = np.percentile(ys, [25, 75], axis=0)
        lo, hi = ys.min(axis=0), ys.max(axis=0)
        ax.fill_between(grid, lo, hi, color=colour, alpha=0.12, linewidth=0)
        ax.fill_between(grid, q25, q75, color=colour, alpha=0.3, linewidth=0)
        ax.plot(grid, mean, color=colour, lw=2, label=f"{p['title']} (n={len(runs)})")
        header += [f"{p['label']}:{k}" for k in ("mean", "q25", "q75", "min", "max")]
        columns += [mean, q25, q75, lo, hi]
    ax.axhline(COMPETENT, color="0.4", ls="--", lw=0.8)
    ax.set_xlim(0, t_max)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("timestep")
    ax.set_ylabel("mean competence ψ over goals")
    ax.set_title("Competence over seeds: mean, interquartile and min-max bands")
    ax.legend(loc="lower right", fontsize=8)
    png = out / "competence_curves.png"
    _save(fig, png)
    csv_path = out / "competence_curves.csv"
    write_table(csv_path, header, np.column_stack(columns))
    return [png, csv_path]


def _convergence(out: Path, points, per_point) -> list[Path]:
    fig = Figure(figsize=(max(4.0, 1.6 * len(points) + 2), 4.5))
    ax = fig.add_subplot()
    rng = np.random.default_rng(0)  # jitter only
    data = []
    labels = []
    for i, (p, runs, colour) in enumerate(
        zip(points, per_point, _colours(len(points)), strict=True)
    ):
        times = [
            float(r["converged_timestep"]) for r in runs if r["converged_timestep"] is not None
        ]
        if times:
            ax.boxplot(
                [times], positions=[i], widths=0.5, showfliers=False, medianprops={"color": "k"}
            )
            ax.scatter(
                i + rng.uniform(-0.15, 0.15, len(times)), times, s=14, color=colour, zorder=3
            )
        labels.append(f"{p['title']}\n{len(times)}/{len(runs)} converged")
        data.append(
            {
                "label": p["label"],
                "title": p["title"],
                "finished": len(runs),
                "converged": len(times),
                "time_to_convergence": quantiles(times),
                "runs": [
                    {
                        k: r[k]
                        for k in (
                            "name",
                            "seed_index",
                            "seed",
                            "converged",
                            "converged_timestep",
                            "timesteps",
                        )
                    }
                    for r in runs
                ],
            }
        )
    ax.set_xticks(range(len(points)), labels, fontsize=8)
    ax.set_xlim(-0.6, len(points) - 0.4)
    ax.set_ylim(bottom=0)
    ax.set_ylabel("time to convergence (timesteps)")
    ax.set_title("Time to convergence over seeds (converged runs)")
    if not any(d["converged"] for d in data):
        ax.text(
            0.5,
            0.5,
            "no run converged",
            transform=ax.transAxes,
            ha="center",
            va="center",
            color="0.4",
        )
        ax.set_yticks([])
    png = out / "convergence_times.png"
    _save(fig, png)
    js = out / "convergence_times.json"
    write_json(js, {"points": data})
    return [png, js]


def _paired(out: Path, points, per_point) -> list[Path]:
    """Two grid points: seed index by seed index, time to convergence at A vs at B."""
    rows = paired_by_seed(*per_point)
    if not rows:
        return []
    t_max = max(float(r["timesteps"] or 0) for runs in per_point for r in runs) or 1.0
    fig = Figure(figsize=(5, 5))
    ax = fig.add_subplot()
    both = [(ta, tb) for _, _, ta, tb in rows if ta is not None and tb is not None]
    if both:
        ax.scatter(*zip(*both, strict=True), s=20, color="C0", label="both converged")
    only = [
        (ta if ta is not None else t_max, tb if tb is not None else t_max)
        for _, _, ta, tb in rows
        if (ta is None) != (tb is None)
    ]
    if only:
        ax.scatter(
            *zip(*only, strict=True),
            s=30,
            marker="x",
            color="C3",
            label="one did not converge (drawn at the run length)",
        )
    ax.plot([0, t_max], [0, t_max], color="0.5", lw=0.8, ls="--", label="equal")
    ax.set_xlim(0, t_max * 1.03)
    ax.set_ylim(0, t_max * 1.03)
    ax.set_xlabel(f"time to convergence: {points[0]['title']}")
    ax.set_ylabel(f"time to convergence: {points[1]['title']}")
    ax.set_title("Paired by seed")
    ax.legend(fontsize=7, loc="upper left")
    if not (both or only):
        ax.text(0.5, 0.5, "no run converged", transform=ax.transAxes, ha="center", color="0.4")
    png = out / "paired_convergence.png"
    _save(fig, png)
    csv_path = out / "paired_convergence.csv"
    write_table(csv_path, ["seed_index", "seed", points[0]["label"], points[1]["label"]], rows)
    return [png, csv_path]


def draw_sweep_figures(sweep_dir: Path) -> list[Path]:
    """Draw the across-seed figures of ``sweep_dir`` into ``sweep_dir/figures/``."""
    sweep_dir = Path(sweep_dir)
    _, points, per_point = _load(sweep_dir)
    out = output_dir(sweep_dir, "figures")  # a real directory, never a link (docs/rundir.md)
    paths = _curves(out, points, per_point)
    paths += _convergence(out, points, per_point)
    if len(points) == 2:
        paths += _paired(out, points, per_point)
    index = out / "sweep_figures.json"
    write_json(index, {"figures": [p.name for p in paths]})
    return [*paths, index]
