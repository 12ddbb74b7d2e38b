"""The paper's agents (intrinsic-goals, uniform-goals, random) under the one runner.

What the runner (:mod:`mjgoals.run.runner`) delegates to this family: its run state
(:class:`mjgoals.run.state.RunState`: the agent, the per-trial logs, the trial bookkeeping),
its checkpoint format (:mod:`mjgoals.run.checkpoint`), its derived files and summary
(:mod:`mjgoals.run.derived`), and its hot loop, :class:`PaperLearner`: whole trials with their
per-trial records in one call of the agent's trial loop (:mod:`mjgoals.run.fastloop`), compiled
where the body has a compiled form, in Python otherwise (the contact touch, or
``fast_loop=False``), byte-identical either way. Its stopping points are trial ends; the
benchmark is due at the first trial end at or after each point ``ceil(k * T / E)``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from mjgoals.agent.agent import BAD_INPUT, TRIAL_END, Agent
from mjgoals.agent.predictor import COMPETENT
from mjgoals.agents.intrinsic_goals import paper_agent
from mjgoals.body import body_from_config
from mjgoals.body.touch import GaussianTouch
from mjgoals.config import Config
from mjgoals.run.checkpoint import check_physics_state, load_checkpoint, save_checkpoint
from mjgoals.run.derived import derived_files, summary
from mjgoals.run.fastloop import Chunk, FastLoop, PythonLoop, TrialLoop
from mjgoals.run.job import Outcome
from mjgoals.run.state import Logs, RunState, take_snapshot
from mjgoals.task import make_env

__all__ = ["PAPER_JOB", "PaperJob", "PaperLearner", "coverage_model", "status_line"]


class PaperJob:
    """The paper agents' side of the runner (see :class:`mjgoals.run.job.Job`)."""

    rounding = "ceil"  # the benchmark at the first trial end at or after k * T / E

    def check_config(self, cfg: Config) -> None:
        """Nothing to refuse: every run option is the paper agents'."""

    def agent_class(self, cfg: Config) -> None:
        """The paper agents need no optional package."""

    def start(self, cfg: Config, st: RunState | None, *, fast_loop: bool):
        """(state, learner): a new run state (``st`` None) or the loaded one, with its
        environment restored to the checkpoint."""
        env = make_env(cfg)
        if st is None:
            agent = Agent.for_env(cfg, cfg.run.seed, env)
            st = RunState(agent=agent, logs=Logs(n_sensors=agent.body.n_sensors))
        return st, PaperLearner(cfg, st, env, fast_loop=fast_loop)

    def load(self, out: Path) -> tuple[RunState, Config]:
        return load_checkpoint(out)

    def save(self, out: Path, cfg: Config, st: RunState) -> None:
        save_checkpoint(out, cfg, st)

    def derived_files(self, cfg: Config, st: RunState) -> dict[str, bytes]:
        return derived_files(cfg, st)

    def summary(self, cfg: Config, st: RunState) -> dict:
        return summary(cfg, st)

    def timestep(self, st: RunState) -> int:
        return st.agent.timestep

    def rows(self, st: RunState) -> list:
        return st.logs.benchmark

    def add_row(self, st: RunState, row: tuple, seconds: float) -> None:
        st.logs.benchmark.append(row)

    def recaller(self, cfg: Config, st: RunState):
        """The benchmark's ``recall(target, max_steps=K)``: the agent interface's, on a copy."""
        return paper_agent(cfg, st.agent, np.random.SeedSequence(cfg.run.seed)).recall

    def warm_up_recall(self, st: RunState, env) -> None:
        """Load the recall's compiled kernels with one recall step of goal 0 (the agent is
        left unchanged), so that the first evaluation does not count numba's cache load."""
        st.agent.recall(0, env, max_steps=1)


PAPER_JOB = PaperJob()


def coverage_model(cfg: Config, task) -> GaussianTouch:
    """The gaussian touch whose per-hand terms define coverage (docs/benchmark.md): the run's
    own, or, with the contact touch model, the gaussian one of the run's touch settings."""
    if type(task.touch_model) is GaussianTouch:
        return task.touch_model
    return body_from_config(cfg).touch_model(dataclasses.replace(cfg.touch, model="gaussian"))


def status_line(trial: int, psi: np.ndarray) -> str:
    """The progress bar's line of a paper agent's run after ``trial`` trials, competences
    ``psi`` (N,)."""
    return (
        f"trial {trial}, mean psi {psi.mean():.2f}, "
        f"competent {int((psi >= COMPETENT).sum())}/{len(psi)}"
    )


class PaperLearner:
    """The hot loop of a paper agent's run: :meth:`learn` runs whole trials (a
    :class:`mjgoals.run.fastloop.TrialLoop`, compiled or Python), appends their records to the
    run's logs, takes the periodic snapshots and returns at a trial end where the runner has
    work (or at the run's last timestep)."""

    def __init__(self, cfg: Config, st: RunState, env, *, fast_loop: bool = True) -> None:
        self.cfg, self.st, self.env = cfg, st, env
        physics = env.physics
        body = body_from_config(cfg)
        physics.set_posture(body.rest_posture)
        if st.physics is not None:
            check_physics_state(st.physics, physics.get_full_state())
            physics.set_full_state(st.physics)
        # the body's self-collision after each body step: the exploration restart's trigger
        # (docs/self_collision.md); None when the switch is off
        collision = body.self_collision(physics) if cfg.motor_controller.collision_restart else None
        threshold = cfg.goal_generator.touch_threshold
        agent = st.agent
        loop: TrialLoop | None = None
        if fast_loop:
            loop = FastLoop.build(agent, env, collision, threshold=threshold)
        if loop is None:  # no compiled form (the contact touch), or asked for
            loop = PythonLoop.build(
                agent,
                env,
                collision,
                threshold=threshold,
                coverage_model=coverage_model(cfg, env.task),
            )
        self.loop = loop
        if st.touch is not None:
            loop.touch[:] = st.touch
        agent.check_inputs(loop.touch, loop.posture)  # the kernel refuses wrong shapes too
        self.rest = body.clip(agent.body.rest)  # BodySpec checked it: J finite numbers
        self.random_logs = st.logs if cfg.run.random else None

    @property
    def timestep(self) -> int:
        return self.st.agent.timestep

    @property
    def trials(self) -> int:
        return self.st.trial

    def warm_up(self) -> None:
        """Load (or compile) the loop before the clock starts: a call that runs 0 timesteps
        does nothing but type-dispatch, so summary.json's speed and the progress bar's measure
        the loop, not numba's cache load (docs/rundir.md)."""
        st = self.st
        self._prev_weights()
        self.loop.warm_up(
            coverage=st.logs.coverage, som_prev=st.som_prev, readout_prev=st.readout_prev
        )

    def learn(self, *, until_timestep: int, max_trials: int, stop_timestep: int):
        """Trials up to the next trial end at which the runner has work: ``max_trials`` trials
        ended, a trial end at or after ``stop_timestep``, a snapshot due, the early stop, a
        chunk of :data:`mjgoals.run.fastloop.CHUNK_TIMESTEPS`; or ``until_timestep`` reached
        (possibly inside a trial). Returns the :class:`mjgoals.run.job.Outcome`."""
        cfg, st = self.cfg, self.st
        self._prev_weights()
        random = cfg.run.random
        every = cfg.run.snapshot_every
        chunk = self.loop.run_trials(
            until_timestep - st.agent.timestep,
            self.random_logs,
            coverage=st.logs.coverage,
            trial=st.trial,
            max_trials=min(max_trials, every - st.trial % every),
            stop_timestep=stop_timestep,
            som_prev=st.som_prev,
            readout_prev=st.readout_prev,
            rest=self.rest if cfg.body.trial_reset == "rest" else None,
            convergence=None
            if random
            else (st.conv_since, st.conv_since_trial, st.first_converged),
            hold=cfg.run.converged_hold,
            stop_when_converged=cfg.run.stop_when_converged,
        )
        if chunk.code == BAD_INPUT:
            raise ValueError("the body's touch or posture does not fit the agent's body spec")
        self._log(chunk)
        ended = chunk.code == TRIAL_END
        if ended and st.trial % every == 0:
            take_snapshot(st, st.agent.timestep)
        return Outcome(at_stop=ended, stopped_early=chunk.stopped_early)

    def sync(self) -> None:
        """The loop's carry-over into the run state, for a checkpoint: the last body step's
        touch and the physics."""
        self.st.touch = self.loop.touch.copy()
        self.st.physics = self.env.physics.get_full_state()

    def status(self) -> str:
        return status_line(self.st.trial, self.st.agent.competence)

    def _prev_weights(self) -> None:
        st = self.st
        if st.som_prev is None:  # the weights at the last trial end: at the start, now
            st.som_prev = st.agent.som_weights.copy()
            st.readout_prev = st.agent.readout_weights.copy()

    def _log(self, chunk: Chunk) -> None:
        """Append the call's trial rows and matches to the logs (copies of the loop's
        buffers) and carry its trial count and convergence bookkeeping."""
        st, logs = self.st, self.st.logs
        if not chunk.trials:
            return
        logs.trials.extend(chunk.rows.copy())
        if chunk.match_goal.shape[0]:
            logs.match_timestep.extend(chunk.match_timestep.tolist())
            logs.match_trial.extend(chunk.match_trial.tolist())
            logs.match_goal.extend(chunk.match_goal.tolist())
            logs.match_touch.extend(chunk.match_touch.copy())
            logs.match_posture.extend(chunk.match_posture.copy())
            logs.match_chain.extend(chunk.match_chain.copy())
            logs.match_psi.extend(chunk.match_psi.copy())
        st.trial += chunk.trials
        if not self.cfg.run.random:
            st.conv_since, st.conv_since_trial = chunk.conv_since, chunk.conv_since_trial
            st.first_converged = chunk.first_converged
            if chunk.stopped_early:
                st.stopped_early = True
