"""Statistics of ``mjgoals compare`` (mjgoals/compare/stats.py): known cases of the paired tests,
Holm's correction, the bootstrap and the log-timestep AUC; the ``statistics`` block of
compare.json; compare.md claims a difference only when the tests support it."""

from __future__ import annotations

import dataclasses
import itertools
import json

import numpy as np
import pytest
from scipy import stats as sps
from test_compare import OPTS, fake_compare

from mjgoals.compare import aggregate_compare, write_compare
from mjgoals.compare.markdown import findings, markdown
from mjgoals.compare.stats import (
    NOT_SEPARATED,
    auc_log_timesteps,
    bootstrap_mean_ci,
    compare_pair,
    comparison_statistics,
    holm,
    paired_differences,
    pairwise_tests,
    sign_flip_test,
    smallest_p,
    wilcoxon_test,
)


# ----------------------------------------------------------------------------- paired tests
def test_identical_samples_give_p_one():
    x = [0.2, 0.5, 0.5, 0.9, 0.1]
    pair = compare_pair(x, x)
    assert pair["wilcoxon_p"] == 1.0
    assert pair["permutation_p"] == 1.0
    assert pair["n_zero"] == 5
    assert pair["mean_difference"] == 0.0
    assert pair["ci95"] == [0.0, 0.0]
    assert "zero" in pair["wilcoxon_method"]


def test_all_positive_differences_with_five_seeds():
    a = [0.9, 0.8, 0.7, 0.95, 0.6]
    b = [0.1, 0.5, 0.6, 0.2, 0.4]
    pair = compare_pair(a, b)
    assert pair["wilcoxon_p"] == 0.0625  # exactly 2 / 2**5
    assert pair["permutation_p"] == 0.0625
    assert pair["smallest_p"] == smallest_p(5) == 0.0625
    assert pair["wilcoxon_method"] == "exact"
    assert pair["rank_statistic"] == 15.0


def test_zero_differences_are_dropped_and_said():
    w = wilcoxon_test([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    assert (w["n_zero"], w["n_nonzero"]) == (1, 5)
    assert w["p"] == 0.0625
    assert "1 zero difference(s) dropped" in w["method"]


def test_float_rounding_does_not_break_ties_or_zeros():
    # 0.3 - 0.1 and 0.5 - 0.3 differ in the last bit; 0.1 + 0.2 - 0.3 is not 0 in floats
    d = paired_differences([0.3, 0.5, 0.1 + 0.2], [0.1, 0.3, 0.3])
    assert d[0] == d[1]
    assert d[2] == 0.0 and not np.signbit(d[2])


def _brute_signed_rank_p(d: np.ndarray) -> float:
    """Two-sided p of W+ - W- over all sign patterns of the mid-ranks (zeros dropped)."""
    nz = d[d != 0]
    r = sps.rankdata(np.abs(nz))
    obs = abs(r[nz > 0].sum() - r[nz < 0].sum())
    stats = [abs(np.dot(s, r)) for s in itertools.product((1, -1), repeat=nz.size)]
    return float(np.mean(np.array(stats) >= obs - 1e-9))


def test_wilcoxon_with_tied_differences_is_the_exact_conditional_distribution():
    d = np.array([0.1, 0.1, 0.3, 0.4, -0.5, 0.2, 0.2, -0.1])
    w = wilcoxon_test(d)
    assert "ties" in w["method"]
    assert w["p"] == pytest.approx(_brute_signed_rank_p(d), abs=1e-12)


def test_wilcoxon_beyond_fifty_differences_uses_the_normal_approximation():
    d = np.tile([0.1, 0.2, -0.1, 0.3], 13)  # 52 differences with ties
    w = wilcoxon_test(d)
    assert w["method"].startswith("normal approximation")
    assert 0.0 < w["p"] < 1.0


def test_sign_flip_exact_equals_enumeration():
    d = np.array([0.3, -0.1, 0.2, 0.25, 0.05, -0.15])
    obs = abs(d.mean())
    ref = np.mean(
        [abs(np.mean(np.array(s) * d)) >= obs - 1e-12 for s in itertools.product((1, -1), repeat=6)]
    )
    res = sign_flip_test(d)
    assert res["method"].startswith("exact")
    assert res["p"] == pytest.approx(ref, abs=1e-15)


def test_sign_flip_monte_carlo_is_seeded():
    rng = np.random.default_rng(3)
    d = rng.normal(0.05, 0.1, 20)
    a, b = sign_flip_test(d, seed=1), sign_flip_test(d, seed=1)
    assert a == b and a["method"].startswith("Monte Carlo")
    assert sign_flip_test(d, seed=2)["p"] != a["p"]
    assert a["p"] == (1 + round(a["p"] * 100_001 - 1)) / 100_001  # (1 + hits) / (1 + B)


def test_holm_on_a_known_vector():
    # sorted 0.005, 0.01, 0.03, 0.04 -> x4, x3, x2, x1 = 0.02, 0.03, 0.06, 0.04 -> monotone
    np.testing.assert_allclose(holm([0.01, 0.04, 0.03, 0.005]), [0.03, 0.06, 0.06, 0.02])
    np.testing.assert_allclose(holm([0.3, 0.9]), [0.6, 0.9])
    np.testing.assert_allclose(holm([0.6, 0.7]), [1.0, 1.0])  # 1.2 capped at 1, then monotone
    assert holm([0.2]).tolist() == [0.2]


def test_smallest_p():
    assert smallest_p(1) == 1.0
    assert smallest_p(5) == 0.0625
    assert smallest_p(10) == 2.0**-9


# ----------------------------------------------------------------------------- bootstrap
def test_bootstrap_covers_the_mean_and_is_deterministic():
    x = np.array([0.1, 0.35, 0.2, 0.8, 0.55, 0.4, 0.3])
    lo, hi = bootstrap_mean_ci(x, seed=5)
    assert lo < x.mean() < hi
    assert x.min() <= lo and hi <= x.max()
    assert bootstrap_mean_ci(x, seed=5) == (lo, hi)
    assert bootstrap_mean_ci(x, seed=6) != (lo, hi)
    assert bootstrap_mean_ci([0.4]) is None


def test_bootstrap_columns_equal_one_dimensional_calls():
    rng = np.random.default_rng(0)
    rows = rng.random((6, 3))
    lo, hi = bootstrap_mean_ci(rows)
    for k in range(3):
        assert (lo[k], hi[k]) == bootstrap_mean_ci(rows[:, k])


# ----------------------------------------------------------------------------- AUC
def test_auc_of_a_constant_curve_is_the_constant():
    t = [1_000, 3_000, 10_000, 100_000, 1_000_000]
    assert auc_log_timesteps(t, [0.4] * 5) == pytest.approx(0.4, abs=1e-15)


def test_auc_of_a_step_curve_by_hand():
    # log10 t = 3, 4, 5, 6; success 0 until 10^4, then 1: trapezoids 0.5, 1, 1 over a range of 3
    assert auc_log_timesteps([1e3, 1e4, 1e5, 1e6], [0, 1, 1, 1]) == pytest.approx(2.5 / 3)
    # uneven log spacing: log10 t = 3, log10(3e3), 4; success 0, 0, 1
    x = np.log10([1e3, 3e3, 1e4])
    by_hand = 0.5 * (x[2] - x[1]) / (x[2] - x[0])
    assert auc_log_timesteps([1e3, 3e3, 1e4], [0, 0, 1]) == pytest.approx(by_hand)
    assert auc_log_timesteps([1000], [0.5]) is None
    with pytest.raises(ValueError):
        auc_log_timesteps([100, 100], [0.1, 0.2])


# ----------------------------------------------------------------------------- families
def test_family_holm_verdicts_and_reachability():
    seeds = [str(s) for s in range(12)]
    rng = np.random.default_rng(1)
    base = rng.random(12) * 0.5
    values = {
        "A": dict(zip(seeds, base + 0.3, strict=True)),  # above B on every seed
        "B": dict(zip(seeds, base, strict=True)),
        "C": dict(zip(seeds, base + rng.normal(0, 0.05, 12), strict=True)),
    }
    fam = pairwise_tests(values, ["A", "B", "C"])
    assert fam["family_size"] == 3
    pairs = {(p["a"], p["b"]): p for p in fam["pairs"]}
    ab = pairs[("A", "B")]
    assert ab["wilcoxon_p"] == 2.0**-11
    raw = [pairs[k]["wilcoxon_p"] for k in (("A", "B"), ("A", "C"), ("B", "C"))]
    np.testing.assert_allclose(
        [pairs[k]["holm_p"] for k in (("A", "B"), ("A", "C"), ("B", "C"))], holm(raw)
    )
    assert ab["verdict"] == "A > B"
    assert ab["smallest_holm_p"] == 3 * 2.0**-11 and ab["can_reach_alpha"]
    assert pairs[("B", "C")]["verdict"] == NOT_SEPARATED
    # five seeds, two pairs: 2 * 0.0625 cannot reach 0.05 even if every seed agrees
    five = {a: dict(list(v.items())[:5]) for a, v in values.items() if a != "C"}
    five["C"] = {s: v - 0.5 for s, v in five["B"].items()}
    fam5 = pairwise_tests(five, ["A", "B", "C"])
    for p in fam5["pairs"]:
        assert p["wilcoxon_p"] == 0.0625
        assert not p["can_reach_alpha"] and p["verdict"] == NOT_SEPARATED


def test_unpaired_seeds_are_left_out_of_the_family():
    values = {"A": {"1": 0.5, "2": 0.6}, "B": {"3": 0.1}, "C": {"1": 0.2, "2": 0.3}}
    fam = pairwise_tests(values, ["A", "B", "C"])
    pairs = {(p["a"], p["b"]): p for p in fam["pairs"]}
    assert fam["family_size"] == 1
    assert pairs[("A", "B")]["n"] == 0 and pairs[("A", "B")]["holm_p"] is None
    assert pairs[("A", "B")]["verdict"] == NOT_SEPARATED
    assert pairs[("A", "C")]["n"] == 2


# ----------------------------------------------------------------------------- compare.json / .md
def _with_finals(data: dict, finals: dict[str, list[float]]) -> dict:
    """``data`` with each agent's per-seed success curves scaled so their last values are
    ``finals`` (per seed), and the statistics recomputed from them."""
    data = json.loads(json.dumps(data))
    for agent, values in finals.items():
        per_seed = data["per_agent"][agent]["benchmark_success"]["per_seed"]
        for s, v in zip(per_seed, values, strict=True):
            per_seed[s] = [*per_seed[s][:-1], v]
        mean = float(np.mean(values))
        data["per_agent"][agent]["summary"]["final_success_mean"] = mean
    data["statistics"] = comparison_statistics(data["agents"], data["per_agent"])
    return data


def test_compare_json_has_a_deterministic_statistics_block(tmp_path):
    opts = dataclasses.replace(OPTS, seeds=5, timesteps=200_000, sets=())  # the log schedule
    fake_compare(tmp_path / "c", opts)
    data = aggregate_compare(tmp_path / "c")
    again = aggregate_compare(tmp_path / "c")
    assert json.dumps(data["statistics"]) == json.dumps(again["statistics"])
    st = data["statistics"]
    fam = st["comparisons"]["final_success"]
    (pair,) = fam["pairs"]
    assert (pair["a"], pair["b"]) == ("intrinsic-goals", "random")
    assert data["schedule"] == "log"
    assert data["per_agent"]["random"]["timesteps"] == [
        *(m * 10**d for d in (3, 4) for m in (1, 2, 5)),
        100_000,
        200_000,
    ]
    assert st["auc_span"] == {"from": 1000, "to": 200_000, "decades": pytest.approx(np.log10(200))}
    assert st["budgets"] == [
        {"budget": 10_000, "timestep": 10_000},
        {"budget": 100_000, "timestep": 100_000},
    ]
    assert set(st["comparisons"]) == {
        "final_success",
        "auc_log_timesteps",
        "success_at_10000",
        "success_at_100000",
    }
    a = data["per_agent"]["intrinsic-goals"]["benchmark_success"]["per_seed"]
    b = data["per_agent"]["random"]["benchmark_success"]["per_seed"]
    d = np.round([a[s][-1] - b[s][-1] for s in a], 12)
    assert pair["n"] == 5
    assert pair["mean_difference"] == pytest.approx(d.mean(), abs=1e-12)
    if np.any(d != 0):
        ref = sps.wilcoxon(d[d != 0], method="exact").pvalue
        if np.unique(np.abs(d[d != 0])).size == np.sum(d != 0):
            assert pair["wilcoxon_p"] == pytest.approx(ref)
    for agent in data["agents"]:
        pa = st["per_agent"][agent]
        per_seed = data["per_agent"][agent]["benchmark_success"]["per_seed"]
        t = data["per_agent"][agent]["timesteps"]
        for s, curve in per_seed.items():
            assert pa["auc_log_timesteps"]["per_seed"][s] == auc_log_timesteps(t, curve)
        lo, hi = pa["success_ci95"]["low"], pa["success_ci95"]["high"]
        mean = data["per_agent"][agent]["benchmark_success"]["mean"]
        assert all(x <= m + 1e-12 and m <= y + 1e-12 for x, m, y in zip(lo, mean, hi, strict=True))
    write_compare(tmp_path / "c", data)
    on_disk = json.loads((tmp_path / "c" / "compare.json").read_text())
    assert on_disk["statistics"] == json.loads(json.dumps(st))


def test_compare_md_claims_no_difference_when_p_is_not_below_alpha(tmp_path):
    opts = dataclasses.replace(OPTS, seeds=5)
    fake_compare(tmp_path / "c", opts)
    data = aggregate_compare(tmp_path / "c")
    # the paper's agent above random on all 5 seeds: Wilcoxon p = 0.0625 >= 0.05
    data = _with_finals(
        data,
        {"intrinsic-goals": [0.9, 0.8, 0.95, 0.85, 0.7], "random": [0.1, 0.2, 0.3, 0.15, 0.05]},
    )
    pair = data["statistics"]["comparisons"]["final_success"]["pairs"][0]
    assert pair["wilcoxon_p"] == 0.0625 and pair["verdict"] == NOT_SEPARATED
    text = findings(data)
    assert "intrinsic-goals > random" not in text
    assert "not separated at n = 5 (intrinsic-goals − random +" in text
    assert "the smallest Holm p the seeds allow is 0.062" in text
    assert "Only n = 5 paired seed(s), too few for the paired tests" in text
    md = markdown(data)
    assert "| final success | intrinsic-goals − random | 5 |" in md
    assert "intrinsic-goals > random" not in md


def test_compare_md_claims_a_difference_the_tests_support(tmp_path):
    opts = dataclasses.replace(OPTS, seeds=8)
    fake_compare(tmp_path / "c", opts)
    data = aggregate_compare(tmp_path / "c")
    hi = [0.9, 0.8, 0.95, 0.85, 0.7, 0.75, 0.99, 0.6]
    lo = [0.1, 0.2, 0.3, 0.15, 0.05, 0.25, 0.35, 0.4]
    data = _with_finals(data, {"intrinsic-goals": lo, "random": hi})
    pair = data["statistics"]["comparisons"]["final_success"]["pairs"][0]
    assert pair["wilcoxon_p"] == 2.0**-7 and pair["holm_p"] == 2.0**-7
    assert pair["verdict"] == "intrinsic-goals < random"
    text = findings(data)
    diff = 100 * (np.mean(lo) - np.mean(hi))
    assert f"intrinsic-goals < random (intrinsic-goals − random {diff:+.1f} pp [" in text
    assert ", Holm p = 0.008)" in text
    final = text.split("On the final success")[1].split("On the ")[0]
    assert "not separated" not in final


def test_wilcoxon_exact_conditional_for_many_tied_differences():
    rng = np.random.default_rng(4)
    d = np.round(rng.integers(-3, 8, 14) / 96, 12)  # ties and zeros, as success differences are
    w = wilcoxon_test(d)
    assert "ties" in w["method"]
    assert w["p"] == pytest.approx(_brute_signed_rank_p(d), abs=1e-12)
