"""The agent interface and the body an agent learns on (docs/agents.md).

An agent sees the body only through its specs (:class:`mjgoals.agent.agent.BodySpec`: joint
limits, rest posture, number of touch sensors) and through :class:`TrainingBody`, which moves
the run's environment one timestep per call and keeps the run's accounting: the timestep count
and the self-touch coverage of every body step (docs/benchmark.md). The runner then asks the
agent to ``recall`` each benchmark target.
"""

from __future__ import annotations

from typing import ClassVar, Protocol, runtime_checkable

import numpy as np

from mjgoals.agent.agent import BodySpec
from mjgoals.benchmark.coverage import CoverageCounter
from mjgoals.benchmark.geometry import hand_touch
from mjgoals.config import Config

__all__ = ["BodyAgent", "BodySpec", "TrainingBody"]


@runtime_checkable
class BodyAgent(Protocol):
    """What every agent implements (docs/agents.md).

    * ``create(cfg, spec, seed)``: a new agent for a body with ``spec``, its settings from
      ``cfg`` (its own config section), its randomness from ``seed`` (a SeedSequence: spawn
      children from it, one per consumer).
    * ``timestep``: body timesteps learnt from so far.
    * ``learn(body, timesteps)``: advance learning by exactly ``timesteps`` calls of
      ``body.step`` (the runner checks the count).
    * ``recall(target_touch, max_steps=K)``: the (T, n_joints) joint-angle commands [rad],
      1 <= T <= K, that should, executed from the rest posture, end in a touch matching
      ``target_touch`` (n_sensors,). It must not change the agent (no learning, no draws from
      the learning streams): the runner evaluates the benchmark in the middle of learning.
    * ``state_dict()`` / ``load_state_dict(d)``: everything needed to continue learning
      identically, as data: a flat dict of str -> numpy array, int, float, str or bool (saved
      as npz + JSON; never pickled). Random generators go in as their bit-generator state.
    """

    name: ClassVar[str]

    @classmethod
    def create(cls, cfg: Config, spec: BodySpec, seed: np.random.SeedSequence) -> BodyAgent: ...

    @property
    def timestep(self) -> int: ...

    def learn(self, body: TrainingBody, timesteps: int) -> None: ...

    def recall(self, target_touch: np.ndarray, *, max_steps: int) -> np.ndarray: ...

    def state_dict(self) -> dict: ...

    def load_state_dict(self, state: dict) -> None: ...


class TrainingBody:
    """The run's environment as an agent learns on it.

    ``step(command)`` is one timestep: the (n_joints,) joint-angle command [rad] (clipped to the
    joint limits; ``ValueError`` unless n_joints finite numbers) goes to the body, which moves
    (physics mode: ``body.substeps`` MuJoCo steps; kinematic: set directly) and returns the
    (n_sensors,) touch, a fresh array. ``reset()`` puts the body at its rest posture (not a
    timestep) and returns the touch there. ``posture`` (n_joints,) rad and ``positions()``
    (sensor_xy (n_sensors, 2), hand_xy (2, 2), link units) read the current state;
    ``self_collision()`` tests it (the test of docs/self_collision.md).

    Accounting: ``timestep`` counts steps; ``coverage.counts`` (2, n_sensors) counts, per hand
    [left, right], the steps at which that hand touched each sensor (docs/benchmark.md).
    """

    def __init__(self, env, *, coverage: CoverageCounter, self_collision=None) -> None:
        self.env = env
        self.task, self.physics = env.task, env.physics
        self.spec = BodySpec.from_env(env)
        self.coverage = coverage
        self._collision = self_collision
        self.timestep = 0

    def step(self, command) -> np.ndarray:
        touch = self.task.fast_step(self.physics, command)
        self.timestep += 1
        if touch.any():
            sens, hands = self.physics.fast_positions()
            self.coverage.update_hand_touch(hand_touch(sens, hands, self.coverage.touch_model))
        return touch.copy()

    def reset(self) -> np.ndarray:
        self.physics.set_posture(self.spec.rest)
        return self.task.observe_touch(self.physics).copy()

    @property
    def posture(self) -> np.ndarray:
        view = getattr(self.physics, "posture_view", None)  # a body's own posture buffer
        if view is not None:
            return view().copy()
        return self.physics.data.qpos[: self.spec.n_joints].copy()

    def positions(self) -> tuple[np.ndarray, np.ndarray]:
        sens, hands = self.physics.fast_positions()
        return sens.copy(), hands.copy()

    def self_collision(self) -> bool:
        return bool(self._collision()) if self._collision is not None else False
