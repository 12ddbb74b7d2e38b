"""Where a run evaluates the self-touch benchmark along learning: ``benchmark.schedule``
(docs/rundir.md, ``benchmark.csv``).

The runner (:mod:`mjgoals.run.runner`, through :mod:`mjgoals.run.job`) evaluates at these
points and a comparison (:mod:`mjgoals.compare`) aligns the runs' rows onto them, so both read
them from this one module (which imports nothing of the runner).
"""

from __future__ import annotations

import math

from mjgoals.config import Config

__all__ = [
    "LOG_FIRST_TIMESTEPS",
    "LOG_FIRST_TRIALS",
    "SCHEDULES",
    "benchmark_points",
    "evaluation_points",
]

SCHEDULES = ("log", "linear")
"""The values of ``benchmark.schedule`` (docs/rundir.md, benchmark.csv): where a run evaluates
the self-touch benchmark along learning."""
LOG_FIRST_TIMESTEPS = 1_000
"""The first point of the log schedule of a run counted in timesteps."""
LOG_FIRST_TRIALS = 10
"""The first point of the log schedule of a run counted in trials (``run.trials``): about
1,000 timesteps, a trial being at most ``run.reset_window + run.goal_window`` (110) long."""
_LOG_MANTISSAS = (1, 2, 5)  # the 1-2-5 points of each decade


def evaluation_points(
    total: int, *, schedule: str, evaluations: int, first: int = LOG_FIRST_TIMESTEPS
) -> list[int]:
    """The benchmark's evaluation points of a run of ``total`` (timesteps, or trials with
    ``run.trials``), increasing and distinct, the last one ``total`` (the run's end always
    has an evaluation):

    * ``schedule`` "log": 1-2-5 per decade from ``first`` (a power of ten): ``first``,
      ``2 * first``, ``5 * first``, ``10 * first``, ... below ``total``, then ``total``; e.g.
      1,000, 2,000, 5,000, ..., 500,000, 1,000,000 for a run of 1M timesteps (10 points), and
      only ``total`` for a run of at most ``first``. ``evaluations`` does not apply.
    * "linear": ``floor(k * total / E)`` for k = 1..E (E = ``evaluations``; 0 and repeats
      dropped, so E = 0 gives only ``total``).

    Integers, so the paper's agents and the others get the same points (no rounding of
    their own). An evaluation is due at the first stopping point at which the run's measure
    is >= the next point (every point passed is used up by it)."""
    if total < 1:
        raise ValueError(f"a run of {total} has no evaluation points")
    if schedule == "log":
        if first < 1 or 10 ** round(math.log10(first)) != first:
            raise ValueError(f"the log schedule starts at a power of ten, not {first}")
        points = []
        decade = first
        while decade < total:
            points += [m * decade for m in _LOG_MANTISSAS if m * decade < total]
            decade *= 10
        return [*points, total]
    if schedule == "linear":
        if evaluations < 0:
            raise ValueError(f"evaluations must be >= 0, got {evaluations}")
        linear = sorted({k * total // evaluations for k in range(1, evaluations + 1)} - {0})
        return linear if linear and linear[-1] == total else [*linear, total]
    raise ValueError(f"unknown schedule {schedule!r}; expected one of {', '.join(SCHEDULES)}")


def benchmark_points(cfg: Config) -> list[int]:
    """The evaluation points of the run ``cfg`` describes (:func:`evaluation_points` with
    ``benchmark.schedule`` and ``benchmark.evaluations``): in trials when ``run.trials`` is
    set (the log schedule then from :data:`LOG_FIRST_TRIALS`), else in timesteps (from
    :data:`LOG_FIRST_TIMESTEPS`)."""
    by_trials = cfg.run.trials > 0
    return evaluation_points(
        cfg.run.trials if by_trials else cfg.run.timesteps,
        schedule=cfg.benchmark.schedule,
        evaluations=cfg.benchmark.evaluations,
        first=LOG_FIRST_TRIALS if by_trials else LOG_FIRST_TIMESTEPS,
    )
