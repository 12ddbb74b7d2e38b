"""One writer per run or sweep directory: an OS advisory lock held for the life of the process.

``fcntl.flock`` on ``DIR/.lock``: the kernel releases it when the process ends, however it ends
(kill -9 included), so a lock is never stale. A second writer gets a one-line UserError that
names the holder's PID (written into the lock file by the holder).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path

from mjgoals.errors import UserError
from mjgoals.run.rundir import LOCK, current_umask, os_error


class DirLock:
    """``with DirLock(path):`` holds the lock on ``path`` (created if needed) until exit."""

    def __init__(self, path: Path | str, *, what: str = "run directory") -> None:
        self.path = Path(path)
        self.what = what
        self._fd: int | None = None

    def acquire(self) -> DirLock:
        lock = self.path / LOCK
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666 & ~current_umask())
        except OSError as exc:
            raise os_error(lock, exc, "create") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_pid(fd)
            os.close(fd)
            who = f"PID {holder}" if holder else "another process"
            raise UserError(
                f"{self.path}: this {self.what} is in use by {who} (an mjgoals process is "
                "writing it); wait for it to end or stop it first"
            ) from None
        except OSError as exc:
            os.close(fd)
            raise os_error(lock, exc, "lock") from None
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            fd, self._fd = self._fd, None
            with contextlib.suppress(OSError):
                os.ftruncate(fd, 0)
            os.close(fd)  # closing the descriptor releases the flock

    @property
    def held(self) -> bool:
        return self._fd is not None

    def __enter__(self) -> DirLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _read_pid(fd: int) -> int | None:
    try:
        text = os.pread(fd, 32, 0).decode().strip()
        return int(text) if text else None
    except (OSError, ValueError):
        return None


def lock_holder(path: Path | str) -> int | None:
    """The PID holding ``path``'s lock, or None if nobody holds it."""
    lock = Path(path) / LOCK
    try:
        fd = os.open(lock, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        pid = _read_pid(fd)
        return pid if pid else -1
    finally:
        os.close(fd)
    return None
