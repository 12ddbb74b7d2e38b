"""Off-screen rendering of the body and mp4 writing.

``select_gl_backend()`` must run before mujoco / dm_control are imported (importing
``mjgoals.body`` does it). Nothing in this module imports mujoco at import time.
"""

from __future__ import annotations

import numpy as np

from mjgoals.gl import select_gl_backend

__all__ = [
    "Renderer",
    "VideoWriter",
    "gl_available",
    "render_posture",
    "select_gl_backend",
    "write_video",
]


def gl_available() -> tuple[bool, str]:
    """(True, backend) if an off-screen GL context can be created, else (False, reason)."""
    backend = select_gl_backend()
    if backend is None:
        return False, "no EGL or OSMesa library found (install libegl1 or libosmesa6)"
    try:
        import mujoco

        ctx = mujoco.GLContext(16, 16)
        ctx.make_current()
        ctx.free()
    except Exception as exc:  # pragma: no cover - depends on the machine
        return False, f"cannot create a {backend} GL context: {exc}"
    return True, backend


SENSOR_OFF_RGBA = np.array([0.45, 0.45, 0.5, 1.0])
SENSOR_ON_RGBA = np.array([1.0, 0.1, 0.05, 1.0])


class Renderer:
    """Render frames of a body physics (``BodyPhysics``), sensor sites lit by activation.

    ``render(touch)``: touch is a (30,) activation vector (>= 0; 1 = fully lit, values are
    clipped to [0, 1] for the colour). Returns an (H, W, 3) uint8 frame. The camera defaults to
    the scene's top-down ``"top"`` camera.
    """

    def __init__(self, physics, width: int = 320, height: int = 240, camera="top"):
        import mujoco

        from mjgoals.body.model import site_ids

        self.physics = physics
        self._m = physics.model.ptr
        self._d = physics.data.ptr
        self.camera = camera
        self._renderer = mujoco.Renderer(self._m, height=height, width=width)
        self._sensor_ids, _ = site_ids(self._m)
        self._opt = mujoco.MjvOption()
        self._opt.sitegroup[:] = 0
        self._opt.sitegroup[2] = 1  # sensor sites

    def render(self, touch=None) -> np.ndarray:
        m = self._m
        saved = m.site_rgba[self._sensor_ids].copy()
        if touch is not None:
            a = np.clip(np.asarray(touch, dtype=np.float64), 0.0, 1.0)[:, None]
            m.site_rgba[self._sensor_ids] = (1 - a) * SENSOR_OFF_RGBA + a * SENSOR_ON_RGBA
        try:
            self._renderer.update_scene(self._d, camera=self.camera, scene_option=self._opt)
            frame = self._renderer.render()
        finally:
            m.site_rgba[self._sensor_ids] = saved
        return frame

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def render_posture(physics, touch=None, width: int = 320, height: int = 240, camera="top"):
    """One (H, W, 3) uint8 frame of ``physics`` as it is now, with sensors lit by ``touch``
    (30,) (or all unlit if None). For many frames use :class:`Renderer` (reuses the context)."""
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
