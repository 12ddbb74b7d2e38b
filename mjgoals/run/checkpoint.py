"""Checkpoints as data: the run state as ``checkpoint.json`` plus one ``.npz`` of arrays.

No pickle anywhere: the arrays file is read with ``allow_pickle=False`` and checked (names,
shapes, dtypes) before anything uses it; the JSON holds the scalars, the config, the physics
state's strings, and the name and SHA-256 of the arrays file. A save writes a new arrays file
``checkpoint-<generation>.npz`` first, then ``checkpoint.json`` that names it, then removes the
previous generation: a kill at any moment leaves a complete, consistent checkpoint.

Reading a run's agent back, for analysis (figures, videos, ``mjgoals evaluate``): everything
comes from the files of the run directory; nothing is unpickled::

    run = load_run(DIR)           # config, the run state at the latest checkpoint
    agent = load_agent(DIR)       # the agent alone
    env = make_env(run.cfg)       # a body environment of the run's (mjgoals.task)

Schema: ``docs/rundir.md``.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mjgoals.agent.agent import Agent, BodySpec
from mjgoals.body import body_from_config, body_record
from mjgoals.config import Config, ConfigError, from_dict, to_dict
from mjgoals.errors import UserError
from mjgoals.run.rundir import (
    CHECKPOINT,
    CHECKPOINT_ARRAYS,
    FORMAT_VERSION,
    LEGACY_PICKLE,
    MAX_JSON_BYTES,
    MAX_NPZ_BYTES,
    OLDEST_READ_VERSION,
    RunDir,
    atomic_write_bytes,
    checkpoint_arrays_name,
    checkpoint_info,
    json_bytes,
    npz_bytes,
    parse_json,
    parse_npz,
    read_regular,
    regular_file,
)
from mjgoals.run.state import Logs, RunState

FORMAT = "mjgoals-checkpoint"
_MATCH_LOGS = {  # log list -> (dtype, trailing shape given N goals and the agent's BodySpec)
    "match_timestep": (np.int64, lambda n, b: ()),
    "match_trial": (np.int64, lambda n, b: ()),
    "match_goal": (np.int64, lambda n, b: ()),
    "match_touch": (np.float64, lambda n, b: (b.n_sensors,)),
    "match_posture": (np.float64, lambda n, b: (b.n_joints,)),
    # the body line (8, 2) of a body drawn as a line (the planar body); (0, 2) otherwise
    "match_chain": (np.float64, lambda n, b: (8 if b.sensor_map is None else 0, 2)),
    "match_psi": (np.float64, lambda n, b: (n,)),
}
_SNAP_FIELDS = ("trial", "timestep", "som_weights", "targets", "psi", "xi", "discovered", "mm")
_SCALARS = (
    "trial",
    "wall_seconds",
    "conv_since",
    "conv_since_trial",
    "first_converged",
    "stopped_early",
    "finished",
    "bench_next",
)


# ============================================================================ agent
_BODY_KEYS = ("n_sensors", "lower", "upper", "rest")


def _body_arrays(body: BodySpec) -> dict[str, np.ndarray]:
    """The agent's body spec (so that loading needs no environment); its body map only if it
    has one (a planar checkpoint holds none)."""
    arrays = {
        "body/n_sensors": np.array(body.n_sensors, dtype=np.int64),
        "body/lower": body.lower,
        "body/upper": body.upper,
        "body/rest": body.rest,
    }
    if body.sensor_map is not None:
        arrays["body/sensor_map"] = np.asarray(body.sensor_map, dtype=np.float64)
    return arrays


def _body_from(arrays: dict) -> BodySpec:
    j = _arr(arrays, "body/lower", np.float64, (None,)).shape[0]
    return BodySpec(
        n_sensors=int(_arr(arrays, "body/n_sensors", np.int64, ())),
        lower=_arr(arrays, "body/lower", np.float64, (j,)),
        upper=_arr(arrays, "body/upper", np.float64, (j,)),
        rest=_arr(arrays, "body/rest", np.float64, (j,)),
        sensor_map=(
            _arr(arrays, "body/sensor_map", np.float64, (None, 2))
            if "body/sensor_map" in arrays
            else None
        ),
    )


# ============================================================================ save
def state_arrays(cfg: Config, st: RunState) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """(arrays for the npz, JSON-able rest) of a run state."""
    logs = st.logs
    n = cfg.n_goals
    arrays: dict[str, np.ndarray] = {f"agent/{k}": v for k, v in st.agent.state_dict().items()}
    arrays.update(_body_arrays(st.agent.body))
    from mjgoals.run.derived import snapshot_arrays, trial_rows

    arrays["logs/trials"] = trial_rows(st)
    for name, (dtype, tail) in _MATCH_LOGS.items():
        arrays[f"logs/{name}"] = np.array(getattr(logs, name), dtype=dtype).reshape(
            len(getattr(logs, name)), *tail(n, st.agent.body)
        )
    if logs.snapshots:
        snaps = snapshot_arrays(logs.snapshots)
        for f, key in zip(_SNAP_FIELDS, snaps, strict=True):
            arrays[f"snapshots/{f}"] = snaps[key]
    arrays["logs/touch_sum"] = np.asarray(logs.touch_sum, dtype=np.float64)
    arrays["logs/touch_sum_touched"] = np.asarray(logs.touch_sum_touched, dtype=np.float64)
    arrays["logs/touched_count"] = np.asarray(logs.touched_count, dtype=np.int64)
    arrays["logs/benchmark"] = np.array(logs.benchmark, dtype=np.float64).reshape(-1, 6)
    arrays["logs/coverage"] = np.asarray(logs.coverage, dtype=np.int64)
    for name in ("som_prev", "readout_prev", "touch"):
        v = getattr(st, name)
        if v is not None:
            arrays[name] = np.asarray(v)
    rest: dict[str, Any] = {k: getattr(st, k) for k in _SCALARS}
    rest["logs"] = {"steps": int(logs.steps), "touched_steps": int(logs.touched_steps)}
    rest["snapshots"] = len(logs.snapshots)
    rest["physics_text"] = {}
    for k, v in (st.physics or {}).items():
        if isinstance(v, str):
            rest["physics_text"][k] = v
        else:
            arrays[f"physics/{k}"] = np.asarray(v)
    rest["has_physics"] = st.physics is not None
    return arrays, rest


def write_checkpoint(
    out: Path, cfg: Config, *, fmt: str, arrays: dict[str, np.ndarray], fields: dict
) -> None:
    """Write a checkpoint of format ``fmt``: the arrays file of the next generation first,
    then ``checkpoint.json`` naming it with its SHA-256, the config and ``fields``, then the
    previous generation's arrays file removed. Shared by both runners (read_checkpoint is its
    reader)."""
    blob = npz_bytes(arrays)
    old = checkpoint_info(out)
    old_name = checkpoint_arrays_name(out)  # validated: a plain checkpoint-G.npz name
    g = old.get("generation") if old else 0
    generation = g + 1 if isinstance(g, int) and not isinstance(g, bool) and g >= 0 else 1
    name = CHECKPOINT_ARRAYS.format(generation=generation)
    atomic_write_bytes(out / name, blob)
    info = {
        "format": fmt,
        "format_version": FORMAT_VERSION,
        "body": body_record(body_from_config(cfg)),
        "generation": generation,
        "arrays": name,
        "arrays_sha256": hashlib.sha256(blob).hexdigest(),
        **fields,
    }
    atomic_write_bytes(out / CHECKPOINT, json_bytes(info))
    if old_name is not None and old_name != name:
        try:
            (out / old_name).unlink()
        except OSError:
            pass  # cleaned at the next start


def save_checkpoint(out: Path, cfg: Config, st: RunState) -> None:
    """Write the run state into ``out`` (arrays file first, then ``checkpoint.json``)."""
    arrays, rest = state_arrays(cfg, st)
    fields = {"timestep": st.agent.timestep, "config": to_dict(cfg), **rest}
    write_checkpoint(Path(out), cfg, fmt=FORMAT, arrays=arrays, fields=fields)


# ============================================================================ load
def read_checkpoint(path: Path | str, *, fmt: str) -> tuple[Config, dict, dict[str, np.ndarray]]:
    """(config, checkpoint.json's content, its verified arrays) of a run directory whose
    checkpoint has format ``fmt``; a one-line UserError if it is missing, corrupt, from another
    format or version, or does not match ``config.toml``. Arrays are read with
    ``allow_pickle=False`` after their SHA-256 matched. Shared by both runners' loaders."""
    path = Path(path)
    cfg = RunDir(path).config()
    where = path / CHECKPOINT
    # every read goes through the run directory's reader layer: regular files only, sizes
    # bounded, .npy headers checked before numpy allocates (docs/rundir.md)
    text = read_regular(where, max_bytes=MAX_JSON_BYTES)
    if text is None and (path / LEGACY_PICKLE).is_file():
        raise UserError(
            f"{path} is from an older mjgoals ({LEGACY_PICKLE}, a pickle: never loaded, "
            "since unpickling can run code); run it again into a new directory"
        )
    if text is None:
        raise UserError(
            f"{path}: no {CHECKPOINT} (the run was stopped before its first checkpoint "
            "at timestep 0): start it again with --force"
        )
    info = parse_json(text, where)
    try:
        if not isinstance(info, dict) or info.get("format") != fmt:
            raise ValueError(f"not a checkpoint of format {fmt}")
        version = info.get("format_version")
        if isinstance(version, int) and not isinstance(version, bool) and version < 4:
            raise UserError(
                f"{path}: the checkpoint is format {version}, from an older mjgoals (no "
                f"benchmark rows or coverage); run it again into a new directory"
            )
        if version not in (OLDEST_READ_VERSION, FORMAT_VERSION):  # 4: no body (planar)
            raise ValueError(f"format version {info.get('format_version')!r}")
        name = info["arrays"]
        if checkpoint_arrays_name(path) != name:
            raise ValueError("bad arrays file name")
        if regular_file(path / name) is None:
            raise ValueError(f"{name} is missing")
        saved_cfg = from_dict(_non_finite_restored(info["config"], to_dict(cfg)))
    except (ValueError, KeyError, TypeError, ConfigError, RecursionError) as exc:
        raise UserError(
            f"{where} is corrupt or from another version ({type(exc).__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else ''})"
        ) from None
    if to_dict(saved_cfg) != to_dict(cfg):
        raise UserError(
            f"{path}/config.toml no longer matches the run's checkpoint "
            "(edited after the run started?)"
        )
    blob = read_regular(path / name, max_bytes=MAX_NPZ_BYTES)
    if blob is None or hashlib.sha256(blob).hexdigest() != info["arrays_sha256"]:
        raise UserError(f"{where} is corrupt ({name} does not match its checksum)")
    arrays = parse_npz(blob, path / name)  # headers checked before anything is allocated
    return cfg, info, arrays


def load_checkpoint(path: Path | str) -> tuple[RunState, Config]:
    """(run state, config) from a run directory's checkpoint; a one-line UserError if it is
    missing, corrupt, from another format, or does not match ``config.toml``."""
    cfg, info, arrays = read_checkpoint(path, fmt=FORMAT)
    where = Path(path) / CHECKPOINT
    try:
        check_finite(arrays)
        st = _state_from(cfg, info, arrays)
    except (ValueError, KeyError, TypeError) as exc:
        raise UserError(f"{where} is corrupt ({type(exc).__name__}: {exc})") from None
    return st, cfg


#: float arrays of a paper-agent checkpoint that may hold NaN (docs/rundir.md): goal postures
#: not made yet, and the psi / xi columns of the trial log for trials without a goal
MAY_HOLD_NAN = {"agent/targets", "snapshots/targets", "logs/trials"}


def check_finite(arrays: dict[str, np.ndarray]) -> None:
    """A ValueError naming the first float array of a checkpoint that holds NaN or an
    infinity where the format says finite (every one outside :data:`MAY_HOLD_NAN`; there,
    infinities, NaN in ``agent/targets`` where ``agent/has_target`` is set, and NaN in any
    trial-log column but psi / xi)."""
    for key, v in arrays.items():
        if v.dtype.kind not in "fc":
            continue
        if key not in MAY_HOLD_NAN:
            if not np.isfinite(v).all():
                raise ValueError(f"array {key} holds NaN or infinite values")
            continue
        if np.isinf(v).any():
            raise ValueError(f"array {key} holds infinite values")
    trials = arrays.get("logs/trials")
    if trials is not None and trials.ndim == 2 and trials.shape[1] == 10:
        nan_cols = np.isnan(trials).any(axis=0)
        if nan_cols[[0, 1, 2, 3, 4, 5, 8, 9]].any():
            raise ValueError("array logs/trials holds NaN outside its psi / xi columns")
    targets, has = arrays.get("agent/targets"), arrays.get("agent/has_target")
    if (
        targets is not None
        and has is not None
        and targets.ndim == 2
        and has.shape == targets.shape[:1]
    ):
        if np.isnan(targets[has.astype(bool)]).any():
            raise ValueError("array agent/targets holds NaN for a goal that has a target")


def _arr(arrays: dict, key: str, dtype, shape: tuple) -> np.ndarray:
    if key not in arrays:
        raise ValueError(f"lacks array {key}")
    v = arrays[key]
    if v.dtype != np.dtype(dtype) or len(v.shape) != len(shape):
        raise ValueError(f"array {key}: expected {np.dtype(dtype)} of {len(shape)} dims")
    for have, want in zip(v.shape, shape, strict=True):
        if want is not None and have != want:
            raise ValueError(f"array {key}: shape {v.shape}")
    return v


def _non_finite_restored(saved: Any, current: dict[str, dict[str, Any]]) -> Any:
    """``checkpoint.json``'s config with each null put back to ``config.toml``'s value where
    that value is a non-finite float (standard JSON writes inf as null, ``json_safe``; e.g.
    ``run.checkpoint_seconds = inf``). A null anywhere else stays, and fails validation."""
    if not isinstance(saved, dict):
        return saved
    out: dict[str, Any] = {}
    for section, values in saved.items():
        have = current.get(section)
        if isinstance(values, dict) and isinstance(have, dict):
            values = {
                k: have[k]
                if v is None and isinstance(have.get(k), float) and not math.isfinite(have[k])
                else v
                for k, v in values.items()
            }
        out[section] = values
    return out


def _int_or_none(v: Any) -> int | None:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int):
        raise TypeError(f"expected an integer, got {v!r}")
    return v


def _state_from(cfg: Config, info: dict, arrays: dict) -> RunState:
    agent = Agent.from_state_dict(
        cfg,
        cfg.run.seed,
        _body_from(arrays),
        {k.split("/", 1)[1]: v for k, v in arrays.items() if k.startswith("agent/")},
    )
    n = cfg.n_goals
    logs = Logs(n_sensors=agent.body.n_sensors)
    rows = _arr(arrays, "logs/trials", np.float64, (None, 10))
    logs.trials = list(rows)
    for name, (dtype, tail) in _MATCH_LOGS.items():
        logs_arr = _arr(arrays, f"logs/{name}", dtype, (None, *tail(n, agent.body)))
        setattr(logs, name, list(logs_arr))
    lengths = {len(getattr(logs, name)) for name in _MATCH_LOGS}
    if len(lengths) != 1:
        raise ValueError("match logs of different lengths")
    n_snap = _int_or_none(info["snapshots"])
    if n_snap:
        d = agent.som_weights.shape[1]
        shapes = {
            "trial": (np.int64, (n_snap,)),
            "timestep": (np.int64, (n_snap,)),
            "som_weights": (np.float32, (n_snap, n, d)),
            "targets": (np.float64, (n_snap, n, agent.body.n_joints)),
            "psi": (np.float64, (n_snap, n)),
            "xi": (np.float64, (n_snap, n)),
            "discovered": (np.bool_, (n_snap, n)),
            "mm": (np.float64, (n_snap, n)),
        }
        cols = [_arr(arrays, f"snapshots/{f}", *shapes[f]) for f in _SNAP_FIELDS]
        logs.snapshots = [(int(c[0]), int(c[1]), *c[2:]) for c in zip(*cols, strict=True)]
    n_s = agent.body.n_sensors
    logs.touch_sum = _arr(arrays, "logs/touch_sum", np.float64, (n_s,)).copy()
    logs.touch_sum_touched = _arr(arrays, "logs/touch_sum_touched", np.float64, (n_s,))
    logs.touch_sum_touched = logs.touch_sum_touched.copy()
    logs.touched_count = _arr(arrays, "logs/touched_count", np.int64, (n_s,)).copy()
    bench = _arr(arrays, "logs/benchmark", np.float64, (None, 6))
    if not np.isfinite(bench).all():
        raise ValueError("non-finite benchmark rows")
    logs.benchmark = [
        (int(r[0]), float(r[1]), float(r[2]), int(r[3]), float(r[4]), float(r[5])) for r in bench
    ]
    logs.coverage = _arr(arrays, "logs/coverage", np.int64, (2, n_s)).copy()
    logs.steps = _int_or_none(info["logs"]["steps"])
    logs.touched_steps = _int_or_none(info["logs"]["touched_steps"])
    st = RunState(agent=agent, logs=logs)
    st.trial = _int_or_none(info["trial"])
    wall = info["wall_seconds"]
    if not isinstance(wall, int | float) or isinstance(wall, bool):
        raise TypeError("wall_seconds")
    st.wall_seconds = float(wall)
    st.conv_since = _int_or_none(info["conv_since"])
    st.conv_since_trial = _int_or_none(info["conv_since_trial"])
    st.first_converged = _int_or_none(info["first_converged"])
    st.stopped_early = bool(info["stopped_early"])
    st.finished = bool(info["finished"])
    bench_next = _int_or_none(info["bench_next"])
    if bench_next is None or bench_next < 1:
        raise ValueError("bench_next")
    st.bench_next = bench_next
    if "som_prev" in arrays:
        st.som_prev = _arr(arrays, "som_prev", np.float64, agent.som_weights.shape)
        st.readout_prev = _arr(arrays, "readout_prev", np.float64, agent.readout_weights.shape)
        st.som_prev, st.readout_prev = st.som_prev.copy(), st.readout_prev.copy()
    if "touch" in arrays:
        st.touch = _arr(arrays, "touch", np.float64, (n_s,)).copy()
    if info["has_physics"]:
        phys: dict[str, Any] = {
            k.split("/", 1)[1]: v.copy() for k, v in arrays.items() if k.startswith("physics/")
        }
        text = info["physics_text"]
        if not isinstance(text, dict) or not all(isinstance(v, str) for v in text.values()):
            raise TypeError("physics_text")
        phys.update(text)
        st.physics = phys
    if st.trial != len(logs.trials):
        raise ValueError("trial count does not match the trial log")
    return st


def check_physics_state(saved: dict, fresh: dict) -> None:
    """Refuse a saved physics state whose keys, shapes or dtypes differ from ``fresh`` (a
    ``get_full_state()`` of the body just built) before it reaches MuJoCo."""
    if set(saved) != set(fresh):
        raise UserError("the checkpoint's physics state does not fit this body (keys differ)")
    for k, v in fresh.items():
        s = saved[k]
        if isinstance(v, str):
            if not isinstance(s, str):
                raise UserError(f"the checkpoint's physics state {k} is not text")
        elif (
            not isinstance(s, np.ndarray)
            or s.shape != np.shape(v)
            or s.dtype != np.asarray(v).dtype
        ):
            raise UserError(f"the checkpoint's physics state {k} does not fit this body")


# ============================================================================ for analysis
@dataclass
class LoadedRun:
    """A run directory's config and its run state (agent + logs) at the latest checkpoint."""

    path: Path
    cfg: Config
    state: RunState

    @property
    def agent(self) -> Agent:
        return self.state.agent


def require_paper_agent(path: Path | str, *, command: str | None = None) -> None:
    """A one-line UserError naming the agent unless the run directory ``path`` holds a run of
    one of the paper's agents (mjgoals.agents.PAPER_AGENTS): ``command`` (figures, video,
    report, evaluate) reads files only those runs have (trials, goals, the SOM)."""
    from mjgoals.agents import PAPER_AGENTS

    name = RunDir(Path(path)).config().agent.name
    if name not in PAPER_AGENTS:
        what = f"mjgoals {command}" if command else "load_run"
        raise UserError(
            f"{path} is a run of agent {name!r}: {what} reads runs of the paper's agents only "
            f"({', '.join(PAPER_AGENTS)}); see its benchmark.csv, coverage.npz and "
            "summary.json, or mjgoals compare"
        )


def load_run(path: Path | str) -> LoadedRun:
    """Read ``path``'s config and checkpoint; a one-line UserError if either is unusable (or
    the run is not of one of the paper's agents)."""
    path = Path(path)
    require_paper_agent(path)
    if not (path / CHECKPOINT).is_file():
        raise UserError(
            f"{path}: missing {CHECKPOINT} (the learnt agent) - incomplete run directory?"
        )
    state, cfg = load_checkpoint(path)
    return LoadedRun(path, cfg, state)


def load_agent(path: Path | str) -> Agent:
    """The agent as a run directory's latest checkpoint left it (the end of a finished run)."""
    return load_run(path).agent


def has_agent(path: Path | str) -> bool:
    """Whether ``path`` holds a checkpoint (the learnt agent)."""
    return (Path(path) / CHECKPOINT).is_file()
