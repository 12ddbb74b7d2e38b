"""Every agent other than the paper's under the one runner (docs/agents.md, docs/rundir.md).

What the runner (:mod:`mjgoals.run.runner`) delegates to this family: its run state
(:class:`AgentRunState`: the agent and the :class:`mjgoals.agents.base.TrainingBody` it learns
on), its checkpoint format, its derived files (``benchmark.csv``, ``coverage.npz``,
``summary.json``) and summary, and its hot loop, :class:`AgentLearner`: the agent's own
``learn(body, n)`` (:class:`mjgoals.agents.base.BodyAgent`), asked for exactly the timesteps
up to the next stop: an evaluation point (:func:`evaluation_timesteps`), the next multiple of
:data:`CHUNK`, or the run's end. Chunk boundaries depend on the timestep
alone, so an interrupted and resumed run makes the same ``learn`` calls as an uninterrupted
one.

A checkpoint is data only: ``checkpoint.json`` (scalars, the config, the agent's scalar state)
and ``checkpoint-G.npz`` (the agent's arrays, the physics state, the coverage counts, the
benchmark rows), read back with ``allow_pickle=False`` and checked before use.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mjgoals.agents import PAPER_AGENTS, agent_class
from mjgoals.agents.base import BodyAgent, TrainingBody
from mjgoals.benchmark import CoverageCounter
from mjgoals.benchmark.geometry import HANDS
from mjgoals.body import body_from_config
from mjgoals.config import Config, to_dict
from mjgoals.errors import UserError
from mjgoals.run.checkpoint import check_physics_state, read_checkpoint, write_checkpoint
from mjgoals.run.job import Outcome, benchmark_points
from mjgoals.run.rundir import (
    BENCHMARK,
    CHECKPOINT,
    COVERAGE,
    SUMMARY,
    benchmark_csv_bytes,
    json_bytes,
    npz_bytes,
)
from mjgoals.task import make_env

__all__ = [
    "AGENT_JOB",
    "CHUNK",
    "FORMAT",
    "AgentJob",
    "AgentLearner",
    "AgentRunState",
    "derived_files",
    "evaluation_timesteps",
    "load_agent_checkpoint",
    "save_agent_checkpoint",
    "summary",
]

CHUNK = 10_000
"""The most timesteps one ``agent.learn`` call is asked for (and so the longest a signal waits
for its checkpoint)."""
FORMAT = "mjgoals-agent-checkpoint"


@dataclass
class AgentRunState:
    """Everything a checkpoint of an agent's run holds: the agent, the body it learns on
    (its physics, timestep and coverage counts), the benchmark rows (n, 6) in
    :data:`BENCHMARK_COLUMNS` order, wall time and the finished flag."""

    agent: BodyAgent
    body: TrainingBody
    rows: list[tuple[float, ...]] = field(default_factory=list)
    wall_seconds: float = 0.0
    benchmark_seconds: float = 0.0
    finished: bool = False
    bench_next: int = 1  # k of the next benchmark evaluation point (not saved: derived)

    @property
    def timestep(self) -> int:
        return int(self.body.timestep)


# ----------------------------------------------------------------------------- files
def evaluation_timesteps(cfg: Config) -> list[int]:
    """The timesteps at which the benchmark is evaluated, exactly: the run's evaluation points
    (:func:`mjgoals.run.schedule.benchmark_points`, the paper's agents' too): with
    ``benchmark.schedule`` "log" 1,000, 2,000, 5,000, 10,000, ... below T, then T; with
    "linear" ``floor(k * T / E)`` for k = 1..E (T = run.timesteps, E = benchmark.evaluations;
    duplicates and 0 dropped), and always T. None on a body without the benchmark's target
    sets (``mjgoals.benchmark.choose.has_benchmark``)."""
    from mjgoals.benchmark.choose import has_benchmark

    if not has_benchmark(cfg.body):
        return []
    return benchmark_points(cfg)


def derived_files(cfg: Config, st: AgentRunState) -> dict[str, bytes]:
    """{file name: bytes} of the derived files, in writing order (summary last)."""
    return {
        BENCHMARK: benchmark_csv_bytes(st.rows),
        COVERAGE: npz_bytes({"counts": st.body.coverage.counts.astype(np.int64)}),
        SUMMARY: json_bytes(summary(cfg, st)),
    }


def summary(cfg: Config, st: AgentRunState) -> dict:
    """summary.json of an agent's run (docs/rundir.md)."""
    t = st.timestep
    counts = st.body.coverage.counts
    return {
        "agent": cfg.agent.name,
        "seed": cfg.run.seed,
        "mode": cfg.body.mode,
        "random": False,
        "finished": st.finished,
        "timesteps": t,
        "wall_seconds": round(st.wall_seconds, 3),
        "benchmark_seconds": round(st.benchmark_seconds, 3),
        "timesteps_per_second": round(t / st.wall_seconds, 1) if st.wall_seconds > 0 else None,
        "benchmark_success": float(st.rows[-1][1]) if st.rows else None,
        "coverage": {h: int((counts[i] > 0).sum()) for i, h in enumerate(HANDS)},
    } | _agent_extras(st.agent)


# ----------------------------------------------------------------------------- checkpoints
def save_agent_checkpoint(out: Path, cfg: Config, st: AgentRunState) -> None:
    """Write the checkpoint: the arrays file, then ``checkpoint.json`` naming it, then the old
    arrays file removed (the runner writes the derived files after it)."""
    arrays, rest = _state_arrays(st)
    fields = {
        "timestep": st.timestep,
        "agent": cfg.agent.name,
        "config": to_dict(cfg),
        **rest,
    }
    write_checkpoint(out, cfg, fmt=FORMAT, arrays=arrays, fields=fields)


def load_agent_checkpoint(path: Path | str) -> tuple[AgentRunState, Config]:
    """(run state, config) from an agent run directory's checkpoint, with the body rebuilt and
    restored; a one-line UserError if it is missing, corrupt, from another format, or does not
    match ``config.toml``."""
    cfg, info, arrays = read_checkpoint(path, fmt=FORMAT)
    where = Path(path) / CHECKPOINT
    cls = agent_class(cfg.agent.name)
    try:
        st = _state_from(cfg, cls, info, arrays)
    except (ValueError, KeyError, TypeError) as exc:
        raise UserError(f"{where} is corrupt ({type(exc).__name__}: {exc})") from None
    return st, cfg


# ----------------------------------------------------------------------------- internals
def _check_config(cfg: Config) -> None:
    name = cfg.agent.name
    if name in PAPER_AGENTS:
        raise ValueError(f"agent {name} runs in mjgoals.run.runner, not the generic loop")
    if cfg.run.trials > 0:
        raise UserError(
            f"run.trials counts the paper agent's trials; agent {name} runs for run.timesteps"
        )
    if cfg.run.random:
        raise UserError(f"run.random is the paper agent's random mode; agent {name} has none")


def _coverage(cfg: Config) -> CoverageCounter:
    # the body's gaussian touch of the run's touch settings: its per-hand terms define coverage
    body = body_from_config(cfg)
    model = body.touch_model(dataclasses.replace(cfg.touch, model="gaussian"))
    return CoverageCounter(touch_model=model, body=body)


def _body(cfg: Config) -> TrainingBody:
    env = make_env(cfg)
    # the body's self-collision test (docs/self_collision.md), for agents that use it
    collision = body_from_config(cfg).self_collision(env.physics)
    return TrainingBody(env, coverage=_coverage(cfg), self_collision=collision)


def _new_state(cfg: Config, cls) -> AgentRunState:
    body = _body(cfg)
    agent = cls.create(cfg, body.spec, np.random.SeedSequence(cfg.run.seed))
    body.reset()
    return AgentRunState(agent=agent, body=body)


def _agent_extras(agent) -> dict:
    size = getattr(agent, "memory_size", None)
    return {"memory_entries": int(size)} if isinstance(size, int) else {}


_SCALAR_TYPES = {"bool": bool, "int": int, "float": float, "str": str}


def _state_arrays(st: AgentRunState) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    arrays: dict[str, np.ndarray] = {}
    scalars: dict[str, list] = {}
    for k, v in st.agent.state_dict().items():
        if not isinstance(k, str) or not k or "/" in k:
            raise TypeError(f"agent state key {k!r}: expected a non-empty name without '/'")
        if isinstance(v, np.ndarray):
            if v.dtype.hasobject:
                raise TypeError(f"agent state {k!r}: object arrays are not data")
            arrays[f"agent/{k}"] = v
        elif isinstance(v, bool | np.bool_):
            scalars[k] = ["bool", "true" if v else "false"]
        elif isinstance(v, int | np.integer):
            scalars[k] = ["int", str(int(v))]
        elif isinstance(v, float | np.floating):
            scalars[k] = ["float", repr(float(v))]
        elif isinstance(v, str):
            scalars[k] = ["str", v]
        else:
            raise TypeError(f"agent state {k!r}: {type(v).__name__} is not data")
    body = st.body
    arrays["coverage/counts"] = body.coverage.counts.astype(np.int64)
    arrays["benchmark/rows"] = np.array(st.rows, dtype=np.float64).reshape(-1, 6)
    text = {}
    for k, v in body.physics.get_full_state().items():
        if isinstance(v, str):
            text[k] = v
        else:
            arrays[f"physics/{k}"] = np.asarray(v)
    rest = {
        "agent_scalars": scalars,
        "coverage_steps": int(body.coverage.steps),
        "wall_seconds": float(st.wall_seconds),
        "benchmark_seconds": float(st.benchmark_seconds),
        "finished": bool(st.finished),
        "physics_text": text,
    }
    return arrays, rest


def _scalar(kind: str, text: str):
    if kind not in _SCALAR_TYPES or not isinstance(text, str):
        raise ValueError(f"agent scalar of type {kind!r}")
    if kind == "bool":
        if text not in ("true", "false"):
            raise ValueError(f"bool {text!r}")
        return text == "true"
    return _SCALAR_TYPES[kind](text)


def _number(v, kind) -> Any:
    if (isinstance(v, bool) and kind is not bool) or not isinstance(v, kind):
        raise TypeError(f"expected {kind}, got {v!r}")
    return v


def _state_from(cfg: Config, cls, info: dict, arrays: dict) -> AgentRunState:
    timestep = _number(info["timestep"], int)
    body = _body(cfg)
    n = body.spec.n_sensors
    counts = arrays["coverage/counts"]
    if counts.dtype != np.int64 or counts.shape != (2, n) or (counts < 0).any():
        raise ValueError("coverage/counts")
    rows = arrays["benchmark/rows"]
    if rows.dtype != np.float64 or rows.ndim != 2 or rows.shape[1] != 6:
        raise ValueError("benchmark/rows")
    if not np.isfinite(rows).all():
        raise ValueError("non-finite benchmark rows")
    done = [p for p in evaluation_timesteps(cfg) if p <= timestep]
    if rows.shape[0] != len(done) or not np.array_equal(rows[:, 0], done):
        raise ValueError("benchmark rows do not match the evaluation points")
    text = info["physics_text"]
    if not isinstance(text, dict) or not all(isinstance(v, str) for v in text.values()):
        raise TypeError("physics_text")
    phys: dict[str, Any] = {
        k.split("/", 1)[1]: v.copy() for k, v in arrays.items() if k.startswith("physics/")
    }
    phys.update(text)
    check_physics_state(phys, body.physics.get_full_state())
    body.physics.set_full_state(phys)
    body.timestep = timestep
    body.coverage.counts[:] = counts
    body.coverage.steps = _number(info["coverage_steps"], int)
    state: dict[str, Any] = {
        k.split("/", 1)[1]: v for k, v in arrays.items() if k.startswith("agent/")
    }
    scalars = info["agent_scalars"]
    if not isinstance(scalars, dict):
        raise TypeError("agent_scalars")
    for k, pair in scalars.items():
        if not isinstance(pair, list) or len(pair) != 2:
            raise ValueError(f"agent scalar {k!r}")
        state[k] = _scalar(*pair)
    agent = cls.create(cfg, body.spec, np.random.SeedSequence(cfg.run.seed))
    agent.load_state_dict(state)
    if agent.timestep != timestep:
        raise ValueError(f"the agent's timestep {agent.timestep} is not the checkpoint's")
    st = AgentRunState(agent=agent, body=body, rows=[tuple(float(x) for x in r) for r in rows])
    st.wall_seconds = float(_number(info["wall_seconds"], int | float))
    st.benchmark_seconds = float(_number(info["benchmark_seconds"], int | float))
    st.finished = bool(_number(info["finished"], bool))
    if st.finished != (timestep >= cfg.run.timesteps):
        raise ValueError("finished flag does not match the timestep")
    st.bench_next = 1 + sum(p <= timestep for p in evaluation_timesteps(cfg))
    return st


class AgentLearner:
    """The hot loop of a (non-paper) agent's run: the agent's own ``learn``, asked for exactly
    the timesteps up to the next stop (module docstring), checked."""

    def __init__(self, cfg: Config, st: AgentRunState) -> None:
        self.cfg, self.st = cfg, st

    @property
    def timestep(self) -> int:
        return self.st.timestep

    @property
    def trials(self) -> int:
        return 0

    def warm_up(self) -> None:
        """Nothing to load: an agent's own code compiles (or not) on its first call."""

    def learn(self, *, until_timestep: int, max_trials: int, stop_timestep: int) -> Outcome:
        """``agent.learn(body, end - t)`` with ``end`` the least of ``until_timestep``,
        ``stop_timestep`` and the next multiple of :data:`CHUNK` (``max_trials`` does not
        apply); RuntimeError if the agent or the body is not at ``end`` afterwards."""
        st = self.st
        t = st.timestep
        end = min(until_timestep, stop_timestep, (t // CHUNK + 1) * CHUNK)
        st.agent.learn(st.body, end - t)
        if st.body.timestep != end or st.agent.timestep != end:
            raise RuntimeError(
                f"agent {self.cfg.agent.name} was asked for {end - t} timesteps from {t} but "
                f"the body is at {st.body.timestep} and the agent at {st.agent.timestep}"
            )
        return Outcome(at_stop=True, stopped_early=False)

    def sync(self) -> None:
        """Nothing: the state holds the body itself."""

    def status(self) -> str:
        rows = self.st.rows
        return f"benchmark success {rows[-1][1]:.2f}" if rows else "benchmark success -"


class AgentJob:
    """The (non-paper) agents' side of the runner (see :class:`mjgoals.run.job.Job`)."""

    def check_config(self, cfg: Config) -> None:
        _check_config(cfg)

    def agent_class(self, cfg: Config):
        return agent_class(cfg.agent.name)

    def start(self, cfg: Config, st: AgentRunState | None, *, fast_loop: bool):
        """(state, learner); ``fast_loop`` does not apply (an agent's code is its own)."""
        if st is None:
            st = _new_state(cfg, agent_class(cfg.agent.name))
        return st, AgentLearner(cfg, st)

    def load(self, out: Path) -> tuple[AgentRunState, Config]:
        return load_agent_checkpoint(out)

    def save(self, out: Path, cfg: Config, st: AgentRunState) -> None:
        save_agent_checkpoint(out, cfg, st)

    def derived_files(self, cfg: Config, st: AgentRunState) -> dict[str, bytes]:
        return derived_files(cfg, st)

    def summary(self, cfg: Config, st: AgentRunState) -> dict:
        return summary(cfg, st)

    def timestep(self, st: AgentRunState) -> int:
        return st.timestep

    def rows(self, st: AgentRunState) -> list:
        return st.rows

    def add_row(self, st: AgentRunState, row: tuple, seconds: float) -> None:
        st.rows.append(row)
        st.benchmark_seconds += seconds

    def recaller(self, cfg: Config, st: AgentRunState):
        return st.agent.recall

    def warm_up_recall(self, st: AgentRunState, env) -> None:
        """Nothing: a recall may not be run outside an evaluation."""


AGENT_JOB = AgentJob()
