"""The local backend: each run in its own spawned process, at most ``workers`` at a time.

A worker runs exactly one run and exits, so nothing is ever queued inside a worker. Workers
sit in their own process group (a terminal's Ctrl-C reaches only the sweep, which then sends
each running worker one SIGTERM: the runner checkpoints and stops), and each watches its
parent: when the sweep process dies (even by kill -9) the worker checkpoints and exits.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import os
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

from mjgoals.config import Config

#: one run per core: keep BLAS / OpenMP / numba in each worker single-threaded
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
PARENT_POLL_SECONDS = 0.25
GRACE_SECONDS = 20.0  # after the parent died: time to checkpoint before a hard exit


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(PARENT_POLL_SECONDS)
        if os.getppid() != parent:
            break
    os.kill(os.getpid(), signal.SIGTERM)  # the runner checkpoints at its next trial end
    time.sleep(GRACE_SECONDS)
    os._exit(1)


def worker_main(cfg: Config, out: str, command: list[str] | None, conn, parent: int) -> None:
    """Entry point of a worker process: one run, its result sent through ``conn``."""
    try:
        os.setpgrp()
    except OSError:  # pragma: no cover
        pass
    if os.getppid() != parent:  # the sweep died while this worker started
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    from mjgoals.sweep.execute import execute_run

    try:
        result = execute_run(cfg, out, command)
    except KeyboardInterrupt:  # a signal outside the runner
        result = {"status": "interrupted"}
    try:
        conn.send(result)
        conn.close()
    except OSError:  # the sweep is gone: the run directory holds the result anyway
        pass


def run_local(jobs, workers: int, on_result: Callable[[Any, dict], None], progress) -> None:
    """Run ``jobs`` ((planned run, directory, command) each) on ``workers`` processes."""
    ctx = multiprocessing.get_context("spawn")
    saved = {k: os.environ.get(k) for k in THREAD_VARS}
    for k in THREAD_VARS:
        os.environ.setdefault(k, "1")  # inherited by the spawned workers
    queue = list(jobs)
    running: dict[Any, tuple[Any, Any]] = {}  # process -> (planned run, connection)
    try:
        while queue or running:
            while queue and len(running) < workers:
                run, path, command = queue.pop(0)
                recv, send = ctx.Pipe(duplex=False)
                proc = ctx.Process(
                    target=worker_main,
                    args=(run.cfg, str(path), command, send, os.getpid()),
                    name=f"mjgoals-sweep-{run.name}",
                )
                proc.start()
                send.close()
                running[proc] = (run, recv)
            progress.status(len(running))
            multiprocessing.connection.wait(
                [p.sentinel for p in running] + [c for _, c in running.values()], timeout=0.5
            )
            _collect(running, on_result, block=False)
    except KeyboardInterrupt:
        for proc in running:
            if proc.is_alive() and proc.pid:
                try:
                    os.kill(proc.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + 60
        while running and time.monotonic() < deadline:
            try:
                _collect(running, on_result, block=False)
                time.sleep(0.05)
            except KeyboardInterrupt:  # another Ctrl-C: stop waiting
                break
        for proc in running:
            proc.kill()
        raise
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _collect(running: dict, on_result, *, block: bool) -> None:
    for proc in list(running):
        run, conn = running[proc]
        result = None
        if conn.poll():
            try:
                result = conn.recv()
            except (EOFError, OSError):
                result = None
        if result is None and proc.is_alive():
            continue
        proc.join(timeout=None if result is None else 30)
        if result is None:
            code = proc.exitcode
            result = (
                {"status": "interrupted"}
                if code in (-signal.SIGTERM, -signal.SIGINT)
                else {"status": "failed", "error": f"worker process exited with code {code}"}
            )
        del running[proc]
        conn.close()
        on_result(run, result)
