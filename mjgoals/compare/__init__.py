"""Comparing agents on the self-touch benchmark: ``mjgoals compare`` (docs/compare.md).

A comparison is a sweep (:mod:`mjgoals.sweep`) over ``agent.name`` with paired seeds; its
numbers come from the run directories alone, through the run-directory contract
(``config.toml``, ``summary.json``, ``benchmark.csv``, ``coverage.npz``; docs/rundir.md).

Layout of a comparison directory (besides the sweep's own files)::

    DIR/compare.json              per agent: evaluation points, success per seed, coverage;
                                  statistics: paired tests, bootstrap intervals, log-t AUC
    DIR/compare.csv               the table: success at the end, timesteps to 50%/90%, coverage
    DIR/compare.md                the summary: command, table, figures, what the numbers say
    DIR/success_vs_timesteps.png  benchmark success along learning (log t), per agent
    DIR/coverage.png              per agent, each hand's coverage on the body
    DIR/factorial.json            with --factor: the arms (agent x recall settings) and their
                                  paired tests; DIR/factorial.png their success per seed

Modules: :mod:`~mjgoals.compare.plan` (the sweep, running, writing),
:mod:`~mjgoals.compare.rundata` (reading one run), :mod:`~mjgoals.compare.aggregate`,
:mod:`~mjgoals.compare.stats` (paired tests, Holm, bootstrap, log-timestep AUC),
:mod:`~mjgoals.compare.factorial` (the arms' paired tests, matched recall),
:mod:`~mjgoals.compare.figures`, :mod:`~mjgoals.compare.markdown`, :mod:`~mjgoals.compare.cli`.
"""

from mjgoals.compare.aggregate import (
    ALIGNMENT,
    COMPARE_CSV,
    COMPARE_FORMAT,
    COMPARE_JSON,
    COMPARE_MD,
    FIG_COVERAGE,
    FIG_SUCCESS,
    TABLE_COLUMNS,
    RunRef,
    aggregate_runs,
    align,
    first_reaching,
    nominal_points,
    table_rows,
)
from mjgoals.compare.plan import (
    CompareOptions,
    aggregate_compare,
    base_config,
    parse_agents,
    plan_compare,
    refs_from_spec,
    run_compare,
    write_compare,
)
from mjgoals.compare.rundata import (
    BENCHMARK_COLUMNS,
    RunData,
    read_benchmark,
    read_coverage,
    read_run,
)

__all__ = [
    "ALIGNMENT",
    "BENCHMARK_COLUMNS",
    "COMPARE_CSV",
    "COMPARE_FORMAT",
    "COMPARE_JSON",
    "COMPARE_MD",
    "FIG_COVERAGE",
    "FIG_SUCCESS",
    "TABLE_COLUMNS",
    "CompareOptions",
    "RunData",
    "RunRef",
    "aggregate_compare",
    "aggregate_runs",
    "align",
    "base_config",
    "first_reaching",
    "nominal_points",
    "parse_agents",
    "plan_compare",
    "read_benchmark",
    "read_coverage",
    "read_run",
    "refs_from_spec",
    "run_compare",
    "table_rows",
    "write_compare",
]
