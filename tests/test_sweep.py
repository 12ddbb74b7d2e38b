"""Seeded sweeps: local pool vs Ray give the same runs; kill + re-run resumes; seeds are stable."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mjgoals.config import load_config
from mjgoals.errors import UserError
from mjgoals.run.rundir import read_summary
from mjgoals.sweep import derive_seeds, parse_grid, plan_sweep, run_sweep

RUN_SETS = ["body.mode=kinematic", "run.timesteps=3000", "run.trials=0"]
GRID = ["predictor.tau_xi=5,1"]
VOLATILE = ("wall_seconds", "timesteps_per_second")  # differ between identical runs


def _plan(out: Path, seeds: int = 2, base_seed: int = 7, sets=RUN_SETS, grid=GRID):
    return plan_sweep(
        out, load_config(sets=sets), seeds=seeds, base_seed=base_seed, grid=parse_grid(grid)
    )


def _results(sweep_dir: Path) -> dict[str, dict]:
    """Per run: its summary without timing fields, and its trials table."""
    out = {}
    for run_dir in sorted((sweep_dir / "runs").iterdir()):
        summary = read_summary(run_dir)
        assert summary is not None and summary["finished"], run_dir
        for key in VOLATILE:
            summary.pop(key, None)
        out[run_dir.name] = {"summary": summary, "trials": (run_dir / "trials.csv").read_text()}
    return out


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("local") / "sweep"
    agg = run_sweep(_plan(out), backend="local", workers=2, progress=False, echo=False)
    assert agg["complete"]
    return out


@pytest.fixture(scope="module")
def ray_session():
    ray = pytest.importorskip("ray")
    t0 = time.perf_counter()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    print(f"ray start {time.perf_counter() - t0:.1f} s")
    yield ray
    ray.shutdown()


def test_seeds_distinct_and_stable(tmp_path):
    seeds = derive_seeds(7, 20)
    assert seeds == derive_seeds(7, 20)
    assert len(set(seeds)) == 20
    assert all(0 <= s < 2**32 for s in seeds)
    assert derive_seeds(7, 5) == seeds[:5]  # more seeds extend, never reshuffle
    assert set(derive_seeds(8, 20)).isdisjoint(seeds)
    a, b = _plan(tmp_path / "a"), _plan(tmp_path / "b")
    assert [(r.name, r.seed) for r in a.runs] == [(r.name, r.seed) for r in b.runs]
    names = [r.name for r in a.runs]
    assert len(set(names)) == len(names) == 4
    assert all(n.replace(".", "").replace("-", "").replace("_", "").isalnum() for n in names)
    by_index = {}
    for r in a.runs:  # paired design: seed index i has the same seed at every grid point
        assert r.cfg.run.seed == r.seed
        by_index.setdefault(r.seed_index, set()).add(r.seed)
    assert all(len(s) == 1 for s in by_index.values())
    assert len({next(iter(s)) for s in by_index.values()}) == 2
    assert {r.cfg.predictor.tau_xi for r in a.runs} == {5.0, 1.0}


def test_local_sweep_outputs(local_sweep):
    spec = json.loads((local_sweep / "sweep_spec.json").read_text())
    assert spec["seeds"] == derive_seeds(7, 2)
    agg = json.loads((local_sweep / "sweep.json").read_text())
    assert [p["runs"] for p in agg["points"]] == [2, 2]
    assert all(p["finished"] == 2 and p["failed"] == 0 for p in agg["points"])
    for p in agg["points"]:  # the aggregate is what the runs' own summaries say
        runs = [r for r in agg["runs"] if r["point"] == p["index"]]
        summaries = [read_summary(local_sweep / "runs" / r["name"]) for r in runs]
        converged = [s["converged"] for s in summaries]
        assert p["converged"] == sum(converged)
        assert p["converged_fraction"] == pytest.approx(sum(converged) / len(summaries))
        means = [float(np.mean(s["competence"])) for s in summaries]
        assert p["final_mean_competence"]["mean"] == pytest.approx(np.mean(means))
        assert p["final_mean_competence"]["mean"] > 0.0
    for rec in agg["runs"]:  # every run's meta records a command that reproduces it alone
        meta = json.loads((local_sweep / "runs" / rec["name"] / "meta.json").read_text())
        assert meta["command"][:2] == ["mjgoals", "run"]
        assert meta["command"][meta["command"].index("--seed") + 1] == str(rec["seed"])


def test_respec_refused_and_rerun_is_noop(local_sweep):
    with pytest.raises(UserError, match="different sweep"):
        run_sweep(_plan(local_sweep, seeds=3), progress=False, echo=False)
    before = {p: p.stat().st_mtime_ns for p in local_sweep.glob("runs/*/summary.json")}
    agg = run_sweep(_plan(local_sweep), workers=2, progress=False, echo=False)
    assert agg["invocation"]["runs_executed"] == 0
    assert before == {p: p.stat().st_mtime_ns for p in local_sweep.glob("runs/*/summary.json")}


def test_ray_matches_local(local_sweep, ray_session, tmp_path):
    out = tmp_path / "ray"
    agg = run_sweep(_plan(out), backend="ray", workers=2, progress=False, echo=False)
    assert agg["complete"]
    assert ray_session.is_initialized()  # the sweep reused the session and left it running
    assert _results(out) == _results(local_sweep)


def _wait_for(cond, timeout: float, proc: subprocess.Popen) -> None:
    t0 = time.monotonic()
    while not cond():
        if proc.poll() is not None:
            raise AssertionError(f"sweep exited early: {proc.communicate()}")
        if time.monotonic() - t0 > timeout:
            proc.kill()
            raise AssertionError("timed out waiting for the sweep")
        time.sleep(0.05)


def test_kill_and_rerun_resumes(tmp_path):
    out = tmp_path / "killed"
    opts = [
        "--mode",
        "kinematic",
        "--timesteps",
        "60000",
        "--set",
        "run.snapshot_every=20",
        "--set",
        "run.checkpoint_seconds=0.3",
    ]
    cmd = [
        sys.executable,
        "-m",
        "mjgoals",
        "sweep",
        "--out",
        str(out),
        "--seeds",
        "3",
        "--base-seed",
        "3",
        "--workers",
        "1",
        "--no-progress",
        *opts,
    ]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    runs = out / "runs"

    def finished():
        return [d for d in runs.glob("*") if (read_summary(d) or {}).get("finished")]

    def started():  # a run that is under way and has checkpointed at least once
        return [
            d
            for d in runs.glob("*")
            if (d / "checkpoint.json").is_file() and not (read_summary(d) or {}).get("finished")
        ]

    # kill once one run finished and the next is under way
    _wait_for(lambda: finished() and started(), 120, proc)
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=60)
    assert proc.returncode == 130
    done = finished()
    assert 1 <= len(done) < 3
    first = {d.name: (d / "summary.json").read_text() for d in done}
    mtimes = {d.name: (d / "summary.json").stat().st_mtime_ns for d in done}
    interrupted = [d for d in runs.glob("*") if d not in done]
    assert any((d / "checkpoint.json").is_file() for d in interrupted)

    rerun = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=180)
    assert rerun.returncode == 0, rerun.stderr
    agg = json.loads((out / "sweep.json").read_text())
    assert agg["complete"] and agg["invocation"]["runs_executed"] == 3 - len(done)
    for name, text in first.items():  # finished runs were not redone
        assert (runs / name / "summary.json").read_text() == text
        assert (runs / name / "summary.json").stat().st_mtime_ns == mtimes[name]
    spec = json.loads((out / "sweep_spec.json").read_text())
    assert spec["seeds"] == derive_seeds(3, 3)
    assert sorted(read_summary(d)["seed"] for d in runs.iterdir()) == sorted(spec["seeds"])

    # the resumed run equals the same run done without interruption
    from mjgoals.run.runner import run

    resumed = interrupted[0]
    sweep = plan_sweep(
        out,
        load_config(
            sets=[
                "body.mode=kinematic",
                "run.timesteps=60000",
                "run.trials=0",
                "run.snapshot_every=20",
                "run.checkpoint_seconds=0.3",
            ]
        ),
        seeds=3,
        base_seed=3,
    )
    planned = {r.name: r for r in sweep.runs}[resumed.name]
    ref = run(planned.cfg, tmp_path / "reference", progress=False)
    got = read_summary(resumed)
    for key in VOLATILE:
        ref.pop(key, None)
        got.pop(key, None)
    assert got == ref
    for name in ("trials.csv", "matches.npz", "snapshots.npz"):
        assert (resumed / name).read_bytes() == (tmp_path / "reference" / name).read_bytes()


def test_ray_missing_is_one_line(monkeypatch, tmp_path):
    import builtins

    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name == "ray" or name.startswith("ray."):
            raise ImportError("no ray")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(UserError, match=r"pip install 'mjgoals\[ray\]'"):
        run_sweep(_plan(tmp_path / "x"), backend="ray", progress=False, echo=False)
    assert not (tmp_path / "x").exists()


def test_bad_grid_is_one_line(tmp_path):
    with pytest.raises(UserError):
        parse_grid(["predictor.tau_xi"])
    with pytest.raises(UserError):
        parse_grid(["run.seed=1,2"])
    with pytest.raises(UserError, match="same config"):
        _plan(tmp_path, grid=["predictor.tau_xi=1,1.0"])
    from mjgoals.config import ConfigError

    with pytest.raises(ConfigError):
        _plan(tmp_path, grid=["predictor.tau_xi=0.5"])  # out of range


def test_failed_run_does_not_stop_others(tmp_path):
    from mjgoals.sweep import write_or_check_spec

    sweep = _plan(tmp_path / "s", seeds=2, grid=[])
    write_or_check_spec(sweep)
    broken = sweep.run_dir(sweep.runs[0])
    broken.write_text("not a directory")  # this run cannot be written
    agg = run_sweep(sweep, workers=2, progress=False, echo=False)
    status = {r["name"]: r for r in agg["runs"]}
    assert status[sweep.runs[0].name]["status"] == "failed"
    assert "\n" not in status[sweep.runs[0].name]["error"]
    assert status[sweep.runs[1].name]["status"] == "finished"
    assert not agg["complete"] and agg["points"][0]["failed"] == 1


def test_workers_zero_refused(tmp_path):
    with pytest.raises(UserError, match="--workers must be >= 1, got 0"):
        run_sweep(_plan(tmp_path / "w"), workers=0, progress=False, echo=False)
    assert not (tmp_path / "w" / "sweep_spec.json").exists()


def test_sweep_figures_per_run_goal_count(tmp_path):
    """A grid over goal_generator.grid_side: each run's curve uses its own goal count."""
    from mjgoals.analysis.sweep_figures import draw_sweep_figures
    from mjgoals.cli import main

    sweep = _plan(
        tmp_path / "g",
        seeds=1,
        sets=["body.mode=kinematic", "run.timesteps=1500", "run.trials=0"],
        grid=["goal_generator.grid_side=6,4"],
    )
    # killed before sweep.json: detected as a sweep by sweep_spec.json
    run_sweep(sweep, workers=2, progress=False, echo=False)
    (sweep.out / "sweep.json").unlink()
    assert main(["figures", str(sweep.out)]) == 0
    curves = (sweep.out / "figures" / "competence_curves.csv").read_text().splitlines()
    header = curves[0].split(",")
    for run in sweep.runs:
        rd_trials = (sweep.run_dir(run) / "trials.csv").read_text().splitlines()[1:]
        n_goals = int(sweep.points[run.point].values["goal_generator.grid_side"]) ** 2
        psi = {}
        for line in rd_trials:
            f = line.split(",")
            if int(f[3]) >= 0 and f[6] != "":
                psi[int(f[3])] = float(f[6])
        final = sum(psi.values()) / n_goals
        col = header.index(f"{sweep.points[run.point].label}:mean")
        assert float(curves[-1].split(",")[col]) == pytest.approx(final, abs=1e-5)
    assert len(draw_sweep_figures(sweep.out)) == 7  # 3 PNG + 3 data + index


def test_malformed_spec_is_one_line(tmp_path):
    from mjgoals.analysis.sweep_figures import draw_sweep_figures

    d = tmp_path / "bad"
    d.mkdir()
    (d / "sweep_spec.json").write_text(json.dumps({"points": [{"label": "a", "title": "a"}]}))
    with pytest.raises(UserError, match="malformed") as exc:
        draw_sweep_figures(d)
    assert "\n" not in str(exc.value)
    (d / "sweep_spec.json").write_text(
        json.dumps({"points": [], "runs": [{"name": "x", "seed_index": 0, "seed": 1, "point": 3}]})
    )
    with pytest.raises(UserError, match="malformed"):
        draw_sweep_figures(d)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as fh:
            return "State:\tZ" not in fh.read()
    except FileNotFoundError:
        return False


def _alive_after(pids, seconds: float = 15.0) -> list[int]:
    """The ``pids`` still alive after waiting up to ``seconds`` for all of them to end."""
    deadline = time.monotonic() + seconds
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    return [p for p in pids if _alive(p)]


def test_kill_9_of_the_sweep_leaves_no_worker(tmp_path):
    from mjgoals.run.lock import DirLock, lock_holder

    out = tmp_path / "k9"
    cmd = [
        sys.executable,
        "-m",
        "mjgoals",
        "sweep",
        "--out",
        str(out),
        "--seeds",
        "3",
        "--workers",
        "2",
        "--no-progress",
        "--mode",
        "kinematic",
        "--timesteps",
        "400000",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    runs = out / "runs"
    _wait_for(lambda: len([d for d in runs.glob("*") if lock_holder(d)]) == 2, 180, proc)
    workers = [lock_holder(d) for d in runs.glob("*") if lock_holder(d)]
    assert all(pid and pid != proc.pid for pid in workers)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=30)
    assert not _alive_after(workers), "a sweep worker outlived its parent"
    assert all(lock_holder(d) is None for d in runs.glob("*"))
    # the workers checkpointed on their way out, and a re-run may take every lock now
    assert all((read_summary(d) or {}).get("finished") is False for d in runs.glob("*"))
    with DirLock(out):
        pass


def test_spec_run_names_must_stay_inside_the_sweep(tmp_path):
    from mjgoals.analysis.sweep_figures import draw_sweep_figures

    d = tmp_path / "sw"
    (d / "runs").mkdir(parents=True)
    outside = tmp_path / "victim"
    outside.mkdir()
    for name in ("../../victim", str(outside), "a/../../victim"):
        spec = {
            "points": [{"label": "a", "title": "a"}],
            "runs": [{"name": name, "seed_index": 0, "seed": 1, "point": 0}],
        }
        (d / "sweep_spec.json").write_text(json.dumps(spec))
        with pytest.raises(UserError, match="inside") as exc:
            draw_sweep_figures(d)
        assert "\n" not in str(exc.value)


def test_a_damaged_finished_run_is_repaired_not_failed(tmp_path):
    """A run that lost summary.json (kill -9 after its last checkpoint) or has a damaged
    trials.csv is repaired from its checkpoint by the next sweep invocation."""
    sweep = _plan(tmp_path / "rep", seeds=2, grid=[])
    run_sweep(sweep, workers=2, progress=False, echo=False)
    a, b = (sweep.run_dir(r) for r in sweep.runs)
    want = {d: {n: (d / n).read_bytes() for n in ("summary.json", "trials.csv")} for d in (a, b)}
    (a / "summary.json").unlink()
    (b / "trials.csv").write_text("trial\n")
    agg = run_sweep(sweep, workers=2, progress=False, echo=False)
    assert agg["complete"] and agg["points"][0]["failed"] == 0
    for d in (a, b):
        for n, data in want[d].items():
            assert (d / n).read_bytes() == data, (d, n)


# ----------------------------------------------------------------------------- the worker pool
POOL_SETS = ["body.mode=kinematic", "run.timesteps=2000", "run.trials=0"]
#: a run directory's files that differ between identical runs (wall times, creation time)
RUN_VOLATILE_FILES = ("meta.json", "summary.json", "checkpoint.json", ".lock")


def _jobs(sweep):
    import shlex

    return [(r, sweep.run_dir(r), shlex.split(sweep.command(r))) for r in sweep.runs]


def _pool(jobs, workers: int, warm=None) -> dict[str, dict]:
    from mjgoals.sweep.backend_local import run_local
    from mjgoals.sweep.execute import SweepProgress

    results: dict[str, dict] = {}
    bar = SweepProgress(len(jobs), 0, enabled=False)
    run_local(jobs, workers, lambda run, res: results.setdefault(run.name, res), bar, warm=warm)
    bar.close()
    return results


def _run_files(run_dir: Path) -> dict[str, object]:
    """A run directory's contents, byte for byte, minus wall times and creation times."""
    out: dict[str, object] = {}
    for path in sorted(run_dir.iterdir()):
        if path.name not in RUN_VOLATILE_FILES:
            out[path.name] = path.read_bytes()
    summary = json.loads((run_dir / "summary.json").read_text())
    checkpoint = json.loads((run_dir / "checkpoint.json").read_text())
    for key in VOLATILE:
        summary.pop(key, None)
    checkpoint.pop("wall_seconds")
    out["summary.json"], out["checkpoint.json"] = summary, checkpoint
    return out


def test_pool_reuses_one_worker_and_matches_fresh_processes(tmp_path):
    """4 runs on 1 worker: one process (warmed once) does them all, and each run directory is
    the one a fresh `mjgoals run --config <the run's config.toml>` process writes."""
    sweep = _plan(tmp_path / "pool", seeds=2, sets=POOL_SETS)
    jobs = _jobs(sweep)
    results = _pool(jobs, 1, warm=sweep.runs[0].cfg)
    assert [results[r.name]["status"] for r in sweep.runs] == ["ok"] * 4
    assert [results[r.name]["action"] for r in sweep.runs] == ["started"] * 4
    pids = {results[r.name]["worker_pid"] for r in sweep.runs}
    assert len(pids) == 1 and os.getpid() not in pids
    assert not _alive(pids.pop())  # the pool ended its worker
    for run in sweep.runs[::3]:  # one run of each grid point, in a fresh process each
        run_dir = sweep.run_dir(run)
        fresh = tmp_path / "fresh" / run.name
        args = ["--config", str(run_dir / "config.toml"), "--out", str(fresh)]
        done = subprocess.run(
            [sys.executable, "-m", "mjgoals", "run", "--no-progress", *args],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert done.returncode == 0, done.stderr
        assert _run_files(run_dir) == _run_files(fresh), run.name


def crash_some_runs(cfg, out: str, command):
    """A pool target (imported by the spawned workers) that crashes by the run's seed index:
    0 segfaults, 1 calls os._exit, 2 raises MemoryError, the others run normally."""
    from mjgoals.sweep.execute import execute_run

    index = int(out.rsplit("seed", 1)[1])
    if index == 0:
        os.kill(os.getpid(), signal.SIGSEGV)
    elif index == 1:
        os._exit(7)
    elif index == 2:
        raise MemoryError("cannot allocate 80 GiB")
    return execute_run(cfg, out, command)


def test_a_crashing_run_is_isolated_and_its_worker_replaced(tmp_path):
    from mjgoals.sweep.backend_local import LocalPool
    from mjgoals.sweep.execute import SweepProgress

    sweep = _plan(tmp_path / "crash", seeds=5, sets=POOL_SETS, grid=[])
    jobs = _jobs(sweep)  # seed index order: segfault, os._exit, MemoryError, ok, ok
    results: dict[str, dict] = {}
    order: list[str] = []

    def on_result(run, res):
        order.append(run.name)
        assert run.name not in results, "a run was reported twice"
        results[run.name] = res

    bar = SweepProgress(len(jobs), 0, enabled=False)
    with LocalPool(1, target=crash_some_runs) as pool:
        pool.run(jobs, on_result, bar)
        warmed = dict(pool.warmed)
    bar.close()
    assert order == [r.name for r in sweep.runs]  # one worker: the queue's order
    res = [results[r.name] for r in sweep.runs]
    assert [r["status"] for r in res] == ["failed", "failed", "failed", "ok", "ok"]
    assert res[0]["error"] == "worker process killed by SIGSEGV"
    assert res[1]["error"] == "worker process exited with code 7"
    assert res[2]["error"] == "MemoryError: cannot allocate 80 GiB"
    assert all("\n" not in r["error"] for r in res[:3])
    # the MemoryError's worker retired: runs 3 and 4 shared a fresh one
    assert res[2]["worker_pid"] != res[3]["worker_pid"] == res[4]["worker_pid"]
    assert len(warmed) == 4  # three crashed workers replaced, one each time
    for r in sweep.runs[3:]:
        assert read_summary(sweep.run_dir(r))["finished"]
    for r in sweep.runs[:3]:  # the crashed runs left no lock held
        from mjgoals.run.lock import lock_holder

        assert lock_holder(sweep.run_dir(r)) is None


def test_pool_rerun_after_crash_completes(tmp_path):
    """A sweep whose worker crashed mid-run: the next invocation restarts that run."""
    sweep = _plan(tmp_path / "again", seeds=1, sets=POOL_SETS, grid=[])
    jobs = _jobs(sweep)
    from mjgoals.sweep.backend_local import LocalPool
    from mjgoals.sweep.execute import SweepProgress

    got: dict[str, dict] = {}
    bar = SweepProgress(1, 0, enabled=False)
    with LocalPool(1, target=crash_some_runs) as pool:
        pool.run(jobs, lambda run, res: got.setdefault(run.name, res), bar)
    bar.close()
    assert got[sweep.runs[0].name]["status"] == "failed"
    agg = run_sweep(sweep, workers=1, progress=False, echo=False)
    assert agg["complete"] and agg["invocation"]["runs_executed"] == 1


def test_kill_9_leaves_no_idle_or_warming_worker(tmp_path):
    """Workers between runs (waiting on their pipe) or still warming up die with the sweep."""
    script = (
        "import sys, time\n"
        "from mjgoals.config import load_config\n"
        "from mjgoals.sweep.backend_local import LocalPool\n"
        "cfg = load_config(sets=['body.mode=kinematic'])\n"
        "with LocalPool(1) as idle, LocalPool(1, warm=cfg) as warming:\n"
        "    print(*idle.pids, *warming.pids, flush=True)\n"
        "    time.sleep(120)\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    pids = [int(p) for p in proc.stdout.readline().split()]
    assert len(pids) == 2 and all(_alive(p) for p in pids)
    time.sleep(3.0)  # the first is idle on its pipe by now; the second may still be warming
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=30)
    assert not _alive_after(pids), "a pool worker outlived its parent"
