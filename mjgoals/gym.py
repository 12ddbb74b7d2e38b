"""A native Gymnasium interface to the body (optional extra: ``pip install 'mjgoals[gym]'``).

Importing this module registers the ids ``mjgoals/Body-v0`` (physics mode) and
``mjgoals/BodyKinematic-v0`` (kinematic mode) of the planar body, and
``mjgoals/UpperBody-v0`` / ``mjgoals/UpperBodyKinematic-v0`` of the 3-D upper body
(``body="upper-body"``: 10 joints, 376 taxels, positions (., 3) in metres; docs/bodies.md)::

    import gymnasium
    import mjgoals.gym  # noqa: F401  (registers the ids)

    env = gymnasium.make("mjgoals/Body-v0", contacts="hands", max_episode_steps=500)

``gymnasium.make("mjgoals.gym:mjgoals/Body-v0")`` imports the module itself.

* **Actions**: ``Box(-1, 1, (6,), float32)``, normalised: -1 / +1 are each joint's lower /
  upper limit (``target = lo + (a + 1) / 2 * (hi - lo)`` rad). Normalised because RL libraries
  (e.g. stable-baselines3's PPO) assume a symmetric unit box, and the joint ranges differ per
  joint. Values outside [-1, 1] are clipped; anything that is not 6 finite numbers is a
  ``ValueError``. :meth:`BodyEnv.to_joint_targets` converts.
* **Observations**: a ``Dict`` of float32 ``Box`` es with the real bounds:
  ``joint_angles`` (6,) within the joint ranges (physics mode: widened by
  ``mjgoals.task.LIMIT_TOLERANCE`` = 0.05 rad, the most a joint may sit outside a limit);
  ``touch`` (n_sensors,) in [0, the touch model's ``max_activation``]; ``hand_positions``
  (2, 2) and ``sensor_positions`` (n_sensors, 2) within the body's reach, x in [-4, 4],
  y in [-3, 3] link units.
  Values are clipped into the box (they are inside it up to float32 rounding).
* **Reset**: ``reset(seed=...)`` seeds ``np_random``; the start is the rest posture
  (deterministic) unless ``start="random"`` (constructor) or ``options={"start": "random"}``:
  a posture drawn uniformly in the joint ranges from ``np_random``.
* **Reward**: 0.0 by design (the model's drive is intrinsic). Add one with a wrapper: subclass
  :class:`IntrinsicReward` and define ``intrinsic_reward(obs, action, info) -> float``.
* **Episodes**: never terminate; ``max_episode_steps`` (default 1000 env steps = 20 s of
  simulated time in physics mode) truncates through Gymnasium's ``TimeLimit``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
except ModuleNotFoundError as exc:  # the optional extra is not installed
    if exc.name is None or exc.name.split(".")[0] != "gymnasium":
        raise
    raise ModuleNotFoundError(
        "mjgoals.gym needs Gymnasium, an optional extra: pip install 'mjgoals[gym]'",
        name=exc.name,
    ) from None

from mjgoals.body import DEFAULT_CONTACTS, N_SENSORS, PlanarBody, get_body
from mjgoals.body.physics import as_action
from mjgoals.task import load, observation_bounds

__all__ = ["BodyEnv", "IntrinsicReward", "register_envs", "make_touch_model"]

DEFAULT_MAX_EPISODE_STEPS = 1000
TOUCH_MODELS = ("gaussian", "contact")
STARTS = ("rest", "random")


def make_touch_model(touch_model, n_sensors: int):
    """``"gaussian"`` | ``"contact"`` | None (gaussian) | a touch-model object -> object."""
    if touch_model is None or touch_model == "gaussian":
        from mjgoals.body.touch import GaussianTouch

        return GaussianTouch(n_sensors=n_sensors, gap=n_sensors // 4)
    if touch_model == "contact":
        from mjgoals.body.contact_touch import ContactTouch

        return ContactTouch(n_sensors=n_sensors, gap=n_sensors // 4)
    if isinstance(touch_model, str):
        raise ValueError(f"unknown touch model {touch_model!r}; expected one of {TOUCH_MODELS}")
    return touch_model


class BodyEnv(gymnasium.Env):
    """The body as a ``gymnasium.Env`` (see the module docstring for spaces and semantics).

    Keyword arguments: ``mode`` ("physics" | "kinematic"), ``contacts`` ("none" | "hands" |
    "all"), ``sensor_layout`` ("uniform" | "uneven" | "uneven_text"), ``n_sensors`` (30),
    ``touch_model`` ("gaussian" | "contact" | an object), ``substeps`` (10), ``start``
    ("rest" | "random"), ``render_mode`` (None | "rgb_array"), ``width`` / ``height`` of
    rendered frames; ``body`` ("planar" | "upper-body": the body, docs/bodies.md; the upper
    body takes ``mode``, ``substeps``, ``start`` and the render options, its touch is its
    mode's own and ``touch_model`` "gaussian" means that one).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        *,
        mode: str = "physics",
        contacts: str = DEFAULT_CONTACTS,
        sensor_layout: str = "uniform",
        n_sensors: int = N_SENSORS,
        touch_model: Any = "gaussian",
        substeps: int = 10,
        start: str = "rest",
        render_mode: str | None = None,
        width: int = 320,
        height: int = 240,
        body: str = "planar",
    ) -> None:
        if start not in STARTS:
            raise ValueError(f"unknown start {start!r}; expected one of {STARTS}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; expected None or 'rgb_array'")
        if body == "planar":
            the_body = PlanarBody.create(n_sensors=n_sensors)
            n = the_body.n_sensors
            touch = make_touch_model(touch_model, n)
        else:
            the_body = get_body(body, substeps=substeps)
            n = the_body.n_sensors
            if touch_model is None or touch_model == "gaussian":
                touch = the_body.touch_model()
            elif isinstance(touch_model, str):
                raise ValueError(f"the {body} body's touch is its own: touch_model 'gaussian'")
            else:
                touch = touch_model
        touch_max = float(getattr(touch, "max_activation", np.inf))
        if not np.isfinite(touch_max):
            raise ValueError("the touch model needs a finite max_activation for a bounded Box")
        self._env = load(
            mode,
            sensor_layout=sensor_layout,
            contacts=contacts,
            touch_model=touch,
            substeps=substeps,
            n_sensors=n,
            body=None if body == "planar" else the_body,
        )
        self.body = the_body
        self.mode, self.start, self.render_mode = mode, start, render_mode
        self.n_sensors = n
        self._size = (int(width), int(height))
        self._renderer = None
        self._touch = np.zeros(n)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self._env.control_timestep())}
        lo, hi = self.task.body.joint_ranges[:, 0], self.task.body.joint_ranges[:, 1]
        self._lo, self._half = lo.copy(), (hi - lo) / 2.0
        self._n_joints = len(the_body.joint_names)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self._n_joints,), dtype=np.float32)
        bounds = observation_bounds(mode, n, touch_max, body=None if body == "planar" else the_body)
        self._bounds = {
            k: (lo_.astype(np.float32), hi_.astype(np.float32)) for k, (lo_, hi_) in bounds.items()
        }
        self.observation_space = spaces.Dict(
            {k: spaces.Box(lo_, hi_, dtype=np.float32) for k, (lo_, hi_) in self._bounds.items()}
        )

    # ------------------------------------------------------------------ the dm_env inside
    @property
    def physics(self):
        """The ``BodyPhysics`` (dm_control) underneath."""
        return self._env.physics

    @property
    def task(self):
        """The ``BodyTask`` underneath (its ``fast_step`` is what :meth:`step` calls)."""
        return self._env.task

    def to_joint_targets(self, action) -> np.ndarray:
        """Normalised action (6,) in [-1, 1] -> (6,) float64 target joint angles [rad]
        (clipped to [-1, 1] first; ``ValueError`` unless 6 finite numbers)."""
        j = self._n_joints
        if j == 6:
            a = as_action(action)
        else:
            try:
                a = np.ascontiguousarray(action, dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"action must be {j} finite numbers") from None
            if a.shape != (j,):
                raise ValueError(f"action must be {j} finite numbers; got shape {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be {j} finite numbers; got {a.tolist()}")
        return self._lo + (np.clip(a, -1.0, 1.0) + 1.0) * self._half

    def _observation(self, touch) -> dict:
        p = self.physics
        sens, hands = p.fast_positions()
        view = getattr(p, "posture_view", None)
        raw = {
            "joint_angles": p.data.qpos[:6] if view is None else view(),
            "touch": touch,
            "hand_positions": hands,
            "sensor_positions": sens,
        }
        return {k: _clip32(v, *self._bounds[k]) for k, v in raw.items()}

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            if not isinstance(seed, int | np.integer) or isinstance(seed, bool) or seed < 0:
                raise ValueError(f"seed must be None or an integer >= 0, got {seed!r:.60}")
            seed = int(seed)
        super().reset(seed=seed)
        start = (options or {}).get("start", self.start)
        if start not in STARTS:
            raise ValueError(f"unknown start {start!r}; expected one of {STARTS}")
        self._env.reset()
        if start == "random":
            lo, hi = self.task.body.joint_ranges[:, 0], self.task.body.joint_ranges[:, 1]
            self.physics.set_posture(self.np_random.uniform(lo, hi))
        self._touch = self.task.observe_touch(self.physics)
        return self._observation(self._touch), {}

    def step(self, action):
        self._touch = self.task.fast_step(self.physics, self.to_joint_targets(action))
        return self._observation(self._touch), 0.0, False, False, {}

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if not isinstance(self.body, PlanarBody):
            w, h = self._size
            return self.physics.render(h, w, camera_id=self.body.camera.camera)
        if self._renderer is None:
            from mjgoals.body.rendering import Renderer

            self._renderer = Renderer(self.physics, *self._size)
        return self._renderer.render(self._touch)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _clip32(v: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.clip(v.astype(np.float32), lo, hi)


class IntrinsicReward(gymnasium.Wrapper):
    """The place to add a reward: subclass and define ``intrinsic_reward(obs, action, info)``;
    ``step`` returns it instead of the body's 0.0. Example (reward any touch)::

        class TouchReward(IntrinsicReward):
            def intrinsic_reward(self, obs, action, info):
                return float(obs["touch"].sum() > 0.1)
    """

    def intrinsic_reward(self, obs, action, info) -> float:
        raise NotImplementedError("define intrinsic_reward(obs, action, info) in a subclass")

    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        return obs, float(self.intrinsic_reward(obs, action, info)), terminated, truncated, info


ENV_IDS = {
    "mjgoals/Body-v0": {"mode": "physics"},
    "mjgoals/BodyKinematic-v0": {"mode": "kinematic"},
    "mjgoals/UpperBody-v0": {"mode": "physics", "body": "upper-body"},
    "mjgoals/UpperBodyKinematic-v0": {"mode": "kinematic", "body": "upper-body"},
}
"""The registered ids and their constructor arguments."""


def register_envs() -> None:
    """Register the ids of :data:`ENV_IDS` with Gymnasium (idempotent)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="mjgoals.gym:BodyEnv",
                max_episode_steps=DEFAULT_MAX_EPISODE_STEPS,
                kwargs=dict(kwargs),
            )


register_envs()
