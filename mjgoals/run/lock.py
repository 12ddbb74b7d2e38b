"""One writer per run or sweep directory: an OS advisory lock held for the life of the process.

``fcntl.flock`` on ``DIR/.lock``: the kernel releases it when the process ends, however it ends
(kill -9 included), so a lock is never stale. A second writer gets a one-line UserError that
names the holder's PID (written into the lock file by the holder).

The lock file is the project's own regular file: it is opened without following a symbolic
link (``O_NOFOLLOW``) and without blocking (a FIFO), and a ``.lock`` that is a link, a FIFO, a
directory or a second hard link of another file is refused in one line before anything is
written to it (docs/rundir.md, "What is ours").
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import stat
from pathlib import Path

from mjgoals.errors import UserError
from mjgoals.run.rundir import LOCK, current_umask, os_error, symlink_refused

_OPEN_FLAGS = os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC


def _open_lock(lock: Path, flags: int, mode: int = 0o666) -> int:
    """A descriptor of the regular file ``lock`` (created if ``flags`` has O_CREAT); a
    one-line UserError for a link, anything not a regular file, or a file with other names."""
    try:
        fd = os.open(lock, flags | _OPEN_FLAGS, mode)
    except OSError as exc:
        if exc.errno == errno.ELOOP or os.path.islink(lock):
            raise symlink_refused(lock) from None
        if exc.errno == errno.EISDIR:
            raise UserError(f"{lock} is a directory, not the project's lock file") from None
        raise os_error(lock, exc, "create" if flags & os.O_CREAT else "open") from None
    try:
        st = os.fstat(fd)
    except OSError as exc:
        os.close(fd)
        raise os_error(lock, exc, "inspect") from None
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise UserError(f"{lock} is not a regular file: it is not the project's lock file")
    if st.st_nlink != 1:
        os.close(fd)
        raise UserError(
            f"{lock} has {st.st_nlink} names (hard links): it is another file too, so "
            "mjgoals will not write its lock into it; remove it"
        )
    return fd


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
        except OSError as exc:
            raise os_error(lock, exc, "create") from None
        fd = _open_lock(lock, os.O_RDWR | os.O_CREAT, 0o666 & ~current_umask())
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
        fd = _open_lock(lock, os.O_RDONLY)
    except UserError:  # absent, or not a lock of ours: nobody holds it
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        pid = _read_pid(fd)
        return pid if pid else -1
    finally:
        os.close(fd)
    return None
