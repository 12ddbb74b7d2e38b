"""``mjgoals sweep``: the command line of :mod:`mjgoals.sweep`."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from mjgoals.errors import UserError
from mjgoals.run.cli import add_config_options, config_from_args
from mjgoals.sweep.execute import BACKENDS, run_sweep
from mjgoals.sweep.plan import parse_grid, plan_sweep

MAX_SEEDS = 10_000
"""``--seeds`` at most (per grid point, or per agent in ``mjgoals compare``)."""

MAX_RUNS = 10_000
"""Runs in one sweep at most (grid points x seeds): each is a run directory and a task, and
the plan of 10,000 (sweep_spec.json, ~3 MB) takes a few seconds to write."""

MAX_WORKERS = 1024
"""``--workers`` at most (local: one process each; ray: the local cluster's CPUs)."""

MAX_BASE_SEED = 2**32 - 1
"""``--base-seed`` at most (the range of ``run.seed``)."""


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
        help="run a battery of seeds x grid points (local processes or Ray)",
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
    add_backend_options(p)
    add_config_options(p.add_argument_group("run options (as for mjgoals run)"), per_run=False)
    p.set_defaults(func=_cmd_sweep)


def check_counts(args: argparse.Namespace, *, points: int = 1) -> None:
    """One-line UserErrors for --seeds, --base-seed, --workers and --address outside their
    bounds, before any work (``points``: grid points or agents, each run for every seed)."""
    if args.address and args.backend != "ray":
        raise UserError("--address needs --backend ray")
    _check_count("--seeds", args.seeds, 1, MAX_SEEDS)
    _check_count("--base-seed", args.base_seed, 0, MAX_BASE_SEED)
    if args.workers is not None:
        _check_count("--workers", args.workers, 1, MAX_WORKERS)
    if points * args.seeds > MAX_RUNS:
        raise UserError(
            f"{points} x {args.seeds} seeds = {points * args.seeds:_} runs; at most "
            f"{MAX_RUNS:_} in one sweep"
        )


def _check_count(option: str, value: int, lo: int, hi: int) -> None:
    if value < lo:
        raise UserError(f"{option} must be >= {lo}, got {value}")
    if value > hi:
        raise UserError(
            f"{option} must be <= {hi:_}, got {value}"
            if hi >= 10_000
            else f"{option} must be <= {hi}, got {value}"
        )


def _cmd_sweep(args: argparse.Namespace) -> int:
    grid = parse_grid(args.grid)
    points = math.prod(len(values) for _, values in grid)
    check_counts(args, points=points)
    base = config_from_args(args)
    sweep = plan_sweep(
        Path(args.out),
        base,
        seeds=args.seeds,
        base_seed=args.base_seed,
        grid=grid,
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


def add_backend_options(p: argparse.ArgumentParser) -> None:
    """--backend, --workers, --address and --no-progress: how a sweep's runs execute (also
    ``mjgoals compare``'s)."""
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="a pool of persistent local worker processes, one run at a time each "
        "(default), or Ray tasks",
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
