"""Hostile or careless run and sweep directories: nothing outside them is ever written, and
nothing that is not provably ours is ever deleted (docs/rundir.md, "What is ours").

A ``.lock``, ``figures/``, ``report.md`` ... that is a symbolic link (or a FIFO, or a second
hard link) is refused with one line naming it, and what it points to stays as it was; files
that only look like temp files are never cleaned; ``--force`` replaces only directories made
entirely of the format's own entries; ``mjgoals report`` on a run being written reads a
consistent set of files or says the run is in use.
"""

from __future__ import annotations

import os
import shutil
import threading
import time
from pathlib import Path

import pytest

from mjgoals.cli import main
from mjgoals.config import load_config
from mjgoals.errors import UserError
from mjgoals.run import rundir
from mjgoals.run.lock import DirLock, lock_holder
from mjgoals.run.rundir import (
    check_replaceable,
    clean_stale,
    is_empty_dir,
    run_status,
    write_json,
    write_marker,
)
from mjgoals.run.runner import run

RUN = ["run", "--mode", "kinematic", "--no-progress"]


def _cfg(*sets):
    return load_config(sets=["body.mode=kinematic", *sets])


def _err(capsys, argv, code=2) -> str:
    assert main(argv) == code
    e = capsys.readouterr().err.strip()
    assert "\n" not in e and "Traceback" not in e, e
    return e


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """A finished learning run (1500 timesteps), a shorter one of the same config and seed
    (1000: its files are the previous checkpoint's), and a random-behaviour run."""
    root = tmp_path_factory.mktemp("made")
    run(_cfg("run.timesteps=1500"), root / "run", progress=False)
    run(_cfg("run.timesteps=1000"), root / "short", progress=False)
    run(_cfg("run.timesteps=300", "run.random=true"), root / "rnd", progress=False)
    return root


def _copy(made: Path, name: str, dest: Path) -> Path:
    shutil.copytree(made / name, dest, symlinks=True)
    return dest


def _victim(tmp_path: Path) -> Path:
    v = tmp_path / "victim.txt"
    v.write_text("the user's data\n")
    return v


# ----------------------------------------------------------------------------- the lock
def test_a_symlinked_lock_is_refused_and_its_target_kept(made, tmp_path, capsys):
    victim = _victim(tmp_path)
    out = _copy(made, "run", tmp_path / "r")
    (out / ".lock").unlink(missing_ok=True)
    (out / ".lock").symlink_to(victim)
    (out / "summary.json").unlink()  # a resume has work to do (repair)
    for argv in (
        ["run", "--resume", str(out), "--no-progress"],
        ["evaluate", str(out), "--repeats", "1", "--max-steps", "3"],
        [*RUN, "--timesteps", "300", "--out", str(out), "--force"],
    ):
        e = _err(capsys, argv)
        assert f"{out / '.lock'}" in e and "symbolic link" in e, e
        assert victim.read_text() == "the user's data\n"
    assert not (out / "summary.json").exists()
    # a new run into a directory holding only the link
    d = tmp_path / "d"
    d.mkdir()
    (d / ".lock").symlink_to(victim)
    e = _err(capsys, [*RUN, "--timesteps", "300", "--out", str(d)])
    assert ".lock" in e, e
    assert victim.read_text() == "the user's data\n"
    assert sorted(p.name for p in d.iterdir()) == [".lock"]


@pytest.mark.parametrize("kind", ["fifo", "hardlink", "directory", "dangling"])
def test_a_lock_that_is_not_our_regular_file_is_refused(tmp_path, kind):
    victim = _victim(tmp_path)
    d = tmp_path / "d"
    d.mkdir()
    lock = d / ".lock"
    if kind == "fifo":
        os.mkfifo(lock)
    elif kind == "hardlink":
        os.link(victim, lock)
    elif kind == "directory":
        lock.mkdir()
    else:
        lock.symlink_to(tmp_path / "nowhere")
    with pytest.raises(UserError) as exc:
        DirLock(d).acquire()
    assert str(lock) in str(exc.value) and "\n" not in str(exc.value)
    assert victim.read_text() == "the user's data\n"
    assert not (tmp_path / "nowhere").exists()
    assert lock_holder(d) is None


# ----------------------------------------------------------------------------- symlinked outputs
def test_a_symlinked_figures_directory_is_refused(made, tmp_path, capsys):
    out = _copy(made, "run", tmp_path / "r")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (out / "figures").symlink_to(elsewhere, target_is_directory=True)
    e = _err(capsys, ["figures", str(out), "--random-run", str(made / "rnd")])
    assert str(out / "figures") in e and "symbolic link" in e, e
    # without --random-run the figures would make figures/random_run through the link
    e = _err(capsys, ["figures", str(out), "--random-timesteps", "200"])
    assert str(out / "figures") in e, e
    assert list(elsewhere.iterdir()) == []


def test_a_symlinked_random_run_is_refused(made, tmp_path, capsys):
    out = _copy(made, "run", tmp_path / "r")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (out / "figures").mkdir()
    (out / "figures" / "random_run").symlink_to(elsewhere, target_is_directory=True)
    e = _err(capsys, ["figures", str(out), "--random-timesteps", "200"])
    assert str(out / "figures" / "random_run") in e, e
    assert list(elsewhere.iterdir()) == []


@pytest.mark.parametrize(
    "name,argv",
    [
        ("report.md", ["report"]),
        ("report.json", ["report"]),
        ("evaluation.csv", ["evaluate", "--repeats", "1", "--max-steps", "3"]),
    ],
)
def test_a_symlinked_output_file_is_refused(made, tmp_path, capsys, name, argv):
    out = _copy(made, "run", tmp_path / "r")
    victim = _victim(tmp_path)
    (out / name).symlink_to(victim)
    e = _err(capsys, [argv[0], str(out), *argv[1:]])
    assert str(out / name) in e and "symbolic link" in e, e
    assert victim.read_text() == "the user's data\n"
    assert (out / name).is_symlink()


def test_atomic_writes_never_replace_what_is_not_a_regular_file(tmp_path):
    victim = _victim(tmp_path)
    link = tmp_path / "summary.json"
    link.symlink_to(victim)
    with pytest.raises(UserError, match="symbolic link"):
        write_json(link, {"a": 1})
    assert link.is_symlink() and victim.read_text() == "the user's data\n"
    fifo = tmp_path / "trials.csv"
    os.mkfifo(fifo)
    with pytest.raises(UserError, match="not a regular file"):
        rundir.atomic_write_bytes(fifo, b"x")
    (tmp_path / "meta.json").mkdir()
    with pytest.raises(UserError, match="not a regular file"):
        write_json(tmp_path / "meta.json", {})
    # no temp file left behind by any of the refusals
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "meta.json",
        "summary.json",
        "trials.csv",
        "victim.txt",
    ]


def test_output_subdirectories_are_real_directories(tmp_path):
    root = tmp_path / "r"
    root.mkdir()
    assert rundir.output_dir(root, "figures") == root / "figures"
    assert (root / "figures").is_dir()
    assert rundir.output_dir(root, "figures", "random_run", create=False) == (
        root / "figures" / "random_run"
    )
    assert not (root / "figures" / "random_run").exists()
    (root / "videos").symlink_to(tmp_path, target_is_directory=True)
    with pytest.raises(UserError, match="symbolic link"):
        rundir.output_dir(root, "videos")
    (root / "plain").write_text("a file")
    with pytest.raises(UserError, match="not a directory"):
        rundir.output_dir(root, "plain", "x")


def test_a_sweep_never_runs_through_a_symlink(tmp_path, capsys):
    from mjgoals.sweep import plan_sweep, run_sweep

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    sweep_dir = tmp_path / "sweep"
    sweep = plan_sweep(sweep_dir, _cfg("run.timesteps=200"), seeds=1)
    (sweep_dir).mkdir()
    write_marker(sweep_dir, "sweep")
    (sweep_dir / "runs").symlink_to(elsewhere, target_is_directory=True)
    with pytest.raises(UserError, match="symbolic link"):
        run_sweep(sweep, workers=1, progress=False, echo=False)
    (sweep_dir / "runs").unlink()
    (sweep_dir / "runs").mkdir()
    (sweep_dir / "runs" / sweep.runs[0].name).symlink_to(elsewhere, target_is_directory=True)
    with pytest.raises(UserError, match="symbolic link"):
        run_sweep(sweep, workers=1, progress=False, echo=False)
    assert list(elsewhere.iterdir()) == []


# ----------------------------------------------------------------------------- temp files
def test_files_named_like_temp_files_are_not_ours(tmp_path, capsys):
    d = tmp_path / "d"
    d.mkdir()
    (d / ".thesis.tmp.tex").write_text("important")
    assert not is_empty_dir(d) and run_status(d) == "foreign"
    e = _err(capsys, [*RUN, "--timesteps", "300", "--out", str(d)])
    assert "not empty" in e, e
    assert (d / ".thesis.tmp.tex").read_text() == "important"
    # with --force: a directory with a temp-like name is no temp file either
    (d / ".thesis.tmp.tex").unlink()
    (d / ".cache.tmp").mkdir()
    (d / ".cache.tmp" / "data").write_text("kept")
    write_marker(d, "run")
    e = _err(capsys, [*RUN, "--timesteps", "300", "--out", str(d), "--force"])
    assert ".cache.tmp" in e, e
    assert (d / ".cache.tmp" / "data").read_text() == "kept"


def test_only_our_own_temp_files_are_cleaned(tmp_path):
    d = tmp_path / "d"
    d.mkdir()
    write_marker(d, "run")
    names = []
    with rundir.atomic_output(d / "trials.csv") as tmp:  # a temp file as a kill leaves it
        names.append(tmp.name)
        shutil.copy(tmp, d / tmp.name.replace("trials", "summary"))
    ours = d / names[0].replace("trials", "summary")
    assert rundir.is_temp_name(ours.name) and ours.name.endswith("summary.csv")
    (d / ".thesis.tmp.tex").write_text("important")
    (d / ".notes.txt.abc123.tmp").write_text("important too")
    fake_dir = d / ours.name.replace("summary", "a_dir")
    fake_dir.mkdir()  # named like ours, but a directory: never ours
    link = d / ours.name.replace("summary", "a_link")
    link.symlink_to(tmp_path / "victim")
    assert clean_stale(d) == [ours.name]
    assert not ours.exists() and fake_dir.is_dir() and link.is_symlink()
    assert (d / ".thesis.tmp.tex").read_text() == "important"
    assert (d / ".notes.txt.abc123.tmp").read_text() == "important too"


# ----------------------------------------------------------------------------- --force
def test_a_copied_marker_does_not_make_a_directory_deletable(tmp_path, capsys):
    unrel = tmp_path / "unrel"
    (unrel / "docs").mkdir(parents=True)
    (unrel / "thesis.tex").write_text("precious")
    (unrel / "docs" / "notes.md").write_text("precious")
    write_marker(unrel, "run")
    e = _err(capsys, [*RUN, "--timesteps", "300", "--out", str(unrel), "--force"])
    assert "thesis.tex" in e and "docs/" in e and "--force refuses" in e, e
    assert (unrel / "thesis.tex").read_text() == "precious"
    assert (unrel / "docs" / "notes.md").read_text() == "precious"


def test_force_replaces_a_run_with_every_output_of_the_project(made, tmp_path):
    out = _copy(made, "run", tmp_path / "r")
    for d in ("figures", "videos", "figures/random_run"):
        (out / d).mkdir()
    shutil.copytree(made / "rnd", out / "figures" / "random_run", dirs_exist_ok=True)
    for name in ("figures/fig3a.png", "figures/index.html", "figures/plateau.json"):
        (out / name).write_text("x")
    (out / "videos" / "goal_00.mp4").write_bytes(b"x")
    (out / "videos" / "render.json").write_text("{}")
    for name in ("report.md", "report.json", "report.html", "evaluation.csv"):
        (out / name).write_text("x")
    (out / "evaluation-physics.json").write_text("{}")
    with rundir.atomic_output(out / "videos" / "all_goals.mp4") as tmp:
        shutil.copy(tmp, out / "videos" / tmp.name.replace("all", "x"))  # a kill's leftover
    check_replaceable(out)
    summary = run(_cfg("run.timesteps=300"), out, force=True, progress=False)
    assert summary["timesteps"] == 300
    assert not (out / "figures").exists() and not (out / "report.md").exists()
    # a stranger anywhere inside (even deep in figures/) makes it not ours
    out2 = _copy(made, "run", tmp_path / "r2")
    (out2 / "figures").mkdir()
    _copy(made, "rnd", out2 / "figures" / "random_run")
    check_replaceable(out2)
    (out2 / "figures" / "random_run" / "thesis.tex").write_text("precious")
    with pytest.raises(UserError, match="figures/random_run/thesis.tex"):
        check_replaceable(out2)
    (out2 / "figures" / "random_run" / "mjgoals.json").unlink()  # not a run of ours any more
    with pytest.raises(UserError, match=r"\(figures/random_run/\)"):
        check_replaceable(out2)
    shutil.rmtree(out2 / "figures" / "random_run")
    (out2 / "videos").mkdir()
    (out2 / "videos" / "holiday.mov").write_bytes(b"precious")
    with pytest.raises(UserError, match="videos/holiday.mov"):
        check_replaceable(out2)


def test_force_replaces_a_sweep_only_with_its_own_runs(tmp_path):
    from mjgoals.sweep import plan_sweep, run_sweep

    sweep_dir = tmp_path / "sweep"
    sweep = plan_sweep(sweep_dir, _cfg("run.timesteps=200"), seeds=1)
    run_sweep(sweep, workers=1, progress=False, echo=False)
    check_replaceable(sweep_dir)
    run_dir = sweep.run_dir(sweep.runs[0])
    (run_dir / "thesis.tex").write_text("precious")
    with pytest.raises(UserError) as exc:
        check_replaceable(sweep_dir)
    assert f"runs/{sweep.runs[0].name}/thesis.tex" in str(exc.value)
    (run_dir / "thesis.tex").unlink()
    (sweep_dir / "runs" / "stranger").mkdir()
    (sweep_dir / "runs" / "stranger" / "a.txt").write_text("precious")
    with pytest.raises(UserError, match="runs/stranger/"):
        check_replaceable(sweep_dir)


def test_the_known_names_agree_with_the_sweep_and_compare_layouts():
    from mjgoals.compare import aggregate as c
    from mjgoals.compare.factorial import FIG_FACTORIAL
    from mjgoals.compare.plan import FACTORIAL_JSON
    from mjgoals.compare.tune import TUNE_JSON, TUNE_MD
    from mjgoals.sweep.plan import RUNS, SPEC, SWEEP_JSON

    assert {SPEC, SWEEP_JSON} <= set(rundir.SWEEP_FILES) and RUNS == rundir.SWEEP_RUNS
    names = (
        c.COMPARE_JSON,
        c.COMPARE_CSV,
        c.COMPARE_MD,
        c.FIG_SUCCESS,
        c.FIG_COVERAGE,
        FACTORIAL_JSON,
        FIG_FACTORIAL,
        TUNE_JSON,
        TUNE_MD,
    )
    assert set(names) == set(rundir.COMPARE_FILES)


# ----------------------------------------------------------------------------- report while written
def _half_updated(made: Path, dest: Path) -> Path:
    """The 1000-timestep run with the 1500-timestep run's trials.csv: the state of a run
    directory whose writer has replaced its first derived file at a checkpoint."""
    out = _copy(made, "short", dest)
    shutil.copy(made / "run" / "trials.csv", out / "trials.csv")
    return out


def test_report_on_a_run_being_written_says_it_is_in_use(made, tmp_path, capsys):
    out = _half_updated(made, tmp_path / "r")
    with DirLock(out):  # the writer
        e = _err(capsys, ["report", str(out)])
    assert "in use" in e and f"PID {os.getpid()}" in e and "repair" not in e, e
    assert not (out / "report.md").exists()
    # without a writer the same files are damaged, and the message says how to repair them
    e = _err(capsys, ["report", str(out)])
    assert "repair" in e, e


def test_report_reads_the_set_the_writer_completes(made, tmp_path, capsys):
    out = _half_updated(made, tmp_path / "r")
    lock = DirLock(out).acquire()

    def writer():  # finish the checkpoint's derived files, summary last, then end
        time.sleep(0.5)
        for name in ("matches.npz", "snapshots.npz", "benchmark.csv", "coverage.npz"):
            shutil.copy(made / "run" / name, out / name)
        shutil.copy(made / "run" / "summary.json", out / "summary.json")
        time.sleep(0.3)
        lock.release()

    t = threading.Thread(target=writer)
    t.start()
    try:
        assert main(["report", str(out)]) == 0, capsys.readouterr().err
    finally:
        t.join()
        lock.release()
    assert (out / "report.json").is_file()
    ref = _copy(made, "run", tmp_path / "ref")
    assert main(["report", str(ref)]) == 0
    capsys.readouterr()
    assert (out / "report.md").read_text().replace(str(out), "X") == (
        (ref / "report.md").read_text().replace(str(ref), "X")
    )


@pytest.mark.parametrize("kind", ["fifo", "dev-zero"])
def test_a_repair_never_reads_a_fifo_or_follows_a_link(made, tmp_path, kind):
    """``run --resume`` of a finished run compares each derived file with what it should
    hold: a FIFO there is not opened (it would block for good), a link to /dev/zero not
    followed (an unbounded read); either is refused in one line."""
    import subprocess
    import sys

    out = _copy(made, "run", tmp_path / "r")
    (out / "summary.json").unlink()
    if kind == "fifo":
        os.mkfifo(out / "summary.json")
    else:
        (out / "summary.json").symlink_to("/dev/zero")
    r = subprocess.run(
        [sys.executable, "-m", "mjgoals", "run", "--resume", str(out), "--no-progress"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert str(out / "summary.json") in lines[0], lines
