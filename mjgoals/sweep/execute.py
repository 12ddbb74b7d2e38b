"""Executing a sweep: one run (run, resume, repair or skip), and the whole sweep on a backend.

Re-running the same sweep skips finished runs, resumes interrupted ones from their checkpoint,
repairs finished ones whose derived files are damaged, and restarts (with ``force``) a run
directory stopped before its first checkpoint. The sweep directory is locked for the sweep's
life and each run directory by its run (:mod:`mjgoals.run.lock`).

A run directory is used (skipped, resumed or repaired) only if it holds the run the sweep
planned: its recorded config (``config.toml``, and ``meta.json``'s seed, mode and agent) must
equal the planned config setting by setting. Otherwise the sweep refuses, before anything
runs, in one line naming the run and the differing settings; the run directory is left as it
is (never deleted or replaced: move it away to have the sweep run it again).
"""

from __future__ import annotations

import os
import shlex
import signal
import sys
import time
from pathlib import Path
from typing import Any

from mjgoals.config import Config
from mjgoals.errors import UserError
from mjgoals.run.lock import DirLock
from mjgoals.run.rundir import clean_stale, recorded_differences, run_status, write_json
from mjgoals.sweep.aggregate import aggregate, format_table
from mjgoals.sweep.plan import SWEEP_JSON, PlannedRun, Sweep, check_spec, write_spec

BACKENDS = ("local", "ray")


def one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


def execute_run(cfg: Config, out: str, command: list[str] | None = None) -> dict[str, Any]:
    """Run, resume, repair or skip one run into ``out``; never raises for a failed run.

    Returns {"status": "ok" | "failed" | "interrupted", "action", "summary", "seconds",
    "error", "exception"} ("error": one line; "exception": the exception's class name).
    """
    from mjgoals.run.runner import run

    out_p = Path(out)
    t0 = time.perf_counter()
    try:
        status = run_status(out_p)
        if status in ("finished", "interrupted", "damaged"):
            check_planned(out_p, cfg)
        if status == "finished":
            from mjgoals.run.rundir import read_summary

            return {"status": "ok", "action": "skipped", "summary": read_summary(out_p)}
        if status == "foreign":
            raise UserError(f"{out_p} is not empty and not an mjgoals run directory")
        if status in ("interrupted", "damaged"):
            action = "resumed" if status == "interrupted" else "repaired"
            summary = run(None, out_p, resume=True, progress=False, command=command)
        else:
            action = "started"
            summary = run(cfg, out_p, force=status == "new", progress=False, command=command)
    except KeyboardInterrupt:  # RunInterrupted included
        return {"status": "interrupted", "seconds": time.perf_counter() - t0}
    except Exception as exc:  # noqa: BLE001 - a failed run is reported, the sweep goes on
        return {
            "status": "failed",
            "error": one_line(exc),
            "exception": type(exc).__name__,
            "seconds": time.perf_counter() - t0,
        }
    return {
        "status": "ok",
        "action": action,
        "summary": dict(summary),
        "seconds": time.perf_counter() - t0,
    }


def not_planned(run_dir: Path, differences: list[str]) -> str:
    """The one line that refuses a run directory holding another run than the planned one."""
    shown = "; ".join(differences[:4]) + (
        f"; and {len(differences) - 4} more" if len(differences) > 4 else ""
    )
    return (
        f"{run_dir} holds another run than this sweep planned ({shown}): refused, nothing "
        "was run or deleted; move that directory away to have the sweep run it again"
    )


def check_planned(run_dir: Path, cfg: Config) -> None:
    """A one-line UserError if the run directory ``run_dir`` (started: it has a config)
    records another run than ``cfg`` (:func:`mjgoals.run.rundir.recorded_differences`)."""
    differences = recorded_differences(run_dir, cfg)
    if differences:
        raise UserError(not_planned(run_dir, differences))


def check_sweep_runs(sweep: Sweep, states: dict[str, str]) -> None:
    """Refuse (one line, the first run named) a sweep any of whose started run directories
    holds another run than planned; a run stopped before its first checkpoint (``new``) is
    restarted with the planned config, as it has no results."""
    for r in sweep.runs:
        if states[r.name] in ("finished", "interrupted", "damaged"):
            check_planned(sweep.run_dir(r), r.cfg)


class SweepProgress:
    """One tqdm bar for the sweep: done (incl. previously finished) / running / failed, ETA."""

    def __init__(self, total: int, done: int, enabled: bool):
        from tqdm import tqdm

        self.failed = 0
        self._shown: tuple[int, int] | None = None
        self.bar = tqdm(
            total=total,
            initial=done,
            unit="run",
            desc="sweep",
            disable=not enabled,
            dynamic_ncols=True,
            smoothing=0.1,
        )
        self.status(0)

    def status(self, running: int) -> None:
        if self._shown == (running, self.failed):
            return
        self._shown = (running, self.failed)
        self.bar.set_postfix_str(f"running={running} failed={self.failed}", refresh=True)

    def finished(self, ok: bool) -> None:
        if not ok:
            self.failed += 1
        self.bar.update(1)

    def write(self, text: str) -> None:
        self.bar.write(text, file=sys.stderr)

    def close(self) -> None:
        self.bar.close()


def _sigterm_to_interrupt(signum, frame):  # pragma: no cover - exercised via subprocess
    raise KeyboardInterrupt


def run_sweep(
    sweep: Sweep,
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    command: list[str] | None = None,
    echo: bool = True,
) -> dict[str, Any]:
    """Run every planned run not yet finished; write and return ``sweep.json``.

    A second sweep of the same directory while this one runs is refused (one line naming
    this process's PID). SIGINT/SIGTERM checkpoint every running run and raise
    KeyboardInterrupt; a kill -9 leaves no worker behind (they watch their parent).
    """
    if backend not in BACKENDS:
        raise UserError(f"unknown backend {backend!r} (known: {', '.join(BACKENDS)})")
    if backend == "ray":
        from mjgoals.sweep.backend_ray import check_address, check_reachable, import_ray

        ray = import_ray()  # fail before touching the directory
        check_address(address)
        if address and not ray.is_initialized():
            check_reachable(address)
    if workers is not None and workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    workers = workers or os.cpu_count() or 1
    exists = check_spec(sweep)
    with DirLock(sweep.out, what="sweep directory"):
        clean_stale(sweep.out)  # temp files of a killed sweep
        if not exists:
            write_spec(sweep, command)
        return _run_locked(sweep, backend, workers, address, progress, echo)


def _run_locked(sweep, backend, workers, address, progress, echo) -> dict[str, Any]:
    t0 = time.perf_counter()
    states = {r.name: run_status(sweep.run_dir(r)) for r in sweep.runs}
    check_sweep_runs(sweep, states)  # before anything runs: every started run is the planned one
    todo = [
        (r, sweep.run_dir(r), shlex.split(sweep.command(r)))
        for r in sweep.runs
        if states[r.name] != "finished"
    ]
    n_done = len(sweep.runs) - len(todo)
    results: dict[str, dict] = {}
    bar = SweepProgress(len(sweep.runs), n_done, progress)
    if echo and n_done:
        n_resume = sum(states[r.name] in ("interrupted", "damaged") for r, _, _ in todo)
        bar.write(
            f"sweep: {n_done} of {len(sweep.runs)} runs already finished, "
            f"{n_resume} to resume, {len(todo) - n_resume} to start"
        )

    def on_result(run: PlannedRun, result: dict) -> None:
        results[run.name] = result
        ok = result["status"] == "ok"
        if result["status"] == "failed":
            bar.write(f"sweep: run {run.name} failed: {result.get('error', '?')}")
        if result["status"] in ("ok", "failed"):
            bar.finished(ok)

    old_term = None
    interrupted = False
    try:
        old_term = signal.signal(signal.SIGTERM, _sigterm_to_interrupt)
    except ValueError:  # not the main thread
        pass
    try:
        if todo:
            if backend == "local":
                from mjgoals.sweep.backend_local import run_local

                # the workers warm up with the first run's config: the same compiled kernels
                run_local(todo, min(workers, len(todo)), on_result, bar, warm=todo[0][0].cfg)
            else:
                from mjgoals.sweep.backend_ray import run_ray

                run_ray(todo, workers, address, on_result, bar)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        bar.close()
    elapsed = time.perf_counter() - t0
    agg = aggregate(sweep, results)
    agg["invocation"] = {
        "backend": backend,
        "workers": workers,
        "address": address,
        "wall_seconds": elapsed,
        "runs_executed": sum(1 for r in results.values() if r["status"] in ("ok", "failed")),
        "run_seconds": sum(r.get("seconds", 0.0) for r in results.values()),
        "interrupted": interrupted,
    }
    write_json(sweep.out / SWEEP_JSON, agg)
    if interrupted:
        raise KeyboardInterrupt
    if echo:
        print(format_table(agg))
        print(f"sweep: {sweep.out / SWEEP_JSON} ({elapsed:.1f} s)")
    return agg
