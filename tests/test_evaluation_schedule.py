"""When runs evaluate the self-touch benchmark (``benchmark.schedule``,
mjgoals/run/schedule.py), and how a comparison summarises it on the log-timestep axis
(mjgoals/compare/stats.py, mjgoals/compare/markdown.py): the schedule's values, the same
points for both families of agents, the log-AUC of known curves, and the paragraph generator
on synthetic comparisons (a clear difference, none, too few seeds)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjgoals.cli import main
from mjgoals.compare import plan as compare_plan
from mjgoals.compare.markdown import findings, markdown
from mjgoals.compare.stats import (
    MIN_SEEDS,
    NOT_SEPARATED,
    auc_log_timesteps,
    auc_span,
    comparison_statistics,
    pairwise_tests,
    seeds_warning,
)
from mjgoals.config import ConfigError, from_dict, load_config, to_dict
from mjgoals.errors import UserError
from mjgoals.run.agent_job import evaluation_timesteps
from mjgoals.run.runner import run
from mjgoals.run.schedule import benchmark_points, evaluation_points


# ----------------------------------------------------------------------------- the schedule
def test_log_schedule_is_1_2_5_per_decade_from_1000_then_the_end():
    log = dict(schedule="log", evaluations=10)
    assert evaluation_points(1_000_000, **log) == [
        1000,
        2000,
        5000,
        10_000,
        20_000,
        50_000,
        100_000,
        200_000,
        500_000,
        1_000_000,
    ]
    assert evaluation_points(2000, **log) == [1000, 2000]
    assert evaluation_points(5001, **log) == [1000, 2000, 5000, 5001]
    assert evaluation_points(1000, **log) == [1000]
    assert evaluation_points(999, **log) == [999]
    assert evaluation_points(1, **log) == [1]
    # evaluations apply to the linear schedule only
    assert evaluation_points(30_000, schedule="log", evaluations=0) == evaluation_points(
        30_000, schedule="log", evaluations=50
    )
    # counted in trials: from 10
    assert evaluation_points(250, schedule="log", evaluations=0, first=10) == [
        10,
        20,
        50,
        100,
        200,
        250,
    ]


def test_linear_schedule_and_bad_arguments():
    assert evaluation_points(1000, schedule="linear", evaluations=4) == [250, 500, 750, 1000]
    assert evaluation_points(1000, schedule="linear", evaluations=3) == [333, 666, 1000]
    assert evaluation_points(1000, schedule="linear", evaluations=0) == [1000]
    assert evaluation_points(3, schedule="linear", evaluations=10) == [1, 2, 3]
    with pytest.raises(ValueError, match="unknown schedule"):
        evaluation_points(1000, schedule="cubic", evaluations=3)
    with pytest.raises(ValueError, match="power of ten"):
        evaluation_points(1000, schedule="log", evaluations=3, first=300)
    with pytest.raises(ValueError, match="no evaluation points"):
        evaluation_points(0, schedule="log", evaluations=3)


def test_schedule_is_a_config_choice_with_log_the_default():
    assert load_config().benchmark.schedule == "log"
    cfg = load_config(sets=["benchmark.schedule=linear", "run.timesteps=1000"])
    assert benchmark_points(cfg) == list(range(100, 1001, 100))
    with pytest.raises(ConfigError, match="benchmark.schedule must be one of log, linear"):
        load_config(sets=["benchmark.schedule=cubic"])
    trials = load_config(sets=["run.trials=60", "run.timesteps=0"])
    assert benchmark_points(trials) == [10, 20, 50, 60]


def _rows(path) -> list[int]:
    lines = (path / "benchmark.csv").read_text().splitlines()[1:]
    return [int(line.split(",")[0]) for line in lines]


@pytest.mark.parametrize("schedule", ["log", "linear"])
def test_both_families_evaluate_at_the_same_points(tmp_path, schedule):
    """The paper's agent and a memory agent, one config: the memory agent evaluates exactly at
    the run's points (evaluation_timesteps), the paper's at the first trial end at or after
    each of the same points."""
    sets = [
        "body.mode=kinematic",
        "run.timesteps=5500",
        "run.stop_when_converged=false",
        f"benchmark.schedule={schedule}",
        "benchmark.evaluations=4",
    ]
    cfg = load_config(sets=[*sets, "agent.name=babbling"])
    points = evaluation_timesteps(cfg)
    assert points == ([1000, 2000, 5000, 5500] if schedule == "log" else [1375, 2750, 4125, 5500])
    run(cfg, tmp_path / "babbling", progress=False)
    assert _rows(tmp_path / "babbling") == points
    paper = load_config(sets=[*sets, "agent.name=intrinsic-goals"])
    assert benchmark_points(paper) == points
    run(paper, tmp_path / "paper", progress=False)
    ends = np.loadtxt(
        tmp_path / "paper" / "trials.csv", delimiter=",", skiprows=1, usecols=2
    ).astype(int)
    want = [int(ends[ends >= p].min()) for p in points[:-1]] + [5500]
    assert _rows(tmp_path / "paper") == want


# ----------------------------------------------------------------------------- log-AUC
def test_log_auc_of_known_curves():
    t = [1000, 2000, 5000, 10_000, 20_000, 50_000, 100_000]
    # success linear in log10 t from 0 at 1k to 1 at 100k: the area is half
    s = [(math.log10(x) - 3) / 2 for x in t]
    assert auc_log_timesteps(t, s) == pytest.approx(0.5, abs=1e-12)
    # 0 until 10k, then 1: a step at the end of the first of two decades, exact on these
    # points up to the trapezoid 5k-10k: (log10(10k) - log10(5k)) / 2 of 0..1
    step = [0, 0, 0, 1, 1, 1, 1]
    half = (1 - math.log10(5)) / 2  # the 5k-10k trapezoid's area (decades)
    assert auc_log_timesteps(t, step) == pytest.approx((1 + half) / 2, abs=1e-12)
    # points before 1,000 timesteps are off the axis (1k..T)
    assert auc_log_timesteps([100, 500, *t], [1, 1, *s]) == auc_log_timesteps(t, s)
    assert auc_log_timesteps([100, 500, *t], [1, 1, *s], start=0) > 0.5
    # a constant; fewer than two points from 1,000 on: none
    assert auc_log_timesteps(t, [0.3] * 7) == pytest.approx(0.3, abs=1e-15)
    assert auc_log_timesteps([250, 500, 1000], [0.1, 0.2, 0.3]) is None
    assert auc_span(t) == {"from": 1000, "to": 100_000, "decades": pytest.approx(2.0)}
    assert auc_span([250, 500, 1000]) is None


# ----------------------------------------------------------------------------- synthetic data
POINTS = [1000, 2000, 5000, 10_000, 20_000, 50_000, 100_000, 200_000]


def _agent(curves: np.ndarray) -> dict:
    """A per_agent entry of compare.json from per-seed success curves (n, P)."""
    seeds = [str(100 + i) for i in range(curves.shape[0])]
    mean = curves.mean(axis=0)
    sd = curves.std(axis=0, ddof=1) if len(seeds) > 1 else None
    return {
        "timesteps": list(POINTS),
        "seeds": [int(s) for s in seeds],
        "failed": [],
        "benchmark_success": {
            "mean": mean.tolist(),
            "per_seed": {s: curves[i].tolist() for i, s in enumerate(seeds)},
        },
        "coverage": {
            h: {"mean": 10.0, "n_sensors": 30, "fraction": [0.5] * 30} for h in ("left", "right")
        },
        "timing": {"timesteps_per_second": {"mean": None}},
        "summary": {
            "seeds": len(seeds),
            "final_success_mean": float(mean[-1]),
            "final_success_sd": None if sd is None else float(sd[-1]),
            "timesteps_to_50": None,
            "timesteps_to_90": None,
            "coverage_left_mean": 10.0,
            "coverage_right_mean": 10.0,
        },
    }


def _data(curves: dict[str, np.ndarray]) -> dict:
    agents = list(curves)
    per_agent = {a: _agent(c) for a, c in curves.items()}
    n = next(iter(curves.values())).shape[0]
    return {
        "agents": agents,
        "mode": "physics",
        "timesteps": POINTS[-1],
        "evaluations": 10,
        "schedule": "log",
        "base_seed": 0,
        "seeds": list(range(n)),
        "alignment": "(test)",
        "command": None,
        "per_agent": per_agent,
        "statistics": comparison_statistics(agents, per_agent),
    }


def _curves(rng, n: int, level: float, noise: float) -> np.ndarray:
    """n rising success curves on POINTS ending near ``level`` (in [0, 1], 1/100 steps)."""
    shape = np.linspace(0.2, 1.0, len(POINTS))
    c = level * shape[None, :] + rng.normal(0, noise, (n, len(POINTS)))
    return np.clip(np.round(c, 2), 0.0, 1.0)


def test_paragraph_claims_a_clear_difference():
    rng = np.random.default_rng(0)
    base = _curves(rng, 10, 0.4, 0.05)
    data = _data({"A": np.clip(base + 0.3, 0, 1), "B": base, "C": base + rng.normal(0, 0.02)})
    final = data["statistics"]["comparisons"]["final_success"]
    pairs = {(p["a"], p["b"]): p for p in final["pairs"]}
    ab = pairs[("A", "B")]
    assert ab["holm_p"] < 0.05 and ab["ci95"][0] > 0 and ab["verdict"] == "A > B"
    text = findings(data)
    assert "On the final success" in text and "A > B (A − B +30.0 pp [" in text
    assert "too few" not in text
    # matched budgets are metrics of their own, named by their point
    assert "On the success at 10,000 timesteps" in text
    assert "On the success at 100,000 timesteps" in text
    md = markdown(data)
    assert "| success at 10,000 (≤ 10,000) |" in md
    assert "on a log schedule" in md and "1,000, 2,000, 5,000" in md


def test_paragraph_claims_nothing_without_a_difference():
    rng = np.random.default_rng(1)
    a = _curves(rng, 12, 0.5, 0.02)
    # B differs from A seed by seed, by as much up as down: no difference on average
    d = np.array([0.01, 0.02, 0.03, 0.04, 0.05, 0.06] * 2) * np.repeat([1, -1], 6)
    b = a + d[:, None]
    assert (b > 0).all() and (b < 1).all()
    data = _data({"A": a, "B": b})
    text = findings(data)
    assert "A > B" not in text and "A < B" not in text
    assert text.count("not separated at n = 12 (A − B ") == 4  # four metrics
    for metric in data["statistics"]["comparisons"].values():
        (pair,) = metric["pairs"]
        assert pair["verdict"] == NOT_SEPARATED
        assert f"Holm p = {pair['holm_p']:.3f}" in text


def test_paragraph_says_when_the_seeds_are_too_few():
    rng = np.random.default_rng(2)
    base = _curves(rng, 4, 0.3, 0.05)
    data = _data({"A": np.clip(base + 0.5, 0, 1), "B": base})  # above on every seed
    text = findings(data)
    assert "A > B" not in text
    assert "Only n = 4 paired seed(s), too few for the paired tests" in text
    assert "the smallest two-sided p 4 seed(s) allow is 0.125" in text
    assert "not separated at n = 4 (A − B +50.0 pp [" in text
    assert "no pair can reach α = 0.05 in this family" in text


def test_a_significant_test_whose_interval_includes_zero_is_not_a_claim():
    # 11 small gains and one large loss: Wilcoxon p = 0.034 (the loss is one rank), but the
    # bootstrap interval of the mean difference straddles 0
    d = np.r_[np.arange(1, 12) * 0.01, -0.5]
    seeds = [str(i) for i in range(12)]
    values = {"A": dict(zip(seeds, 0.5 + d, strict=True)), "B": dict.fromkeys(seeds, 0.5)}
    (pair,) = pairwise_tests(values, ["A", "B"])["pairs"]
    assert pair["test"] == "wilcoxon" and pair["holm_p"] < 0.05
    assert pair["ci95"][0] < 0 < pair["ci95"][1]
    assert pair["verdict"] == NOT_SEPARATED


# ----------------------------------------------------------------------------- seeds
def test_seeds_warning_and_the_compare_default(tmp_path, monkeypatch, capsys):
    assert seeds_warning(MIN_SEEDS) is None and seeds_warning(40) is None
    assert "smallest two-sided p 5 seed(s) allow is 0.0625" in seeds_warning(5)
    planned = []

    def stop(sweep, **_kw):  # record the plan, run nothing
        planned.append(len(sweep.seeds))
        raise UserError("stopped here by the test")

    monkeypatch.setattr(compare_plan, "run_sweep", stop)
    argv = ["compare", "--agents", "random", "--mode", "kinematic", "--timesteps", "2000"]
    assert main([*argv, "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert planned == [10] and "warning" not in err
    assert main([*argv, "--seeds", "3", "--out", str(tmp_path / "b")]) == 2
    warning, error, *rest = capsys.readouterr().err.splitlines()
    assert planned == [10, 3] and not rest
    assert warning == (
        "mjgoals compare: warning: 3 paired seed(s) are too few for the paired tests: the "
        "smallest two-sided p 3 seed(s) allow is 0.25 (before Holm's correction; α = 0.05); "
        "use --seeds 10 or more"
    )
    assert "stopped here by the test" in error


def test_a_config_recorded_before_the_schedule_existed_reads_as_linear(tmp_path):
    """A run directory written before ``benchmark.schedule`` existed ran on the linear
    schedule: its config.toml (without the key) reads as linear, so it resumes and compares
    at the points it was evaluated at, not at today's default."""
    cfg = load_config(sets=["benchmark.schedule=linear", "run.timesteps=1000"])
    data = to_dict(cfg)
    del data["benchmark"]["schedule"]
    assert from_dict(data) == cfg
    assert from_dict(to_dict(load_config())).benchmark.schedule == "log"  # recorded: kept


def test_a_config_recorded_before_benchmark_v2_reads_as_v1():
    """A run recorded before ``benchmark.version`` existed evaluated the v1 targets: its
    config.toml reads as version 1, so a resumed run keeps appending v1 rows."""
    cfg = load_config(sets=["benchmark.version=1"])
    data = to_dict(cfg)
    del data["benchmark"]["version"]
    assert from_dict(data) == cfg
    assert from_dict(to_dict(load_config())).benchmark.version == 2  # recorded: kept
