"""The ``mjgoals`` command line: one subcommand per job, each registered by its own module.

Every failure the user can cause or meet (bad input, a run directory in use, a full disk, a
read-only filesystem, Ctrl-C) ends as one line on stderr and an exit code, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from mjgoals.config import ConfigError
from mjgoals.errors import UserError

# module -> it provides register(subparsers); the subcommand's func(args) returns an exit code.
# A new subcommand is one more line here.
COMMANDS = (
    "mjgoals.episode",
    "mjgoals.run.cli",
    "mjgoals.analysis.cli",
    "mjgoals.sweep.cli",
    "mjgoals.analysis.report",
    "mjgoals.compare.cli",
)


def build_parser() -> argparse.ArgumentParser:
    import mjgoals  # its __version__ (the package is imported already: this module is in it)

    parser = argparse.ArgumentParser(
        prog="mjgoals",
        description="A simulated body that learns to know itself through intrinsic goals.",
    )
    parser.add_argument("--version", action="version", version=f"mjgoals {mjgoals.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue  # not built yet
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    command = "mjgoals"
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        command = f"mjgoals {args.command}"
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"{command}: interrupted", file=sys.stderr)
        return 130
    except (ConfigError, UserError) as exc:
        print(f"{command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except ImportError as exc:
        # Ctrl-C inside a compiled extension's initialisation surfaces as an ImportError
        # whose cause is the KeyboardInterrupt.
        if not interrupted_import(exc):
            raise
        print(f"{command}: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # disk full, read-only, permission, file too large
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"{command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1


def interrupted_import(exc: BaseException) -> bool:
    """True when ``exc`` was caused, directly or through its chain, by a KeyboardInterrupt."""
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt):
            return True
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return False


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
