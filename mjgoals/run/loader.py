"""Load what a run directory holds, for analysis: its config, its agent, its body.

The documented way for figures, videos and ``mjgoals evaluate`` to get at a run: everything
comes from the files of the run directory (``docs/rundir.md``); nothing is unpickled.

    run = load_run(DIR)           # config, the agent at the latest checkpoint, env factory
    env = run.make_env("physics")  # a body environment (mode defaults to the run's)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from mjgoals.config import Config
from mjgoals.errors import UserError
from mjgoals.run.rundir import CHECKPOINT, RunDir
from mjgoals.task import make_env

if TYPE_CHECKING:
    from mjgoals.agent.agent import Agent
    from mjgoals.run.state import RunState


@dataclass
class LoadedRun:
    """A run directory's config, its run state (agent + logs) at the latest checkpoint."""

    path: Path
    cfg: Config
    state: RunState

    @property
    def agent(self) -> Agent:
        return self.state.agent

    def make_env(self, mode: str | None = None):
        return make_env(self.cfg, mode)


def require_paper_agent(path: Path | str, *, command: str | None = None) -> None:
    """A one-line UserError naming the agent unless the run directory ``path`` holds a run of
    one of the paper's agents (mjgoals.agents.PAPER_AGENTS): ``command`` (figures, video,
    report, evaluate) reads files only those runs have (trials, goals, the SOM)."""
    from mjgoals.agents import PAPER_AGENTS

    name = RunDir(Path(path)).config().agent.name
    if name not in PAPER_AGENTS:
        what = f"mjgoals {command}" if command else "load_run"
        raise UserError(
            f"{path} is a run of agent {name!r}: {what} reads runs of the paper's agents only "
            f"({', '.join(PAPER_AGENTS)}); see its benchmark.csv, coverage.npz and "
            "summary.json, or mjgoals compare"
        )


def load_run(path: Path | str) -> LoadedRun:
    """Read ``path``'s config and checkpoint; a one-line UserError if either is unusable (or
    the run is not of one of the paper's agents)."""
    path = Path(path)
    require_paper_agent(path)
    if not (path / CHECKPOINT).is_file():
        raise UserError(
            f"{path}: missing {CHECKPOINT} (the learnt agent) - incomplete run directory?"
        )
    from mjgoals.run.checkpoint import load_checkpoint

    state, cfg = load_checkpoint(path)
    return LoadedRun(path, cfg, state)


def load_agent(path: Path | str) -> Agent:
    """The agent as a run directory's latest checkpoint left it (the end of a finished run)."""
    return load_run(path).agent


def has_agent(path: Path | str) -> bool:
    """Whether ``path`` holds a checkpoint (the learnt agent)."""
    return (Path(path) / CHECKPOINT).is_file()
