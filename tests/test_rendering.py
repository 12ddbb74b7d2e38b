"""Off-screen rendering of the body (skipped only where no GL backend exists)."""

import numpy as np
import pytest

import mjgoals.body  # noqa: F401  (selects MUJOCO_GL first)
from mjgoals.body.rendering import Renderer, gl_available, render_posture, write_video
from mjgoals.task import load

_OK, _WHY = gl_available()
pytestmark = pytest.mark.skipif(not _OK, reason=f"no off-screen GL backend: {_WHY}")


def test_render_one_frame_non_blank():
    env = load("kinematic")
    env.reset()
    touch = env.task.fast_step(env.physics, np.array([1.2, 1.0, 0.8, 1.2, 1.0, 0.8]))
    frame = render_posture(env.physics, touch, width=160, height=120)
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert frame.std() > 2.0  # not a uniform image
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 10


def test_touched_sensors_are_lit(tmp_path):
    env = load("kinematic")
    env.reset()
    with Renderer(env.physics, 160, 120) as r:
        dark = r.render(np.zeros(30))
        lit = r.render(np.ones(30))
        assert np.abs(lit.astype(int) - dark).sum() > 0
        # red channel dominates where sensors are lit
        assert (lit[..., 0].astype(int) - lit[..., 2]).max() > 100
        write_video(tmp_path / "v.mp4", [dark, lit, dark], fps=10)
    assert (tmp_path / "v.mp4").stat().st_size > 0
