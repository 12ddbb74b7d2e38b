"""The paper's figures, recomputed from one run directory: ``mjgoals figures DIR``.

Each figure is a PNG in ``DIR/figures/`` with the numbers it plots next to it (CSV or JSON, same
stem), plus ``plateau.json`` (per-goal plateau, T_learnt) and ``index.html`` showing them all.
The quantities are computed in :mod:`mjgoals.analysis.data` (the paper's definitions).
Runs with a non-uniform ``body.sensor_layout`` (``"uneven"``, ``"uneven_text"``) get Figs
11A/11B/12 instead of 3A/3B/10 (same computation, sensors drawn at their true positions along
the body). A run that has not finished gets a note in ``index.html``. A body that is not a
sensor line (the upper body's skin) gets the skin figures of
:mod:`mjgoals.analysis.skin_figures` and Figs 5-9 instead.
"""

from __future__ import annotations

import dataclasses
import html
import time
from collections.abc import Callable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from mjgoals.analysis import data as D  # noqa: E402
from mjgoals.body import LineDrawing  # noqa: E402
from mjgoals.errors import UserError  # noqa: E402
from mjgoals.run.rundir import (  # noqa: E402
    FIGURES,
    RANDOM_TOUCH,
    RunDir,
    atomic_write,
    output_dir,
    write_json,
    write_table,
)

STYLE = {"font.size": 9, "axes.titlesize": 9, "axes.labelsize": 9, "savefig.dpi": 110}
MATCH_COLOR = "black"
RANDOM_COLOR = "tab:orange"


@dataclasses.dataclass
class Drawn:
    """One drawn figure: its PNG, the numbers it plots, its caption and its label in the
    index (empty: "Fig. N" from the file name)."""

    png: Path
    data: Path
    caption: str
    title: str = ""


# ----------------------------------------------------------------------------- helpers
def save_figure(fig: Figure, path: Path, **kwargs) -> None:
    """Write ``fig`` as a PNG atomically (temp file, then rename); ``kwargs`` go to savefig."""
    atomic_write(
        path,
        lambda fh: fig.savefig(fh, format="png", dpi=STYLE["savefig.dpi"], **kwargs),
        mode="wb",
    )


def _empty(ax, text: str = "no data") -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.5")


def fig_names(layout: str) -> dict[str, str]:
    """The file names of the layout-dependent figures: an uneven sensor layout draws the
    paper's Figs 11/12 in place of Figs 3A/3B/10."""
    if layout != "uniform":
        return {"3a": "fig11a", "3b": "fig11b", "10": "fig12"}
    return {"3a": "fig3a", "3b": "fig3b", "10": "fig10"}


# ----------------------------------------------------------------------------- random reference
def random_reference(run: D.RunData, random_run: Path) -> dict:
    """Sensor profile of purely random motor behaviour for the run's body, read from the
    random-behaviour run directory ``random_run`` (``mjgoals run --random``; ``mjgoals
    figures`` makes one when none is given). Figures never launch runs."""
    rd = RunDir(Path(random_run))
    if not rd.has(RANDOM_TOUCH):
        raise UserError(
            f"{random_run} is not a random-behaviour run (no {RANDOM_TOUCH}); "
            "make one with `mjgoals run --random`"
        )
    rcfg = rd.config()
    if rcfg.body.sensor_layout != run.layout:
        raise UserError(
            f"random run {random_run} has sensor_layout "
            f"{rcfg.body.sensor_layout!r} but the run has {run.layout!r}"
        )
    if rd.status() != "finished":
        raise UserError(f"random run {random_run} has not finished ({rd.status()})")
    return D.random_profile(rd.random_touch())


# ----------------------------------------------------------------------------- Fig 3A / 11A
def fig_sensors_per_goal(
    run: D.RunData,
    out: Path,
    name: str,
    window: tuple[int, int],
    means: np.ndarray,
    counts: np.ndarray,
) -> Drawn:
    lo, hi = window
    pos = run.sensor_fractions
    order = sorted(range(run.n_goals), key=lambda k: (D.three_quarter_index(means[k]), k))
    side = run.grid_side
    ymax = np.nanmax(means) if np.isfinite(means).any() else 1.0
    fig = Figure(figsize=(9, 7.5), layout="constrained")
    axes = fig.subplots(side, side, sharex=True, sharey=True, squeeze=False)
    rows = []
    for i, k in enumerate(order):
        ax = axes[i // side][i % side]
        if counts[k]:
            ax.fill_between(pos, 0, means[k], color="0.55", lw=0)
            ax.plot(pos, means[k], color=MATCH_COLOR, lw=0.8)
        else:
            _empty(ax, "no matches")
        ax.plot(pos, np.zeros_like(pos), "|", color="0.3", ms=3)
        ax.set_title(f"goal {k}  (n={counts[k]})", pad=2)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, ymax * 1.1)
        for j in range(means.shape[1]):
            rows.append([k, i, j, pos[j], means[k, j], counts[k]])
    fig.supxlabel("sensor position along the body (0 = left hand, 1 = right hand)")
    fig.supylabel("mean sensor activation at match events (touch units)")
    fig.suptitle(
        f"Sensors touched per goal, matches in timesteps [{max(lo, 0)}, {hi}]"
        "\n(panels ordered by where 3/4 of the activation is reached; ticks: sensors)"
    )
    png = out / f"{name}_sensors_per_goal.png"
    dat = png.with_suffix(".csv")
    save_figure(fig, png)
    write_table(dat, ["goal", "panel", "sensor", "position", "mean_activation", "n_matches"], rows)
    return Drawn(
        png,
        dat,
        "Mean activation of each sensor at the goal's match events, "
        "per goal, from T_learnt-150,000 to T_learnt+3,000.",
    )


# ----------------------------------------------------------------------------- Fig 3B / 11B
def fig_mean_sensors(
    run: D.RunData, out: Path, name: str, rnd: dict, window: tuple[int, int], means: np.ndarray
) -> Drawn:
    lo, hi = window
    mean, sd, n = D.over_goals(means)
    pos = run.sensor_fractions
    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.add_subplot()
    if n:
        ax.fill_between(
            pos, np.maximum(mean - sd, 0), mean + sd, color="0.8", lw=0, label="± sd over goals"
        )
        ax.plot(pos, mean, "-o", color=MATCH_COLOR, ms=3, lw=1.2, label="mean over goals")
    else:
        _empty(ax, "no match events")
    ax.set_xlabel("sensor position along the body (0 = left hand, 1 = right hand)")
    ax.set_ylabel("mean activation at match events (touch units)")
    ax.set_xlim(0, 1)
    ax.set_ylim(bottom=0)
    ax2 = ax.twinx()
    ax2.plot(
        pos, rnd["mean_when_touched"], "--", color=RANDOM_COLOR, lw=1.5, label="random behaviour"
    )
    ax2.set_ylabel("random behaviour: mean activation when touched", color=RANDOM_COLOR)
    ax2.set_ylim(bottom=0)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper center", fontsize=8, frameon=False, ncol=3)
    ax.set_title(f"Mean sensor activation over {n} goals (matches in [{max(lo, 0)}, {hi}])")
    png = out / f"{name}_mean_sensor_activation.png"
    dat = png.with_suffix(".csv")
    save_figure(fig, png)
    rows = [
        [j, pos[j], mean[j], sd[j], n, rnd["mean_when_touched"][j], rnd["frequency"][j]]
        for j in range(len(pos))
    ]
    write_table(
        dat,
        [
            "sensor",
            "position",
            "mean_activation",
            "sd_over_goals",
            "n_goals",
            "random_mean_when_touched",
            "random_touch_frequency",
        ],
        rows,
    )
    return Drawn(
        png,
        dat,
        "Mean over goals (± sd) of the per-goal sensor activation at "
        "matches; dashed: the same body moving purely at random.",
    )


# ----------------------------------------------------------------------------- Fig 4A
def fig_receptive_fields(run: D.RunData, out: Path) -> Drawn:
    w = np.asarray(run.snapshots["som_weights"][-1], dtype=np.float64)
    r, c = run.cfg.goal_generator.retina_rows, run.cfg.goal_generator.retina_cols
    side = run.grid_side
    vmax = max(float(w.max()), 1e-12)
    fig = Figure(figsize=(7.5, 7.5), layout="constrained")
    axes = fig.subplots(side, side, squeeze=False)
    rows = []
    for k in range(run.n_goals):
        img = w[k].reshape(r, c)
        gr, gc = D.map_cell(k, side)
        ax = axes[gr][gc]
        ax.imshow(
            np.clip(img, 0, None),
            cmap="gray_r",
            vmin=0,
            vmax=vmax,
            origin="lower",
            interpolation="nearest",
            aspect="auto",
        )
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"goal {k}", pad=2)
        for i in range(r):
            for j in range(c):
                rows.append([k, k // side, k % side, i, j, img[i, j]])
    fig.supxlabel("retina column = sensor (left hand → right hand)")
    fig.supylabel("retina row = touch intensity (low → high)")
    fig.suptitle(
        f"SOM receptive fields at the end of the run (trial "
        f"{int(run.snapshots['trial'][-1])}); white = 0, black = {vmax:.3g}"
    )
    png = out / "fig4a_receptive_fields.png"
    dat = png.with_suffix(".csv")
    save_figure(fig, png)
    write_table(dat, ["goal", "map_row", "map_col", "retina_row", "retina_col", "weight"], rows)
    return Drawn(
        png,
        dat,
        "Final SOM prototype of each goal unit as a retina image "
        f"(x: sensor, y: intensity), on the {side}×{side} map (goal 0 bottom-left).",
    )


# ----------------------------------------------------------------------------- Fig 4B
def fig_target_postures(run: D.RunData, out: Path) -> Drawn:
    from mjgoals.body import line_drawing

    line = line_drawing(run.body)
    targets = np.asarray(run.snapshots["targets"][-1], dtype=np.float64)
    side = run.grid_side
    chains = {}
    for k in range(run.n_goals):
        if not np.isnan(targets[k]).any():
            chains[k] = line.forward_kinematics(run.body.clip(targets[k]))
    allp = np.concatenate(list(chains.values())) if chains else np.zeros((1, 2))
    xlim = (min(-3.5, allp[:, 0].min() - 0.2), max(3.5, allp[:, 0].max() + 0.2))
    ylim = (min(-0.1, allp[:, 1].min() - 0.2), max(3.0, allp[:, 1].max() + 0.2))
    fig = Figure(figsize=(9, 6), layout="constrained")
    axes = fig.subplots(side, side, sharex=True, sharey=True, squeeze=False)
    rows = []
    for k in range(run.n_goals):
        gr, gc = D.map_cell(k, side)
        ax = axes[gr][gc]
        ax.set_title(f"goal {k}", pad=2)
        if k in chains:
            p = chains[k]
            ax.plot(p[3:5, 0], p[3:5, 1], color="0.3", lw=3)  # torso
            ax.plot(p[:4, 0], p[:4, 1], "-o", color="tab:blue", lw=1.5, ms=2)
            ax.plot(p[4:, 0], p[4:, 1], "-o", color="tab:red", lw=1.5, ms=2)
            for i, (x, y) in enumerate(p):
                rows.append([k, i, x, y, *targets[k]])
        else:
            _empty(ax, "no target")
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal")
    fig.supxlabel("x (link lengths; torso from -1 to 1)")
    fig.supylabel("y (link lengths)")
    fig.suptitle("Learnt target posture of each goal (blue: left arm, red: right arm)")
    png = out / "fig4b_target_postures.png"
    dat = png.with_suffix(".csv")
    save_figure(fig, png)
    write_table(
        dat, ["goal", "point", "x", "y"] + [f"target_angle_{j}_rad" for j in range(6)], rows
    )
    return Drawn(
        png,
        dat,
        f"The final target posture of each goal, drawn as the body, on the same {side}×{side} map.",
    )


# ----------------------------------------------------------------------------- Fig 5
def fig_focusing(run: D.RunData, out: Path, t_learnt: int, window: int = 30_000) -> Drawn:
    m = run.matches
    ts, goal = m["timestep"], m["goal"]
    early = ts <= window
    focus = 13 if run.n_goals > 13 else 0
    if early.any():
        cnt = np.bincount(goal[early], minlength=run.n_goals)
        if cnt[focus] == 0:
            focus = int(np.argmax(cnt))
    tr = run.trials
    wsel = tr["end_timestep"] <= t_learnt + 80_000
    fig = Figure(figsize=(8, 7), layout="constrained")
    a1, a2, a3 = fig.subplots(3, 1, height_ratios=[1.2, 1, 1.2])
    a1.plot(ts[early], goal[early], "|", color="k", ms=5)
    fm = early & (goal == focus)
    a1.plot(ts[fm], goal[fm], "|", color="tab:red", ms=7)
    a1.set_ylim(-0.5, run.n_goals - 0.5)
    a1.set_xlim(0, window)
    a1.set_ylabel("goal")
    a1.set_xlabel("timestep")
    a1.set_title(f"Match events in the first {window:,} timesteps (red: goal {focus})")
    if early.any():
        for k in range(run.n_goals):
            a2.plot(ts[early], m["psi"][early, k], color="0.75", lw=0.6)
        a2.plot(ts[early], m["psi"][early, focus], color="tab:red", lw=1.5, label=f"goal {focus}")
        a2.legend(loc="upper left", fontsize=8, frameon=False)
    else:
        _empty(a2, "no match events")
    a2.set_xlim(0, window)
    a2.set_ylim(-0.02, 1.02)
    a2.set_xlabel("timestep")
    a2.set_ylabel("competence ψ")
    a3.plot(
        tr["end_timestep"][wsel],
        tr["readout_change"][wsel],
        color="tab:blue",
        lw=0.7,
        label="readout ‖ΔW_out‖",
    )
    a3.plot(
        tr["end_timestep"][wsel],
        tr["som_change"][wsel],
        color="tab:green",
        lw=0.7,
        label="SOM ‖ΔW_SOM‖",
    )
    a3.set_yscale("symlog", linthresh=1e-3)
    a3.set_xlabel("timestep (trial end)")
    a3.set_ylabel("weight change per trial")
    a3.legend(loc="lower right", fontsize=8, framealpha=0.9)
    a3.set_title(f"Per-trial weight change, up to T_learnt + 80,000 = {t_learnt + 80_000:,}")
    png = out / "fig5_focusing.png"
    dat = png.with_suffix(".json")
    save_figure(fig, png)
    write_json(
        dat,
        {
            "focus_goal": focus,
            "window": window,
            "matches": {
                "timestep": ts[early],
                "goal": goal[early],
                "psi_focus": m["psi"][early, focus] if early.any() else [],
            },
            "weights": {
                "trial": tr["trial"][wsel],
                "end_timestep": tr["end_timestep"][wsel],
                "som_change": tr["som_change"][wsel],
                "readout_change": tr["readout_change"][wsel],
            },
        },
    )
    return Drawn(
        png,
        dat,
        "Focusing: match raster and competence of every goal early on, "
        "and the per-trial change of the readout and SOM weights.",
    )


# ----------------------------------------------------------------------------- Fig 6
def fig_competence(run: D.RunData, out: Path, t_learnt: int) -> Drawn:
    t_hi = t_learnt + 25_000
    b = D.competence_bins(run, t_hi)
    m = run.matches
    sel = m["timestep"] <= t_hi
    rts, rg = m["timestep"][sel], m["goal"][sel]
    tr = run.trials
    end = tr["end_timestep"]
    t_end = int(min(t_hi, run.last_timestep)) if run.last_timestep else t_hi

    def t2trial(t):
        return np.interp(t, end, tr["trial"] + 1)

    def trial2t(n):
        return np.interp(n, tr["trial"] + 1, end)

    fig = Figure(figsize=(9, 7), layout="constrained")
    gs = fig.add_gridspec(2, 2)
    panels = [
        (fig.add_subplot(gs[0, :]), 0, t_end, "whole run (up to T_learnt + 25,000)"),
        (fig.add_subplot(gs[1, 0]), 0, min(50_000, t_end), "first 50,000 timesteps"),
        (fig.add_subplot(gs[1, 1]), max(0, t_end - 50_000), t_end, "last 50,000 timesteps"),
    ]
    mid = (b["bin_start"] + b["bin_end"]) / 2 if b["mean"].size else np.zeros(0)
    for ax, lo, hi, title in panels:
        if b["mean"].size:
            ax.fill_between(mid, b["min"], b["max"], color="0.88", lw=0, label="min–max")
            ax.fill_between(
                mid,
                np.clip(b["mean"] - b["sd"], 0, 1),
                np.clip(b["mean"] + b["sd"], 0, 1),
                color="0.6",
                lw=0,
                label="mean ± sd",
            )
            ax.plot(mid, b["mean"], color="k", lw=1.2, label="mean")
            ax.plot(
                rts,
                1.2 + 0.25 * rg / run.n_goals,
                "|",
                color="tab:red",
                ms=2.5,
                label="match events (one row per goal)",
            )
        else:
            _empty(ax, "no match events")
        ax.set_xlim(lo, max(hi, lo + 1))
        ax.set_ylim(0, 1.5)
        ax.set_yticks(
            [0, 0.25, 0.5, 0.75, 1.0, 1.325],
            ["0", "0.25", "0.5", "0.75", "1", f"matches\ngoal 0↑{run.n_goals - 1}"],
        )
        # as the authors' plots: timesteps on the top axis, trial numbers on the bottom one
        ax.xaxis.tick_top()
        ax.xaxis.set_label_position("top")
        ax.set_xlabel("timestep")
        ax.set_ylabel("competence ψ (all goals)")
        ax.set_title(title)
        if end.size >= 2:  # the trial axis needs two trials to map timesteps to trials
            sec = ax.secondary_xaxis("bottom", functions=(t2trial, trial2t))
            sec.set_xlabel("trial")
            sec.tick_params(labelsize=7)
    panels[0][0].axvline(t_learnt, color="tab:blue", lw=0.8, ls=":")
    if b["mean"].size:
        panels[0][0].legend(loc="lower right", fontsize=7, frameon=True, ncol=2)
    fig.suptitle(f"Competence of all goals, 1,000-timestep bins; T_learnt = {t_learnt:,} (dotted)")
    png = out / "fig6_competence.png"
    dat = png.with_suffix(".csv")
    save_figure(fig, png)
    write_table(
        dat,
        ["bin_start", "bin_end", "match_rows", "mean_psi", "sd_psi", "min_psi", "max_psi"],
        zip(
            b["bin_start"],
            b["bin_end"],
            b["rows"],
            b["mean"],
            b["sd"],
            b["min"],
            b["max"],
            strict=True,
        ),
    )
    return Drawn(
        png,
        dat,
        "Competence ψ over goals (mean, ± sd, min–max per 1,000 "
        "timesteps) with the match raster above; whole run, first and last 50,000; "
        "timesteps on the top axis, trials on the bottom.",
    )


# ----------------------------------------------------------------------------- Fig 7
def fig_goal_formation(run: D.RunData, out: Path, t_learnt: int) -> Drawn:
    rows = D.formation_rows(run, t_learnt + 25_000)
    side = run.grid_side
    n = max(len(rows), 1)
    ncol = min(n, 5)
    nrow = (n + ncol - 1) // ncol
    fig = Figure(figsize=(2.0 * ncol, 2.3 * nrow + 0.5), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
    snaps = []
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_aspect("equal")
        ax.set_xlim(-0.5, side - 0.5)
        ax.set_ylim(-0.5, side - 0.5)
    if not rows:
        _empty(axes[0], "no match events")
    for ax, i in zip(axes, rows, strict=False):
        psi = run.matches["psi"][i]
        t = int(run.matches["timestep"][i])
        for k in range(run.n_goals):
            s = 0.8 * float(np.clip(psi[k], 0, 1))
            if s > 0:
                ax.add_patch(Rectangle((k // side - s / 2, k % side - s / 2), s, s, color="k"))
        ax.set_title(f"timestep {t:,}", pad=2)
        snaps.append({"match_row": i, "timestep": t, "psi": psi})
    fig.suptitle(
        f"Goal formation: square side = 0.8 ψ of each goal (goal k at column "
        f"k//{side}, row k%{side})"
    )
    png = out / "fig7_goal_formation.png"
    dat = png.with_suffix(".json")
    save_figure(fig, png)
    write_json(
        dat,
        {
            "layout": "goal k at column k // side, row k % side (row 0 at bottom)",
            "snapshots": snaps,
        },
    )
    return Drawn(
        png,
        dat,
        "Snapshots of every goal's competence on the map through "
        "development: 5 in the first half of the run, 5 from 60% on.",
    )


# ----------------------------------------------------------------------------- Figs 8 / 9
def fig_duration_vs_age(run: D.RunData, out: Path, a: dict[str, np.ndarray]) -> Drawn:
    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.add_subplot()
    if a["age"].size:
        ax.fill_between(
            a["age"],
            np.maximum(a["mean_duration"] - a["sd_duration"], 0),
            a["mean_duration"] + a["sd_duration"],
            color="0.85",
            lw=0,
            label="± sd over goals",
        )
        ax.plot(a["age"], a["mean_duration"], color="0.4", lw=0.8, label="mean over goals")
        ax.plot(
            a["age"],
            a["smoothed_mean_duration"],
            color="k",
            lw=1.8,
            label="centred 10-point moving average",
        )
        ax.legend(frameon=False, fontsize=8)
    else:
        _empty(ax, "no successful trials")
    ax.set_xlabel("goal age (successful trials of the goal so far)")
    ax.set_ylabel("trial duration (timesteps, incl. rest)")
    ax.set_ylim(bottom=0)
    ax.set_title("Trial duration vs goal age")
    png = out / "fig8_duration_vs_age.png"
    dat = png.with_suffix(".csv")
    save_figure(fig, png)
    write_table(
        dat,
        ["age", "n_goals", "mean_duration", "sd_duration", "smoothed_mean_duration_centred10"],
        zip(
            a["age"],
            a["n_goals"],
            a["mean_duration"],
            a["sd_duration"],
            a["smoothed_mean_duration"],
            strict=True,
        ),
    )
    return Drawn(
        png,
        dat,
        "Duration of successful trials against the goal's age (number "
        "of earlier successes), mean and sd over goals; bold: centred 10-point moving "
        "average (ages a-4..a+5, as R's stats::filter, sides = 2; none within 4/5 ages "
        "of the ends).",
    )


def fig_duration_vs_competence(
    run: D.RunData, out: Path, succ: dict[str, np.ndarray], a: dict[str, np.ndarray]
) -> Drawn:
    fig = Figure(figsize=(10, 4), layout="constrained")
    a1, a2 = fig.subplots(1, 2)
    if succ["age"].size:
        hb = a1.hexbin(
            succ["psi"],
            succ["duration"],
            gridsize=30,
            bins="log",
            mincnt=1,
            cmap="Greys",
            extent=(0, 1, 0, max(succ["duration"].max(), 1)),
        )
        fig.colorbar(hb, ax=a1, label="successful trials per cell (log scale)")
        sc = a2.scatter(a["mean_psi"], a["mean_duration"], c=a["age"], s=10, cmap="viridis")
        fig.colorbar(sc, ax=a2, label="goal age (successes so far)")
    else:
        _empty(a1, "no successful trials")
        _empty(a2, "no successful trials")
    for ax in (a1, a2):
        ax.set_xlabel("competence ψ of the goal before the trial")
        ax.set_ylabel("trial duration (timesteps)")
        ax.set_xlim(-0.02, 1.02)
    a1.set_title("density of all successful trials")
    a2.set_title("mean per goal age")
    png = out / "fig9_duration_vs_competence.png"
    dat = png.with_suffix(".csv")
    save_figure(fig, png)
    write_table(
        dat,
        ["age", "n_goals", "mean_psi", "mean_duration"],
        zip(a["age"], a["n_goals"], a["mean_psi"], a["mean_duration"], strict=True),
    )
    return Drawn(
        png,
        dat,
        "Trial duration against competence: every successful trial, "
        "and the means per goal age (short trials at high competence).",
    )


# ----------------------------------------------------------------------------- Fig 10 / 12
def fig_sensor_history(run: D.RunData, out: Path, name: str, rnd: dict) -> Drawn:
    wins = D.history_windows(run)
    pos = run.sensor_fractions
    fig = Figure(figsize=(6.5, 11), layout="constrained")
    axes = fig.subplots(len(wins), 1, sharex=True)
    rows = []
    for i, (lo, hi, means, counts) in enumerate(wins):
        ax = axes[len(wins) - 1 - i]  # first window at the bottom
        mean, sd, n = D.over_goals(means)
        if n:
            ax.fill_between(pos, np.maximum(mean - sd, 0), mean + sd, color="0.82", lw=0)
            ax.plot(pos, mean, color=MATCH_COLOR, lw=1.2)
        else:
            _empty(ax, "no match events")
        ax.set_ylim(bottom=0)
        ax.text(
            0.01,
            0.95,
            f"timesteps {lo:,}–{hi:,}: {n} goals, {int(counts.sum())} matches",
            transform=ax.transAxes,
            va="top",
            fontsize=7,
        )
        ax2 = ax.twinx()
        ax2.plot(pos, rnd["mean_when_touched"], "--", color=RANDOM_COLOR, lw=1.2)
        ax2.set_ylim(bottom=0)
        ax2.tick_params(labelsize=6, colors=RANDOM_COLOR)
        ax.tick_params(labelsize=7)
        for j in range(len(pos)):
            rows.append(
                [
                    lo,
                    hi,
                    j,
                    pos[j],
                    mean[j],
                    sd[j],
                    n,
                    int(counts.sum()),
                    rnd["mean_when_touched"][j],
                ]
            )
    axes[-1].set_xlabel("sensor position along the body (0 = left hand, 1 = right hand)")
    axes[-1].set_xlim(0, 1)
    fig.supylabel(
        "mean activation at matches (black, ± sd over goals); random behaviour "
        "(dashed, right axis)",
        fontsize=8,
    )
    fig.suptitle("Sensor activation at matches per 10,000-timestep window (earliest at the bottom)")
    png = out / f"{name}_sensor_history.png"
    dat = png.with_suffix(".csv")
    save_figure(fig, png)
    write_table(
        dat,
        [
            "window_first",
            "window_last",
            "sensor",
            "position",
            "mean_activation",
            "sd_over_goals",
            "n_goals",
            "n_matches",
            "random_mean_when_touched",
        ],
        rows,
    )
    return Drawn(
        png,
        dat,
        "Mean sensor activation at matches in consecutive 10,000-"
        "timestep windows against random behaviour (easy postures first).",
    )


# ----------------------------------------------------------------------------- all
def draw_figures(
    run_dir: Path,
    random_run: Path,
    log: Callable[[str], None] | None = None,
) -> list[Path]:
    """Draw every figure of a run into ``run_dir/figures``; return the PNG paths.

    ``random_run``: a finished random-behaviour run directory of the same body (the
    reference of Figs 3B/10). Reads only run directories; launches nothing.
    """
    t0 = time.perf_counter()
    rd = RunDir(Path(run_dir))
    if rd.config().run.random or rd.has(RANDOM_TOUCH):
        raise UserError(
            f"{rd.path}: a random-behaviour run has no goals to plot; pass it as --random-run"
        )
    run = D.load_run(rd.path)
    if not isinstance(run.body, LineDrawing):  # a skin, not a sensor line
        from mjgoals.analysis.skin_figures import draw_skin_figures

        return draw_skin_figures(run, random_run, log=log)
    rnd = random_reference(run, random_run)
    out = output_dir(run.path, FIGURES)  # a real directory, never a link (docs/rundir.md)
    plat = D.plateau(run.matches, run.n_goals, run.last_timestep)
    t_learnt = plat["t_learnt"]
    names = fig_names(run.layout)
    window = D.sensors_window(t_learnt)
    means, counts = D.sensors_at_matches(run, *window)
    succ = D.successful_trials(run, t_learnt + 50_000)
    by_age = D.duration_by_age(succ)
    drawn: list[Drawn] = []
    with matplotlib.rc_context(STYLE):
        drawn.append(fig_sensors_per_goal(run, out, names["3a"], window, means, counts))
        drawn.append(fig_mean_sensors(run, out, names["3b"], rnd, window, means))
        drawn.append(fig_receptive_fields(run, out))
        drawn.append(fig_target_postures(run, out))
        drawn.append(fig_focusing(run, out, t_learnt))
        drawn.append(fig_competence(run, out, t_learnt))
        drawn.append(fig_goal_formation(run, out, t_learnt))
        drawn.append(fig_duration_vs_age(run, out, by_age))
        drawn.append(fig_duration_vs_competence(run, out, succ, by_age))
        drawn.append(fig_sensor_history(run, out, names["10"], rnd))
    write_json(
        out / "plateau.json",
        {
            **plat,
            "random_run": str(random_run),
            "sensor_layout": run.layout,
            "seconds": time.perf_counter() - t0,
        },
    )
    write_index(run, out, drawn, plat)
    if log:
        log(f"{len(drawn)} figures in {out} ({time.perf_counter() - t0:.1f} s)")
    return [d.png for d in drawn]


def write_index(run: D.RunData, out: Path, drawn: list[Drawn], plat: dict) -> None:
    """``out/index.html``: every drawn figure with its caption and a link to its numbers, under
    a line on the run (``plat``: the plateau numbers, :func:`mjgoals.analysis.data.plateau`)."""
    s = run.summary or {}
    where = (
        f"sensor layout {run.layout}"
        if isinstance(run.body, LineDrawing)
        else f"body {html.escape(run.body.name)} ({run.body.n_sensors} taxels)"
    )
    head = (
        f"run {html.escape(str(run.path))}: {s.get('trials', '?')} trials, "
        f"{s.get('timesteps', run.last_timestep)} timesteps, mode {run.cfg.body.mode}, "
        f"{where}, T_learnt = {plat['t_learnt']}"
    )
    parts = [
        "<!doctype html><meta charset='utf-8'><title>mjgoals figures</title>",
        "<style>body{font-family:sans-serif;max-width:1000px;margin:auto}"
        "img{max-width:100%;border:1px solid #ccc}figure{margin:2em 0}</style>",
        f"<h1>mjgoals figures</h1><p>{head}</p>",
    ]
    if s.get("finished") is not True:
        parts.append(
            "<p><b>Note:</b> this run has not finished (summary.json "
            f"{'missing' if run.summary is None else 'finished = false'}); the "
            f"figures show it up to timestep {run.last_timestep}.</p>"
        )
    for d in drawn:
        label = d.title or "Fig. " + d.png.stem.split("_", 1)[0].removeprefix("fig").upper()
        parts.append(
            f"<figure><img src='{d.png.name}' alt='{d.png.stem}'><figcaption><b>"
            f"{html.escape(label)}</b> {html.escape(d.caption)} <a href='{d.data.name}'>data</a>"
            "</figcaption></figure>"
        )
    text = "\n".join(parts) + "\n"
    atomic_write(out / "index.html", lambda fh: fh.write(text))
