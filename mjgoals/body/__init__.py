"""The simulated body: MJCF model, touch layer, physics and rendering helpers.

Importing this package selects an off-screen GL backend (``MUJOCO_GL``: egl, else osmesa)
before mujoco / dm_control are imported, unless ``MUJOCO_GL`` is already set.
"""

from mjgoals.body.rendering import select_gl_backend

select_gl_backend()

from mjgoals.body.model import (  # noqa: E402
    JOINT_NAMES,
    JOINT_RANGES,
    N_SENSORS,
    build_model,
    forward_kinematics,
    sensor_arclengths,
)
from mjgoals.body.touch import GaussianTouch, TouchModel  # noqa: E402

__all__ = [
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
