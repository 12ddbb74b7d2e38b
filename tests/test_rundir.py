"""The run directory as data: atomic writes, umask, NaN, status, marker, --force rules."""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import numpy as np
import pytest

from mjgoals.errors import UserError
from mjgoals.run import rundir
from mjgoals.run.rundir import (
    TRIAL_COLUMNS,
    TRIAL_TYPES,
    atomic_output,
    atomic_write_bytes,
    check_replaceable,
    child_dir,
    clean_stale,
    npz_bytes,
    run_status,
    write_csv,
    write_json,
    write_marker,
)


def test_atomic_write_failure_keeps_the_old_file_and_leaves_no_temp(tmp_path, monkeypatch):
    p = tmp_path / "summary.json"
    write_json(p, {"a": 1})

    def full_disk(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(rundir.os, "replace", full_disk)
    with pytest.raises(UserError) as exc:
        write_json(p, {"a": 2})
    assert str(p) in str(exc.value) and "No space left" in str(exc.value)
    assert "\n" not in str(exc.value)
    assert json.loads(p.read_text()) == {"a": 1}
    assert [q.name for q in tmp_path.iterdir()] == ["summary.json"]


def test_atomic_output_removes_a_partial_file(tmp_path):
    target = tmp_path / "goal.mp4"
    target.write_bytes(b"old video")
    with pytest.raises(RuntimeError), atomic_output(target) as tmp:
        assert tmp.suffix == ".mp4" and tmp.parent == tmp_path
        tmp.write_bytes(b"half a vid")
        raise RuntimeError("encoder died")
    assert target.read_bytes() == b"old video"
    assert [q.name for q in tmp_path.iterdir()] == ["goal.mp4"]


@pytest.mark.parametrize("mask", [0o022, 0o027, 0o002])
def test_files_honour_the_umask(tmp_path, mask):
    old = os.umask(mask)
    try:
        p = tmp_path / "x.json"
        write_json(p, {})
        with atomic_output(tmp_path / "v.mp4") as tmp:
            tmp.write_bytes(b"v")
    finally:
        os.umask(old)
    assert p.stat().st_mode & 0o777 == 0o666 & ~mask
    assert (tmp_path / "v.mp4").stat().st_mode & 0o777 == 0o666 & ~mask


def test_json_is_standard_nan_becomes_null(tmp_path):
    p = tmp_path / "e.json"
    write_json(p, {"x": float("nan"), "y": [np.float64("inf"), np.int64(3)], "z": np.zeros(2)})

    def refuse(name):
        raise AssertionError(f"non-standard JSON constant {name}")

    assert json.loads(p.read_text(), parse_constant=refuse) == {
        "x": None,
        "y": [None, 3],
        "z": [0.0, 0.0],
    }


def test_nan_in_csv_reads_as_float_in_pandas_and_polars(tmp_path):
    p = tmp_path / "trials.csv"
    rows = np.array([[0, 1, 110, -1, 0, 110, np.nan, np.nan, 0.5, 0.25]])
    rows = np.vstack([rows, [1, 111, 150, 3, 1, 40, 0.125, -0.5, 0.0, 1.5]])
    write_csv(p, TRIAL_COLUMNS, rows, types=TRIAL_TYPES)
    assert "nan" not in p.read_text()
    assert p.read_text().splitlines()[1] == "0,1,110,-1,0,110,NaN,NaN,0.5,0.25"
    assert p.read_text().splitlines()[2] == "1,111,150,3,1,40,0.125,-0.5,0.0,1.5"
    pd = pytest.importorskip("pandas")
    df = pd.read_csv(p)
    assert df["psi"].dtype == np.float64 and np.isnan(df["psi"][0]) and df["psi"][1] == 0.125
    assert df["xi"].dtype == np.float64
    try:
        import polars as pl
    except ImportError:
        pl = None
    if pl is not None:
        t = pl.read_csv(p)
        assert t.schema["psi"] == pl.Float64 and t.schema["xi"] == pl.Float64


def test_npz_is_deterministic_and_never_pickled(tmp_path):
    arrays = {"a": np.arange(3), "b": np.zeros((2, 2), np.float32)}
    assert npz_bytes(arrays) == npz_bytes(arrays)
    with pytest.raises(ValueError):
        npz_bytes({"o": np.array([object()], dtype=object)})


def test_force_refuses_what_is_not_a_run(tmp_path, monkeypatch):
    thesis = tmp_path / "thesis"
    thesis.mkdir()
    (thesis / "chapter1.tex").write_text("precious")
    with pytest.raises(UserError, match="not an mjgoals run or sweep directory"):
        check_replaceable(thesis)
    # never ., a parent of ., $HOME or / - not even when they are mjgoals directories
    run = tmp_path / "run"
    run.mkdir()
    write_marker(run, "run")
    (run / "sub").mkdir()
    monkeypatch.chdir(run / "sub")
    for bad in (Path("."), Path(".."), run, Path("/")):
        with pytest.raises(UserError, match="refuses"):
            check_replaceable(bad)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("HOME", str(run))
    with pytest.raises(UserError, match="refuses"):
        check_replaceable(run)
    monkeypatch.setenv("HOME", str(run / "sub"))
    with pytest.raises(UserError, match="HOME"):
        check_replaceable(run)
    monkeypatch.setenv("HOME", str(tmp_path / "elsewhere"))
    with pytest.raises(UserError, match=r"does not \(sub/\)"):  # not a run's entry
        check_replaceable(run)
    (run / "sub").rmdir()
    check_replaceable(run)  # a run directory: fine
    (tmp_path / "empty").mkdir()
    check_replaceable(tmp_path / "empty")
    check_replaceable(tmp_path / "absent")
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    write_marker(sweep, "sweep")
    check_replaceable(sweep)
    assert (thesis / "chapter1.tex").read_text() == "precious"


def test_status_and_stale_temp_cleaning(tmp_path):
    assert run_status(tmp_path / "none") == "absent"
    d = tmp_path / "r"
    d.mkdir()
    assert run_status(d) == "absent"
    (d / "notes.txt").write_text("x")
    assert run_status(d) == "foreign"
    (d / "notes.txt").unlink()
    write_marker(d, "run")
    assert run_status(d) == "new"
    (d / ".mjgoals-tmp-0123456789ab-trials.csv").write_text("partial")
    (d / ".mjgoals-tmp-ba9876543210-goal_01.mp4").write_text("partial")
    atomic_write_bytes(d / "checkpoint-3.npz", b"")
    atomic_write_bytes(d / "checkpoint-4.npz", b"")
    write_json(d / "checkpoint.json", {"arrays": "checkpoint-4.npz", "finished": False})
    assert run_status(d) == "interrupted"
    removed = clean_stale(d)
    assert sorted(removed) == [
        ".mjgoals-tmp-0123456789ab-trials.csv",
        ".mjgoals-tmp-ba9876543210-goal_01.mp4",
        "checkpoint-3.npz",
    ]
    assert (d / "checkpoint-4.npz").exists()


def test_child_dir_stays_inside(tmp_path):
    assert child_dir(tmp_path, "base__seed00") == tmp_path / "base__seed00"
    for bad in ("../x", "..", "/etc", "a/b", "", ".", None, 3):
        with pytest.raises(UserError, match="inside"):
            child_dir(tmp_path, bad)


def test_csv_bytes_formats_every_value_as_its_own_cell_would():
    """The column-wise formatter against the declared rule applied value by value (int
    columns as integers, float columns repr-exact, NaN as ``NaN``, inf spelled out), float
    columns mixing all kinds of values."""
    rng = np.random.default_rng(0)
    n = 500
    rows = np.column_stack(
        [
            np.arange(n, dtype=float),  # integers
            -rng.integers(-3, 3, n).astype(float),  # integers and -0.0
            rng.standard_normal(n),  # floats
            np.where(rng.random(n) < 0.3, np.nan, rng.integers(0, 9, n)),  # ints with NaN
            np.where(rng.random(n) < 0.1, np.inf, rng.random(n) * 1e-7),
            np.where(rng.random(n) < 0.5, 2.0**53, 3.0),  # beyond exact ints
            np.where(rng.random(n) < 0.5, -np.inf, 1e300),
        ]
    )
    cols = tuple(f"c{j}" for j in range(rows.shape[1]))
    types = ("int", "int", "float", "float", "float", "float", "float")

    def cell(v: float, kind: str) -> str:  # docs/rundir.md's rule for one value
        if kind == "int":
            return str(int(v))
        if np.isnan(v):
            return "NaN"
        return repr(float(v))

    lines = [",".join(cell(float(v), k) for v, k in zip(r, types, strict=True)) for r in rows]
    want = "\n".join([",".join(cols), *lines])
    assert rundir.csv_bytes(cols, rows, types=types) == (want + "\n").encode()
    empty = rundir.csv_bytes(cols, np.zeros((0, len(cols))), types=types)
    assert empty == (",".join(cols) + "\n").encode()
    with pytest.raises(ValueError, match="declared int"):
        rundir.csv_bytes(("a",), np.array([[0.5]]), types=("int",))


def test_files_the_package_writes_into_its_directories_are_its_own(tmp_path):
    # every file a command writes into a run or comparison directory must count as ours, or
    # --force refuses to replace the directory it wrote itself
    from mjgoals.compare.plan import FACTORIAL_JSON
    from mjgoals.run.evaluate import recall_label
    from mjgoals.run.rundir import foreign_entries

    run = tmp_path / "run"
    run.mkdir()
    write_marker(run, "run")
    for name in ("evaluation.csv", "evaluation-physics.json"):
        (run / name).write_text("{}")
    label = recall_label(
        {"rule": "nearest-match", "capacity": 25, "capacity_seed": 0, "pace": 0.24, "settle": 10}
    )
    (run / f"{label}.json").write_text("{}")
    assert foreign_entries(run, "run") == []
    check_replaceable(run)
    (run / "recall-notes.txt").write_text("mine")
    assert foreign_entries(run, "run") == ["recall-notes.txt"]
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    write_marker(sweep, "sweep")
    (sweep / FACTORIAL_JSON).write_text("{}")
    assert foreign_entries(sweep, "sweep") == []
