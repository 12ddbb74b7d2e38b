"""The dm_control task of the body and ``load``, which builds the environment.

One environment step = one timestep of the agent's loop, on any body of the registry
(``load(body=...)``, docs/bodies.md; the planar body by default). Action: (J,) target joint
angles [rad] in the body's joint order (the planar body: 6, ``JOINT_NAMES``). Anything that is
not J finite numbers raises a ``ValueError``; values outside the joint ranges are clipped to
them (the action spec's bounds). Observations (float64, all copies): ``joint_angles`` (J,) rad,
``touch`` (n_sensors,) >= 0, ``hand_positions`` (2, d) [left, right] and ``sensor_positions``
(n_sensors, d), d = the body's ``position_dim`` (the planar body: body-plane link units, x
right, y up, torso (-1,0)-(1,0); the upper body: metres, world frame). ``observation_spec``
gives their real bounds.
"""

from __future__ import annotations

import collections

import numpy as np
from dm_control.rl import control
from dm_env import specs

from mjgoals.body import DEFAULT_CONTACTS, N_SENSORS, Body, PlanarBody, body_from_config, get_body
from mjgoals.body.physics import DEFAULT_SUBSTEPS, MODES

__all__ = ["LIMIT_TOLERANCE", "REACH", "BodyTask", "load", "make_env", "observation_bounds"]

LIMIT_TOLERANCE = 0.05
"""rad: in physics mode a joint may sit this far outside its range (measured maximum under the
three probes of ``scripts/bench.py tracking`` is well below it); kinematic mode: 0."""

REACH = np.array(PlanarBody.camera.frame)
"""[[x_min, y_min], [x_max, y_max]] of every body point: each arm (3 links) reaches 3 link
units around its shoulder at (-1, 0) / (1, 0)."""


def observation_bounds(
    mode: str, n_sensors: int = N_SENSORS, touch_max: float = np.inf, *, body: Body | None = None
) -> dict:
    """{name: (minimum, maximum)} float64 arrays of each observation's real bounds.

    joint_angles: the body's joint ranges (widened by ``LIMIT_TOLERANCE`` in physics mode);
    touch: [0, touch_max] (the touch model's ``max_activation``); hand_positions (2, d) and
    sensor_positions (n_sensors, d): the body's ``position_bounds`` ((d,) lo, (d,) hi) if it
    has them, else ``REACH`` (the planar body). ``body`` None: the planar body."""
    tol = LIMIT_TOLERANCE if mode == "physics" else 0.0
    ranges = (PlanarBody() if body is None else body).joint_ranges
    lo, hi = ranges[:, 0] - tol, ranges[:, 1] + tol
    reach = getattr(body, "position_bounds", None)
    reach = REACH if reach is None else np.asarray(reach, dtype=np.float64)
    hands = 2 if body is None else len(body.hands)
    return {
        "joint_angles": (lo, hi),
        "touch": (np.zeros(n_sensors), np.full(n_sensors, float(touch_max))),
        "hand_positions": (np.tile(reach[0], (hands, 1)), np.tile(reach[1], (hands, 1))),
        "sensor_positions": (np.tile(reach[0], (n_sensors, 1)), np.tile(reach[1], (n_sensors, 1))),
    }


class BodyTask(control.Task):
    """The body task: no reward (returns 0.0), no termination; the agent supplies its own goals.

    mode: ``"physics"`` | ``"kinematic"``; touch_model: any object with ``n_sensors`` and
    ``observe(physics, out) -> (n_sensors,)`` (default: the body's, the gaussian touch);
    contacts and substeps are used by ``load`` to build the physics (kept here for reference).
    ``body``: any :class:`mjgoals.body.Body` (default: the planar body of ``contacts``,
    ``substeps`` and ``n_sensors``).
    """

    def __init__(
        self,
        mode: str = "physics",
        touch_model=None,
        contacts: str = DEFAULT_CONTACTS,
        substeps: int = DEFAULT_SUBSTEPS,
        random=None,
        *,
        n_sensors: int = N_SENSORS,
        body: Body | None = None,
    ):
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
        # dm_control.suite.base.Task's seeding (its random state), without importing the
        # suite package (every suite domain: about 1.4 s at each start)
        self._random = (
            random if isinstance(random, np.random.RandomState) else (np.random.RandomState(random))
        )
        if body is None:
            body = PlanarBody.create(contacts=contacts, substeps=substeps, n_sensors=n_sensors)
        n = body.n_sensors
        if touch_model is None:
            touch_model = body.touch_model()
        got = getattr(touch_model, "n_sensors", None)
        if got != n or not callable(getattr(touch_model, "observe", None)):
            raise ValueError(
                f"touch_model must have observe(physics, out) and n_sensors == {n}; "
                f"got {type(touch_model).__name__} with n_sensors={got}"
            )
        self.mode = mode
        self.body = body
        self.touch_model = touch_model
        self.contacts = contacts
        self.substeps = int(substeps)
        self.n_sensors = n
        self._touch = np.zeros(n)
        self._spec = specs.BoundedArray(
            shape=(len(body.joint_names),),
            dtype=np.float64,
            minimum=body.joint_ranges[:, 0].copy(),
            maximum=body.joint_ranges[:, 1].copy(),
            name="target_joint_angles",
        )
        self._obs_spec = collections.OrderedDict(
            (name, specs.BoundedArray(lo.shape, np.float64, lo, hi, name=name))
            for name, (lo, hi) in observation_bounds(
                mode,
                n,
                getattr(touch_model, "max_activation", np.inf),
                body=None if isinstance(body, PlanarBody) else body,
            ).items()
        )

    def action_spec(self, physics):
        """(J,) float64 target joint angles [rad], bounded by the joint ranges: values outside
        are clipped to the range; anything that is not J finite numbers is a ``ValueError``."""
        return self._spec

    def observation_spec(self, physics):
        """Bounded specs of the observations (see :func:`observation_bounds`)."""
        return self._obs_spec

    @property
    def random(self) -> np.random.RandomState:
        """The task's ``numpy.random.RandomState`` (the task itself draws nothing)."""
        return self._random

    def after_step(self, physics) -> None:
        """Nothing after a step (no reward colouring)."""

    @property
    def sensor_map(self):
        """The body's (n_sensors, 2) body map (``BodySpec.sensor_map``), or None (the planar
        body: the sensors in order along one retina row)."""
        return getattr(self.body, "sensor_map", None)

    def initialize_episode(self, physics):
        """The body's rest posture, at rest."""
        physics.set_posture(self.body.rest_posture)

    def before_step(self, action, physics):
        physics.apply_target(action)

    def observe_touch(self, physics) -> np.ndarray:
        """The (n_sensors,) touch of the physics as it is now, in the task's preallocated
        buffer (overwritten by the next step), also written to the ``touch_NN`` user
        sensors in ``physics.data.sensordata``."""
        touch = self.touch_model.observe(physics, self._touch)
        physics.touch_sensordata()[:] = touch  # the touch_NN user sensors, for MuJoCo readers
        return touch

    def get_observation(self, physics):
        touch = self.observe_touch(physics)
        obs = collections.OrderedDict()
        obs["joint_angles"] = physics.joint_angles()
        obs["touch"] = touch.copy()
        obs["hand_positions"] = physics.hand_positions()
        obs["sensor_positions"] = physics.sensor_positions()
        return obs

    def get_reward(self, physics):
        return 0.0

    def fast_step(self, physics, action) -> np.ndarray:
        """One environment step without dm_env overhead; returns the (n_sensors,) touch in a
        preallocated array (overwritten next call) equal to env.step's ``touch`` observation.
        The action gets the same checks as ``env.step`` (``ValueError`` unless 6 finite
        numbers; clipped to the joint ranges). Joint angles: ``physics.data.qpos[:6]``;
        positions: ``physics.fast_positions()``."""
        physics.fast_step(action)
        return self.observe_touch(physics)


def load(
    mode: str = "physics",
    seed=None,
    sensor_layout: str = "uniform",
    contacts: str = DEFAULT_CONTACTS,
    touch_model=None,
    substeps: int = DEFAULT_SUBSTEPS,
    time_limit: float = float("inf"),
    step_limit: int | None = None,
    environment_kwargs: dict | None = None,
    *,
    n_sensors: int = N_SENSORS,
    body: str | Body | None = None,
) -> control.Environment:
    """Build the body environment (a ``dm_env.Environment``).

    body: the body, a :class:`mjgoals.body.Body` or a registry name (docs/bodies.md; a name
    other than ``"planar"`` is built with ``substeps``); None: the planar body of
    ``sensor_layout``, ``contacts``, ``substeps`` and ``n_sensors`` (which only it takes).

    mode: ``"physics"`` | ``"kinematic"``. seed: for the task's RandomState (the task itself
    draws nothing). sensor_layout: ``"uniform"`` | ``"uneven"`` | ``"uneven_text"``;
    n_sensors: how many sensors that layout places (30 in the paper; the default touch model
    then uses ``gap = n_sensors // 4``). contacts: ``"none"`` | ``"hands"`` | ``"all"``.
    substeps: MuJoCo steps (2 ms each) per env step in physics mode. step_limit: episode
    length in env steps (default: unlimited). The fast path:
    ``env.task.fast_step(env.physics, action)``. A bad argument is a ``ValueError`` naming it.
    """
    _check_load_arguments(seed, substeps, time_limit, step_limit, environment_kwargs)
    if body is None or body == "planar":
        body = PlanarBody.create(
            sensor_layout=sensor_layout, contacts=contacts, substeps=substeps, n_sensors=n_sensors
        )
    elif isinstance(body, str):
        body = get_body(body, substeps=substeps)
    elif not isinstance(body, Body):
        raise ValueError(f"body must be a body name or a Body, got {type(body).__name__}")
    substeps = int(getattr(body, "substeps", substeps))
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
    physics = body.physics(mode)
    task = BodyTask(mode, touch_model, contacts, substeps, random=seed, body=body)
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


MAX_SUBSTEPS = 100
"""The most MuJoCo steps per env step ``load`` accepts (the config's ``body.substeps`` bound):
one env step is one compiled call, which a signal cannot interrupt."""

ENVIRONMENT_KWARGS = ("flat_observation", "legacy_step")
"""The ``dm_control.rl.control.Environment`` options ``load`` passes on (the others it sets)."""


def _is_int(x) -> bool:
    return isinstance(x, int | np.integer) and not isinstance(x, bool | np.bool_)


def _check_load_arguments(seed, substeps, time_limit, step_limit, environment_kwargs) -> None:
    """ValueError naming the first of ``load``'s arguments that is not usable (mode, layout,
    contacts and the touch model are checked where they are used)."""
    _check_seed(seed)
    if _is_int(substeps) and not 1 <= substeps <= MAX_SUBSTEPS:
        raise ValueError(f"substeps must be in [1, {MAX_SUBSTEPS}], got {substeps}")
    _check_limits(time_limit, step_limit)
    _check_environment_kwargs(environment_kwargs)


def _check_seed(seed) -> None:
    if seed is None or isinstance(seed, np.random.RandomState):
        return
    if not (_is_int(seed) and 0 <= seed <= 2**32 - 1):
        raise ValueError(
            "seed must be None, an integer in [0, 2**32 - 1] or a numpy RandomState, "
            f"got {seed!r:.60}"
        )


def _check_limits(time_limit, step_limit) -> None:
    number = isinstance(time_limit, int | float | np.number) and not isinstance(time_limit, bool)
    if not number or not time_limit > 0:  # NaN fails "> 0" too
        raise ValueError(f"time_limit must be a number > 0 (inf: none), got {time_limit!r:.60}")
    if step_limit is not None and not (_is_int(step_limit) and step_limit >= 1):
        raise ValueError(f"step_limit must be None or an integer >= 1, got {step_limit!r:.60}")


def _check_environment_kwargs(kwargs) -> None:
    if kwargs is None:
        return
    if not isinstance(kwargs, dict):
        raise ValueError(f"environment_kwargs must be a dict, got {kwargs!r:.60}")
    unknown = sorted(set(map(str, kwargs)) - set(ENVIRONMENT_KWARGS))
    if unknown:
        raise ValueError(
            f"environment_kwargs: unknown option(s) {', '.join(unknown)} "
            f"(known: {', '.join(ENVIRONMENT_KWARGS)})"
        )


def make_env(cfg, mode: str | None = None) -> control.Environment:
    """The body environment of a run's config (a :class:`mjgoals.config.Config`): the body of
    ``[body]`` (:func:`mjgoals.body.body_from_config`) with its touch model of ``[touch]``,
    seeded with ``run.seed``; ``mode`` overrides ``cfg.body.mode``."""
    body = body_from_config(cfg)
    return body.environment(
        mode or cfg.body.mode, touch_model=body.touch_model(cfg.touch), seed=cfg.run.seed
    )
