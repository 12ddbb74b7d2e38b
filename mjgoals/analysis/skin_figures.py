"""Figures that fit a skin: ``mjgoals figures DIR`` on a body that is not a sensor line.

A body with a skin in three dimensions (the upper body: 376 taxels on 12 body parts) has no
sensor line to plot touch along, so :func:`mjgoals.analysis.figures.draw_figures` draws these
instead of the paper's sensor-line figures (Figs 3A/3B/10-12, 4A, 4B), next to the figures that
do not depend on the body (Figs 5-9). Each is a PNG in ``DIR/figures/`` with the numbers it
plots next to it (CSV, same stem); docs/report.md, "Figures of a body with a skin":

- ``skin_body_map.png``: the body map itself, each taxel coloured by its body part: the key to
  the other drawings (the body's ``sensor_map``; a front projection of the rest posture for a
  body without one).
- ``skin_parts.png``: touch per body part, (A) over time (the share of the match events in
  each tenth of the run that touched the part: its highest taxel at least ``TOUCHED``, and the
  random-behaviour reference), (B) per goal (the highest taxel of the part in the goal's target
  touch, the mean touch over its last ``TARGET_MATCHES`` matches).
- ``skin_goal_maps.png``: each goal's target touch drawn on the body map, one small map per
  goal laid out as the goal map (goal 0 bottom-left, as Fig 4).
- ``skin_coverage.png``: self-touch coverage per hand and body part (``coverage.npz``: per hand
  the body steps at which it touched each taxel, over the whole learning run): the fraction of
  each part's taxels the hand touched, and the parts each hand touched at all (BabyBench's
  measure: the fraction of body parts each hand touches).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.colors import LinearSegmentedColormap
from matplotlib.figure import Figure

from mjgoals.analysis import data as D
from mjgoals.analysis import figures as F
from mjgoals.analysis.figures import Drawn, save_figure
from mjgoals.errors import UserError
from mjgoals.run.rundir import (
    COVERAGE,
    FIGURES,
    RANDOM_TOUCH,
    RunDir,
    output_dir,
    write_json,
    write_table,
)

__all__ = [
    "TARGET_MATCHES",
    "TOUCHED",
    "body_map_points",
    "coverage_by_part",
    "draw_skin_figures",
    "fig_skin_body_map",
    "fig_skin_coverage",
    "fig_skin_goal_maps",
    "fig_skin_parts",
    "goal_targets",
    "part_maxima",
    "parts_over_time",
    "skin_random_reference",
]

TOUCHED = 0.1
"""A part counts as touched at an event when its highest taxel's activation is at least this."""
TARGET_MATCHES = 20
"""A goal's target touch: the mean touch over its last this many match events (as the videos)."""
TIME_WINDOWS = 10
ACTIVATION_CMAP = LinearSegmentedColormap.from_list(
    "mjgoals_activation",
    [(0.0, (0.78, 0.8, 0.84)), (0.5, (1.0, 0.62, 0.1)), (1.0, (0.9, 0.05, 0.05))],
)
"""The videos' activation ramp (grey, orange at 0.5, red at 1: ``videos.activation_rgb``)."""


# ----------------------------------------------------------------------------- numbers
def part_maxima(touch: np.ndarray, parts: np.ndarray, n_parts: int) -> np.ndarray:
    """(..., n_parts) the highest activation on each body part of ``touch`` (..., n) (NaN
    rows stay NaN); ``parts`` (n,) each taxel's part index."""
    t = np.asarray(touch, dtype=np.float64)
    out = np.full((*t.shape[:-1], n_parts), np.nan)
    for p in range(n_parts):
        sel = np.asarray(parts) == p
        if sel.any():
            out[..., p] = t[..., sel].max(axis=-1)
    return out


def goal_targets(matches: dict[str, np.ndarray], n_goals: int, last: int = TARGET_MATCHES):
    """((n_goals, n) target touch: the mean touch over each goal's ``last`` latest match
    events, NaN rows for goals that never matched; (n_goals,) int match counts)."""
    goal = np.asarray(matches["goal"]).astype(int)
    touch = np.asarray(matches["touch"], dtype=np.float64)
    out = np.full((n_goals, touch.shape[1]), np.nan)
    counts = np.zeros(n_goals, dtype=np.int64)
    for k in range(n_goals):
        rows = np.flatnonzero(goal == k)
        counts[k] = rows.size
        if rows.size:
            out[k] = touch[rows[-last:]].mean(axis=0)
    return out, counts


def parts_over_time(
    matches: dict[str, np.ndarray],
    parts: np.ndarray,
    n_parts: int,
    *,
    last_timestep: int,
    windows: int = TIME_WINDOWS,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Touch per body part over time: (edges (windows + 1,) timesteps, share (n_parts,
    windows) of the match events in each window whose part maximum is >= ``TOUCHED`` (NaN in
    a window without events), events (windows,) per window). Window w holds timesteps in
    (edges[w], edges[w + 1]]."""
    edges = np.linspace(0, max(int(last_timestep), 1), windows + 1)
    ts = np.asarray(matches["timestep"], dtype=np.float64)
    pm = part_maxima(matches["touch"], parts, n_parts) if ts.size else np.zeros((0, n_parts))
    share = np.full((n_parts, windows), np.nan)
    events = np.zeros(windows, dtype=np.int64)
    for w in range(windows):
        sel = (ts > edges[w]) & (ts <= edges[w + 1]) if w else (ts <= edges[1])
        events[w] = int(sel.sum())
        if events[w]:
            share[:, w] = (pm[sel] >= TOUCHED).mean(axis=0)
    return edges, share, events


def coverage_by_part(
    counts: np.ndarray, parts: np.ndarray, n_parts: int
) -> tuple[np.ndarray, np.ndarray]:
    """From ``coverage.npz`` counts (H, n) (per hand, the body steps at which it touched each
    taxel): (fraction (H, n_parts) of each part's taxels the hand touched at least once,
    taxel_steps (H, n_parts) the summed counts of the part's taxels)."""
    c = np.asarray(counts, dtype=np.int64)
    parts = np.asarray(parts)
    frac = np.zeros((c.shape[0], n_parts))
    steps = np.zeros((c.shape[0], n_parts), dtype=np.int64)
    for p in range(n_parts):
        sel = parts == p
        if sel.any():
            frac[:, p] = (c[:, sel] > 0).mean(axis=1)
            steps[:, p] = c[:, sel].sum(axis=1)
    return frac, steps


def skin_random_reference(run: D.RunData, random_run: Path | None) -> np.ndarray | None:
    """(n,) the share of body steps at which each taxel was touched under random motor
    behaviour (``random_touch.npz`` of ``random_run``, a finished ``mjgoals run --random`` of
    the same body), or None without a random run. A random run of another body, or one not
    finished, is a one-line error."""
    if random_run is None:
        return None
    rd = RunDir(Path(random_run))
    if not rd.has(RANDOM_TOUCH):
        raise UserError(
            f"{random_run} is not a random-behaviour run (no {RANDOM_TOUCH}); "
            "make one with `mjgoals run --random`"
        )
    rb = rd.body()
    if rb.name != run.body.name or rb.n_sensors != run.body.n_sensors:
        raise UserError(
            f"random run {random_run} is of the {rb.name} body, the run of the {run.body.name}"
        )
    if rd.status() != "finished":
        raise UserError(f"random run {random_run} has not finished ({rd.status()})")
    return D.random_profile(rd.random_touch())["frequency"]


def body_map_points(body) -> tuple[np.ndarray, str]:
    """((n, 2) places of the taxels on a 2-D drawing of ``body``, what they are): the body's
    own body map (``sensor_map``, in [0, 1]^2) where it has one, else the rest posture's taxel
    positions seen from the front (y to the left, z up)."""
    m = getattr(body, "sensor_map", None)
    if m is not None:
        m = np.asarray(m, dtype=np.float64)
        if m.shape == (body.n_sensors, 2):
            return m, "the body map (each part unrolled)"
    pos = np.asarray(body.sensor_positions(body.rest_posture), dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] < 3:
        raise UserError(f"the {body.name} body has neither a body map nor 3-D sensor positions")
    return np.stack([-pos[:, 1], pos[:, 2]], axis=1), "the rest posture seen from the front"


# ----------------------------------------------------------------------------- drawing
def _map_axes(ax, pts: np.ndarray) -> None:
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.03 * float((hi - lo).max() or 1.0)
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)


def _scatter_values(ax, pts: np.ndarray, values: np.ndarray, *, size: float) -> None:
    """Taxels at ``pts`` (n, 2) coloured by ``values`` (n,) in [0, 1], touched ones larger and
    drawn on top."""
    v = np.clip(np.nan_to_num(values), 0.0, 1.0)
    order = np.argsort(v, kind="stable")
    ax.scatter(
        pts[order, 0],
        pts[order, 1],
        c=v[order],
        cmap=ACTIVATION_CMAP,
        vmin=0.0,
        vmax=1.0,
        s=size * (1 + 8 * v[order]),
        linewidths=0,
    )


def fig_skin_body_map(run: D.RunData, out: Path) -> Drawn:
    """The body map with each taxel coloured by its part, the parts labelled."""
    body = run.body
    pts, what = body_map_points(body)
    parts = np.asarray(body.sensor_parts)
    fig = Figure(figsize=(7, 6), layout="constrained")
    ax = fig.subplots()
    cmap = matplotlib_cmap("tab20")
    rows = []
    for p, name in enumerate(body.body_parts):
        sel = parts == p
        if not sel.any():
            continue
        ax.scatter(pts[sel, 0], pts[sel, 1], s=14, color=cmap(p % 20), linewidths=0)
        c = pts[sel].mean(axis=0)
        ax.annotate(
            f"{name.replace('_', ' ')} ({int(sel.sum())})",
            c,
            ha="center",
            va="center",
            fontsize=7,
            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.75},
        )
    for i in range(len(pts)):
        rows.append([i, body.sensor_names[i], body.body_parts[parts[i]], pts[i, 0], pts[i, 1]])
    _map_axes(ax, pts)
    ax.set_title(f"The {body.name} body's {body.n_sensors} taxels on {what}, by body part (taxels)")
    png = out / "skin_body_map.png"
    dat = png.with_suffix(".csv")
    save_figure(fig, png)
    write_table(dat, ["taxel", "name", "part", "map_x", "map_y"], rows)
    return Drawn(
        png,
        dat,
        f"Where the taxels are: {what}, each taxel coloured by its body part (the count in "
        "brackets); the key to the goal maps.",
        title="Body map",
    )


def matplotlib_cmap(name: str):
    """The matplotlib colour map ``name``."""
    return matplotlib.colormaps[name]


def _short(t: float) -> str:
    """A timestep as a short tick label: 800, 1.2k, 250k, 1.5M."""
    t = float(t)
    if t < 1000:
        return f"{t:.0f}"
    if t < 1e6:
        return f"{t / 1e3:.3g}k"
    return f"{t / 1e6:.3g}M"


def fig_skin_parts(run: D.RunData, out: Path, rnd: np.ndarray | None) -> Drawn:
    """Touch per body part over time (A) and per goal (B)."""
    body = run.body
    parts = np.asarray(body.sensor_parts)
    names = [p.replace("_", " ") for p in body.body_parts]
    n_parts = len(names)
    edges, share, events = parts_over_time(
        run.matches, parts, n_parts, last_timestep=run.last_timestep
    )
    targets, counts = goal_targets(run.matches, run.n_goals)
    per_goal = part_maxima(targets, parts, n_parts).T  # (P, N)
    fig = Figure(figsize=(12, 0.32 * n_parts + 2.4), layout="constrained")
    ax_t, ax_g = fig.subplots(1, 2, width_ratios=[1.0, 1.4])
    cols = share
    if rnd is not None:
        rand = part_maxima(np.asarray(rnd)[None, :], parts, n_parts)[0]
        cols = np.concatenate([share, np.full((n_parts, 1), np.nan), rand[:, None]], axis=1)
    im = ax_t.imshow(cols, cmap="viridis", vmin=0, vmax=1, aspect="auto", interpolation="nearest")
    ax_t.set_yticks(range(n_parts), names)
    labels = [f"{_short(edges[w + 1])}\n({events[w]})" for w in range(len(events))]
    if rnd is not None:
        labels += ["", "random"]
    ax_t.set_xticks(range(len(labels)), labels, fontsize=6)
    ax_t.set_facecolor("0.85")
    ax_t.set_xlabel("end of each tenth of the run, timesteps (match events; grey: none)")
    ax_t.set_title(f"A: share of match events touching the part (highest taxel ≥ {TOUCHED:g})")
    fig.colorbar(im, ax=ax_t, shrink=0.8, label="share")
    im2 = ax_g.imshow(
        per_goal, cmap=ACTIVATION_CMAP, vmin=0, vmax=1, aspect="auto", interpolation="nearest"
    )
    ax_g.set_yticks(range(n_parts), names)
    ax_g.set_xticks(range(run.n_goals), [str(k) for k in range(run.n_goals)], fontsize=6)
    ax_g.set_xlabel("goal (grey: never matched)")
    ax_g.set_facecolor("0.85")
    ax_g.set_title(
        f"B: each goal's target touch per part (mean of its last {TARGET_MATCHES} matches)"
    )
    fig.colorbar(im2, ax=ax_g, shrink=0.8, label="highest taxel activation")
    rows = []
    for p, name in enumerate(body.body_parts):
        for w in range(len(events)):
            rows.append(
                ["time", name, f"{edges[w]:.0f}-{edges[w + 1]:.0f}", events[w], share[p, w]]
            )
        if rnd is not None:
            rows.append(["random", name, "random", "", rand[p]])
        for k in range(run.n_goals):
            rows.append(["goal", name, k, counts[k], per_goal[p, k]])
    png = out / "skin_parts.png"
    dat = png.with_suffix(".csv")
    save_figure(fig, png)
    write_table(dat, ["panel", "part", "column", "events", "value"], rows)
    rnd_text = (
        " The random column: the share of random-behaviour body steps at which the part's "
        "most-touched taxel was touched (a lower bound of the part's share)."
        if rnd is not None
        else ""
    )
    return Drawn(
        png,
        dat,
        "Touch per body part. A: over time, the share of match events in each tenth of the "
        f"run that touched the part. B: per goal, the part's highest taxel in the goal's "
        f"target touch.{rnd_text}",
        title="Touch per body part",
    )


def fig_skin_goal_maps(run: D.RunData, out: Path) -> Drawn:
    """Each goal's target touch on the body map, on the goal map."""
    body = run.body
    pts, what = body_map_points(body)
    targets, counts = goal_targets(run.matches, run.n_goals)
    side = run.grid_side
    fig = Figure(figsize=(1.7 * side + 0.6, 1.6 * side + 0.8), layout="constrained")
    axes = fig.subplots(side, side, squeeze=False)
    rows = []
    for k in range(run.n_goals):
        gr, gc = D.map_cell(k, side)
        ax = axes[gr][gc]
        _map_axes(ax, pts)
        if counts[k] == 0:
            ax.scatter(pts[:, 0], pts[:, 1], s=1.5, color="0.85", linewidths=0)
            ax.set_title(f"{k}: no match", fontsize=7, pad=1, color="0.5")
            continue
        t = np.clip(np.nan_to_num(targets[k]), 0.0, None)
        peak = float(t.max())
        _scatter_values(ax, pts, t / peak if peak > 0 else t, size=1.5)
        ax.set_title(f"{k}: {counts[k]} matches, peak {peak:.2f}", fontsize=7, pad=1)
        for i in np.flatnonzero(t > 0):
            rows.append([k, counts[k], i, body.body_parts[body.sensor_parts[i]], t[i]])
    fig.suptitle(
        f"Each goal's target touch (mean over its last {TARGET_MATCHES} matches, relative to "
        f"its peak)\non {what}; goal 0 bottom-left"
    )
    png = out / "skin_goal_maps.png"
    dat = png.with_suffix(".csv")
    save_figure(fig, png)
    write_table(dat, ["goal", "matches", "taxel", "part", "target_activation"], rows)
    return Drawn(
        png,
        dat,
        f"Each goal's touch drawn on the body: its target touch on {what}, one map per goal "
        "laid out as the goal map (goal 0 bottom-left, as Fig 4); the taxels the goal touches "
        "drawn larger, coloured by activation relative to the goal's peak.",
        title="Goals on the body",
    )


def fig_skin_coverage(run: D.RunData, out: Path, counts: np.ndarray) -> Drawn:
    """Self-touch coverage per hand and body part (``coverage.npz``)."""
    body = run.body
    parts = np.asarray(body.sensor_parts)
    n_parts = len(body.body_parts)
    hands = list(body.hands)
    frac, steps = coverage_by_part(counts, parts, n_parts)
    own = np.zeros_like(frac, dtype=bool)
    for h, name in enumerate(hands[: frac.shape[0]]):
        if name in body.body_parts:
            own[h, body.body_parts.index(name)] = True
    others = (~own).sum(axis=1)
    touched = ((frac > 0) & ~own).sum(axis=1)
    fig = Figure(figsize=(11, 3.2), layout="constrained")
    ax = fig.subplots()
    shown = np.where(own, np.nan, frac)
    im = ax.imshow(shown, cmap="viridis", vmin=0, vmax=1, aspect="auto", interpolation="nearest")
    ax.set_facecolor("0.85")
    ax.set_xticks(
        range(n_parts),
        [p.replace("_", " ") for p in body.body_parts],
        rotation=35,
        ha="right",
        fontsize=7,
    )
    ax.set_yticks(
        range(len(hands)),
        [f"{h.replace('_', ' ')}: {touched[i]}/{others[i]} parts" for i, h in enumerate(hands)],
    )
    for h in range(frac.shape[0]):
        for p in range(n_parts):
            text = "own" if own[h, p] else f"{frac[h, p]:.2f}"
            ax.text(
                p,
                h,
                text,
                ha="center",
                va="center",
                fontsize=7,
                color="black" if own[h, p] or frac[h, p] > 0.5 else "white",
            )
    fig.colorbar(im, ax=ax, shrink=0.9, label="fraction of the part's taxels touched")
    ax.set_title(
        "Self-touch coverage over the learning run (coverage.npz): per hand, the fraction of "
        "each part's taxels it touched"
    )
    rows = [
        [hands[h], body.body_parts[p], int((parts == p).sum()), frac[h, p], steps[h, p], own[h, p]]
        for h in range(frac.shape[0])
        for p in range(n_parts)
    ]
    png = out / "skin_coverage.png"
    dat = png.with_suffix(".csv")
    save_figure(fig, png)
    write_table(
        dat, ["hand", "part", "taxels", "fraction_touched", "taxel_steps", "own_part"], rows
    )
    summary = ", ".join(f"{hands[i]} {touched[i]}/{others[i]}" for i in range(len(hands)))
    return Drawn(
        png,
        dat,
        "Self-touch coverage per hand and body part over the whole learning run: the "
        "fraction of each part's taxels the hand touched (its own touch term ≥ 0.5, "
        f"coverage.npz); body parts each hand touched (BabyBench's measure): {summary}.",
        title="Coverage per hand",
    )


# ----------------------------------------------------------------------------- all
def draw_skin_figures(
    run: D.RunData, random_run: Path | None, log: Callable[[str], None] | None = None
) -> list[Path]:
    """Draw the figures of a run on a body with a skin into ``run.path/figures``: the skin
    figures (module docstring) and the paper's figures that do not depend on the body (Figs
    5-9); return the PNG paths. ``random_run``: a finished random-behaviour run of the same
    body for the reference column of the touch per body part (None: drawn without it)."""
    t0 = time.perf_counter()
    rnd = skin_random_reference(run, random_run)
    out = output_dir(run.path, FIGURES)  # a real directory, never a link (docs/rundir.md)
    plat = D.plateau(run.matches, run.n_goals, run.last_timestep)
    t_learnt = plat["t_learnt"]
    succ = D.successful_trials(run, t_learnt + 50_000)
    by_age = D.duration_by_age(succ)
    rd = RunDir(run.path)
    drawn: list[Drawn] = []
    with matplotlib.rc_context(F.STYLE):
        drawn.append(fig_skin_body_map(run, out))
        drawn.append(fig_skin_parts(run, out, rnd))
        drawn.append(fig_skin_goal_maps(run, out))
        if rd.has(COVERAGE):
            drawn.append(fig_skin_coverage(run, out, rd.coverage()))
        drawn.append(F.fig_focusing(run, out, t_learnt))
        drawn.append(F.fig_competence(run, out, t_learnt))
        drawn.append(F.fig_goal_formation(run, out, t_learnt))
        drawn.append(F.fig_duration_vs_age(run, out, by_age))
        drawn.append(F.fig_duration_vs_competence(run, out, succ, by_age))
    write_json(
        out / "plateau.json",
        {
            **plat,
            "random_run": None if random_run is None else str(random_run),
            "body": run.body.name,
            "seconds": time.perf_counter() - t0,
        },
    )
    F.write_index(run, out, drawn, plat)
    if log:
        log(f"{len(drawn)} figures in {out} ({time.perf_counter() - t0:.1f} s)")
    return [d.png for d in drawn]
