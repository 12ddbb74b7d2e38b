"""The dm_control task of the body and ``load``, which builds the environment.

One environment step = one timestep of the agent's loop. Action: (6,) target joint angles [rad]
in ``JOINT_NAMES`` order, bounded by ``JOINT_RANGES``. Observations (float64, all copies):
``joint_angles`` (6,) rad, ``touch`` (30,), ``hand_positions`` (2, 2) [left, right] and
``sensor_positions`` (30, 2), in body-plane link units (x right, y up, torso (-1,0)-(1,0)).
"""

from __future__ import annotations

import collections

import numpy as np
from dm_control.rl import control
from dm_control.suite import base
from dm_env import specs

from mjgoals.body import model as body_model
from mjgoals.body.physics import DEFAULT_SUBSTEPS, MODES, BodyPhysics
from mjgoals.body.touch import GaussianTouch

__all__ = ["BodyTask", "load"]


class BodyTask(base.Task):
    """The body task: no reward (returns 0.0), no termination; the agent supplies its own goals.

    mode: ``"physics"`` | ``"kinematic"``; touch_model: any object with
    ``observe(physics, out) -> (30,)`` (default :class:`GaussianTouch`); contacts and substeps
    are used by ``load`` to build the physics (kept here for reference).
    """

    def __init__(
        self,
        mode: str = "physics",
        touch_model=None,
        contacts: str = body_model.DEFAULT_CONTACTS,
        substeps: int = DEFAULT_SUBSTEPS,
        random=None,
    ):
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
        super().__init__(random=random)
        self.mode = mode
        self.touch_model = touch_model if touch_model is not None else GaussianTouch()
        self.contacts = contacts
        self.substeps = int(substeps)
        self._touch = np.zeros(body_model.N_SENSORS)
        self._spec = specs.BoundedArray(
            shape=(6,),
            dtype=np.float64,
            minimum=body_model.JOINT_RANGES[:, 0].copy(),
            maximum=body_model.JOINT_RANGES[:, 1].copy(),
            name="target_joint_angles",
        )

    def action_spec(self, physics):
        """(6,) float64 target joint angles [rad], bounded by ``JOINT_RANGES``."""
        return self._spec

    def initialize_episode(self, physics):
        """Rest posture theta = 0, at rest."""
        physics.set_posture(body_model.REST_POSTURE)

    def before_step(self, action, physics):
        physics.apply_target(action)

    def get_observation(self, physics):
        self.touch_model.observe(physics, self._touch)
        obs = collections.OrderedDict()
        obs["joint_angles"] = physics.joint_angles()
        obs["touch"] = self._touch.copy()
        obs["hand_positions"] = physics.hand_positions()
        obs["sensor_positions"] = physics.sensor_positions()
        return obs

    def get_reward(self, physics):
        return 0.0

    def fast_step(self, physics, action) -> np.ndarray:
        """One environment step without dm_env overhead; returns the (30,) touch in a
        preallocated array (overwritten next call) equal to env.step's ``touch`` observation.
        Joint angles: ``physics.data.qpos[:6]``; positions: ``physics.fast_positions()``."""
        physics.fast_step(action)
        return self.touch_model.observe(physics, self._touch)


def load(
    mode: str = "physics",
    seed=None,
    sensor_layout: str = "uniform",
    contacts: str = body_model.DEFAULT_CONTACTS,
    touch_model=None,
    substeps: int = DEFAULT_SUBSTEPS,
    time_limit: float = float("inf"),
    step_limit: int | None = None,
    environment_kwargs: dict | None = None,
) -> control.Environment:
    """Build the body environment (a ``dm_env.Environment``).

    mode: ``"physics"`` | ``"kinematic"``. seed: for the task's RandomState (the task itself
    draws nothing). sensor_layout: ``"uniform"`` | ``"uneven"`` | ``"uneven_text"``.
    contacts: ``"none"`` | ``"hands"`` | ``"all"``. substeps: MuJoCo steps (2 ms each) per env
    step in physics mode. step_limit: episode length in env steps (default: unlimited).
    The fast path: ``env.task.fast_step(env.physics, action)``.
    """
    physics = BodyPhysics.from_body(mode, sensor_layout, contacts, substeps)
    task = BodyTask(mode, touch_model, contacts, substeps, random=seed)
    control_timestep = physics.model.opt.timestep * substeps
    if step_limit is not None:
        time_limit = step_limit * control_timestep
    kw = dict(environment_kwargs or {})
    return control.Environment(
        physics,
        task,
        time_limit=time_limit,
        n_sub_steps=substeps,
        **kw,
    )
