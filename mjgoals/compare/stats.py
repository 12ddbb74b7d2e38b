"""Statistics of a comparison (docs/compare.md, "Statistics"): paired tests between agents,
Holm's correction, bootstrap intervals, and success on a log-timestep axis.

Agents are paired by seed (seed ``i`` is the same run seed for every agent), so every test is
on the per-seed differences ``d = a - b`` of two agents over the seeds both finished:

* **Wilcoxon signed-rank** (``scipy.stats.wilcoxon``, two-sided). Zero differences are dropped
  (Wilcoxon's own rule) and counted; exact null distribution when no ``|d|`` are tied, the
  exact conditional (sign-flip) distribution of the rank statistic when some are tied and at
  most :data:`EXACT_RANKS_MAX` differences remain, else the normal approximation with tie
  correction.
* **Sign-flip permutation test** on the mean difference (two-sided): exact over all ``2**n``
  sign patterns for ``n <= EXACT_MAX``, else a seeded Monte Carlo of :data:`PERMUTATIONS`
  patterns, ``p = (1 + #{|mean*| >= |mean|}) / (1 + PERMUTATIONS)``.
* **The test of the verdict** is the one that is exact for the n: the Wilcoxon test up to
  :data:`EXACT_RANKS_MAX` non-zero differences (exact, or exact conditional on ties), beyond
  that the sign-flip test (its Monte Carlo p is a valid permutation p, not an approximation).
* **Holm's step-down correction** over the family of the pairs of one metric (the verdict's
  p values; the permutation p values are corrected separately as a check).
* **Paired bootstrap** 95 % percentile interval of the mean difference, :data:`RESAMPLES`
  resamples of the seeds from a fixed seed.
* **Verdict**: ``"a > b"`` only where the Holm-adjusted p is below α *and* the bootstrap
  interval of the paired difference excludes 0 (on the same side as the rank statistic);
  otherwise ``"not separated"``.

Metrics (each its own family of pairs): the success at the end, the area under success on a
log10-timestep axis from :data:`AUC_START` (1,000) to the end (:func:`auc_log_timesteps`), and
the success at each matched small budget of :data:`BUDGETS` below the run's length.

Differences are rounded to 12 decimals before testing, so that two differences that are equal
fractions of the benchmark's targets are equal (ties and zeros) whatever the float rounding of
the subtraction. Everything is deterministic: the same inputs give the same bytes.

``scipy.stats`` is imported inside the functions that need it (it costs CLI start-up time).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mjgoals.run.schedule import LOG_FIRST_TIMESTEPS

ALPHA = 0.05
RESAMPLES = 10_000  # paired bootstrap resamples
PERMUTATIONS = 100_000  # Monte Carlo sign-flip patterns when n > EXACT_MAX
EXACT_MAX = 16  # sign-flip test: exact enumeration of the 2**n patterns up to this n
EXACT_RANKS_MAX = 50  # Wilcoxon: exact (conditional on ties) null up to this many differences
SEED = 0  # the bootstrap / Monte Carlo generator's seed (numpy default_rng)
DECIMALS = 12  # differences are rounded to this many decimals (ties, zeros)
BUDGETS = (10_000, 100_000)  # matched small budgets (timesteps): points of the log schedule
AUC_START = LOG_FIRST_TIMESTEPS  # the log-timestep axis starts here (the log schedule's first)
MIN_SEEDS = 10  # paired seeds a comparison should have (mjgoals compare's default)
NOT_SEPARATED = "not separated"
METRICS = ("final_success", "auc_log_timesteps")  # and "success_at_<budget>" per budget


#: the paired tests of every comparison, in words (``statistics.tests``)
TESTS = (
    "paired by seed; the test exact for the n: Wilcoxon signed-rank (two-sided, zero "
    "differences dropped; exact, or exact conditional on ties, for up to "
    f"{EXACT_RANKS_MAX} non-zero differences), beyond that the sign-flip permutation "
    f"test of the mean difference (exact for n <= {EXACT_MAX}, else {PERMUTATIONS} "
    "seeded Monte Carlo patterns); Holm's correction over each metric's pairs; "
    f"paired percentile bootstrap 95% interval ({RESAMPLES} resamples, seed {SEED}); "
    "a difference is claimed only where the Holm-adjusted p is below alpha and the "
    "interval of the paired difference excludes 0"
)


def _as_1d(x: Any, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} has a value that is not a finite number")
    return a


def paired_differences(a: Any, b: Any) -> np.ndarray:
    """``a - b`` (n,) of two paired samples (n,), rounded to :data:`DECIMALS` decimals."""
    a, b = _as_1d(a, "a"), _as_1d(b, "b")
    if a.shape != b.shape:
        raise ValueError(f"paired samples differ in length: {a.shape[0]} and {b.shape[0]}")
    return np.round(a - b, DECIMALS) + 0.0  # + 0.0: no negative zero


def smallest_p(n: int) -> float:
    """The smallest two-sided p an exact paired test (Wilcoxon or sign-flip) can give on ``n``
    non-zero paired differences: ``2 / 2**n`` (1 for n <= 1). E.g. 0.0625 for n = 5."""
    return 1.0 if n <= 1 else min(1.0, 2.0 ** (1 - n))


def seeds_warning(n: int) -> str | None:
    """One line saying that ``n`` paired seeds are too few for the paired tests (with the
    smallest p they allow), or None for ``n`` >= :data:`MIN_SEEDS`."""
    if n >= MIN_SEEDS:
        return None
    return (
        f"{n} paired seed(s) are too few for the paired tests: the smallest two-sided p "
        f"{n} seed(s) allow is {smallest_p(n):.3g} (before Holm's correction; "
        f"α = {ALPHA}); use --seeds {MIN_SEEDS} or more"
    )


def wilcoxon_test(d: Any) -> dict[str, Any]:
    """Two-sided Wilcoxon signed-rank test of paired differences ``d`` (n,).

    Returns ``{"p", "method", "n_nonzero", "n_zero", "statistic"}``: ``statistic`` is
    ``W+ - W-`` (sum of the ranks of the positive differences minus that of the negative ones,
    its sign the direction); ``method`` says which null distribution was used. All-zero
    differences give p = 1 (method ``"all differences zero"``)."""
    from scipy import stats

    d = _as_1d(d, "d")
    nz = d[d != 0.0]
    n_zero = int(d.size - nz.size)
    out: dict[str, Any] = {"n_nonzero": int(nz.size), "n_zero": n_zero}
    if nz.size == 0:
        return {**out, "p": 1.0, "method": "all differences zero", "statistic": 0.0}
    ranks = stats.rankdata(np.abs(nz))
    out["statistic"] = float(ranks[nz > 0].sum() - ranks[nz < 0].sum())
    tied = np.unique(np.abs(nz)).size < nz.size
    if nz.size > EXACT_RANKS_MAX:
        p = float(stats.wilcoxon(nz, method="approx").pvalue)
        method = "normal approximation (tie-corrected)"
    elif not tied:
        p = float(stats.wilcoxon(nz, method="exact").pvalue)
        method = "exact"
    else:
        p = _signed_rank_exact_p(ranks, nz > 0)
        method = "exact conditional on ties (all sign patterns)"
    if not math.isfinite(p):  # scipy's approximation with zero variance: no evidence
        p = 1.0
    if n_zero:
        method += f"; {n_zero} zero difference(s) dropped"
    return {**out, "p": min(1.0, p), "method": method}


def _signed_rank_exact_p(ranks: np.ndarray, positive: np.ndarray) -> float:
    """Two-sided p of the signed-rank statistic under the sign-flip null, exact, for mid-ranks
    ``ranks`` (n,) (multiples of 1/2) of which ``positive`` (n,) bool are of positive
    differences: the distribution of W+ over all 2**n sign patterns by counting subset sums
    of the doubled ranks (float64 counts are exact for n <= 52)."""
    w = np.rint(2.0 * ranks).astype(np.int64)  # doubled mid-ranks: integers
    total = int(w.sum())
    counts = np.zeros(total + 1)
    counts[0] = 1.0
    for wi in w:
        counts[wi:] = counts[wi:] + counts[: total + 1 - wi].copy()
    w_plus = int(w[positive].sum())
    dev = np.abs(2 * np.arange(total + 1) - total)  # |W+ - W-| (doubled) of each sum
    extreme = dev >= abs(2 * w_plus - total)
    return float(counts[extreme].sum() / counts.sum())


def sign_flip_test(d: Any, *, seed: int = SEED, permutations: int = PERMUTATIONS) -> dict[str, Any]:
    """Two-sided paired sign-flip permutation test of the mean of ``d`` (n,).

    Exact over all ``2**n`` sign patterns for ``n <= EXACT_MAX``; else a Monte Carlo of
    ``permutations`` random patterns from ``numpy.random.default_rng(seed)``, with
    ``p = (1 + hits) / (1 + permutations)``. Returns ``{"p", "method"}``."""
    d = _as_1d(d, "d")
    n = d.size
    if n == 0:
        return {"p": 1.0, "method": "no paired seeds"}
    observed = abs(float(d.mean()))
    tol = 1e-12 * max(1.0, observed)
    if n <= EXACT_MAX:
        bits = (np.arange(2**n, dtype=np.int64)[:, None] >> np.arange(n)) & 1
        signs = 1.0 - 2.0 * bits  # (2**n, n): every sign pattern
        means = np.abs(signs @ d) / n
        return {"p": float(np.mean(means >= observed - tol)), "method": f"exact (2^{n} patterns)"}
    rng = np.random.default_rng(seed)
    hits = 0
    chunk = 10_000
    for start in range(0, permutations, chunk):
        k = min(chunk, permutations - start)
        signs = rng.integers(0, 2, size=(k, n)) * 2.0 - 1.0
        hits += int(np.sum(np.abs(signs @ d) / n >= observed - tol))
    return {
        "p": (1 + hits) / (1 + permutations),
        "method": f"Monte Carlo ({permutations} patterns, seed {seed})",
    }


def holm(pvalues: Any) -> np.ndarray:
    """Holm's step-down adjusted p values (m,) of ``pvalues`` (m,): the i-th smallest is
    multiplied by ``m - i`` (i from 0), made non-decreasing in that order, capped at 1."""
    p = _as_1d(pvalues, "pvalues")
    m = p.size
    order = np.argsort(p, kind="stable")
    adjusted = np.minimum(1.0, np.maximum.accumulate(p[order] * (m - np.arange(m))))
    out = np.empty(m)
    out[order] = adjusted
    return out


def bootstrap_mean_ci(
    x: Any, *, seed: int = SEED, resamples: int = RESAMPLES, level: float = 0.95
) -> tuple[float, float] | None:
    """Percentile bootstrap interval of the mean of ``x`` (n,) or, column by column, of
    ``x`` (n, P): seeds (rows) resampled with replacement ``resamples`` times from
    ``numpy.random.default_rng(seed)``. Returns ``(low, high)`` (floats, or (P,) arrays for
    2-D ``x``), None with fewer than 2 seeds. For paired data pass the differences."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim not in (1, 2) or not np.isfinite(a).all():
        raise ValueError("bootstrap input must be a finite (n,) or (n, P) array")
    n = a.shape[0]
    if n < 2:
        return None
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(resamples, n))
    means = a[idx].mean(axis=1)  # (resamples,) or (resamples, P)
    q = (1.0 - level) / 2.0
    low, high = np.quantile(means, [q, 1.0 - q], axis=0)
    if a.ndim == 1:
        return float(low), float(high)
    return low, high


def auc_log_timesteps(timesteps: Any, success: Any, *, start: float = AUC_START) -> float | None:
    """Area under success (P,) against log10 of ``timesteps`` (P,) (increasing, > 0) over the
    points at or after ``start`` (timesteps; 0: every point), by the trapezoid rule between
    the first and the last of them, divided by the decades they span (their log10 range): a
    number in [0, 1] for success in [0, 1] (a constant curve gives that constant). None with
    fewer than two such points. Nothing is extrapolated: a first point after ``start`` starts
    the area there (:func:`auc_span` gives the span)."""
    t = _as_1d(timesteps, "timesteps")
    s = _as_1d(success, "success")
    if t.shape != s.shape:
        raise ValueError("timesteps and success differ in length")
    if (t <= 0).any() or (np.diff(t) <= 0).any():
        raise ValueError("timesteps must be positive and increasing")
    keep = t >= start
    t, s = t[keep], s[keep]
    if t.size < 2:
        return None
    x = np.log10(t)
    area = float(np.sum(np.diff(x) * (s[1:] + s[:-1]) / 2.0))
    return area / float(x[-1] - x[0])


def auc_span(timesteps: list[int], *, start: float = AUC_START) -> dict[str, Any] | None:
    """The span of :func:`auc_log_timesteps` on the points ``timesteps``: ``{"from", "to",
    "decades"}`` (timesteps, timesteps, log10 of their ratio), None if it has no area."""
    kept = [t for t in timesteps if t >= start]
    if len(kept) < 2:
        return None
    return {"from": kept[0], "to": kept[-1], "decades": math.log10(kept[-1] / kept[0])}


def compare_pair(a: Any, b: Any, *, seed: int = SEED) -> dict[str, Any]:
    """The paired tests of two agents' per-seed values ``a``, ``b`` (n,) (same seed order):
    n, zero differences, mean difference ``a - b`` and its bootstrap 95 % interval, the
    Wilcoxon and the sign-flip p values, the smallest p ``n`` seeds allow, and ``test`` /
    ``p``: the test exact for this n (``"wilcoxon"`` up to :data:`EXACT_RANKS_MAX` non-zero
    differences, else ``"sign-flip"``) and its p, the one the verdict uses."""
    d = paired_differences(a, b)
    w = wilcoxon_test(d) if d.size else None
    perm = sign_flip_test(d, seed=seed)
    ci = bootstrap_mean_ci(d, seed=seed)
    exact_ranks = w is not None and w["n_nonzero"] <= EXACT_RANKS_MAX
    test = "wilcoxon" if exact_ranks or w is None else "sign-flip"
    return {
        "n": int(d.size),
        "test": test,
        "p": (w["p"] if test == "wilcoxon" else perm["p"]) if w else None,
        "n_zero": int(np.sum(d == 0.0)),
        "mean_difference": float(d.mean()) if d.size else None,
        "ci95": list(ci) if ci else None,
        "wilcoxon_p": w["p"] if w else None,
        "wilcoxon_method": w["method"] if w else None,
        "rank_statistic": w["statistic"] if w else None,
        "permutation_p": perm["p"] if d.size else None,
        "permutation_method": perm["method"],
        "smallest_p": smallest_p(int(d.size)),
    }


def _verdict(pair: dict[str, Any], a: str, b: str, alpha: float) -> str:
    """``"a > b"`` / ``"a < b"`` when the Holm-adjusted p of the pair's test is below
    ``alpha``, the bootstrap 95 % interval of the paired difference excludes 0, and it, the
    rank statistic and the mean difference agree on the direction; else
    :data:`NOT_SEPARATED`."""
    p, ci = pair["holm_p"], pair["ci95"]
    if p is None or p >= alpha or ci is None:
        return NOT_SEPARATED
    r, m = pair["rank_statistic"], pair["mean_difference"]
    if r > 0 and m > 0 and ci[0] > 0:
        return f"{a} > {b}"
    if r < 0 and m < 0 and ci[1] < 0:
        return f"{a} < {b}"
    return NOT_SEPARATED


def pairwise_tests(
    values: dict[str, dict[str, float]], agents: list[str], *, alpha: float = ALPHA
) -> dict[str, Any]:
    """Every pair of ``agents`` (in order: (agents[i], agents[j]), i < j) tested on the
    per-seed ``values`` ({agent: {seed: value}}, paired by seed key): :func:`paired_family`
    of those pairs."""
    pairs = [(a, b) for i, a in enumerate(agents) for b in agents[i + 1 :]]
    return paired_family(values, pairs, alpha=alpha)


def paired_family(
    values: dict[str, dict[str, float]],
    pairs: list[tuple[str, str]] | list[tuple[str, str, dict[str, Any]]],
    *,
    alpha: float = ALPHA,
) -> dict[str, Any]:
    """The family of paired comparisons ``pairs`` ((a, b) or (a, b, extra): extra keys put
    first in the pair's record) on the per-seed ``values`` ({name: {seed: value}}, paired by
    seed key), with Holm's correction over the pairs that have at least one paired seed (of the
    verdict's p, ``holm_p``, and of the permutation p as a check). Returns ``{"family_size",
    "pairs"}``; each pair as :func:`compare_pair` plus ``a``, ``b``, ``holm_p``,
    ``holm_p_permutation``, ``smallest_holm_p`` (the smallest Holm p ``n`` seeds allow in
    this family), ``can_reach_alpha`` and ``verdict`` (:func:`_verdict`)."""
    out: list[dict[str, Any]] = []
    for item in pairs:
        a, b = item[0], item[1]
        extra = item[2] if len(item) > 2 else {}
        va, vb = values.get(a, {}), values.get(b, {})
        common = [s for s in va if s in vb]
        pair = compare_pair([va[s] for s in common], [vb[s] for s in common])
        out.append({**extra, "a": a, "b": b, **pair})
    tested = [p for p in out if p["n"] > 0]
    m = len(tested)
    if m:
        for key, src in (("holm_p", "p"), ("holm_p_permutation", "permutation_p")):
            for p, adj in zip(tested, holm([p[src] for p in tested]), strict=True):
                p[key] = float(adj)
    for p in out:
        p.setdefault("holm_p", None)
        p.setdefault("holm_p_permutation", None)
        p["smallest_holm_p"] = min(1.0, m * p["smallest_p"]) if p["n"] else None
        p["can_reach_alpha"] = p["smallest_holm_p"] is not None and p["smallest_holm_p"] < alpha
        p["verdict"] = _verdict(p, p["a"], p["b"], alpha)
    return {"family_size": m, "pairs": out}


def budget_points(timesteps: list[int], budgets: tuple[int, ...]) -> list[dict[str, Any]]:
    """For each budget below the run's length (the last of ``timesteps``), the last evaluation
    point at or below it (None: there is none; with the log schedule it is the budget itself);
    a budget whose point an earlier budget already has is left out."""
    out: list[dict[str, Any]] = []
    if not timesteps:
        return out
    for b in budgets:
        if b >= timesteps[-1]:
            break
        below = [t for t in timesteps if t <= b]
        t = below[-1] if below else None
        if t is None or all(o["timestep"] != t for o in out):
            out.append({"budget": b, "timestep": t})
    return out


def budget_metric(budget: int) -> str:
    """The name of the metric "success at the matched budget of ``budget`` timesteps"."""
    return f"success_at_{budget}"


def comparison_statistics(
    agents: list[str], per_agent: dict[str, dict[str, Any]], *, alpha: float = ALPHA
) -> dict[str, Any]:
    """``compare.json``'s ``statistics`` block (docs/compare.md) from its ``per_agent`` numbers
    (nominal ``timesteps`` (P,), ``benchmark_success.per_seed`` {seed: (P,)}).

    Per agent: the bootstrap 95 % band of the seed-mean success at every point, each seed's
    area under success against log10(timestep) from :data:`AUC_START` to the end
    (:func:`auc_log_timesteps`) with its mean and interval, and the success at the matched
    small budgets :data:`BUDGETS`. Per metric (the final success, the AUC, the success at
    each budget): the pairwise tests of :func:`pairwise_tests`, Holm over that metric's
    pairs."""
    done = [a for a in agents if per_agent[a]["summary"]["seeds"] > 0]
    timesteps = per_agent[done[0]]["timesteps"] if done else []
    budgets = budget_points(timesteps, BUDGETS)
    metrics: dict[str, dict[str, dict[str, float]]] = {m: {} for m in METRICS}
    for bp in budgets:
        if bp["timestep"] is not None:
            metrics[budget_metric(bp["budget"])] = {}
    agent_stats: dict[str, Any] = {}
    for agent in agents:
        a = per_agent[agent]
        per_seed = a["benchmark_success"]["per_seed"]
        seeds = list(per_seed)
        metrics["final_success"][agent] = {s: per_seed[s][-1] for s in seeds}
        auc = {s: auc_log_timesteps(a["timesteps"], per_seed[s]) for s in seeds}
        if any(v is None for v in auc.values()):
            auc = {}
        metrics["auc_log_timesteps"][agent] = auc
        rows = np.array([per_seed[s] for s in seeds], dtype=np.float64)
        band = bootstrap_mean_ci(rows) if rows.ndim == 2 else None
        auc_values = np.array(list(auc.values()), dtype=np.float64)
        auc_ci = bootstrap_mean_ci(auc_values) if auc_values.size else None
        at_budget = []
        for bp in budgets:
            if bp["timestep"] is None or not seeds:
                at_budget.append({**bp, "mean": None, "ci95": None})
                continue
            k = a["timesteps"].index(bp["timestep"])
            col = rows[:, k]
            ci = bootstrap_mean_ci(col)
            at_budget.append({**bp, "mean": float(col.mean()), "ci95": list(ci) if ci else None})
            metrics[budget_metric(bp["budget"])][agent] = {s: per_seed[s][k] for s in seeds}
        agent_stats[agent] = {
            "success_ci95": (
                {"low": band[0].tolist(), "high": band[1].tolist()} if band is not None else None
            ),
            "auc_log_timesteps": {
                "mean": float(auc_values.mean()) if auc_values.size else None,
                "ci95": list(auc_ci) if auc_ci else None,
                "per_seed": auc,
            },
            "budgets": at_budget,
        }
    return {
        "alpha": alpha,
        "tests": TESTS,
        "auc": (
            "area under success against log10(timestep) from the first evaluation point at "
            f"or after {AUC_START:,} timesteps to the last (trapezoid), divided by the decades "
            "spanned: in [0, 1]"
        ),
        "auc_span": auc_span(timesteps),
        "min_seeds": MIN_SEEDS,
        "budgets": budgets,
        "per_agent": agent_stats,
        "comparisons": {
            metric: pairwise_tests(values, agents, alpha=alpha)
            for metric, values in metrics.items()
        },
    }
