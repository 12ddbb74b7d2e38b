"""The state of a run between two timesteps: the agent, the logs, the trial bookkeeping.

Everything here is saved by :mod:`mjgoals.run.checkpoint` and turned into the derived files of
the run directory by :mod:`mjgoals.run.derived`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mjgoals.agent.agent import Agent


@dataclasses.dataclass
class Logs:
    """Per-trial rows, per-match records, periodic snapshots, random-behaviour statistics, the
    benchmark rows and the self-touch coverage of a body with ``n_sensors`` (S) sensors (the
    arrays left None are allocated as zeros)."""

    n_sensors: int
    trials: list = dataclasses.field(default_factory=list)  # rows of TRIAL_COLUMNS
    match_timestep: list = dataclasses.field(default_factory=list)
    match_trial: list = dataclasses.field(default_factory=list)
    match_goal: list = dataclasses.field(default_factory=list)
    match_touch: list = dataclasses.field(default_factory=list)  # (S,) each
    match_posture: list = dataclasses.field(default_factory=list)  # (6,) rad each
    match_chain: list = dataclasses.field(default_factory=list)  # (8, 2) each
    match_psi: list = dataclasses.field(default_factory=list)  # (N,) each
    snapshots: list = dataclasses.field(default_factory=list)  # tuples, see take_snapshot
    # random behaviour statistics
    steps: int = 0
    touched_steps: int = 0
    touch_sum: np.ndarray | None = None  # (S,)
    touch_sum_touched: np.ndarray | None = None  # (S,)
    touched_count: np.ndarray | None = None  # (S,) int64
    # the self-touch benchmark along learning: rows of BENCHMARK_COLUMNS (docs/rundir.md)
    benchmark: list = dataclasses.field(default_factory=list)
    # self-touch coverage of every body step: (2, S) int64 [left, right hand] x sensor
    coverage: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = int(self.n_sensors)
        if self.touch_sum is None:
            self.touch_sum = np.zeros(n)
        if self.touch_sum_touched is None:
            self.touch_sum_touched = np.zeros(n)
        if self.touched_count is None:
            self.touched_count = np.zeros(n, dtype=np.int64)
        if self.coverage is None:
            self.coverage = np.zeros((2, n), dtype=np.int64)


@dataclasses.dataclass
class RunState:
    agent: Agent
    logs: Logs
    trial: int = 0
    wall_seconds: float = 0.0
    conv_since: int | None = None  # timestep since which all goals have psi >= 0.9
    conv_since_trial: int | None = None
    first_converged: int | None = None
    stopped_early: bool = False
    finished: bool = False
    som_prev: np.ndarray | None = None  # (N, D) SOM weights at the last trial end
    readout_prev: np.ndarray | None = None  # (6, R) readout weights at the last trial end
    touch: np.ndarray | None = None  # (S,) touch of the last body step
    physics: dict | None = None  # physics.get_full_state() at the checkpoint
    bench_next: int = 1  # k of the next benchmark evaluation point (mjgoals.run.job)


def take_snapshot(st: RunState, timestep: int) -> None:
    """Append (trial, timestep, SOM weights float32 (N, D), targets (N, 6) rad, psi (N,),
    xi (N,), discovered (N,) bool, match_mean (N,)) to ``st.logs.snapshots``."""
    a = st.agent
    st.logs.snapshots.append(
        (
            st.trial,
            timestep,
            a.som_weights.astype(np.float32),
            a.target_postures(),
            a.competence.copy(),
            a.improvement.copy(),
            np.array(a.discovered, dtype=bool),
            np.array(a.match_mean, dtype=np.float64),
        )
    )
