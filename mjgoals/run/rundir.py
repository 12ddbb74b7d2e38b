"""The run directory: every file name, how each is written, and how each is read back.

This module is the one contract between running and analysis. The schema (every file, its
columns or arrays, dtypes and units) is ``docs/rundir.md``; :data:`FORMAT_VERSION` is written
into the marker file ``mjgoals.json`` and into ``meta.json``.

Layout (``N`` goals, 30 sensors, ``M`` match events, ``S`` snapshots)::

    DIR/mjgoals.json      marker: {"kind": "run", "format_version": ...}; written first
    DIR/.lock             advisory lock of the process writing DIR (mjgoals.run.lock)
    DIR/config.toml       the resolved config (mjgoals.config.to_toml)
    DIR/meta.json         seed, mode, package versions, command line, start time, resumes
    DIR/checkpoint.json   the run state (JSON) - names its arrays file
    DIR/checkpoint-G.npz  the run state's arrays (generation G; loaded with allow_pickle=False)
    DIR/trials.csv        derived: one row per trial (TRIAL_COLUMNS)
    DIR/matches.npz       derived: one record per match event (MATCH_ARRAYS)
    DIR/snapshots.npz     derived: the learnt state every ``run.snapshot_every`` trials
    DIR/random_touch.npz  derived, random-behaviour runs only (RANDOM_TOUCH_ARRAYS)
    DIR/summary.json      derived: SUMMARY_KEYS; ``finished`` is false while interrupted

The derived files are a pure function of the checkpoint, so ``mjgoals run --resume DIR``
regenerates them byte for byte. Timesteps count from 1. A trial is ``reset_window`` rest steps
then at most ``goal_window`` active steps; ``duration = end_timestep - start_timestep + 1``.
Goal -1 means no goal was selectable. Every file is written atomically (temp file, then
rename) with the permissions the umask allows; nothing in a run directory is ever unpickled.

What is ours (docs/rundir.md, "What is ours"): inside a run or sweep directory nothing is
followed that is a symbolic link and nothing opened that is not a regular file or a directory
(:func:`output_dir`, :func:`atomic_output`, the lock); only temp files this module made
(:func:`is_temp_name`) are ever cleaned, and ``--force`` replaces only a directory whose every
entry the format names (:func:`foreign_entries`).
"""

from __future__ import annotations

import contextlib
import errno
import io
import json
import math
import os
import re
import secrets
import shutil
import stat
import tomllib
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mjgoals.agents import PAPER_AGENTS
from mjgoals.config import Config, ConfigError, from_dict, to_dict
from mjgoals.errors import UserError

#: version of the run-directory layout and of every file in it (docs/rundir.md)
FORMAT_VERSION = 5
#: the oldest format whose run directories are still read (4: no body recorded, the planar body)
OLDEST_READ_VERSION = 4

# ---- every file name of a run directory
MARKER = "mjgoals.json"
LOCK = ".lock"
CONFIG = "config.toml"
META = "meta.json"
CHECKPOINT = "checkpoint.json"
CHECKPOINT_ARRAYS = "checkpoint-{generation}.npz"
TRIALS = "trials.csv"
MATCHES = "matches.npz"
SNAPSHOTS = "snapshots.npz"
RANDOM_TOUCH = "random_touch.npz"
SUMMARY = "summary.json"
BENCHMARK = "benchmark.csv"  # the self-touch benchmark along learning (docs/rundir.md)
COVERAGE = "coverage.npz"  # counts (2, n_sensors) int64: steps each hand touched each sensor
LEGACY_PICKLE = "checkpoint.pkl"  # mjgoals < format 3: recognised, never loaded
FIGURES = "figures"  # mjgoals figures DIR writes here
RANDOM_RUN = "figures/random_run"  # the random-behaviour reference made by mjgoals figures
VIDEOS = "videos"
REPORT_FILES = ("report.md", "report.json", "report.html")  # mjgoals report, figures, video
#: what ``mjgoals compare`` adds to its sweep directory (mjgoals.compare.aggregate)
COMPARE_FILES = (
    "compare.json",
    "compare.csv",
    "compare.md",
    "success_vs_timesteps.png",
    "coverage.png",
    "factorial.json",  # the factorial arms (mjgoals.compare.plan.FACTORIAL_JSON)
    "factorial.png",  # their figure (mjgoals.compare.factorial.FIG_FACTORIAL)
    "tune.json",  # mjgoals tune (mjgoals.compare.tune.TUNE_JSON, TUNE_MD)
    "tune.md",
)
#: the files of a sweep directory (mjgoals.sweep.plan: SPEC, SWEEP_JSON) and its runs folder
SWEEP_FILES = (MARKER, LOCK, "sweep_spec.json", "sweep.json", *REPORT_FILES, *COMPARE_FILES)
SWEEP_RUNS = "runs"
#: every file name a run directory may hold, besides checkpoint-G.npz and evaluation files
RUN_FILES = (
    MARKER,
    LOCK,
    CONFIG,
    META,
    CHECKPOINT,
    TRIALS,
    MATCHES,
    SNAPSHOTS,
    RANDOM_TOUCH,
    SUMMARY,
    BENCHMARK,
    COVERAGE,
    LEGACY_PICKLE,
    *REPORT_FILES,
)
FIGURE_SUFFIXES = (".png", ".csv", ".json", ".html")  # what figures/ holds (and random_run/)
VIDEO_SUFFIXES = (".mp4", ".json")  # what videos/ holds
#: the files regenerated from the checkpoint (``random_touch.npz`` only in random runs)
DERIVED = (TRIALS, MATCHES, SNAPSHOTS, RANDOM_TOUCH, BENCHMARK, COVERAGE, SUMMARY)
_CHECKPOINT_ARRAYS_RE = re.compile(r"^checkpoint-(\d+)\.npz$")
_EVALUATION_RE = re.compile(r"^evaluation(-[A-Za-z0-9_]+)?\.(csv|json)$")  # mjgoals evaluate
#: a recall evaluation's file (mjgoals.run.evaluate.recall_label)
_RECALL_RE = re.compile(r"^recall-[A-Za-z0-9_.-]+-k[0-9]+(-[A-Za-z0-9_.-]+)?\.json$")
TEMP_PREFIX = ".mjgoals-tmp-"  # atomic_output's temp files: TEMP_PREFIX + 12 hex + "-" + name
_TEMP_RE = re.compile(r"^\.mjgoals-tmp-[0-9a-f]{12}-.+$")

BENCHMARK_COLUMNS = (
    "timestep",  # the agent's timestep at the evaluation
    "success_rate",  # fraction of the benchmark's targets reached (0-1)
    "reached_any_rate",  # fraction matched at any step of the recall
    "n_targets",
    "success_left",  # success rate over the targets of each hand (BenchmarkResult.by_hand)
    "success_right",
)


#: the declared type of each BENCHMARK_COLUMNS column (docs/rundir.md, "CSV files")
BENCHMARK_TYPES = ("int", "float", "float", "int", "float", "float")


def benchmark_csv_bytes(rows) -> bytes:
    """benchmark.csv of ``rows`` (tuples of BENCHMARK_COLUMNS) against BENCHMARK_TYPES:
    integers as integers, the rates repr-exact (``repr(float)``: reading them back gives the
    same floats), NaN (a hand without targets) as ``NaN``."""
    table = np.array(rows, dtype=np.float64).reshape(-1, len(BENCHMARK_COLUMNS))
    return csv_bytes(BENCHMARK_COLUMNS, table, types=BENCHMARK_TYPES)


TRIAL_COLUMNS = (
    "trial",  # 0-based trial index
    "start_timestep",  # first timestep of the trial (its reset window)
    "end_timestep",  # timestep at which the trial ended
    "goal",  # selected goal, -1 if none
    "matched",  # 1 if the goal was matched
    "duration",  # end - start + 1 = reset_window + active steps
    "psi",  # competence of the goal after this trial's update (empty = NaN if no goal)
    "xi",  # competence improvement of the goal after this trial's update (empty if no goal)
    "som_change",  # Frobenius norm of the SOM weight change during this trial
    "readout_change",  # Frobenius norm of the readout weight change during this trial
)
FLOAT_TRIAL_COLUMNS = ("psi", "xi", "som_change", "readout_change")
#: the declared type of each TRIAL_COLUMNS column (docs/rundir.md, "CSV files")
TRIAL_TYPES = tuple("float" if c in FLOAT_TRIAL_COLUMNS else "int" for c in TRIAL_COLUMNS)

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


# ----------------------------------------------------------------------------- writing
def current_umask() -> int:
    """The process umask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def os_error(path: Path | str, exc: OSError, verb: str = "write") -> UserError:
    """A one-line UserError for an OSError on ``path`` (disk full, read-only, too large ...)."""
    why = exc.strerror or str(exc) or type(exc).__name__
    return UserError(f"cannot {verb} {path}: {why}")


def entry_kind(path: Path | str) -> str | None:
    """What ``path`` itself is, not following a symbolic link: ``"file"`` (regular),
    ``"dir"``, ``"symlink"``, ``"fifo"``, ``"socket"``, ``"device"``, or None if absent."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise os_error(path, exc, "inspect") from None
    if stat.S_ISREG(mode):
        return "file"
    if stat.S_ISDIR(mode):
        return "dir"
    if stat.S_ISLNK(mode):
        return "symlink"
    if stat.S_ISFIFO(mode):
        return "fifo"
    return "socket" if stat.S_ISSOCK(mode) else "device"


def symlink_refused(path: Path | str) -> UserError:
    """The one-line refusal of a symbolic link met inside a run or sweep directory."""
    return UserError(
        f"{path} is a symbolic link: mjgoals never follows one inside a run or sweep "
        "directory (remove the link, or use another directory)"
    )


def _check_target(path: Path) -> None:
    """Refuse to replace ``path`` unless it is absent or a regular file (one line)."""
    kind = entry_kind(path)
    if kind == "symlink":
        raise symlink_refused(path)
    if kind not in (None, "file"):
        raise UserError(
            f"{path} is not a regular file (a {kind}): mjgoals replaces only its own files"
        )


def output_dir(root: Path | str, *names: str, create: bool = True) -> Path:
    """``root / names...``, a directory the project writes into inside the run or sweep
    directory ``root`` (``figures``, ``videos``, ``figures/random_run``, ``runs`` ...): each
    component made if missing (``create``; else only checked where it exists), and each a real
    directory, never a symbolic link; otherwise a one-line UserError naming it. ``root``
    itself is the user's and is taken as given."""
    p = Path(root)
    for name in names:
        p = p / name
        kind = entry_kind(p)
        if kind is None and create:
            try:
                os.mkdir(p)
            except FileExistsError:
                pass
            except OSError as exc:
                raise os_error(p, exc, "create") from None
            kind = entry_kind(p)
        if kind == "symlink":
            raise symlink_refused(p)
        if kind not in (None, "dir"):
            raise UserError(f"{p} exists and is not a directory (a {kind})")
    return p


def is_temp_name(name: str) -> bool:
    """Whether ``name`` is the name of a temp file :func:`atomic_output` makes:
    ``.mjgoals-tmp-`` + 12 random hex digits + ``-`` + the target's name."""
    return bool(_TEMP_RE.match(name))


def _make_temp(path: Path) -> Path:
    """Create (exclusively, never through a link) an empty temp file for ``path`` beside it,
    with the permissions the umask allows."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC
    for _ in range(100):
        tmp = path.parent / f"{TEMP_PREFIX}{secrets.token_hex(6)}-{path.name}"
        try:
            fd = os.open(tmp, flags, 0o600)
        except FileExistsError:
            continue
        except OSError as exc:
            raise os_error(path, exc) from None
        try:
            os.fchmod(fd, 0o666 & ~current_umask())
        except OSError as exc:
            os.close(fd)
            _unlink_quietly(tmp)
            raise os_error(path, exc) from None
        os.close(fd)
        return tmp
    raise UserError(f"cannot write {path}: no free temp file name beside it")


@contextlib.contextmanager
def atomic_output(path: Path | str) -> Iterator[Path]:
    """Yield a temp path beside ``path`` (ending in ``path``'s name, so with its suffix) for a
    writer that wants a file name (e.g. an mp4 encoder); on success it is renamed onto
    ``path`` with umask permissions, on any failure it is removed and ``path`` is left as it
    was. ``path`` must be absent or a regular file: a symbolic link, a FIFO or a directory
    there is refused (one line), before the write and again before the rename. OSErrors
    become UserErrors."""
    path = Path(path)
    _check_target(path)
    tmp = _make_temp(path)
    try:
        yield tmp
        _check_target(path)
        os.replace(tmp, path)
    except OSError as exc:
        _unlink_quietly(tmp)
        raise os_error(path, exc) from None
    except BaseException:
        _unlink_quietly(tmp)
        raise


def _unlink_quietly(p: Path) -> None:
    with contextlib.suppress(OSError):
        os.unlink(p)


def atomic_write(path: Path | str, write: Callable[[Any], None], mode: str = "w") -> None:
    """Write ``path`` through ``write(fileobj)`` (text mode ``"w"``, UTF-8, or ``"wb"``) into a
    temp file, then rename it in place: a reader sees the old file or the new one, never a part.
    An OSError (disk full, read-only, ``ulimit -f``) is a one-line UserError naming ``path``."""
    with atomic_output(path) as tmp:
        if mode == "wb":
            with open(tmp, "wb") as fh:
                write(fh)
        else:
            with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
                write(fh)


def atomic_write_bytes(path: Path | str, data: bytes) -> None:
    atomic_write(path, lambda fh: fh.write(data), mode="wb")


def json_safe(data: Any) -> Any:
    """``data`` with numpy scalars/arrays as Python values and NaN/inf floats as None, so that
    the JSON written is standard (``allow_nan=False``)."""
    if isinstance(data, dict):
        return {str(k): json_safe(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [json_safe(v) for v in data]
    if isinstance(data, np.ndarray):
        return json_safe(data.tolist())
    if isinstance(data, bool | np.bool_):
        return bool(data)
    if isinstance(data, int | np.integer):
        return int(data)
    if isinstance(data, float | np.floating):
        f = float(data)
        return f if math.isfinite(f) else None
    if data is None or isinstance(data, str):
        return data
    if isinstance(data, Path):
        return str(data)
    raise TypeError(f"not JSON data: {type(data).__name__}")


def json_bytes(data: Any) -> bytes:
    return (json.dumps(json_safe(data), indent=2, allow_nan=False) + "\n").encode()


def write_json(path: Path | str, data: Any) -> None:
    atomic_write_bytes(path, json_bytes(data))


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An ``.npz`` (uncompressed) of ``arrays``, byte-identical for identical arrays: fixed zip
    timestamps, no pickled objects (object arrays are refused)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name, value in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.external_attr = 0o644 << 16
            with zf.open(info, "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asanyarray(value), allow_pickle=False)
    return buf.getvalue()


def write_npz(path: Path | str, arrays: dict[str, np.ndarray]) -> None:
    atomic_write_bytes(path, npz_bytes(arrays))


# CSV files are written against a declared schema: every column is "int", "float" or "str".
# An int cell is the integer; a float cell is ``repr`` of the float (the shortest text that
# reads back as the same float, so integral values keep their ".0"), NaN is ``NaN`` and the
# infinities ``inf`` / ``-inf``; a missing value (None) is ``NaN`` in a float column and an
# empty field in the others. pandas
# (``read_csv``) reads every float column as float64 and polars (``read_csv``) as Float64
# whatever its values, all-NaN and all-integral columns included (docs/rundir.md).
COLUMN_TYPES = ("int", "float", "str")


def float_text(v: float) -> str:
    """A float cell: ``repr`` (round-trip exact), ``NaN`` for NaN, ``inf`` / ``-inf``."""
    return "NaN" if v != v else repr(float(v))


def _check_types(n: int, types) -> tuple[str, ...]:
    types = tuple(types)
    if len(types) != n or any(t not in COLUMN_TYPES for t in types):
        raise ValueError(f"types must be {n} of {COLUMN_TYPES}, got {types}")
    return types


def csv_bytes(
    columns: tuple[str, ...] | list[str], rows: np.ndarray, *, types: tuple[str, ...]
) -> bytes:
    """``rows`` (n, len(columns)) numeric array as CSV text against ``types`` ("int" or
    "float" per column): int columns as integers (a ValueError if a value is not one),
    float columns as :func:`float_text`."""
    types = _check_types(len(columns), types)
    rows = np.asarray(rows, dtype=np.float64).reshape(-1, len(columns))
    cells = []
    for j, kind in enumerate(types):
        col = rows[:, j]
        if kind == "int":
            if not bool(np.all(np.isfinite(col) & (col == np.round(col)) & (np.abs(col) < 2**53))):
                raise ValueError(f"column {columns[j]!r} is declared int but holds non-integers")
            cells.append([str(v) for v in col.astype(np.int64).tolist()])
        elif kind == "float":
            cells.append(["NaN" if v != v else repr(v) for v in col.tolist()])
        else:
            raise ValueError(f"column {columns[j]!r}: csv_bytes writes numbers only")
    lines = [",".join(columns)]
    lines.extend(",".join(row) for row in zip(*cells, strict=True))
    return ("\n".join(lines) + "\n").encode()


def write_csv(
    path: Path | str, columns: tuple[str, ...], rows: np.ndarray, *, types: tuple[str, ...]
) -> None:
    atomic_write_bytes(path, csv_bytes(columns, rows, types=types))


def infer_types(rows) -> tuple[str, ...]:
    """Column types of ``rows`` from the types of their values (never from the values):
    a numeric array's dtype; else per column: bools and integers "int", floats (with or
    without integers) "float", anything else "str"; None does not count, an all-None column
    is "float"."""
    if isinstance(rows, np.ndarray) and rows.ndim == 2:
        kind = "int" if rows.dtype.kind in "biu" else "float" if rows.dtype.kind == "f" else "str"
        return (kind,) * rows.shape[1]
    kinds: list[set[str]] = []
    for row in rows:
        if not kinds:
            kinds = [set() for _ in row]
        for j, v in enumerate(row):
            if v is None:
                continue
            if isinstance(v, bool | np.bool_ | int | np.integer):
                kinds[j].add("int")
            elif isinstance(v, float | np.floating):
                kinds[j].add("float")
            else:
                kinds[j].add("str")
    return tuple(
        "str" if "str" in k else "float" if "float" in k or not k else "int" for k in kinds
    )


def write_table(
    path: Path | str,
    header: list[str] | tuple[str, ...],
    rows,
    *,
    types: tuple[str, ...] | list[str] | None = None,
) -> None:
    """Atomic comma-separated table with a header, each column written as its declared type
    (``types``: "int" | "float" | "str" per column; None: :func:`infer_types` of ``rows``):
    ints as integers, floats repr-exact (:func:`float_text`: integral values keep ".0", NaN
    is ``NaN``), None as ``NaN`` in a float column and as an empty field in the others, text
    quoted where it holds a comma, quote or newline.
    A value that is not of its column's type is a ValueError."""
    rows = rows if isinstance(rows, np.ndarray) else list(rows)
    if types is None:  # inferred; a table without rows has no types to infer (nor needs any)
        types = infer_types(rows) if len(rows) else ("float",) * len(header)
    kinds = _check_types(len(header), types)

    def w(fh):
        fh.write(",".join(_text_cell(str(h)) for h in header) + "\n")
        for row in rows:
            fh.write(",".join(_cell(v, k) for v, k in zip(row, kinds, strict=True)) + "\n")

    atomic_write(path, w)


def _text_cell(text: str) -> str:
    if any(c in text for c in ',"\n\r'):
        return '"' + text.replace('"', '""') + '"'
    return text


def _cell(v: Any, kind: str) -> str:
    if v is None:  # missing: NaN in a float column (so that it reads as float everywhere)
        return "NaN" if kind == "float" else ""
    if kind == "str":
        return _text_cell(str(v))
    if isinstance(v, bool | np.bool_):
        v = int(v)
    if kind == "int":
        if isinstance(v, int | np.integer):
            return str(int(v))
        if isinstance(v, float | np.floating) and float(v).is_integer() and abs(v) < 2**53:
            return str(int(v))
        raise ValueError(f"{v!r} in a column declared int")
    if isinstance(v, int | np.integer | float | np.floating):
        return float_text(float(v))
    raise ValueError(f"{v!r} in a column declared float")


# ----------------------------------------------------------------------------- the directory
def write_marker(path: Path, kind: str) -> None:
    """Mark ``path`` as an mjgoals ``run`` or ``sweep`` directory (``--force`` replaces only
    such directories)."""
    write_json(path / MARKER, {"kind": kind, "format_version": FORMAT_VERSION})


def marker_kind(path: Path) -> str | None:
    """``"run"`` / ``"sweep"`` if ``path`` holds a readable marker, else None (a marker that
    is not a regular file is a one-line UserError: :func:`read_regular`)."""
    data = _json_or_none(Path(path) / MARKER)
    kind = data.get("kind") if data is not None else None
    return kind if kind in ("run", "sweep") else None


def _entries(path: Path) -> list[os.DirEntry]:
    try:
        with os.scandir(path) as it:
            return sorted(it, key=lambda e: e.name)
    except OSError as exc:
        raise os_error(path, exc, "read") from None


def _dirent_kind(e: os.DirEntry) -> str:
    if e.is_symlink():
        return "symlink"
    if e.is_dir(follow_symlinks=False):
        return "dir"
    if e.is_file(follow_symlinks=False):
        return "file"
    return entry_kind(e.path) or "file"  # a FIFO, socket or device (None: just removed)


def is_empty_dir(path: Path) -> bool:
    """A directory holding nothing, or only its lock file (``.lock``, which the lock itself
    checks) and temp files of :func:`atomic_output` (regular files named by
    :func:`is_temp_name`): what a killed process leaves before writing anything."""
    path = Path(path)
    if not path.is_dir():
        return False
    return all(
        e.name == LOCK or (is_temp_name(e.name) and _dirent_kind(e) == "file")
        for e in _entries(path)
    )


_MAX_NESTING = 3  # run directories inside a sweep's runs/ and a run's figures/random_run


def foreign_entries(path: Path, kind: str) -> list[str]:
    """What in ``path``, an mjgoals ``kind`` (``"run"`` / ``"sweep"``) directory, the format
    does not name (docs/rundir.md, "What is ours"): paths relative to ``path``, directories
    with a trailing ``/``, an entry of the wrong kind (a link, a FIFO ...) with its kind.
    Nested run directories (``runs/<name>/``, ``figures/random_run/``) are checked the same
    way; an empty list means every entry is the project's own."""
    out: list[str] = []
    _foreign(Path(path), kind, "", 0, out)
    return out


def _own_file(e: os.DirEntry, rel: str, out: list[str], ok: bool) -> None:
    k = _dirent_kind(e)
    if ok and k == "file":
        return
    out.append(rel + ("/" if k == "dir" else "" if k == "file" else f" ({k})"))


def _foreign(path: Path, kind: str, prefix: str, depth: int, out: list[str]) -> None:
    for e in _entries(path):
        rel = prefix + e.name
        k = _dirent_kind(e)
        if e.name == LOCK and k != "dir":  # whatever it is, the lock refuses a non-file
            continue
        if kind in ("run", "sweep") and k == "dir" and e.name == FIGURES:
            _foreign_files(Path(e.path), FIGURE_SUFFIXES, rel + "/", depth, out, nested=True)
        elif kind == "run" and k == "dir" and e.name == VIDEOS:
            _foreign_files(Path(e.path), VIDEO_SUFFIXES, rel + "/", depth, out, nested=False)
        elif kind == "sweep" and k == "dir" and e.name == SWEEP_RUNS:
            for r in _entries(Path(e.path)):
                _nested_run(r, f"{rel}/{r.name}", depth, out)
        else:
            names = RUN_FILES if kind == "run" else SWEEP_FILES
            known = e.name in names or is_temp_name(e.name)
            if kind == "run":
                known = known or bool(
                    _CHECKPOINT_ARRAYS_RE.match(e.name)
                    or _EVALUATION_RE.match(e.name)
                    or _RECALL_RE.match(e.name)
                )
            _own_file(e, rel, out, known)


def _foreign_files(path, suffixes, prefix, depth, out, *, nested: bool) -> None:
    """``figures/`` / ``videos/``: regular files with one of ``suffixes`` (and temp files);
    in ``figures/`` also the random-behaviour run directory ``random_run/``."""
    for e in _entries(path):
        if nested and e.name == Path(RANDOM_RUN).name and e.is_dir(follow_symlinks=False):
            _nested_run(e, prefix + e.name, depth, out)
            continue
        ok = e.name.endswith(suffixes) or is_temp_name(e.name)
        _own_file(e, prefix + e.name, out, ok)


def _nested_run(e: os.DirEntry, rel: str, depth: int, out: list[str]) -> None:
    """A run directory inside ours: empty, or a run directory (marker) of the project's
    own entries."""
    k = _dirent_kind(e)
    if k != "dir":
        out.append(rel + ("" if k == "file" else f" ({k})"))
        return
    p = Path(e.path)
    if is_empty_dir(p):
        return
    if depth >= _MAX_NESTING or marker_kind(p) != "run":
        out.append(rel + "/")
        return
    _foreign(p, "run", rel + "/", depth + 1, out)


def _listed(names: list[str], limit: int = 8) -> str:
    more = len(names) - limit
    return ", ".join(names[:limit]) + (f" and {more} more" if more > 0 else "")


def check_replaceable(path: Path, *, option: str = "--force") -> None:
    """Refuse to replace ``path`` unless it is absent, an empty directory (:func:`is_empty_dir`),
    or an mjgoals run or sweep directory (by its marker) every entry of which the format names
    (:func:`foreign_entries`); never ``/``, ``$HOME``, the current directory or one of its
    parents. A refusal is a one-line UserError (listing what is not ours)."""
    p = Path(path)
    if not p.exists():
        return
    if not p.is_dir():
        raise UserError(f"{option}: {p} exists and is not a directory")
    real = p.resolve()
    cwd = Path.cwd().resolve()
    home = Path.home().resolve()
    if real == Path(real.anchor) or real == home or cwd.is_relative_to(real):
        raise UserError(f"{option} refuses {p}: it is /, $HOME, the current directory or a parent")
    if home.is_relative_to(real):
        raise UserError(f"{option} refuses {p}: it holds $HOME")
    _check_ours(p, option)


def _check_ours(p: Path, option: str) -> None:
    if is_empty_dir(p):
        return
    kind = marker_kind(p)
    if kind is None:
        raise UserError(
            f"{option} refuses {p}: not an mjgoals run or sweep directory (no {MARKER}) "
            "and not empty"
        )
    foreign = foreign_entries(p, kind)
    if foreign:
        raise UserError(
            f"{option} refuses {p}: it holds what an mjgoals {kind} directory does not "
            f"({_listed(foreign)}); move that out, or choose another directory"
        )


def clear_dir(path: Path, *, keep: tuple[str, ...] = (LOCK,), option: str = "--force") -> None:
    """Delete everything in ``path`` except the names in ``keep``, after checking again (the
    directory may have changed since :func:`check_replaceable`, which the caller runs first)
    that every entry is the project's own; symbolic links are never followed."""
    path = Path(path)
    _check_ours(path, option)
    for entry in _entries(path):
        if entry.name in keep:
            continue
        try:
            if _dirent_kind(entry) == "dir":
                shutil.rmtree(entry.path)
            else:
                os.unlink(entry.path)
        except OSError as exc:
            raise os_error(entry.path, exc, "remove") from None


def clean_stale(path: Path) -> list[str]:
    """Remove temp files left by a killed process (regular files :func:`is_temp_name` names:
    never a directory, a link or a file merely named like a temp file), and checkpoint array
    files that ``checkpoint.json`` does not name. Call only while holding the directory's
    lock. Returns the names removed."""
    path = Path(path)
    current = checkpoint_arrays_name(path)
    removed = []
    for entry in _entries(path):
        name = entry.name
        if _dirent_kind(entry) != "file":
            continue
        stale = is_temp_name(name)
        if _CHECKPOINT_ARRAYS_RE.match(name) and current is not None and name != current:
            stale = True
        if stale:
            _unlink_quietly(Path(entry.path))
            removed.append(name)
    return removed


def checkpoint_info(path: Path) -> dict | None:
    """The parsed ``checkpoint.json`` (no arrays), or None if missing or unreadable (one that
    is not a regular file, or too large, is a one-line UserError: :func:`read_regular`)."""
    return _json_or_none(Path(path) / CHECKPOINT)


def checkpoint_arrays_name(path: Path) -> str | None:
    info = checkpoint_info(path)
    name = info.get("arrays") if info else None
    if isinstance(name, str) and _CHECKPOINT_ARRAYS_RE.match(name):
        return name
    return None


def read_summary(path: Path) -> dict | None:
    """``summary.json`` of a run directory, or None if missing, unreadable or not of the
    format (:func:`check_summary`); one that is not a regular file, or too large, is a
    one-line UserError (:func:`read_regular`)."""
    data = _json_or_none(Path(path) / SUMMARY)
    if data is None:
        return None
    try:
        check_summary(data, Path(path) / SUMMARY)
    except UserError:
        return None
    return data


def derived_names(random: bool) -> tuple[str, ...]:
    return tuple(n for n in DERIVED if random or n != RANDOM_TOUCH)


def _count_csv_rows(p: Path) -> int | None:
    try:
        data = _read_bytes(p, MAX_TEXT_BYTES)
    except OSError:
        return None
    if data is None or not data.endswith(b"\n"):
        return None
    return data.count(b"\n") - 1


def quick_check(path: Path, summary: dict) -> str | None:
    """A cheap consistency check of a finished run's derived files against its summary; the
    name of the first missing or inconsistent file, or None."""
    path = Path(path)
    agent = summary.get("agent")
    if isinstance(agent, str) and agent not in PAPER_AGENTS:  # mjgoals.run.agent_job's files
        for name in (BENCHMARK, COVERAGE, SUMMARY):
            if regular_file(path / name) is None:
                return name
        rows = _count_csv_rows(path / BENCHMARK)
        if rows is None or rows < 1:
            return BENCHMARK
        return None if _has_members(path / COVERAGE, COVERAGE_SPEC) else COVERAGE
    for name in derived_names(bool(summary.get("random"))):
        if regular_file(path / name) is None:
            return name
    if _count_csv_rows(path / TRIALS) != summary.get("trials"):
        return TRIALS
    for name, keys in ((MATCHES, MATCH_ARRAYS), (SNAPSHOTS, SNAPSHOT_ARRAYS)):
        if not _has_members(path / name, keys):
            return name
    return None


def _has_members(p: Path, keys) -> bool:
    """Whether the zip ``p`` names an ``.npy`` of every key (reads only the zip directory at
    the end: a truncated file fails here)."""
    try:
        with open_regular(p, max_bytes=MAX_NPZ_BYTES) as fh:
            if fh is None:
                return False
            with zipfile.ZipFile(fh) as zf:
                return {f"{k}.npy" for k in keys} <= set(zf.namelist())
    except (OSError, zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, EOFError):
        return False


def run_status(path: Path) -> str:
    """The state of a run directory, in one place for the runner, the sweeps and the CLI:

    ``absent`` (no directory, or an empty one), ``foreign`` (not empty and not an mjgoals run
    directory), ``new`` (started, but killed before its first checkpoint), ``interrupted``
    (a checkpoint to resume), ``finished``, or ``damaged`` (finished, but a derived file is
    missing or inconsistent: ``mjgoals run --resume`` repairs it).
    """
    p = Path(path)
    if not p.is_dir() or is_empty_dir(p):
        return "absent"
    if marker_kind(p) != "run":
        return "foreign"
    info = checkpoint_info(p)
    summary = read_summary(p)
    if summary is not None and summary.get("finished") is True:
        if quick_check(p, summary) is None:
            return "finished"
        return "damaged" if info is not None else "foreign"
    if info is None:
        return "new"
    return "damaged" if info.get("finished") is True else "interrupted"


def child_dir(root: Path, name: Any, *, what: str = "run name") -> Path:
    """``root / name`` for a ``name`` read from a file: a single plain path component that
    resolves inside ``root`` (no ``..``, no separators, not absolute); else a UserError.
    Neither ``root`` nor ``root / name`` may be a symbolic link (a one-line UserError)."""
    text = name if isinstance(name, str) else None
    ok = (
        text is not None
        and text not in ("", ".", "..")
        and "/" not in text
        and "\\" not in text
        and "\0" not in text
        and not Path(text).is_absolute()
    )
    if ok:
        candidate = Path(root) / text
        for p in (Path(root), candidate):
            if entry_kind(p) == "symlink":
                raise symlink_refused(p)
        ok = candidate.resolve().is_relative_to(Path(root).resolve())
    if not ok:
        raise UserError(f"{what} {name!r} does not name a directory inside {root}")
    return Path(root) / text


# ----------------------------------------------------------------------------- reading files
# Every file read from a run directory goes through the functions below (docs/rundir.md,
# "Reading a run directory"): it must be a regular file (``lstat``; a symlink, FIFO, device,
# socket or directory is refused, never followed or opened), its size is bounded before it is
# read, and its content is parsed and checked against the format (dtypes, shapes against the
# run's config, finite values) before anything uses it. Every failure is one UserError line
# naming the file.

#: the largest JSON file read from a run directory (checkpoint.json holds the config and the
#: physics state's text; summary.json and meta.json are a few kB)
MAX_JSON_BYTES = 64 * 2**20
#: the largest text file (config.toml, trials.csv, benchmark.csv, evaluation.csv)
MAX_TEXT_BYTES = 2 * 2**30
#: the largest .npz file, and the most its arrays may hold once read
MAX_NPZ_BYTES = 8 * 2**30
#: the largest .npy header inside an .npz (numpy's own default bound)
MAX_NPY_HEADER = 10_000
#: array dtype kinds a run directory may hold: bool, integers, floats, complex, text
_NPY_KINDS = "biufcSU"

_FILE_KINDS = (
    (stat.S_ISLNK, "a symbolic link"),
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _not_regular(path: Path, mode: int) -> UserError:
    kind = next((name for test, name in _FILE_KINDS if test(mode)), "not a regular file")
    return UserError(
        f"{path} is {kind}, not a regular file (refused: files in a run directory are "
        "never followed or opened unless they are regular files)"
    )


def _size_text(n: int) -> str:
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("kiB", 2**10)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} bytes"


def regular_file(path: Path | str) -> os.stat_result | None:
    """``lstat`` of ``path`` if it is a regular file, None if it does not exist; a one-line
    UserError if it is anything else (a symlink is refused, never followed)."""
    p = Path(path)
    try:
        st = os.lstat(p)
    except (FileNotFoundError, NotADirectoryError):
        return None
    except OSError as exc:
        raise os_error(p, exc, "read") from None
    if not stat.S_ISREG(st.st_mode):
        raise _not_regular(p, st.st_mode)
    return st


@contextlib.contextmanager
def open_regular(path: Path | str, *, max_bytes: int) -> Iterator[Any | None]:
    """Yield ``path`` opened for binary reading (None if it does not exist): a regular file of
    at most ``max_bytes``, opened with ``O_NOFOLLOW | O_NONBLOCK`` (a FIFO swapped in after the
    ``lstat`` neither blocks nor is read) and checked again on the open descriptor. A file of
    the wrong kind or size is a one-line UserError; OSErrors propagate."""
    p = Path(path)
    st = regular_file(p)
    if st is None:
        yield None
        return
    if st.st_size > max_bytes:
        raise UserError(
            f"{p} is {_size_text(st.st_size)}, more than the format allows for it "
            f"({_size_text(max_bytes)})"
        )
    flags = os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(p, flags)
    except FileNotFoundError:
        yield None
        return
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise _not_regular(p, stat.S_IFLNK) from None
        raise
    with os.fdopen(fd, "rb") as fh:
        now = os.fstat(fh.fileno())
        if not stat.S_ISREG(now.st_mode) or (now.st_dev, now.st_ino) != (st.st_dev, st.st_ino):
            raise UserError(f"{p} was replaced while it was opened (refused; try again)")
        yield fh


def _read_bytes(p: Path, max_bytes: int) -> bytes | None:
    with open_regular(p, max_bytes=max_bytes) as fh:
        if fh is None:
            return None
        size = os.fstat(fh.fileno()).st_size  # <= max_bytes (open_regular)
        data = fh.read(size + 1)
    if len(data) > size:
        raise UserError(f"{p} grew while it was read (refused; try again)")
    return data


def read_regular(path: Path | str, *, max_bytes: int) -> bytes | None:
    """The bytes of the regular file ``path`` (None if it does not exist), at most
    ``max_bytes`` of them (:func:`open_regular`); every problem a one-line UserError."""
    p = Path(path)
    try:
        return _read_bytes(p, max_bytes)
    except OSError as exc:
        raise os_error(p, exc, "read") from None


def same_content(path: Path | str, data: bytes) -> bool:
    """Whether the regular file ``path`` holds exactly ``data`` (False if it is missing or
    unreadable; a file that is not a regular file is a one-line UserError, never opened)."""
    p = Path(path)
    st = regular_file(p)
    if st is None or st.st_size != len(data):
        return False
    try:
        return _read_bytes(p, len(data)) == data
    except (OSError, UserError):  # unreadable, or grew since the lstat: not the same
        return False


def _missing(path: Path) -> UserError:
    return UserError(f"{path.parent}: missing {path.name} (incomplete run directory?)")


def read_text(path: Path | str, *, max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of the regular file ``path``; a one-line UserError if it is missing,
    not a regular file, too large or not UTF-8."""
    p = Path(path)
    data = read_regular(p, max_bytes=max_bytes)
    if data is None:
        raise _missing(p)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise UserError(f"{p} is corrupt (not UTF-8 text)") from None


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"non-standard JSON constant {name}")


def parse_json(data: bytes, where: Path | str) -> Any:
    """Standard JSON (no NaN / Infinity constants) of ``data``; a one-line UserError naming
    ``where`` if it is not UTF-8 or not JSON (deep nesting included)."""
    try:
        return json.loads(data.decode("utf-8"), parse_constant=_refuse_constant)
    except UnicodeDecodeError:
        raise UserError(f"{where} is corrupt (not UTF-8 text)") from None
    except RecursionError:
        raise UserError(f"{where} is corrupt (nested too deeply)") from None
    except ValueError as exc:  # json.JSONDecodeError included
        raise UserError(f"{where} is corrupt ({str(exc).splitlines()[0]})") from None


def read_json(path: Path | str, *, max_bytes: int = MAX_JSON_BYTES) -> dict:
    """The JSON object in the regular file ``path``; a one-line UserError if it is missing,
    not a regular file, too large, not standard JSON or not an object."""
    p = Path(path)
    data = read_regular(p, max_bytes=max_bytes)
    if data is None:
        raise _missing(p)
    obj = parse_json(data, p)
    if not isinstance(obj, dict):
        raise UserError(f"{p} is corrupt (not a JSON object)")
    return obj


def _json_or_none(path: Path) -> dict | None:
    """A JSON object of a run directory, or None if it is missing or its content is corrupt
    (callers then treat the file as absent or damaged); a file that is not a regular file or
    is larger than the format allows is still a one-line UserError."""
    try:
        data = _read_bytes(Path(path), MAX_JSON_BYTES)
    except OSError:
        return None
    if data is None:
        return None
    try:
        obj = parse_json(data, path)
    except UserError:
        return None
    return obj if isinstance(obj, dict) else None


@dataclass(frozen=True)
class ArraySpec:
    """What the format says of one array: ``dtype`` (a numpy dtype name), ``shape`` (ints,
    or symbols: ``N`` goals, ``D`` SOM inputs, ``sensors``, ``joints``, ``points`` (body
    chain points), fixed by the run's config, and free symbols such as ``M`` and ``S`` that
    must agree across the arrays of one file), ``finite`` (no NaN or infinity) and an
    inclusive lower bound ``low`` (None: none)."""

    dtype: str
    shape: tuple[int | str, ...]
    finite: bool = False
    low: float | None = None


MATCH_SPEC = {
    "timestep": ArraySpec("int64", ("M",), low=0),
    "trial": ArraySpec("int64", ("M",), low=0),
    "goal": ArraySpec("int64", ("M",), low=0),
    "touch": ArraySpec("float64", ("M", "sensors"), finite=True),
    "posture": ArraySpec("float64", ("M", "joints"), finite=True),
    "chain": ArraySpec("float64", ("M", "points", 2), finite=True),
    "psi": ArraySpec("float64", ("M", "N"), finite=True),
}
SNAPSHOT_SPEC = {
    "trial": ArraySpec("int64", ("S",), low=0),
    "timestep": ArraySpec("int64", ("S",), low=0),
    "som_weights": ArraySpec("float32", ("S", "N", "D"), finite=True),
    "targets": ArraySpec("float64", ("S", "N", "joints")),  # NaN: no target yet
    "psi": ArraySpec("float64", ("S", "N"), finite=True),
    "xi": ArraySpec("float64", ("S", "N"), finite=True),
    "discovered": ArraySpec("bool", ("S", "N")),
    "match_mean": ArraySpec("float64", ("S", "N"), finite=True),
}
RANDOM_TOUCH_SPEC = {
    "steps": ArraySpec("int64", (), low=0),
    "touched_steps": ArraySpec("int64", (), low=0),
    "touch_sum": ArraySpec("float64", ("sensors",), finite=True),
    "touch_sum_when_touched": ArraySpec("float64", ("sensors",), finite=True),
    "touched_count": ArraySpec("int64", ("sensors",), low=0),
}
COVERAGE_SPEC = {"counts": ArraySpec("int64", (2, "sensors"), low=0)}


def format_dims(cfg: Config, body) -> dict[str, int]:
    """The sizes a run's config and its body (:class:`mjgoals.body.Body`) fix in its files'
    shapes (:class:`ArraySpec` symbols)."""
    g = cfg.goal_generator
    n_joints = len(body.joint_names)
    return {
        "N": cfg.n_goals,
        "D": g.retina_rows * g.retina_cols,
        "sensors": body.n_sensors,
        "joints": n_joints,
        # the body line (shoulder, joints and hand of each arm) of a body drawn as a line;
        # none for another body (docs/bodies.md)
        "points": int(body.line_points) if hasattr(body, "line_points") else 0,
    }


def _npy_array(data: bytes, where: str) -> np.ndarray:
    """One ``.npy`` member: its header is checked (version, no object dtype, shape x itemsize
    equal to the member's size) before anything is allocated."""
    bio = io.BytesIO(data)
    try:
        version = np.lib.format.read_magic(bio)
        if version == (1, 0):
            header = np.lib.format.read_array_header_1_0(bio, max_header_size=MAX_NPY_HEADER)
        elif version == (2, 0):
            header = np.lib.format.read_array_header_2_0(bio, max_header_size=MAX_NPY_HEADER)
        else:
            raise ValueError(f".npy version {version[0]}.{version[1]} is not read")
    except (ValueError, SyntaxError, TypeError, OverflowError) as exc:
        raise UserError(f"{where} is corrupt ({str(exc).splitlines()[0][:200]})") from None
    shape, fortran, dtype = header
    if dtype.hasobject or dtype.names is not None or dtype.subdtype is not None:
        raise UserError(f"{where} is corrupt: it holds {dtype} data (refused: never unpickled)")
    if dtype.kind not in _NPY_KINDS:
        raise UserError(f"{where} holds {dtype} data, not numbers or text")
    count = math.prod(shape)
    offset = bio.tell()
    declared, held = count * dtype.itemsize, len(data) - offset
    if declared != held:
        raise UserError(
            f"{where} is corrupt (its header declares {tuple(shape)} {dtype}, "
            f"{_size_text(declared)}; the file holds {_size_text(held)})"
        )
    flat = np.frombuffer(data, dtype=dtype, count=count, offset=offset)
    arr = flat.reshape(shape[::-1]).transpose() if fortran else flat.reshape(shape)
    return arr.copy(order="K")


def parse_npz(blob: bytes, where: Path | str, *, max_bytes: int = MAX_NPZ_BYTES) -> dict:
    """The arrays of an ``.npz`` held in ``blob``: ``{name: array}``. Each member's ``.npy``
    header is checked before numpy allocates anything (no pickled objects; declared shape x
    itemsize must equal the member's size; all members together at most ``max_bytes``); a
    one-line UserError naming ``where`` otherwise."""
    try:
        zf = zipfile.ZipFile(io.BytesIO(blob))
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, OSError, EOFError):
        raise UserError(f"{where} is corrupt (not a zip archive)") from None
    arrays: dict[str, np.ndarray] = {}
    with zf:
        members = zf.infolist()
        if sum(i.file_size for i in members) > max_bytes:
            raise UserError(f"{where} declares more than {_size_text(max_bytes)} of arrays")
        for info in members:
            name = info.filename
            if not name.endswith(".npy") or info.is_dir() or name[:-4] in arrays:
                raise UserError(f"{where} is corrupt (member {name[:80]!r})")
            try:
                data = zf.read(info)
            except (zipfile.BadZipFile, ValueError, OSError, EOFError, NotImplementedError) as exc:
                raise UserError(f"{where} is corrupt ({name}: {type(exc).__name__})") from None
            arrays[name[:-4]] = _npy_array(data, f"{where}: {name}")
    return arrays


def _shape_text(shape: tuple, dims: dict[str, int]) -> str:
    parts = [str(dims.get(d, d)) if isinstance(d, str) else str(d) for d in shape]
    return "(" + ", ".join(parts) + ("," if len(parts) == 1 else "") + ")"


def check_arrays(
    arrays: dict[str, np.ndarray],
    specs: dict[str, ArraySpec],
    where: Path | str,
    *,
    dims: dict[str, int],
) -> None:
    """Check ``arrays`` against ``specs`` (:class:`ArraySpec`; arrays not in ``specs`` are not
    checked): present, dtype, shape (symbols of ``dims`` fixed, other symbols agreeing across
    the arrays), finite and lower bound where the spec says; a one-line UserError naming
    ``where`` and the array otherwise."""
    missing = [k for k in specs if k not in arrays]
    if missing:
        raise UserError(f"{where} lacks arrays: {', '.join(missing)}")
    bound = dict(dims)
    for key, spec in specs.items():
        v = arrays[key]
        want = _shape_text(spec.shape, dims)
        if v.dtype != np.dtype(spec.dtype):
            raise UserError(f"{where}: {key} is {v.dtype}, the format says {spec.dtype} {want}")
        ok = v.ndim == len(spec.shape)
        for have, sym in zip(v.shape, spec.shape, strict=False):
            if isinstance(sym, str):
                ok = ok and bound.setdefault(sym, have) == have
            else:
                ok = ok and have == sym
        if not ok:
            raise UserError(f"{where}: {key} has shape {v.shape}, the format says {want}")
        if spec.finite and v.dtype.kind in "fc" and not np.isfinite(v).all():
            raise UserError(f"{where}: {key} holds NaN or infinite values (the format says finite)")
        if spec.low is not None and v.size and v.min() < spec.low:
            why = " (must be non-negative)" if spec.low == 0 else ""
            raise UserError(f"{where}: {key} holds values below {spec.low}{why}")


def read_npz(
    path: Path | str,
    specs: dict[str, ArraySpec],
    *,
    dims: dict[str, int],
    max_bytes: int = MAX_NPZ_BYTES,
) -> dict[str, np.ndarray]:
    """The arrays of the ``.npz`` file ``path`` (:func:`read_regular`, :func:`parse_npz`),
    checked against ``specs`` (:func:`check_arrays`); a one-line UserError otherwise."""
    p = Path(path)
    blob = read_regular(p, max_bytes=max_bytes)
    if blob is None:
        raise _missing(p)
    arrays = parse_npz(blob, p, max_bytes=max_bytes)
    check_arrays(arrays, specs, p, dims=dims)
    return arrays


_SUMMARY_TYPES = {  # summary.json keys (where present) and what each must be
    "seed": "int",
    "trials": "int",
    "timesteps": "int",
    "goals_discovered": "int",
    "goals_competent": "int",
    "converged_trial": "int?",
    "converged_timestep": "int?",
    "first_converged_timestep": "int?",
    "finished": "bool",
    "converged": "bool",
    "stopped_early": "bool",
    "random": "bool",
    "wall_seconds": "number?",
    "timesteps_per_second": "number?",
    "mean_competence": "number?",
    "benchmark_success": "number?",
    "mode": "str",
    "agent": "str",
    "competence": "numbers",
}


def _is_type(v: Any, kind: str) -> bool:
    if kind.endswith("?") and v is None:
        return True
    kind = kind.rstrip("?")
    if kind == "int":
        return isinstance(v, int) and not isinstance(v, bool) and v >= 0
    if kind == "number":
        return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
    if kind == "bool":
        return isinstance(v, bool)
    if kind == "str":
        return isinstance(v, str)
    return isinstance(v, list) and all(_is_type(x, "number") for x in v)  # "numbers"


def check_summary(data: dict, where: Path | str) -> None:
    """Check the keys of a ``summary.json`` that it has against the format (non-negative
    integers, booleans, finite numbers, a list of finite numbers for ``competence``); a
    one-line UserError naming the first that is not."""
    for key, kind in _SUMMARY_TYPES.items():
        if key in data and not _is_type(data[key], kind):
            raise UserError(f"{where} is corrupt ({key} = {str(data[key])[:60]!r})")


def _setting_text(v: Any) -> str:
    return json.dumps(v, default=str)


def config_differences(recorded: Config, planned: Config) -> list[str]:
    """Every setting in which ``recorded`` differs from ``planned``, as
    ``"section.key = recorded (planned: value)"``, in config order (empty: the same)."""
    rec, plan = to_dict(recorded), to_dict(planned)
    out = []
    for section, keys in plan.items():
        for key, want in keys.items():
            have = rec.get(section, {}).get(key)
            if have != want:
                out.append(
                    f"{section}.{key} = {_setting_text(have)} (planned: {_setting_text(want)})"
                )
    return out


def recorded_differences(path: Path | str, planned: Config) -> list[str]:
    """How the run recorded in the run directory ``path`` differs from the run ``planned``:
    its ``config.toml`` setting by setting (:func:`config_differences`), then ``meta.json``'s
    and ``summary.json``'s ``seed``, ``mode``, ``agent`` and ``random`` where they are
    recorded (a UserError if ``config.toml`` is missing or corrupt)."""
    rd = RunDir(Path(path))
    out = config_differences(rd.config(), planned)
    want = {
        "seed": planned.run.seed,
        "mode": planned.body.mode,
        "agent": planned.agent.name,
        "random": planned.run.random,
    }
    for name in (META, SUMMARY):
        data = _json_or_none(rd.path / name) or {}
        for key, value in want.items():
            if key in data and data[key] != value:
                out.append(
                    f"{name} {key} = {_setting_text(data[key])} (planned: {_setting_text(value)})"
                )
    return out


# ----------------------------------------------------------------------------- reading
@dataclass
class RunDir:
    """Read access to a run directory; every missing or corrupt part is a one-line UserError.

    Every read goes through the reader layer above: regular files only, bounded sizes, and
    each file checked against the format (docs/rundir.md) before it is returned."""

    path: Path

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        self._cfg: Config | None = None
        if not self.path.exists():
            raise UserError(f"run directory not found: {self.path}")
        if not self.path.is_dir():
            raise UserError(f"not a directory: {self.path}")
        if regular_file(self.path / CONFIG) is None:
            raise UserError(f"{self.path} is not an mjgoals run directory (no {CONFIG})")

    def _file(self, name: str) -> Path:
        p = self.path / name
        if regular_file(p) is None:
            raise UserError(f"{self.path}: missing {name} (incomplete run directory?)")
        return p

    def has(self, name: str) -> bool:
        """Whether the run directory has ``name`` as a regular file (anything else there is a
        one-line UserError)."""
        return regular_file(self.path / name) is not None

    def status(self) -> str:
        return run_status(self.path)

    def config(self) -> Config:
        """``config.toml``, parsed and validated (read once per RunDir)."""
        if self._cfg is not None:
            return self._cfg
        where = self.path / CONFIG
        text = read_text(self._file(CONFIG), max_bytes=MAX_JSON_BYTES)
        try:
            self._cfg = from_dict(tomllib.loads(text))
        except tomllib.TOMLDecodeError as exc:
            raise UserError(f"{where}: not valid TOML ({exc})") from None
        except RecursionError:
            raise UserError(f"{where} is corrupt (nested too deeply)") from None
        except ConfigError as exc:
            raise UserError(f"{where}: {str(exc).splitlines()[0]}") from None
        return self._cfg

    def dims(self) -> dict[str, int]:
        """The sizes the run's config and body fix in its files' shapes (:func:`format_dims`)."""
        return format_dims(self.config(), self.body())

    def _json(self, name: str) -> dict:
        return read_json(self._file(name))

    def meta(self) -> dict:
        return self._json(META)

    def summary(self) -> dict:
        data = self._json(SUMMARY)
        check_summary(data, self.path / SUMMARY)
        return data

    def body(self):
        """The :class:`mjgoals.body.Body` the run ran on: the body recorded in ``meta.json``
        (else in ``checkpoint.json``); a run directory of format 4, which records none, ran on
        the planar body of its ``config.toml``. A bad record is a one-line UserError."""
        from mjgoals.body import body_from_config, body_from_record
        from mjgoals.config import ConfigError

        for name in (META, CHECKPOINT):
            if not self.has(name):
                continue
            record = self._json(name).get("body")
            if record is None:
                continue
            try:
                return body_from_record(record)
            except ConfigError as exc:
                raise UserError(f"{self.path}/{name}: body: {exc}") from None
        try:
            return body_from_config(self.config())
        except ConfigError as exc:
            raise UserError(f"{self.path}/{CONFIG}: {exc}") from None

    def _npz(self, name: str, specs: dict[str, ArraySpec]) -> dict[str, np.ndarray]:
        return read_npz(self._file(name), specs, dims=self.dims())

    def matches(self) -> dict[str, np.ndarray]:
        """matches.npz, checked: MATCH_SPEC (touch (M, 30), psi (M, N), goals < N ...)."""
        data = self._npz(MATCHES, MATCH_SPEC)
        n = self.dims()["N"]
        if data["goal"].size and int(data["goal"].max()) >= n:
            raise UserError(f"{self.path}/{MATCHES}: goal holds values >= {n} (the run's goals)")
        return data

    def snapshots(self) -> dict[str, np.ndarray]:
        """snapshots.npz, checked against SNAPSHOT_SPEC."""
        return self._npz(SNAPSHOTS, SNAPSHOT_SPEC)

    def random_touch(self) -> dict[str, np.ndarray]:
        """random_touch.npz, checked against RANDOM_TOUCH_SPEC."""
        return self._npz(RANDOM_TOUCH, RANDOM_TOUCH_SPEC)

    def coverage(self) -> np.ndarray:
        """``counts`` of coverage.npz: (2, 30) int64, non-negative (COVERAGE_SPEC)."""
        return self._npz(COVERAGE, COVERAGE_SPEC)["counts"]

    def trials(self) -> dict[str, np.ndarray]:
        """Columns of trials.csv as arrays (int64 for integer columns, float64 otherwise;
        ``NaN`` or an empty field is NaN), checked: integers are integers, ``goal`` in
        [-1, N), ``matched`` 0 or 1, psi / xi NaN only without a goal, the changes finite."""
        where = self.path / TRIALS
        text = read_text(self._file(TRIALS))
        lines = text.split("\n")
        if tuple(lines[0].split(",")) != TRIAL_COLUMNS:
            raise UserError(f"{where} is corrupt (unexpected header)")
        if lines[-1] != "":
            raise UserError(f"{where} is corrupt (truncated last line)")
        body = lines[1:-1]
        n = len(TRIAL_COLUMNS)
        table = np.zeros((len(body), n))
        for i, line in enumerate(body):
            cells = line.split(",")
            try:
                if len(cells) != n:
                    raise ValueError
                table[i] = [float(c) if c else math.nan for c in cells]
            except ValueError:
                raise UserError(f"{where} is corrupt (line {i + 2})") from None
        out = {}
        for i, name in enumerate(TRIAL_COLUMNS):
            col = table[:, i]
            if name in FLOAT_TRIAL_COLUMNS:
                if np.isinf(col).any() or (name.endswith("_change") and np.isnan(col).any()):
                    raise UserError(f"{where} is corrupt ({name} is not finite)")
                out[name] = col
            else:
                if not (np.isfinite(col) & (col == np.round(col)) & (np.abs(col) < 2**53)).all():
                    raise UserError(f"{where} is corrupt ({name} holds a non-integer)")
                out[name] = col.astype(np.int64)
        n_goals = self.dims()["N"]
        if len(body) and (out["goal"].min() < -1 or out["goal"].max() >= n_goals):
            raise UserError(f"{where} is corrupt (goal outside -1 .. {n_goals - 1})")
        if not np.isin(out["matched"], (0, 1)).all():
            raise UserError(f"{where} is corrupt (matched is not 0 or 1)")
        for name in ("psi", "xi"):
            if (np.isnan(out[name]) & (out["goal"] != -1)).any():
                raise UserError(f"{where} is corrupt ({name} is empty for a trial with a goal)")
        return out

    def check_consistent(
        self,
        summary: dict,
        trials: dict[str, np.ndarray],
        matches: dict[str, np.ndarray],
        snapshots: dict[str, np.ndarray],
    ) -> None:
        """Check the derived files against ``summary`` (row counts, last timestep); a
        UserError naming the inconsistent file (``mjgoals run --resume DIR`` repairs it)."""
        fix = f"(repair with: mjgoals run --resume {self.path})"
        n_trials, t_end = summary.get("trials"), summary.get("timesteps")
        n = len(trials["trial"])
        if n != n_trials:
            raise UserError(f"{self.path}/{TRIALS} has {n} trials, {SUMMARY} says {n_trials} {fix}")
        if n and (
            int(trials["end_timestep"][-1]) > t_end or not np.array_equal(trials["trial"], range(n))
        ):
            raise UserError(f"{self.path}/{TRIALS} does not match {SUMMARY} {fix}")
        n_matched = int(trials["matched"].sum()) if n else 0
        m = len(matches["timestep"])
        if m != n_matched or (m and int(matches["timestep"][-1]) > t_end):
            raise UserError(
                f"{self.path}/{MATCHES} has {m} matches, {TRIALS} has {n_matched} {fix}"
            )
        ts = snapshots["timestep"]
        if len(ts) == 0 or int(ts[-1]) != t_end:
            raise UserError(
                f"{self.path}/{SNAPSHOTS} does not end at timestep {t_end} ({SUMMARY}) {fix}"
            )
