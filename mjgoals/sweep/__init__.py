"""Seeded sweeps: every (grid point x seed) as an ordinary run, on local processes or on Ray.

Layout of a sweep directory::

    DIR/mjgoals.json      marker: {"kind": "sweep", "format_version": ...}
    DIR/.lock             advisory lock of the sweep process
    DIR/sweep_spec.json   what the sweep is: grid, seeds, base config, the planned runs
    DIR/runs/<name>/      one ordinary run directory per (grid point, seed index)
    DIR/sweep.json        the aggregate per grid point (rewritten at the end of each invocation)
    DIR/figures/          across-seed figures (mjgoals.analysis.sweep_figures)

Modules: :mod:`~mjgoals.sweep.plan` (seeds, grid, names, spec), :mod:`~mjgoals.sweep.execute`
(one run, the whole sweep), :mod:`~mjgoals.sweep.backend_local`,
:mod:`~mjgoals.sweep.backend_ray` (with :mod:`~mjgoals.sweep.ray_sync`: clusters without
shared storage, ``docs/cluster.md``), :mod:`~mjgoals.sweep.aggregate`, :mod:`~mjgoals.sweep.cli`.
"""

from mjgoals.sweep.aggregate import aggregate, format_table, paired_by_seed, quantiles
from mjgoals.sweep.execute import BACKENDS, execute_run, run_sweep
from mjgoals.sweep.plan import (
    SPEC_FORMAT,
    PlannedRun,
    Point,
    Sweep,
    derive_seeds,
    parse_grid,
    plan_sweep,
    read_spec,
    spec_run_dir,
    write_or_check_spec,
)

__all__ = [
    "BACKENDS",
    "SPEC_FORMAT",
    "PlannedRun",
    "Point",
    "Sweep",
    "aggregate",
    "derive_seeds",
    "execute_run",
    "format_table",
    "paired_by_seed",
    "parse_grid",
    "plan_sweep",
    "quantiles",
    "read_spec",
    "run_sweep",
    "spec_run_dir",
    "write_or_check_spec",
]
