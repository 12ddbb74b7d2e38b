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
import io
import json
import math
import os
import re
import secrets
import shutil
import stat
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mjgoals.agents import PAPER_AGENTS
from mjgoals.config import Config, ConfigError, from_dict, read_toml
from mjgoals.errors import UserError

#: version of the run-directory layout and of every file in it (docs/rundir.md)
FORMAT_VERSION = 4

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


def benchmark_csv_bytes(rows) -> bytes:
    """benchmark.csv of ``rows`` (tuples of BENCHMARK_COLUMNS): integers as integers, the
    rates repr-exact (``repr(float)``: reading them back gives the same floats)."""
    lines = [",".join(BENCHMARK_COLUMNS)]
    for t, rate, any_rate, n, left, right in rows:
        rates = [repr(float(v)) for v in (rate, any_rate, left, right)]
        lines.append(",".join([str(int(t)), rates[0], rates[1], str(int(n)), *rates[2:]]))
    return ("\n".join(lines) + "\n").encode()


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


def csv_bytes(columns: tuple[str, ...] | list[str], rows: np.ndarray) -> bytes:
    """``rows`` (n, len(columns)) float array as CSV text: integer-valued numbers as ints,
    others with 6 significant digits, NaN as an empty field (read as a float NaN/null by
    pandas and polars alike), inf as ``inf``/``-inf``."""
    rows = np.asarray(rows, dtype=np.float64).reshape(-1, len(columns))
    cells = []
    for j in range(rows.shape[1]):
        col = rows[:, j]
        if bool(np.all(np.isfinite(col) & (col == np.round(col)) & (np.abs(col) < 2**53))):
            cells.append([str(v) for v in col.astype(np.int64).tolist()])  # _fmt's int case
        else:
            cells.append([_fmt(v) for v in col.tolist()])
    lines = [",".join(columns)]
    lines.extend(",".join(row) for row in zip(*cells, strict=True))
    return ("\n".join(lines) + "\n").encode()


def write_csv(path: Path | str, columns: tuple[str, ...], rows: np.ndarray) -> None:
    atomic_write_bytes(path, csv_bytes(columns, rows))


def write_table(path: Path | str, header: list[str] | tuple[str, ...], rows) -> None:
    """Atomic comma-separated table with a header: any values, numbers formatted as in
    :func:`write_csv` (NaN and None as an empty field, inf spelled out, integer-valued numbers
    as ints) and anything else through ``str``."""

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
        return _fmt(float(v))
    text = str(v)
    if any(c in text for c in ',"\n'):
        return '"' + text.replace('"', '""') + '"'
    return text


def _fmt(v: float) -> str:
    if math.isnan(v):
        return ""
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if v.is_integer() and abs(v) < 2**53:
        return str(int(v))
    return f"{v:.6g}"


# ----------------------------------------------------------------------------- the directory
def write_marker(path: Path, kind: str) -> None:
    """Mark ``path`` as an mjgoals ``run`` or ``sweep`` directory (``--force`` replaces only
    such directories)."""
    write_json(path / MARKER, {"kind": kind, "format_version": FORMAT_VERSION})


def marker_kind(path: Path) -> str | None:
    """``"run"`` / ``"sweep"`` if ``path`` holds a readable marker (a regular file), else None."""
    marker = Path(path) / MARKER
    try:
        if entry_kind(marker) != "file":
            return None
        data = json.loads(marker.read_text())
    except (OSError, ValueError, UserError):
        return None
    kind = data.get("kind") if isinstance(data, dict) else None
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
                    _CHECKPOINT_ARRAYS_RE.match(e.name) or _EVALUATION_RE.match(e.name)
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
    """The parsed ``checkpoint.json`` (no arrays), or None if missing or unreadable."""
    try:
        data = json.loads((Path(path) / CHECKPOINT).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def checkpoint_arrays_name(path: Path) -> str | None:
    info = checkpoint_info(path)
    name = info.get("arrays") if info else None
    if isinstance(name, str) and _CHECKPOINT_ARRAYS_RE.match(name):
        return name
    return None


def read_summary(path: Path) -> dict | None:
    """``summary.json`` of a run directory, or None if missing or unreadable."""
    try:
        data = json.loads((Path(path) / SUMMARY).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def derived_names(random: bool) -> tuple[str, ...]:
    return tuple(n for n in DERIVED if random or n != RANDOM_TOUCH)


def _count_csv_rows(p: Path) -> int | None:
    try:
        with p.open("rb") as fh:
            data = fh.read()
    except OSError:
        return None
    if not data.endswith(b"\n"):
        return None
    return data.count(b"\n") - 1


def quick_check(path: Path, summary: dict) -> str | None:
    """A cheap consistency check of a finished run's derived files against its summary; the
    name of the first missing or inconsistent file, or None."""
    path = Path(path)
    agent = summary.get("agent")
    if isinstance(agent, str) and agent not in PAPER_AGENTS:  # mjgoals.run.agent_job's files
        for name in (BENCHMARK, COVERAGE, SUMMARY):
            if not (path / name).is_file():
                return name
        rows = _count_csv_rows(path / BENCHMARK)
        if rows is None or rows < 1:
            return BENCHMARK
        try:
            with zipfile.ZipFile(path / COVERAGE) as zf:
                if "counts.npy" not in zf.namelist():
                    return COVERAGE
        except (OSError, zipfile.BadZipFile):
            return COVERAGE
        return None
    for name in derived_names(bool(summary.get("random"))):
        if not (path / name).is_file():
            return name
    if _count_csv_rows(path / TRIALS) != summary.get("trials"):
        return TRIALS
    for name, keys in ((MATCHES, MATCH_ARRAYS), (SNAPSHOTS, SNAPSHOT_ARRAYS)):
        try:  # reads only the zip directory at the end: a truncated file fails here
            with zipfile.ZipFile(path / name) as zf:
                if not {f"{k}.npy" for k in keys} <= set(zf.namelist()):
                    return name
        except (OSError, zipfile.BadZipFile):
            return name
    return None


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
        if not (self.path / CONFIG).is_file():
            raise UserError(f"{self.path} is not an mjgoals run directory (no {CONFIG})")

    def _file(self, name: str) -> Path:
        p = self.path / name
        if not p.is_file():
            raise UserError(f"{self.path}: missing {name} (incomplete run directory?)")
        return p

    def has(self, name: str) -> bool:
        return (self.path / name).is_file()

    def status(self) -> str:
        return run_status(self.path)

    def config(self) -> Config:
        try:
            return from_dict(read_toml(self._file(CONFIG)))
        except ConfigError as exc:
            raise UserError(f"{self.path}/{CONFIG}: {exc}") from None
        except UnicodeDecodeError:
            raise UserError(f"{self.path}/{CONFIG} is not UTF-8 text") from None
        except OSError as exc:
            raise os_error(self.path / CONFIG, exc, "read") from None

    def _json(self, name: str) -> dict:
        try:
            data = json.loads(self._file(name).read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise UserError(f"{self.path}/{name} is corrupt ({exc})") from None
        except OSError as exc:
            raise os_error(self.path / name, exc, "read") from None
        if not isinstance(data, dict):
            raise UserError(f"{self.path}/{name} is corrupt (not a JSON object)")
        return data

    def meta(self) -> dict:
        return self._json(META)

    def summary(self) -> dict:
        return self._json(SUMMARY)

    def _npz(self, name: str, keys: dict) -> dict[str, np.ndarray]:
        p = self._file(name)
        try:
            with np.load(p, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except Exception as exc:  # zipfile / value / pickle-refused errors: all mean corrupt
            raise UserError(f"{self.path}/{name} is corrupt ({type(exc).__name__})") from None
        missing = [k for k in keys if k not in data]
        if missing:
            raise UserError(f"{self.path}/{name} lacks arrays: {', '.join(missing)}")
        return data

    def matches(self) -> dict[str, np.ndarray]:
        return self._npz(MATCHES, MATCH_ARRAYS)

    def snapshots(self) -> dict[str, np.ndarray]:
        return self._npz(SNAPSHOTS, SNAPSHOT_ARRAYS)

    def random_touch(self) -> dict[str, np.ndarray]:
        return self._npz(RANDOM_TOUCH, RANDOM_TOUCH_ARRAYS)

    def trials(self) -> dict[str, np.ndarray]:
        """Columns of trials.csv as arrays (int64 for integer columns, float64 otherwise;
        an empty field is NaN)."""
        p = self._file(TRIALS)
        try:
            text = p.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            raise UserError(f"{self.path}/{TRIALS} is corrupt (not UTF-8)") from None
        except OSError as exc:
            raise os_error(p, exc, "read") from None
        lines = text.split("\n")
        if tuple(lines[0].split(",")) != TRIAL_COLUMNS:
            raise UserError(f"{self.path}/{TRIALS} is corrupt (unexpected header)")
        if lines[-1] != "":
            raise UserError(f"{self.path}/{TRIALS} is corrupt (truncated last line)")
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
                raise UserError(f"{self.path}/{TRIALS} is corrupt (line {i + 2})") from None
        out = {}
        for i, name in enumerate(TRIAL_COLUMNS):
            col = table[:, i]
            if name in FLOAT_TRIAL_COLUMNS:
                out[name] = col
            else:
                if np.isnan(col).any():
                    raise UserError(f"{self.path}/{TRIALS} is corrupt (empty {name})")
                out[name] = col.astype(np.int64)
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
