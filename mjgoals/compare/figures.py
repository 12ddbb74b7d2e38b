"""The comparison's figures, drawn from ``compare.json``'s content alone (docs/compare.md).

* ``success_vs_timesteps.png``: benchmark success against timesteps (log axis) per agent, the
  mean over seeds as a line and its bootstrap 95 % interval (``statistics.per_agent``) as a
  band (no band with one seed); the legend gives each agent's seeds and mean AUC on the log
  axis, dotted vertical lines mark the matched small budgets.
* ``factorial.png`` (with ``--factor``): each arm's success at T, a dot per seed, the mean and
  its bootstrap 95 % interval, grouped by agent.
* ``coverage.png``: one panel per agent, the body line at the rest posture (both arms straight
  out, so every sensor is visible) with each of the 30 sensors drawn twice, above the line for
  the left hand and below it for the right hand, coloured by the fraction of seeds whose hand
  touched that sensor at least once during learning.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib import colormaps  # noqa: E402
from matplotlib.cm import ScalarMappable  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.ticker import FuncFormatter, NullFormatter  # noqa: E402

from mjgoals.analysis.figures import STYLE, save_figure  # noqa: E402
from mjgoals.body import LineDrawing, body_from_record, get_body, line_drawing  # noqa: E402
from mjgoals.config import ConfigError  # noqa: E402
from mjgoals.errors import UserError  # noqa: E402

HAND_OFFSET = 0.35  # link lengths above (left hand) / below (right hand) the body line
COVERAGE_CMAP = "viridis"


def _empty(ax, text: str = "no finished run") -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.5")


def _plain_log_ticks(ax, data: dict[str, Any]) -> None:
    """Tick labels of a log timestep axis as plain numbers (1,000 not 10^3); the minor ticks
    labelled too when the evaluation points span less than a decade."""
    plain = FuncFormatter(lambda v, _pos: f"{v:,.0f}")
    ax.xaxis.set_major_formatter(plain)
    points = [t for a in data["per_agent"].values() for t in a["timesteps"]]
    narrow = points and max(points) < 10 * min(points)
    ax.xaxis.set_minor_formatter(plain if narrow else NullFormatter())


def fig_success(data: dict[str, Any], path: Path) -> None:
    """Benchmark success (0-1) against timesteps on a log axis, one line + bootstrap 95 % band
    of the seed-mean per agent, the mean log-axis AUC in the legend, the budgets marked."""
    st = data.get("statistics") or {}
    bands = st.get("per_agent", {})
    if not any(a["timesteps"] for a in data["per_agent"].values()):
        _fig_no_benchmark(data, path)
        return
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(6.4, 4.0), layout="constrained")
        ax = fig.subplots()
        colors = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
        drawn = 0
        for i, agent in enumerate(data["agents"]):
            a = data["per_agent"][agent]
            s = a["benchmark_success"]
            if s["mean"] is None:
                continue
            t = np.asarray(a["timesteps"], dtype=float)
            c = colors[i % len(colors)]
            n = a["summary"]["seeds"]
            auc = ((bands.get(agent) or {}).get("auc_log_timesteps") or {}).get("mean")
            label = f"{agent} (n={n}" + ("" if auc is None else f", AUC {auc:.2f}") + ")"
            ax.plot(t, s["mean"], "-o", color=c, ms=3, lw=1.5, label=label)
            band = (bands.get(agent) or {}).get("success_ci95")
            if band is not None:
                ax.fill_between(t, band["low"], band["high"], color=c, alpha=0.2, lw=0)
            drawn += 1
        for level in (0.5, 0.9):
            ax.axhline(level, color="0.6", lw=0.6, ls="--", zorder=0)
        for b in st.get("budgets") or []:
            if b["timestep"] is not None:
                ax.axvline(b["timestep"], color="0.75", lw=0.6, ls=":", zorder=0)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xscale("log")
        _plain_log_ticks(ax, data)
        ax.set_xlabel("timesteps of learning (log scale)")
        ax.set_ylabel("benchmark success (fraction of targets)")
        ax.set_title(
            f"Self-touch benchmark along learning ({data['mode']})\nline: mean over seeds, "
            "band: bootstrap 95% CI of the mean"
        )
        if drawn:
            ax.legend(loc="best", frameon=False)
        else:
            _empty(ax)
        save_figure(fig, path)


def _body(data: dict[str, Any]):
    """The body of ``compare.json`` (its ``body`` record; one without, the planar body of its
    ``sensor_layout``)."""
    record = data.get("body")
    try:
        if record is None:
            return get_body("planar", sensor_layout=data.get("sensor_layout") or "uniform")
        return body_from_record(record)
    except ConfigError as exc:
        raise UserError(f"compare.json: body: {exc}") from None


def _fig_no_benchmark(data: dict[str, Any], path: Path) -> None:
    """The success figure of a comparison without benchmark evaluations (a body other than
    the planar one: the v1 targets are its sensors'): a note saying so."""
    name = (data.get("body") or {}).get("name", "this")
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(6.4, 1.2), layout="constrained")
        ax = fig.subplots()
        ax.set_axis_off()
        ax.text(
            0.5,
            0.5,
            f"No benchmark success on the {name} body: the benchmark's targets (v1) are the "
            "planar body's.\nSee coverage.png for self-touch coverage.",
            ha="center",
            va="center",
            fontsize=9,
        )
        save_figure(fig, path)


def fig_coverage(data: dict[str, Any], path: Path) -> None:
    """Per agent, the body at rest with each sensor's per-hand coverage fraction."""
    agents = data["agents"]
    body = _body(data)
    if not isinstance(body, LineDrawing):
        _fig_part_coverage(data, body, path)
        return
    line = line_drawing(body)
    chain = line.forward_kinematics(body.rest_posture)
    norm = Normalize(0.0, 1.0)
    cmap = colormaps[COVERAGE_CMAP]
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(7.6, 0.4 + 1.25 * len(agents)), layout="constrained")
        axes = fig.subplots(len(agents), 1, squeeze=False)[:, 0]
        for ax, agent in zip(axes, agents, strict=True):
            cov = data["per_agent"][agent]["coverage"]
            ax.set_xlim(-5.0, 4.6)
            ax.set_ylim(-0.8, 0.8)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            for side in ("top", "right", "bottom", "left"):
                ax.spines[side].set_visible(False)
            ax.plot(chain[3:5, 0], chain[3:5, 1], color="0.3", lw=4, solid_capstyle="butt")
            ax.plot(chain[:4, 0], chain[:4, 1], "-", color="0.55", lw=2)
            ax.plot(chain[4:, 0], chain[4:, 1], "-", color="0.55", lw=2)
            if cov["left"]["fraction"] is None:
                ax.set_title(f"{agent}: no finished run", loc="left")
                continue
            n = cov["left"]["n_sensors"]
            if n != body.n_sensors:
                raise UserError(f"coverage of {n} sensors on the {body.n_sensors} of the body")
            pos = body.sensor_positions(body.rest_posture)
            for hand, dy, marker in (("left", HAND_OFFSET, "^"), ("right", -HAND_OFFSET, "v")):
                frac = np.asarray(cov[hand]["fraction"], dtype=float)
                ax.scatter(
                    pos[:, 0],
                    pos[:, 1] + dy,
                    c=cmap(norm(frac)),
                    marker=marker,
                    s=28,
                    edgecolors="0.2",
                    linewidths=0.4,
                )
            ax.text(-4.3, HAND_OFFSET, "left", ha="right", va="center", fontsize=7)
            ax.text(-4.3, -HAND_OFFSET, "right", ha="right", va="center", fontsize=7)
            ax.set_title(
                f"{agent}: covered {cov['left']['mean']:.1f}/{n} (left hand), "
                f"{cov['right']['mean']:.1f}/{n} (right hand)",
                loc="left",
            )
        bottom = axes[-1]
        bottom.set_xticks([-4.0, -1.0, 1.0, 4.0])
        bottom.set_xticklabels(
            ["left hand tip", "left shoulder", "right shoulder", "right hand tip"]
        )
        bottom.tick_params(axis="x", length=0, labelsize=7)
        sm = ScalarMappable(norm=norm, cmap=cmap)
        fig.colorbar(sm, ax=list(axes), shrink=0.8, label="fraction of seeds")
        fig.suptitle(
            "Sensors each hand touched during learning, on the body at rest\n"
            "(colour: fraction of seeds; left hand above the body, right hand below; "
            "covered: mean over seeds)"
        )
        save_figure(fig, path)


def _fig_part_coverage(data: dict[str, Any], body, path: Path) -> None:
    """Per agent and hand, the fraction of each body part's sensors that hand touched during
    learning (mean over seeds), for a body that is not drawn as a line (the upper body)."""
    agents = data["agents"]
    parts = np.asarray(body.sensor_parts)
    names = list(body.body_parts)
    y = np.arange(len(names))
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(7.6, 0.8 + 0.22 * len(names) * len(agents)), layout="constrained")
        axes = fig.subplots(len(agents), 1, squeeze=False)[:, 0]
        for ax, agent in zip(axes, agents, strict=True):
            cov = data["per_agent"][agent]["coverage"]
            ax.set_yticks(y)
            ax.set_yticklabels(names, fontsize=7)
            ax.set_xlim(0.0, 1.0)
            if cov["left"]["fraction"] is None:
                ax.set_title(f"{agent}: no finished run", loc="left")
                continue
            n = cov["left"]["n_sensors"]
            if n != body.n_sensors:
                raise UserError(f"coverage of {n} sensors on the {body.n_sensors} of the body")
            for hand, dy, color in (("left", -0.2, "tab:blue"), ("right", 0.2, "tab:orange")):
                frac = np.asarray(cov[hand]["fraction"], dtype=float)
                per_part = [frac[parts == k].mean() for k in range(len(names))]
                ax.barh(y + dy, per_part, height=0.4, color=color, label=f"{hand} hand")
            ax.invert_yaxis()
            ax.set_title(
                f"{agent}: covered {cov['left']['mean']:.1f}/{n} (left hand), "
                f"{cov['right']['mean']:.1f}/{n} (right hand)",
                loc="left",
            )
        axes[0].legend(fontsize=7, loc="lower right")
        axes[-1].set_xlabel("fraction of the part's sensors touched (mean over seeds)")
        fig.suptitle("Sensors each hand touched during learning, per body part")
        save_figure(fig, path)


def fig_factorial(data: dict[str, Any], path: Path) -> None:
    """The factorial's arms (``data["factorial"]``, docs/compare.md "Factorial"): success at T
    (0-1, all targets) of every arm, grouped by agent (one colour per agent): each seed a dot
    (seeds side by side in seed order, a seed's dots of one agent joined by a thin line: the
    arms are paired), the seed mean a bar and its bootstrap 95 % interval a vertical line
    beside it (``statistics.per_arm``)."""
    fact = data["factorial"]
    arms = fact["arms"]
    per_arm = (fact.get("statistics") or {}).get("per_arm") or {}
    agents = [a for a in data["agents"] if any(arm["agent"] == a for arm in arms.values())]
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(max(4.8, 0.9 * len(arms) + 1.6), 4.4), layout="constrained")
        ax = fig.subplots()
        colors = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
        x, ticks, labels = 0.0, [], []
        for agent in agents:
            c = colors[data["agents"].index(agent) % len(colors)]
            names = [n for n, arm in arms.items() if arm["agent"] == agent]
            xs = {}
            for name in names:
                xs[name] = x
                ticks.append(x)
                labels.append(name)
                x += 1.0
            x += 0.6  # a gap between agents
            n_runs = max(len(arms[n]["runs"]) for n in names)
            width = 0.5
            offsets = (np.arange(n_runs) - (n_runs - 1) / 2) * (width / max(n_runs, 1))
            seeds = {}  # seed index -> [(x, y)] over this agent's arms
            for name in names:
                for k, r in enumerate(arms[name]["runs"]):
                    if r.get("success_rate") is not None:
                        seeds.setdefault(k, []).append((xs[name] + offsets[k], r["success_rate"]))
                entry = (per_arm.get(name) or {}).get("success") or {}
                if entry.get("mean") is not None:
                    ax.hlines(entry["mean"], xs[name] - 0.32, xs[name] + 0.32, color="k", lw=1.6)
                    if entry.get("ci95"):
                        low, high = entry["ci95"]
                        ax.vlines(xs[name] + 0.36, low, high, color="k", lw=1.2)
                elif all(r.get("success_rate") is None for r in arms[name]["runs"]):
                    ax.text(xs[name], 0.5, "no run", ha="center", color="0.5", fontsize=7)
            for pts in seeds.values():
                px, py = zip(*pts, strict=True)
                ax.plot(px, py, "-", color=c, lw=0.5, alpha=0.4)
            for j, pts in enumerate(seeds.values()):
                px, py = zip(*pts, strict=True)
                ax.scatter(
                    px,
                    py,
                    s=16,
                    color=c,
                    edgecolors="0.2",
                    linewidths=0.3,
                    zorder=3,
                    label=agent if j == 0 else None,
                )
        ax.set_xticks(ticks)
        ax.set_xticklabels(labels, rotation=25, ha="right", fontsize=7)
        ax.set_xlim(-0.7, max(x - 0.9, 0.7))
        ax.set_ylim(-0.02, 1.02)
        ax.set_ylabel("benchmark success at T (fraction of targets)")
        ax.set_title(
            f"Factorial: exploration x recall ({data['mode']}, T = {data['timesteps']:,})\n"
            "dots: seeds (joined: the same run), bar: mean, line: bootstrap 95% CI"
        )
        if ticks:
            ax.legend(loc="best", frameon=False, fontsize=7)
        else:
            _empty(ax, "no arm")
        save_figure(fig, path)
