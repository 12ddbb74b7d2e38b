"""The simulated body: the body interface and its registry, MJCF model, touch layer, physics
and rendering helpers.

The package speaks of a body through :class:`Body` (``mjgoals.body.interface``), built by
name with :func:`get_body` (``BODIES``: the names) or from a config with
:func:`body_from_config` (docs/bodies.md).

Importing this package selects an off-screen GL backend (``MUJOCO_GL``: egl, else osmesa)
before mujoco / dm_control are imported, unless ``MUJOCO_GL`` is already set.
"""

from mjgoals.body.rendering import select_gl_backend

select_gl_backend()

from mjgoals.body.interface import Body, CameraHints, LineDrawing, line_drawing  # noqa: E402
from mjgoals.body.model import (  # noqa: E402
    DEFAULT_CONTACTS,
    JOINT_NAMES,
    JOINT_RANGES,
    N_SENSORS,
    build_model,
    forward_kinematics,
    sensor_arclengths,
)
from mjgoals.body.planar import PlanarBody  # noqa: E402
from mjgoals.body.registry import (  # noqa: E402
    BODIES,
    body_from_config,
    body_from_record,
    body_record,
    get_body,
)
from mjgoals.body.touch import GaussianTouch, TouchModel  # noqa: E402

__all__ = [
    "BODIES",
    "DEFAULT_CONTACTS",
    "Body",
    "CameraHints",
    "LineDrawing",
    "PlanarBody",
    "body_from_config",
    "body_from_record",
    "body_record",
    "get_body",
    "line_drawing",
    "JOINT_NAMES",
    "JOINT_RANGES",
    "N_SENSORS",
    "GaussianTouch",
    "TouchModel",
    "build_model",
    "forward_kinematics",
    "select_gl_backend",
    "sensor_arclengths",
]
