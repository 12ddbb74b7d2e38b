#!/usr/bin/env python
"""The paper's battery: N seeds with the default config vs N seeds with predictor.tau_xi = 1.

Kinematic mode (unless ``--set body.mode=...``), local process pool, grid points paired by
seed; then the across-seed figures and a results table (``OUT/battery_results.md`` +
``.json``) for the README.

    python scripts/paper_battery.py                      # 20 + 20 runs, config run length
    python scripts/paper_battery.py --quick              # 2 + 2 short runs, a smoke test
    python scripts/paper_battery.py --seeds 4 --timesteps 100000 --out runs/battery_small

Re-running the same command resumes an interrupted battery (finished runs are kept); the
recorded battery wall time is not replaced by a re-run that had no run left to execute.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from mjgoals.analysis.sweep_figures import draw_sweep_figures
from mjgoals.config import ConfigError, load_config
from mjgoals.errors import UserError
from mjgoals.run.rundir import atomic_write, write_json
from mjgoals.sweep import format_table, paired_by_seed, plan_sweep, run_sweep

QUICK = {"seeds": 2, "timesteps": 20_000}
SEEDS = 20


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="runs/paper_battery", help="sweep directory")
    p.add_argument(
        "--seeds",
        type=int,
        default=None,
        help=f"seeds per condition (default {SEEDS}; {QUICK['seeds']} with --quick)",
    )
    p.add_argument("--timesteps", type=int, help="run length (default: the config's)")
    p.add_argument("--base-seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="K=V",
        help="extra config overrides for both conditions",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"smoke test: {QUICK['seeds']} seeds x {QUICK['timesteps']} timesteps "
        "(unless --seeds / --timesteps are given explicitly)",
    )
    p.add_argument("--no-progress", action="store_true")
    return p


def results_table(
    agg: dict, wall: float, run_wall: float, args: argparse.Namespace, n_runs: int, mode: str
) -> str:
    """The battery's Markdown summary: one header line, then ``sweep.format_table``."""
    head = (
        f"Battery: {n_runs} runs ({args.seeds} seeds x 2 conditions), {mode} mode, "
        f"{args.backend} backend, {args.workers} workers, {os.cpu_count()} cores; "
        f"wall time {wall / 60:.1f} min; summed run wall time {run_wall / 60:.1f} min."
    )
    return f"{head}\n\n```\n{format_table(agg)}\n```"


def paired(agg: dict) -> dict:
    """Seed by seed: how often tau_xi = 1 converges earlier / later than the default."""
    runs = [[r for r in agg["runs"] if r["point"] == p] for p in (0, 1)]
    faster = slower = only_default = only_tau1 = 0
    for _, _, ta, tb in paired_by_seed(*runs):
        if ta is not None and tb is not None:
            faster += tb < ta
            slower += tb > ta
        elif ta is not None:
            only_default += 1
        elif tb is not None:
            only_tau1 += 1
    return {
        "tau1_faster": faster,
        "tau1_slower": slower,
        "only_default_converged": only_default,
        "only_tau1_converged": only_tau1,
    }


def battery_wall(out: Path, wall: float, runs_executed: int) -> float:
    """The battery's wall time: this invocation's, unless it executed no run and an earlier
    invocation's is recorded in ``battery_results.json`` (a re-run of a finished battery)."""
    if runs_executed:
        return wall
    try:
        old = json.loads((out / "battery_results.json").read_text()).get("wall_seconds")
    except (OSError, ValueError, AttributeError):
        old = None
    return float(old) if isinstance(old, int | float) and old > 0 else wall


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.seeds is None:
        args.seeds = QUICK["seeds"] if args.quick else SEEDS
    if args.quick and args.timesteps is None:
        args.timesteps = QUICK["timesteps"]
    # the battery measures convergence; the self-touch benchmark along learning is the
    # compare's job (mjgoals compare), so only the final evaluation runs here
    sets = ["body.mode=kinematic", "benchmark.schedule=linear", "benchmark.evaluations=0"]
    sets += args.set
    if args.timesteps is not None:
        sets += [f"run.timesteps={args.timesteps}", "run.trials=0"]
    try:
        base = load_config(sets=sets)
        grid = [("predictor.tau_xi", [f"{base.predictor.tau_xi:g}", "1"])]
        if base.predictor.tau_xi == 1.0:
            raise UserError("the base config already has predictor.tau_xi = 1")
        sweep = plan_sweep(
            Path(args.out),
            base,
            seeds=args.seeds,
            base_seed=args.base_seed,
            grid=grid,
            run_options=[w for s in sets for w in ("--set", s)],
        )
        t0 = time.perf_counter()
        agg = run_sweep(
            sweep,
            backend=args.backend,
            workers=args.workers,
            progress=not args.no_progress,
            command=["scripts/paper_battery.py", *(argv or sys.argv[1:])],
        )
        wall = time.perf_counter() - t0
        figures = draw_sweep_figures(Path(args.out))
    except (UserError, ConfigError) as exc:
        print(f"paper_battery: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("paper_battery: interrupted (re-run the same command to resume)", file=sys.stderr)
        return 130
    out = Path(args.out)
    executed = int(agg.get("invocation", {}).get("runs_executed", 0))
    battery = battery_wall(out, wall, executed)
    run_wall = sum(float(p["wall_seconds"]["total"]) for p in agg["points"])
    table = results_table(agg, battery, run_wall, args, len(sweep.runs), base.body.mode)
    pairs = paired(agg)
    atomic_write(out / "battery_results.md", lambda fh: fh.write(table + "\n"))
    write_json(
        out / "battery_results.json",
        {
            "default_tau_xi": base.predictor.tau_xi,
            "seeds": args.seeds,
            "timesteps": base.run.timesteps,
            "mode": base.body.mode,
            "wall_seconds": battery,
            "run_wall_seconds_total": run_wall,
            "invocation_wall_seconds": wall,
            "invocation_runs_executed": executed,
            "points": agg["points"],
            "paired": pairs,
        },
    )
    print()
    print(table)
    print()
    print("paired by seed: " + json.dumps(pairs))
    print("figures: " + ", ".join(str(p) for p in figures if p.suffix == ".png"))
    return 0 if agg["complete"] else 1


if __name__ == "__main__":
    sys.exit(main())
