"""``mjgoals compare``: the command line of :mod:`mjgoals.compare`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mjgoals.compare.plan import (
    DEFAULT_EVALUATIONS,
    FACTOR_KEYS,
    CompareOptions,
    parse_agents,
    parse_factors,
    run_compare,
)
from mjgoals.compare.stats import MIN_SEEDS
from mjgoals.errors import UserError
from mjgoals.sweep.cli import add_backend_options, check_counts


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "compare",
        help="run several agents x seeds on the self-touch benchmark and compare them",
        description=(
            "Run every agent x seed as an ordinary run (a sweep over agent.name, seeds paired "
            "across agents) into DIR/runs/<name>/, then write DIR/compare.json, compare.csv, "
            "compare.md and the figures. Re-running the same command skips finished runs and "
            "resumes interrupted ones (docs/compare.md)."
        ),
    )
    p.add_argument(
        "--agents",
        metavar="A,B,...",
        help="comma-separated agent names (docs/agents.md); with --tuned, default: its agents",
    )
    p.add_argument(
        "--tuned",
        metavar="TUNE_JSON",
        help=(
            "a tune.json of mjgoals tune: each agent runs with its chosen settings on the test "
            "set (benchmark.set = test) and test seeds (docs/compare.md, Tuning)"
        ),
    )
    p.add_argument(
        "--seeds",
        type=int,
        default=MIN_SEEDS,
        metavar="N",
        help=f"paired seeds per agent (default {MIN_SEEDS}; fewer are too few for the tests)",
    )
    p.add_argument(
        "--base-seed",
        type=int,
        default=0,
        metavar="S",
        help="root of numpy SeedSequence(S).spawn(N) (default 0)",
    )
    p.add_argument("--mode", required=True, choices=["physics", "kinematic"], help="body mode")
    p.add_argument("--timesteps", required=True, type=int, metavar="T", help="timesteps per run")
    p.add_argument(
        "--evaluations",
        type=int,
        default=DEFAULT_EVALUATIONS,
        metavar="E",
        help=(
            "benchmark evaluations along learning with --set benchmark.schedule=linear, at "
            f"k*T/E (default {DEFAULT_EVALUATIONS}; the default log schedule evaluates at "
            "1k, 2k, 5k, 10k, ... and T)"
        ),
    )
    p.add_argument("--out", required=True, metavar="DIR", help="comparison directory")
    p.add_argument(
        "--set",
        metavar="SECTION.KEY=VALUE",
        action="append",
        default=[],
        dest="sets",
        help="override one config value of every run (repeatable)",
    )
    p.add_argument(
        "--factor",
        metavar="KEY=V1,V2,...",
        action="append",
        default=[],
        dest="factors",
        help=(
            f"cross the agents with a recall setting ({', '.join(FACTOR_KEYS)}; repeatable): "
            "each applicable combination is an arm, evaluated on every run's final agent "
            "(docs/compare.md, Factorial)"
        ),
    )
    add_backend_options(p)
    p.set_defaults(func=_cmd_compare)


def _cmd_compare(args: argparse.Namespace) -> int:
    if args.agents is None and args.tuned is None:
        raise UserError("--agents is required (or --tuned TUNE_JSON: its agents)")
    if args.agents is None:
        from mjgoals.compare.tune import read_tuned

        agents = tuple(read_tuned(args.tuned).chosen)
    else:
        agents = parse_agents(args.agents)
    factors = parse_factors(args.factors)
    check_counts(args, points=len(agents))
    opts = CompareOptions(
        agents=agents,
        seeds=args.seeds,
        base_seed=args.base_seed,
        mode=args.mode,
        timesteps=args.timesteps,
        evaluations=args.evaluations,
        sets=tuple(args.sets),
        factors=factors,
        tuned=args.tuned,
    )
    result = run_compare(
        Path(args.out),
        opts,
        backend=args.backend,
        workers=args.workers,
        address=args.address,
        progress=not args.no_progress,
        command=["mjgoals", *sys.argv[1:]],
    )
    return 0 if result["compare"]["complete"] else 1
