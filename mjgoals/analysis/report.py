"""``mjgoals report DIR``: check the paper's quantitative claims against a run's or a sweep's logs.

For each claim (ids 1-11, the checkable claims of Mannella et al. 2018 listed in
``docs/report.md``) the report computes a statistic from the run directory's logs alone
(``trials.csv``, ``matches.npz``, ``snapshots.npz``, ``summary.json``, ``config.toml``), and
gives a verdict: ``holds``, ``does not hold`` or ``not measurable`` (from this directory). Every
statistic and every verdict rule is defined in ``docs/report.md``; the functions below follow
it one to one.

Output: ``DIR/report.md`` and ``DIR/report.json``::

    {"format": 1, "kind": "run" | "sweep", "directory": str,
     "claims": [{"id", "name", "paper", "statistic", "value", "verdict", "detail"}]}

For a run, ``value`` is a dict of numbers (``null`` where undefined). For a sweep it is a dict
keyed by grid-point title, each holding, per number, ``{"mean", "sd", "n"}`` over the seeds, and
``"runs_holding"`` = "k/n".
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mjgoals.agent.predictor import COMPETENT
from mjgoals.analysis import data
from mjgoals.errors import UserError
from mjgoals.run.checkpoint import require_paper_agent
from mjgoals.run.rundir import RunDir, atomic_write, write_json

FORMAT = 1
FOCUS_WINDOW = 100_000  # claim 7: focusing is measured in the first 100k timesteps
N_PERMUTATIONS = 2000
ALPHA = 0.05
SWEEP_MAJORITY = 2.0 / 3.0  # a claim holds at a grid point if it holds in >= 2/3 of the runs

HOLDS, FAILS, NA = "holds", "does not hold", "not measurable"


@dataclass(frozen=True)
class Claim:
    id: int
    name: str
    paper: str
    statistic: str


CLAIMS = (
    Claim(
        1,
        "convergence",
        "All goals reach maximum competence, and at that point learning halts (Fig. 6).",
        "converged = every goal ends with psi >= 0.9 (summary.json); learning halted = the "
        "readout did not change in the run's last trial",
    ),
    Claim(
        2,
        "competence per success",
        "Competence approaches 100% after ~100 successes; trial duration keeps decreasing "
        "beyond 200 successful trials (Figs. 8-9).",
        "mean over goals of psi at a goal's 10th and 100th success; OLS slope of duration vs "
        "age over successful trials of age >= 200",
    ),
    Claim(
        3,
        "duration vs goal age",
        "Mean trial duration decreases with goal age; short durations occur at high "
        "competence (Figs. 8-9).",
        "OLS fit duration = a + b ln(1 + age) over successful trials up to T_learnt + 50k; "
        "Spearman rho of psi vs duration",
    ),
    Claim(
        4,
        "uniform selection after convergence",
        "After convergence goals are selected about uniformly at random.",
        "chi-square of the selection counts of the trials after the convergence timestep "
        "against uniform (N - 1 dof)",
    ),
    Claim(
        5,
        "goals cover the body",
        "The goals jointly cover the whole body space (Fig. 3A).",
        "share of the 30 sensors whose largest per-goal mean touch at matches (Fig. 3A "
        "window) exceeds the touch threshold",
    ),
    Claim(
        6,
        "touch profile",
        "The chest is touched most, the body around 0.28 and 0.72 least, with peaks at the "
        "hands (Fig. 3B).",
        "Fig. 3B curve (mean over goals of the per-goal mean touch at matches): most-touched "
        "sensor, per-arm least-touched positions, hand sensors vs their neighbours",
    ),
    Claim(
        7,
        "focusing",
        "After a goal's first match the system keeps selecting it for a while; with "
        "tau_xi = 1 focusing disappears and the system does not converge (Fig. 5, §3.2).",
        "mean run length of same-goal selections in the first 100k timesteps vs chance "
        "1 / (1 - sum p_k^2), with a shuffle test; convergence for tau_xi = 1",
    ),
    Claim(
        8,
        "goal formation ring first",
        "Goals appear, are sometimes deleted and re-formed, tending to form from the outer "
        "ring of the map inward (Fig. 7).",
        "P(a ring goal is learnt (psi >= 0.9) before an inner goal) vs 0.5, label-shuffle "
        "test; number of falls of a learnt goal below psi 0.9",
    ),
    Claim(
        9,
        "easy before hard",
        "In the first 10k-timestep windows the touch profile at matches follows the "
        "random-behaviour profile, and departs from it later (Fig. 10).",
        "Pearson r of the match profile of timesteps 1-10,000 with the random profile, "
        "against its r with the final (Fig. 3B) match profile",
    ),
    Claim(
        10,
        "uneven density",
        "With uneven sensor density the activation curve shifts toward the dense region "
        "(Figs. 11-12).",
        "centre of the Fig. 3B curve along the body minus the centre of a flat curve on the "
        "same sensors (> 0: toward the dense right part)",
    ),
    Claim(
        11,
        "grid organisation",
        "One diagonal of the goal map goes from chest + one arm to both arms, the other "
        "from left to right (Fig. 4).",
        "Spearman rho of each unit's receptive-field centre (left-right) and width with the "
        "two map diagonals (row + col, row - col) of the final SOM",
    ),
)


# ----------------------------------------------------------------------------- helpers
@dataclass
class Result:
    """One claim on one run: numbers, verdict (True / False / None = not measurable), detail."""

    value: dict[str, Any]
    ok: bool | None
    detail: str
    failures: tuple[str, ...] = ()  # the parts of the claim that failed (claims 2, 6, 7)


def _f(x) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _chest_and_arms(layout: str, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sensor indices of the chest (the torso, normalised position in [3/8, 5/8]) and of the
    left and right arms' upper and middle links ([1/8, 3/8) and (5/8, 7/8]; the distal links
    carry the hands and are left to the hand-peak test)."""
    pos = data.sensor_positions(layout, n)
    eps = 1e-9
    chest = np.flatnonzero((pos >= 3 / 8 - eps) & (pos <= 5 / 8 + eps))
    left = np.flatnonzero((pos >= 1 / 8 - eps) & (pos < 3 / 8 - eps))
    right = np.flatnonzero((pos > 5 / 8 + eps) & (pos <= 7 / 8 + eps))
    return chest, left, right


def _is_line(run: data.RunData) -> bool:
    """Whether the run's body has a sensor line (the planar body): the claims about positions
    along the body (5's peak span, 6, 10, 11) are measured on it only."""
    from mjgoals.body import LineDrawing

    return isinstance(run.body, LineDrawing)


def _no_line(run: data.RunData) -> str:
    return (
        f"the {run.body.name} body has no sensor line (the claim is about positions along "
        "the planar body)"
    )


def _part_means(run: data.RunData, curve: np.ndarray) -> list[tuple[str, float]]:
    """(part, mean activation of its taxels in ``curve`` (n,)) for every body part, most
    touched first."""
    parts = np.asarray(run.body.sensor_parts)
    means = [
        (name, float(curve[parts == k].mean()))
        for k, name in enumerate(run.body.body_parts)
        if (parts == k).any()
    ]
    return sorted(means, key=lambda kv: -kv[1])


def _t_learnt(run: data.RunData) -> int:
    return data.plateau(run.matches, run.n_goals, run.last_timestep)["t_learnt"]


def _final_curve(run: data.RunData) -> tuple[np.ndarray, int]:
    means, _ = data.sensors_at_matches(run, *data.sensors_window(_t_learnt(run)))
    curve, _, n_goals = data.over_goals(means)
    return curve, n_goals


def _converged(run: data.RunData) -> tuple[bool | None, int | None]:
    s = run.summary
    if s is None:
        return None, None
    conv = bool(s.get("converged"))
    t = s.get("converged_timestep") if conv else None
    return conv, (int(t) if t is not None else None)


def _ols(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Slope and its standard error of y = a + b x."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    xc = x - x.mean()
    sxx = float(xc @ xc)
    b = float(xc @ (y - y.mean())) / sxx
    resid = y - y.mean() - b * xc
    se = math.sqrt(float(resid @ resid) / max(len(x) - 2, 1) / sxx)
    return b, se


def _learnt_timesteps(run: data.RunData) -> np.ndarray:
    """(N,) first trial-end timestep at which each goal's psi (after the update) >= 0.9;
    nan if never."""
    t = run.trials
    out = np.full(run.n_goals, np.nan)
    ok = (t["goal"] >= 0) & (t["psi"] >= COMPETENT)
    for k in range(run.n_goals):
        idx = np.flatnonzero(ok & (t["goal"] == k))
        if idx.size:
            out[k] = t["end_timestep"][idx[0]]
    return out


def ring_mask(side: int) -> np.ndarray:
    """(side*side,) bool: unit k = (k // side, k % side) lies on the border of the map."""
    r, c = np.divmod(np.arange(side * side), side)
    return (r == 0) | (c == 0) | (r == side - 1) | (c == side - 1)


def ring_first_probability(learnt: np.ndarray, ring: np.ndarray) -> float | None:
    """P(t_ring < t_inner) over all (ring, inner) pairs of learnt goals, ties count 1/2."""
    have = ~np.isnan(learnt)
    a, b = learnt[have & ring], learnt[have & ~ring]
    if a.size == 0 or b.size == 0:
        return None
    diff = a[:, None] - b[None, :]
    return float(((diff < 0) + 0.5 * (diff == 0)).mean())


def mean_run_length(goals: np.ndarray) -> float:
    """Number of selections / number of maximal runs of the same goal."""
    if goals.size == 0:
        return float("nan")
    return goals.size / (1 + int(np.count_nonzero(goals[1:] != goals[:-1])))


# ----------------------------------------------------------------------------- the claims
def claim1(run: data.RunData, ctx: dict) -> Result:
    conv, t_conv = _converged(run)
    if conv is None or run.trials["trial"].size == 0:
        return Result({}, None, "no summary.json or no trials")
    frozen = bool(run.trials["readout_change"][-1] == 0.0)
    psi = np.asarray(run.summary.get("competence", []), float)
    value = {
        "converged": int(conv),
        "convergence_timestep": t_conv,
        "final_min_psi": _f(psi.min()) if psi.size else None,
        "readout_frozen": int(frozen),
        "trials": int(run.trials["trial"].size),
    }
    detail = (
        f"{'converged' if conv else 'not converged'} "
        f"(min final psi {value['final_min_psi']}); readout "
        f"{'frozen' if frozen else 'still learning'} in the last trial"
    )
    return Result(value, conv and frozen, detail)


def claim2(run: data.RunData, ctx: dict) -> Result:
    succ = data.successful_trials(run, np.iinfo(np.int64).max)
    age, psi, dur, goal = succ["age"], succ["psi"], succ["duration"], succ["goal"]
    value: dict[str, Any] = {}
    parts = []
    for a in (10, 100):
        sel = age == a
        value[f"psi_at_success_{a}"] = _f(psi[sel].mean()) if np.unique(goal[sel]).size else None
        value[f"goals_reaching_{a}"] = int(np.unique(goal[sel]).size)
    ok_a = None
    if value["goals_reaching_100"] >= 5:
        ok_a = value["psi_at_success_100"] >= COMPETENT
        parts.append(f"mean psi at the 100th success {value['psi_at_success_100']:.3f}")
    else:
        parts.append(f"only {value['goals_reaching_100']} goals reach 100 successes")
    late = age >= 200
    ok_b = None
    value["slope_beyond_200"] = value["slope_beyond_200_se"] = None
    if late.sum() >= 100 and np.unique(goal[late]).size >= 5 and np.ptp(age[late]) > 0:
        b, se = _ols(age[late], dur[late])
        value["slope_beyond_200"], value["slope_beyond_200_se"] = b, se
        ok_b = b + 1.96 * se < 0
        parts.append(f"duration slope beyond 200 successes {b:.4f} +- {1.96 * se:.4f}")
    else:
        parts.append("too few successes of age >= 200 for the duration part")
    oks = [x for x in (ok_a, ok_b) if x is not None]
    failures = tuple(
        name
        for name, ok in (("psi at 100th success", ok_a), ("duration slope beyond 200", ok_b))
        if ok is False
    )
    return Result(value, (all(oks) if oks else None), "; ".join(parts), failures)


def claim3(run: data.RunData, ctx: dict) -> Result:
    from scipy import stats  # imported here: 0.7 s at CLI start-up

    succ = data.successful_trials(run, _t_learnt(run) + 50_000)
    if succ["age"].size < 20 or np.ptp(succ["age"]) == 0:
        return Result({}, None, "fewer than 20 successful trials")
    b, se = _ols(np.log1p(succ["age"]), succ["duration"])
    rho, p = stats.spearmanr(succ["psi"], succ["duration"])
    by_age = data.duration_by_age(succ)
    value = {
        "slope_ln_age": b,
        "slope_ln_age_se": se,
        "rho_psi_duration": _f(rho),
        "rho_p": _f(p),
        "duration_age_0": _f(by_age["mean_duration"][0]),
        "successful_trials": int(succ["age"].size),
    }
    ok = bool(b + 1.96 * se < 0 and rho < 0 and p < ALPHA)
    return Result(
        value,
        ok,
        f"duration = a + ({b:.2f} +- {1.96 * se:.2f}) ln(1 + age); "
        f"Spearman rho(psi, duration) = {rho:.3f} (p = {p:.2g})",
    )


def claim4(run: data.RunData, ctx: dict) -> Result:
    from scipy import stats  # imported here: 0.7 s at CLI start-up

    conv, t_conv = _converged(run)
    if not conv or t_conv is None:
        return Result({}, None, "the run did not converge")
    t = run.trials
    sel = (t["end_timestep"] > t_conv) & (t["goal"] >= 0)
    counts = np.bincount(t["goal"][sel], minlength=run.n_goals)
    n = int(counts.sum())
    if n / run.n_goals < 5:
        return Result({"trials": n}, None, f"only {n} trials after convergence")
    chi2, p = stats.chisquare(counts)
    value = {
        "trials": n,
        "chi2": _f(chi2),
        "dof": run.n_goals - 1,
        "p": _f(p),
        "min_count": int(counts.min()),
        "max_count": int(counts.max()),
    }
    ok = bool(p >= 0.01)
    return Result(value, ok, f"chi2 = {chi2:.1f} on {run.n_goals - 1} dof, p = {p:.3g}, n = {n}")


def claim5(run: data.RunData, ctx: dict) -> Result:
    means, counts = data.sensors_at_matches(run, *data.sensors_window(_t_learnt(run)))
    have = ~np.isnan(means).any(axis=1)
    if have.sum() < 2:
        return Result({}, None, "fewer than 2 goals with touches at matches")
    th = run.cfg.goal_generator.touch_threshold
    best = means[have].max(axis=0)
    covered = float((best > th).mean())
    peaks = np.unique(np.argmax(means[have], axis=1))
    value = {
        "coverage": covered,
        "goals": int(have.sum()),
        "distinct_peak_sensors": int(peaks.size),
    }
    uncovered = np.flatnonzero(best <= th)
    ok = covered >= 0.9
    if not _is_line(run):  # a skin: the parts the goals' peaks fall on, not a span
        parts = np.asarray(run.body.sensor_parts)
        peak_parts = sorted({run.body.body_parts[parts[i]] for i in peaks})
        value["peak_parts"] = len(peak_parts)
        return Result(
            value,
            ok,
            f"{covered:.0%} of {means.shape[1]} taxels covered by some goal "
            f"({uncovered.size} uncovered); the goals' peaks on {len(peak_parts)} of "
            f"{len(run.body.body_parts)} parts: {', '.join(peak_parts)}",
        )
    pos = data.sensor_positions(run.layout, means.shape[1])
    value["leftmost_peak"] = _f(pos[peaks].min())
    value["rightmost_peak"] = _f(pos[peaks].max())
    return Result(
        value,
        ok,
        f"{covered:.0%} of sensors covered by some goal; uncovered: "
        f"{uncovered.tolist() if uncovered.size else 'none'}; peaks span "
        f"{value['leftmost_peak']:.2f}-{value['rightmost_peak']:.2f}",
    )


def profile_shape(curve: np.ndarray, layout: str) -> dict[str, Any]:
    """Most-touched sensor, per-arm least-touched sensor and position, hand peaks."""
    n = curve.size
    chest, left, right = _chest_and_arms(layout, n)
    pos = data.sensor_positions(layout, n)
    lmin = int(left[np.argmin(curve[left])])
    rmin = int(right[np.argmin(curve[right])])
    top = int(np.argmax(curve))
    return {
        "most_touched_sensor": top,
        "most_touched_on_chest": int(top in set(chest.tolist())),
        "chest_over_mean": _f(curve[chest].mean() / curve.mean()) if curve.mean() > 0 else None,
        "left_min_sensor": lmin,
        "left_min_position": _f(pos[lmin]),
        "right_min_sensor": rmin,
        "right_min_position": _f(pos[rmin]),
        "hand_peaks": int(curve[0] > curve[1] and curve[-1] > curve[-2]),
    }


def _profile_failures(s: dict[str, Any]) -> list[str]:
    out = []
    if not s["most_touched_on_chest"]:
        out.append("chest most touched")
    if abs(s["left_min_position"] - 0.28) > 0.1 or abs(s["right_min_position"] - 0.72) > 0.1:
        out.append("arm minima near 0.28 / 0.72")
    if not s["hand_peaks"]:
        out.append("hand peaks")
    return out


def claim6(run: data.RunData, ctx: dict) -> Result:
    curve, n_goals = _final_curve(run)
    if n_goals == 0:
        return Result({}, None, "no touches at matches in the Fig. 3B window")
    if not _is_line(run):  # the chest-first question, asked of the skin's parts
        ranked = _part_means(run, curve)
        names = [p for p, _ in ranked]
        rank = names.index("chest") + 1 if "chest" in names else None
        value = {"most_touched_part": names[0], "chest_rank": rank, "parts": len(names)}
        return Result(
            value,
            None,
            f"{_no_line(run)}; at matches the most touched part is {names[0]}"
            + (f", the chest ranks {rank} of {len(names)}" if rank else ""),
        )
    s = profile_shape(curve, run.layout)
    detail = (
        f"at matches: most touched sensor {s['most_touched_sensor']}, arm minima at sensors "
        f"{s['left_min_sensor']} ({s['left_min_position']:.2f}) and {s['right_min_sensor']} "
        f"({s['right_min_position']:.2f}), hand peaks {'yes' if s['hand_peaks'] else 'no'}"
    )
    rp = ctx.get("random_profile")
    if rp is not None:
        r = profile_shape(rp, run.layout)
        s.update({f"random_{k}": v for k, v in r.items()})
        detail += (
            f"; random behaviour: most touched {r['most_touched_sensor']}, arm minima "
            f"{r['left_min_sensor']} and {r['right_min_sensor']}"
        )
    failing = _profile_failures(s)
    detail += f"; fails: {', '.join(failing)}" if failing else ""
    return Result(s, not failing, detail, tuple(failing))


def claim7(run: data.RunData, ctx: dict) -> Result:
    t = run.trials
    sel = (t["end_timestep"] <= FOCUS_WINDOW) & (t["goal"] >= 0)
    g = t["goal"][sel]
    tau = float(run.cfg.predictor.tau_xi)
    conv, _ = _converged(run)
    if g.size < 20:
        return Result({"tau_xi": tau}, None, f"only {g.size} selections in the first 100k")
    p = np.bincount(g, minlength=run.n_goals) / g.size
    chance = 1.0 / (1.0 - float(p @ p)) if p.max() < 1 else float("inf")
    obs = mean_run_length(g)
    rng = np.random.default_rng(0)
    shuffled = np.array([mean_run_length(rng.permutation(g)) for _ in range(N_PERMUTATIONS)])
    p_shuffle = float((1 + np.count_nonzero(shuffled >= obs)) / (N_PERMUTATIONS + 1))
    focusing = p_shuffle < ALPHA
    value = {
        "tau_xi": tau,
        "mean_run_length": obs,
        "chance_run_length": _f(chance),
        "ratio": _f(obs / chance),
        "p_shuffle": p_shuffle,
        "converged": None if conv is None else int(conv),
    }
    detail = (
        f"tau_xi = {tau:g}: mean run {obs:.2f} vs chance {chance:.2f} "
        f"(shuffle p = {p_shuffle:.3g}); {'converged' if conv else 'not converged'}"
    )
    if tau > 1:
        failures = () if focusing else ("no focusing",)
    else:
        failures = tuple(name for name, bad in (("focusing", focusing), ("converged", conv)) if bad)
    return Result(value, not failures, detail, failures)


def claim8(run: data.RunData, ctx: dict) -> Result:
    learnt = _learnt_timesteps(run)
    ring = ring_mask(run.grid_side)
    pr = ring_first_probability(learnt, ring)
    if pr is None:
        return Result({}, None, "no learnt goal on the ring or inside")
    rng = np.random.default_rng(0)
    perm = []
    for _ in range(N_PERMUTATIONS):
        v = ring_first_probability(learnt, rng.permutation(ring))
        perm.append(0.5 if v is None else v)
    p_shuffle = float((1 + np.count_nonzero(np.array(perm) >= pr)) / (N_PERMUTATIONS + 1))
    # falls of a learnt goal: psi (after update, selected goal) from >= 0.9 to < 0.9
    t = run.trials
    falls = 0
    for k in range(run.n_goals):
        v = t["psi"][t["goal"] == k] >= COMPETENT
        falls += int(np.count_nonzero(v[:-1] & ~v[1:]))
    value = {
        "p_ring_first": pr,
        "p_shuffle": p_shuffle,
        "learnt_goals": int((~np.isnan(learnt)).sum()),
        "falls_below_0.9": falls,
    }
    ok = bool(pr > 0.5 and p_shuffle < ALPHA and falls > 0)
    return Result(
        value,
        ok,
        f"P(ring before inner) = {pr:.3f} (shuffle p = {p_shuffle:.3g}); "
        f"{falls} falls of learnt goals below 0.9",
    )


def _pearson(a: np.ndarray, b: np.ndarray) -> float | None:
    if np.ptp(a) == 0 or np.ptp(b) == 0:
        return None
    return float(np.corrcoef(a, b)[0, 1])


def claim9(run: data.RunData, ctx: dict) -> Result:
    rp = ctx.get("random_profile")
    if rp is None:
        return Result({}, None, ctx.get("random_note", "no --random-run given"))
    windows = data.history_windows(run)
    curves = []
    for _, _, means, _ in windows:
        curve, _, n = data.over_goals(means)
        curves.append(curve if n >= 3 else None)
    rs = [None if c is None else _pearson(c, rp) for c in curves]
    final, n_final = _final_curve(run)
    r_final = _pearson(final, rp) if n_final >= 3 else None
    first = curves[0]
    r_ff = _pearson(first, final) if first is not None and n_final >= 3 else None
    value = {
        "r_first_window": rs[0],
        "r_first_vs_final": r_ff,
        "r_final": r_final,
        "r_windows": rs,
    }
    if rs[0] is None or r_ff is None:
        return Result(value, None, "fewer than 3 goals with touches in a window")
    # both correlations share the (noisy) early curve, so its noise does not favour either
    ok = rs[0] > r_ff
    return Result(
        value,
        ok,
        f"matches 1-10k vs random r = {rs[0]:.3f}, vs the final profile r = {r_ff:.3f}; "
        f"final vs random r = {r_final:.3f}",
    )


def claim10(run: data.RunData, ctx: dict) -> Result:
    if not _is_line(run):
        return Result({}, None, _no_line(run))
    if run.layout == "uniform":
        return Result({}, None, "uniform sensor layout (needs body.sensor_layout = uneven)")
    curve, n = _final_curve(run)
    if n == 0 or curve.sum() <= 0:
        return Result({}, None, "no touches at matches in the Fig. 3B window")
    pos = data.sensor_positions(run.layout, curve.size)
    com = float(pos @ curve / curve.sum())
    flat = float(pos.mean())
    value = {"centre": com, "flat_centre": flat, "shift": com - flat}
    return Result(value, com - flat > 0, f"{run.layout}: centre {com:.3f} vs flat {flat:.3f}")


def rf_centres_widths(weights: np.ndarray, rows: int, cols: int) -> tuple[np.ndarray, ...]:
    """Per unit of (N, rows*cols) SOM weights: centre and width (sd) of the weight profile
    along the retina's sensor (column) axis, in [0, 1] (0 = left hand, 1 = right hand)."""
    prof = np.clip(weights.reshape(-1, rows, cols), 0, None).sum(axis=1)
    x = np.arange(cols) / (cols - 1)
    tot = prof.sum(axis=1)
    tot = np.where(tot > 0, tot, np.nan)
    centre = prof @ x / tot
    width = np.sqrt(prof @ (x**2) / tot - centre**2)
    return centre, width


def claim11(run: data.RunData, ctx: dict) -> Result:
    from scipy import stats  # imported here: 0.7 s at CLI start-up

    if not _is_line(run):
        return Result({}, None, _no_line(run))
    snap = run.snapshots
    if snap["trial"].size == 0:
        return Result({}, None, "no snapshot")
    gg = run.cfg.goal_generator
    centre, width = rf_centres_widths(
        np.asarray(snap["som_weights"][-1], float), gg.retina_rows, gg.retina_cols
    )
    side = run.grid_side
    r, c = np.divmod(np.arange(side * side), side)
    diags = {"row+col": r + c, "row-col": r - c}
    res = {}
    for name, d in diags.items():
        res[name] = (stats.spearmanr(centre, d), stats.spearmanr(width, d))
    # the position diagonal is the one that orders the centres best; widths use the other
    pos_d = max(diags, key=lambda k: abs(res[k][0][0]))
    wid_d = "row-col" if pos_d == "row+col" else "row+col"
    rho_pos, p_pos = res[pos_d][0]
    rho_wid, p_wid = res[wid_d][1]
    # the map's orientation is arbitrary, so only the size of a correlation matters
    value = {
        "centre_diagonal": pos_d,
        "rho_centre": _f(abs(rho_pos)),
        "p_centre": _f(p_pos),
        "rho_width_other_diagonal": _f(abs(rho_wid)),
        "p_width": _f(p_wid),
        "rho_centre_row": _f(abs(stats.spearmanr(centre, r)[0])),
        "rho_centre_col": _f(abs(stats.spearmanr(centre, c)[0])),
    }
    ok = bool(p_pos < ALPHA and p_wid < ALPHA)
    return Result(
        value,
        ok,
        f"centres along {pos_d}: |rho| {abs(rho_pos):.2f} (p {p_pos:.2g}); widths along "
        f"{wid_d}: |rho| {abs(rho_wid):.2f} (p {p_wid:.2g})",
    )


CLAIM_FUNCS: dict[int, Callable[[data.RunData, dict], Result]] = {
    1: claim1,
    2: claim2,
    3: claim3,
    4: claim4,
    5: claim5,
    6: claim6,
    7: claim7,
    8: claim8,
    9: claim9,
    10: claim10,
    11: claim11,
}


# ----------------------------------------------------------------------------- reports
def _verdict(ok: bool | None) -> str:
    return NA if ok is None else (HOLDS if ok else FAILS)


def random_reference(
    path: Path | None, layout: str | None = None, *, body: Any = None
) -> tuple[np.ndarray | None, str]:
    """The random-behaviour touch profile (n,) of a ``mjgoals run --random`` directory
    (mean activation per sensor over touched steps, the Fig. 3B reference), and a note.
    ``body``: the run's body (None: not checked); a random run of another body gives None."""
    if path is None:
        return None, "no random-behaviour run given (--random-run)"
    rd = RunDir(Path(path))
    if not rd.has("random_touch.npz"):
        raise UserError(f"{path} is not a random-behaviour run (no random_touch.npz)")
    if body is not None:
        rb = rd.body()
        if rb.name != body.name or rb.n_sensors != body.n_sensors:
            return None, f"the random run is of the {rb.name} body, not {body.name}"
    cfg = rd.config()
    if layout is not None and cfg.body.sensor_layout != layout:
        return None, f"the random run's sensor layout is {cfg.body.sensor_layout}, not {layout}"
    prof = data.random_profile(rd.random_touch())["mean_when_touched"]
    return np.asarray(prof, float), f"random run {path}"


def report_run(path: Path, *, random_run: Path | None = None) -> dict[str, Any]:
    """The report of one run directory (the JSON document)."""
    run = _load_learning_run(Path(path))
    prof, note = random_reference(random_run, run.layout, body=run.body)
    ctx = {"random_profile": prof, "random_note": note}
    claims = []
    for c in CLAIMS:
        r = CLAIM_FUNCS[c.id](run, ctx)
        claims.append(_entry(c, r.value, _verdict(r.ok), r.detail))
    return {"format": FORMAT, "kind": "run", "directory": str(path), "claims": claims}


def _entry(c: Claim, value, verdict: str, detail: str) -> dict[str, Any]:
    return {
        "id": c.id,
        "name": c.name,
        "paper": c.paper,
        "statistic": c.statistic,
        "value": value,
        "verdict": verdict,
        "detail": detail,
    }


def _load_learning_run(path: Path) -> data.RunData:
    run = data.load_run(path)
    if run.cfg.run.random:
        raise UserError(f"{path} is a random-behaviour run; pass it as --random-run")
    return run


def _summarise(results: list[Result]) -> dict[str, Any]:
    """Per numeric key: mean, sd (ddof 1) and n over the runs; runs_holding = k/n."""
    out: dict[str, Any] = {}
    keys: list[str] = []
    for r in results:
        keys += [k for k in r.value if k not in keys]
    for k in keys:
        vals = [r.value.get(k) for r in results]
        nums = [float(v) for v in vals if isinstance(v, int | float) and not isinstance(v, bool)]
        if nums:
            a = np.array(nums)
            out[k] = {
                "mean": float(a.mean()),
                "sd": float(a.std(ddof=1)) if a.size > 1 else 0.0,
                "n": int(a.size),
            }
        elif any(v is not None for v in vals) and not any(isinstance(v, list) for v in vals):
            out[k] = sorted({str(v) for v in vals if v is not None})
    measured = [r.ok for r in results if r.ok is not None]
    out["runs_holding"] = f"{sum(measured)}/{len(measured)}"
    return out


def _point_ok(results: list[Result]) -> bool | None:
    measured = [r.ok for r in results if r.ok is not None]
    if not measured:
        return None
    return sum(measured) >= SWEEP_MAJORITY * len(measured)


def report_sweep(path: Path, *, random_run: Path | None = None) -> dict[str, Any]:
    """The report of a sweep directory: every claim at every grid point over its seeds."""
    from mjgoals.sweep import read_spec

    path = Path(path)
    spec = read_spec(path)
    points = {int(p["index"]): p for p in spec.get("points", [])}
    by_point, skipped = _finished_runs(path, spec, points)
    if not any(by_point.values()):
        raise UserError(f"{path}: no finished run in the sweep yet")
    by_point = {i: runs for i, runs in by_point.items() if runs}
    grid = _SweepGrid(
        per=_results_by_point(by_point, random_run),
        layout={i: runs[0].layout for i, runs in by_point.items()},
        tau={i: float(runs[0].cfg.predictor.tau_xi) for i, runs in by_point.items()},
        title={i: str(points.get(i, {}).get("title", f"point {i}")) for i in by_point},
    )
    claims = [_sweep_claim(c, grid, random_run=random_run) for c in CLAIMS]
    doc = {"format": FORMAT, "kind": "sweep", "directory": str(path), "claims": claims}
    if skipped:
        doc["skipped_runs"] = skipped
    return doc


@dataclass(frozen=True)
class _SweepGrid:
    """A sweep's grid points that have finished runs, each by its index: the claims' results
    per run (``per[i][claim id]``), sensor layout, tau_xi and title."""

    per: dict[int, dict[int, list[Result]]]
    layout: dict[int, str]
    tau: dict[int, float]
    title: dict[int, str]


def _finished_runs(
    path: Path, spec: dict[str, Any], points: dict[int, Any]
) -> tuple[dict[int, list[data.RunData]], list[str]]:
    """The sweep's finished runs (those with a summary.json) by grid point index (every point
    of ``points`` present, maybe empty), and the names of the unfinished ones."""
    by_point: dict[int, list[data.RunData]] = {i: [] for i in points}
    skipped = []
    for r in spec.get("runs", []):
        d = path / "runs" / str(r["name"])
        if not (d / "summary.json").is_file():
            skipped.append(str(r["name"]))
            continue
        by_point.setdefault(int(r["point"]), []).append(_load_learning_run(d))
    return by_point, skipped


def _results_by_point(
    by_point: dict[int, list[data.RunData]], random_run: Path | None
) -> dict[int, dict[int, list[Result]]]:
    """Every claim's result for every run, by grid point and claim id; the touch-profile
    claims compare with the random run of the point's sensor layout."""
    layouts = {i: runs[0].layout for i, runs in by_point.items()}
    refs = {lay: random_reference(random_run, lay) for lay in set(layouts.values())}
    per = {}
    for i, runs in by_point.items():
        prof, note = refs[layouts[i]]
        ctx = {"random_profile": prof, "random_note": note}
        per[i] = {c.id: [CLAIM_FUNCS[c.id](run, ctx) for run in runs] for c in CLAIMS}
    return per


def _points_used(claim_id: int, grid: _SweepGrid) -> list[int]:
    """The grid points a claim's sweep verdict rests on (docs/report.md#sweep-verdicts): every
    point for claim 7 (it compares tau_xi values), the uneven layouts with tau_xi > 1 for
    claim 10, and otherwise the paper's setting (uniform layout, tau_xi > 1) or, if no point
    has it, every point."""
    if claim_id == 7:
        return list(grid.per)
    if claim_id == 10:
        return [i for i in grid.per if grid.layout[i] != "uniform" and grid.tau[i] > 1]
    paper = [i for i in grid.per if grid.tau[i] > 1 and grid.layout[i] == "uniform"]
    return paper or list(grid.per)


def _failure_text(results: list[Result]) -> str:
    """How often each named failure occurred over a point's runs, ", failing: a 1/2, b 2/2",
    or "" if none."""
    tally: dict[str, int] = {}
    for r in results:
        for f in r.failures:
            tally[f] = tally.get(f, 0) + 1
    if not tally:
        return ""
    n = len(results)
    return ", failing: " + ", ".join(f"{k} {v}/{n}" for k, v in tally.items())


def _sweep_claim(c: Claim, grid: _SweepGrid, *, random_run: Path | None) -> dict[str, Any]:
    """One claim's entry of the sweep report: its summary at every point, and a verdict that
    holds if it holds at every point it rests on (:func:`_points_used`) that measured it."""
    results = {i: grid.per[i][c.id] for i in grid.per}
    value = {grid.title[i]: _summarise(results[i]) for i in grid.per}
    pooled = _ring_first_pooled if c.id == 8 else _point_ok
    oks = {i: pooled(results[i]) for i in grid.per}
    used = _points_used(c.id, grid)
    measured = [oks[i] for i in used if oks[i] is not None]
    ok = None if not measured else all(measured)
    parts = [
        f"{grid.title[i]}: {_verdict(oks[i])} ({value[grid.title[i]]['runs_holding']} runs)"
        + _failure_text(results[i])
        for i in used
    ]
    detail = "; ".join(parts) if parts else "no grid point this claim applies to"
    return _entry(c, value, _verdict(ok), detail + _sweep_caveats(c.id, grid, random_run))


def _sweep_caveats(claim_id: int, grid: _SweepGrid, random_run: Path | None) -> str:
    """What a claim's sweep verdict could not measure, "; ..." each, or ""."""
    text = ""
    if claim_id == 7 and not any(grid.tau[i] == 1 for i in grid.per):
        text += "; the tau_xi = 1 part is not measurable (no tau_xi = 1 grid point)"
    if claim_id in (6, 9) and random_run is None:
        text += "; no --random-run given"
    return text


def _ring_first_pooled(results: list[Result]) -> bool | None:
    """Sweep rule of claim 8: mean P(ring first) over seeds > 0.5 by a one-sample t-test
    (p < 0.05), and falls below 0.9 seen in some run."""
    from scipy import stats  # imported here: 0.7 s at CLI start-up

    ps = [r.value["p_ring_first"] for r in results if r.ok is not None]
    if len(ps) < 3:
        return _point_ok(results)
    t, p = stats.ttest_1samp(ps, 0.5)
    falls = sum(r.value["falls_below_0.9"] for r in results if r.ok is not None)
    return bool(np.mean(ps) > 0.5 and p / 2 < ALPHA and t > 0 and falls > 0)


# ----------------------------------------------------------------------------- markdown
def _fmt_value(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, dict) and "mean" in v:
        return f"{v['mean']:.3g} ± {v['sd']:.2g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt_value(x) for x in v) + "]"
    return str(v)


HEADLINE = {
    1: ("converged",),
    2: ("psi_at_success_10", "psi_at_success_100"),
    3: ("slope_ln_age", "rho_psi_duration"),
    4: ("chi2", "p"),
    5: ("coverage",),
    6: ("most_touched_sensor", "left_min_sensor", "right_min_sensor"),
    7: ("mean_run_length", "chance_run_length"),
    8: ("p_ring_first", "falls_below_0.9"),
    9: ("r_first_window", "r_first_vs_final"),
    10: ("shift",),
    11: ("rho_centre", "rho_width_other_diagonal"),
}


def _short(claim: dict[str, Any], kind: str) -> str:
    keys = HEADLINE[claim["id"]]
    v = claim["value"]
    if not v:
        return "-"
    if kind == "run":
        return ", ".join(f"{k} {_fmt_value(v.get(k))}" for k in keys if k in v) or "-"
    parts = []
    for point, pv in v.items():
        inner = ", ".join(f"{k} {_fmt_value(pv.get(k))}" for k in keys if k in pv)
        parts.append(f"{point}: {inner}" if inner else f"{point}: -")
    return "<br>".join(parts)


def to_markdown(doc: dict[str, Any]) -> str:
    lines = [
        f"# Reproduction report: {doc['directory']}",
        "",
        f"Kind: {doc['kind']}. Statistics and verdict rules: docs/report.md. Values for a "
        "sweep are mean ± sd over the seeds of each grid point.",
        "",
        "| # | claim | value | verdict |",
        "|---|---|---|---|",
    ]
    for c in doc["claims"]:
        lines.append(f"| {c['id']} | {c['name']} | {_short(c, doc['kind'])} | {c['verdict']} |")
    lines.append("")
    for c in doc["claims"]:
        lines += [
            f"## {c['id']}. {c['name']}: {c['verdict']}",
            "",
            f"- Paper: {c['paper']}",
            f"- Statistic: {c['statistic']}",
            f"- Detail: {c['detail']}",
            "",
        ]
    if doc.get("skipped_runs"):
        lines.append(f"Unfinished runs left out: {', '.join(doc['skipped_runs'])}")
    return "\n".join(lines) + "\n"


def _plain(x: Any) -> Any:
    """Plain JSON: numpy scalars to Python, non-finite floats to None, tuples to lists."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    if isinstance(x, bool | np.bool_):
        return bool(x)
    if isinstance(x, int | np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(x) else None
    return x


def write_report(path: Path, *, random_run: Path | None = None) -> dict[str, Any]:
    """Compute the report of a run or sweep directory and write report.md and report.json."""
    path = Path(path)
    if not path.is_dir():
        raise UserError(f"not a directory: {path}")
    if (path / "sweep_spec.json").is_file():
        doc = report_sweep(path, random_run=random_run)
    elif (path / "config.toml").is_file():
        require_paper_agent(path, command="report")
        doc = report_run(path, random_run=random_run)
    else:
        raise UserError(
            f"{path} is neither a run directory (config.toml) nor a sweep directory "
            "(sweep_spec.json)"
        )
    doc = _plain(doc)
    write_json(path / "report.json", doc)
    md = to_markdown(doc)
    atomic_write(path / "report.md", lambda fh: fh.write(md))
    return doc


def register(sub) -> None:
    p = sub.add_parser(
        "report",
        help="check the paper's claims against a run's or a sweep's logs",
        description="For each checkable claim of the paper, compute its statistic from the "
        "logs of DIR (a run or a sweep directory) and give a verdict; writes DIR/report.md "
        "and DIR/report.json (statistics defined in docs/report.md).",
    )
    p.add_argument("dir", metavar="DIR", type=Path, help="run directory or sweep directory")
    p.add_argument(
        "--random-run",
        metavar="RDIR",
        type=Path,
        default=None,
        help="random-behaviour run (`mjgoals run --random`) for the touch-profile claims "
        "(6, 9); without it claim 9 is not measurable",
    )
    p.set_defaults(func=_cmd_report)


def _cmd_report(args: argparse.Namespace) -> int:
    doc = write_report(args.dir, random_run=args.random_run)
    for c in doc["claims"]:
        print(f"{c['id']:>2} {c['name']:<38} {c['verdict']}")
    print(f"report: {Path(args.dir) / 'report.md'}, {Path(args.dir) / 'report.json'}")
    return 0
