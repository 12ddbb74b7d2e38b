"""The paper's planar body behind the body interface (:class:`mjgoals.body.interface.Body`).

A torso from (-1, 0) to (1, 0) and two 3-joint arms in the horizontal plane, ``n_sensors``
touch sensors along the body line (docs/model.md, "The body, as the agent sees it"; the MJCF
and its construction: :mod:`mjgoals.body.model`). Parameters (``get_body("planar", ...)``):
``sensor_layout`` ("uniform" | "uneven" | "uneven_text"), ``n_sensors`` (30), ``contacts``
("none" | "hands" | "all", physics mode) and ``substeps`` (MuJoCo steps of 2 ms per timestep,
physics mode). Units: link lengths and radians. Values: docs/bodies.md.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from mjgoals.body import model as body_model
from mjgoals.body.interface import CameraHints
from mjgoals.config import ConfigError

__all__ = ["BODY_PARTS", "PlanarBody"]

BODY_PARTS: tuple[str, ...] = ("left_hand", "left_arm", "torso", "right_arm", "right_hand")
"""The planar body's parts, along the body line from the left hand tip: a hand is its arm's
distal link, an arm the upper and middle links."""

_PART_OF_SEGMENT = {
    "left_distal": 0,
    "left_middle": 1,
    "left_upper": 1,
    "world": 2,
    "right_upper": 3,
    "right_middle": 3,
    "right_distal": 4,
}

_PARAMS = ("sensor_layout", "n_sensors", "contacts", "substeps")


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


@dataclasses.dataclass(frozen=True)
class PlanarBody:
    """The planar body with its parameters (see the module docstring); build it with
    :meth:`create` (checks the parameters) or ``mjgoals.body.get_body("planar", ...)``.

    Implements :class:`mjgoals.body.interface.Body` and
    :class:`mjgoals.body.interface.LineDrawing` (the 8-point body line)."""

    sensor_layout: str = "uniform"
    n_sensors: int = body_model.N_SENSORS
    contacts: str = body_model.DEFAULT_CONTACTS
    substeps: int = 10

    name: ClassVar[str] = "planar"
    joint_names: ClassVar[tuple[str, ...]] = body_model.JOINT_NAMES
    body_parts: ClassVar[tuple[str, ...]] = BODY_PARTS
    hands: ClassVar[tuple[str, ...]] = body_model.HAND_SITES
    position_dim: ClassVar[int] = 2
    line_points: ClassVar[int] = 8
    camera: ClassVar[CameraHints] = CameraHints(
        camera="top", frame=body_model.REACH, up=(0.0, 1.0, 0.0), width=320, height=240
    )

    # ------------------------------------------------------------------ construction
    @classmethod
    def create(cls, **params: Any) -> PlanarBody:
        """The planar body of ``params`` (a subset of sensor_layout, n_sensors, contacts,
        substeps); a bad or unknown parameter is a one-line ConfigError."""
        unknown = sorted(set(params) - set(_PARAMS))
        if unknown:
            raise ConfigError(
                f"unknown parameter {unknown[0]!r} of the planar body; known: {', '.join(_PARAMS)}"
            )
        body = cls(**params)
        if body.sensor_layout not in body_model.SENSOR_LAYOUTS:
            raise ConfigError(
                f"planar body: sensor_layout must be one of "
                f"{', '.join(body_model.SENSOR_LAYOUTS)}, got {body.sensor_layout!r}"
            )
        if body.contacts not in body_model.CONTACT_POLICIES:
            raise ConfigError(
                f"planar body: contacts must be one of "
                f"{', '.join(body_model.CONTACT_POLICIES)}, got {body.contacts!r}"
            )
        try:
            n = body_model.check_n_sensors(body.n_sensors)
        except ValueError as exc:
            raise ConfigError(f"planar body: {exc}") from None
        s = body.substeps
        if isinstance(s, bool) or not isinstance(s, int | np.integer) or s < 1:
            raise ConfigError(f"planar body: substeps must be an integer >= 1, got {s!r}")
        return dataclasses.replace(body, n_sensors=n, substeps=int(s))

    @classmethod
    def from_config(cls, body: Any) -> PlanarBody:
        """The planar body of a ``[body]`` config section (:class:`mjgoals.config.BodyConfig`:
        its ``sensor_layout``, ``contacts`` and ``substeps``; 30 sensors)."""
        return cls.create(
            sensor_layout=body.sensor_layout, contacts=body.contacts, substeps=body.substeps
        )

    @property
    def params(self) -> dict[str, Any]:
        """The keyword arguments that rebuild this body (JSON values)."""
        return {k: getattr(self, k) for k in _PARAMS}

    # ------------------------------------------------------------------ joints and sensors
    @functools.cached_property
    def joint_ranges(self) -> np.ndarray:
        """(6, 2) float64 [lo, hi] joint limits [rad] in ``joint_names`` order (read-only)."""
        return _readonly(body_model.JOINT_RANGES)

    @functools.cached_property
    def rest_posture(self) -> np.ndarray:
        """(6,) float64: theta = 0, both arms straight out along the x axis (read-only)."""
        return _readonly(body_model.REST_POSTURE)

    @functools.cached_property
    def sensor_names(self) -> tuple[str, ...]:
        """(n,) the sensors' MJCF site names, ``sensor_00`` ... in sensor order."""
        return tuple(body_model.sensor_name(i) for i in range(self.n_sensors))

    @functools.cached_property
    def sensor_arclength(self) -> np.ndarray:
        """(n,) float64 in [0, 1]: each sensor's position along the body line, as a fraction of
        its length (8 links) from the left hand tip (read-only)."""
        s = body_model.sensor_arclengths(self.sensor_layout, self.n_sensors)
        return _readonly(s / body_model.BODY_LENGTH)

    @functools.cached_property
    def sensor_parts(self) -> np.ndarray:
        """(n,) int64 index into ``body_parts`` of the part each sensor sits on (a sensor on a
        joint belongs to the link that ends there, as its MJCF site does; read-only)."""
        s = body_model.sensor_arclengths(self.sensor_layout, self.n_sensors)
        parts = [_PART_OF_SEGMENT[body_model.sensor_placement(x)[0]] for x in s]
        return _readonly(np.array(parts, dtype=np.int64))

    def agent_spec(self):
        """The :class:`mjgoals.agent.agent.BodySpec` of this body (limits, rest, sensors)."""
        from mjgoals.agent.agent import BodySpec

        return BodySpec(
            n_sensors=self.n_sensors,
            lower=self.joint_ranges[:, 0].copy(),
            upper=self.joint_ranges[:, 1].copy(),
            rest=self.rest_posture.copy(),
        )

    def clip(self, angles) -> np.ndarray:
        """(6,) angles [rad] clipped to ``joint_ranges`` (a new array)."""
        return body_model.clip_angles(angles)

    def sensor_positions(self, angles) -> np.ndarray:
        """(n, 2) closed-form sensor positions [link units] of a (6,) posture [rad]."""
        return self.line_points_at(self.forward_kinematics(angles), self.sensor_arclength)

    # ------------------------------------------------------------------ the body line
    def forward_kinematics(self, angles) -> np.ndarray:
        """(8, 2) body line [L hand, L elbow2, L elbow1, L shoulder, R shoulder, R elbow1,
        R elbow2, R hand] of a (6,) posture [rad] (clipped first), link units."""
        return body_model.forward_kinematics(angles)

    def line_points_at(self, points, fractions) -> np.ndarray:
        """(len(fractions), 2) points at ``fractions`` (in [0, 1]) of the length of an (8, 2)
        body line."""
        f = np.asarray(fractions, dtype=np.float64)
        return body_model.chain_points_at(points, f * body_model.BODY_LENGTH)

    # ------------------------------------------------------------------ simulation
    def mjcf(self):
        """The body's ``mujoco.MjSpec`` (scene included), for building a model of its own."""
        return body_model.build_spec(self.sensor_layout, self.contacts, n_sensors=self.n_sensors)

    def physics(self, mode: str):
        """A new :class:`mjgoals.body.physics.BodyPhysics` in ``mode``."""
        from mjgoals.body.physics import BodyPhysics

        return BodyPhysics.from_body(
            mode, self.sensor_layout, self.contacts, self.substeps, n_sensors=self.n_sensors
        )

    def environment(self, mode: str, *, touch_model=None, seed=None):
        """A new ``dm_env`` environment of the body (:func:`mjgoals.task.load`) in ``mode``
        with ``touch_model`` (None: the default gaussian touch)."""
        from mjgoals.task import load

        return load(
            mode,
            seed=seed,
            sensor_layout=self.sensor_layout,
            contacts=self.contacts,
            touch_model=touch_model,
            substeps=self.substeps,
            n_sensors=self.n_sensors,
        )

    def touch_model(self, touch=None):
        """The touch model of a ``[touch]`` config section (:class:`mjgoals.config.TouchConfig`):
        ``model = "gaussian"`` (:class:`mjgoals.body.touch.GaussianTouch`) or ``"contact"``
        (:class:`mjgoals.body.contact_touch.ContactTouch`). None: the gaussian touch with
        ``gap = n_sensors // 4``. A ``gap`` of half the sensors or more is a ConfigError."""
        from mjgoals.body.contact_touch import ContactTouch
        from mjgoals.body.touch import GaussianTouch

        n = self.n_sensors
        if touch is None:
            return GaussianTouch(n_sensors=n, gap=n // 4)
        if 2 * touch.gap >= n:
            raise ConfigError(f"touch.gap = {touch.gap} must be < half the {n} sensors")
        if touch.model == "contact":
            return ContactTouch(sigma=touch.contact_sigma, gap=touch.gap, n_sensors=n)
        return GaussianTouch(
            sigma=touch.sigma, contact_distance=touch.contact_distance, gap=touch.gap, n_sensors=n
        )

    def self_collision(self, physics, *, method: str | None = None) -> Callable[[], bool]:
        """The self-collision test of ``physics`` (docs/self_collision.md): the body-line test
        in kinematic mode, MuJoCo's geoms in physics mode (``method`` overrides)."""
        from mjgoals.body.collision import make_self_collision

        return make_self_collision(physics, method=method)

    def compiled(self, physics, touch_model, self_collision):
        """The compiled body step (:class:`mjgoals.body.compiled.CompiledBody`) of ``physics``
        with ``touch_model`` and ``self_collision``, or None where one has no compiled form."""
        from mjgoals.body.compiled import CompiledBody

        return CompiledBody.build(physics, touch_model, self_collision)
