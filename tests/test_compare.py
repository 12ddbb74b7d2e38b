"""``mjgoals compare``: aggregation from hand-written run directories in the contract format,
recomputed independently (csv + numpy, not the aggregation code); bad input is one line; an
end-to-end comparison on a tiny grid equals the recomputation and resumes as a no-op."""

from __future__ import annotations

import csv
import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from mjgoals.cli import main
from mjgoals.compare import (
    CompareOptions,
    aggregate_compare,
    align,
    nominal_points,
    parse_agents,
    plan_compare,
    read_benchmark,
    read_coverage,
    run_compare,
    write_compare,
)
from mjgoals.compare.plan import parse_factors, plan_arms
from mjgoals.config import to_toml
from mjgoals.errors import UserError
from mjgoals.run.rundir import write_json, write_marker, write_npz
from mjgoals.sweep.plan import write_or_check_spec

HEADER = "timestep,success_rate,reached_any_rate,n_targets,success_left,success_right"
N_TARGETS = 96


# ----------------------------------------------------------------------------- fixtures
def write_run(
    path: Path,
    cfg,
    *,
    timesteps: list[int],
    success: list[float],
    counts: np.ndarray,
    finished: bool = True,
    summary_extra: dict | None = None,
) -> None:
    """A run directory in the contract format, written by hand."""
    path.mkdir(parents=True, exist_ok=True)
    write_marker(path, "run")
    (path / "config.toml").write_text(to_toml(cfg))
    lines = [HEADER]
    for t, s in zip(timesteps, success, strict=True):
        left, right = s * 0.9, min(1.0, s * 1.1)
        lines.append(f"{t},{s!r},{min(1.0, s + 0.1)!r},{N_TARGETS},{left!r},{right!r}")
    (path / "benchmark.csv").write_text("\n".join(lines) + "\n")
    write_npz(path / "coverage.npz", {"counts": counts.astype(np.int64)})
    summary = {
        "seed": cfg.run.seed,
        "finished": finished,
        "timesteps": timesteps[-1],
        "agent": cfg.agent.name,
        "benchmark_success": success[-1],
        "wall_seconds": 2.0,
        "timesteps_per_second": timesteps[-1] / 2.0,
        "coverage": {"left": int((counts[0] > 0).sum()), "right": int((counts[1] > 0).sum())},
    }
    summary.update(summary_extra or {})
    write_json(path / "summary.json", summary)


OPTS = CompareOptions(
    agents=("intrinsic-goals", "random"),
    seeds=3,
    mode="kinematic",
    timesteps=1000,
    evaluations=4,
    sets=("benchmark.schedule=linear",),
)


def fake_compare(out: Path, opts: CompareOptions = OPTS, *, seed: int = 0):
    """A comparison directory (its real sweep spec) whose runs are written by hand: the paper's
    agent evaluated at trial ends a little after each nominal point, the others exactly at it."""
    rng = np.random.default_rng(seed)
    sweep = plan_compare(out, opts)
    write_or_check_spec(sweep, ["mjgoals", "compare", "--fake"])
    points = nominal_points(
        opts.timesteps, opts.evaluations, schedule=sweep.base.benchmark.schedule
    )
    for run in sweep.runs:
        paper = run.cfg.agent.name == "intrinsic-goals"
        ts = [min(p + int(rng.integers(0, 40)), opts.timesteps) if paper else p for p in points]
        ts[-1] = opts.timesteps
        success = np.sort(rng.integers(0, N_TARGETS + 1, len(ts)) / N_TARGETS).tolist()
        counts = rng.integers(0, 50, (2, 30)) * (rng.random((2, 30)) < 0.6)
        write_run(sweep.run_dir(run), run.cfg, timesteps=ts, success=success, counts=counts)
    return sweep


def recompute(sweep_dir: Path) -> dict:
    """compare.json's numbers recomputed from the run directories with csv + numpy alone."""
    spec = json.loads((sweep_dir / "sweep_spec.json").read_text())
    base = spec["base_config"]
    T, E = base["run"]["timesteps"], base["benchmark"]["evaluations"]
    if base["benchmark"]["schedule"] == "log":  # 1-2-5 per decade from 1,000, then T
        points = [m * 10**d for d in range(3, 10) for m in (1, 2, 5) if m * 10**d < T] + [T]
    else:
        points = [k * T // E for k in range(1, E + 1)] if E else [T]
    out: dict = {}
    for r in spec["runs"]:
        agent = spec["points"][r["point"]]["values"]["agent.name"]
        run_dir = sweep_dir / "runs" / r["name"]
        with open(run_dir / "benchmark.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        ts = [int(row["timestep"]) for row in rows]
        picked, j = [], 0
        for p in points:
            while ts[j] < p:
                j += 1
            picked.append(float(rows[j]["success_rate"]))
            j += 1
        with np.load(run_dir / "coverage.npz", allow_pickle=False) as z:
            covered = z["counts"] > 0
        a = out.setdefault(agent, {"seeds": [], "success": [], "covered": []})
        a["seeds"].append(str(r["seed"]))
        a["success"].append(picked)
        a["covered"].append(covered)
    for a in out.values():
        s = np.array(a["success"])
        c = np.array(a["covered"])  # (n_seeds, 2, 30)
        a["points"] = points
        a["mean"] = s.mean(axis=0)
        a["sd"] = s.std(axis=0, ddof=1)
        a["min"], a["max"] = s.min(axis=0), s.max(axis=0)
        a["n_covered"] = c.sum(axis=2)  # (n_seeds, 2)
        a["fraction"] = c.mean(axis=0)  # (2, 30)
        a["t50"] = next((p for p, m in zip(points, a["mean"], strict=True) if m >= 0.5), None)
        a["t90"] = next((p for p, m in zip(points, a["mean"], strict=True) if m >= 0.9), None)
    return out


def check_against_recomputation(data: dict, sweep_dir: Path) -> None:
    ref = recompute(sweep_dir)
    assert set(ref) == set(data["per_agent"])
    for agent, r in ref.items():
        a = data["per_agent"][agent]
        assert a["timesteps"] == r["points"]
        assert a["seeds"] == [int(s) for s in r["seeds"]]
        b = a["benchmark_success"]
        assert list(b["per_seed"]) == r["seeds"]
        assert [b["per_seed"][s] for s in r["seeds"]] == [list(x) for x in r["success"]]
        for key in ("mean", "sd", "min", "max"):
            np.testing.assert_allclose(b[key], r[key], rtol=1e-12, atol=0)
        for h, hand in enumerate(("left", "right")):
            cov = a["coverage"][hand]
            assert [cov["per_seed"][s] for s in r["seeds"]] == r["n_covered"][:, h].tolist()
            assert cov["mean"] == pytest.approx(r["n_covered"][:, h].mean(), rel=1e-12)
            np.testing.assert_allclose(cov["fraction"], r["fraction"][h], rtol=1e-12)
        s = a["summary"]
        assert s["final_success_mean"] == pytest.approx(r["mean"][-1], rel=1e-12)
        assert s["timesteps_to_50"] == r["t50"]
        assert s["timesteps_to_90"] == r["t90"]


# ----------------------------------------------------------------------------- alignment
def test_nominal_points_and_alignment():
    assert nominal_points(1000, 4, schedule="linear") == [250, 500, 750, 1000]
    assert nominal_points(1000, 0, schedule="linear") == [1000]
    assert nominal_points(1001, 2, schedule="linear") == [500, 1001]
    with pytest.raises(UserError, match="fewer than --evaluations"):
        nominal_points(3, 4, schedule="linear")
    assert nominal_points(1000, 4) == [1000]  # the default, log: from 1,000, then T
    assert nominal_points(3, 4) == [3]
    log = [1000, 2000, 5000, 10_000, 20_000, 50_000, 100_000, 200_000, 250_000]
    assert nominal_points(250_000, 4) == nominal_points(250_000, 0) == log
    # exact evaluations, and a paper-like trial end a little after each point
    assert align(np.array([250, 500, 750, 1000]), [250, 500, 750, 1000]).tolist() == [0, 1, 2, 3]
    assert align(np.array([263, 541, 799, 1000]), [250, 500, 750, 1000]).tolist() == [0, 1, 2, 3]
    # a row is used once: two points cannot share one late evaluation
    with pytest.raises(UserError, match="at or after timestep 1000"):
        align(np.array([10, 620, 700, 1000]), [250, 500, 750, 1000])
    with pytest.raises(UserError, match="at or after timestep 750"):
        align(np.array([620, 700]), [250, 500, 750])
    assert align(np.array([100, 260, 300, 510]), [250, 500]).tolist() == [1, 3]


# ----------------------------------------------------------------------------- aggregation
def test_aggregation_matches_independent_recomputation(tmp_path):
    sweep = fake_compare(tmp_path / "cmp")
    data = aggregate_compare(sweep.out)
    assert data["complete"]
    assert data["agents"] == ["intrinsic-goals", "random"]
    assert data["seeds"] == sweep.seeds
    check_against_recomputation(data, sweep.out)
    # the paper agent's evaluated_at are its own trial ends, aligned onto the nominal points
    at = data["per_agent"]["intrinsic-goals"]["benchmark_success"]["evaluated_at"]
    pts = data["per_agent"]["intrinsic-goals"]["timesteps"]
    for ts in at.values():
        assert all(t >= p for t, p in zip(ts, pts, strict=True))
    assert data["per_agent"]["random"]["benchmark_success"]["evaluated_at"] == {
        str(s): pts for s in sweep.seeds
    }
    # paired: the same seeds for every agent
    assert data["per_agent"]["random"]["seeds"] == data["per_agent"]["intrinsic-goals"]["seeds"]

    paths = write_compare(sweep.out, data)
    on_disk = json.loads(paths["json"].read_text())
    check_against_recomputation(on_disk, sweep.out)
    for key in ("success", "coverage"):
        assert paths[key].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with open(paths["csv"], newline="") as fh:
        rows = {r["agent"]: r for r in csv.DictReader(fh)}
    ref = recompute(sweep.out)
    for agent, r in ref.items():
        assert float(rows[agent]["final_success_mean"]) == pytest.approx(r["mean"][-1], rel=1e-5)
        assert float(rows[agent]["final_success_sd"]) == pytest.approx(r["sd"][-1], rel=1e-5)
        for level in ("50", "90"):
            want = r[f"t{level}"]
            assert rows[agent][f"timesteps_to_{level}"] == ("never" if want is None else str(want))
        left = float(rows[agent]["coverage_left_mean"])
        assert left == pytest.approx(r["n_covered"][:, 0].mean(), rel=1e-5)
    md = paths["md"].read_text()
    assert "mjgoals compare --fake" in md
    assert "success_vs_timesteps.png" in md and "coverage.png" in md
    best = max(ref, key=lambda a: ref[a]["mean"][-1])
    assert f"{best} has the highest benchmark success" in md


def test_thresholds_and_never(tmp_path):
    sweep = plan_compare(tmp_path / "cmp", OPTS)
    write_or_check_spec(sweep)
    counts = np.zeros((2, 30), np.int64)
    counts[0, :5] = 3
    for run in sweep.runs:
        good = run.cfg.agent.name == "intrinsic-goals"
        success = [0.2, 0.55, 0.95, 1.0] if good else [0.0, 0.0, 0.01, 0.02]
        write_run(
            sweep.run_dir(run),
            run.cfg,
            timesteps=[250, 500, 750, 1000],
            success=success,
            counts=counts,
        )
    data = aggregate_compare(sweep.out)
    s = data["per_agent"]["intrinsic-goals"]["summary"]
    assert (s["timesteps_to_50"], s["timesteps_to_90"]) == (500, 750)
    assert s["final_success_sd"] == 0.0
    r = data["per_agent"]["random"]["summary"]
    assert (r["timesteps_to_50"], r["timesteps_to_90"]) == (None, None)
    timing = data["per_agent"]["random"]["timing"]
    assert timing["timesteps_per_second"]["mean"] == 500.0
    assert timing["benchmark_seconds"] == {
        "mean": None,
        "per_seed": dict.fromkeys([str(x) for x in sweep.seeds]),
    }
    assert r["coverage_left_mean"] == 5.0 and r["coverage_right_mean"] == 0.0
    cov = data["per_agent"]["random"]["coverage"]["left"]["fraction"]
    assert cov[:5] == [1.0] * 5 and cov[5:] == [0.0] * 25
    paths = write_compare(sweep.out, data)
    text = paths["csv"].read_text()
    assert "random,3/3," in text and ",never,never," in text
    md = paths["md"].read_text()
    # above on every seed, but 3 seeds cannot separate them: no claim, the numbers instead
    assert "Only n = 3 paired seed(s), too few for the paired tests" in md
    assert "smallest two-sided p 3 seed(s) allow is 0.250" in md
    assert "not separated at n = 3 (intrinsic-goals − random +" in md
    assert "intrinsic-goals > random" not in md


def test_unusable_runs_are_reported_not_used(tmp_path):
    sweep = fake_compare(tmp_path / "cmp")
    runs = [r for r in sweep.runs if r.cfg.agent.name == "random"]
    (sweep.run_dir(runs[0]) / "benchmark.csv").unlink()
    s1 = sweep.run_dir(runs[1]) / "summary.json"
    summary = json.loads(s1.read_text())
    summary["coverage"]["left"] += 1
    s1.write_text(json.dumps(summary))
    paper = [r for r in sweep.runs if r.cfg.agent.name == "intrinsic-goals"]
    s2 = sweep.run_dir(paper[2]) / "summary.json"
    summary = json.loads(s2.read_text())
    summary["finished"] = False
    s2.write_text(json.dumps(summary))
    # a run whose config.toml is another agent's, and one whose seed is another seed's
    (sweep.run_dir(paper[0]) / "config.toml").write_text(to_toml(runs[0].cfg))
    (sweep.run_dir(paper[1]) / "config.toml").write_text(to_toml(paper[0].cfg))
    data = aggregate_compare(sweep.out, errors={paper[2].name: "RuntimeError: boom"})
    assert not data["complete"]
    rnd = data["per_agent"]["random"]
    assert rnd["runs"] == [runs[2].name] and rnd["seeds"] == [runs[2].seed]
    errors = {f["name"]: f["error"] for f in rnd["failed"]}
    assert "missing benchmark.csv" in errors[runs[0].name]
    assert "coverage.left" in errors[runs[1].name]
    assert rnd["benchmark_success"]["sd"] is None  # one seed left
    ig = data["per_agent"]["intrinsic-goals"]
    assert ig["runs"] == [] and ig["summary"]["final_success_mean"] is None
    errors = {f["name"]: f["error"] for f in ig["failed"]}
    assert "disagrees with config.toml agent.name 'random'" in errors[paper[0].name]
    assert f"run.seed {paper[0].seed}, expected {paper[1].seed}" in errors[paper[1].name]
    assert errors[paper[2].name] == "RuntimeError: boom"
    paths = write_compare(sweep.out, data)  # figures and summary still drawn
    md = paths["md"].read_text()
    assert "5 planned run(s) are not in these numbers" in md
    assert "| intrinsic-goals | 0/3 | - |" in md


def test_run_of_another_length_is_not_used(tmp_path):
    sweep = fake_compare(tmp_path / "cmp")
    run = sweep.runs[0]
    cfg = run.cfg
    short = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, timesteps=500))
    write_run(
        sweep.run_dir(run),
        short,
        timesteps=[125, 250, 375, 500],
        success=[0.1, 0.2, 0.3, 0.4],
        counts=np.ones((2, 30)),
    )
    data = aggregate_compare(sweep.out)
    failed = data["per_agent"][cfg.agent.name]["failed"]
    assert [f["name"] for f in failed] == [run.name]
    assert "expected 1000" in failed[0]["error"]


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("timestep,success\n1,0.5\n", "header"),
        (HEADER + "\n", "no evaluation rows"),
        (HEADER + "\n500,0.5,0.6,96,0.5,0.5\n400,0.5,0.6,96,0.5,0.5\n", "do not increase"),
        (HEADER + "\n500,1.5,0.6,96,0.5,0.5\n", r"success_rate must be in \[0, 1\]"),
        (HEADER + "\n500,nan,0.6,96,0.5,0.5\n", "success_rate"),
        (HEADER + "\n500,0.5,0.6,96,0.5\n", "line 2"),
        (HEADER + "\n500.5,0.5,0.6,96,0.5,0.5\n", "timestep must be positive integers"),
        (HEADER + "\n500,0.5,0.6,96,0.5,0.5", "truncated"),
    ],
)
def test_bad_benchmark_csv_is_one_line(tmp_path, text, match):
    p = tmp_path / "benchmark.csv"
    p.write_text(text)
    with pytest.raises(UserError, match=match) as info:
        read_benchmark(p)
    assert "\n" not in str(info.value)


def test_benchmark_csv_hand_columns_may_be_empty(tmp_path):
    p = tmp_path / "benchmark.csv"
    p.write_text(HEADER + "\n500,0.25,0.5,96,,0.5\n")
    cols = read_benchmark(p)
    assert np.isnan(cols["success_left"][0]) and cols["success_rate"][0] == 0.25


def test_bad_coverage_npz_is_one_line(tmp_path):
    p = tmp_path / "coverage.npz"
    np.savez(p, counts=np.zeros((2, 29), np.int64))
    with pytest.raises(UserError, match=r"\(2, 30\)"):
        read_coverage(p, n_sensors=30)
    np.savez(p, counts=np.array([{"x": 1}, None], dtype=object))  # a pickle: never loaded
    with pytest.raises(UserError, match="corrupt"):
        read_coverage(p, n_sensors=30)
    np.savez(p, other=np.zeros(3))
    with pytest.raises(UserError, match="lacks"):
        read_coverage(p, n_sensors=30)
    np.savez(p, counts=-np.ones((2, 30), np.int64))
    with pytest.raises(UserError, match="non-negative"):
        read_coverage(p, n_sensors=30)


# ----------------------------------------------------------------------------- bad input
def test_parse_agents():
    assert parse_agents("intrinsic-goals,random") == ("intrinsic-goals", "random")
    assert parse_agents(" random , uniform-goals") == ("random", "uniform-goals")
    for text, match in [
        ("random,nope", "unknown agent 'nope'"),
        ("random,random", "random given twice"),
        ("random,", "comma-separated"),
        ("", "comma-separated"),
    ]:
        with pytest.raises(UserError, match=match):
            parse_agents(text)


def test_unavailable_agent_is_refused_before_anything_runs(monkeypatch, tmp_path):
    import mjgoals.agents

    monkeypatch.setitem(mjgoals.agents.AGENTS, "babbling", "mjgoals.agents.no_such_module")
    with pytest.raises(UserError, match="agent 'babbling' is not part of this mjgoals"):
        parse_agents("random,babbling")
    opts = CompareOptions(**{**OPTS.__dict__, "agents": ("random", "babbling")})
    with pytest.raises(UserError, match="agent 'babbling'"):
        plan_compare(tmp_path / "cmp", opts)
    assert not (tmp_path / "cmp").exists()


CLI = ["compare", "--mode", "kinematic", "--timesteps", "2000", "--evaluations", "2"]


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--agents", "intrinsic-goals,bogus", "--seeds", "2"], "unknown agent 'bogus'"),
        (["--agents", "random", "--seeds", "0"], "--seeds must be >= 1, got 0"),
        (["--agents", "random", "--seeds", "2", "--set", "agent.name=rl"], "set by --agents"),
        (["--agents", "random", "--seeds", "2", "--set", "run.seed=3"], "--set run.seed"),
        (["--agents", "random", "--seeds", "2", "--set", "nope.x=1"], "nope"),
        (
            ["--agents", "random", "--seeds", "2", "--evaluations", "5000"]
            + ["--set", "benchmark.schedule=linear"],
            "evaluations",
        ),
        (["--agents", "random", "--seeds", "2", "--workers", "0"], "--workers must be >= 1"),
    ],
)
def test_bad_input_is_one_line_before_anything_runs(tmp_path, capsys, extra, match):
    out = tmp_path / "cmp"
    assert main([*CLI, "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mjgoals compare: error: ") and err.count("\n") == 1, err
    assert match in err
    assert not out.exists()


def test_rerun_with_other_options_is_refused(tmp_path):
    sweep = fake_compare(tmp_path / "cmp")
    other = CompareOptions(**{**OPTS.__dict__, "timesteps": 2000})
    with pytest.raises(UserError, match="holds a different sweep"):
        run_compare(sweep.out, other, progress=False, echo=False)


# ----------------------------------------------------------------------------- end to end
@pytest.mark.slow
def test_end_to_end_tiny_grid_and_resume(tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = [
        "compare",
        "--agents",
        "intrinsic-goals,random",
        "--seeds",
        "2",
        "--mode",
        "kinematic",
        "--timesteps",
        "20000",
        "--evaluations",
        "2",
        "--workers",
        "1",
        "--no-progress",
        "--out",
        str(out),
    ]
    rc = main(argv)
    runs = sorted((out / "runs").iterdir())
    assert len(runs) == 4
    assert all((r / "benchmark.csv").is_file() for r in runs)
    assert rc == 0, capsys.readouterr().err
    data = json.loads((out / "compare.json").read_text())
    assert data["complete"] and data["timesteps"] == 20000 and data["evaluations"] == 2
    assert data["per_agent"]["random"]["timesteps"] == [1000, 2000, 5000, 10000, 20000]  # log
    check_against_recomputation(data, out)
    for name in ("compare.csv", "compare.md", "success_vs_timesteps.png", "coverage.png"):
        assert (out / name).is_file()
    # the runs' own configs record what ran
    for r in runs:
        text = (r / "config.toml").read_text()
        assert "stop_when_converged = false" in text and "evaluations = 2" in text

    before = {p: (p.stat().st_mtime_ns, p.read_bytes()) for r in runs for p in sorted(r.iterdir())}
    compare_json = (out / "compare.json").read_bytes()
    capsys.readouterr()
    assert main(argv) == 0
    sweep_json = json.loads((out / "sweep.json").read_text())
    assert sweep_json["invocation"]["runs_executed"] == 0
    after = {p: (p.stat().st_mtime_ns, p.read_bytes()) for r in runs for p in sorted(r.iterdir())}
    assert after == before
    assert (out / "compare.json").read_bytes() == compare_json

    # a run lost entirely is run again, alone, and gives the same numbers (seeded runs)
    shutil.rmtree(runs[1])
    assert main(argv) == 0
    sweep_json = json.loads((out / "sweep.json").read_text())
    assert sweep_json["invocation"]["runs_executed"] == 1
    again = json.loads((out / "compare.json").read_text())
    first = json.loads(compare_json)
    for d in (again, first):  # the runs' own wall-clock measures differ, nothing else
        for a in d["per_agent"].values():
            assert a["timing"]["timesteps_per_second"]["mean"] > 0
            del a["timing"]
    assert again == first


# ----------------------------------------------------------------------------- factorial
def test_factorial_plan_builds_the_applicable_arms():
    factors = parse_factors(["recall.rule=som-winner,nearest-match", "recall.capacity=0,25,100"])
    assert factors == (
        ("recall.rule", ("som-winner", "nearest-match")),
        ("recall.capacity", ("0", "25", "100")),
    )
    arms, notes = plan_arms(("intrinsic-goals", "babbling", "knowledge"), factors)
    assert [a.name for a in arms] == [
        "intrinsic-goals",
        "intrinsic-goals[nearest-match]",
        "babbling",
        "babbling[capacity=25]",
        "babbling[capacity=100]",
        "knowledge",
    ]
    by = {a.name: a for a in arms}
    assert by["intrinsic-goals[nearest-match]"].sets == (
        "recall.rule=nearest-match",
        "recall.capacity=0",
    )
    assert by["babbling[capacity=25]"].sets == ("recall.capacity=25",)
    assert by["knowledge"].sets == ("recall.capacity=0",)
    # every arm or factor left out is said, in one line each
    assert all("\n" not in n for n in notes)
    assert "arm intrinsic-goals[recall.capacity=25] not made" in notes[0]
    assert any("no value applies to babbling" in n for n in notes)
    assert any("no value applies to knowledge" in n and "recall.rule" in n for n in notes)
    assert any(n.startswith("arm knowledge[recall.capacity=100] not made") for n in notes)


@pytest.mark.parametrize(
    ("factor", "match"),
    [
        ("recall.rule", "expected KEY=V1,V2"),
        ("recall.pace=1,2", "KEY one of recall.rule, recall.capacity"),
        ("recall.rule=", "comma-separated list"),
        ("recall.rule=som-winner,,x", "comma-separated list"),
        ("recall.rule=som-winner,som-winner", "som-winner given twice"),
        ("recall.rule=bogus", "unknown rule 'bogus'"),
        ("recall.capacity=-1", "not an integer"),
        ("recall.capacity=1e3", "not an integer"),
    ],
)
def test_bad_factor_is_one_line_before_anything_runs(tmp_path, capsys, factor, match):
    out = tmp_path / "cmp"
    argv = [*CLI, "--out", str(out), "--agents", "random", "--seeds", "1", "--factor", factor]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("mjgoals compare: error: ") and err.count("\n") == 1, err
    assert match in err
    assert not out.exists()


def test_factor_given_twice_and_reserved_recall_set(tmp_path, capsys):
    out = tmp_path / "cmp"
    base = [*CLI, "--out", str(out), "--agents", "random", "--seeds", "1"]
    f = ["--factor", "recall.capacity=0", "--factor", "recall.capacity=25"]
    assert main([*base, *f]) == 2
    assert "recall.capacity given twice" in capsys.readouterr().err
    assert main([*base, "--set", "recall.rule=nearest-match"]) == 2
    assert "set by --factor" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.slow
def test_end_to_end_factorial(tmp_path, capsys):
    out = tmp_path / "cmp"
    opts = CompareOptions(
        agents=("intrinsic-goals", "babbling"),
        seeds=2,
        mode="kinematic",
        timesteps=3000,
        evaluations=1,
        factors=parse_factors(["recall.rule=som-winner,nearest-match", "recall.capacity=0,5"]),
    )
    result = run_compare(out, opts, progress=False, echo=False)
    fact = result["compare"]["factorial"]
    assert list(fact["arms"]) == [
        "intrinsic-goals",
        "intrinsic-goals[nearest-match]",
        "babbling",
        "babbling[capacity=5]",
    ]
    assert json.loads((out / "factorial.json").read_text()) == fact
    assert "## Factorial" in (out / "compare.md").read_text()
    per_agent = result["compare"]["per_agent"]
    for name, arm in fact["arms"].items():
        # paired: every arm has the same seeds, in the same order
        assert [r["seed"] for r in arm["runs"]] == per_agent[arm["agent"]]["seeds"]
        for r in arm["runs"]:
            assert 0.0 <= r["success_rate"] <= 1.0
            # each run's directory records the arm's settings
            rec = json.loads((out / "runs" / r["run"] / f"{_label(r['recall'])}.json").read_text())
            assert rec["recall"] == r["recall"]
        if name == arm["agent"]:  # the agent's own recall reproduces the run's final success
            per_seed = per_agent[name]["benchmark_success"]["per_seed"]
            finals = [per_seed[str(s)][-1] for s in per_agent[name]["seeds"]]
            assert [r["success_rate"] for r in arm["runs"]] == finals
        else:
            pd = arm["paired_difference"]
            own = fact["arms"][arm["agent"]]["runs"]
            assert pd["per_seed"] == [
                a["success_rate"] - b["success_rate"] for a, b in zip(arm["runs"], own, strict=True)
            ]
    # the arms' paired tests: each arm against its agent's own, and (capacity 5 is not the
    # paper agent's 25 goals) no two agents at matched recall; 2 seeds cannot separate
    st = fact["statistics"]
    pairs = st["comparisons"]["success"]["pairs"]
    assert [(p["a"], p["b"], p["kind"]) for p in pairs] == [
        ("intrinsic-goals[nearest-match]", "intrinsic-goals", "recall"),
        ("babbling[capacity=5]", "babbling", "recall"),
    ]
    for p in pairs:
        assert p["n"] == 2 and p["verdict"] == "not separated" and not p["can_reach_alpha"]
        assert p["mean_difference"] == pytest.approx(
            fact["arms"][p["a"]]["paired_difference"]["mean"]
        )
    assert st["goal_count"] == 25
    assert (out / "factorial.png").is_file()
    md = (out / "compare.md").read_text()
    assert "No two agents have arms at matched recall" in md
    # a re-run evaluates nothing again (the recall files are reused) and gives the same
    again = run_compare(out, opts, progress=False, echo=False)
    assert again["compare"]["factorial"] == fact


def _label(recall: dict) -> str:
    from mjgoals.run.evaluate import recall_label

    return recall_label(recall)
