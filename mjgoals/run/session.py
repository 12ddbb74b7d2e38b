"""What the runner (mjgoals.run.runner) does around its loop, for every agent: signals, a new
run directory, a resume's record, and the repair of derived files. The file names and statuses
are mjgoals.run.rundir's (docs/rundir.md)."""

from __future__ import annotations

import contextlib
import platform
import signal
import sys
from collections.abc import Callable
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

from mjgoals.body import body_from_config, body_record
from mjgoals.config import Config, to_toml
from mjgoals.errors import RunInterrupted, UserError
from mjgoals.run.lock import DirLock
from mjgoals.run.rundir import (
    CONFIG,
    FORMAT_VERSION,
    META,
    RunDir,
    atomic_write,
    atomic_write_bytes,
    check_replaceable,
    checkpoint_info,
    clean_stale,
    clear_dir,
    is_empty_dir,
    run_status,
    same_content,
    write_json,
    write_marker,
)

__all__ = [
    "ADVICE",
    "StopSignals",
    "open_for_resume",
    "package_versions",
    "prepare_new_run",
    "record_resume",
    "repair_finished",
    "rewrite_changed",
    "run_interrupted",
]


def package_versions() -> dict[str, str]:
    """Python, platform and the versions of the packages a run depends on."""
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for name in ("mjgoals", "numpy", "mujoco", "dm-control", "numba", "dm-env"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


class StopSignals:
    """SIGINT/SIGTERM set ``requested``; the loop checkpoints at its next stopping point and
    stops. A second signal stops at once (KeyboardInterrupt), except while a checkpoint is
    being written (inside :meth:`writing`): then right after the write, so that a checkpoint
    is never half done."""

    def __init__(self) -> None:
        self.requested = False
        self._writing = False
        self._deferred = False
        self._immediate = False
        self._old: dict = {}

    def __enter__(self) -> StopSignals:
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[sig] = signal.signal(sig, self._handle)
            except ValueError:  # not the main thread: leave signals alone
                pass
        return self

    def _handle(self, signum, frame) -> None:
        if self._immediate:  # inside immediate(): nothing to save, stop now
            self.requested = True
            raise KeyboardInterrupt
        if self.requested:  # second signal: stop now (after a write in progress)
            if self._writing:
                self._deferred = True
                return
            raise KeyboardInterrupt
        self.requested = True

    @contextlib.contextmanager
    def writing(self):
        self._writing = True
        try:
            yield
        finally:
            self._writing = False
        if self._deferred:
            raise KeyboardInterrupt

    @contextlib.contextmanager
    def immediate(self):
        """A block that changes no run state (a benchmark evaluation, which may take minutes
        at the largest settings): a signal, or one already requested, stops it at once with
        KeyboardInterrupt; the run then stops at its last checkpoint, and a resume redoes the
        block identically."""
        if self.requested:
            raise KeyboardInterrupt
        self._immediate = True
        try:
            yield
        finally:
            self._immediate = False

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


ADVICE = {
    "interrupted": "holds an interrupted run: continue it with --resume {out} "
    "(or add --force to replace it)",
    "finished": "holds a finished run: choose another --out (or add --force to replace it)",
    "damaged": "holds a finished run: choose another --out (or add --force to replace it)",
    "new": "holds a run stopped before its first checkpoint: add --force to start it again",
    "foreign": "exists and is not empty: choose another directory",
}
"""What a new run tells the user about an ``--out`` that is already in use, by run_status."""


def prepare_new_run(
    out: Path, cfg: Config, *, force: bool, lock: DirLock, command: list[str] | None
) -> None:
    """Check ``out`` (refused if in use unless ``force``, and ``force`` replaces only what is
    provably ours), take its lock, and write the marker, config.toml and meta.json."""
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} exists and is not a directory")
    status = run_status(out)
    if force:
        check_replaceable(out)
    elif status != "absent":
        raise UserError(f"--out {out} " + ADVICE[status].format(out=out))
    lock.acquire()
    if force:
        clear_dir(out)
    elif not is_empty_dir(out):  # filled since the check above
        raise UserError(f"--out {out} exists and is not empty")
    clean_stale(out)
    write_marker(out, "run")
    atomic_write(out / CONFIG, lambda fh: fh.write(to_toml(cfg)))
    write_json(
        out / META,
        {
            "format_version": FORMAT_VERSION,
            "seed": cfg.run.seed,
            "mode": cfg.body.mode,
            "agent": cfg.agent.name,
            "random": cfg.run.random,
            "body": body_record(body_from_config(cfg)),
            "versions": package_versions(),
            "command": command or sys.argv,
            "created": datetime.now(UTC).isoformat(timespec="seconds"),
        },
    )


def record_resume(out: Path, *, timestep: int, agent: str) -> None:
    """Append this resume (timestep, versions, time) to meta.json; a damaged meta.json does
    not stop a resume (the rest is in the checkpoint) and is rewritten."""
    try:
        meta = RunDir(out).meta()
    except UserError:
        meta = {"format_version": FORMAT_VERSION, "agent": agent}
    meta.setdefault("resumed", []).append(
        {
            "at_timestep": int(timestep),
            "versions": package_versions(),
            "when": datetime.now(UTC).isoformat(timespec="seconds"),
        }
    )
    write_json(out / META, meta)


def rewrite_changed(out: Path, files: dict[str, bytes]) -> list[str]:
    """Write each of ``files`` ({name: bytes}) whose copy in ``out`` is missing or differs;
    returns the names written."""
    fixed = []
    for name, data in files.items():
        if not same_content(out / name, data):
            atomic_write_bytes(out / name, data)
            fixed.append(name)
    return fixed


def open_for_resume(out: Path, lock: DirLock, load: Callable):
    """The start of a resume: one-line errors for a missing or non-run ``out``, its lock, stale
    temp files removed, then ``load(out)`` -> (state, cfg)."""
    RunDir(out)
    lock.acquire()
    clean_stale(out)
    return load(out)


def repair_finished(out: Path, load: Callable, derived: Callable) -> list[str]:
    """Regenerate a finished run's missing or damaged derived files: lock ``out``, remove stale
    temp files, ``load(out)`` -> (state, cfg), refuse an unfinished run in one line, then write
    what ``derived(cfg, state)`` ({name: bytes}) says differs. Returns the names written."""
    with DirLock(out):
        clean_stale(out)
        state, cfg = load(out)
        if not state.finished:
            raise UserError(f"{out}: the run has not finished; continue it with --resume")
        return rewrite_changed(out, derived(cfg, state))


def run_interrupted(out: Path, lock: DirLock) -> RunInterrupted:
    """The :class:`RunInterrupted` of a run stopped by a signal: with the timestep of its last
    checkpoint if this process held the lock (else unknown)."""
    info = checkpoint_info(out) if lock.held else None
    saved = info.get("timestep") if info else None
    return RunInterrupted(out, saved if isinstance(saved, int) else None)
