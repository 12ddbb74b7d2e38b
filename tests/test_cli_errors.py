"""Every failure at the command line is one line: bad input, full disks, Ctrl-C, early kills."""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mjgoals.cli import main
from mjgoals.config import load_config
from mjgoals.errors import RunInterrupted
from mjgoals.run.rundir import checkpoint_info, is_temp_name, run_status
from mjgoals.run.runner import run

ROOT = Path(__file__).resolve().parents[1]
RUN = ["run", "--mode", "kinematic", "--no-progress"]


def _err(capsys, argv, code=2) -> str:
    assert main(argv) == code
    e = capsys.readouterr().err.strip()
    assert "\n" not in e and "Traceback" not in e, e
    return e


def _mjgoals(*argv, limit_bytes=None, timeout=240, **kw):
    def limit():
        if limit_bytes is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    return subprocess.run(
        [sys.executable, "-m", "mjgoals", *argv],
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=limit,
        cwd=kw.get("cwd"),
    )


def test_bad_input_is_one_line(tmp_path, capsys):
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(b"[predictor]\n# caf\xe9\ntau_xi = 2.0\n")
    assert "UTF-8" in _err(capsys, ["run", "--config", str(bad)])
    assert "--seed" in _err(capsys, ["episode", "--seed", "-1"])
    assert "--out" in _err(capsys, [*RUN, "--timesteps", "100", "--out", ""])
    assert "--resume" in _err(capsys, ["run", "--resume", ""])
    out = tmp_path / "r"
    run(load_config(sets=["body.mode=kinematic", "run.timesteps=300"]), out, progress=False)
    for v in ("nan", "inf", "-1"):
        assert "--start-noise" in _err(capsys, ["evaluate", str(out), "--start-noise", v])
    assert not (out / "evaluation.json").exists()


def test_force_through_the_cli(tmp_path, capsys, monkeypatch):
    thesis = tmp_path / "thesis"
    thesis.mkdir()
    (thesis / "ch1.tex").write_text("precious")
    assert "refuses" in _err(capsys, [*RUN, "--timesteps", "100", "--out", str(thesis), "--force"])
    assert (thesis / "ch1.tex").read_text() == "precious"
    monkeypatch.chdir(thesis)
    assert "refuses" in _err(capsys, [*RUN, "--timesteps", "100", "--out", ".", "--force"])
    assert os.listdir(thesis) == ["ch1.tex"]
    # a run directory is replaced, and only what it holds
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "r"
    assert main([*RUN, "--timesteps", "200", "--seed", "1", "--out", str(out)]) == 0
    assert main([*RUN, "--timesteps", "300", "--seed", "2", "--out", str(out), "--force"]) == 0
    assert json.loads((out / "summary.json").read_text())["timesteps"] == 300


def test_interrupt_before_any_checkpoint_says_nothing_saved(tmp_path, capsys, monkeypatch):
    from mjgoals.run import paper_job

    def interrupted_start(*a, **k):
        raise KeyboardInterrupt  # Ctrl-C while the body is being built

    monkeypatch.setattr(paper_job, "make_env", interrupted_start)
    out = tmp_path / "r"
    assert main([*RUN, "--timesteps", "100", "--out", str(out)]) == 130
    err = capsys.readouterr().err
    assert "nothing saved" in err and "checkpoint saved" not in err
    with pytest.raises(RunInterrupted) as exc:
        run(load_config(sets=["run.timesteps=100"]), tmp_path / "r2", progress=False)
    assert exc.value.checkpoint_timestep is None
    # no circle: --resume and a plain re-run both point to --force, which works
    assert "--force" in _err(capsys, ["run", "--resume", str(out)])
    e = _err(capsys, [*RUN, "--timesteps", "100", "--out", str(out)])
    assert "--force" in e and "--resume" not in e
    monkeypatch.undo()
    assert main([*RUN, "--timesteps", "100", "--out", str(out), "--force"]) == 0


def test_repeated_signals_never_claim_a_checkpoint_that_is_not_there(tmp_path):
    """SIGTERM twice, at several moments: what is printed is what is on disk."""
    for delay in (0.0, 0.5, 2.0, 4.0):
        out = tmp_path / f"r{delay}"
        # long enough to outlast the last signal (the compiled loop does ~100k timesteps/s)
        cmd = [sys.executable, "-m", "mjgoals", *RUN, "--timesteps", "2000000", "--out", str(out)]
        cmd += ["--set", "run.stop_when_converged=false"]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(delay)
        proc.send_signal(signal.SIGTERM)
        time.sleep(0.01)
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
        assert "Traceback" not in err, err
        info = checkpoint_info(out)
        if "checkpoint at timestep" in err:
            saved = int(err.split("checkpoint at timestep ")[1].split()[0])
            assert info is not None and info["timestep"] == saved
            assert run_status(out) == "interrupted"
        else:
            assert proc.returncode in (130, -signal.SIGTERM)
            assert "checkpoint saved" not in err


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_during_imports_is_one_line(tmp_path):
    for delay in (0.3, 0.8, 1.5):
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "mjgoals",
                *RUN,
                "--timesteps",
                "100000",
                "--out",
                str(tmp_path / f"r{delay}"),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            # a shell's background job inherits SIGINT ignored, and Python then keeps it
            # ignored: give the child the default, as a terminal's Ctrl-C would find it
            preexec_fn=_default_sigint,
        )
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        assert "Traceback" not in err, (delay, err)
        assert proc.returncode in (130, -signal.SIGINT), (delay, proc.returncode, err)
        assert len(err.strip().splitlines()) <= 1, err


def test_file_size_limit_is_one_line_and_keeps_earlier_results(tmp_path):
    """``ulimit -f`` (the same OSError as a full disk): one line naming the file; the
    results already on disk are intact and the run still resumes."""
    out = tmp_path / "r"
    r = _mjgoals(*RUN, "--timesteps", "3000", "--out", str(out), limit_bytes=60_000)
    assert r.returncode != 0 and "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "File too large" in lines[0] and str(out) in lines[0], lines
    assert run_status(out) in ("interrupted", "new")
    assert not [p for p in out.iterdir() if is_temp_name(p.name)]
    # evaluate and figures of a finished run, under the same limit
    done = tmp_path / "done"
    run(load_config(sets=["body.mode=kinematic", "run.timesteps=3000"]), done, progress=False)
    rnd = tmp_path / "rnd"
    run(
        load_config(sets=["body.mode=kinematic", "run.timesteps=500", "run.random=true"]),
        rnd,
        progress=False,
    )
    before = (done / "summary.json").read_bytes()
    r = _mjgoals("figures", str(done), "--random-run", str(rnd), limit_bytes=20_000)
    assert r.returncode != 0 and "Traceback" not in r.stderr, r.stderr
    assert "File too large" in r.stderr.strip().splitlines()[-1]
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert (done / "summary.json").read_bytes() == before


def test_video_is_atomic_under_a_file_size_limit(tmp_path):
    from mjgoals.body.rendering import gl_available

    ok, why = gl_available()
    if not ok:
        pytest.skip(why)
    video = tmp_path / "ep.mp4"
    r = _mjgoals("episode", "--steps", "300", "--video", str(video), limit_bytes=4_000)
    assert r.returncode != 0 and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not video.exists() and list(tmp_path.iterdir()) == []
    r = _mjgoals("episode", "--steps", "20", "--video", str(video))
    assert r.returncode == 0 and video.stat().st_size > 0


def test_stale_temp_files_are_cleaned_at_the_next_start(tmp_path):
    out = tmp_path / "r"
    cfg = load_config(sets=["body.mode=kinematic", "run.timesteps=2000"])
    run(cfg, out, progress=False)
    (out / ".mjgoals-tmp-abc123abc123-trials.csv").write_text("left by a kill -9")
    (out / "checkpoint-99.npz").write_bytes(b"an orphaned generation")
    (out / "summary.json").unlink()
    assert main(["run", "--resume", str(out), "--no-progress"]) == 0
    names = {p.name for p in out.iterdir()}
    assert ".mjgoals-tmp-abc123abc123-trials.csv" not in names
    assert "checkpoint-99.npz" not in names
    assert checkpoint_info(out)["arrays"] in names


def test_kill_before_the_first_checkpoint_then_the_advice_works(tmp_path):
    """kill -9 as early as the run directory exists: the advice given leads to a run."""
    out = tmp_path / "r"
    cmd = [sys.executable, "-m", "mjgoals", *RUN, "--timesteps", "3000", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    while not (out / "mjgoals.json").exists() and proc.poll() is None:
        time.sleep(0.002)
    proc.kill()
    proc.communicate()
    status = run_status(out)
    assert status in ("new", "interrupted", "finished")
    if status == "interrupted":
        r = _mjgoals("run", "--resume", str(out), "--no-progress")
    else:
        r = _mjgoals(*RUN[:-1], "--timesteps", "3000", "--out", str(out))
        assert r.returncode == 2 and "--force" in r.stderr
        r = _mjgoals(*RUN, "--timesteps", "3000", "--out", str(out), "--force")
    assert r.returncode == 0, r.stderr
    assert np.isfinite(json.loads((out / "summary.json").read_text())["mean_competence"])


def test_an_import_broken_by_ctrl_c_counts_as_interrupted():
    """A KeyboardInterrupt inside a compiled extension's initialisation reaches Python as an
    ImportError chained to it (seen in CI with ``mujoco._specs``); it is still Ctrl-C."""
    from mjgoals.cli import interrupted_import

    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as kbd:
            raise ImportError("initialization failed") from kbd
    except ImportError as exc:
        assert interrupted_import(exc)
    assert not interrupted_import(ImportError("no module named x"))
