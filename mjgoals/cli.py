"""The ``mjgoals`` command line: one subcommand per job, each registered by its own module."""

from __future__ import annotations

import argparse
import importlib
import sys

from mjgoals.config import ConfigError
from mjgoals.errors import UserError

# module -> it provides register(subparsers); the subcommand's func(args) returns an exit code
_COMMANDS = (
    "mjgoals.episode",
    "mjgoals.run.cli",
    "mjgoals.analysis.cli",
    "mjgoals.sweep",
    "mjgoals.analysis.report",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mjgoals",
        description="A simulated body that learns to know itself through intrinsic goals.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in _COMMANDS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue  # not built yet
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ConfigError, UserError) as exc:
        print(f"mjgoals {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"mjgoals {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
