"""Off-screen rendering of the body and mp4 writing.

The renderer makes its own off-screen GL context for the backend ``select_gl_backend()``
chooses (``MUJOCO_GL`` if set, else egl, else osmesa), so it works whatever was imported
first: mujoco fixes its own default context type when it is first imported (with
``MUJOCO_GL`` unset that is GLFW, which needs a display), but this module does not use it.
dm_control does the same (its renderer is fixed when ``dm_control`` is first imported);
:func:`make_dm_control_context` makes dm_control's own context type for the chosen backend,
which the body's ``Physics.render`` (and so dm_control's ``pixels`` wrapper and Shimmy's
``render``) uses. Nothing in this module imports mujoco or dm_control at import time.
"""

from __future__ import annotations

import numpy as np

from mjgoals.gl import select_gl_backend

__all__ = [
    "Renderer",
    "RenderingError",
    "VideoWriter",
    "gl_available",
    "install_dm_control_contexts",
    "make_dm_control_context",
    "make_gl_context",
    "render_posture",
    "select_gl_backend",
    "write_video",
]


class RenderingError(RuntimeError):
    """No off-screen GL context could be made (one-line message saying what to set)."""


_HINT = "set MUJOCO_GL=egl (or MUJOCO_GL=osmesa) before starting Python"


def make_gl_context(width: int, height: int):
    """A current off-screen GL context (mujoco's EGL / OSMesa / GLFW ``GLContext``) for the
    chosen backend; ``RenderingError`` with a one-line hint if none can be made."""
    backend = select_gl_backend()
    try:
        if backend == "egl":
            from mujoco.egl import GLContext
        elif backend == "osmesa":
            from mujoco.osmesa import GLContext
        elif backend in ("glfw", "glx"):
            from mujoco.glfw import GLContext
        else:
            raise RenderingError(
                f"no off-screen GL backend (MUJOCO_GL={backend!r}; no EGL or OSMesa library "
                "found: install libegl1 or libosmesa6)"
            )
        ctx = GLContext(width, height)
        ctx.make_current()
    except RenderingError:
        raise
    except Exception as exc:  # noqa: BLE001 - any GL failure becomes one line
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise RenderingError(f"cannot create a {backend} GL context ({msg}); {_HINT}") from None
    return ctx


def _dm_control_context_class(backend: str | None):
    """dm_control's OpenGL context class for ``backend`` (imported now, not before)."""
    import importlib

    from dm_control import _render

    if backend in ("glfw", "glx"):
        backend = "glfw"
    if backend == _render.BACKEND:
        return _render.Renderer  # the class dm_control chose at import: the same backend
    where = {
        "egl": ("dm_control._render.pyopengl.egl_renderer", "EGLContext"),
        "osmesa": ("dm_control._render.pyopengl.osmesa_renderer", "OSMesaContext"),
        "glfw": ("dm_control._render.glfw_renderer", "GLFWContext"),
    }.get(backend or "")
    if where is None:
        raise RenderingError(
            f"no off-screen GL backend (MUJOCO_GL={backend!r}; no EGL or OSMesa library "
            "found: install libegl1 or libosmesa6)"
        )
    return getattr(importlib.import_module(where[0]), where[1])


def make_dm_control_context(max_width: int, max_height: int):
    """A dm_control OpenGL context (``dm_control._render``'s context type) with a frame buffer
    of up to ``max_width`` x ``max_height`` pixels, for the backend :func:`select_gl_backend`
    chooses. dm_control fixes its renderer when it is first imported: imported before mjgoals
    with ``MUJOCO_GL`` unset on a headless machine, it fixed GLFW, which needs a display; this
    context is made for the backend actually available, whatever was imported first.
    ``RenderingError`` (one line) if none can be made."""
    backend = select_gl_backend()
    try:
        cls = _dm_control_context_class(backend)
        return cls(max_width=int(max_width), max_height=int(max_height))
    except RenderingError:
        raise
    except Exception as exc:  # noqa: BLE001 - any GL failure becomes one line
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise RenderingError(
            f"cannot create dm_control's {backend} GL context ({msg}); {_HINT}"
        ) from None


def install_dm_control_contexts(physics) -> None:
    """Give a dm_control ``Physics`` its rendering contexts (``physics._contexts``, used by
    ``render``, ``Camera`` and so by the ``pixels`` wrapper and Shimmy's ``render``) on a GL
    context from :func:`make_dm_control_context`, not on the one dm_control fixed when it was
    first imported. ``RenderingError`` (one line) if no context can be made."""
    from dm_control import mujoco as dm_mujoco

    m = physics.model
    gl = make_dm_control_context(m.vis.global_.offwidth, m.vis.global_.offheight)
    try:
        mjr = dm_mujoco.wrapper.MjrContext(m, gl)
    except Exception as exc:  # noqa: BLE001 - any GL failure becomes one line
        gl.free()
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise RenderingError(f"cannot make MuJoCo's rendering context ({msg})") from None
    physics._contexts = dm_mujoco.engine.Contexts(gl=gl, mujoco=mjr)


def gl_available() -> tuple[bool, str]:
    """(True, backend) if an off-screen GL context can be created, else (False, reason)."""
    try:
        ctx = make_gl_context(16, 16)
    except RenderingError as exc:
        return False, str(exc)
    ctx.free()
    return True, select_gl_backend() or "?"


SENSOR_OFF_RGBA = np.array([0.45, 0.45, 0.5, 1.0])
SENSOR_ON_RGBA = np.array([1.0, 0.1, 0.05, 1.0])


def _camera(model, camera):
    import mujoco

    if isinstance(camera, mujoco.MjvCamera):
        return camera
    cam = mujoco.MjvCamera()
    if camera is None or (isinstance(camera, int) and camera < 0):
        mujoco.mjv_defaultFreeCamera(model, cam)
        return cam
    cam_id = camera if isinstance(camera, int) else model.camera(camera).id
    if not 0 <= cam_id < model.ncam:
        raise ValueError(f"camera id {cam_id} out of range [0, {model.ncam})")
    cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
    cam.fixedcamid = cam_id
    return cam


class Renderer:
    """Render frames of a body physics (``BodyPhysics``), sensor sites lit by activation.

    ``render(touch)``: touch is a (n_sensors,) activation vector (>= 0; 1 = fully lit, values
    are clipped to [0, 1] for the colour). Returns an (H, W, 3) uint8 frame. ``camera``: a
    camera name or id of the model, an ``mujoco.MjvCamera``, or None (free camera); default
    the scene's top-down ``"top"`` camera. Raises ``RenderingError`` (one line) if no
    off-screen GL context can be made.
    """

    def __init__(self, physics, width: int = 320, height: int = 240, camera="top"):
        import mujoco

        from mjgoals.body.model import site_ids

        self.physics = physics
        self._m = m = physics.model.ptr
        self._d = physics.data.ptr
        self.width, self.height = int(width), int(height)
        if not (0 < self.width <= m.vis.global_.offwidth) or not (
            0 < self.height <= m.vis.global_.offheight
        ):
            raise ValueError(
                f"frame size {self.width}x{self.height} outside 1..{m.vis.global_.offwidth} x "
                f"1..{m.vis.global_.offheight} (the model's offscreen buffer)"
            )
        self.camera = _camera(m, camera)
        self._sensor_ids, _ = site_ids(m)
        self._opt = mujoco.MjvOption()
        self._opt.sitegroup[:] = 0
        self._opt.sitegroup[2] = 1  # sensor sites
        self._pert = mujoco.MjvPerturb()
        self._gl = make_gl_context(self.width, self.height)
        self._scene = mujoco.MjvScene(m, maxgeom=2000)
        self._mjr = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_150.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._mjr)
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._buf = np.empty((self.height, self.width, 3), dtype=np.uint8)

    def render(self, touch=None) -> np.ndarray:
        """(H, W, 3) uint8 frame of the physics as it is now (a new array)."""
        import mujoco

        m = self._m
        saved = m.site_rgba[self._sensor_ids].copy()
        if touch is not None:
            a = np.clip(np.asarray(touch, dtype=np.float64), 0.0, 1.0)[:, None]
            m.site_rgba[self._sensor_ids] = (1 - a) * SENSOR_OFF_RGBA + a * SENSOR_ON_RGBA
        try:
            self._gl.make_current()
            mujoco.mjv_updateScene(
                m,
                self._d,
                self._opt,
                self._pert,
                self.camera,
                mujoco.mjtCatBit.mjCAT_ALL.value,
                self._scene,
            )
            mujoco.mjr_render(self._rect, self._scene, self._mjr)
            mujoco.mjr_readPixels(self._buf, None, self._rect, self._mjr)
        finally:
            m.site_rgba[self._sensor_ids] = saved
        return np.flipud(self._buf).copy()

    def close(self) -> None:
        if self._gl is not None:
            self._gl.make_current()
            self._mjr.free()
            self._gl.free()
            self._gl = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def render_posture(physics, touch=None, width: int = 320, height: int = 240, camera="top"):
    """One (H, W, 3) uint8 frame of ``physics`` as it is now, with sensors lit by ``touch``
    (n_sensors,) (or all unlit if None). For many frames use :class:`Renderer` (reuses the
    context)."""
    with Renderer(physics, width, height, camera) as r:
        return r.render(touch)


def _setup_ffmpeg() -> None:
    import imageio_ffmpeg
    import mediapy

    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())


def write_video(path, frames, fps: float = 30.0) -> None:
    """Write a sequence of (H, W, 3) uint8 frames to an mp4 (mediapy + imageio-ffmpeg's
    ffmpeg binary; no system ffmpeg needed)."""
    import mediapy

    _setup_ffmpeg()
    mediapy.write_video(
        str(path), list(frames) if not isinstance(frames, np.ndarray) else frames, fps=fps
    )


class VideoWriter:
    """Streaming mp4 writer: ``with VideoWriter(path, (H, W), fps) as w: w.add(frame)``."""

    def __init__(self, path, shape, fps: float = 30.0):
        import mediapy

        _setup_ffmpeg()
        self._w = mediapy.VideoWriter(str(path), shape=tuple(shape), fps=fps)

    def __enter__(self):
        self._w.__enter__()
        return self

    def add(self, frame) -> None:
        self._w.add_image(frame)

    def __exit__(self, *exc):
        return self._w.__exit__(*exc)
