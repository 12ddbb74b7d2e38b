"""The main job: run the agent on the body, log every trial, checkpoint, and summarise.

The hot loop talks to the body through the task's documented fast path
(``task.fast_step(physics, action) -> touch``) instead of ``dm_env`` time steps: one timestep is
one ``Agent.step`` plus, unless the trial ended, one body step.
"""

from __future__ import annotations

import dataclasses
import pickle
import platform
import shutil
import signal
import sys
import time
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

import numpy as np

from mjgoals.agent.agent import ACTIVE_STEP, BAD_INPUT, TRIAL_END, Agent, change_since
from mjgoals.body.contact_touch import ContactTouch
from mjgoals.body.model import N_SENSORS, REST_POSTURE, forward_kinematics
from mjgoals.body.touch import GaussianTouch
from mjgoals.config import Config, ConfigError, to_dict, to_toml
from mjgoals.errors import UserError
from mjgoals.run.progress import Progress
from mjgoals.run.rundir import (
    COMPETENT,
    TRIAL_COLUMNS,
    RunDir,
    atomic_write,
    write_csv,
    write_json,
    write_npz,
)
from mjgoals.task import load

CHECKPOINT = "checkpoint.pkl"
_FORMAT = 2  # 2: match chains logged at match time


def make_env(cfg: Config, mode: str | None = None):
    """The body environment for ``cfg`` (``mode`` overrides ``cfg.body.mode``)."""
    t = cfg.touch
    if 2 * t.gap >= N_SENSORS:
        raise ConfigError(f"touch.gap = {t.gap} must be < half the {N_SENSORS} sensors")
    if t.model == "contact":
        touch = ContactTouch(sigma=t.contact_sigma, gap=t.gap)
    else:
        touch = GaussianTouch(sigma=t.sigma, contact_distance=t.contact_distance, gap=t.gap)
    return load(
        mode=mode or cfg.body.mode,
        seed=cfg.run.seed,
        sensor_layout=cfg.body.sensor_layout,
        contacts=cfg.body.contacts,
        substeps=cfg.body.substeps,
        touch_model=touch,
    )


def package_versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for name in ("mjgoals", "numpy", "mujoco", "dm-control", "numba", "dm-env"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


# ----------------------------------------------------------------------------- the run state
@dataclasses.dataclass
class _Logs:
    trials: list = dataclasses.field(default_factory=list)
    match_timestep: list = dataclasses.field(default_factory=list)
    match_trial: list = dataclasses.field(default_factory=list)
    match_goal: list = dataclasses.field(default_factory=list)
    match_touch: list = dataclasses.field(default_factory=list)
    match_posture: list = dataclasses.field(default_factory=list)
    match_chain: list = dataclasses.field(default_factory=list)
    match_psi: list = dataclasses.field(default_factory=list)
    snapshots: list = dataclasses.field(default_factory=list)
    # random behaviour statistics
    steps: int = 0
    touched_steps: int = 0
    touch_sum: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(N_SENSORS))
    touch_sum_touched: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(N_SENSORS))
    touched_count: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros(N_SENSORS, dtype=np.int64)
    )


@dataclasses.dataclass
class _State:
    agent: Agent
    logs: _Logs
    trial: int = 0
    wall_seconds: float = 0.0
    conv_since: int | None = None  # timestep since which all goals have psi >= 0.9
    conv_since_trial: int | None = None
    first_converged: int | None = None
    stopped_early: bool = False
    finished: bool = False
    som_prev: np.ndarray | None = None
    readout_prev: np.ndarray | None = None
    touch: np.ndarray | None = None
    physics: dict | None = None


class _Stop:
    """SIGINT/SIGTERM set a flag; the loop checkpoints at the next trial end and stops."""

    def __init__(self) -> None:
        self.requested = False
        self._old: dict = {}

    def __enter__(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[sig] = signal.signal(sig, self._handle)
            except ValueError:  # not the main thread: leave signals alone
                pass
        return self

    def _handle(self, signum, frame) -> None:
        if self.requested:  # second signal: stop now
            raise KeyboardInterrupt
        self.requested = True

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


# ----------------------------------------------------------------------------- public API
def run(
    cfg: Config,
    out: str | Path,
    *,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    command: list[str] | None = None,
) -> dict:
    """Run (or, with ``resume``, continue) the job described by ``cfg`` into ``out``.

    Returns the summary (also ``out/summary.json``). A new run refuses a non-empty ``out``
    unless ``force``. On SIGINT/SIGTERM it checkpoints and raises KeyboardInterrupt; ``resume``
    then continues with results identical to an uninterrupted run.
    """
    out = Path(out)
    if resume:
        state, cfg = _load_checkpoint(out)
        if state.finished:
            raise UserError(f"{out}: the run has already finished (summary.json)")
        meta = RunDir(out).meta()
        meta.setdefault("resumed", []).append(
            {
                "at_timestep": state.agent.timestep,
                "versions": package_versions(),
                "when": datetime.now(UTC).isoformat(timespec="seconds"),
            }
        )
        write_json(out / "meta.json", meta)
    else:
        _prepare_out(out, force)
        atomic_write(out / "config.toml", lambda fh: fh.write(to_toml(cfg)))
        write_json(
            out / "meta.json",
            {
                "seed": cfg.run.seed,
                "mode": cfg.body.mode,
                "random": cfg.run.random,
                "versions": package_versions(),
                "command": command or sys.argv,
                "created": datetime.now(UTC).isoformat(timespec="seconds"),
            },
        )
        agent = Agent.for_env(cfg, cfg.run.seed, make_env(cfg))
        state = _State(agent=agent, logs=_Logs())
    env = make_env(cfg)
    physics = env.physics
    physics.set_posture(REST_POSTURE)
    if state.physics is not None:
        physics.set_full_state(state.physics)
    if state.touch is None:
        state.touch = np.zeros(N_SENSORS)
    bar = Progress(cfg, state.agent.timestep, state.trial, enabled=progress)
    try:
        with _Stop() as stop:
            _loop(cfg, state, env, out, stop, bar)
    finally:
        bar.close()
    return _summary(cfg, state)


def load_agent(path: str | Path) -> Agent:
    """The agent as a run directory's latest checkpoint left it (the end of a finished run)."""
    state, _ = _load_checkpoint(Path(path))
    return state.agent


def load_state(path: str | Path):
    """(run state, config) from a run directory's checkpoint; a UserError if unreadable."""
    return _load_checkpoint(Path(path))


# ----------------------------------------------------------------------------- internals
def _prepare_out(out: Path, force: bool) -> None:
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} exists and is not a directory")
    if out.is_dir() and any(out.iterdir()):
        if not force:
            raise UserError(
                f"--out {out} exists and is not empty: choose another directory, "
                "add --force to overwrite it, or --resume to continue it"
            )
        shutil.rmtree(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create --out {out}: {exc.strerror}") from None


def _load_checkpoint(out: Path):
    rd = RunDir(out)
    cfg = rd.config()
    p = out / CHECKPOINT
    if not p.is_file():
        raise UserError(f"{out}: no {CHECKPOINT} to resume from")
    try:
        with p.open("rb") as fh:
            data = pickle.load(fh)
        if data.get("format") != _FORMAT:
            raise ValueError("unknown checkpoint format")
        state = data["state"]
    except Exception as exc:
        raise UserError(
            f"{out}/{CHECKPOINT} is corrupt or from another version ({type(exc).__name__})"
        ) from None
    if to_dict(state.agent.cfg) != to_dict(cfg):
        raise UserError(
            f"{out}/config.toml no longer matches the run's checkpoint "
            "(edited after the run started?)"
        )
    return state, cfg


def _loop(cfg: Config, st: _State, env, out: Path, stop: _Stop, bar: Progress) -> None:
    agent, logs = st.agent, st.logs
    task, physics = env.task, env.physics
    posture = physics.data.qpos[:6]  # a view: always the last body step's joint angles
    W, W_out = agent.som_weights, agent.readout_weights  # live views
    psi, xi = agent.competence, agent.improvement
    if st.som_prev is None:
        st.som_prev, st.readout_prev = W.copy(), W_out.copy()
    max_t = cfg.run.timesteps if cfg.run.trials == 0 else np.iinfo(np.int64).max
    max_trials = cfg.run.trials if cfg.run.trials > 0 else np.iinfo(np.int64).max
    hold = cfg.run.converged_hold
    random_mode = cfg.run.random
    threshold = cfg.goal_generator.touch_threshold
    rest_between_trials = cfg.body.trial_reset == "rest"
    rest = agent.body.rest
    step, fast_step, action = agent.stepper, task.fast_step, agent.action
    touch = st.touch
    agent.check_inputs(touch, posture)  # the kernel itself refuses wrong shapes (BAD_INPUT)
    t0 = time.perf_counter()
    wall0 = st.wall_seconds
    last_ckpt = t0
    done = agent.timestep >= max_t or st.trial >= max_trials
    while not done:
        # ---- hot loop: body steps until the trial ends or the run's timesteps are used up
        ended = False
        code = -1
        left = max_t - agent.timestep
        collided = False  # wired at merge: the body's self-collision flag of its last step
        if random_mode:
            for _ in range(left):
                code = step(touch, posture, collided)
                if code >= TRIAL_END:
                    break
                touch = fast_step(physics, action)
                if code == ACTIVE_STEP:
                    _random_stats(logs, touch, threshold)
        else:
            for _ in range(left):
                code = step(touch, posture, collided)
                if code >= TRIAL_END:
                    break
                touch = fast_step(physics, action)
        if code == BAD_INPUT:
            raise ValueError("the body's touch or posture does not fit the agent's body spec")
        ended = code == TRIAL_END
        # ---- trial end (or the end of the run's timesteps)
        now_t = agent.timestep
        if ended:
            last = agent.last_trial()
            goal, matched, start = last.goal, last.matched, last.start
            som_change = change_since(W, st.som_prev)  # and som_prev <- W
            ro_change = change_since(W_out, st.readout_prev)
            g_psi = psi[goal] if goal >= 0 else np.nan
            g_xi = xi[goal] if goal >= 0 else np.nan
            logs.trials.append(
                (
                    st.trial,
                    start,
                    now_t,
                    goal,
                    int(matched),
                    now_t - start + 1,
                    g_psi,
                    g_xi,
                    som_change,
                    ro_change,
                )
            )
            if matched:
                logs.match_timestep.append(now_t)
                logs.match_trial.append(st.trial)
                logs.match_goal.append(goal)
                logs.match_touch.append(touch.copy())
                logs.match_posture.append(posture.copy())
                logs.match_chain.append(forward_kinematics(posture))
                logs.match_psi.append(agent.competence_before_last_trial.copy())
            st.trial += 1
            if rest_between_trials:
                physics.set_posture(rest)
            if not random_mode:
                if psi.min() >= COMPETENT:
                    if st.conv_since is None:
                        st.conv_since, st.conv_since_trial = now_t, st.trial
                    if st.first_converged is None:
                        st.first_converged = now_t
                    if cfg.run.stop_when_converged and now_t - st.conv_since >= hold:
                        st.stopped_early = True
                        done = True
                else:
                    st.conv_since = st.conv_since_trial = None
            if st.trial % cfg.run.snapshot_every == 0:
                _snapshot(st, now_t)
            bar.update(now_t, st.trial, psi)
        if now_t >= max_t or st.trial >= max_trials:
            done = True
        clock = time.perf_counter()
        if done:
            st.finished = True
        if done or stop.requested or clock - last_ckpt >= cfg.run.checkpoint_seconds:
            st.wall_seconds = wall0 + (clock - t0)
            st.touch = touch.copy()
            st.physics = physics.get_full_state()
            _write_all(cfg, st, out)
            last_ckpt = clock
            if stop.requested and not done:
                raise KeyboardInterrupt


def _random_stats(logs: _Logs, touch: np.ndarray, threshold: float) -> None:
    logs.steps += 1
    logs.touch_sum += touch
    if touch.sum() > 0.0:
        logs.touched_steps += 1
        logs.touch_sum_touched += touch
        logs.touched_count += touch > threshold


def _snapshot(st: _State, timestep: int) -> None:
    a = st.agent
    st.logs.snapshots.append(
        (
            st.trial,
            timestep,
            a.som_weights.astype(np.float32),
            a.target_postures(),
            a.competence.copy(),
            a.improvement.copy(),
            a.discovered,
            a.match_mean,
        )
    )


def _write_all(cfg: Config, st: _State, out: Path) -> None:
    logs = st.logs
    if not st.logs.snapshots or st.logs.snapshots[-1][0] != st.trial:
        _snapshot(st, st.agent.timestep)  # always end with the latest state
        last_is_extra = True
    else:
        last_is_extra = False
    rows = np.array(logs.trials, dtype=np.float64).reshape(-1, len(TRIAL_COLUMNS))
    write_csv(out / "trials.csv", TRIAL_COLUMNS, rows)
    m = len(logs.match_goal)
    write_npz(
        out / "matches.npz",
        {
            "timestep": np.array(logs.match_timestep, dtype=np.int64),
            "trial": np.array(logs.match_trial, dtype=np.int64),
            "goal": np.array(logs.match_goal, dtype=np.int64),
            "touch": np.array(logs.match_touch).reshape(m, N_SENSORS),
            "posture": np.array(logs.match_posture).reshape(m, 6),
            "chain": np.array(logs.match_chain).reshape(m, 8, 2),
            "psi": np.array(logs.match_psi).reshape(m, cfg.n_goals),
        },
    )
    snaps = list(zip(*logs.snapshots, strict=True))
    write_npz(
        out / "snapshots.npz",
        {
            "trial": np.array(snaps[0], dtype=np.int64),
            "timestep": np.array(snaps[1], dtype=np.int64),
            "som_weights": np.array(snaps[2]),
            "targets": np.array(snaps[3]),
            "psi": np.array(snaps[4]),
            "xi": np.array(snaps[5]),
            "discovered": np.array(snaps[6]),
            "match_mean": np.array(snaps[7]),
        },
    )
    if last_is_extra:
        logs.snapshots.pop()  # keep the periodic series identical across resumes
    if cfg.run.random:
        write_npz(
            out / "random_touch.npz",
            {
                "steps": np.array(logs.steps),
                "touched_steps": np.array(logs.touched_steps),
                "touch_sum": logs.touch_sum,
                "touch_sum_when_touched": logs.touch_sum_touched,
                "touched_count": logs.touched_count,
            },
        )
    blob = pickle.dumps({"format": _FORMAT, "state": st}, protocol=pickle.HIGHEST_PROTOCOL)
    atomic_write(out / CHECKPOINT, lambda fh: fh.write(blob), mode="wb")
    write_json(out / "summary.json", _summary(cfg, st))


def _summary(cfg: Config, st: _State) -> dict:
    psi = st.agent.predictor.psi
    t = st.agent.timestep
    converged = bool(psi.min() >= COMPETENT) and not cfg.run.random
    return {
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
        "goals_discovered": int(st.agent.goal_selector.discovered.sum()),
        "goals_competent": int((psi >= COMPETENT).sum()),
        "converged": converged,
        "converged_trial": st.conv_since_trial if converged else None,
        "converged_timestep": st.conv_since if converged else None,
        "first_converged_timestep": st.first_converged,
        "stopped_early": st.stopped_early,
    }
