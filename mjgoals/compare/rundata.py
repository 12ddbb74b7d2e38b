"""Reading one run directory through the run-directory contract (docs/rundir.md) and nothing
else: ``config.toml``, ``summary.json``, ``benchmark.csv`` and ``coverage.npz``.

The body is the one the run directory records (``RunDir.body``). Every agent's runner writes
these four files, so a comparison never needs to know how a run
was produced. Every problem is a one-line :class:`~mjgoals.errors.UserError` naming the file;
nothing is unpickled (``np.load(..., allow_pickle=False)``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mjgoals.benchmark.choose import has_benchmark
from mjgoals.benchmark.coverage import coverage_from_stream
from mjgoals.benchmark.geometry import HANDS
from mjgoals.body import Body
from mjgoals.config import Config
from mjgoals.errors import UserError
from mjgoals.run.rundir import (
    BENCHMARK,
    BENCHMARK_COLUMNS,
    COVERAGE,
    COVERAGE_SPEC,
    RunDir,
    read_npz,
    read_text,
)

#: the header of ``benchmark.csv`` (docs/rundir.md)
_INT_COLUMNS = ("timestep", "n_targets")
#: may be empty / NaN (no target of that hand); every other column must be a number
_OPTIONAL_COLUMNS = ("success_left", "success_right")


@dataclass(frozen=True)
class RunData:
    """What a comparison uses of one finished run.

    ``benchmark``: the columns of benchmark.csv, each (R,) (int64 for timestep / n_targets,
    float64 otherwise), R evaluations in increasing timestep order. ``coverage``: (2, n_sensors)
    int64 counts [left, right] of body steps at which each hand touched each sensor.
    ``body``: the body the run ran on (``RunDir.body``).
    """

    path: Path
    cfg: Config
    agent: str
    seed: int
    timesteps: int  # summary.json: the timesteps the run learnt for
    benchmark: dict[str, np.ndarray]
    coverage: np.ndarray
    summary: dict  # summary.json as written by the run (timing fields included)
    body: Body

    def covered(self) -> np.ndarray:
        """(2, n_sensors) bool: sensors each hand touched at least once."""
        return self.coverage > 0


def read_benchmark(path: Path, *, allow_empty: bool = False) -> dict[str, np.ndarray]:
    """The columns of a ``benchmark.csv`` file, checked (header, types, ranges, increasing
    timesteps, at least one row unless ``allow_empty``); a one-line UserError if anything is
    off."""
    path = Path(path)
    text = read_text(path)  # the run directory's reader layer: a regular file, bounded
    lines = text.split("\n")
    if tuple(c.strip() for c in lines[0].split(",")) != BENCHMARK_COLUMNS:
        raise UserError(f"{path} is corrupt (header is not {','.join(BENCHMARK_COLUMNS)})")
    if lines[-1] != "":
        raise UserError(f"{path} is corrupt (truncated last line)")
    body = lines[1:-1]
    if not body and not allow_empty:
        raise UserError(f"{path} has no evaluation rows")
    n = len(BENCHMARK_COLUMNS)
    table = np.empty((len(body), n))
    for i, line in enumerate(body):
        cells = line.split(",")
        try:
            if len(cells) != n:
                raise ValueError
            table[i] = [float(c) if c.strip() else math.nan for c in cells]
        except ValueError:
            raise UserError(f"{path} is corrupt (line {i + 2})") from None
    cols: dict[str, np.ndarray] = {}
    for j, name in enumerate(BENCHMARK_COLUMNS):
        col = table[:, j]
        if name in _INT_COLUMNS:
            if not (np.isfinite(col).all() and (col == np.round(col)).all() and (col > 0).all()):
                raise UserError(f"{path} is corrupt ({name} must be positive integers)")
            cols[name] = col.astype(np.int64)
        else:
            ok = np.isnan(col) | ((col >= 0.0) & (col <= 1.0))
            if name not in _OPTIONAL_COLUMNS:
                ok &= ~np.isnan(col)
            if not ok.all():
                raise UserError(f"{path} is corrupt ({name} must be in [0, 1])")
            cols[name] = col
    if (np.diff(cols["timestep"]) <= 0).any():
        raise UserError(f"{path} is corrupt (timesteps do not increase)")
    return cols


def read_coverage(path: Path, *, n_sensors: int) -> np.ndarray:
    """``counts`` of a ``coverage.npz`` file: (2, n_sensors) int64, non-negative."""
    path = Path(path)
    # the run directory's reader layer: header, dtype, shape and sign checked (COVERAGE_SPEC)
    return read_npz(path, COVERAGE_SPEC, dims={"sensors": n_sensors})["counts"]


def read_run(path: Path) -> RunData:
    """Read and cross-check one finished run directory (a UserError naming the problem if it
    is not finished or its contract files are missing, corrupt or disagree)."""
    rd = RunDir(Path(path))
    cfg, body = rd.config(), rd.body()
    summary = rd.summary()
    if summary.get("finished") is not True:
        raise UserError(f"{rd.path} has not finished (resume it by re-running the command)")
    t_end = summary.get("timesteps")
    if not isinstance(t_end, int) or isinstance(t_end, bool) or t_end < 1:
        raise UserError(f"{rd.path}/summary.json: 'timesteps' must be a positive integer")
    # a run on a body without target sets has no evaluation rows
    # (mjgoals.benchmark.choose.has_benchmark); an upper-body run made before its v2 sets
    # existed has none either
    benchmarked = has_benchmark(cfg.body)
    planar = body.name == "planar"
    bench = read_benchmark(rd.path / BENCHMARK, allow_empty=not planar)
    coverage = read_coverage(rd.path / COVERAGE, n_sensors=body.n_sensors)
    if not benchmarked and len(bench["timestep"]):
        raise UserError(f"{rd.path}/{BENCHMARK}: evaluation rows on the {body.name} body")
    has_rows = len(bench["timestep"]) > 0
    if has_rows and int(bench["timestep"][-1]) != t_end:
        raise UserError(
            f"{rd.path}/{BENCHMARK} ends at timestep {int(bench['timestep'][-1])}, the run at "
            f"{t_end} (summary.json)"
        )
    # summary.json repeats the last success rate and the covered counts: they must agree
    last = summary.get("benchmark_success")
    if last is not None and not has_rows:
        raise UserError(f"{rd.path}: summary.json has a benchmark_success on the {body.name} body")
    if last is not None and not (
        isinstance(last, int | float)
        and math.isclose(float(last), float(bench["success_rate"][-1]), abs_tol=1e-12)
    ):
        raise UserError(
            f"{rd.path}: summary.json benchmark_success {last!r} disagrees with the last row "
            f"of {BENCHMARK} ({float(bench['success_rate'][-1])!r})"
        )
    cov = summary.get("coverage")
    if isinstance(cov, dict):
        for i, hand in enumerate(("left", "right")):
            n = int((coverage[i] > 0).sum())
            if hand in cov and cov[hand] != n:
                raise UserError(
                    f"{rd.path}: summary.json coverage.{hand} = {cov[hand]!r} disagrees with "
                    f"{COVERAGE} ({n} sensors covered)"
                )
    agent = summary.get("agent", cfg.agent.name)
    if agent != cfg.agent.name:
        raise UserError(
            f"{rd.path}: summary.json agent {agent!r} disagrees with config.toml "
            f"agent.name {cfg.agent.name!r}"
        )
    return RunData(
        rd.path, cfg, cfg.agent.name, int(cfg.run.seed), t_end, bench, coverage, summary, body
    )


def coverage_from_run(run_dir: str | Path, *, source: str = "auto") -> dict[str, np.ndarray]:
    """Coverage of a run directory: {"left": (n_sensors,) bool, "right": (n_sensors,) bool}.

    source ``"coverage"``: the run's ``coverage.npz`` (every body step of learning,
    docs/rundir.md). ``"matches"``: the postures of ``matches.npz``, i.e. only the touches
    that matched the selected goal, a lower bound on coverage during learning. ``"auto"``:
    the first if present, else the second. The run's body (``RunDir.body``) and touch
    parameters (``config.toml``) are used.
    """
    if source not in ("auto", "coverage", "matches"):
        raise ValueError(f"unknown coverage source {source!r}; expected auto|coverage|matches")
    rd = RunDir(Path(run_dir))
    cfg, body = rd.config(), rd.body()
    if source == "coverage" or (source == "auto" and rd.has(COVERAGE)):
        if not rd.has(COVERAGE):
            raise UserError(f"{rd.path}: missing {COVERAGE}")
        counts = rd.coverage()  # checked against the format (docs/rundir.md)
        return {h: counts[i] > 0 for i, h in enumerate(HANDS)}
    m = rd.matches()
    tm = body.touch_model(dataclasses.replace(cfg.touch, model="gaussian"))
    postures = m["posture"].reshape(-1, len(body.joint_names))
    return coverage_from_stream(postures, touch_model=tm, body=body)
