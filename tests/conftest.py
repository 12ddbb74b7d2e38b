"""Choose the off-screen GL backend before any test module imports mujoco or dm_control."""

from mjgoals.gl import select_gl_backend

select_gl_backend()
