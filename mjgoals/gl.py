"""Choose the off-screen OpenGL backend before mujoco or dm_control is imported."""

from __future__ import annotations

import ctypes.util
import os


def _has_lib(*names: str) -> bool:
    return any(ctypes.util.find_library(n) for n in names)


def select_gl_backend() -> str | None:
    """Set ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM``) if the user has not; return the choice.

    Order: an explicit ``MUJOCO_GL`` wins; else an explicit ``PYOPENGL_PLATFORM`` of ``egl``
    or ``osmesa`` (PyOpenGL, hence mujoco's and dm_control's contexts, can then use no other);
    else ``egl`` where libEGL exists (Mesa's llvmpipe renders off-screen without a GPU); else
    ``osmesa`` (Debian ``libosmesa6``); else nothing.
    """
    chosen = os.environ.get("MUJOCO_GL")
    if not chosen:
        platform = os.environ.get("PYOPENGL_PLATFORM", "")
        if platform in ("egl", "osmesa"):
            chosen = platform
        elif _has_lib("EGL"):
            chosen = "egl"
        elif _has_lib("OSMesa"):
            chosen = "osmesa"
        else:
            return None
        os.environ["MUJOCO_GL"] = chosen
    if chosen in ("egl", "osmesa"):
        os.environ.setdefault("PYOPENGL_PLATFORM", chosen)
    return chosen
