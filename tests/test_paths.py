"""One seed, three paths, the same bytes: a direct run, the same run through a sweep worker
(a warmed, persistent process), and the same run killed at random points and resumed until it
finishes. Every file of the run directory that is a function of the config and seed is
compared byte for byte (summary.json with its wall-clock fields aside), in both body modes.
"""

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

from mjgoals.config import load_config, to_toml
from mjgoals.run.rundir import read_summary
from mjgoals.sweep import plan_sweep

FILES = ("trials.csv", "matches.npz", "snapshots.npz", "benchmark.csv", "coverage.npz")
VOLATILE = ("wall_seconds", "timesteps_per_second")
CASES = {
    "kinematic": ["body.mode=kinematic", "run.timesteps=30000"],
    "physics": ["body.mode=physics", "run.timesteps=4000"],
}
COMMON = [
    "run.trials=0",
    "run.snapshot_every=10",
    "benchmark.evaluations=3",
    "run.checkpoint_seconds=0.2",
]


def _cli(*args: str, **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "mjgoals", *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def _summary(d: Path) -> dict:
    s = read_summary(d) or {}
    for k in VOLATILE:
        s.pop(k, None)
    return s


def _same_files(a: Path, b: Path) -> None:
    for name in FILES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), f"{name}: {a} vs {b}"
    assert _summary(a) == _summary(b)


def _checkpoint_mtime(out: Path) -> int | None:
    p = out / "checkpoint.json"
    return p.stat().st_mtime_ns if p.is_file() else None


def _killed_and_resumed(cfg_file: Path, out: Path, rng: np.random.Generator) -> int:
    """Run ``cfg_file`` into ``out``, SIGTERM it at random moments after a checkpoint, resume
    until it finishes; returns the number of kills that interrupted it."""
    kills = 0
    args = ["run", "--config", str(cfg_file), "--out", str(out), "--no-progress"]
    for attempt in range(12):
        before = _checkpoint_mtime(out)
        proc = _cli(*(args if attempt == 0 else ["run", "--resume", str(out), "--no-progress"]))
        deadline = time.monotonic() + 120
        while _checkpoint_mtime(out) == before and proc.poll() is None:  # this process's own
            assert time.monotonic() < deadline, "no checkpoint"
            time.sleep(0.02)
        if attempt < 3:  # the first three processes die at a random moment of their run
            time.sleep(float(rng.uniform(0.0, 0.4)))
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=180)
        if (read_summary(out) or {}).get("finished"):  # (a late signal may hit its exit)
            return kills
        assert proc.returncode in (130, -signal.SIGTERM), err  # checkpointed, or killed early
        kills += 1
    raise AssertionError("the run did not finish")


@pytest.mark.parametrize("mode", sorted(CASES))
def test_one_seed_same_bytes_direct_sweep_and_resumed(mode, tmp_path):
    from mjgoals.run.runner import run

    sets = CASES[mode] + COMMON
    # the sweep worker's path: one run of a one-seed sweep, in a persistent warmed worker
    sweep_out = tmp_path / "sweep"
    opts = [opt for s in sets for opt in ("--set", s)]
    proc = _cli(
        "sweep",
        "--out",
        str(sweep_out),
        "--seeds",
        "1",
        "--base-seed",
        "5",
        "--workers",
        "1",
        "--no-progress",
        *opts,
    )
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    planned = plan_sweep(sweep_out, load_config(sets=sets), seeds=1, base_seed=5).runs[0]
    via_sweep = sweep_out / "runs" / planned.name
    assert json.loads((via_sweep / "summary.json").read_text())["finished"]

    # the direct path, in this process
    direct = tmp_path / "direct"
    run(planned.cfg, direct, progress=False)
    _same_files(direct, via_sweep)

    # killed at random points and resumed, checkpointing often
    cfg_file = tmp_path / "run.toml"
    killed_cfg = load_config(sets=[f"run.seed={planned.cfg.run.seed}", *sets])
    assert killed_cfg == planned.cfg
    cfg_file.write_text(to_toml(killed_cfg))
    rng = np.random.default_rng(int(planned.cfg.run.seed) % 2**32)
    resumed = tmp_path / "resumed"
    kills = _killed_and_resumed(cfg_file, resumed, rng)
    _same_files(direct, resumed)
    assert kills >= 1
