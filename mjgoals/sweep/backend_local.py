"""The local backend: a pool of persistent worker processes, each handed one run at a time.

Each of the ``workers`` processes is spawned once, imports mjgoals and warms the compiled
kernels with a tiny throw-away run of the sweep's own config (so numba's cache is loaded once
per worker, not once per run, and outside every run's wall time), then says it is ready. The
sweep process keeps the queue: it sends one job (config, run directory, command) over the
worker's pipe to an idle worker and waits for the result before that worker gets the next one,
so nothing is ever queued inside a worker and a run is only ever in one worker.

Guarantees (``tests/test_sweep.py``):

- Workers sit in their own process group: a terminal's Ctrl-C reaches only the sweep, which then
  sends each busy worker one SIGTERM (the runner checkpoints and stops) and closes the pipes of
  the idle ones.
- Workers die with the sweep, even after a kill -9 of it: each watches its parent (a thread
  polling ``getppid``: SIGTERM to itself, so a run checkpoints, then a hard exit after a grace
  period) and its pipe (end of file while idle: exit). A worker checks its parent again before
  it starts a job.
- A run that kills its worker (a segfault, ``os._exit``) is recorded as failed with a one-line
  reason naming the exit code or signal, and the worker is replaced; a worker whose run hit a
  ``MemoryError`` reports the failure and retires, and is replaced too.
- Runs are the same bytes as runs in fresh processes: a run's result depends only on its config
  (warm-up and earlier runs in the same worker leave no state behind).
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import multiprocessing.connection
import os
import signal
import tempfile
import threading
import time
from collections.abc import Callable, Iterable
from typing import Any

from mjgoals.config import Config, validate
from mjgoals.errors import UserError
from mjgoals.sweep.execute import execute_run, one_line

#: one run per core: keep BLAS / OpenMP / numba in each worker single-threaded
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
PARENT_POLL_SECONDS = 0.25
GRACE_SECONDS = 20.0  # after the parent died: time to checkpoint before a hard exit
STOP_SECONDS = 60.0  # after a SIGINT/SIGTERM of the sweep: time for busy runs to checkpoint
JOIN_SECONDS = 10.0  # at the end: time for an idle worker to exit before it is killed
WARM_TIMESTEPS = 400  # the warm-up run: a few trials, every compiled kernel of the loop
START_FAILURES = 3  # workers that die before they are ready, in a row, before giving up

#: what a worker does with one job: ``target(cfg, out, command) -> result dict``
Target = Callable[[Config, str, "list[str] | None"], dict]


# ----------------------------------------------------------------------------- the worker
def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(PARENT_POLL_SECONDS)
        if os.getppid() != parent:
            break
    os.kill(os.getpid(), signal.SIGTERM)  # the runner checkpoints at its next trial end
    time.sleep(GRACE_SECONDS)
    os._exit(1)


def _sigterm_to_interrupt(signum, frame):
    raise KeyboardInterrupt


def warm_config(cfg: Config) -> Config:
    """``cfg`` cut down to a tiny run (:data:`WARM_TIMESTEPS`, no checkpoint after the first):
    the same mode, touch model and agent, so it loads the same compiled kernels."""
    run = dataclasses.replace(
        cfg.run,
        timesteps=WARM_TIMESTEPS,
        trials=0,
        snapshot_every=1,
        checkpoint_seconds=math.inf,
    )
    bench = dataclasses.replace(cfg.benchmark, evaluations=0)
    return validate(dataclasses.replace(cfg, run=run, benchmark=bench))


def warm_up(cfg: Config) -> float:
    """Run :func:`warm_config` of ``cfg`` into a temporary directory (removed); return seconds.

    Loads numba's cached kernels (or compiles them) and MuJoCo's model once in this process;
    nothing it does is seen by later runs (a run's numbers depend only on its config).
    """
    from mjgoals.run.runner import run

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="mjgoals-warm-") as tmp:
        run(warm_config(cfg), os.path.join(tmp, "run"), progress=False)
    return time.perf_counter() - t0


def worker_main(conn, parent: int, warm: Config | None, target: Target | None = None) -> None:
    """Entry point of a worker process: warm up, then serve jobs from ``conn`` until it closes.

    Messages from the sweep: ``("run", cfg, out, command)`` or ``("stop",)``. To the sweep:
    ``("ready", pid, warm_seconds, warm_error)`` once, then ``("result", result)`` per job
    (``result`` as :func:`mjgoals.sweep.execute.execute_run` returns it, plus ``"worker_pid"``).
    """
    try:
        os.setpgrp()
    except OSError:  # pragma: no cover
        pass
    if os.getppid() != parent:  # the sweep died while this worker started
        os._exit(1)
    signal.signal(signal.SIGTERM, _sigterm_to_interrupt)  # idle or between runs: just stop
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    try:
        _serve(conn, parent, warm, target)
    except (KeyboardInterrupt, EOFError, OSError):  # stopped, or the sweep is gone
        pass
    finally:
        conn.close()


def _serve(conn, parent: int, warm: Config | None, target: Target | None) -> None:
    target = target or execute_run
    seconds, error = 0.0, None
    if warm is not None:
        try:
            seconds = warm_up(warm)
        except KeyboardInterrupt:
            raise
        except Exception as exc:  # noqa: BLE001 - only a warm-up: the real run reports its own
            error = one_line(exc)
    conn.send(("ready", os.getpid(), seconds, error))
    while True:
        message = conn.recv()
        if message[0] != "run" or os.getppid() != parent:
            return
        _, cfg, out, command = message
        try:
            result = target(cfg, out, command)
        except KeyboardInterrupt:  # a signal outside the runner
            result = {"status": "interrupted"}
        except Exception as exc:  # noqa: BLE001 - a failed run is reported, the sweep goes on
            result = {"status": "failed", "error": one_line(exc), "exception": type(exc).__name__}
        result["worker_pid"] = os.getpid()
        retire = result.get("exception") == "MemoryError"
        conn.send(("result", result))
        if retire:  # this process may be in a bad state: the sweep starts a fresh one
            return


# ----------------------------------------------------------------------------- the sweep side
@dataclasses.dataclass
class _Worker:
    proc: Any  # multiprocessing.Process
    conn: Any  # the sweep's end of the pipe
    ready: bool = False
    job: Any = None  # the planned run it is executing
    retired: bool = False


def _exit_reason(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"worker process killed by {name}"
    return f"worker process exited with code {code}"


class LocalPool:
    """``workers`` persistent worker processes (spawned), scheduled from the sweep process.

    ``warm`` is the config a worker warms up with before its first job (None: no warm-up);
    ``target`` replaces :func:`~mjgoals.sweep.execute.execute_run` in the workers (a
    module-level function, for tests that inject faults).
    """

    def __init__(
        self, workers: int, *, warm: Config | None = None, target: Target | None = None
    ) -> None:
        if workers < 1:
            raise UserError(f"--workers must be >= 1, got {workers}")
        self.size = workers
        self.warm = warm
        self.target = target
        self._ctx = multiprocessing.get_context("spawn")
        self._workers: list[_Worker] = []
        self._start_failures = 0
        #: per worker PID: (warm-up seconds, one-line warm-up error or None)
        self.warmed: dict[int, tuple[float, str | None]] = {}
        self._saved_env: dict[str, str | None] = {}

    # -- life cycle
    def __enter__(self) -> LocalPool:
        self._saved_env = {k: os.environ.get(k) for k in THREAD_VARS}
        for k in THREAD_VARS:
            os.environ.setdefault(k, "1")  # inherited by the spawned workers
        try:
            for _ in range(self.size):
                self._spawn()
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc) -> None:
        try:
            self._shutdown()
        finally:
            for k, v in self._saved_env.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v

    def _spawn(self) -> None:
        mine, theirs = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(
            target=worker_main,
            args=(theirs, os.getpid(), self.warm, self.target),
            name="mjgoals-sweep-worker",
        )
        proc.start()
        theirs.close()
        self._workers.append(_Worker(proc, mine))

    def _shutdown(self) -> None:
        for w in self._workers:  # idle workers: stop; busy ones were stopped by the caller
            if w.job is None:
                try:
                    w.conn.send(("stop",))
                except (OSError, ValueError):
                    pass
            # cut a warm-up short; a run still busy here (the caller failed) checkpoints
            if (w.job is not None or not w.ready) and w.proc.is_alive() and w.proc.pid:
                try:
                    os.kill(w.proc.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
            w.conn.close()
        deadline = time.monotonic() + JOIN_SECONDS
        for w in self._workers:
            w.proc.join(timeout=max(0.0, deadline - time.monotonic()))
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join(timeout=5)
        self._workers.clear()

    @property
    def pids(self) -> list[int]:
        """PIDs of the live worker processes."""
        return [w.proc.pid for w in self._workers if w.proc.pid and w.proc.is_alive()]

    # -- scheduling
    def run(
        self,
        jobs: Iterable[tuple[Any, Any, list[str] | None]],
        on_result: Callable[[Any, dict], None],
        progress,
    ) -> None:
        """Execute ``jobs`` ((planned run, directory, command) each), each in one worker;
        ``on_result(run, result)`` as each ends. On KeyboardInterrupt: every busy worker gets
        one SIGTERM and up to :data:`STOP_SECONDS` to checkpoint (their results are still
        reported), then the interrupt is raised again."""
        queue = list(jobs)
        try:
            while queue or any(w.job is not None for w in self._workers):
                for w in self._workers:
                    if queue and w.ready and w.job is None and not w.retired:
                        run, path, command = queue[0]
                        try:
                            w.conn.send(("run", run.cfg, str(path), command))
                        except OSError:  # died since its last message: noticed below
                            w.retired = True
                            continue
                        w.job = queue.pop(0)[0]
                progress.status(sum(w.job is not None for w in self._workers))
                self._wait(0.5)
                self._collect(on_result, stopping=False)
                self._replace(bool(queue))
        except KeyboardInterrupt:
            self._stop(on_result)
            raise

    def _wait(self, timeout: float) -> None:
        handles = [w.conn for w in self._workers] + [w.proc.sentinel for w in self._workers]
        if handles:
            multiprocessing.connection.wait(handles, timeout=timeout)

    def _collect(self, on_result, *, stopping: bool) -> None:
        for w in list(self._workers):
            while True:
                try:
                    if not w.conn.poll():
                        break
                    message = w.conn.recv()
                except (EOFError, OSError):
                    w.retired = True
                    break
                if message[0] == "ready":
                    w.ready = True
                    self.warmed[message[1]] = (message[2], message[3])
                    self._start_failures = 0
                elif message[0] == "result" and w.job is not None:
                    run, w.job = w.job, None
                    if message[1].get("exception") == "MemoryError":
                        w.retired = True
                    on_result(run, message[1])
            if w.proc.is_alive() and not w.retired:
                continue
            w.proc.join(timeout=JOIN_SECONDS)
            if w.proc.is_alive():  # retired after a MemoryError but slow to exit
                w.proc.kill()
                w.proc.join(timeout=5)
            code = w.proc.exitcode
            self._workers.remove(w)
            w.conn.close()
            if w.job is not None:  # it died with a run: that run failed (or was stopped)
                run, w.job = w.job, None
                if stopping and code in (0, -signal.SIGTERM, -signal.SIGINT):
                    on_result(run, {"status": "interrupted"})
                else:
                    on_result(run, {"status": "failed", "error": _exit_reason(code)})
            elif not w.ready:
                self._start_failures += 1
                if self._start_failures >= START_FAILURES and not stopping:
                    raise UserError(
                        f"sweep workers die while starting ({_exit_reason(code)}, "
                        f"{self._start_failures} in a row)"
                    )

    def _replace(self, needed: bool) -> None:
        while needed and len(self._workers) < self.size:
            self._spawn()

    def _stop(self, on_result) -> None:
        for w in self._workers:
            if w.job is not None and w.proc.is_alive() and w.proc.pid:
                try:
                    os.kill(w.proc.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + STOP_SECONDS
        while any(w.job is not None for w in self._workers) and time.monotonic() < deadline:
            try:
                self._wait(0.1)
                self._collect(on_result, stopping=True)
            except KeyboardInterrupt:  # another Ctrl-C: stop waiting
                break
        for w in self._workers:
            if w.job is not None:
                w.proc.kill()


def run_local(
    jobs,
    workers: int,
    on_result: Callable[[Any, dict], None],
    progress,
    *,
    warm: Config | None = None,
    target: Target | None = None,
) -> None:
    """Run ``jobs`` ((planned run, directory, command) each) on a pool of ``workers``
    persistent processes (:class:`LocalPool`), warmed up with ``warm``."""
    with LocalPool(workers, warm=warm, target=target) as pool:
        pool.run(jobs, on_result, progress)
