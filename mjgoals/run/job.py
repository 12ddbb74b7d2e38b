"""What the one runner (:mod:`mjgoals.run.runner`) asks of a family of agents.

A :class:`Job` is the family's run state, checkpoint format, derived files and summary; its
:class:`Learner` is the hot loop, owned by the agent: "learn up to the next stopping point",
compiled or in Python. Two families: the paper's agents (:mod:`mjgoals.run.paper_job`, whose
stopping points are trial ends) and every other agent (:mod:`mjgoals.run.agent_job`, which
learns exactly the timesteps it is asked for). Everything around the loop (new, resume and
repair, the lock, signals, checkpoint cadence, the benchmark's evaluation points, progress)
is the runner's, once for both.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple, Protocol

from mjgoals.config import Config
from mjgoals.run.schedule import (
    LOG_FIRST_TIMESTEPS,
    LOG_FIRST_TRIALS,
    SCHEDULES,
    benchmark_points,
    evaluation_points,
)

__all__ = [
    "LOG_FIRST_TIMESTEPS",
    "LOG_FIRST_TRIALS",
    "SCHEDULES",
    "Job",
    "Learner",
    "Outcome",
    "benchmark_points",
    "evaluation_points",
]


class Outcome(NamedTuple):
    """How a :meth:`Learner.learn` call ended: ``at_stop``, at one of the learner's stopping
    points (a trial end; every return of an agent without trials), where a benchmark point
    may fall; ``stopped_early``, the run ends here (the paper agent's convergence stop)."""

    at_stop: bool
    stopped_early: bool


class Learner(Protocol):
    """The hot loop of one run (the agent's): ``timestep`` and ``trials`` (trials ended; 0
    for agents without trials) so far."""

    @property
    def timestep(self) -> int: ...

    @property
    def trials(self) -> int: ...

    def warm_up(self) -> None:
        """Load compiled code before the run's clock starts (changes nothing)."""

    def learn(self, *, until_timestep: int, max_trials: int, stop_timestep: int) -> Outcome:
        """Learn up to the next stopping point: never past ``until_timestep``; a learner with
        trials stops at the first trial end after ``max_trials`` more trials or at a timestep
        >= ``stop_timestep``; one without stops at ``stop_timestep`` exactly."""

    def sync(self) -> None:
        """Put what the loop carries (touch, physics) into the run state, for a checkpoint."""

    def status(self) -> str:
        """One short line for the progress bar."""


class Job(Protocol):
    """One family of agents under the runner. Both families evaluate the benchmark at the
    same points (:func:`benchmark_points`): an agent without trials exactly there, a paper
    agent at the first trial end at or after each."""

    def check_config(self, cfg: Config) -> None:
        """A one-line UserError for an option this family has not."""

    def agent_class(self, cfg: Config) -> Any:
        """Import the agent's code (a missing optional package fails before any file)."""

    def start(self, cfg: Config, st: Any | None, *, fast_loop: bool) -> tuple[Any, Learner]:
        """(run state, learner): a new state when ``st`` is None."""

    def load(self, out: Path) -> tuple[Any, Config]: ...

    def save(self, out: Path, cfg: Config, st: Any) -> None:
        """Write the checkpoint (not the derived files)."""

    def derived_files(self, cfg: Config, st: Any) -> dict[str, bytes]:
        """{file name: bytes} of the derived files, in writing order (summary last)."""

    def summary(self, cfg: Config, st: Any) -> dict: ...

    def timestep(self, st: Any) -> int: ...

    def rows(self, st: Any) -> list:
        """The benchmark rows so far (benchmark.csv's)."""

    def add_row(self, st: Any, row: tuple, seconds: float) -> None:
        """Append a benchmark row that took ``seconds`` to evaluate."""

    def recaller(self, cfg: Config, st: Any):
        """The benchmark's ``recall(target_touch, max_steps=K) -> (T, J)``."""

    def warm_up_recall(self, st: Any, env) -> None:
        """Load the recall's compiled code (changes nothing)."""
