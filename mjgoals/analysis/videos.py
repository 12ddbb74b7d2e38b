"""Videos of the learnt skills: ``mjgoals video DIR``.

For each goal with a learnt target, the end-of-run agent recalls the skill from the rest posture
(no exploration, no learning; ``Agent.recall``) and the trajectory is rendered off-screen with
MuJoCo (sensor sites lit by their activation) into ``DIR/videos/goal_KK.mp4``, with the goal
number and whether it matched drawn in the frame. ``all_goals.mp4`` shows every goal side by
side on the goal map (goal 0 bottom-left, as in Fig 4; made only when every learnt goal is
rendered, not for a ``--goal`` subset), and ``timelapse.mp4`` (optional) shows
the body at the match events of the whole run, in order, from the logs alone.
"""

from __future__ import annotations

import functools
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mjgoals.analysis.data import map_cell
from mjgoals.errors import UserError
from mjgoals.run.loader import has_agent
from mjgoals.run.rundir import CHECKPOINT, RunDir, write_json

FPS = 30
HOLD_FRAMES = 20  # the last frame of each recall is held this long (the reached posture)
SIZE = (320, 240)  # per-goal videos
TILE = (160, 120)  # mosaic tiles
TIMELAPSE_FRAMES = 300


# ----------------------------------------------------------------------------- text overlay
@functools.lru_cache(maxsize=16)
def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()


def label(
    frame: np.ndarray, lines: list[tuple[str, tuple[int, int, int]]], size: int = 14
) -> np.ndarray:
    """Draw text lines (text, rgb) in the top-left corner on a dark box; returns a new frame."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    font = _font(size)
    y = 2
    for text, rgb in lines:
        box = draw.textbbox((4, y), text, font=font)
        draw.rectangle((box[0] - 2, box[1] - 1, box[2] + 2, box[3] + 1), fill=(20, 20, 20))
        draw.text((4, y), text, fill=rgb, font=font)
        y = box[3] + 3
    return np.asarray(img)


def _status(matched: bool) -> tuple[str, tuple[int, int, int]]:
    return ("matched", (90, 230, 90)) if matched else ("not matched", (255, 110, 90))


def downsample(frame: np.ndarray, factor: int) -> np.ndarray:
    """Block-mean downsampling by an integer factor (H and W must be multiples)."""
    if factor == 1:
        return frame
    h, w, c = frame.shape
    f = frame.reshape(h // factor, factor, w // factor, factor, c).mean(axis=(1, 3))
    return f.astype(np.uint8)


# ----------------------------------------------------------------------------- rendering
def _camera():
    """Free top-down camera framing the body's reachable area (x right, y up)."""
    import mujoco

    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = (0.0, 0.9, 0.0)
    cam.distance = 7.4
    cam.elevation = -90.0
    cam.azimuth = 90.0
    return cam


def _check_gl() -> str:
    from mjgoals.body.rendering import gl_available

    ok, what = gl_available()
    if not ok:
        raise UserError(f"cannot render videos: {what}")
    return what


def render_trajectory(renderer, physics, angles: np.ndarray, touch: np.ndarray) -> list:
    """One frame per row of ``angles`` (T, 6) rad with sensors lit by ``touch`` (T, 30)."""
    frames = []
    for a, t in zip(angles, touch, strict=True):
        physics.set_posture(a)
        frames.append(renderer.render(t))
    return frames


def render_videos(
    run_dir: Path,
    goals: list[int] | None = None,
    mode: str | None = None,
    timelapse: bool = False,
    mosaic: bool = True,
    size: tuple[int, int] | None = None,
    log: Callable[[str], None] | None = None,
) -> list[Path]:
    """Write the videos of a run into ``run_dir/videos``; return their paths.

    ``goals``: which goals (default every goal with a learnt target); ``mode``: body mode of the
    recall (default the run's); ``size``: (W, H) of the per-goal videos, even numbers.
    Timings go to ``videos/render.json`` (per-goal entries merged into what is there).
    """
    log = log or (lambda _m: None)
    rd = RunDir(Path(run_dir))
    cfg = rd.config()
    snaps = rd.snapshots()
    n = cfg.n_goals
    if not has_agent(rd.path):
        raise UserError(
            f"{rd.path}: missing {CHECKPOINT} (the learnt agent) - incomplete run directory?"
        )
    targets = np.asarray(snaps["targets"][-1])
    learnt = [k for k in range(n) if not np.isnan(targets[k]).any()]
    if goals is None:
        goals = learnt
    else:
        bad = [g for g in goals if not 0 <= g < n]
        if bad:
            raise UserError(f"--goal {bad[0]} out of range 0..{n - 1}")
        goals = sorted(set(goals))
        for g in goals:
            if g not in learnt:
                log(
                    f"warning: goal {g} has no learnt target; its video shows the untrained readout"
                )
    if not learnt:
        log(
            f"{rd.path}: no learnt goals (no goal has a target yet)"
            + ("; nothing to render" if not goals and not timelapse else "")
        )
    make_mosaic = bool(mosaic and goals and set(learnt) <= set(goals))
    if mosaic and goals and not make_mosaic:
        log(
            f"all_goals.mp4 not made: {len(set(learnt) & set(goals))} of {len(learnt)} learnt "
            "goals rendered (run without --goal for the mosaic)"
        )
    w, h = size or SIZE
    if w % 2 or h % 2:
        raise UserError(f"video size must be even, got {w}x{h}")
    backend = _check_gl()

    from mjgoals.body.rendering import Renderer, write_video
    from mjgoals.run.loader import load_agent, make_env

    out = rd.path / "videos"
    out.mkdir(exist_ok=True)
    agent = load_agent(rd.path)
    env = make_env(cfg, mode)
    physics = env.physics
    paths: list[Path] = []
    stats: dict = {
        "backend": backend,
        "mode": mode or cfg.body.mode,
        "size": [w, h],
        "fps": FPS,
        "goals": {},
    }
    tiles: dict[int, list[np.ndarray]] = {}
    tw, th = TILE
    factor = w // tw if (w % tw == 0 and h % th == 0 and w // tw == h // th) else 0
    t_render = 0.0
    n_frames = 0
    t_all = time.perf_counter()
    with Renderer(physics, w, h, camera=_camera()) as r, _tile_renderer(physics, factor) as rt:
        for g in goals:
            res = agent.recall(g, env)
            t0 = time.perf_counter()
            raw = render_trajectory(r, physics, res.joint_angles, res.touch)
            small = []
            if make_mosaic:
                if factor:
                    small = [downsample(f, factor) for f in raw]
                else:
                    small = render_trajectory(rt, physics, res.joint_angles, res.touch)
                small += [small[-1]] * HOLD_FRAMES
            raw += [raw[-1]] * HOLD_FRAMES
            t_render += time.perf_counter() - t0
            n_frames += len(res.joint_angles) * (2 if make_mosaic and not factor else 1)
            status = _status(res.matched)
            head = (f"goal {g}", (255, 255, 255))
            steps = (f"{res.steps} steps", (220, 220, 220))
            frames = [label(f, [head, status, steps], size=max(10, h // 16)) for f in raw]
            p = out / f"goal_{g:02d}.mp4"
            write_video(p, frames, fps=FPS)
            paths.append(p)
            if make_mosaic:
                tiles[g] = [
                    label(s, [(f"{g}", (255, 255, 255)), status], size=max(9, th // 11))
                    for s in small
                ]
            stats["goals"][str(g)] = {
                "matched": bool(res.matched),
                "steps": int(res.steps),
                "frames": len(frames),
                "learnt": g in learnt,
                "mode": stats["mode"],
                "size": [w, h],
            }
            log(
                f"goal {g:2d}: {'matched' if res.matched else 'not matched'} in {res.steps} "
                f"steps, {len(frames)} frames"
            )
        stats["per_goal_seconds"] = time.perf_counter() - t_all
        stats["render_fps"] = n_frames / t_render if t_render else None
        if make_mosaic:
            t0 = time.perf_counter()
            p = out / "all_goals.mp4"
            frames = mosaic_frames(tiles, n, cfg.goal_generator.grid_side, (th, tw))
            write_video(p, frames, fps=FPS)
            paths.append(p)
            stats["mosaic_seconds"] = time.perf_counter() - t0
            stats["mosaic_frames"] = len(frames)
        if timelapse:
            t0 = time.perf_counter()
            p = out / "timelapse.mp4"
            frames = timelapse_frames(rd, r, physics, h)
            write_video(p, frames, fps=FPS)
            paths.append(p)
            stats["timelapse_seconds"] = time.perf_counter() - t0
            stats["timelapse_frames"] = len(frames)
    stats["total_seconds"] = time.perf_counter() - t_all
    write_json(out / "render.json", _merge_stats(out / "render.json", stats))
    if stats["render_fps"]:
        log(
            f"{n_frames} frames rendered at {stats['render_fps']:.0f} frames/s ({backend}); "
            f"total {stats['total_seconds']:.1f} s"
        )
    return paths


def _merge_stats(path: Path, stats: dict) -> dict:
    """This invocation's stats over an earlier render.json: per-goal entries are merged (goals
    not rendered now keep theirs), other keys are this invocation's, mosaic/timelapse timings
    are kept when those videos were not remade."""
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError):
        old = {}
    if not isinstance(old, dict):
        old = {}
    goals = {**(old.get("goals") or {}), **stats["goals"]}
    return {**old, **stats, "goals": dict(sorted(goals.items(), key=lambda kv: int(kv[0])))}


class _Null:
    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


def _tile_renderer(physics, factor: int):
    """A second renderer at tile size, only when tiles cannot be downsampled from frames."""
    if factor:
        return _Null()
    from mjgoals.body.rendering import Renderer

    return Renderer(physics, TILE[0], TILE[1], camera=_camera())


def mosaic_frames(
    tiles: dict[int, list[np.ndarray]], n: int, side: int, tile_hw: tuple[int, int]
) -> np.ndarray:
    """(T, side*th, side*tw, 3): goal k's tile at map row k // side from the bottom, column
    k % side; shorter clips hold their last frame; goals without a clip stay dark."""
    th, tw = tile_hw
    length = max(len(v) for v in tiles.values())
    out = np.full((length, side * th, side * tw, 3), 30, dtype=np.uint8)
    for k in range(n):
        row, col = map_cell(k, side)
        r0, c0 = row * th, col * tw
        clip = tiles.get(k)
        if clip is None:
            out[:, r0 : r0 + th, c0 : c0 + tw] = label(
                np.full((th, tw, 3), 30, np.uint8),
                [(f"{k}: no skill", (160, 160, 160))],
                size=max(9, th // 11),
            )
            continue
        for i in range(length):
            out[i, r0 : r0 + th, c0 : c0 + tw] = clip[min(i, len(clip) - 1)]
        out[:, r0 : r0 + th, c0 + tw - 1] = 0  # thin grid lines
        out[:, r0 + th - 1, c0 : c0 + tw] = 0
    return out


def timelapse_frames(
    rd: RunDir, renderer, physics, h: int, count: int = TIMELAPSE_FRAMES
) -> list[np.ndarray]:
    """The body at ``count`` match events spread evenly over the run (posture and touch of the
    matching step), labelled with timestep, trial and goal."""
    m = rd.matches()
    if m["timestep"].size == 0:
        raise UserError(f"{rd.path}: no match events, nothing to show in a time-lapse")
    idx = np.unique(np.round(np.linspace(0, m["timestep"].size - 1, count)).astype(int))
    frames = []
    for i in idx:
        physics.set_posture(m["posture"][i])
        f = renderer.render(m["touch"][i])
        frames.append(
            label(
                f,
                [
                    (f"timestep {int(m['timestep'][i]):,}", (255, 255, 255)),
                    (f"trial {int(m['trial'][i])}, goal {int(m['goal'][i])}", (220, 220, 220)),
                ],
                size=max(10, h // 16),
            )
        )
    return frames
