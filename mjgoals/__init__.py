"""mjgoals: a simulated body that learns to know itself through intrinsic goals.

A re-implementation, on MuJoCo physics, of Mannella et al. (2018), *Know Your Body Through
Intrinsic Goals*. ``mjgoals.load`` gives the body as a ``dm_env`` environment (``import
mjgoals.gym`` registers it with Gymnasium as ``mjgoals/Body-v0``); the agent lives in
``mjgoals.agent``, runs in ``mjgoals.run``.
"""

from mjgoals import numba_cache
from mjgoals.gl import select_gl_backend

# numba's cache of mjgoals' kernels keyed on the package's sources, installed before any
# kernel is decorated (docs/compiled_cache.md); numba itself is not imported here
numba_cache.configure()

select_gl_backend()  # MUJOCO_GL must be set before mujoco / dm_control are imported

__version__ = "0.1.0"
__all__ = ["load", "__version__"]


def __getattr__(name: str):
    # ``load`` is imported on first use: ``import mjgoals`` stays light, so the command line
    # is running (and catches Ctrl-C) before dm_control and mujoco load
    if name == "load":
        from mjgoals.task import load

        return load
    raise AttributeError(f"module 'mjgoals' has no attribute {name!r}")
