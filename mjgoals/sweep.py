"""Seeded sweeps: every (grid point x seed) as an ordinary run, on a process pool or on Ray.

Layout of a sweep directory::

    DIR/sweep_spec.json   what the sweep is: grid, seeds, base config, the planned runs
    DIR/runs/<name>/      one ordinary run directory per (grid point, seed index)
    DIR/sweep.json        the aggregate per grid point (rewritten at the end of each invocation)
    DIR/figures/          across-seed figures (mjgoals.analysis.sweep_figures)

Per-run seeds come from ``numpy.random.SeedSequence(base_seed).spawn(n_seeds)``; seed index ``i``
gets the same seed at every grid point, so grid points are paired by seed. Each run's directory
holds its resolved ``config.toml``, so ``mjgoals run --config DIR/runs/<name>/config.toml``
(or the ``command`` recorded in the spec) reproduces it alone.

Re-running the same sweep skips finished runs, resumes interrupted ones from their checkpoint and
restarts (with ``force``) a run directory that has neither a finished summary nor a checkpoint.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import dataclasses
import hashlib
import itertools
import json
import multiprocessing
import os
import re
import shlex
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mjgoals.config import Config, ConfigError, load_config, to_dict
from mjgoals.errors import UserError
from mjgoals.run.cli import add_config_options, config_from_args
from mjgoals.run.rundir import write_json

SPEC_FORMAT = "mjgoals-sweep/1"
#: spec entries that identify a sweep; a re-run whose entries differ is refused
SPEC_IDENTITY = ("format", "grid", "base_seed", "n_seeds", "seeds", "base_config")
BACKENDS = ("local", "ray")
RAY_HINT = "pip install 'mjgoals[ray]'"


# ----------------------------------------------------------------------------- planning
def derive_seeds(base_seed: int, n: int) -> list[int]:
    """``n`` run seeds in [0, 2**32) from ``SeedSequence(base_seed).spawn(n)``.

    32-bit so that every consumer accepts them (the body task's ``RandomState`` refuses seeds
    >= 2**32); children of one SeedSequence are independent streams, and a (vanishingly
    unlikely, ~n**2 / 2**33) repeat is refused rather than silently run twice.
    """
    if n < 1:
        raise UserError(f"--seeds must be >= 1, got {n}")
    if base_seed < 0:
        raise UserError(f"--base-seed must be >= 0, got {base_seed}")
    children = np.random.SeedSequence(base_seed).spawn(n)
    seeds = [int(c.generate_state(1, np.uint32)[0]) for c in children]
    if len(set(seeds)) != n:
        raise UserError(f"--base-seed {base_seed}: two derived seeds coincide; pick another")
    return seeds


def parse_grid(items: list[str] | None) -> list[tuple[str, list[str]]]:
    """``["section.key=v1,v2", ...]`` -> ``[("section.key", ["v1", "v2"]), ...]`` (order kept)."""
    grid: list[tuple[str, list[str]]] = []
    for item in items or []:
        if "=" not in item:
            raise UserError(f"--grid {item!r}: expected section.key=v1,v2,...")
        key, values_s = (s.strip() for s in item.split("=", 1))
        if key.count(".") != 1 or not all(key.split(".")):
            raise UserError(f"--grid {item!r}: expected section.key=v1,v2,...")
        if key == "run.seed":
            raise UserError("--grid run.seed: seeds come from --seeds / --base-seed")
        if any(key == k for k, _ in grid):
            raise UserError(f"--grid {key} given twice")
        values = [v.strip() for v in values_s.split(",")]
        if not values or any(not v for v in values):
            raise UserError(f"--grid {item!r}: empty value")
        grid.append((key, values))
    return grid


_UNSAFE = re.compile(r"[^A-Za-z0-9.+-]+")


def _safe(text: str) -> str:
    return _UNSAFE.sub("_", text).strip("_") or "_"


def _short_hash(text: str) -> str:
    return hashlib.sha1(text.encode()).hexdigest()[:6]


@dataclass(frozen=True)
class Point:
    """One grid point: its assignments, a filesystem-safe label and a short title."""

    index: int
    values: dict[str, str]  # section.key -> the value as given on the command line
    label: str
    title: str


@dataclass(frozen=True)
class PlannedRun:
    name: str
    point: int
    seed_index: int
    seed: int
    cfg: Config


@dataclass
class Sweep:
    out: Path
    base: Config
    grid: list[tuple[str, list[str]]]
    base_seed: int
    seeds: list[int]
    points: list[Point]
    runs: list[PlannedRun]
    run_options: list[str]  # the options that built ``base`` (for the per-run command)

    def run_dir(self, run: PlannedRun) -> Path:
        return self.out / "runs" / run.name

    def spec(self) -> dict[str, Any]:
        return {
            "format": SPEC_FORMAT,
            "grid": [{"key": k, "values": list(v)} for k, v in self.grid],
            "base_seed": self.base_seed,
            "n_seeds": len(self.seeds),
            "seeds": list(self.seeds),
            "base_config": to_dict(self.base),
            "points": [
                {"index": p.index, "label": p.label, "title": p.title, "values": p.values}
                for p in self.points
            ],
            "runs": [
                {
                    "name": r.name,
                    "point": r.point,
                    "seed_index": r.seed_index,
                    "seed": r.seed,
                    "command": self.command(r),
                }
                for r in self.runs
            ],
        }

    def command(self, run: PlannedRun) -> str:
        """The ``mjgoals run`` command that reproduces ``run`` on its own."""
        words = ["mjgoals", "run", *self.run_options]
        for key, value in self.points[run.point].values.items():
            words += ["--set", f"{key}={value}"]
        words += ["--seed", str(run.seed), "--out", str(self.run_dir(run))]
        return shlex.join(words)


def plan_sweep(
    out: Path,
    base: Config,
    *,
    seeds: int,
    base_seed: int = 0,
    grid: list[tuple[str, list[str]]] | None = None,
    run_options: list[str] | None = None,
) -> Sweep:
    """Resolve every (grid point x seed) into a validated config and a stable run name."""
    grid = list(grid or [])
    base = dataclasses.replace(base, run=dataclasses.replace(base.run, seed=0))
    seed_list = derive_seeds(base_seed, seeds)
    points: list[Point] = []
    point_cfgs: list[Config] = []
    seen: dict[str, int] = {}
    for index, combo in enumerate(itertools.product(*(values for _, values in grid))):
        values = {key: value for (key, _), value in zip(grid, combo, strict=True)}
        sets = [f"{k}={v}" for k, v in values.items()]
        try:
            cfg = load_config(sets=sets, base=base)
        except ConfigError as exc:
            raise ConfigError(f"--grid {', '.join(sets)}: {exc}") from None
        canon = json.dumps(to_dict(cfg), sort_keys=True)
        if canon in seen:
            raise UserError(
                f"--grid: points {points[seen[canon]].title!r} and {', '.join(sets)!r} are "
                "the same config"
            )
        seen[canon] = index
        if values:
            label = "__".join(f"{_safe(k)}-{_safe(v)}" for k, v in values.items())
            title = ", ".join(f"{k.split('.', 1)[1]}={v}" for k, v in values.items())
        else:
            label, title = "base", "base config"
        if len(label) > 80:
            label = label[:73] + "-" + _short_hash(label)
        points.append(Point(index, values, label, title))
        point_cfgs.append(cfg)
    # sanitising may merge distinct values (a/b and a_b): disambiguate by a hash of the values
    labels = [p.label for p in points]
    for i, p in enumerate(points):
        if labels.count(p.label) > 1:
            tag = _short_hash(json.dumps(p.values, sort_keys=True))
            points[i] = dataclasses.replace(p, label=f"{p.label}-{tag}")
    width = max(2, len(str(seeds - 1)))
    runs = []
    for p, cfg in zip(points, point_cfgs, strict=True):
        for i, seed in enumerate(seed_list):
            run_cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, seed=seed))
            runs.append(PlannedRun(f"{p.label}__seed{i:0{width}d}", p.index, i, seed, run_cfg))
    return Sweep(Path(out), base, grid, base_seed, seed_list, points, runs, run_options or [])


def _normalised(data: Any) -> Any:
    return json.loads(json.dumps(data))


def write_or_check_spec(sweep: Sweep, command: list[str] | None = None) -> None:
    """Write ``sweep_spec.json``; if one exists it must describe the same sweep."""
    path = sweep.out / "sweep_spec.json"
    spec = _normalised(sweep.spec())
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise UserError(f"{path} is corrupt ({exc})") from None
        differ = [k for k in SPEC_IDENTITY if old.get(k) != spec.get(k)]
        if differ:
            raise UserError(
                f"{sweep.out} holds a different sweep ({', '.join(differ)} differ); "
                "re-run with the same options or use another --out"
            )
        return
    if sweep.out.exists() and any(sweep.out.iterdir()):
        raise UserError(f"{sweep.out} is not empty and is not a sweep directory")
    sweep.out.mkdir(parents=True, exist_ok=True)
    (sweep.out / "runs").mkdir(exist_ok=True)
    spec["created"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    spec["command"] = command
    write_json(path, spec)


def read_spec(sweep_dir: Path) -> dict[str, Any]:
    path = Path(sweep_dir) / "sweep_spec.json"
    if not path.is_file():
        raise UserError(f"{sweep_dir} is not a sweep directory (no sweep_spec.json)")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"{path} is corrupt ({exc})") from None


# ----------------------------------------------------------------------------- one run
def read_summary(run_dir: Path) -> dict | None:
    try:
        return json.loads((Path(run_dir) / "summary.json").read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return None


def run_state(run_dir: Path) -> str:
    """``finished`` | ``interrupted`` (a checkpoint to resume) | ``new`` (start, with force)."""
    summary = read_summary(run_dir)
    if summary is not None and summary.get("finished") is True:
        return "finished"
    if (Path(run_dir) / "checkpoint.pkl").is_file():
        return "interrupted"
    return "new"


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


_IN_POOL = False  # set in local pool workers
_STOPPING = False  # a pool worker was interrupted: do not start queued runs
_BUSY = False  # a pool worker is inside execute_run


def _pool_worker_init() -> None:
    global _IN_POOL
    _IN_POOL = True
    # Own process group: a terminal's Ctrl-C reaches only the sweep process, which then sends
    # each worker exactly one SIGTERM (the runner checkpoints on it).
    try:
        os.setpgrp()
    except OSError:  # pragma: no cover
        pass
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _worker_sigterm)


def _worker_sigterm(signum, frame):  # pragma: no cover - runs in pool workers
    # Inside run() the runner's own handler checkpoints; this one covers the moments around it.
    if _BUSY:
        raise KeyboardInterrupt
    os._exit(0)  # idle worker: nothing to save


def execute_run(cfg: Config, out: str, command: list[str] | None = None) -> dict[str, Any]:
    """Run (or resume, or skip) one run into ``out``; never raises for a failed run."""
    global _STOPPING, _BUSY
    if _STOPPING:
        return {"status": "cancelled"}
    _BUSY = True
    try:
        return _execute_run(cfg, out, command)
    except KeyboardInterrupt:
        if _IN_POOL:
            _STOPPING = True
        return {"status": "interrupted"}
    finally:
        _BUSY = False


def _execute_run(cfg: Config, out: str, command: list[str] | None) -> dict[str, Any]:
    global _STOPPING
    out_p = Path(out)
    state = run_state(out_p)
    if state == "finished":
        return {"status": "ok", "action": "skipped", "summary": read_summary(out_p)}
    t0 = time.perf_counter()
    try:
        from mjgoals.run.runner import run

        if state == "interrupted":
            action = "resumed"
            summary = run(cfg, out_p, resume=True, progress=False, command=command)
        else:
            action = "started"
            summary = run(cfg, out_p, force=True, progress=False, command=command)
    except KeyboardInterrupt:
        if _IN_POOL:
            _STOPPING = True
        return {"status": "interrupted", "seconds": time.perf_counter() - t0}
    except Exception as exc:  # noqa: BLE001 - a failed run is reported, the sweep goes on
        return {"status": "failed", "error": _one_line(exc), "seconds": time.perf_counter() - t0}
    return {
        "status": "ok",
        "action": action,
        "summary": dict(summary),
        "seconds": time.perf_counter() - t0,
    }


# ----------------------------------------------------------------------------- backends
class _Progress:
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


#: one run per core: keep BLAS / OpenMP / numba in each worker single-threaded
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


def _run_local(jobs, workers: int, on_result, progress: _Progress) -> None:
    ctx = multiprocessing.get_context("spawn")
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    for k in _THREAD_VARS:
        os.environ.setdefault(k, "1")  # inherited by the spawned workers
    try:
        pool = cf.ProcessPoolExecutor(
            max_workers=workers, mp_context=ctx, initializer=_pool_worker_init
        )
        _drive_pool(pool, jobs, workers, on_result, progress)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _drive_pool(pool, jobs, workers: int, on_result, progress: _Progress) -> None:
    pending: dict[cf.Future, PlannedRun] = {}
    try:
        for run, path, command in jobs:
            pending[pool.submit(execute_run, run.cfg, str(path), command)] = run
        while pending:
            done, _ = cf.wait(pending, timeout=0.5, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                run = pending.pop(fut)
                try:
                    result = fut.result()
                except Exception as exc:  # noqa: BLE001 - e.g. a worker process crashed
                    result = {"status": "failed", "error": _one_line(exc)}
                on_result(run, result)
            progress.status(min(workers, sum(f.running() for f in pending)))
    except KeyboardInterrupt:
        for fut in pending:
            fut.cancel()
        for proc in list(getattr(pool, "_processes", {}).values()):
            if proc.is_alive() and proc.pid:
                try:
                    os.kill(proc.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _import_ray():
    try:
        import ray
    except ImportError:
        raise UserError(f"--backend ray needs Ray, which is not installed: {RAY_HINT}") from None
    return ray


def _run_ray(jobs, workers: int, address: str | None, on_result, progress: _Progress) -> None:
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"log_to_driver": False}
        if address:
            ray.init(address=address, **kwargs)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, **kwargs)
        started = True
    remote = ray.remote(num_cpus=1, max_retries=0)(execute_run)
    pending: dict[Any, PlannedRun] = {}
    try:
        for run, path, command in jobs:
            pending[remote.remote(run.cfg, str(path), command)] = run
        slots = int(ray.cluster_resources().get("CPU", workers)) or workers
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
            for ref in ready:
                run = pending.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as exc:  # noqa: BLE001 - task or worker failure
                    result = {"status": "failed", "error": _one_line(exc)}
                on_result(run, result)
            progress.status(min(slots, len(pending)))
    except KeyboardInterrupt:
        for ref in pending:
            try:
                ray.cancel(ref)
            except Exception:  # noqa: BLE001,S110 - best effort on the way out
                pass
        raise
    finally:
        if started:
            ray.shutdown()


# ----------------------------------------------------------------------------- the sweep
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
    """Run every planned run not yet finished; write and return ``sweep.json``."""
    if backend not in BACKENDS:
        raise UserError(f"unknown backend {backend!r} (known: {', '.join(BACKENDS)})")
    if backend == "ray":
        _import_ray()  # fail before touching the directory
    if workers is not None and workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    workers = workers or os.cpu_count() or 1
    write_or_check_spec(sweep, command)

    t0 = time.perf_counter()
    states = {r.name: run_state(sweep.run_dir(r)) for r in sweep.runs}
    todo = [
        (r, sweep.run_dir(r), shlex.split(sweep.command(r)))
        for r in sweep.runs
        if states[r.name] != "finished"
    ]
    n_done = len(sweep.runs) - len(todo)
    results: dict[str, dict] = {}
    bar = _Progress(len(sweep.runs), n_done, progress)
    if echo and n_done:
        n_resume = sum(states[r.name] == "interrupted" for r, _, _ in todo)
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
                _run_local(todo, min(workers, len(todo)), on_result, bar)
            else:
                _run_ray(todo, workers, address, on_result, bar)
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
    write_json(sweep.out / "sweep.json", agg)
    if interrupted:
        raise KeyboardInterrupt
    if echo:
        print(format_table(agg))
        print(f"sweep: {sweep.out / 'sweep.json'} ({elapsed:.1f} s)")
    return agg


def _quantiles(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"n": 0, "median": None, "q25": None, "q75": None}
    q25, med, q75 = np.percentile(np.asarray(values, float), [25, 50, 75])
    return {"n": len(values), "median": float(med), "q25": float(q25), "q75": float(q75)}


def paired_by_seed(runs_a: list[dict], runs_b: list[dict]) -> list[tuple]:
    """Runs of two grid points paired by seed index (grid points share seeds):
    ``(seed_index, seed, converged_timestep at a, at b)`` (None: did not converge / not done)
    for every seed index in both, in order."""
    a = {r["seed_index"]: r for r in runs_a}
    b = {r["seed_index"]: r for r in runs_b}
    return [
        (i, a[i].get("seed"), a[i].get("converged_timestep"), b[i].get("converged_timestep"))
        for i in sorted(set(a) & set(b))
    ]


def _run_record(sweep: Sweep, run: PlannedRun, result: dict | None) -> dict[str, Any]:
    rec: dict[str, Any] = {
        "name": run.name,
        "point": run.point,
        "seed_index": run.seed_index,
        "seed": run.seed,
    }
    summary = read_summary(sweep.run_dir(run))
    if summary is not None and summary.get("finished") is True:
        comp = summary.get("competence") or []
        rec.update(
            status="finished",
            converged=bool(summary.get("converged")),
            converged_timestep=summary.get("converged_timestep"),
            converged_trial=summary.get("converged_trial"),
            final_mean_competence=float(np.mean(comp)) if len(comp) else None,
            timesteps=summary.get("timesteps"),
            trials=summary.get("trials"),
            wall_seconds=summary.get("wall_seconds"),
        )
    elif result is not None and result["status"] == "failed":
        rec.update(status="failed", error=result.get("error"))
    elif (sweep.run_dir(run) / "checkpoint.pkl").is_file():
        rec["status"] = "interrupted"
    else:
        rec["status"] = "pending"
    return rec


def aggregate(sweep: Sweep, results: dict[str, dict] | None = None) -> dict[str, Any]:
    """Per grid point: runs, converged fraction, time to convergence, final psi, wall time."""
    results = results or {}
    records = [_run_record(sweep, r, results.get(r.name)) for r in sweep.runs]
    points = []
    for p in sweep.points:
        recs = [r for r in records if r["point"] == p.index]
        fin = [r for r in recs if r["status"] == "finished"]
        conv = [r for r in fin if r["converged"] and r["converged_timestep"] is not None]
        comps = [r["final_mean_competence"] for r in fin if r["final_mean_competence"] is not None]
        walls = [float(r["wall_seconds"]) for r in fin if r.get("wall_seconds") is not None]
        points.append(
            {
                "index": p.index,
                "label": p.label,
                "title": p.title,
                "values": p.values,
                "runs": len(recs),
                "finished": len(fin),
                "failed": sum(r["status"] == "failed" for r in recs),
                "converged": len(conv),
                "converged_fraction": len(conv) / len(fin) if fin else None,
                "time_to_convergence": _quantiles([float(r["converged_timestep"]) for r in conv]),
                "final_mean_competence": {
                    "mean": float(np.mean(comps)) if comps else None,
                    "std": float(np.std(comps)) if comps else None,
                },
                "wall_seconds": {
                    "total": float(np.sum(walls)) if walls else 0.0,
                    "mean": float(np.mean(walls)) if walls else None,
                },
            }
        )
    return {
        "format": SPEC_FORMAT,
        "complete": all(r["status"] == "finished" for r in records),
        "points": points,
        "runs": records,
    }


def _fmt_steps(v: float | None) -> str:
    return "-" if v is None else f"{v:,.0f}"


def format_table(agg: dict[str, Any]) -> str:
    header = (
        "grid point",
        "runs",
        "done",
        "failed",
        "conv",
        "t_conv median [q25, q75]",
        "final psi",
        "wall s",
    )
    rows = []
    for p in agg["points"]:
        t = p["time_to_convergence"]
        tc = (
            "-"
            if not t["n"]
            else (f"{_fmt_steps(t['median'])} [{_fmt_steps(t['q25'])}, {_fmt_steps(t['q75'])}]")
        )
        frac = p["converged_fraction"]
        psi = p["final_mean_competence"]["mean"]
        rows.append(
            (
                p["title"],
                str(p["runs"]),
                str(p["finished"]),
                str(p["failed"]),
                "-" if frac is None else f"{p['converged']}/{p['finished']} ({frac:.0%})",
                tc,
                "-" if psi is None else f"{psi:.3f}",
                f"{p['wall_seconds']['total']:.0f}",
            )
        )
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    lines = [
        "  ".join(
            c.ljust(w) if i == 0 else c.rjust(w)
            for i, (c, w) in enumerate(zip(r, widths, strict=True))
        )
        for r in [header, *rows]
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


# ----------------------------------------------------------------------------- command line
def run_option_words(args: argparse.Namespace) -> list[str]:
    """The run options of ``args`` as command-line words (for the per-run command)."""
    words: list[str] = []
    if args.config:
        words += ["--config", str(args.config)]
    if args.preset:
        words += ["--preset", args.preset]
    for item in args.sets:
        words += ["--set", item]
    if args.mode:
        words += ["--mode", args.mode]
    if args.timesteps is not None:
        words += ["--timesteps", str(args.timesteps)]
    if args.trials is not None:
        words += ["--trials", str(args.trials)]
    return words


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sweep",
        help="run a battery of seeds x grid points (process pool or Ray)",
        description=(
            "Run every (grid point x seed) as an ordinary run into DIR/runs/<name>/. "
            "Re-running the same command skips finished runs and resumes interrupted ones."
        ),
    )
    p.add_argument("--out", required=True, metavar="DIR", help="sweep directory")
    p.add_argument("--seeds", required=True, type=int, metavar="N", help="seeds per grid point")
    p.add_argument(
        "--base-seed",
        type=int,
        default=0,
        metavar="S",
        help="root of numpy SeedSequence(S).spawn(N) (default 0)",
    )
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        help="a config key and its values, e.g. predictor.tau_xi=5,1 (repeatable; "
        "the grid is the product)",
    )
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="local process pool (default) or Ray tasks",
    )
    p.add_argument(
        "--workers",
        type=int,
        metavar="K",
        help="parallel runs (default: CPU count); for ray, num_cpus of a local cluster",
    )
    p.add_argument(
        "--address",
        metavar="ADDR",
        help="ray: address of a running cluster (DIR must be on a shared filesystem)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_config_options(p.add_argument_group("run options (as for mjgoals run)"), per_run=False)
    p.set_defaults(func=_cmd_sweep)


def _cmd_sweep(args: argparse.Namespace) -> int:
    if args.address and args.backend != "ray":
        raise UserError("--address needs --backend ray")
    base = config_from_args(args)
    sweep = plan_sweep(
        Path(args.out),
        base,
        seeds=args.seeds,
        base_seed=args.base_seed,
        grid=parse_grid(args.grid),
        run_options=run_option_words(args),
    )
    agg = run_sweep(
        sweep,
        backend=args.backend,
        workers=args.workers,
        address=args.address,
        progress=not args.no_progress,
        command=["mjgoals", *sys.argv[1:]],
    )
    return 0 if agg["complete"] else 1
