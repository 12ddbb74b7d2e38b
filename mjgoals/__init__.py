"""mjgoals: a simulated body that learns to know itself through intrinsic goals.

A re-implementation, on MuJoCo physics, of Mannella et al. (2018), *Know Your Body Through
Intrinsic Goals*. ``mjgoals.load`` gives the body as a ``dm_env`` environment (``import
mjgoals.gym`` registers it with Gymnasium as ``mjgoals/Body-v0``); the agent lives in
``mjgoals.agent``, runs in ``mjgoals.run``.
"""

from mjgoals.gl import select_gl_backend

select_gl_backend()  # MUJOCO_GL must be set before mujoco / dm_control are imported

from mjgoals.task import load  # noqa: E402

__version__ = "0.1.0"
__all__ = ["load", "__version__"]
