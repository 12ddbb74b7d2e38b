"""Off-screen rendering of the body (skipped only where no GL backend exists)."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mjgoals.body  # noqa: F401  (selects MUJOCO_GL first)
from mjgoals.body.rendering import Renderer, gl_available, render_posture, write_video
from mjgoals.task import load

_OK, _WHY = gl_available()
pytestmark = pytest.mark.skipif(not _OK, reason=f"no off-screen GL backend: {_WHY}")

LIMB = np.array([0.3, 0.35, 0.45]) * 255  # the visual limb colour (body.xml class "visual")


def _pixel(x, y, width=160, height=120):
    """(row, col) of body-plane point (x, y) in a frame of the scene's top camera (at
    (0, 0.4, 9) looking down, fovy 45; the body plane is 9 units below it)."""
    half_h = 9.0 * np.tan(np.radians(22.5))
    half_w = half_h * width / height
    return int(round((1 - (y - 0.4) / half_h) / 2 * height)), int(
        round((x / half_w + 1) / 2 * width)
    )


def _is_limb(frame, x, y) -> bool:
    r, c = _pixel(x, y)
    patch = frame[r - 2 : r + 3, c - 2 : c + 3].reshape(-1, 3).astype(float)
    return bool((np.abs(patch - LIMB).max(axis=1) < 40).any())


def test_render_one_frame_shows_the_body_where_it_is():
    env = load("kinematic")
    env.reset()
    rest = render_posture(env.physics, width=160, height=120)
    assert rest.shape == (120, 160, 3) and rest.dtype == np.uint8
    assert rest.std() > 2.0 and len(np.unique(rest.reshape(-1, 3), axis=0)) > 10
    # at rest both arms lie along the x axis: limb pixels there, none above
    assert _is_limb(rest, 2.5, 0.0) and _is_limb(rest, -2.5, 0.0) and _is_limb(rest, 0.0, 0.0)
    assert not _is_limb(rest, 1.0, 1.5)
    up = np.array([0.0, 0.0, 0.0, np.pi / 2, 0.0, 0.0])  # right arm straight up from (1, 0)
    env.task.fast_step(env.physics, up)
    raised = render_posture(env.physics, width=160, height=120)
    assert _is_limb(raised, 1.0, 1.5) and not _is_limb(raised, 2.5, 0.0)
    assert _is_limb(raised, -2.5, 0.0)  # the left arm stayed


def test_touched_sensors_are_lit_and_the_video_reads_back(tmp_path):
    import mediapy

    env = load("kinematic")
    env.reset()
    with Renderer(env.physics, 160, 120) as r:
        dark = r.render(np.zeros(30))
        lit = r.render(np.ones(30))
        assert np.abs(lit.astype(int) - dark).sum() > 0
        # red channel dominates where sensors are lit
        assert (lit[..., 0].astype(int) - lit[..., 2]).max() > 100
        assert (dark[..., 0].astype(int) - dark[..., 2]).max() < 60
        write_video(tmp_path / "v.mp4", [dark, lit, dark], fps=10)
    video = mediapy.read_video(str(tmp_path / "v.mp4"))
    assert video.shape == (3, 120, 160, 3)
    for got, want in zip(video, [dark, lit, dark], strict=True):
        assert np.abs(got.astype(float) - want).mean() < 6  # lossy codec, same picture
    assert np.abs(video[1].astype(float) - video[0]).mean() > 0.5


def test_bad_frame_size_is_a_value_error():
    env = load("kinematic")
    with pytest.raises(ValueError, match="frame size"):
        Renderer(env.physics, 5000, 100)


def test_rendering_works_when_dm_control_is_imported_first(tmp_path):
    code = """
import dm_control.suite  # noqa: F401  (first, with MUJOCO_GL unset)
from dm_control import mujoco as dm_mujoco  # noqa: F401
import numpy as np
import mjgoals
from mjgoals.body.rendering import render_posture
env = mjgoals.load("kinematic")
env.reset()
frame = render_posture(env.physics, width=64, height=48)
print("std", float(frame.std()))
"""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    root = Path(__file__).resolve().parents[1]
    env["PYTHONPATH"] = os.pathsep.join([str(root), env.get("PYTHONPATH", "")])
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, cwd=tmp_path, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert float(out.stdout.split("std")[1]) > 2.0


DM_CONTROL_PATH = """
import sys
first = sys.argv[1]
if first == "suite":
    import dm_control.suite  # noqa: F401  (first, with MUJOCO_GL unset: dm_control picks GLFW)
else:
    import shimmy  # noqa: F401  (imports dm_control first, the same way)
import numpy as np
import mjgoals
from dm_control.suite.wrappers import pixels
from shimmy import DmControlCompatibilityV0
size = {"height": 48, "width": 64, "camera_id": "top"}
env = mjgoals.load("kinematic")
env.reset()
frame = env.physics.render(**size)
assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8, (frame.shape, frame.dtype)
print("physics", float(frame.std()))
wrapped = pixels.Wrapper(mjgoals.load("kinematic"), pixels_only=False, render_kwargs=size)
obs = wrapped.reset().observation
assert obs["pixels"].shape == (48, 64, 3) and "touch" in obs
print("pixels", float(obs["pixels"].std()))
genv = DmControlCompatibilityV0(mjgoals.load("kinematic"), "rgb_array", size)
genv.reset(seed=0)
img = genv.render()
assert img.shape == (48, 64, 3), img.shape
print("shimmy", float(img.std()))
"""


@pytest.mark.parametrize("first", ["suite", "shimmy"])
def test_dm_controls_own_render_path_works_when_dm_control_is_imported_first(tmp_path, first):
    """``physics.render()``, dm_control's pixels wrapper and Shimmy's ``render()`` in a fresh
    interpreter that imported dm_control (directly, or through Shimmy) before mjgoals, with
    MUJOCO_GL unset: dm_control then fixed GLFW, which has no display here. (The module is
    skipped where no off-screen GL backend exists at all.)"""
    pytest.importorskip("gymnasium")
    try:
        import shimmy  # noqa: F401
    except ImportError as exc:  # shimmy, or one of its own imports, is missing
        pytest.skip(f"shimmy unavailable: {exc}")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    root = Path(__file__).resolve().parents[1]
    env["PYTHONPATH"] = os.pathsep.join([str(root), env.get("PYTHONPATH", "")])
    out = subprocess.run(
        [sys.executable, "-c", DM_CONTROL_PATH, first],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    stds = dict(line.split() for line in out.stdout.splitlines())
    assert set(stds) == {"physics", "pixels", "shimmy"}, out.stdout
    assert all(float(v) > 2.0 for v in stds.values()), stds  # a picture, not a blank frame


@pytest.mark.parametrize(
    "environ,chosen",
    [
        ({"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "egl"}, "osmesa"),  # the user's choice
        ({"PYOPENGL_PLATFORM": "osmesa"}, "osmesa"),  # PyOpenGL can use no other
        ({"PYOPENGL_PLATFORM": "egl"}, "egl"),
    ],
)
def test_the_backend_follows_the_users_settings(monkeypatch, environ, chosen):
    from mjgoals.gl import select_gl_backend

    for key in ("MUJOCO_GL", "PYOPENGL_PLATFORM"):
        monkeypatch.delenv(key, raising=False)
    for key, value in environ.items():
        monkeypatch.setenv(key, value)
    assert select_gl_backend() == chosen
    assert os.environ["MUJOCO_GL"] == chosen
    assert os.environ["PYOPENGL_PLATFORM"] == environ.get("PYOPENGL_PLATFORM", chosen)
