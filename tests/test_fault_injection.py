"""kill -9 at random moments, in both body modes: every interrupted run resumes to results
identical to an uninterrupted run (the checkpoint at timestep 0 makes every kill resumable
once the run directory exists), and a run killed during its final writes is repaired by the
same ``--resume``."""

from __future__ import annotations

import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mjgoals.config import load_config
from mjgoals.run.rundir import checkpoint_info, is_temp_name, read_summary, run_status
from mjgoals.run.runner import run

KILLS_PER_MODE = 6
LENGTH = {"kinematic": 60000, "physics": 7000}  # ~0.5 s of stepping each
DERIVED = ("trials.csv", "matches.npz", "snapshots.npz")
VOLATILE = ("wall_seconds", "timesteps_per_second")


def _sets(mode: str) -> list[str]:
    return [
        f"body.mode={mode}",
        f"run.timesteps={LENGTH[mode]}",
        "run.seed=11",
        "run.snapshot_every=10",
        "run.checkpoint_seconds=0.2",
    ]


def _cmd(mode: str, out: Path, status: str) -> list[str]:
    base = [sys.executable, "-m", "mjgoals", "run", "--no-progress"]
    if status in ("interrupted", "damaged"):  # damaged: killed during the final writes
        return [*base, "--resume", str(out)]
    words = [w for s in _sets(mode) for w in ("--set", s)]
    return [*base, *words, "--out", str(out), *(["--force"] if status == "new" else [])]


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_kill_9_at_random_moments_then_resume_is_identical(tmp_path, mode):
    rng = random.Random(f"faults-{mode}")
    ref = tmp_path / "reference"
    run(load_config(sets=_sets(mode)), ref, progress=False)
    out = tmp_path / "killed"
    kills = 0
    landed = []  # after each kill: the timestep of the checkpoint left on disk (None: none)
    for _ in range(4 * KILLS_PER_MODE):
        status = run_status(out)
        if status == "finished":  # the kill landed after the run's last write (during exit)
            _assert_same(out, ref)
            if kills >= KILLS_PER_MODE:
                break
            out = tmp_path / f"killed{kills}-{rng.randrange(10**6)}"
            status = run_status(out)
        # "damaged": the kill landed between the final checkpoint and the summary, which the
        # resume repairs (docs/rundir.md)
        assert status in ("absent", "new", "interrupted", "damaged"), status
        proc = subprocess.Popen(
            _cmd(mode, out, status), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
        )
        if kills < KILLS_PER_MODE:
            # half the kills at a random moment after start (imports, set-up, first
            # checkpoint), half at a random moment once the run is stepping
            if kills % 2 == 0:
                time.sleep(rng.uniform(0.0, 3.0))
            else:
                t_end = time.monotonic() + 60
                seen = (checkpoint_info(out) or {}).get("generation")
                while proc.poll() is None and time.monotonic() < t_end:
                    if (checkpoint_info(out) or {}).get("generation") not in (None, seen):
                        break
                    time.sleep(0.01)
                time.sleep(rng.uniform(0.0, 0.6))
            if proc.poll() is None:
                proc.send_signal(signal.SIGKILL)
                kills += 1
        _, err = proc.communicate(timeout=300)
        if proc.returncode == 0:
            _assert_same(out, ref)
            if kills >= KILLS_PER_MODE:
                break
            # finished before the kill: start again so that every kill lands in a run
            out = tmp_path / f"killed{kills}-{rng.randrange(10**6)}"
            continue
        assert proc.returncode == -signal.SIGKILL, err
        landed.append((checkpoint_info(out) or {}).get("timestep"))
        # no file of the run is ever left empty or cut short: only an atomic write's own temp
        # file (".mjgoals-tmp-XXXX-NAME", never read, removed by the resume) may be caught half made
        assert not [p for p in out.glob("*.npz") if not _temp(p) and p.stat().st_size == 0]
    assert kills >= KILLS_PER_MODE
    # kills landed both early and in the middle of the run
    assert len({t for t in landed if t}) >= 2, landed
    print(mode, "checkpoint timesteps after each kill:", landed)
    _assert_same(out, ref)


def _temp(path: Path) -> bool:
    """An atomic write's temp file (``mjgoals.run.rundir.atomic_output``)."""
    return is_temp_name(path.name)


def _assert_same(out: Path, ref: Path) -> None:
    assert run_status(out) == "finished"
    assert not [p.name for p in out.iterdir() if _temp(p)]  # the resume removed every temp
    for name in DERIVED:
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name
    got, want = read_summary(out), read_summary(ref)
    for key in VOLATILE:
        got.pop(key), want.pop(key)
    assert got == want
