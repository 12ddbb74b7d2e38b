"""``mjgoals compare`` and ``mjgoals tune``: the command lines of :mod:`mjgoals.compare`."""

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
from mjgoals.compare.tune import (
    CRITERION_TEXT,
    DEFAULT_BUDGET,
    DEFAULT_DEV_SEEDS,
    DEV_BASE_SEED,
    MAX_BUDGET,
    TuneOptions,
    run_tune,
)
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
    register_tune(subparsers)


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


def register_tune(subparsers: argparse._SubParsersAction) -> None:
    """The ``mjgoals tune`` subcommand (:mod:`mjgoals.compare.tune`)."""
    p = subparsers.add_parser(
        "tune",
        help="tune every agent with the same budget on the development set",
        description=(
            "Give every agent the same tuning budget: B configurations drawn by seeded random "
            "search from its search space (mjgoals/compare/search_spaces.toml), each run on "
            "the development seeds with benchmark.set = dev (one sweep into DIR/runs/), "
            f"scored by the {CRITERION_TEXT}. Writes DIR/tune.json and DIR/tune.md; "
            "mjgoals compare --tuned DIR/tune.json then runs the chosen settings on the test "
            "set. Re-running the same command skips finished runs (docs/compare.md, Tuning)."
        ),
    )
    p.add_argument("--agents", required=True, metavar="A,B,...", help="comma-separated agents")
    p.add_argument("--mode", required=True, choices=["physics", "kinematic"], help="body mode")
    p.add_argument("--timesteps", required=True, type=int, metavar="T", help="timesteps per run")
    p.add_argument("--out", required=True, metavar="DIR", help="tune directory")
    p.add_argument(
        "--budget",
        type=int,
        default=DEFAULT_BUDGET,
        metavar="B",
        help=f"configurations per agent, the same for all (default {DEFAULT_BUDGET}, "
        f"at most {MAX_BUDGET})",
    )
    p.add_argument(
        "--seeds",
        type=int,
        default=DEFAULT_DEV_SEEDS,
        metavar="N",
        help=f"development seeds per configuration (default {DEFAULT_DEV_SEEDS})",
    )
    p.add_argument(
        "--dev-base-seed",
        type=int,
        default=DEV_BASE_SEED,
        metavar="S",
        help=f"root of SeedSequence(S).spawn(N), >= {DEV_BASE_SEED} (below: test seeds; "
        f"default {DEV_BASE_SEED})",
    )
    p.add_argument(
        "--search-seed",
        type=int,
        default=0,
        metavar="R",
        help="seed of the random search (default 0)",
    )
    p.add_argument(
        "--spaces",
        metavar="FILE",
        help="a search-space TOML file instead of the shipped one",
    )
    p.add_argument(
        "--evaluations",
        type=int,
        default=DEFAULT_EVALUATIONS,
        metavar="E",
        help="benchmark evaluations with --set benchmark.schedule=linear (as for compare)",
    )
    p.add_argument(
        "--set",
        metavar="SECTION.KEY=VALUE",
        action="append",
        default=[],
        dest="sets",
        help="override one config value of every run (repeatable)",
    )
    add_backend_options(p)
    p.set_defaults(func=_cmd_tune)


def _cmd_tune(args: argparse.Namespace) -> int:
    agents = parse_agents(args.agents)
    # check_counts reads args.seeds / args.base_seed (the development seeds here)
    args.base_seed = args.dev_base_seed
    check_counts(args, points=len(agents) * max(1, min(args.budget, 1000)))
    opts = TuneOptions(
        agents=agents,
        mode=args.mode,
        timesteps=args.timesteps,
        budget=args.budget,
        dev_seeds=args.seeds,
        dev_base_seed=args.dev_base_seed,
        search_seed=args.search_seed,
        evaluations=args.evaluations,
        sets=tuple(args.sets),
        spaces=args.spaces,
    )
    data = run_tune(
        Path(args.out),
        opts,
        backend=args.backend,
        workers=args.workers,
        address=args.address,
        progress=not args.no_progress,
        command=["mjgoals", *sys.argv[1:]],
    )
    return 0 if data["complete"] else 1
