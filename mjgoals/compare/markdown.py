"""The comparison's Markdown summary and text table, generated from ``compare.json``'s content:
every sentence is computed from the numbers, none is written in advance. The paragraph claims a
difference between two agents only where the paired tests support it (a Holm-adjusted p below
α and a bootstrap interval of the paired difference that excludes 0,
:mod:`mjgoals.compare.stats`); every other pair is "not separated at n = ..." with its
numbers."""

from __future__ import annotations

import shlex
from typing import Any

from mjgoals.compare.aggregate import FIG_COVERAGE, FIG_SUCCESS, THRESHOLDS
from mjgoals.compare.factorial import EXPLORATION, FIG_FACTORIAL, RECALL
from mjgoals.compare.stats import MIN_SEEDS, NOT_SEPARATED, budget_metric, smallest_p
from mjgoals.sweep.aggregate import aligned_text


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.1f}%"


def _steps(v: Any) -> str:
    """A measured "timesteps to" level: the timestep, or "never" (measured, not reached)."""
    if v is None:
        return "never"
    return f"{int(v):,}"


def _cov(v: float | None, n: int | None) -> str:
    return "-" if v is None else f"{v:.1f}/{n}"


def table(data: dict[str, Any]) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the comparison table, as text."""
    header = [
        "agent",
        "seeds",
        "success at end (mean ± sd)",
        *(f"timesteps to {round(lv * 100)}%" for lv in THRESHOLDS),
        "coverage left",
        "coverage right",
    ]
    planned = len(data.get("seeds") or [])
    rows = []
    for agent in data["agents"]:
        a = data["per_agent"][agent]
        s = a["summary"]
        n_s = a["coverage"]["left"]["n_sensors"]
        if s["seeds"] == 0:
            rows.append([agent, f"0/{planned}", "-", "-", "-", "-", "-"])
            continue
        sd = s["final_success_sd"]
        success = _pct(s["final_success_mean"]) + ("" if sd is None else f" ± {_pct(sd)}")
        measured = s["final_success_mean"] is not None  # no benchmark (another body): "-"
        rows.append(
            [
                agent,
                f"{s['seeds']}/{planned}",
                success,
                *(
                    _steps(s[f"timesteps_to_{round(lv * 100)}"]) if measured else "-"
                    for lv in THRESHOLDS
                ),
                _cov(s["coverage_left_mean"], n_s),
                _cov(s["coverage_right_mean"], n_s),
            ]
        )
    return header, rows


def text_table(data: dict[str, Any]) -> str:
    """The table aligned for a terminal."""
    header, rows = table(data)
    return aligned_text(header, rows)


def findings(data: dict[str, Any]) -> str:
    """One paragraph of what the numbers say, computed from them."""
    per = data["per_agent"]
    done = [a for a in data["agents"] if per[a]["summary"]["seeds"] > 0]
    if not done:
        return (
            "No planned run is usable yet (finished, with its benchmark.csv and coverage.npz), "
            f"so there is nothing to compare (T = {data['timesteps']:,} timesteps)."
        )
    if all(per[a]["summary"]["final_success_mean"] is None for a in done):
        # a body without the benchmark (its target sets are the planar body's): coverage only
        name = (data.get("body") or {}).get("name", "this")
        return (
            f"After {data['timesteps']:,} timesteps ({data['mode']} mode), on the {name} body, "
            "which the self-touch benchmark's target sets (the planar body's) do not cover yet: "
            + _coverage_sentence(per, done, best=done[0])
        )
    order = sorted(done, key=lambda a: -per[a]["summary"]["final_success_mean"])
    parts = [_success_sentence(data, order)]
    parts += statistics_sentences(data)
    parts += _threshold_sentences(per, order, data["timesteps"])
    parts.append(_coverage_sentence(per, done, best=order[0]))
    n_failed = sum(len(per[a]["failed"]) for a in data["agents"])
    if n_failed:
        parts.append(
            f"{n_failed} planned run(s) are not in these numbers (not finished or unusable; "
            "see `failed` in compare.json)."
        )
    return " ".join(parts)


def _final(per: dict[str, Any], agent: str) -> float:
    return per[agent]["summary"]["final_success_mean"]


def _mean_sd_text(per: dict[str, Any], agent: str) -> str:
    """An agent's final success, "mean%" or "mean% ± sd%"."""
    sd = per[agent]["summary"]["final_success_sd"]
    return _pct(_final(per, agent)) + ("" if sd is None else f" ± {_pct(sd)}")


def _success_sentence(data: dict[str, Any], order: list[str]) -> str:
    """The final benchmark success of the best and the worst of the agents in ``order`` (best
    first), ties named together."""
    per, T = data["per_agent"], data["timesteps"]
    best, worst = order[0], order[-1]
    opening = f"After {T:,} timesteps ({data['mode']} mode), "
    if len(order) == 1:
        return (
            f"{opening}{best} reaches {_mean_sd_text(per, best)} of the benchmark targets "
            f"over {per[best]['summary']['seeds']} seed(s)."
        )
    top = [a for a in order if _final(per, a) == _final(per, best)]
    bottom = [a for a in order if _final(per, a) == _final(per, worst)]
    highest = (
        f"{best} has the highest benchmark success"
        if len(top) == 1
        else f"{', '.join(top)} share the highest benchmark success"
    )
    highest += " on average"
    return (
        f"{opening}{highest}, {_mean_sd_text(per, best)} of the targets (mean ± sd over "
        f"{per[best]['summary']['seeds']} seeds), and "
        + (worst if len(bottom) == 1 else ", ".join(bottom))
        + f" the lowest, {_mean_sd_text(per, worst)}."
    )


def _threshold_sentences(per: dict[str, Any], order: list[str], T: int) -> list[str]:
    """For each success level of ``THRESHOLDS``: which agents' seed-mean success reaches it,
    and the first; a level nobody reaches is said once (the higher ones are not repeated)."""
    sentences: list[str] = []
    for level in THRESHOLDS:
        key = f"timesteps_to_{round(level * 100)}"
        reached = [a for a in order if per[a]["summary"][key] is not None]
        if reached:
            first = min(reached, key=lambda a: per[a]["summary"][key])
            sentences.append(
                f"The seed-mean success reaches {round(level * 100)}% for "
                f"{', '.join(reached)}; first {first}, at {_steps(per[first]['summary'][key])} "
                "timesteps."
            )
        elif not (sentences and sentences[-1].startswith("No agent's")):
            sentences.append(
                f"No agent's seed-mean success reaches {round(level * 100)}% by {T:,} timesteps."
            )
    return sentences


def _coverage_sentence(per: dict[str, Any], done: list[str], *, best: str) -> str:
    """The widest and the narrowest coverage (left + right hand) of the agents ``done`` (ties:
    the first in ``done``), or the one coverage if all are equal; sensors counted on the best
    agent's body."""
    s = {a: per[a]["summary"] for a in done}
    cov = {a: s[a]["coverage_left_mean"] + s[a]["coverage_right_mean"] for a in done}
    n_s = per[best]["coverage"]["left"]["n_sensors"]
    most, fewest = max(done, key=lambda a: cov[a]), min(done, key=lambda a: cov[a])
    if len(done) > 1 and cov[most] != cov[fewest]:
        return (
            f"Coverage is widest for {most} (left hand {s[most]['coverage_left_mean']:.1f}, "
            f"right hand {s[most]['coverage_right_mean']:.1f} of {n_s} sensors) and narrowest "
            f"for {fewest} ({s[fewest]['coverage_left_mean']:.1f}, "
            f"{s[fewest]['coverage_right_mean']:.1f})."
        )
    return (
        f"Coverage: left hand {s[most]['coverage_left_mean']:.1f}, right hand "
        f"{s[most]['coverage_right_mean']:.1f} of {n_s} sensors"
        + (" for every agent." if len(done) > 1 else ".")
    )


def _seeds_text(n: int) -> str:
    return "1 seed" if n == 1 else f"{n} paired seeds"


def _failed_lines(data: dict[str, Any]) -> list[str]:
    failed = [(a, f) for a in data["agents"] for f in data["per_agent"][a]["failed"]]
    if not failed:
        return []
    lines = ["Runs not in these numbers:", ""]
    lines += [f"- `{f['name']}` ({a}, seed {f['seed']}): {f['error']}" for a, f in failed]
    return [*lines, ""]


def _speed_lines(data: dict[str, Any]) -> list[str]:
    parts = []
    for agent in data["agents"]:
        tps = data["per_agent"][agent]["timing"]["timesteps_per_second"]["mean"]
        if tps is not None:
            parts.append(f"{agent} {tps:,.0f}")
    if not parts:
        return []
    return [
        "Speed, timesteps/s per run as the runs measured it (mean over seeds; learning and "
        "the benchmark evaluations together, on whatever else the machine was doing): "
        + ", ".join(parts)
        + ".",
        "",
    ]


def _schedule_text(data: dict[str, Any]) -> str:
    """Where the runs evaluated the benchmark, in words: the schedule and its points."""
    points = next((a["timesteps"] for a in data["per_agent"].values()), None) or []
    at = ", ".join(f"{t:,}" for t in points)
    if data.get("schedule", "linear") == "log":
        return f"on a log schedule (1-2-5 per decade from 1,000 timesteps) at {at} timesteps"
    return f"{data['evaluations']} times along learning (linear) at {at} timesteps"


def markdown(data: dict[str, Any]) -> str:
    """The whole ``compare.md``."""
    header, rows = table(data)
    cmd = data.get("command")
    lines = [
        f"# Comparison: {', '.join(data['agents'])}",
        "",
        "Command:",
        "",
        "```",
        shlex.join(cmd) if cmd else "(not recorded)",
        "```",
        "",
        f"{_seeds_text(len(data.get('seeds') or []))} (base seed {data.get('base_seed')}), "
        f"{data['mode']} mode, {data['timesteps']:,} timesteps per run, benchmark evaluated "
        f"{_schedule_text(data)}. Success is the fraction of the benchmark's "
        "targets reached (docs/benchmark.md); coverage is the number of sensors each hand "
        "touched at least once during learning. Evaluation points: "
        f"{data['alignment']}.",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "|".join("---" if i == 0 else "---:" for i in range(len(header))) + "|",
        *("| " + " | ".join(r) + " |" for r in rows),
        "",
        findings(data),
        "",
        *statistics_table(data),
        *_failed_lines(data),
        *_speed_lines(data),
        f"![benchmark success against timesteps]({FIG_SUCCESS})",
        "",
        f"![coverage per hand on the body]({FIG_COVERAGE})",
        "",
        "Numbers: `compare.json` (per seed), `compare.csv` (this table).",
        "",
    ]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- statistics
_METRIC_NAMES = {
    "final_success": "final success",
    "auc_log_timesteps": "AUC on log10 timesteps",
}


def _metric_name(metric: str, st: dict[str, Any]) -> str:
    """A metric in words: the success at a budget names the evaluation point it is read at."""
    if metric in _METRIC_NAMES:
        return _METRIC_NAMES[metric]
    for b in st.get("budgets") or []:
        if metric == budget_metric(b["budget"]) and b["timestep"] is not None:
            at = f"{b['timestep']:,}"
            return f"success at {at} timesteps" + (
                "" if b["timestep"] == b["budget"] else f" (budget {b['budget']:,})"
            )
    return metric


def _is_success(metric: str) -> bool:
    return metric != "auc_log_timesteps"


def _p(v: float | None) -> str:
    if v is None:
        return "-"
    return f"{v:.2g}" if v < 0.001 else f"{v:.3f}"


def _diff(metric: str, v: float | None) -> str:
    """A difference: percentage points for success, a fraction of [0, 1] for the AUC."""
    if v is None:
        return "-"
    return f"{100 * v:+.1f} pp" if _is_success(metric) else f"{v:+.3f}"


def _diff_ci(metric: str, pair: dict[str, Any]) -> str:
    text = _diff(metric, pair["mean_difference"])
    ci = pair["ci95"]
    if ci is None:
        return text
    return f"{text} [{_diff(metric, ci[0])}, {_diff(metric, ci[1])}]"


#: the columns of one paired test, after a table's own leading (text) columns
TEST_COLUMNS = (
    "n",
    "mean difference [95% CI]",
    "Wilcoxon p",
    "permutation p",
    "test",
    "Holm p",
    "smallest Holm p",
    "verdict",
)


def _test_table_head(leading: list[str]) -> list[str]:
    """The header and alignment rows of a table of paired tests: ``leading`` text columns, then
    :data:`TEST_COLUMNS` (right-aligned numbers, the verdict left-aligned)."""
    header = [*leading, *TEST_COLUMNS]
    return [
        "| " + " | ".join(header) + " |",
        "|"
        + "|".join("---" if i < len(leading) else "---:" for i in range(len(header) - 1))
        + "|---|",
    ]


def _test_cells(metric: str, p: dict[str, Any]) -> list[str]:
    """One paired test's cells, in :data:`TEST_COLUMNS` order."""
    return [
        str(p["n"]),
        _diff_ci(metric, p),
        _p(p["wilcoxon_p"]),
        _p(p["permutation_p"]),
        p.get("test") or "-",
        _p(p["holm_p"]),
        _p(p["smallest_holm_p"]),
        p["verdict"],
    ]


def statistics_table(data: dict[str, Any]) -> list[str]:
    """compare.md's table of the pairwise tests (one row per metric and pair), and the table of
    each agent's AUC and success at the matched small budgets; [] without statistics."""
    st = data.get("statistics")
    if not st:
        return []
    lines = [
        f"Paired tests (α = {st['alpha']}): {st['tests']}.",
        "",
        *_test_table_head(["metric", "pair (a − b)"]),
    ]
    for metric, fam in st["comparisons"].items():
        for p in fam["pairs"]:
            row = [_metric_name(metric, st), f"{p['a']} − {p['b']}", *_test_cells(metric, p)]
            lines.append("| " + " | ".join(row) + " |")
    budgets = [b for b in st["budgets"] if b["timestep"] is not None]
    header = [
        "agent",
        "AUC on log10 timesteps [95% CI]",
        *(f"success at {b['timestep']:,} (≤ {b['budget']:,})" for b in budgets),
    ]
    span = st.get("auc_span")
    span_text = (
        f" (here {span['from']:,} to {span['to']:,} timesteps, {span['decades']:.2f} decades)"
        if span
        else " (here none: fewer than two evaluation points from 1,000 timesteps on)"
    )
    lines += [
        "",
        f"Success on a log-timestep axis: {st['auc']}{span_text}; and at matched small budgets "
        "(the last evaluation point at or below each budget; mean over seeds [bootstrap 95% "
        "CI]).",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "|".join("---" if i == 0 else "---:" for i in range(len(header))) + "|",
    ]
    for agent in data["agents"]:
        a = st["per_agent"][agent]
        auc = a["auc_log_timesteps"]
        cells = [agent, _value_ci(auc["mean"], auc["ci95"], pct=False)]
        by_budget = {b["budget"]: b for b in a["budgets"]}
        cells += [
            _value_ci(by_budget[b["budget"]]["mean"], by_budget[b["budget"]]["ci95"], pct=True)
            for b in budgets
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return [*lines, ""]


def _value_ci(v: float | None, ci: list[float] | None, *, pct: bool) -> str:
    if v is None:
        return "-"
    fmt = _pct if pct else (lambda x: f"{x:.3f}")
    return fmt(v) + ("" if ci is None else f" [{fmt(ci[0])}, {fmt(ci[1])}]")


def _pair_numbers(metric: str, p: dict[str, Any]) -> str:
    """A pair's numbers: its mean paired difference a − b with its interval, and its Holm p."""
    return f"{p['a']} − {p['b']} {_diff_ci(metric, p)}, Holm p = {_p(p['holm_p'])}"


def _few_seeds_sentence(st: dict[str, Any]) -> str | None:
    """That the comparison has fewer paired seeds than it should, with the smallest p they
    allow; None with enough."""
    ns = [p["n"] for fam in st["comparisons"].values() for p in fam["pairs"] if p["n"] > 0]
    if not ns:
        return None
    n = min(ns)
    if n >= MIN_SEEDS:
        return None
    return (
        f"Only n = {n} paired seed(s), too few for the paired tests (a comparison should have "
        f"{MIN_SEEDS}): the smallest two-sided p {n} seed(s) allow is {_p(smallest_p(n))}, "
        "before Holm's correction."
    )


def statistics_sentences(data: dict[str, Any]) -> list[str]:
    """What the paired tests support, per metric: each difference the tests support (the
    pair's verdict: Holm-adjusted p below α and a bootstrap 95 % interval of the paired
    difference that excludes 0), with its numbers; every other pair "not separated at n =
    ...", with its numbers; and, when n seeds cannot reach α in the family at all, the
    smallest Holm p they allow."""
    st = data.get("statistics")
    if not st:
        return []
    sentences = []
    few = _few_seeds_sentence(st)
    if few:
        sentences.append(few)
    alpha = st["alpha"]
    families = [fam for fam in st["comparisons"].values() if fam["family_size"]]
    if families:
        sizes = sorted({fam["family_size"] for fam in families})
        sentences.append(
            f"The paired tests (α = {alpha}, Holm over each metric's "
            f"{' to '.join(map(str, sizes))} pair(s)) claim a difference only where the Holm "
            "p is below α and the bootstrap 95% interval of the paired difference excludes 0."
        )
    for metric, fam in st["comparisons"].items():
        pairs = [p for p in fam["pairs"] if p["n"] > 0]
        if not pairs:
            continue
        name = _metric_name(metric, st)
        sentences.append(f"On the {name}: {verdict_clauses(metric, pairs, alpha=alpha)}.")
    return sentences


def verdict_clauses(metric: str, pairs: list[dict[str, Any]], *, alpha: float) -> str:
    """What the paired tests of ``pairs`` (records of :func:`mjgoals.compare.stats.
    paired_family`, each with n > 0) on ``metric`` support, as clauses: each supported
    difference (its verdict) with its numbers, then the other pairs "not separated at n =
    ..." with theirs; and, when the seeds cannot reach α in the family at all, the smallest
    Holm p they allow."""
    supported = [p for p in pairs if p["verdict"] != NOT_SEPARATED]
    clauses = [f"{p['verdict']} ({_pair_numbers(metric, p)})" for p in supported]
    by_n: dict[int, list[dict[str, Any]]] = {}
    for p in pairs:
        if p["verdict"] == NOT_SEPARATED:
            by_n.setdefault(p["n"], []).append(p)
    for n, group in sorted(by_n.items()):
        numbers = "; ".join(_pair_numbers(metric, p) for p in group)
        clauses.append(f"not separated at n = {n} ({numbers})")
    text = "; ".join(clauses)
    unreachable = [p for p in pairs if not p["can_reach_alpha"]]
    if unreachable:
        smallest = min(p["smallest_holm_p"] for p in unreachable)
        text += (
            f" (at n = {min(p['n'] for p in unreachable)} no pair can reach α = {alpha} in "
            f"this family: the smallest Holm p the seeds allow is {_p(smallest)})"
        )
    return text


# ----------------------------------------------------------------------------- factorial
def factorial_markdown(fact: dict[str, Any]) -> str:
    """The "Factorial" section of compare.md (docs/compare.md): one row per arm (its settings,
    its recall as matched, success at T: mean [bootstrap 95% CI] and per seed, the paired
    difference from the agent's own arm), then the factorial's paired tests as a table and a
    paragraph that claims only what they support, and the figure."""
    st = fact.get("statistics") or {}
    per_arm = st.get("per_arm") or {}
    lines = [
        "",
        "## Factorial: exploration x recall",
        "",
        fact["what"] + ".",
        "",
        "| arm | recall settings | recall (as matched) | success at T (mean [95% CI]) | per seed "
        "| paired difference from the agent's own recall (mean) |",
        "|---|---|---|---|---|---|",
    ]
    for name, a in fact["arms"].items():
        per = ", ".join(
            "-" if r.get("success_rate") is None else f"{r['success_rate']:.2f}" for r in a["runs"]
        )
        mean = "-" if a["mean"] is None else f"{a['mean']:.3f}"
        ci = ((per_arm.get(name) or {}).get("success") or {}).get("ci95")
        if a["mean"] is not None and ci is not None:
            mean += f" [{ci[0]:.3f}, {ci[1]:.3f}]"
        pd = a.get("paired_difference")
        diff = "" if pd is None or pd["mean"] is None else f"{pd['mean']:+.3f}"
        lines.append(
            f"| {name} | {', '.join(a['sets']) or 'its own'} | {a.get('recall_class', '-')} "
            f"| {mean} | {per} | {diff} |"
        )
    for note in fact["not_made"]:
        lines.append(f"\n- {note}")
    if st.get("comparisons"):
        lines += ["", *factorial_statistics_table(st), " ".join(factorial_sentences(st)), ""]
        lines += [f"![each arm's success at T, per seed, by agent]({FIG_FACTORIAL})"]
    return "\n".join(lines) + "\n"


def _comparison_text(p: dict[str, Any]) -> str:
    """A factorial comparison's kind in words."""
    if p["kind"] == RECALL:
        return f"recall, within {p['agent']}"
    return f"exploration, {p['agents'][0]} vs {p['agents'][1]}"


def factorial_statistics_table(st: dict[str, Any]) -> list[str]:
    """The factorial's paired tests as a Markdown table (one row per metric and comparison),
    preceded by the rule of matched recall and the tests in words."""
    lines = [
        f"Matched recall: {st['matched']}.",
        "",
        f"Paired tests of the arms (α = {st['alpha']}): {st['tests']}; the family: {st['family']}.",
        "",
        *_test_table_head(["metric", "comparison", "pair (a − b)", "recall"]),
    ]
    for metric, fam in st["comparisons"].items():
        for p in fam["pairs"]:
            row = [
                st["metrics"][metric],
                _comparison_text(p),
                f"{p['a']} − {p['b']}",
                p["recall"],
                *_test_cells(metric, p),
            ]
            lines.append("| " + " | ".join(row) + " |")
    return [*lines, ""]


def factorial_sentences(st: dict[str, Any]) -> list[str]:
    """What the factorial's paired tests support, computed from them: too few seeds said
    first (with the smallest p they allow); the rule once; per metric, the recall settings'
    effect within each agent and the exploration effect at matched recall, each supported
    difference with its numbers and every other comparison "not separated at n = ..." with
    its numbers; last, on the first metric, whether the tests support a recall effect, an
    exploration effect, both or neither."""
    alpha = st["alpha"]
    sentences = []
    few = _few_seeds_sentence(st)
    if few:
        sentences.append(few)
    sizes = sorted({f["family_size"] for f in st["comparisons"].values() if f["family_size"]})
    if not sizes:
        return [*sentences, "No arm has a paired seed with another: nothing is tested."]
    sentences.append(
        f"The factorial's paired tests (α = {alpha}, Holm over each metric's "
        f"{' to '.join(map(str, sizes))} comparison(s): every arm against its agent's own "
        "recall, and two agents' arms at matched recall) claim a difference only where the "
        "Holm p is below α and the bootstrap 95% interval of the paired difference excludes 0."
    )
    for metric, fam in st["comparisons"].items():
        pairs = [p for p in fam["pairs"] if p["n"] > 0]
        name = st["metrics"][metric]
        rec = [p for p in pairs if p["kind"] == RECALL]
        exp = [p for p in pairs if p["kind"] == EXPLORATION]
        if rec:
            sentences.append(
                f"On {name}, the recall setting within an agent (arm − the agent's own): "
                f"{verdict_clauses(metric, rec, alpha=alpha)}."
            )
        if exp:
            sentences.append(
                f"On {name}, exploration at matched recall (agent − agent, same recall): "
                f"{verdict_clauses(metric, exp, alpha=alpha)}."
            )
    if not any(p["kind"] == EXPLORATION for f in st["comparisons"].values() for p in f["pairs"]):
        sentences.append(
            "No two agents have arms at matched recall, so exploration is not compared with "
            "recall held equal."
        )
    sentences.append(_driver_sentence(st))
    return sentences


def _driver_sentence(st: dict[str, Any]) -> str:
    """On the first metric (all targets): whether the tests support an effect of recall
    (within an agent), of exploration (at matched recall), both or neither."""
    metric = next(iter(st["comparisons"]))
    pairs = [p for p in st["comparisons"][metric]["pairs"] if p["n"] > 0]
    name = st["metrics"][metric]
    n = min(p["n"] for p in pairs)
    rec = [p for p in pairs if p["kind"] == RECALL]
    exp = [p for p in pairs if p["kind"] == EXPLORATION]
    rec_s = [p["verdict"] for p in rec if p["verdict"] != NOT_SEPARATED]
    exp_s = [p["verdict"] for p in exp if p["verdict"] != NOT_SEPARATED]
    if not rec_s and not exp_s:
        return (
            f"So on {name} these tests (n = {n} paired seeds at least) separate no recall "
            "setting from its agent's own and no two agents at matched recall: they do not "
            "say whether exploration or recall drives a difference."
        )
    parts = []
    if rec_s:
        parts.append(f"the recall setting changes it ({', '.join(rec_s)})")
    if exp_s:
        parts.append(f"exploration changes it with recall held equal ({', '.join(exp_s)})")
    text = f"So on {name} the tests support that " + ", and that ".join(parts)
    if rec_s and not exp_s and exp:
        text += (
            "; no two agents are separated at matched recall (not separated, which is not "
            "evidence of equality)"
        )
    if exp_s and not rec_s and rec:
        text += "; no recall setting is separated from its agent's own"
    return text + "."


def factorial_summary_lines(fact: dict[str, Any]) -> list[str]:
    """The factorial's verdicts on its first metric as lines for the terminal: each supported
    difference with its Holm p, or that none is (with the n and the smallest Holm p)."""
    st = fact.get("statistics") or {}
    if not st.get("comparisons"):
        return []
    metric = next(iter(st["comparisons"]))
    pairs = [p for p in st["comparisons"][metric]["pairs"] if p["n"] > 0]
    name = st["metrics"][metric]
    supported = [p for p in pairs if p["verdict"] != NOT_SEPARATED]
    if supported:
        return [
            f"factorial, {name}: {p['verdict']} ({_comparison_text(p)}; "
            f"{_diff_ci(metric, p)}, Holm p = {_p(p['holm_p'])})"
            for p in supported
        ]
    if not pairs:
        return [f"factorial, {name}: nothing tested (no paired seeds)"]
    n = min(p["n"] for p in pairs)
    smallest = min(p["smallest_holm_p"] for p in pairs)
    return [
        f"factorial, {name}: no comparison separated at n = {n} ({len(pairs)} comparison(s); "
        f"the smallest Holm p these seeds allow is {_p(smallest)})"
    ]
