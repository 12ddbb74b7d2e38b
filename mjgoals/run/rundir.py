"""The run directory: what a run writes, and a reader for figures, videos and sweeps.

Layout (``N`` goals, 30 sensors, ``M`` match events, ``S`` snapshots)::

    DIR/config.toml       the resolved config (mjgoals.config.to_toml)
    DIR/meta.json         seed, mode, package versions, command line, start time
    DIR/trials.csv        one row per trial (TRIAL_COLUMNS), comma separated, with a header
    DIR/matches.npz       one record per match event (MATCH_ARRAYS)
    DIR/snapshots.npz     the learnt state every ``run.snapshot_every`` trials (SNAPSHOT_ARRAYS)
    DIR/random_touch.npz  random-behaviour runs only (RANDOM_TOUCH_ARRAYS)
    DIR/summary.json      SUMMARY_KEYS; ``finished`` is false while a run is interrupted
    DIR/checkpoint.pkl    the full state, for ``mjgoals run --resume DIR``

Timesteps count from 1. A trial is ``reset_window`` rest steps then at most ``goal_window``
active steps; ``duration = end_timestep - start_timestep + 1``. Goal -1 means no goal was
selectable (nothing discovered yet). Every file is written atomically (temp file, then rename).
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mjgoals.config import Config, ConfigError, from_dict, read_toml
from mjgoals.errors import UserError

TRIAL_COLUMNS = (
    "trial",  # 0-based trial index
    "start_timestep",  # first timestep of the trial (its reset window)
    "end_timestep",  # timestep at which the trial ended
    "goal",  # selected goal, -1 if none
    "matched",  # 1 if the goal was matched
    "duration",  # end - start + 1 = reset_window + active steps
    "psi",  # competence of the goal after this trial's update (nan if no goal)
    "xi",  # competence improvement of the goal after this trial's update (nan if no goal)
    "som_change",  # Frobenius norm of the SOM weight change during this trial
    "readout_change",  # Frobenius norm of the readout weight change during this trial
)

MATCH_ARRAYS = {
    "timestep": "(M,) int64, timestep of the match",
    "trial": "(M,) int64",
    "goal": "(M,) int64",
    "touch": "(M, 30) float64, touch activations of the body step that produced the match",
    "posture": "(M, 6) float64, joint angles (rad) of that body step",
    "chain": "(M, 8, 2) float64, body points L hand .. L shoulder, R shoulder .. R hand",
    "psi": "(M, N) float64, competence of every goal before this trial's update",
}

SNAPSHOT_ARRAYS = {
    "trial": "(S,) int64, trials completed at the snapshot",
    "timestep": "(S,) int64",
    "som_weights": "(S, N, rows*cols) float32, SOM prototypes (retina rows major)",
    "targets": "(S, N, 6) float64, goal postures (rad, before clipping); nan = none yet",
    "psi": "(S, N) float64",
    "xi": "(S, N) float64",
    "discovered": "(S, N) bool",
    "match_mean": "(S, N) float64",
}

RANDOM_TOUCH_ARRAYS = {
    "steps": "() int64, active steps of random motor behaviour",
    "touched_steps": "() int64, steps with any touch > 0",
    "touch_sum": "(30,) float64, summed activation over all steps",
    "touch_sum_when_touched": "(30,) float64, summed activation over touched steps",
    "touched_count": "(30,) int64, steps in which each sensor's activation > 0.1",
}

SUMMARY_KEYS = (
    "seed",
    "mode",
    "finished",
    "trials",
    "timesteps",
    "wall_seconds",
    "timesteps_per_second",
    "competence",
    "goals_discovered",
    "goals_competent",
    "converged",
    "converged_trial",
    "converged_timestep",
    "first_converged_timestep",
    "stopped_early",
)

COMPETENT = 0.9  # a goal is competent when psi >= 0.9; converged = all goals competent


# ----------------------------------------------------------------------------- writing
def atomic_write(path: Path, write: Callable[[Any], None], mode: str = "w") -> None:
    """Write ``path`` through ``write(fileobj)`` into a temp file, then rename it in place."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as fh:
            write(fh)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json(path: Path, data: dict) -> None:
    atomic_write(path, lambda fh: json.dump(data, fh, indent=2, default=_json_default))


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    atomic_write(path, lambda fh: np.savez(fh, **arrays), mode="wb")


def write_csv(path: Path, columns: tuple[str, ...], rows: np.ndarray) -> None:
    """``rows`` (n, len(columns)) float array; integer-valued columns are written as ints."""

    def w(fh):
        fh.write(",".join(columns) + "\n")
        for row in rows:
            fh.write(",".join(_fmt(v) for v in row) + "\n")

    atomic_write(path, w)


def write_table(path: Path, header: list[str] | tuple[str, ...], rows) -> None:
    """Atomic comma-separated table with a header: any values, numbers formatted as in
    :func:`write_csv` (nan/inf spelled out, integer-valued numbers as ints), None as empty and
    anything else through ``str``."""

    def w(fh):
        fh.write(",".join(str(h) for h in header) + "\n")
        for row in rows:
            fh.write(",".join(_cell(v) for v in row) + "\n")

    atomic_write(path, w)


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool | np.bool_):
        return str(int(v))
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        if np.isinf(v):
            return "inf" if v > 0 else "-inf"
        return _fmt(float(v))
    text = str(v)
    if any(c in text for c in ',"\n'):
        return '"' + text.replace('"', '""') + '"'
    return text


def _fmt(v: float) -> str:
    if np.isnan(v):
        return "nan"
    if float(v).is_integer() and abs(v) < 2**53:
        return str(int(v))
    return f"{v:.6g}"


def _json_default(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))


# ----------------------------------------------------------------------------- reading
@dataclass
class RunDir:
    """Read access to a run directory; every missing or corrupt part is a one-line UserError."""

    path: Path

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        if not self.path.exists():
            raise UserError(f"run directory not found: {self.path}")
        if not self.path.is_dir():
            raise UserError(f"not a directory: {self.path}")
        if not (self.path / "config.toml").is_file():
            raise UserError(f"{self.path} is not an mjgoals run directory (no config.toml)")

    def _file(self, name: str) -> Path:
        p = self.path / name
        if not p.is_file():
            raise UserError(f"{self.path}: missing {name} (incomplete run directory?)")
        return p

    def has(self, name: str) -> bool:
        return (self.path / name).is_file()

    def config(self) -> Config:
        try:
            return from_dict(read_toml(self._file("config.toml")))
        except ConfigError as exc:
            raise UserError(f"{self.path}/config.toml: {exc}") from None

    def _json(self, name: str) -> dict:
        try:
            return json.loads(self._file(name).read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise UserError(f"{self.path}/{name} is corrupt ({exc})") from None

    def meta(self) -> dict:
        return self._json("meta.json")

    def summary(self) -> dict:
        return self._json("summary.json")

    def _npz(self, name: str, keys: dict) -> dict[str, np.ndarray]:
        p = self._file(name)
        try:
            with np.load(p) as z:
                data = {k: z[k] for k in z.files}
        except Exception as exc:  # zipfile / pickle / value errors: all mean corrupt
            raise UserError(f"{self.path}/{name} is corrupt ({type(exc).__name__})") from None
        missing = [k for k in keys if k not in data]
        if missing:
            raise UserError(f"{self.path}/{name} lacks arrays: {', '.join(missing)}")
        return data

    def matches(self) -> dict[str, np.ndarray]:
        return self._npz("matches.npz", MATCH_ARRAYS)

    def snapshots(self) -> dict[str, np.ndarray]:
        return self._npz("snapshots.npz", SNAPSHOT_ARRAYS)

    def random_touch(self) -> dict[str, np.ndarray]:
        return self._npz("random_touch.npz", RANDOM_TOUCH_ARRAYS)

    def trials(self) -> dict[str, np.ndarray]:
        """Columns of trials.csv as arrays (int64 for integer columns, float64 otherwise)."""
        p = self._file("trials.csv")
        try:
            with p.open() as fh:
                header = fh.readline().strip().split(",")
                has_rows = any(line.strip() for line in fh)
            if tuple(header) != TRIAL_COLUMNS:
                raise ValueError("unexpected header")
            table = (
                np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)
                if has_rows
                else np.zeros((0, len(TRIAL_COLUMNS)))
            )
        except (ValueError, OSError) as exc:
            raise UserError(f"{self.path}/trials.csv is corrupt ({exc})") from None
        if table.size == 0:
            table = np.zeros((0, len(TRIAL_COLUMNS)))
        out = {}
        for i, name in enumerate(TRIAL_COLUMNS):
            col = table[:, i]
            floats = ("psi", "xi", "som_change", "readout_change")
            out[name] = col if name in floats else col.astype(np.int64)
        return out
