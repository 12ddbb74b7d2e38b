"""Run directories over Ray without shared storage: each run in a node-local directory, its
files shipped to the driver as bytes and written there by one actor on the driver's node.

How one run executes on a cluster (:func:`run_on_node`, a Ray task):

1. The task asks the driver's :class:`RunSync` actor to ``begin`` the run. The actor takes the
   run directory's lock on the driver's disk (``mjgoals.run.lock``; it keeps it until the run
   ends), removes stale temp files, and sends back the files a resume needs (marker,
   ``config.toml``, ``meta.json``, the checkpoint, the derived files) as bytes, with an
   attempt token. A finished run is skipped without sending anything.
2. The task writes them into a fresh node-local temp directory and runs there exactly as the
   local backend does (:func:`mjgoals.sweep.execute.execute_run`: start, resume, repair).
3. A watcher thread sees every new checkpoint (``checkpoint.json`` replaced), waits until its
   derived files are written too (``summary.json`` matches the checkpoint), reads a consistent
   set and ships the files that changed; the actor writes them in the runner's own order
   (arrays file, ``checkpoint.json``, the previous generation removed, derived files, summary
   last), each atomically. So the driver's copy is, at every moment, a complete run
   directory: interrupted with the last shipped checkpoint, or finished.
4. At the end the whole directory is shipped, the actor releases the lock and the temp
   directory is removed.

If the node dies, Ray retries the task elsewhere (``max_retries``): the new attempt begins
again, gets the last shipped checkpoint and resumes from it, so its run directory is the one
an uninterrupted run writes (the runner's resume guarantee). A later attempt supersedes an
earlier one: the actor refuses files from an older token (a node that was only unreachable
stops its run when it hears so).

Nothing read from a run directory is ever unpickled: files travel as ``bytes`` and are
written and read back in the run-directory format (``docs/rundir.md``). Only regular files are
read or replaced (never a symlink's target), and only names of the format are deleted.
How to run a sweep on a cluster: ``docs/cluster.md``.
"""

from __future__ import annotations

import _thread
import contextlib
import errno
import hashlib
import json
import os
import re
import shutil
import stat
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mjgoals.config import Config
from mjgoals.errors import UserError
from mjgoals.run.lock import DirLock
from mjgoals.run.rundir import (
    CHECKPOINT,
    CONFIG,
    DERIVED,
    LOCK,
    MARKER,
    META,
    SUMMARY,
    atomic_write_bytes,
    checkpoint_arrays_name,
    clean_stale,
    os_error,
    read_summary,
    run_status,
)
from mjgoals.sweep.execute import execute_run, one_line

__all__ = [
    "POLL_SECONDS",
    "CheckpointShipper",
    "RunSync",
    "consistent_snapshot",
    "error_cause",
    "read_run_files",
    "run_on_node",
    "version_key",
    "write_run_files",
]

POLL_SECONDS = 0.25  # how often a task looks for a new checkpoint
MAX_FILE_BYTES = 8 << 30  # a file larger than this is refused (nothing the runner writes is)
#: the files a run needs to resume or be repaired, besides the checkpoint's arrays file
RESUME_FILES = (MARKER, CONFIG, META, CHECKPOINT, *DERIVED)
#: what a task may ship: plain names (no separators, not hidden); the lock and temp files never
SHIP_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,200}$")
ARRAYS_NAME = re.compile(r"^checkpoint-(\d+)\.npz$")
SCRATCH_PREFIX = "mjgoals-ray-"

Files = dict[str, bytes]


# ----------------------------------------------------------------------------- files
def _read_regular(path: Path) -> bytes | None:
    """The bytes of ``path`` if it is a regular file (a symlink is not followed, a FIFO or
    device never opened), else None; a file over :data:`MAX_FILE_BYTES` is a UserError."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except FileNotFoundError:
        return None
    except OSError as exc:
        if exc.errno == errno.ELOOP:  # a symlink
            return None
        raise os_error(path, exc, "read") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            return None
        if info.st_size > MAX_FILE_BYTES:
            raise UserError(f"{path} is too large to ship ({info.st_size} bytes)")
        with os.fdopen(fd, "rb", closefd=False) as fh:
            return fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise os_error(path, exc, "read") from None
    finally:
        os.close(fd)


def read_run_files(path: Path | str, *, everything: bool = False) -> Files:
    """The files of run directory ``path`` as ``{name: bytes}``: regular files only, never
    the lock or temp files, and of the checkpoint arrays only the one ``checkpoint.json``
    names. By default only what a resume or repair needs (:data:`RESUME_FILES`); with
    ``everything``, every plain name in the directory (what a finished task ships)."""
    path = Path(path)
    current = checkpoint_arrays_name(path)
    if everything:
        try:
            names = sorted(e.name for e in os.scandir(path))
        except OSError as exc:
            raise os_error(path, exc, "read") from None
        names = [n for n in names if SHIP_NAME.match(n) and not ARRAYS_NAME.match(n)]
    else:
        names = list(RESUME_FILES)
    if current is not None:
        names.append(current)
    files: Files = {}
    for name in names:
        data = _read_regular(path / name)
        if data is not None:
            files[name] = data
    return files


def _write_order(names) -> list[str]:
    """The runner's own order: marker, config, meta (and any other plain file), the arrays
    file, ``checkpoint.json``, then the derived files with the summary last."""
    head = [n for n in (MARKER, CONFIG, META) if n in names]
    derived = [n for n in DERIVED if n in names and n != SUMMARY]
    arrays = sorted(n for n in names if ARRAYS_NAME.match(n))
    known = {*head, *derived, *arrays, CHECKPOINT, SUMMARY}
    other = sorted(n for n in names if n not in known)
    ckpt = [CHECKPOINT] if CHECKPOINT in names else []
    tail = [SUMMARY] if SUMMARY in names else []
    return head + other + arrays + ckpt + derived + tail


def write_run_files(path: Path | str, files: Files, *, complete: bool = False) -> list[str]:
    """Write ``files`` ({name: bytes}) into run directory ``path`` (created if needed), each
    atomically, in the runner's order (:func:`_write_order`), so the directory is consistent
    after every single write; then checkpoint arrays that ``checkpoint.json`` no longer names
    are removed. With ``complete`` (``files`` is the whole directory) derived files it lacks
    are removed too. Call only while holding the directory's lock. Returns the names written.

    A name that is not a plain file name is a UserError; nothing outside ``path`` is touched.
    """
    path = Path(path)
    bad = [n for n in files if not SHIP_NAME.match(n) or n == LOCK]
    if bad:
        raise UserError(f"{path}: refusing to write file name {bad[0]!r} into a run directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise os_error(path, exc, "create") from None
    if path.is_symlink() or not path.is_dir():
        raise UserError(f"{path} is not a directory (a symlink?): refusing to write into it")
    order = _write_order(files)
    for name in order:
        atomic_write_bytes(path / name, files[name])
    if CHECKPOINT in files:
        clean_stale(path)  # the arrays of the previous generation (and any temp file)
    if complete:
        for name in DERIVED:
            if name not in files:
                target = path / name
                try:
                    if not stat.S_ISDIR(target.lstat().st_mode):
                        target.unlink()  # a symlink is removed, never followed
                except FileNotFoundError:
                    pass
                except OSError as exc:
                    raise os_error(target, exc, "remove") from None
    return order


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _json_dict(data: bytes | None) -> dict | None:
    if data is None:
        return None
    try:
        out = json.loads(data)
    except (ValueError, UnicodeDecodeError):
        return None
    return out if isinstance(out, dict) else None


def _summary_matches(summary: dict | None, ckpt: dict | None) -> bool:
    """Whether ``summary.json`` was written for this ``checkpoint.json`` (the runners write
    the derived files after the checkpoint, summary last): same timestep, finished flag and
    (rounded) wall time."""
    if summary is None or ckpt is None:
        return False
    if summary.get("timesteps") != ckpt.get("timestep"):
        return False
    if summary.get("finished") != ckpt.get("finished"):
        return False
    wall, ck_wall = summary.get("wall_seconds"), ckpt.get("wall_seconds")
    if isinstance(wall, int | float) and isinstance(ck_wall, int | float):
        return round(float(ck_wall), 3) == float(wall)
    return True


def consistent_snapshot(path: Path | str) -> Files | None:
    """Every file of a run directory that a runner is writing, all of one checkpoint, or None
    if a checkpoint is being written right now (try again a moment later).

    Reads ``checkpoint.json``, then ``summary.json`` (written last: if it matches, every
    derived file of that checkpoint is complete), then the rest, then ``checkpoint.json``
    again: unchanged means no later checkpoint started writing meanwhile (its derived files
    come only after its ``checkpoint.json``). The arrays file must match the checksum."""
    path = Path(path)
    try:
        return _consistent_files(path)
    except (OSError, UserError):  # a file replaced or half made between two reads: retry later
        return None


def _consistent_files(path: Path) -> Files | None:
    first = _read_regular(path / CHECKPOINT)
    ckpt = _json_dict(first)
    if ckpt is None:
        return None
    if not _summary_matches(_json_dict(_read_regular(path / SUMMARY)), ckpt):
        return None
    files = read_run_files(path, everything=True)
    arrays = ckpt.get("arrays")
    if (
        files.get(CHECKPOINT) != first
        or _read_regular(path / CHECKPOINT) != first
        or not isinstance(arrays, str)
        or arrays not in files
        or _digest(files[arrays]) != ckpt.get("arrays_sha256")
        or not _summary_matches(_json_dict(files.get(SUMMARY)), ckpt)
    ):
        return None
    return files


def version_key(versions: dict[str, str]) -> dict[str, str]:
    """The package versions that must agree between the driver and every node for runs to be
    reproducible (:func:`mjgoals.run.session.package_versions` without the platform)."""
    return {k: v for k, v in versions.items() if k != "platform"}


# ----------------------------------------------------------------------------- the actor
class RunSync:
    """The driver-side end: one instance, as a Ray actor pinned to the driver's node, writes
    the run directories of one sweep invocation into the driver's filesystem.

    ``paths``: the run directories this sweep may write (anything else is refused);
    ``versions``: :func:`version_key` of the driver's packages (a node with others is refused).
    Holds each run directory's lock from :meth:`begin` until :meth:`push` with ``complete``,
    :meth:`release` or :meth:`close`.
    """

    def __init__(self, paths: list[str], versions: dict[str, str]) -> None:
        self._paths = {str(Path(p)) for p in paths}
        self._versions = dict(versions)
        self._locks: dict[str, DirLock] = {}
        self._tokens: dict[str, int] = {}
        self._counter = 0

    def _check(self, path: str) -> Path:
        if str(Path(path)) not in self._paths:
            raise UserError(f"{path} is not a run directory of this sweep")
        p = Path(path)
        if p.is_symlink():
            raise UserError(f"{p} is a symlink: refusing to write a run through it")
        return p

    def begin(self, path: str, versions: dict[str, str], node: str) -> dict[str, Any]:
        """Start an attempt at run directory ``path`` from a task on ``node`` whose packages
        are ``versions``. Returns ``{"token", "status", "files", "summary"}``: ``files`` the
        bytes a resume or repair needs (empty for a new run, None for a finished one, whose
        ``summary`` is given instead). A UserError for a foreign directory, a directory in use
        by another process, or a node with other package versions."""
        p = self._check(path)
        theirs = version_key(versions)
        mine = self._versions
        diff = sorted(k for k in set(theirs) | set(mine) if theirs.get(k) != mine.get(k))
        if diff:
            shown = ", ".join(
                f"{k} {theirs.get(k, 'missing')} (driver {self._versions.get(k, 'missing')})"
                for k in diff
            )
            raise UserError(
                f"node {node} runs other package versions than the driver: {shown}; install "
                "the same versions on every node (runs would not be reproducible)"
            )
        if path not in self._locks:
            lock = DirLock(p)
            lock.acquire()
            self._locks[path] = lock
        clean_stale(p)
        self._counter += 1
        self._tokens[path] = self._counter
        status = run_status(p)
        out: dict[str, Any] = {"token": self._counter, "status": status}
        if status == "foreign":
            self.release(path)
            raise UserError(f"{p} is not empty and not an mjgoals run directory")
        if status == "finished":
            out["files"], out["summary"] = None, read_summary(p)
            self.release(path)
        else:
            out["files"] = {} if status == "absent" else read_run_files(p)
        return out

    def push(self, path: str, token: int, files: Files, complete: bool = False) -> bool:
        """Write ``files`` of the attempt ``token`` into ``path`` (:func:`write_run_files`);
        False, and nothing written, if a later attempt has begun. With ``complete`` the run
        has ended: the lock is released."""
        p = self._check(path)
        if self._tokens.get(path) != token or path not in self._locks:
            return False
        write_run_files(p, files, complete=complete)
        if complete:
            self.release(path)
        return True

    def release(self, path: str) -> None:
        """Release the lock of ``path`` (its run has ended, or was lost)."""
        lock = self._locks.pop(path, None)
        self._tokens.pop(path, None)
        if lock is not None:
            lock.release()

    def close(self) -> None:
        """Release every lock still held."""
        for path in list(self._locks):
            self.release(path)

    def ping(self) -> bool:
        return True


# ----------------------------------------------------------------------------- the task side
def error_cause(exc: BaseException) -> BaseException:
    """The user-facing exception inside a Ray error (a RayTaskError's ``cause``, through
    nested task and actor calls)."""
    for _ in range(8):
        cause = getattr(exc, "cause", None)
        if not isinstance(cause, BaseException) or cause is exc:
            break
        exc = cause
    return exc


class CheckpointShipper(threading.Thread):
    """Ships each new consistent checkpoint of ``local`` through ``send(files) -> bool``
    (only the files that changed since the last shipment); a refusal (a later attempt began)
    interrupts the run, which then checkpoints and stops."""

    def __init__(
        self,
        local: Path,
        send: Callable[[Files], bool],
        sent: Files,
        *,
        poll_seconds: float = POLL_SECONDS,
    ) -> None:
        super().__init__(name="mjgoals-ray-shipper", daemon=True)
        self.poll_seconds = poll_seconds
        self.local = local
        self.send = send
        self.sent = {name: _digest(data) for name, data in sent.items()}
        self.stopping = threading.Event()
        self.superseded = False
        self.error: str | None = None
        self._seen: tuple | None = None

    def _stamp(self) -> tuple | None:
        try:
            st = os.stat(self.local / CHECKPOINT, follow_symlinks=False)
        except OSError:
            return None
        return (st.st_ino, st.st_mtime_ns, st.st_size)

    def poll(self) -> None:
        """Ship the current checkpoint if it is new and complete."""
        stamp = self._stamp()
        if stamp is None or stamp == self._seen:
            return
        files = consistent_snapshot(self.local)
        if files is None:
            return  # being written: the next poll
        changed = {n: d for n, d in files.items() if self.sent.get(n) != _digest(d)}
        if changed and not self.send(changed):
            self.superseded = True
            self.stopping.set()
            _thread.interrupt_main()  # the runner's SIGINT handler: checkpoint and stop
            return
        self.sent.update({n: _digest(d) for n, d in changed.items()})
        self._seen = stamp

    def run(self) -> None:
        while not self.stopping.wait(self.poll_seconds):
            try:
                self.poll()
            except Exception as exc:  # noqa: BLE001 - reported with the run's result
                # the driver cannot take the checkpoints: stop the run (it checkpoints here)
                self.error = one_line(error_cause(exc))
                self.stopping.set()
                _thread.interrupt_main()
                return


def run_on_node(sync: Any, path: str, cfg: Config, command: list[str] | None) -> dict[str, Any]:
    """The body of one Ray task: run ``cfg`` for driver-side run directory ``path`` in a
    node-local temp directory, shipping its checkpoints and finally the whole directory to
    ``sync`` (the :class:`RunSync` actor handle). Returns the result dict of
    :func:`mjgoals.sweep.execute.execute_run` (plus ``"node"``); never raises for a run that
    fails, only for one that cannot reach the driver (then Ray retries it)."""
    import ray

    from mjgoals.run.session import package_versions

    node = ray.util.get_node_ip_address()
    begun = ray.get(sync.begin.remote(path, package_versions(), node))
    token = begun["token"]
    if begun["files"] is None:  # finished meanwhile (an earlier attempt delivered it)
        return {"status": "ok", "action": "skipped", "summary": begun["summary"], "node": node}
    scratch = Path(tempfile.mkdtemp(prefix=SCRATCH_PREFIX))
    try:
        local = scratch / Path(path).name
        local.mkdir()
        write_run_files(local, begun["files"])

        def send(files: Files, complete: bool = False) -> bool:
            return ray.get(sync.push.remote(path, token, files, complete))

        shipper = CheckpointShipper(local, send, begun["files"])
        shipper.start()
        try:
            result = execute_run(cfg, str(local), command)
        finally:
            shipper.stopping.set()
            while shipper.is_alive():
                with contextlib.suppress(KeyboardInterrupt):  # its own late interrupt
                    shipper.join()
        result["node"] = node
        if isinstance(result.get("error"), str):  # name the driver's directory, not ours
            result["error"] = result["error"].replace(str(local), path)
        if shipper.superseded:
            return {"status": "failed", "error": f"{path}: superseded by a later attempt"}
        # the whole directory, as the run left it (finished, failed, or interrupted)
        if not send(read_run_files(local, everything=True), True):
            return {"status": "failed", "error": f"{path}: superseded by a later attempt"}
        if shipper.error is not None and result["status"] == "interrupted":
            result = {
                "status": "failed",
                "error": f"stopped: a checkpoint could not be shipped to the driver "
                f"({shipper.error}); re-run the sweep to resume it",
                "node": node,
            }
        return result
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def wait_ready(sync: Any, ray: Any, timeout: float = 60.0) -> None:
    """Wait until the actor runs (a one-line UserError if it cannot start on this node)."""
    t0 = time.monotonic()
    try:
        ray.get(sync.ping.remote(), timeout=timeout)
    except Exception as exc:  # noqa: BLE001 - GetTimeoutError, ActorDiedError, ...
        raise UserError(
            f"the Ray file-sync actor did not start on the driver's node within "
            f"{time.monotonic() - t0:.0f} s ({one_line(error_cause(exc))})"
        ) from None
