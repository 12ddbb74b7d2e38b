"""A sweep (and a comparison) uses a run directory only if it holds the run it planned: one
replaced by another run (``mjgoals run --force --out SWEEP/runs/NAME --seed 999 ...``) is
refused in one line naming the run and the differing settings, and is neither aggregated nor
deleted."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from mjgoals.cli import main
from mjgoals.config import load_config
from mjgoals.errors import UserError
from mjgoals.run.rundir import recorded_differences, run_status
from mjgoals.sweep import aggregate, execute_run, plan_sweep, run_sweep
from mjgoals.sweep.plan import SWEEP_JSON

SETS = ["body.mode=kinematic", "run.timesteps=200"]


def _files(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file()}


@pytest.fixture(scope="module")
def done(tmp_path_factory) -> Path:
    """A finished sweep of one grid point and two seeds."""
    out = tmp_path_factory.mktemp("plan") / "sw"
    sweep = plan_sweep(out, load_config(sets=SETS), seeds=2, base_seed=3)
    run_sweep(sweep, workers=1, progress=False, echo=False)
    return out


def _sweep(out: Path):
    return plan_sweep(out, load_config(sets=SETS), seeds=2, base_seed=3)


def _replaced(done: Path, tmp_path: Path, capsys) -> tuple[Path, Path]:
    """A copy of the sweep whose first run is replaced by another run, as a user would."""
    out = tmp_path / "sw"
    shutil.copytree(done, out)
    rd = out / "runs" / _sweep(out).runs[0].name
    argv = ["run", "--force", "--out", str(rd), "--mode", "kinematic", "--timesteps", "300"]
    assert main([*argv, "--seed", "999", "--no-progress"]) == 0
    capsys.readouterr()
    assert run_status(rd) == "finished"
    return out, rd


def test_a_replaced_run_is_refused_not_aggregated(done, tmp_path, capsys):
    out, rd = _replaced(done, tmp_path, capsys)
    sweep = _sweep(out)
    planned = sweep.runs[0]
    before = _files(rd)
    sweep_json = (out / SWEEP_JSON).read_bytes()
    with pytest.raises(UserError) as exc:
        run_sweep(sweep, workers=1, progress=False, echo=False)
    msg = str(exc.value)
    assert "\n" not in msg and str(rd) in msg and "refused" in msg, msg
    assert f"run.seed = 999 (planned: {planned.seed})" in msg, msg
    assert "run.timesteps = 300 (planned: 200)" in msg, msg
    # the CLI: one line, exit 2
    argv = ["sweep", "--out", str(out), "--seeds", "2", "--base-seed", "3", "--workers", "1"]
    assert main([*argv, "--mode", "kinematic", "--timesteps", "200", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "run.seed = 999" in err and "Traceback" not in err, err
    # nothing deleted, replaced or re-aggregated
    assert _files(rd) == before
    assert (out / SWEEP_JSON).read_bytes() == sweep_json
    # the aggregate (e.g. of a sweep whose runs changed under it) does not count it
    agg = aggregate(sweep)
    rec = next(r for r in agg["runs"] if r["name"] == planned.name)
    assert rec["status"] == "failed" and "not the planned run" in rec["error"], rec
    assert agg["points"][0]["finished"] == 1 and not agg["complete"]
    # a worker handed it does not skip it as finished
    res = execute_run(planned.cfg, str(rd))
    assert res["status"] == "failed" and "run.seed = 999" in res["error"], res


def test_the_planned_runs_themselves_pass(done):
    sweep = _sweep(done)
    for r in sweep.runs:
        assert recorded_differences(sweep.run_dir(r), r.cfg) == []
    agg = run_sweep(sweep, workers=1, progress=False, echo=False)  # a no-op re-run
    assert agg["complete"] and agg["invocation"]["runs_executed"] == 0


def test_a_doctored_meta_seed_is_refused(done, tmp_path):
    out = tmp_path / "sw"
    shutil.copytree(done, out)
    sweep = _sweep(out)
    meta = sweep.run_dir(sweep.runs[1]) / "meta.json"
    data = json.loads(meta.read_text())
    data["seed"] = 12345
    meta.write_text(json.dumps(data))
    with pytest.raises(UserError, match="meta.json seed = 12345"):
        run_sweep(sweep, workers=1, progress=False, echo=False)


def test_an_interrupted_replaced_run_is_not_resumed(done, tmp_path):
    """Another run stopped half-way in the planned run's place: not resumed (with its own
    config) under the sweep's name."""
    out = tmp_path / "sw"
    shutil.copytree(done, out)
    sweep = _sweep(out)
    rd = sweep.run_dir(sweep.runs[0])
    other = load_config(sets=[*SETS, "run.seed=7", "goal_selector.temperature=0.02"])
    ck = json.loads((rd / "checkpoint.json").read_text())
    from mjgoals.config import to_dict, to_toml

    (rd / "config.toml").write_text(to_toml(other))  # as if it had been run with `other`
    ck["config"], ck["finished"] = to_dict(other), False
    (rd / "checkpoint.json").write_text(json.dumps(ck))
    (rd / "summary.json").unlink()
    assert run_status(rd) == "interrupted"
    with pytest.raises(UserError, match=r"goal_selector\.temperature = 0\.02"):
        run_sweep(sweep, workers=1, progress=False, echo=False)


def test_a_comparison_does_not_use_a_replaced_run(tmp_path):
    """mjgoals compare plans the same way: a run of its directory replaced by a run of
    another config (same agent, seed, length and evaluations) is reported, not used."""
    import test_compare  # its hand-written comparison directories (tests/test_compare.py)

    from mjgoals.compare.plan import CompareOptions, aggregate_compare, plan_compare
    from mjgoals.config import to_toml

    opts = test_compare.OPTS
    sweep = test_compare.fake_compare(tmp_path / "cmp", opts)
    assert isinstance(opts, CompareOptions) and plan_compare(tmp_path / "cmp", opts).runs
    victim = sweep.runs[0]
    cfg = load_config(sets=["goal_selector.temperature=0.02"], base=victim.cfg)
    (sweep.run_dir(victim) / "config.toml").write_text(to_toml(cfg))
    data = aggregate_compare(sweep.out)
    failed = {f["name"]: f["error"] for f in data["per_agent"][cfg.agent.name]["failed"]}
    assert victim.name in failed, data["per_agent"][cfg.agent.name]
    assert "goal_selector.temperature = 0.02" in failed[victim.name], failed
