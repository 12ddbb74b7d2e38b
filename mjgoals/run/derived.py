"""The derived files of a run directory, as bytes, from the run state alone.

``trials.csv``, ``matches.npz``, ``snapshots.npz``, ``random_touch.npz``, ``benchmark.csv``,
``coverage.npz`` and ``summary.json`` are a pure function of the state a checkpoint holds, so
a repair (``mjgoals run --resume`` on a finished run) rewrites them byte for byte.
Schema: ``docs/rundir.md``.
"""

from __future__ import annotations

import numpy as np

from mjgoals.agent.predictor import COMPETENT
from mjgoals.agents.intrinsic_goals import behaviour_name
from mjgoals.config import Config
from mjgoals.run.rundir import (
    BENCHMARK,
    COVERAGE,
    MATCHES,
    RANDOM_TOUCH,
    SNAPSHOTS,
    SUMMARY,
    TRIAL_COLUMNS,
    TRIAL_TYPES,
    TRIALS,
    benchmark_csv_bytes,
    csv_bytes,
    json_bytes,
    npz_bytes,
)
from mjgoals.run.state import RunState, take_snapshot


def trial_rows(st: RunState) -> np.ndarray:
    """(T, len(TRIAL_COLUMNS)) float64 rows of trials.csv."""
    return np.array(st.logs.trials, dtype=np.float64).reshape(-1, len(TRIAL_COLUMNS))


def match_arrays(cfg: Config, st: RunState) -> dict[str, np.ndarray]:
    logs, spec = st.logs, st.agent.body
    m = len(logs.match_goal)
    return {
        "timestep": np.array(logs.match_timestep, dtype=np.int64),
        "trial": np.array(logs.match_trial, dtype=np.int64),
        "goal": np.array(logs.match_goal, dtype=np.int64),
        "touch": np.array(logs.match_touch, dtype=np.float64).reshape(m, spec.n_sensors),
        "posture": np.array(logs.match_posture, dtype=np.float64).reshape(m, spec.n_joints),
        # the body line of a body drawn as a line (the planar body, which has no body map)
        "chain": np.array(logs.match_chain, dtype=np.float64).reshape(
            m, 8 if spec.sensor_map is None else 0, 2
        ),
        "psi": np.array(logs.match_psi, dtype=np.float64).reshape(m, cfg.n_goals),
    }


def snapshot_arrays(snapshots: list) -> dict[str, np.ndarray]:
    snaps = list(zip(*snapshots, strict=True))
    return {
        "trial": np.array(snaps[0], dtype=np.int64),
        "timestep": np.array(snaps[1], dtype=np.int64),
        "som_weights": np.array(snaps[2]),
        "targets": np.array(snaps[3]),
        "psi": np.array(snaps[4]),
        "xi": np.array(snaps[5]),
        "discovered": np.array(snaps[6]),
        "match_mean": np.array(snaps[7]),
    }


def random_touch_arrays(st: RunState) -> dict[str, np.ndarray]:
    logs = st.logs
    return {
        "steps": np.array(logs.steps, dtype=np.int64),
        "touched_steps": np.array(logs.touched_steps, dtype=np.int64),
        "touch_sum": np.asarray(logs.touch_sum, dtype=np.float64),
        "touch_sum_when_touched": np.asarray(logs.touch_sum_touched, dtype=np.float64),
        "touched_count": np.asarray(logs.touched_count, dtype=np.int64),
    }


def benchmark_row(timestep: int, result) -> tuple:
    """One row of benchmark.csv (BENCHMARK_COLUMNS) from a
    :class:`mjgoals.benchmark.BenchmarkResult` evaluated at ``timestep``."""
    hands = result.by_hand()
    reached = float((result.steps > 0).mean()) if result.steps.size else 0.0
    return (
        int(timestep),
        float(result.success_rate),
        reached,
        int(result.success.size),
        float(hands["left"]),
        float(hands["right"]),
    )


def coverage_summary(counts: np.ndarray) -> dict[str, int]:
    """{"left": sensors touched at least once by the left hand, "right": ...} of (2, S)
    coverage counts."""
    return {"left": int((counts[0] > 0).sum()), "right": int((counts[1] > 0).sum())}


def derived_files(cfg: Config, st: RunState) -> dict[str, bytes]:
    """{file name: bytes} of every derived file, in the order they are written (summary last).

    The snapshot series always ends with the current state: a snapshot is added for the
    output when the last periodic one is older (and not kept in the logs, so that the periodic
    series is the same however often a run is checkpointed).
    """
    snapshots = st.logs.snapshots
    if not snapshots or snapshots[-1][1] != st.agent.timestep:  # (trial, timestep, ...)
        extra = RunState(agent=st.agent, logs=type(st.logs)(st.logs.n_sensors), trial=st.trial)
        take_snapshot(extra, st.agent.timestep)
        snapshots = [*snapshots, *extra.logs.snapshots]
    files = {
        TRIALS: csv_bytes(TRIAL_COLUMNS, trial_rows(st), types=TRIAL_TYPES),
        MATCHES: npz_bytes(match_arrays(cfg, st)),
        SNAPSHOTS: npz_bytes(snapshot_arrays(snapshots)),
    }
    if cfg.run.random:
        files[RANDOM_TOUCH] = npz_bytes(random_touch_arrays(st))
    files[BENCHMARK] = benchmark_csv_bytes(st.logs.benchmark)
    files[COVERAGE] = npz_bytes({"counts": np.asarray(st.logs.coverage, dtype=np.int64)})
    files[SUMMARY] = json_bytes(summary(cfg, st))
    return files


def summary(cfg: Config, st: RunState) -> dict:
    """The run's summary (``summary.json``, SUMMARY_KEYS and a few more)."""
    psi = st.agent.competence
    t = st.agent.timestep
    converged = bool(psi.min() >= COMPETENT) and not cfg.run.random
    rows = st.logs.benchmark
    return {
        "agent": behaviour_name(cfg),  # what ran: `mjgoals run --random` is the random agent
        "seed": cfg.run.seed,
        "mode": cfg.body.mode,
        "random": cfg.run.random,
        "finished": st.finished,
        "trials": st.trial,
        "timesteps": t,
        "wall_seconds": round(st.wall_seconds, 3),
        "timesteps_per_second": round(t / st.wall_seconds, 1) if st.wall_seconds > 0 else None,
        "competence": [float(v) for v in psi],
        "mean_competence": float(psi.mean()),
        "goals_discovered": int(np.sum(st.agent.discovered)),
        "goals_competent": int((psi >= COMPETENT).sum()),
        "converged": converged,
        "converged_trial": st.conv_since_trial if converged else None,
        "converged_timestep": st.conv_since if converged else None,
        "first_converged_timestep": st.first_converged,
        "stopped_early": st.stopped_early,
        "benchmark_success": float(rows[-1][1]) if rows else None,
        "coverage": coverage_summary(st.logs.coverage),
    }
