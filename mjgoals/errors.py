"""Errors that the command line shows as one line (no traceback)."""

from __future__ import annotations

from pathlib import Path


class UserError(Exception):
    """A problem with the user's input: a path, a run directory, an option."""


class RunInterrupted(KeyboardInterrupt):
    """A run stopped by a signal. ``checkpoint_timestep`` is the timestep of the checkpoint
    that is on disk (None: none was written, there is nothing to resume)."""

    def __init__(self, out: Path, checkpoint_timestep: int | None) -> None:
        super().__init__(str(out))
        self.out = Path(out)
        self.checkpoint_timestep = checkpoint_timestep

    def advice(self) -> str:
        """One line for the user: what is saved and how to continue."""
        if self.checkpoint_timestep is None:
            return (
                f"interrupted before the first checkpoint: nothing saved in {self.out}; "
                "start the run again (with --force)"
            )
        return (
            f"interrupted: checkpoint at timestep {self.checkpoint_timestep} saved; "
            f"continue with: mjgoals run --resume {self.out}"
        )
