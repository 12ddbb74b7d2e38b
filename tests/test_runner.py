"""The trial loop end to end: determinism, resume, bad input, learning."""

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from mjgoals.cli import main
from mjgoals.config import load_config
from mjgoals.run.checkpoint import load_agent
from mjgoals.run.rundir import TRIAL_COLUMNS, RunDir, checkpoint_info
from mjgoals.run.runner import run
from mjgoals.task import make_env


def _cfg(*sets):
    return load_config(sets=["body.mode=kinematic", "run.timesteps=4000", *sets])


def _same_run(a, b):
    ra, rb = RunDir(a), RunDir(b)
    assert (a / "trials.csv").read_bytes() == (b / "trials.csv").read_bytes()
    for part in ("matches", "snapshots"):
        da, db = getattr(ra, part)(), getattr(rb, part)()
        assert da.keys() == db.keys()
        for k in da:
            assert np.array_equal(da[k], db[k], equal_nan=True), (part, k)
    sa, sb = ra.summary(), rb.summary()
    for k in ("trials", "timesteps", "competence", "converged_timestep", "goals_discovered"):
        assert sa[k] == sb[k], k


def test_run_directory_contents(tmp_path):
    out = tmp_path / "r"
    s = run(_cfg("run.seed=3"), out, progress=False)
    rd = RunDir(out)
    assert rd.config() == _cfg("run.seed=3")
    meta = rd.meta()
    assert meta["seed"] == 3 and "mujoco" in meta["versions"] and "numpy" in meta["versions"]
    for key in (
        "seed",
        "mode",
        "trials",
        "timesteps",
        "wall_seconds",
        "competence",
        "goals_discovered",
        "goals_competent",
        "converged",
        "converged_trial",
        "converged_timestep",
    ):
        assert key in s
    assert s["timesteps"] == 4000 and len(s["competence"]) == 25 and s["finished"]
    t = rd.trials()
    assert list(t) == list(TRIAL_COLUMNS)
    assert len(t["trial"]) == s["trials"] > 0
    # trial bookkeeping: consecutive, 10 rest steps + at most 100 active steps
    assert np.array_equal(t["start_timestep"][1:], t["end_timestep"][:-1] + 1)
    assert (t["duration"] == t["end_timestep"] - t["start_timestep"] + 1).all()
    assert t["duration"].max() <= 110 and t["duration"].min() >= 11
    assert (t["duration"][t["matched"] == 0] == 110).all()
    m = rd.matches()
    assert len(m["goal"]) == t["matched"].sum()
    assert m["touch"].shape == (len(m["goal"]), 30) and m["chain"].shape[1:] == (8, 2)
    # most matches follow a touch onset; the code's second difference also fires one step
    # after a touch ends (docs/model.md, Goal Generator), which is why Fig 3A keeps only rows
    # with touch > 0
    assert (m["touch"].sum(1) > 0).mean() > 0.5
    snap = rd.snapshots()
    assert snap["som_weights"].shape[1:] == (25, 400)
    assert snap["trial"][-1] == s["trials"]


def test_same_seed_same_results_and_seeds_differ(tmp_path):
    run(_cfg("run.seed=5"), tmp_path / "a", progress=False)
    run(_cfg("run.seed=5"), tmp_path / "b", progress=False)
    run(_cfg("run.seed=6"), tmp_path / "c", progress=False)
    _same_run(tmp_path / "a", tmp_path / "b")
    a, c = (tmp_path / d / "trials.csv" for d in "ac")
    assert a.read_bytes() != c.read_bytes()


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_resume_after_sigterm_equals_uninterrupted(tmp_path, mode):
    # long enough (several checkpoint intervals of 0.5 s) that the SIGTERM lands mid-run
    steps = 300000 if mode == "kinematic" else 40000
    sets = [
        f"body.mode={mode}",
        f"run.timesteps={steps}",
        "run.seed=2",
        "run.snapshot_every=20",
        "run.stop_when_converged=false",
    ]
    # results must not depend on when checkpoints happen
    run(load_config(sets=sets), tmp_path / "whole", progress=False)
    cfg = load_config(sets=[*sets, "run.checkpoint_seconds=0.5"])
    out = tmp_path / "cut"

    # SIGTERM as soon as a checkpoint after timestep 0 exists: the run checkpoints and stops
    def killer():
        while (checkpoint_info(out) or {}).get("timestep", 0) == 0:
            time.sleep(0.01)
        os.kill(os.getpid(), signal.SIGTERM)

    th = threading.Thread(target=killer, daemon=True)
    th.start()
    with pytest.raises(KeyboardInterrupt):
        run(cfg, out, progress=False)
    th.join()
    s = RunDir(out).summary()
    assert not s["finished"] and s["timesteps"] < steps
    final = run(None, out, resume=True, progress=False)
    assert final["finished"] and final["timesteps"] == steps
    assert RunDir(out).meta()["resumed"][0]["at_timestep"] == s["timesteps"]
    _same_run(tmp_path / "whole", out)


def test_resume_from_the_command_line_after_a_kill(tmp_path):
    out = tmp_path / "cli"
    cmd = [
        sys.executable,
        "-m",
        "mjgoals",
        "run",
        "--mode",
        "kinematic",
        "--timesteps",
        "100000",
        "--seed",
        "4",
        "--set",
        "run.checkpoint_seconds=0.5",
        "--out",
        str(out),
        "--no-progress",
    ]
    # SIGINT back to its default in the child (a shell's background job inherits it ignored)
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.time() + 120
    while not (out / "checkpoint.json").exists() and time.time() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.skip("the run finished before it could be interrupted")
    assert proc.returncode == 130 and "--resume" in err
    assert main(["run", "--resume", str(out), "--no-progress"]) == 0
    ref = tmp_path / "ref"
    assert (
        main(
            [
                "run",
                "--mode",
                "kinematic",
                "--timesteps",
                "100000",
                "--seed",
                "4",
                "--out",
                str(ref),
                "--no-progress",
            ]
        )
        == 0
    )
    _same_run(ref, out)


def test_bad_input_gives_one_line_errors(tmp_path, capsys):
    def err(argv):
        assert main(argv) == 2
        e = capsys.readouterr().err.strip()
        assert "\n" not in e and "Traceback" not in e
        return e

    assert "unknown key predictor.tau" in err(["run", "--set", "predictor.tau=1"])
    assert "out of range" in err(["run", "--set", "predictor.learning_rate=2"])
    assert "config file not found" in err(["run", "--config", str(tmp_path / "no.toml")])
    assert "run directory not found" in err(["run", "--resume", str(tmp_path / "nothing")])
    # an existing non-empty --out is never overwritten without --force
    keep = tmp_path / "keep"
    keep.mkdir()
    (keep / "results.txt").write_text("precious")
    assert "not empty" in err(
        ["run", "--mode", "kinematic", "--timesteps", "300", "--out", str(keep)]
    )
    assert "refuses" in err(
        ["run", "--mode", "kinematic", "--timesteps", "300", "--out", str(keep), "--force"]
    )
    assert (keep / "results.txt").read_text() == "precious"
    # a corrupt checkpoint
    out = tmp_path / "r"
    run(_cfg("run.timesteps=500"), out, progress=False)
    (out / "checkpoint.json").write_bytes(b"garbage")
    assert "corrupt" in err(["run", "--resume", str(out)])
    assert "corrupt" in err(["evaluate", str(out)])
    assert "not an mjgoals run directory" in err(["evaluate", str(tmp_path)])


def test_learning_shortened_run_competence_rises_and_skills_are_real(tmp_path):
    """A real (shortened) kinematic run: several goals become competent and recallable."""
    out = tmp_path / "learn"
    s = run(
        load_config(sets=["body.mode=kinematic", "run.timesteps=80000", "run.seed=1"]),
        out,
        progress=False,
    )
    psi = np.array(s["competence"])
    assert s["goals_discovered"] >= 20
    assert (psi >= 0.9).sum() >= 8
    snaps = RunDir(out).snapshots()
    early, late = snaps["psi"][0].mean(), snaps["psi"][-1].mean()
    assert late > early + 0.3
    agent = load_agent(out)
    env = make_env(agent.cfg)
    competent = np.flatnonzero(psi >= 0.9)
    hits = [agent.recall(int(g), env).matched for g in competent]
    assert np.mean(hits) >= 0.8
    # recall leaves the agent untouched
    assert np.array_equal(agent.competence, load_agent(out).competence)
    # mjgoals evaluate tabulates the same recalls
    assert main(["evaluate", str(out), "--repeats", "2"]) == 0
    table = np.genfromtxt(out / "evaluation.csv", delimiter=",", names=True)
    assert len(table) == 25 and set(table["repeats"]) == {2}
    assert table["success_rate"][competent].mean() >= 0.8
    assert np.allclose(table["competence"], psi, rtol=1e-3, atol=1e-6)


def test_a_signal_stops_a_benchmark_evaluation_at_once(tmp_path, monkeypatch):
    """A SIGTERM during an evaluation (minutes long at the largest settings) stops the run at
    once, at its last checkpoint, instead of after the evaluation; the resume redoes it and
    the files equal an uninterrupted run's."""
    import mjgoals.run.runner as runner
    from mjgoals.errors import RunInterrupted

    sets = ["run.timesteps=6000", "benchmark.evaluations=2"]
    run(_cfg(*sets), tmp_path / "whole", progress=False)
    real = runner.evaluate
    calls = []

    def slow_evaluate(*args, **kwargs):
        calls.append(1)
        if len(calls) == 1:  # the first evaluation: a signal while it runs
            threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGTERM)).start()
            time.sleep(30)  # without the immediate stop, the run would wait this out
        return real(*args, **kwargs)

    monkeypatch.setattr(runner, "evaluate", slow_evaluate)
    t0 = time.monotonic()
    with pytest.raises(RunInterrupted):
        run(_cfg(*sets), tmp_path / "cut", progress=False)
    assert time.monotonic() - t0 < 20
    monkeypatch.setattr(runner, "evaluate", real)
    run(None, tmp_path / "cut", resume=True, progress=False)
    for name in ("trials.csv", "matches.npz", "snapshots.npz", "benchmark.csv", "coverage.npz"):
        a = (tmp_path / "whole" / name).read_bytes()
        assert a == (tmp_path / "cut" / name).read_bytes(), name
