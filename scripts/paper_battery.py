#!/usr/bin/env python
"""The paper's battery: N seeds with the default config vs N seeds with predictor.tau_xi = 1.

Kinematic mode, local process pool, grid points paired by seed; then the across-seed figures
and a results table (``OUT/battery_results.md`` + ``.json``) for the README.

    python scripts/paper_battery.py                      # 20 + 20 runs, config run length
    python scripts/paper_battery.py --quick              # 2 + 2 short runs, a smoke test
    python scripts/paper_battery.py --seeds 4 --timesteps 100000 --out runs/battery_small

Re-running the same command resumes an interrupted battery (finished runs are kept).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from mjgoals.analysis.sweep_figures import draw_sweep_figures
from mjgoals.config import ConfigError, PredictorConfig, load_config
from mjgoals.errors import UserError
from mjgoals.run.rundir import write_json
from mjgoals.sweep import plan_sweep, run_sweep

QUICK = {"seeds": 2, "timesteps": 20_000}


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="runs/paper_battery", help="sweep directory")
    p.add_argument("--seeds", type=int, default=20, help="seeds per condition (default 20)")
    p.add_argument("--timesteps", type=int, help="run length (default: the config's)")
    p.add_argument("--base-seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--set", action="append", default=[], metavar="K=V",
                   help="extra config overrides for both conditions")
    p.add_argument("--quick", action="store_true",
                   help=f"smoke test: {QUICK['seeds']} seeds x {QUICK['timesteps']} timesteps "
                        "(unless --seeds / --timesteps are given explicitly)")
    p.add_argument("--no-progress", action="store_true")
    return p


def _fmt(v: float | None) -> str:
    return "–" if v is None else f"{v:,.0f}"


def results_table(agg: dict, wall: float, args: argparse.Namespace, n_runs: int) -> str:
    lines = [
        f"Battery: {n_runs} runs ({args.seeds} seeds x 2 conditions), kinematic mode, "
        f"{args.backend} backend, {args.workers} workers, {os.cpu_count()} cores; "
        f"wall time {wall / 60:.1f} min.",
        "",
        "| condition | converged | time to convergence, median [q25, q75] (timesteps) "
        "| final mean ψ | run wall time (s, mean) |",
        "|---|---|---|---|---|",
    ]
    for p in agg["points"]:
        t = p["time_to_convergence"]
        tc = "–" if not t["n"] else f"{_fmt(t['median'])} [{_fmt(t['q25'])}, {_fmt(t['q75'])}]"
        frac = p["converged_fraction"]
        conv = "–" if frac is None else f"{p['converged']}/{p['finished']} ({frac:.0%})"
        psi = p["final_mean_competence"]["mean"]
        w = p["wall_seconds"]["mean"]
        lines.append(f"| {p['title']} | {conv} | {tc} | "
                     f"{'–' if psi is None else f'{psi:.3f}'} | "
                     f"{'–' if w is None else f'{w:.0f}'} |")
    return "\n".join(lines)


def paired(agg: dict) -> dict:
    """Seed by seed: how often tau_xi = 1 converges earlier / later than the default."""
    by = {}
    for r in agg["runs"]:
        by.setdefault(r["seed_index"], {})[r["point"]] = r
    faster = slower = only_default = only_tau1 = 0
    for pair in by.values():
        a, b = pair.get(0, {}), pair.get(1, {})
        ta, tb = a.get("converged_timestep"), b.get("converged_timestep")
        if ta is not None and tb is not None:
            faster += tb < ta
            slower += tb > ta
        elif ta is not None:
            only_default += 1
        elif tb is not None:
            only_tau1 += 1
    return {"tau1_faster": faster, "tau1_slower": slower,
            "only_default_converged": only_default, "only_tau1_converged": only_tau1}


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.quick:
        if "--seeds" not in (argv if argv is not None else sys.argv):
            args.seeds = QUICK["seeds"]
        if args.timesteps is None:
            args.timesteps = QUICK["timesteps"]
    sets = ["body.mode=kinematic", *args.set]
    if args.timesteps is not None:
        sets += [f"run.timesteps={args.timesteps}", "run.trials=0"]
    default_tau = PredictorConfig().tau_xi
    try:
        base = load_config(sets=sets)
        grid = [("predictor.tau_xi", [f"{base.predictor.tau_xi:g}", "1"])]
        if base.predictor.tau_xi == 1.0:
            raise UserError("the base config already has predictor.tau_xi = 1")
        sweep = plan_sweep(Path(args.out), base, seeds=args.seeds, base_seed=args.base_seed,
                           grid=grid, run_options=[w for s in sets for w in ("--set", s)])
        t0 = time.perf_counter()
        agg = run_sweep(sweep, backend=args.backend, workers=args.workers,
                        progress=not args.no_progress,
                        command=["scripts/paper_battery.py", *(argv or sys.argv[1:])])
        wall = time.perf_counter() - t0
        figures = draw_sweep_figures(Path(args.out))
    except (UserError, ConfigError) as exc:
        print(f"paper_battery: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("paper_battery: interrupted (re-run the same command to resume)", file=sys.stderr)
        return 130
    table = results_table(agg, wall, args, len(sweep.runs))
    pairs = paired(agg)
    out = Path(args.out)
    (out / "battery_results.md").write_text(table + "\n")
    write_json(out / "battery_results.json", {
        "default_tau_xi": default_tau, "seeds": args.seeds, "timesteps": base.run.timesteps,
        "wall_seconds": wall, "points": agg["points"], "paired": pairs,
    })
    print()
    print(table)
    print()
    print("paired by seed: " + json.dumps(pairs))
    print("figures: " + ", ".join(str(p) for p in figures if p.suffix == ".png"))
    return 0 if agg["complete"] else 1


if __name__ == "__main__":
    sys.exit(main())
