"""Reading a hostile run directory: files that are not regular files, unbounded files, .npy
headers declaring huge shapes, non-finite checkpoint state and arrays whose shapes do not fit
the run's config. Every case is one line (exit 2), never a hang, an allocation or a traceback.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from mjgoals.cli import main
from mjgoals.config import load_config
from mjgoals.errors import UserError
from mjgoals.run.checkpoint import load_checkpoint
from mjgoals.run.rundir import (
    CHECKPOINT,
    MATCHES,
    SUMMARY,
    TRIALS,
    RunDir,
    checkpoint_info,
    npz_bytes,
    read_summary,
    run_status,
)
from mjgoals.run.runner import run

ROOT = Path(__file__).resolve().parents[1]


def _cfg(*sets):
    return load_config(sets=["body.mode=kinematic", "run.timesteps=1500", *sets])


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("reads") / "run"
    run(_cfg("run.seed=4", "run.snapshot_every=5"), out, progress=False)
    return out


@pytest.fixture(scope="module")
def random_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("reads") / "rnd"
    run(_cfg("run.random=true", "run.timesteps=300"), out, progress=False)
    return out


def parse_npz(blob: bytes, where: str) -> dict[str, np.ndarray]:
    """The arrays of a trusted npz made by the tests (numpy's own reader, no pickle)."""
    with np.load(io.BytesIO(blob), allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _copy(finished: Path, tmp_path: Path, name: str = "d") -> Path:
    d = tmp_path / name
    shutil.copytree(finished, d)
    return d


@contextlib.contextmanager
def _deadline(seconds: int):
    """Fail (instead of hanging for good) if the block has not returned in ``seconds``: a
    blocking open() or read() is interrupted by the alarm's exception."""

    def expired(signum, frame):
        raise TimeoutError(f"still blocked after {seconds} s")

    old = signal.signal(signal.SIGALRM, expired)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _one_line_exit_2(argv: list[str], capsys, *, names: str) -> str:
    with _deadline(60):
        code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2, (argv, err)
    assert "\n" not in err and "Traceback" not in err, err
    assert names in err, err
    return err


def _cli(args: list[str], *, timeout: float, memory: int | None = None):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}

    def limit():  # pragma: no cover - runs in the child
        if memory is not None:
            resource.setrlimit(resource.RLIMIT_AS, (memory, memory))

    return subprocess.run(
        [sys.executable, "-m", "mjgoals", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        preexec_fn=limit,
        check=False,
    )


# ----------------------------------------------------------------------------- file kinds
def test_fifo_summary_resume_is_one_line_not_a_hang(finished, tmp_path):
    """``summary.json`` as a FIFO: ``run --resume`` used to block on it for good."""
    d = _copy(finished, tmp_path)
    (d / SUMMARY).unlink()
    os.mkfifo(d / SUMMARY)
    try:
        res = _cli(["run", "--resume", str(d), "--no-progress"], timeout=120)
    except subprocess.TimeoutExpired:
        pytest.fail("mjgoals run --resume blocked on a FIFO summary.json")
    err = res.stderr.strip()
    assert res.returncode == 2, err
    assert "\n" not in err and "Traceback" not in err, err
    assert str(d / SUMMARY) in err and "FIFO" in err, err


@pytest.mark.parametrize("name", [SUMMARY, CHECKPOINT])
def test_symlink_to_dev_zero_is_refused_not_read(finished, tmp_path, name):
    """A symlink to /dev/zero: an unbounded read that ended in a MemoryError traceback."""
    d = _copy(finished, tmp_path)
    (d / name).unlink()
    (d / name).symlink_to("/dev/zero")
    res = _cli(["run", "--resume", str(d), "--no-progress"], timeout=180, memory=6 * 2**30)
    err = res.stderr.strip()
    assert res.returncode == 2, err[-2000:]
    assert "\n" not in err and "Traceback" not in err, err[-2000:]
    assert str(d / name) in err and "symbolic link" in err, err


@pytest.mark.parametrize(
    "name", ["mjgoals.json", "config.toml", SUMMARY, CHECKPOINT, TRIALS, MATCHES, "meta.json"]
)
def test_no_file_of_a_run_directory_is_opened_unless_regular(finished, tmp_path, capsys, name):
    """Each file as a FIFO (and as a symlink to a good copy of itself): every command that
    reads it refuses in one line naming it, and nothing blocks."""
    for kind in ("fifo", "symlink"):
        d = _copy(finished, tmp_path, f"{kind}-{name}")
        target = d / name
        if kind == "fifo":
            target.unlink()
            os.mkfifo(target)
        else:
            kept = tmp_path / f"kept-{kind}-{name}"
            target.rename(kept)
            target.symlink_to(kept)
        with _deadline(60):
            with pytest.raises(UserError) as exc:
                if name in (TRIALS, MATCHES, "meta.json"):
                    rd = RunDir(d)
                    {TRIALS: rd.trials, MATCHES: rd.matches, "meta.json": rd.meta}[name]()
                elif name == CHECKPOINT:
                    load_checkpoint(d)
                else:
                    run_status(d)
                    RunDir(d).summary()
        msg = str(exc.value)
        assert "\n" not in msg and str(target) in msg, msg
        assert ("FIFO" if kind == "fifo" else "symbolic link") in msg, msg
    _one_line_exit_2(["run", "--resume", str(d), "--no-progress"], capsys, names=name)


def test_a_file_larger_than_its_bound_is_refused_before_reading(finished, tmp_path):
    d = _copy(finished, tmp_path)
    with (d / SUMMARY).open("r+b") as fh:  # sparse: no disk used
        fh.truncate(200 * 2**20)
    with _deadline(30), pytest.raises(UserError, match="more than the format allows"):
        read_summary(d)
    with pytest.raises(UserError, match="more than the format allows"):
        RunDir(d).summary()


# ----------------------------------------------------------------------------- checkpoints
def _rewrite_checkpoint(d: Path, blob: bytes) -> None:
    """Replace the arrays file with ``blob`` and give checkpoint.json its true checksum."""
    info = checkpoint_info(d)
    (d / info["arrays"]).write_bytes(blob)
    info["arrays_sha256"] = hashlib.sha256(blob).hexdigest()
    (d / CHECKPOINT).write_text(json.dumps(info))


def _arrays(d: Path) -> dict[str, np.ndarray]:
    info = checkpoint_info(d)
    return parse_npz((d / info["arrays"]).read_bytes(), "x")


def _npz_with_header(arrays: dict[str, np.ndarray], name: str, shape: tuple) -> bytes:
    """An npz of ``arrays`` whose member ``name`` has a header declaring ``shape`` (its data
    left as it was)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for key, value in arrays.items():
            with zf.open(f"{key}.npy", "w", force_zip64=True) as fh:
                if key == name:
                    header = {"descr": "<f8", "fortran_order": False, "shape": shape}
                    np.lib.format.write_array_header_1_0(fh, header)
                    fh.write(np.ascontiguousarray(value, "<f8").tobytes())
                else:
                    np.lib.format.write_array(fh, value, allow_pickle=False)
    return buf.getvalue()


def test_a_checkpoint_header_declaring_a_huge_shape_allocates_nothing(finished, tmp_path, capsys):
    """A valid checksum over an .npy header of 72.8 TiB: refused before numpy allocates."""
    d = _copy(finished, tmp_path)
    arrays = _arrays(d)
    _rewrite_checkpoint(d, _npz_with_header(arrays, "agent/W_som", (10**7, 10**6)))
    with pytest.raises(UserError) as exc:
        load_checkpoint(d)
    msg = str(exc.value)
    assert "header declares (10000000, 1000000)" in msg and "\n" not in msg, msg
    _one_line_exit_2(["run", "--resume", str(d), "--no-progress"], capsys, names="W_som")
    # the same for a derived file
    m = parse_npz((d / MATCHES).read_bytes(), "m")
    (d / MATCHES).write_bytes(_npz_with_header(m, "touch", (10**9, 30)))
    with pytest.raises(UserError, match="header declares"):
        RunDir(d).matches()


@pytest.mark.parametrize("key", ["agent/W_som", "agent/psi", "logs/match_touch", "som_prev"])
def test_a_checkpoint_holding_nan_is_refused_at_load(finished, tmp_path, capsys, key):
    """NaN in the state (with a valid checksum) reached the loop: a ValueError traceback."""
    d = _copy(finished, tmp_path)
    arrays = _arrays(d)
    v = arrays[key].copy()
    v.reshape(-1)[0] = np.nan
    arrays[key] = v
    _rewrite_checkpoint(d, npz_bytes(arrays))
    with pytest.raises(UserError) as exc:
        load_checkpoint(d)
    assert key in str(exc.value) and "NaN" in str(exc.value), exc.value
    _one_line_exit_2(["run", "--resume", str(d), "--no-progress"], capsys, names=key)


def test_targets_without_a_goal_may_be_nan_but_not_with_one(finished, tmp_path):
    d = _copy(finished, tmp_path)
    arrays = _arrays(d)
    has = arrays["agent/has_target"].astype(bool)
    assert has.any() and np.isnan(arrays["agent/targets"][~has]).all()
    load_checkpoint(d)  # NaN where there is no target: the format
    t = arrays["agent/targets"].copy()
    t[np.flatnonzero(has)[0], 0] = np.nan
    arrays["agent/targets"] = t
    _rewrite_checkpoint(d, npz_bytes(arrays))
    with pytest.raises(UserError, match="agent/targets"):
        load_checkpoint(d)


# ----------------------------------------------------------------------------- derived files
def _replace_array(d: Path, name: str, key: str, value: np.ndarray) -> None:
    arrays = parse_npz((d / name).read_bytes(), name)
    arrays[key] = value
    (d / name).write_bytes(npz_bytes(arrays))


def test_matches_touch_of_the_wrong_width_is_one_line_everywhere(
    finished, random_run, tmp_path, capsys
):
    """touch (M, 5) in a run of 30 sensors: figures and video raised tracebacks, report
    accepted it."""
    d = _copy(finished, tmp_path)
    m = RunDir(d).matches()
    assert len(m["touch"]) > 0
    _replace_array(d, MATCHES, "touch", m["touch"][:, :5].copy())
    with pytest.raises(UserError) as exc:
        RunDir(d).matches()
    assert "touch has shape" in str(exc.value) and "(M, 30)" in str(exc.value), exc.value
    _one_line_exit_2(["figures", str(d), "--random-run", str(random_run)], capsys, names="touch")
    _one_line_exit_2(["report", str(d)], capsys, names="touch")
    from mjgoals.body.rendering import gl_available

    if gl_available()[0]:
        goal = str(int(m["goal"][0]))  # a goal with a target: the matches are read first
        argv = ["video", str(d), "--goal", goal, "--no-mosaic", "--size", "320x180"]
        _one_line_exit_2(argv, capsys, names="touch")


@pytest.mark.parametrize(
    ("name", "key", "bad", "match"),
    [
        (MATCHES, "psi", lambda v: v[:, :3].copy(), r"psi has shape .*\(M, 25\)"),
        (MATCHES, "goal", lambda v: v + 100, "goal holds values >= 25"),
        (MATCHES, "posture", lambda v: np.where(v == v, np.inf, v), "posture holds NaN or inf"),
        (MATCHES, "timestep", lambda v: v.astype(np.float64), "timestep is float64"),
        ("snapshots.npz", "psi", lambda v: v[:-1].copy(), r"psi has shape"),
        ("snapshots.npz", "som_weights", lambda v: v.astype(np.float64), "som_weights is"),
        ("coverage.npz", "counts", lambda v: -v - 1, "counts holds values below 0"),
    ],
)
def test_derived_arrays_are_checked_against_the_config(finished, tmp_path, name, key, bad, match):
    d = _copy(finished, tmp_path)
    arrays = parse_npz((d / name).read_bytes(), name)
    _replace_array(d, name, key, bad(arrays[key]))
    rd = RunDir(d)
    read = {MATCHES: rd.matches, "snapshots.npz": rd.snapshots, "coverage.npz": rd.coverage}
    with pytest.raises(UserError, match=match) as exc:
        read[name]()
    assert "\n" not in str(exc.value)


def test_trials_csv_values_are_checked(finished, tmp_path):
    d = _copy(finished, tmp_path)
    lines = (d / TRIALS).read_text().split("\n")
    for col, value, match in ((3, "99", "goal outside"), (4, "2", "matched"), (0, "1.5", "trial")):
        cells = lines[1].split(",")
        cells[col] = value
        (d / TRIALS).write_text("\n".join([lines[0], ",".join(cells), *lines[2:]]))
        with pytest.raises(UserError, match=match):
            RunDir(d).trials()


def test_summary_of_the_wrong_types_is_refused(finished, tmp_path):
    d = _copy(finished, tmp_path)
    s = json.loads((d / SUMMARY).read_text())
    (d / SUMMARY).write_text(json.dumps({**s, "timesteps": "many"}))
    with pytest.raises(UserError, match="timesteps"):
        RunDir(d).summary()
    assert read_summary(d) is None  # the lenient reader: damaged, repaired by --resume
    # json.dumps writes a NaN float as the bare token NaN (not JSON, but Python reads it)
    (d / SUMMARY).write_text(json.dumps({**s, "mean_competence": float("nan")}))
    with pytest.raises(UserError, match="NaN"):
        RunDir(d).summary()


def test_a_healthy_run_reads_as_before(finished):
    rd = RunDir(finished)
    t, m, s = rd.trials(), rd.matches(), rd.snapshots()
    rd.check_consistent(rd.summary(), t, m, s)
    assert m["touch"].shape[1] == 30 and s["som_weights"].dtype == np.float32
    assert run_status(finished) == "finished"
    st, cfg = load_checkpoint(finished)
    assert st.trial == len(t["trial"]) and cfg.run.seed == 4
