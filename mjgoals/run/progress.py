"""Progress bar of a run: timesteps (or trials), the agent's status line, timesteps/s."""

from __future__ import annotations

import time

from tqdm import tqdm

from mjgoals.config import Config


class Progress:
    """A tqdm bar over timesteps (or trials with ``run.trials``), refreshed at most 4 times/s."""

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
        self._rate_t = time.perf_counter()
        self._rate_step = timestep
        self._rate = 0.0
        self._shown = trial if self.by_trials else timestep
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
        """Show ``timestep`` / ``trial`` and ``status`` (the learner's one-line state)."""
        if self.bar is None:
            return
        now = time.perf_counter()
        if now - self._last < 0.25:
            return
        self._last = now
        pos = trial if self.by_trials else timestep
        self.bar.update(pos - self._shown)
        self._shown = pos
        if now - self._rate_t >= 1.0:  # timesteps/s over the last second or so
            self._rate = (timestep - self._rate_step) / (now - self._rate_t)
            self._rate_t, self._rate_step = now, timestep
        self.bar.set_postfix_str(f"{status}, {self._rate:,.0f} ts/s", refresh=False)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
