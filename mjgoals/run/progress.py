"""Progress bar of a run: timesteps (or trials), the learner's status line, timesteps/s."""

from __future__ import annotations

import time

from tqdm import tqdm

from mjgoals.config import Config

REFRESH_SECONDS = 0.25
"""The bar is redrawn at most this often (the last state is always drawn by :meth:`close`)."""


class Progress:
    """A tqdm bar over timesteps (or trials with ``run.trials``), redrawn at most every
    ``REFRESH_SECONDS``; :meth:`close` draws the last state it was given, so the final frame
    is the run's final state (not the last one that happened to be drawn). ``desc``: the
    bar's name; ``status`` strings (one line, e.g. the paper agent's trial and competences):
    shown after the position, with the rate."""

    def __init__(
        self,
        cfg: Config,
        timestep: int,
        trial: int,
        enabled: bool = True,
        *,
        desc: str = "learning",
    ):
        self.by_trials = cfg.run.trials > 0
        total = cfg.run.trials if self.by_trials else cfg.run.timesteps
        self.enabled = enabled
        self._last = 0.0
        self._start = (time.perf_counter(), timestep)
        self._rate_t, self._rate_step = self._start
        self._rate = 0.0
        self._shown = trial if self.by_trials else timestep
        self._latest: tuple[int, int, str] | None = None  # last update's state
        self.bar = None
        if enabled:
            unit = "trial" if self.by_trials else "step"
            self.bar = tqdm(
                total=total,
                initial=self._shown,
                unit=unit,
                unit_scale=True,
                dynamic_ncols=True,
                smoothing=0.1,
                desc=desc,
            )

    def restart_clock(self, timestep: int) -> None:
        """Measure timesteps/s from now on (after the compiled kernels are loaded)."""
        self._rate_t = time.perf_counter()
        self._rate_step = timestep

    def update(self, timestep: int, trial: int, status: str) -> None:
        """The run is at ``timestep`` after ``trial`` trials, its learner's ``status``."""
        if self.bar is None:
            return
        self._latest = (timestep, trial, status)
        now = time.perf_counter()
        if now - self._last < REFRESH_SECONDS:
            return
        self._last = now
        if now - self._rate_t >= 1.0:  # timesteps/s over the last second or so
            self._rate = (timestep - self._rate_step) / (now - self._rate_t)
            self._rate_t, self._rate_step = now, timestep
        self._draw(timestep, trial, status)

    def _draw(self, timestep: int, trial: int, status: str) -> None:
        """Postfix first, then the position: tqdm redraws on the position's update, so the
        frame shows this state and not the previous one."""
        self.bar.set_postfix_str(f"{status}, {self._rate:,.0f} ts/s", refresh=False)
        pos = trial if self.by_trials else timestep
        self.bar.update(pos - self._shown)
        self._shown = pos

    def close(
        self,
        timestep: int | None = None,
        trial: int | None = None,
        status: str | None = None,
    ) -> None:
        """Draw the final state, then close the bar. The final state is the one given (all
        three, e.g. the run's end inside a trial), else the last :meth:`update`'s; the rate
        shown is then the mean over the whole bar."""
        if self.bar is None:
            return
        if timestep is not None and trial is not None and status is not None:
            self._latest = (timestep, trial, status)
        if self._latest is not None:
            t, k, s = self._latest
            elapsed = time.perf_counter() - self._start[0]
            if elapsed > 0:
                self._rate = (t - self._start[1]) / elapsed
            self._draw(t, k, s)
        self.bar.close()
