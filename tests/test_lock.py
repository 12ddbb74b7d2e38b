"""One writer per run directory: a second run, resume, --force or sweep is refused."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from mjgoals.cli import main
from mjgoals.config import load_config, to_toml
from mjgoals.errors import UserError
from mjgoals.run.lock import DirLock, lock_holder
from mjgoals.run.runner import run


def _cfg(*sets):
    return load_config(sets=["body.mode=kinematic", "run.timesteps=600", *sets])


def test_a_second_writer_is_refused_with_the_holders_pid(tmp_path, capsys):
    out = tmp_path / "r"
    run(_cfg(), out, progress=False)
    summary = (out / "summary.json").read_bytes()
    with DirLock(out):  # as if another process were writing the directory
        assert lock_holder(out) == os.getpid()
        for argv in (
            ["run", "--mode", "kinematic", "--timesteps", "300", "--out", str(out), "--force"],
            ["run", "--resume", str(out)],
            ["evaluate", str(out), "--repeats", "1", "--max-steps", "3"],
        ):
            assert main(argv) == 2
            err = capsys.readouterr().err.strip()
            assert "\n" not in err and f"PID {os.getpid()}" in err, err
        from mjgoals.sweep import plan_sweep, run_sweep

        sweep_dir = tmp_path / "sweep"
        sweep = plan_sweep(sweep_dir, _cfg(), seeds=1)
        with DirLock(sweep_dir, what="sweep directory"):
            with pytest.raises(UserError, match=f"PID {os.getpid()}"):
                run_sweep(sweep, workers=1, progress=False, echo=False)
    assert (out / "summary.json").read_bytes() == summary  # untouched
    assert lock_holder(out) is None


def test_two_resumes_of_one_directory_only_one_works(tmp_path):
    """Two processes resume the same interrupted run: one runs, the other is refused."""
    from mjgoals.agent.agent import Agent
    from mjgoals.run.checkpoint import save_checkpoint
    from mjgoals.run.derived import derived_files
    from mjgoals.run.state import Logs, RunState
    from mjgoals.task import make_env

    out = tmp_path / "r"
    run(_cfg("run.timesteps=100"), out, progress=False)
    # make it an interrupted 300000-timestep run at timestep 0 (a fresh agent), long enough
    # for the second resume to start while the first is running
    cfg = _cfg("run.timesteps=300000", "run.stop_when_converged=false")
    (out / "config.toml").write_text(to_toml(cfg))
    st = RunState(agent=Agent.for_env(cfg, cfg.run.seed, make_env(cfg)), logs=Logs(n_sensors=30))
    save_checkpoint(out, cfg, st)
    for name, data in derived_files(cfg, st).items():
        (out / name).write_bytes(data)
    cmd = [sys.executable, "-m", "mjgoals", "run", "--resume", str(out), "--no-progress"]
    a = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while lock_holder(out) is None and time.monotonic() < deadline and a.poll() is None:
        time.sleep(0.02)
    b = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    _, a_err = a.communicate(timeout=300)
    assert a.returncode == 0, a_err
    assert b.returncode == 2 and f"PID {a.pid}" in b.stderr, b.stderr
    assert len(b.stderr.strip().splitlines()) == 1
