"""``mjgoals tune`` and ``mjgoals compare --tuned`` (docs/compare.md, "Tuning"): the seeded
search is deterministic and gives every agent exactly B distinct configurations, development
and test seeds are disjoint, the best configuration by the criterion is chosen (checked against
a recomputation from hand-written run directories), a tuned comparison runs the chosen settings
on the test set and records the tune.json with its hash, and bad spaces / budgets / seeds are
one line."""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from mjgoals.cli import main
from mjgoals.compare import CompareOptions, plan_compare
from mjgoals.compare.tune import (
    DEV_BASE_SEED,
    SearchSpace,
    TuneOptions,
    benchmark_record,
    check_points,
    draw_configurations,
    load_spaces,
    parse_spaces,
    plan_tune,
    read_tuned,
    set_label,
    tune_data,
    write_tune,
)
from mjgoals.config import load_config, to_toml
from mjgoals.errors import UserError
from mjgoals.run.rundir import write_json, write_marker, write_npz
from mjgoals.sweep import derive_seeds
from mjgoals.sweep.plan import write_spec

ALL = ("intrinsic-goals", "uniform-goals", "random", "babbling", "knowledge", "goal-babbling", "rl")
TINY = TuneOptions(
    agents=("intrinsic-goals", "babbling"), mode="kinematic", timesteps=3000, budget=2, dev_seeds=1
)


# ----------------------------------------------------------------------------- the search
def test_shipped_spaces_give_every_agent_three_knobs_and_the_default_budget():
    spaces, digest = load_spaces()
    assert set(ALL) <= set(spaces) and len(digest) == 64
    for agent, space in spaces.items():
        assert len(space.knobs) == 3, agent  # a comparable number of knobs
        assert space.size >= 8, agent  # the default budget fits every space
    keys = dict(spaces["intrinsic-goals"].knobs)
    assert {"goal_generator.grid_side", "goal_selector.temperature", "recall.rule"} == set(keys)


def test_search_is_deterministic_and_draws_b_distinct_configurations():
    spaces, _ = load_spaces()
    for space in spaces.values():
        a = draw_configurations(space, 8, search_seed=0)
        assert a == draw_configurations(space, 8, search_seed=0)
        assert len(a) == 8 and len(set(a)) == 8 and all(0 <= i < space.size for i in a)
    others = [
        draw_configurations(s, 8, search_seed=1) != draw_configurations(s, 8, search_seed=0)
        for s in spaces.values()
    ]
    assert all(others)  # another search seed, another draw (for these spaces: every agent)
    # the whole space when the budget is its size; each configuration is the product's entry
    space = SearchSpace("babbling", (("babbling.hold", ("1", "3")), ("babbling.speed", ("0.1",))))
    assert sorted(draw_configurations(space, 2, search_seed=5)) == [0, 1]
    assert space.configuration(1) == {"babbling.hold": "3", "babbling.speed": "0.1"}


def test_plan_gives_every_agent_exactly_b_configurations_on_the_same_dev_seeds(tmp_path):
    agents = ALL[:-1]  # rl needs its optional extra to be planned (its space is checked above)
    opts = TuneOptions(agents=agents, mode="kinematic", timesteps=2000, dev_seeds=2)
    sweep, plan = plan_tune(tmp_path / "t", opts)
    again, plan2 = plan_tune(tmp_path / "t", opts)
    assert plan == plan2 and [r.cfg for r in sweep.runs] == [r.cfg for r in again.runs]
    assert plan["budget"] == 8 and plan["dev_seeds"]["base_seed"] == DEV_BASE_SEED
    dev = derive_seeds(DEV_BASE_SEED, 2)
    assert plan["dev_seeds"]["seeds"] == dev
    for agent in agents:
        confs = plan["configurations"][agent]
        assert len(confs) == 8 and len({c["index"] for c in confs}) == 8
        runs = [r for r in sweep.runs if r.cfg.agent.name == agent]
        assert len(runs) == 8 * 2 and sorted({r.seed for r in runs}) == sorted(dev)
        for conf in confs:  # each run's config has its configuration's settings
            cfgs = [r.cfg for r in runs if r.name.startswith(conf["label"] + "__")]
            assert len(cfgs) == 2
            for key, value in conf["settings"].items():
                section, field = key.split(".")
                got = getattr(getattr(cfgs[0], section), field)
                assert str(got) == value or repr(got) == value, (key, got, value)
    assert all(r.cfg.benchmark.set == "dev" for r in sweep.runs)
    assert all(r.cfg.run.stop_when_converged is False for r in sweep.runs)


def test_dev_and_test_seeds_are_disjoint(tmp_path):
    dev = set(derive_seeds(DEV_BASE_SEED, 50))
    for base in (0, 1, 7, 999):
        assert not dev & set(derive_seeds(base, 50))
    with pytest.raises(UserError, match="--dev-base-seed must be >= 1000"):
        plan_tune(tmp_path / "t", dataclasses.replace(TINY, dev_base_seed=999))


def test_a_different_search_on_the_same_directory_is_refused(tmp_path):
    sweep, _ = plan_tune(tmp_path / "t", TINY)
    write_spec(sweep)
    check_points(sweep)  # the same plan: fine
    other, _ = plan_tune(tmp_path / "t", dataclasses.replace(TINY, search_seed=3))
    with pytest.raises(UserError, match="other configurations"):
        check_points(other)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (b"[nobody]\n'babbling.hold' = [1]\n", "is not an agent"),
        (b"[babbling]\n'babbling.hold' = []\n", "non-empty list"),
        (b"[babbling]\n'babbling.hold' = 3\n", "non-empty list"),
        (b"[babbling]\n'babbling.hold' = [3, 3]\n", "given twice"),
        (b"[babbling]\n'babbling.hold' = [0]\n", r"babbling.hold = 0"),
        (b"[babbling]\n'babbling.nope' = [1]\n", "babbling.nope"),
        (b"[babbling]\n'knowledge.epsilon' = [0.1]\n", "not a setting of agent babbling"),
        (b"[babbling]\n'benchmark.set' = ['test']\n", "not tunable"),
        (b"[babbling]\n'run.timesteps' = [10]\n", "not tunable"),
        (b"[babbling]\n'recall.capacity' = [25]\n", "not tunable"),
        (b"[babbling]\n'recall.rule' = ['som-winner']\n", "does not apply to agent babbling"),
        (b"[babbling]\nhold = [1]\n", "section.key"),
        (b"[babbling]\n'babbling.hold' = [[1]]\n", "numbers, strings or booleans"),
        (b"[babbling\n", "not a TOML file"),
        (b"babbling = 3\n", "must be a table"),
    ],
)
def test_bad_search_space_is_one_line(text, match):
    with pytest.raises(UserError, match=match) as info:
        parse_spaces(text, where="spaces.toml")
    assert "\n" not in str(info.value) and "spaces.toml" in str(info.value)


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--budget", "0"], r"--budget must be an integer in \[1, 1000\]"),
        (["--budget", "40"], "holds 32 configurations, fewer than the budget 40"),
        (["--seeds", "0"], "--seeds must be >= 1"),
        (["--dev-base-seed", "5"], "--dev-base-seed must be >= 1000"),
        (["--search-seed", "-1"], "--search-seed must be in"),
        (["--set", "benchmark.set=test"], "set by the tune"),
        (["--set", "recall.rule=nearest-match"], "--set recall.rule"),
        (["--spaces", "/nonexistent/spaces.toml"], "no such file"),
    ],
)
def test_bad_tune_input_is_one_line_before_anything_runs(tmp_path, capsys, extra, match):
    out = tmp_path / "t"
    argv = ["tune", "--agents", "intrinsic-goals,babbling", "--mode", "kinematic"]
    argv += ["--timesteps", "2000", "--out", str(out), "--no-progress", *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("mjgoals tune: error:") and "\n" not in err
    assert re.search(match, err), err
    assert not out.exists()


def test_spaces_file_without_an_agent_is_refused(tmp_path, capsys):
    spaces = tmp_path / "s.toml"
    spaces.write_text("[babbling]\n'babbling.hold' = [1, 3]\n")
    argv = ["tune", "--agents", "intrinsic-goals,babbling", "--mode", "kinematic"]
    argv += ["--timesteps", "2000", "--out", str(tmp_path / "t"), "--spaces", str(spaces)]
    assert main(argv) == 2
    assert "no search space for intrinsic-goals" in capsys.readouterr().err


# --------------------------------------------------------------- scoring on written runs
def write_run(path: Path, cfg, *, timesteps: list[int], success: list[float]) -> None:
    """A finished run directory in the contract format, written by hand."""
    path.mkdir(parents=True, exist_ok=True)
    write_marker(path, "run")
    (path / "config.toml").write_text(to_toml(cfg))
    lines = ["timestep,success_rate,reached_any_rate,n_targets,success_left,success_right"]
    lines += [f"{t},{s!r},{s!r},90,{s!r},{s!r}" for t, s in zip(timesteps, success, strict=True)]
    (path / "benchmark.csv").write_text("\n".join(lines) + "\n")
    write_npz(path / "coverage.npz", {"counts": np.ones((2, 30), np.int64)})
    write_json(
        path / "summary.json",
        {
            "seed": cfg.run.seed,
            "finished": True,
            "timesteps": timesteps[-1],
            "agent": cfg.agent.name,
            "wall_seconds": 1.0,
        },
    )


def recompute_best(sweep_dir: Path, plan: dict) -> dict[str, str]:
    """Per agent, the label of the best configuration by the criterion, recomputed from the
    run directories' benchmark.csv with csv + numpy (ties: final success, then order)."""
    best = {}
    for agent, confs in plan["configurations"].items():
        scores = []
        for k, conf in enumerate(confs):
            aucs, finals = [], []
            for run in sorted((sweep_dir / "runs").glob(conf["label"] + "__seed*")):
                with open(run / "benchmark.csv") as f:
                    rows = list(csv.DictReader(f))
                t = np.array([float(r["timestep"]) for r in rows])
                s = np.array([float(r["success_rate"]) for r in rows])
                keep = t >= 1000
                x = np.log10(t[keep])
                aucs.append(np.sum(np.diff(x) * (s[keep][1:] + s[keep][:-1]) / 2) / (x[-1] - x[0]))
                finals.append(s[-1])
            scores.append((np.mean(aucs), np.mean(finals), -k, conf["label"]))
        best[agent] = max(scores)[3]
    return best


def test_the_best_configuration_by_the_criterion_is_chosen(tmp_path):
    opts = TuneOptions(
        agents=("intrinsic-goals", "babbling"),
        mode="kinematic",
        timesteps=10_000,
        budget=4,
        dev_seeds=2,
    )
    sweep, plan = plan_tune(tmp_path / "t", opts)
    write_spec(sweep)
    rng = np.random.default_rng(3)
    points = [1000, 2000, 5000, 10_000]
    for run in sweep.runs:
        # curves that cross: a high final success is not always the best area
        success = np.sort(rng.integers(0, 91, 4) / 90)
        if rng.random() < 0.5:
            success = np.r_[success[-1], success[1:3], success[0]]
        write_run(sweep.run_dir(run), run.cfg, timesteps=points, success=success.tolist())
    data = tune_data(sweep, plan)
    assert data["complete"] and data["criterion"]["name"] == "auc_log_timesteps"
    best = recompute_best(sweep.out, plan)
    for agent, a in data["agents"].items():
        assert a["chosen"]["label"] == best[agent]
        assert len(a["configurations"]) == 4
        for row in a["configurations"]:
            per = [v["auc_log_timesteps"] for v in row["per_seed"].values()]
            assert row["auc_log_timesteps"] == pytest.approx(np.mean(per))
            first = next(iter(row["per_seed"]))
            run = next(r for r in sweep.runs if r.name == row["runs"][0])
            assert str(run.seed) == first
    paths = write_tune(sweep.out, data)
    md = paths["md"].read_text()
    assert "**chosen**" in md and "development" in md and "Budget: **4 configurations" in md
    # a configuration missing a seed has no score and cannot be chosen
    chosen = data["agents"]["babbling"]["chosen"]["label"]
    victim = next(r for r in sweep.runs if r.name.startswith(chosen + "__"))
    (sweep.run_dir(victim) / "summary.json").unlink()
    again = tune_data(sweep, plan)
    assert again["complete"] is False
    assert again["agents"]["babbling"]["chosen"]["label"] != chosen


# --------------------------------------------------------------- compare --tuned
def fake_tune_json(path: Path, *, mode: str = "kinematic", dev_seeds=None) -> Path:
    data = {
        "format": "mjgoals-tune/1",
        "mode": mode,
        "dev_seeds": {"seeds": dev_seeds or derive_seeds(DEV_BASE_SEED, 1)},
        "agents": {
            "intrinsic-goals": {
                "chosen": {
                    "settings": {"goal_generator.grid_side": "4", "recall.rule": "nearest-match"}
                }
            },
            "babbling": {"chosen": {"settings": {"babbling.hold": "10"}}},
        },
    }
    path.write_text(json.dumps(data))
    return path


def test_tuned_plan_runs_the_chosen_settings_on_the_test_set(tmp_path):
    tj = fake_tune_json(tmp_path / "tune.json")
    opts = CompareOptions(
        agents=("intrinsic-goals", "babbling"),
        seeds=2,
        mode="kinematic",
        timesteps=2000,
        tuned=str(tj),
    )
    sweep = plan_compare(tmp_path / "c", opts)
    paper = [r.cfg for r in sweep.runs if r.cfg.agent.name == "intrinsic-goals"]
    babbling = [r.cfg for r in sweep.runs if r.cfg.agent.name == "babbling"]
    assert all(c.goal_generator.grid_side == 4 and c.recall.rule == "nearest-match" for c in paper)
    assert all(c.babbling.hold == 10 for c in babbling)
    assert all(r.cfg.benchmark.set == "test" for r in sweep.runs)
    assert [r.seed for r in sweep.runs[:2]] == derive_seeds(0, 2)
    assert "babbling.hold=10" in sweep.command(sweep.runs[-1])
    assert "benchmark.set=test" in sweep.command(sweep.runs[-1])
    assert read_tuned(tj).sha256 == hashlib.sha256(tj.read_bytes()).hexdigest()


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--mode", "physics"], "was tuned in kinematic mode, not physics"),
        (["--agents", "knowledge"], "no chosen settings for knowledge"),
        (["--base-seed", "1000"], "is a development base seed"),
        (["--set", "benchmark.set=dev"], "a --tuned comparison runs the test set"),
        (["--set", "babbling.hold=3"], "chosen for babbling"),
        (["--factor", "recall.rule=som-winner"], "--factor cannot be combined with --tuned"),
    ],
)
def test_bad_tuned_compare_is_one_line(tmp_path, capsys, extra, match):
    tj = fake_tune_json(tmp_path / "tune.json")
    out = tmp_path / "c"
    argv = ["compare", "--tuned", str(tj), "--seeds", "2", "--timesteps", "2000"]
    argv += ["--out", str(out), "--no-progress", *extra]
    if "--mode" not in extra:
        argv += ["--mode", "kinematic"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("mjgoals compare: error:") and match in err, err
    assert not out.exists()


def test_tuned_compare_refuses_a_test_seed_that_is_a_dev_seed(tmp_path, capsys):
    tj = fake_tune_json(tmp_path / "tune.json", dev_seeds=derive_seeds(0, 2))
    argv = ["compare", "--tuned", str(tj), "--seeds", "2", "--timesteps", "2000"]
    argv += ["--mode", "kinematic", "--out", str(tmp_path / "c")]
    assert main(argv) == 2
    assert "are development seeds of the tune" in capsys.readouterr().err


def test_bad_tune_json_is_one_line(tmp_path, capsys):
    bad = tmp_path / "tune.json"
    for text in ("{}", "[1]", '{"format": "mjgoals-tune/1", "agents": 3}', "not json"):
        bad.write_text(text)
        argv = ["compare", "--tuned", str(bad), "--seeds", "2", "--timesteps", "2000"]
        argv += ["--mode", "kinematic", "--out", str(tmp_path / "c")]
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("mjgoals compare: error:") and "\n" not in err
    argv = ["compare", "--seeds", "2", "--timesteps", "2000", "--mode", "kinematic"]
    assert main([*argv, "--out", str(tmp_path / "c")]) == 2
    assert "--agents is required" in capsys.readouterr().err


def test_a_dev_set_comparison_is_labelled_not_test_numbers():
    dev = {"benchmark": benchmark_record(load_config())}
    assert load_config().benchmark.set == "dev"
    assert "NOT test numbers" in set_label(dev)
    test = {"benchmark": benchmark_record(load_config(sets=["benchmark.set=test"]))}
    assert set_label(test).startswith("benchmark v2, test set: test numbers")
    assert test["benchmark"]["reported_as"] == "test"
    v1 = {"benchmark": benchmark_record(load_config(sets=["benchmark.version=1"]))}
    assert "no held-out test set" in set_label(v1)


# --------------------------------------------------------------- end to end
@pytest.mark.slow  # 12 s with the compiled cache warm, ~60 s after a source edit
def test_end_to_end_tune_then_tuned_compare(tmp_path, capsys):
    out = tmp_path / "t"
    argv = ["tune", "--agents", "intrinsic-goals,babbling", "--mode", "kinematic"]
    argv += ["--timesteps", "3000", "--budget", "2", "--seeds", "1", "--out", str(out)]
    argv += ["--workers", "1", "--no-progress"]
    assert main(argv) == 0
    data = json.loads((out / "tune.json").read_text())
    assert data["budget"] == 2 and data["dev_seeds"]["seeds"] == derive_seeds(DEV_BASE_SEED, 1)
    assert data["benchmark"]["set"] == "dev" and data["complete"]
    for agent in ("intrinsic-goals", "babbling"):
        assert len(data["agents"][agent]["configurations"]) == 2
    _, plan = plan_tune(out, TINY)
    best = recompute_best(out, plan)
    assert {a: c["chosen"]["label"] for a, c in data["agents"].items()} == best
    for run in (out / "runs").iterdir():
        assert tomllib.loads((run / "config.toml").read_text())["benchmark"]["set"] == "dev"
    assert main(argv) == 0  # resumed: nothing to run, the same choice
    assert json.loads((out / "tune.json").read_text())["agents"] == data["agents"]
    capsys.readouterr()

    cmp_out = tmp_path / "c"
    argv = ["compare", "--tuned", str(out / "tune.json"), "--seeds", "2", "--mode", "kinematic"]
    argv += ["--timesteps", "3000", "--out", str(cmp_out), "--workers", "1", "--no-progress"]
    assert main(argv) == 0
    cmp = json.loads((cmp_out / "compare.json").read_text())
    tune_bytes = (out / "tune.json").read_bytes()
    assert cmp["tuned"]["sha256"] == hashlib.sha256(tune_bytes).hexdigest()
    assert cmp["tuned"]["dev_seeds"] == data["dev_seeds"]["seeds"]
    assert cmp["tuned"]["timesteps"] == 3000
    assert cmp["benchmark"]["set"] == "test" and cmp["benchmark"]["reported_as"] == "test"
    assert cmp["agents"] == ["intrinsic-goals", "babbling"]
    for agent, a in data["agents"].items():
        assert cmp["agent_settings"][agent] == a["chosen"]["settings"]
        for run in (cmp_out / "runs").glob(f"agent.name-{agent}__seed*"):
            cfg = tomllib.loads((run / "config.toml").read_text())
            assert cfg["benchmark"]["set"] == "test"
            for key, value in a["chosen"]["settings"].items():
                section, field = key.split(".")
                assert str(cfg[section][field]) == value
    assert "test set: test numbers" in (cmp_out / "compare.md").read_text()
