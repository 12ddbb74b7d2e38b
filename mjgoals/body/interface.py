"""The body interface: what the package needs of a body, and the registry of bodies by name.

A :class:`Body` describes one simulated body, in the spirit of a dm_control suite domain: its
joints, its rest posture, its touch sensors and where they sit, its hands, how to build its
``Physics`` and its ``dm_env`` environment in a mode (``"physics"`` | ``"kinematic"``), its
touch model and self-collision test, and hints for drawing and rendering it. The run loop, the
agents (through the environment's specs only), the benchmark, the analysis and the comparison
use a body only through this interface. A body is a frozen value: its ``name`` and ``params``
rebuild an equal one (``get_body(body.name, **body.params) == body``); every run directory
records both (docs/rundir.md), and analysis reads the body from there.

Optional capabilities are separate protocols, tested with ``isinstance``:
:class:`LineDrawing` (a body drawn as a polyline in the plane with its sensors on it: the
planar body's figures and videos). ``line_drawing(body)`` returns the body or a one-line
error naming the body.

The registry of bodies by name is :mod:`mjgoals.body.registry` (``get_body``, ``BODIES``); the
bodies and their values: docs/bodies.md.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from mjgoals.config import ConfigError

__all__ = ["Body", "CameraHints", "LineDrawing", "line_drawing"]


@dataclass(frozen=True)
class CameraHints:
    """How to look at a body.

    camera: the name of the model's camera that shows the whole body (a fixed MJCF camera);
    frame: ((x_min, y_min), (x_max, y_max)) in model units, the region every body point stays
    in (the body's reach), for figure axes and render framing; up: the model-frame axis that is
    "up" in a frame of that camera (3 floats); width, height: the default frame size in pixels.
    """

    camera: str
    frame: tuple[tuple[float, float], tuple[float, float]]
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    width: int = 320
    height: int = 240


@runtime_checkable
class Body(Protocol):
    """What a body provides (docs/bodies.md).

    Attributes (``J`` joints, ``n`` = ``n_sensors`` touch sensors, ``P`` body parts):

    * ``name`` (str): the registry name; ``params`` (dict of str -> JSON value): the keyword
      arguments of ``get_body(name, **params)`` that rebuild this body.
    * ``joint_names`` (J,) str, in action order; ``joint_ranges`` (J, 2) float64 [lo, hi] rad;
      ``rest_posture`` (J,) float64 rad (inside the ranges).
    * ``n_sensors`` (int); ``sensor_names`` (n,) str, the MJCF sites of the sensors.
    * ``body_parts`` (P,) str; ``sensor_parts`` (n,) int64 index into ``body_parts`` of the part
      each sensor sits on. ``hands`` (H,) str, in the order of the touch model's per-hand terms
      and of the hand positions.
    * ``position_dim`` (int): coordinates of a sensor position (2 in the plane, 3 in space).
    * ``camera``: :class:`CameraHints`.

    Methods:

    * ``agent_spec()``: the :class:`mjgoals.agent.agent.BodySpec` an agent learns from.
    * ``clip(angles)``: (J,) angles clipped to ``joint_ranges``.
    * ``sensor_positions(angles)``: (n, position_dim) float64 sensor positions of a posture
      (J,) rad, in model units, computed without a simulation.
    * ``physics(mode)``: a new dm_control ``Physics`` of the body in ``mode``.
    * ``environment(mode, *, touch_model=None, seed=None)``: a new ``dm_env`` environment
      (dm_control ``control.Environment``) whose observations hold ``joint_angles`` (J,) and
      ``touch`` (n,); its action is the (J,) target joint angles [rad].
    * ``touch_model(touch)``: the touch model of a ``[touch]`` config section (a
      :class:`mjgoals.config.TouchConfig`; None: the defaults); an object with ``n_sensors``,
      ``max_activation``, ``observe(physics, out) -> (n,)`` and ``hand_terms(sensor_xy,
      hand_xy) -> (H, n)``.
    * ``self_collision(physics)``: a callable ``() -> bool``, the body's self-collision test
      of the physics as it is now (docs/self_collision.md), to call after every body step.
    """

    name: str
    joint_names: tuple[str, ...]
    n_sensors: int
    sensor_names: tuple[str, ...]
    body_parts: tuple[str, ...]
    hands: tuple[str, ...]
    position_dim: int

    @property
    def params(self) -> dict[str, Any]: ...

    @property
    def joint_ranges(self) -> np.ndarray: ...

    @property
    def rest_posture(self) -> np.ndarray: ...

    @property
    def sensor_parts(self) -> np.ndarray: ...

    @property
    def camera(self) -> CameraHints: ...

    def agent_spec(self) -> Any: ...

    def clip(self, angles: np.ndarray) -> np.ndarray: ...

    def sensor_positions(self, angles: np.ndarray) -> np.ndarray: ...

    def physics(self, mode: str) -> Any: ...

    def environment(self, mode: str, *, touch_model: Any = None, seed: Any = None) -> Any: ...

    def touch_model(self, touch: Any = None) -> Any: ...

    def self_collision(self, physics: Any) -> Callable[[], bool]: ...


@runtime_checkable
class LineDrawing(Protocol):
    """The optional capability of a body drawn as one polyline in the plane (the planar body).

    * ``line_points`` (int): points of the body line (K); ``forward_kinematics(angles)``:
      (K, 2) float64 body-line points of a posture (J,) rad, model units.
    * ``sensor_arclength`` (n,) float64 in [0, 1]: where each sensor sits along the body line,
      a fraction of its length from the first point.
    * ``line_points_at(points, fractions)``: (len(fractions), 2) points at those fractions of
      the length along a (K, 2) body line.
    """

    line_points: int

    @property
    def sensor_arclength(self) -> np.ndarray: ...

    def forward_kinematics(self, angles: np.ndarray) -> np.ndarray: ...

    def line_points_at(self, points: np.ndarray, fractions: np.ndarray) -> np.ndarray: ...


def line_drawing(body: Body) -> LineDrawing:
    """``body`` if it can be drawn as a body line (:class:`LineDrawing`), else a one-line
    ConfigError naming the body."""
    if isinstance(body, LineDrawing):
        return body
    raise ConfigError(f"the {body.name} body has no planar body-line drawing")
