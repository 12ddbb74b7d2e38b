"""Videos of the learnt skills: ``mjgoals video DIR``.

For each goal with a learnt target, the end-of-run agent recalls the skill from the rest posture
(no exploration, no learning; ``Agent.recall``, paper §5) and the trajectory is rendered
off-screen with MuJoCo into ``DIR/videos/goal_KK.mp4``:

- **frame** (default 1280x720): on the left the body, top-down, framed to its full reach (both
  arms at full stretch in every direction fit, so no posture is clipped); on the right a panel
  with the goal number, the step counter, the match label and the goal's touch pattern as a strip
  of the 30 sensors (left hand at the top, right hand at the bottom): the **target** column
  against the **now** column.
- **the goal's target touch** is the mean touch over the goal's last ``TARGET_MATCHES`` match
  events of the run (``matches.npz``): what touching this goal looked like when the agent
  reached it. On the body, the target sensors carry a green halo.
- **the body** is drawn from a render-only copy of the model (``render_model``): thick limbs,
  blue hands, sensors lit from grey through orange to red by their activation (clipped to 1) and
  grown with it. The model used by runs (``mjgoals/body/mjcf/body.xml``) is not changed.
- **timing**, the same in every video: the rest posture for ``INTRO_FRAMES`` (0.5 s), then one
  environment step every ``FRAMES_PER_STEP`` frames (10 steps/s, postures interpolated in joint
  space between steps), then the last posture held for ``HOLD_FRAMES`` (1 s). The "match" label
  (and a green border) appears at the frame where the matching step is reached, not before: the
  trial loop ends a recall at the step whose touch made the goal's SOM unit win above threshold
  (paper eq. 17), so that is the recall's last step. A recall that does not match runs its whole
  goal window and is labelled "no match" from its last step on.

``all_goals.mp4`` shows every goal on the goal map (goal 0 bottom-left, as in Fig 4), one
``TILE_HEIGHT``-high tile per goal on the same clock (shorter recalls hold their last posture).
It is made only when every learnt goal is rendered (not for a ``--goal`` subset).
``timelapse.mp4`` (optional) shows the body at match events spread over the whole run, from the
logs alone.

A body that is not drawn as a body line (not a :class:`mjgoals.body.LineDrawing`: the upper
body) is recalled and timed the same way and drawn in 3D by :mod:`mjgoals.analysis.skin_video`
(its fixed camera, taxels lit by activation, the target's halos, a per-part panel and the body
map; docs/report.md, "Videos of a body in 3D"); the planar drawing above is unchanged.

Files are H.264 mp4 (yuv420p, playable in browsers) written through mediapy with the
imageio-ffmpeg binary. Rendering runs in up to ``workers`` processes (default 2), one job per
goal video plus one for the mosaic. At the end ``DIR/report.html`` is refreshed
(:func:`mjgoals.analysis.report_page.write_report_page`).
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import functools
import multiprocessing
import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from mjgoals.analysis.data import map_cell
from mjgoals.body import Body, LineDrawing, get_body, line_drawing
from mjgoals.errors import UserError
from mjgoals.run.checkpoint import has_agent, load_agent
from mjgoals.run.rundir import (
    CHECKPOINT,
    VIDEOS,
    RunDir,
    atomic_output,
    output_dir,
    read_json,
    write_json,
)
from mjgoals.task import make_env

FPS = 20
INTRO_FRAMES = 10  # the rest posture, 0.5 s, before the skill starts
FRAMES_PER_STEP = 2  # one environment step per 2 frames: 10 steps/s
HOLD_FRAMES = 20  # the last posture held 1 s
SIZE = (1280, 720)  # (W, H) of the per-goal videos
MIN_SIZE = (320, 180)
TILE_HEIGHT = 256  # mosaic tiles: 256 px high, width from the body's aspect
TARGET_MATCHES = 20  # the target touch is the mean over this many of the goal's last matches
TIMELAPSE_FRAMES = 300
CRF = 20  # H.264 constant rate factor (lower = better)
PRESET = "veryfast"  # x264 preset

# render-only look (link-length units; the body is 8 long at rest)
LIMB_RADIUS = 0.11
TORSO_RADIUS = 0.13
HAND_RADIUS = 0.2
SENSOR_RADIUS = 0.085
SENSOR_GROWTH = 0.6  # a fully lit sensor is drawn (1 + SENSOR_GROWTH) times larger
HALO_RADIUS = 0.17
VIEW_MARGIN = 0.3  # beyond the hand's surface at full reach
LIMB_RGBA = (0.24, 0.28, 0.38, 1.0)
HAND_RGBA = (0.12, 0.45, 0.85, 1.0)
FLOOR_RGBA = (0.95, 0.95, 0.94, 1.0)
SENSOR_OFF = np.array([0.78, 0.8, 0.84])
SENSOR_MID = np.array([1.0, 0.62, 0.1])  # activation 0.5
SENSOR_ON = np.array([0.9, 0.05, 0.05])  # activation 1
HALO_RGB = np.array([0.15, 0.75, 0.3])
PANEL_BG = (30, 32, 40)
MATCH_RGB = (80, 220, 110)
MISS_RGB = (255, 110, 90)
TEXT_RGB = (235, 235, 235)
DIM_RGB = (150, 155, 165)


# ----------------------------------------------------------------------------- recall
@dataclasses.dataclass(frozen=True)
class Recalled:
    """One recalled skill: ``angles`` (T, 6) rad and ``touch`` (T, 30), row 0 the rest posture
    and then one row per body step; ``match_row`` is the row whose touch matched (the last row)
    or None if the goal window ran out. ``steps`` is the agent's count of active timesteps: one
    more than the body steps of a matched recall (the match is declared at the timestep that
    reads the last body step's touch)."""

    goal: int
    angles: np.ndarray
    touch: np.ndarray
    matched: bool
    steps: int

    @property
    def match_row(self) -> int | None:
        return len(self.angles) - 1 if self.matched else None


def recall_goal(agent, goal: int, env) -> Recalled:
    """The one place that recalls a skill (``Agent.recall``: readout only, from rest)."""
    res = agent.recall(goal, env)
    spec = agent.body  # the agent's BodySpec: its joints and sensors
    angles = np.asarray(res.joint_angles, dtype=np.float64).reshape(-1, spec.n_joints)
    touch = np.asarray(res.touch, dtype=np.float64).reshape(-1, spec.n_sensors)
    if len(angles) == 0 or len(angles) != len(touch):
        raise UserError(f"goal {goal}: the recall returned no trajectory")
    return Recalled(goal, angles, touch, bool(res.matched), int(res.steps))


def goal_targets(matches: dict[str, np.ndarray], n_goals: int, last: int = TARGET_MATCHES):
    """(n_goals, 30) target touch per goal: the mean touch over the goal's ``last`` latest match
    events (``matches.npz``); rows of goals that never matched are NaN."""
    goal = np.asarray(matches["goal"]).astype(int)
    touch = np.asarray(matches["touch"], dtype=np.float64)
    out = np.full((n_goals, touch.shape[1]), np.nan)
    for k in range(n_goals):
        rows = np.flatnonzero(goal == k)
        if rows.size:
            out[k] = touch[rows[-last:]].mean(axis=0)
    return out


# ----------------------------------------------------------------------------- timeline
def timeline(n_rows: int) -> np.ndarray:
    """(F,) trajectory position (fractional row) of every frame of a recall of ``n_rows`` rows:
    ``INTRO_FRAMES`` at row 0, ``FRAMES_PER_STEP`` frames per step ending exactly on each row,
    ``HOLD_FRAMES`` at the last row."""
    moves = [
        r - 1 + (j + 1) / FRAMES_PER_STEP for r in range(1, n_rows) for j in range(FRAMES_PER_STEP)
    ]
    last = float(n_rows - 1)
    return np.array([0.0] * INTRO_FRAMES + moves + [last] * HOLD_FRAMES)


def first_frame_at(n_rows: int, row: int) -> int:
    """Index of the first frame of :func:`timeline` that shows ``row``."""
    return INTRO_FRAMES - 1 + FRAMES_PER_STEP * row if row > 0 else 0


def n_frames(n_rows: int) -> int:
    """Frames of a recall's video: ``INTRO_FRAMES + FRAMES_PER_STEP * (n_rows - 1) +
    HOLD_FRAMES``."""
    return INTRO_FRAMES + FRAMES_PER_STEP * (n_rows - 1) + HOLD_FRAMES


def pose_at(rec: Recalled, pos: float) -> tuple[np.ndarray, np.ndarray]:
    """(angles (6,), touch (30,)) at a fractional row: angles interpolated linearly, touch of
    the last row reached."""
    lo = int(np.floor(pos))
    hi = min(lo + 1, len(rec.angles) - 1)
    f = pos - lo
    angles = rec.angles[lo] if f == 0 else (1 - f) * rec.angles[lo] + f * rec.angles[hi]
    return angles, rec.touch[lo]


# ----------------------------------------------------------------------------- body view
VIEW_CAMERA = "mjgoals_view"
"""The render model's camera (:func:`render_model`)."""


def view_box(body: Body | None = None) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) body-plane box holding every reachable posture of ``body`` (default:
    the planar body): each arm's reach (the shoulder-to-hand distance at rest, arm straight) in
    every direction around its shoulder, plus the hand's radius and ``VIEW_MARGIN``."""
    body = body or get_body()
    pts = line_drawing(body).forward_kinematics(body.rest_posture)
    shoulders = pts[[3, 4]]
    reach = max(np.linalg.norm(pts[0] - pts[3]), np.linalg.norm(pts[7] - pts[4]))
    r = reach + HAND_RADIUS + VIEW_MARGIN
    return (
        float(shoulders[:, 0].min() - r),
        float(shoulders[:, 0].max() + r),
        float(shoulders[:, 1].min() - r),
        float(shoulders[:, 1].max() + r),
    )


def body_width(height: int, body: Body | None = None) -> int:
    """Width in pixels (even) of a body view ``height`` px high that holds :func:`view_box` of
    ``body`` (default: the planar body)."""
    x0, x1, y0, y1 = view_box(body)
    return 2 * int(np.ceil(height * (x1 - x0) / (y1 - y0) / 2))


def render_model(body: Body, max_size: tuple[int, int] = SIZE):
    """A render-only MjModel of the planar ``body``: collision geoms hidden, limbs
    ``LIMB_RADIUS`` thick, hands ``HAND_RADIUS`` blue spheres, sensor sites raised above the
    limbs (always visible from the top), a green target halo site under each sensor
    (``halo_KK``), a flat floor, an orthographic free camera whose view height is the
    :func:`view_box` height."""
    import mujoco

    line_drawing(body)  # the planar body's drawing (a one-line error for another body)
    spec = get_body(body.name, **{**body.params, "contacts": "none"}).mjcf()
    for g in spec.geoms:
        if g.name == "floor":
            g.material = ""
            g.rgba = FLOOR_RGBA
        elif g.name == "torso_visual":
            g.size = [TORSO_RADIUS, 0, 0]
            g.rgba = LIMB_RGBA
        elif g.name.endswith("_visual"):
            g.size = [LIMB_RADIUS, 0, 0]
            g.rgba = LIMB_RGBA
        elif g.name in ("left_hand", "right_hand"):
            g.size = [HAND_RADIUS, 0, 0]
            g.rgba = HAND_RGBA
            g.group = 1
        else:
            g.group = 3  # hidden (MjvOption shows geom groups 0-2)
    sensors = [s for s in spec.sites if s.name.startswith("sensor_")]
    for s in sensors:
        parent = s.parent
        halo = parent.add_site(name="halo_" + s.name.removeprefix("sensor_"))
        halo.pos = [s.pos[0], s.pos[1], 0.25]
        halo.type = mujoco.mjtGeom.mjGEOM_SPHERE
        halo.size = [HALO_RADIUS, 0, 0]
        halo.group = 2
        s.pos = [s.pos[0], s.pos[1], 0.35]
        s.size = [SENSOR_RADIUS, 0, 0]
    for light in list(spec.lights):
        spec.delete(light)  # headlight only: even lighting, cheaper on llvmpipe
    x0, x1, y0, y1 = view_box(body)
    spec.visual.global_.fovy = y1 - y0  # orthographic: view height in length units
    # the view: a fixed orthographic camera straight above the box's centre, image x along the
    # body's x, fovy its height in length units (MuJoCo's free camera ignores fovy in
    # orthographic mode from mujoco 4.2 on; a fixed camera's fovy means the same in every version)
    view = spec.worldbody.add_camera(name=VIEW_CAMERA, pos=[(x0 + x1) / 2, (y0 + y1) / 2, 10.0])
    view.proj = mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC
    view.fovy = y1 - y0
    spec.visual.global_.offwidth = max(int(max_size[0]), 640)
    spec.visual.global_.offheight = max(int(max_size[1]), 480)
    spec.visual.headlight.ambient = [0.55, 0.55, 0.55]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    spec.visual.quality.numslices = 16  # coarser spheres: about half the render time on
    spec.visual.quality.numstacks = 8  # llvmpipe, no visible difference at these sizes
    return spec.compile()


def activation_rgb(a: np.ndarray) -> np.ndarray:
    """(n, 3) rgb in [0, 1] for activations ``a`` (n,): grey at 0, orange at 0.5, red at 1."""
    a = np.clip(np.nan_to_num(np.asarray(a, dtype=np.float64)), 0.0, 1.0)[:, None]
    lo = SENSOR_OFF + (SENSOR_MID - SENSOR_OFF) * np.minimum(a * 2, 1.0)
    return np.where(a <= 0.5, lo, SENSOR_MID + (SENSOR_ON - SENSOR_MID) * (a * 2 - 1))


class BodyView:
    """Off-screen MuJoCo renderer of the render-only body at ``width`` x ``height``.

    ``render(angles, touch, target)``: angles (6,) rad; touch (n,) activations (lit by
    intensity); target (n,) or None (green halos, opacity by intensity). Returns (H, W, 3)
    uint8. ``body``: the planar body drawn (default: ``get_body()``)."""

    def __init__(self, width: int, height: int, body: Body | None = None):
        import mujoco

        body = body or get_body()
        self._mj = mujoco
        self.model = render_model(body, (width, height))
        self.data = mujoco.MjData(self.model)
        self._qadr = np.array(
            [self.model.joint(j).qposadr[0] for j in body.joint_names], dtype=np.int64
        )
        self._sensor_ids = np.array(
            [self.model.site(s).id for s in body.sensor_names], dtype=np.int64
        )
        self._halo_ids = np.array(
            [self.model.site("halo_" + s.removeprefix("sensor_")).id for s in body.sensor_names],
            dtype=np.int64,
        )
        self.n_sensors = body.n_sensors
        self.width, self.height = int(width), int(height)
        self._renderer = mujoco.Renderer(self.model, height=height, width=width)
        self._camera = VIEW_CAMERA
        self._opt = mujoco.MjvOption()
        self._opt.sitegroup[:] = 0
        self._opt.sitegroup[2] = 1

    def render(self, angles, touch, target=None) -> np.ndarray:
        m, d = self.model, self.data
        d.qpos[self._qadr] = np.asarray(angles, dtype=np.float64)
        self._mj.mj_kinematics(m, d)
        self._mj.mj_camlight(m, d)  # the view camera's pose (mj_kinematics leaves cameras)
        a = np.clip(np.nan_to_num(np.asarray(touch, dtype=np.float64)), 0.0, 1.0)
        m.site_rgba[self._sensor_ids, :3] = activation_rgb(a)
        m.site_rgba[self._sensor_ids, 3] = 1.0
        m.site_size[self._sensor_ids, 0] = SENSOR_RADIUS * (1 + SENSOR_GROWTH * a)
        t = np.zeros(self.n_sensors) if target is None else np.asarray(target, dtype=np.float64)
        t = np.clip(np.nan_to_num(t), 0.0, 1.0)
        m.site_rgba[self._halo_ids, :3] = HALO_RGB
        m.site_rgba[self._halo_ids, 3] = 0.85 * t
        m.site_group[self._halo_ids] = np.where(t > 0.02, 2, 5)  # group 5 is not drawn
        self._renderer.update_scene(d, camera=self._camera, scene_option=self._opt)
        return self._renderer.render()

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# ----------------------------------------------------------------------------- drawing
@functools.lru_cache(maxsize=16)
def text_font(size: int):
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
    font = text_font(size)
    pad = max(2, size // 4)
    y = pad
    for text, rgb in lines:
        box = draw.textbbox((pad + 2, y), text, font=font)
        draw.rectangle(
            (box[0] - pad, box[1] - pad // 2, box[2] + pad, box[3] + pad // 2), fill=PANEL_BG
        )
        draw.text((pad + 2, y), text, fill=rgb, font=font)
        y = box[3] + pad
    return np.array(img)  # writable


def border(frame: np.ndarray, rgb: tuple[int, int, int], width: int) -> np.ndarray:
    """The frame with a ``width``-px border of colour ``rgb`` (a copy)."""
    out = frame.copy()
    out[:width], out[-width:], out[:, :width], out[:, -width:] = rgb, rgb, rgb, rgb
    return out


def rgb255(rgb: np.ndarray) -> tuple[int, int, int]:
    return tuple(int(round(255 * float(v))) for v in rgb)


def status_text(rec: Recalled, row: int) -> tuple[str, tuple[int, int, int]] | None:
    """The match label shown when the trajectory is at ``row``: None before the last row."""
    if row < len(rec.angles) - 1:
        return None
    if rec.matched:
        return f"MATCH at step {row}", MATCH_RGB
    return f"no match by step {row}", MISS_RGB


def draw_panel(
    width: int,
    height: int,
    *,
    title: str,
    lines: list[tuple[str, tuple[int, int, int]]],
    target: np.ndarray | None,
    now: np.ndarray,
    note: str,
) -> np.ndarray:
    """(H, W, 3) uint8 side panel: a title, text lines, the sensor strip of ``now``'s n sensors
    (target against now, sensor 0 = left hand tip at the top) and a note at the bottom."""
    from PIL import Image, ImageDraw

    img = Image.new("RGB", (width, height), PANEL_BG)
    draw = ImageDraw.Draw(img)
    pad = max(4, height // 40)
    big, mid, small = (
        text_font(max(12, height // 14)),
        text_font(max(10, height // 26)),
        text_font(max(8, height // 44)),
    )
    y = pad
    draw.text((pad, y), title, fill=TEXT_RGB, font=big)
    y = draw.textbbox((pad, y), title, font=big)[3] + pad // 2
    line_h = draw.textbbox((0, 0), "Ag", font=mid)[3] + pad // 3  # fixed: no layout shift
    for text, rgb in lines:
        draw.text((pad, y), text, fill=rgb, font=mid)
        y += line_h
    y += pad // 2
    # the strip
    note_lines = wrap_text(draw, note, small, width - 2 * pad)
    note_h = len(note_lines) * (draw.textbbox((0, 0), "Ag", font=small)[3] + 2) + pad
    head_h = draw.textbbox((0, 0), "Ag", font=small)[3] + 4
    top = y + head_h
    n_s = len(now)
    cell_h = max(2, (height - note_h - top - pad) // n_s)
    label_w = draw.textbbox((0, 0), "29 R hand", font=small)[2] + pad
    col_w = max(6, (width - 2 * pad - label_w - pad) // 2)
    cx = (pad + label_w, pad + label_w + col_w + pad // 2)
    draw.text((cx[0], y), "target", fill=MATCH_RGB, font=small)
    draw.text((cx[1], y), "now", fill=rgb255(SENSOR_MID), font=small)
    t = np.zeros(n_s) if target is None else np.clip(np.nan_to_num(target), 0.0, None)
    if t.max() > 0.0:  # the target's pattern, relative to its peak (a mean of matches is weaker)
        t = t / t.max()
    now_rgb = activation_rgb(now)
    names = {0: "0 L hand", n_s - 1: f"{n_s - 1} R hand"}
    for i in range(n_s):
        y0 = top + i * cell_h
        y1 = y0 + cell_h - (1 if cell_h > 3 else 0)
        tr = (
            PANEL_BG if target is None else rgb255((1 - t[i]) * SENSOR_OFF * 0.35 + t[i] * HALO_RGB)
        )
        draw.rectangle((cx[0], y0, cx[0] + col_w, y1), fill=tr)
        draw.rectangle((cx[1], y0, cx[1] + col_w, y1), fill=rgb255(now_rgb[i]))
        if i in names or (i % 5 == 0 and i < n_s - 2):
            draw.text((pad, y0), names.get(i, str(i)), fill=DIM_RGB, font=small)
    if target is None:
        draw.text((cx[0] + 2, top + 2), "none", fill=DIM_RGB, font=small)
    y = top + n_s * cell_h + pad
    for line in note_lines:
        draw.text((pad, y), line, fill=DIM_RGB, font=small)
        y = draw.textbbox((pad, y), line, font=small)[3] + 2
    return np.asarray(img)


def wrap_text(draw, text: str, font, width: int) -> list[str]:
    lines, cur = [], ""
    for word in text.split():
        trial = f"{cur} {word}".strip()
        if cur and draw.textbbox((0, 0), trial, font=font)[2] > width:
            lines.append(cur)
            cur = word
        else:
            cur = trial
    return [*lines, cur] if cur else lines


def goal_frames(
    view: BodyView, rec: Recalled, target: np.ndarray | None, size: tuple[int, int]
) -> Iterator[np.ndarray]:
    """The frames of one goal's video, (H, W, 3) uint8 each, ``n_frames(len(rec.angles))``."""
    w, h = size
    bw = body_width(h)
    pw = w - bw
    frame = np.empty((h, w, 3), np.uint8)
    last = None
    note = (
        f"target: mean touch over the goal's last {TARGET_MATCHES} matches of the run "
        "(matches.npz), also shown as green halos on the body. now: the touch at this step. "
        f"One step every {FRAMES_PER_STEP} frames ({FPS // FRAMES_PER_STEP} steps/s)."
    )
    bw_px = max(3, h // 90)
    panels: dict[tuple[int, bool], np.ndarray] = {}  # one panel per row (and label state)
    for pos in timeline(len(rec.angles)):
        if pos != last:
            row = int(np.floor(pos))
            angles, touch = pose_at(rec, pos)
            body = view.render(angles, touch, target)
            st = status_text(rec, row) if pos == row else None
            if st is not None:
                body = border(body, st[1], bw_px)
            key = (row, st is not None)
            if key not in panels:
                lines = [(f"step {row} of {len(rec.angles) - 1}", TEXT_RGB)]
                lines.append(st if st else ("rest posture" if row == 0 else "", DIM_RGB))
                panels[key] = draw_panel(
                    pw,
                    h,
                    title=f"goal {rec.goal}",
                    lines=lines,
                    target=target,
                    now=touch,
                    note=note,
                )
            frame[:, :bw] = body
            frame[:, bw:] = panels[key]
            last = pos
        yield frame


def mosaic_frames(
    view: BodyView, recs: dict[int, Recalled], targets: np.ndarray, n: int, side: int
) -> Iterator[np.ndarray]:
    """Frames (side*th, side*tw, 3) of the goal map: goal k's tile at map row k // side from the
    bottom, column k % side, all on the same clock; shorter clips hold their last frame; goals
    without a clip stay dark with a note. Tiles are re-rendered only when their pose changes."""
    th, tw = view.height, view.width
    canvas = np.full((side * th, side * tw, 3), 30, np.uint8)
    lines = {k: timeline(len(r.angles)) for k, r in recs.items()}
    length = max(len(v) for v in lines.values())
    fsize = max(10, th // 12)
    for k in range(n):
        if k not in recs:
            r0, c0 = (v * s for v, s in zip(map_cell(k, side), (th, tw), strict=True))
            canvas[r0 : r0 + th, c0 : c0 + tw] = label(
                np.full((th, tw, 3), 30, np.uint8), [(f"{k}: no skill", DIM_RGB)], size=fsize
            )
    shown: dict[int, float] = {}
    for i in range(length):
        for k, rec in recs.items():
            tl = lines[k]
            pos = float(tl[min(i, len(tl) - 1)])
            if shown.get(k) == pos:
                continue
            shown[k] = pos
            angles, touch = pose_at(rec, pos)
            tile = view.render(angles, touch, targets[k])
            row = int(pos)
            st = status_text(rec, row) if pos == row else None
            text = [(f"{k}", TEXT_RGB)]
            if st is not None:
                tile = border(tile, st[1], max(3, th // 50))
                text.append(("match" if rec.matched else "no match", st[1]))
            tile = label(tile, text, size=fsize)
            tile[:, -1] = 0
            tile[-1, :] = 0
            r0, c0 = (v * s for v, s in zip(map_cell(k, side), (th, tw), strict=True))
            canvas[r0 : r0 + th, c0 : c0 + tw] = tile
        yield canvas


# ----------------------------------------------------------------------------- writing
def write_mp4(path: Path, frames, shape_hw: tuple[int, int], fps: float = FPS) -> int:
    """Stream frames (H, W, 3) uint8 into an H.264 mp4 (yuv420p, browser-playable) through
    mediapy and the imageio-ffmpeg binary; returns the frame count. Written to a temporary
    name, then renamed."""
    import imageio_ffmpeg
    import mediapy

    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    count = 0
    with atomic_output(path) as tmp:  # a killed or failed encode leaves the old file
        try:
            with mediapy.VideoWriter(
                str(tmp),
                shape=tuple(shape_hw),
                fps=fps,
                codec="h264",
                crf=CRF,
                ffmpeg_args=["-preset", PRESET, "-movflags", "+faststart"],
            ) as w:
                for f in frames:
                    w.add_image(f)
                    count += 1
        except (RuntimeError, BrokenPipeError) as exc:  # the encoder died (disk full, ...)
            raise UserError(f"cannot write {path}: the video encoder failed ({exc})") from None
    return count


@dataclasses.dataclass(frozen=True)
class _Job:
    kind: str  # "goal" | "mosaic"
    path: Path
    body: Body
    size: tuple[int, int]
    recs: tuple[Recalled, ...]
    targets: np.ndarray  # (n_goals, 30)
    n_goals: int
    side: int
    postures: np.ndarray | None = None  # (n_goals, J): a 3D body's target insets


def is_line_body(body: Body) -> bool:
    """Whether ``body`` is drawn as a body line (the planar video); any other body gets the 3D
    video of :mod:`mjgoals.analysis.skin_video`."""
    return isinstance(body, LineDrawing)


def _run_job(job: _Job) -> dict:
    """Render one video (in a worker process or inline); returns its stats."""
    t0 = time.perf_counter()
    if not is_line_body(job.body):
        from mjgoals.analysis.skin_video import run_skin_job

        count = run_skin_job(job)
        return {"frames": count, "seconds": time.perf_counter() - t0}
    w, h = job.size
    if job.kind == "goal":
        rec = job.recs[0]
        target = job.targets[rec.goal]
        target = None if np.isnan(target).any() else target
        with BodyView(body_width(h, job.body), h, job.body) as view:
            count = write_mp4(job.path, goal_frames(view, rec, target, job.size), (h, w))
    else:
        recs = {r.goal: r for r in job.recs}
        with BodyView(w, h, job.body) as view:
            count = write_mp4(
                job.path,
                mosaic_frames(view, recs, job.targets, job.n_goals, job.side),
                (job.side * h, job.side * w),
            )
    return {"frames": count, "seconds": time.perf_counter() - t0}


def _run_jobs(jobs: list[_Job], workers: int) -> Iterator[tuple[_Job, dict]]:
    if workers <= 1 or len(jobs) <= 1:
        for j in jobs:
            yield j, _run_job(j)
        return
    ctx = multiprocessing.get_context("spawn")  # no GL context or numba state is inherited
    with cf.ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=ctx) as pool:
        futures = {pool.submit(_run_job, j): j for j in jobs}
        for fut in cf.as_completed(futures):
            yield futures[fut], fut.result()


def _check_gl() -> str:
    from mjgoals.body.rendering import gl_available

    ok, what = gl_available()
    if not ok:
        raise UserError(f"cannot render videos: {what}")
    return what


def check_size(size: tuple[int, int]) -> tuple[int, int]:
    """(W, H) of a goal video, checked: even, at least ``MIN_SIZE``, wide enough for the body
    view plus a side panel of at least a quarter of the height."""
    w, h = (int(v) for v in size)
    if w % 2 or h % 2:
        raise UserError(f"video size must be even, got {w}x{h}")
    if w < MIN_SIZE[0] or h < MIN_SIZE[1]:
        raise UserError(f"video size {w}x{h} is below the minimum {MIN_SIZE[0]}x{MIN_SIZE[1]}")
    if w - body_width(h) < h // 4:
        raise UserError(
            f"video size {w}x{h} is too narrow: the body view needs {body_width(h)} px and the "
            f"side panel {h // 4} px at height {h}"
        )
    return w, h


def render_videos(
    run_dir: Path,
    goals: list[int] | None = None,
    mode: str | None = None,
    timelapse: bool = False,
    mosaic: bool = True,
    size: tuple[int, int] | None = None,
    log: Callable[[str], None] | None = None,
    *,
    workers: int | None = None,
    report: bool = True,
) -> list[Path]:
    """Write the videos of a run into ``run_dir/videos``; return their paths.

    ``goals``: which goals (default every goal with a learnt target); ``mode``: body mode of the
    recall (default the run's); ``size``: (W, H) of the per-goal videos (default ``SIZE``);
    ``workers``: rendering processes (default min(2, CPUs)); ``report``: refresh
    ``run_dir/report.html`` at the end. Timings go to ``videos/render.json`` (per-goal entries
    merged into what is there).
    """
    log = log or (lambda _m: None)
    t_all = time.perf_counter()
    rd = RunDir(Path(run_dir))
    cfg = rd.config()
    n = cfg.n_goals
    learnt = _learnt_goals(_final_targets(rd), n_goals=n)
    goals = _goals_to_render(goals, learnt, n_goals=n, log=log)
    if not learnt:
        log(_no_learnt_note(rd.path, nothing=not (goals or timelapse)))
    make_mosaic = _mosaic_wanted(mosaic, goals=goals, learnt=learnt, log=log)
    body = rd.body()
    if is_line_body(body):
        w, h = check_size(size or SIZE)
    else:
        from mjgoals.analysis.skin_video import check_skin_size

        w, h = check_skin_size(size or SIZE)
    workers = _check_workers(workers)
    backend = _check_gl()

    out = output_dir(rd.path, VIDEOS)  # a real directory, never a link (docs/rundir.md)
    agent = load_agent(rd.path)
    env = make_env(cfg, mode)
    matches = rd.matches()
    targets = goal_targets(matches, n)
    recs, recall_seconds = _recall_goals(agent, goals, env)
    stats = _render_stats(
        backend=backend,
        mode=mode or cfg.body.mode,
        size=(w, h),
        tile=_tile(body),
        workers=workers,
        recall_seconds=recall_seconds,
    )
    jobs = _jobs(
        recs,
        out=out,
        body=body,
        size=(w, h),
        targets=targets,
        mosaic_side=cfg.goal_generator.grid_side if make_mosaic else 0,
    )
    if not is_line_body(body):
        from mjgoals.analysis.skin_video import goal_target_postures

        postures = goal_target_postures(matches, n)
        jobs = [dataclasses.replace(j, postures=postures) for j in jobs]
        stats.update(view="3d", body=body.name, camera=body.camera.camera)
    paths = _render_jobs(jobs, workers, stats=stats, learnt=learnt, log=log)
    stats["videos_seconds"] = time.perf_counter() - t_all
    if timelapse:
        paths.append(_render_timelapse(rd, body, size=(w, h), targets=targets, stats=stats))
    stats["total_seconds"] = time.perf_counter() - t_all
    write_json(out / "render.json", _merge_stats(out / "render.json", stats))
    if goals:
        log(_summary_line(len(goals), mosaic=make_mosaic, stats=stats))
    if report:
        from mjgoals.analysis.report_page import write_report_page

        write_report_page(rd.path)
    return paths


def _recall_goals(agent, goals: list[int], env) -> tuple[dict[int, Recalled], float]:
    """Each goal's recall by ``agent`` on ``env`` (:func:`recall_goal`), and their time in s."""
    t0 = time.perf_counter()
    recs = {g: recall_goal(agent, g, env) for g in goals}
    return recs, time.perf_counter() - t0


def _no_learnt_note(path: Path, *, nothing: bool) -> str:
    """The note for a run without learnt goals; ``nothing``: no video is asked for either."""
    return f"{path}: no learnt goals (no goal has a target yet)" + (
        "; nothing to render" if nothing else ""
    )


def _summary_line(n_videos: int, *, mosaic: bool, stats: dict) -> str:
    """The closing log line: how many videos, in what time, with what backend and processes."""
    return (
        f"{n_videos} goal videos{' + mosaic' if mosaic else ''} in "
        f"{stats['videos_seconds']:.1f} s ({stats['backend']}, {stats['processes']} processes); "
        f"total {stats['total_seconds']:.1f} s"
    )


def _final_targets(rd: RunDir) -> np.ndarray:
    """The run's last snapshot of the goals' target postures (n_goals, J); the run must have
    its learnt agent."""
    snaps = rd.snapshots()
    if not has_agent(rd.path):
        raise UserError(
            f"{rd.path}: missing {CHECKPOINT} (the learnt agent) - incomplete run directory?"
        )
    return np.asarray(snaps["targets"][-1])


def _learnt_goals(targets: np.ndarray, *, n_goals: int) -> list[int]:
    """The goals whose target posture in ``targets`` (n_goals, J) is learnt (not NaN)."""
    return [k for k in range(n_goals) if not np.isnan(targets[k]).any()]


def _goals_to_render(
    goals: list[int] | None, learnt: list[int], *, n_goals: int, log: Callable[[str], None]
) -> list[int]:
    """The goals asked for, checked and sorted (default: the learnt ones); an unlearnt goal is
    rendered with a warning."""
    if goals is None:
        return learnt
    bad = [g for g in goals if not 0 <= g < n_goals]
    if bad:
        raise UserError(f"--goal {bad[0]} out of range 0..{n_goals - 1}")
    goals = sorted(set(goals))
    for g in goals:
        if g not in learnt:
            log(f"warning: goal {g} has no learnt target; its video shows the untrained readout")
    return goals


def _mosaic_wanted(
    mosaic: bool, *, goals: list[int], learnt: list[int], log: Callable[[str], None]
) -> bool:
    """Whether to make ``all_goals.mp4``: asked for, and every learnt goal is rendered (a
    ``--goal`` subset would show the others as having no skill)."""
    make = bool(mosaic and goals and set(learnt) <= set(goals))
    if mosaic and goals and not make:
        log(
            f"all_goals.mp4 not made: {len(set(learnt) & set(goals))} of {len(learnt)} learnt "
            "goals rendered (run without --goal for the mosaic)"
        )
    return make


def _check_workers(workers: int | None) -> int:
    """The number of rendering processes: ``workers``, checked, or min(2, CPUs)."""
    if workers is None:
        return min(2, os.cpu_count() or 1)
    if workers < 1:
        raise UserError(f"workers must be >= 1, got {workers}")
    return workers


def _jobs(
    recs: dict[int, Recalled],
    *,
    out: Path,
    body: Body,
    size: tuple[int, int],
    targets: np.ndarray,
    mosaic_side: int,
) -> list[_Job]:
    """One job per goal video (W, H) ``size`` of the recalls ``recs``, after the mosaic (the
    longest job) on a ``mosaic_side`` x ``mosaic_side`` goal map if that is not 0.
    ``targets``: (n_goals, n_sensors) target touch; ``body``: the planar body drawn."""
    n = targets.shape[0]
    jobs = [
        _Job("goal", out / f"goal_{g:02d}.mp4", body, size, (r,), targets, n, 0)
        for g, r in recs.items()
    ]
    if mosaic_side:
        mosaic = _Job(
            "mosaic",
            out / "all_goals.mp4",
            body,
            _tile(body),
            tuple(recs.values()),
            targets,
            n,
            mosaic_side,
        )
        jobs.insert(0, mosaic)
    return jobs


def _tile(body: Body) -> tuple[int, int]:
    """(W, H) of a mosaic tile: ``TILE_HEIGHT`` high, as wide as ``body``'s view needs."""
    if not is_line_body(body):
        from mjgoals.analysis.skin_video import tile_size

        return tile_size(body)
    return body_width(TILE_HEIGHT, body), TILE_HEIGHT


def _render_stats(
    *,
    backend: str,
    mode: str,
    size: tuple[int, int],
    tile: tuple[int, int],
    workers: int,
    recall_seconds: float,
) -> dict:
    """The settings part of ``render.json`` and the recall time; the other timings are added
    as they are measured."""
    return {
        "backend": backend,
        "mode": mode,
        "size": list(size),
        "tile": list(tile),
        "fps": FPS,
        "timing": {
            "intro_frames": INTRO_FRAMES,
            "frames_per_step": FRAMES_PER_STEP,
            "hold_frames": HOLD_FRAMES,
        },
        "target": f"mean touch over each goal's last {TARGET_MATCHES} matches (matches.npz)",
        "workers": workers,
        "recall_seconds": recall_seconds,
        "goals": {},
    }


def _render_jobs(
    jobs: list[_Job], workers: int, *, stats: dict, learnt: list[int], log: Callable[[str], None]
) -> list[Path]:
    """Render ``jobs`` in up to ``workers`` processes; their stats go into ``stats`` (per goal,
    under "goals"); returns the videos' paths, sorted."""
    stats["processes"] = min(workers, len(jobs)) if len(jobs) > 1 else 1
    paths: list[Path] = []
    for job, st in _run_jobs(jobs, workers):
        paths.append(job.path)
        if job.kind == "mosaic":
            stats["mosaic_seconds"] = st["seconds"]
            stats["mosaic_frames"] = st["frames"]
            continue
        rec = job.recs[0]
        stats["goals"][str(rec.goal)] = _goal_stats(rec, st, learnt=learnt, stats=stats)
        log(
            f"goal {rec.goal:2d}: {'matched' if rec.matched else 'not matched'} at body step "
            f"{len(rec.angles) - 1} ({rec.steps} agent timesteps), {st['frames']} frames"
        )
    paths.sort()
    return paths


def _goal_stats(rec: Recalled, st: dict, *, learnt: list[int], stats: dict) -> dict:
    """One goal video's entry of ``render.json``: its recall, frames and time (``st``), with
    this render's mode and size (from ``stats``)."""
    return {
        "matched": rec.matched,
        "steps": rec.steps,
        "body_steps": len(rec.angles) - 1,
        "frames": st["frames"],
        "match_frame": None
        if rec.match_row is None
        else first_frame_at(len(rec.angles), rec.match_row),
        "seconds": st["seconds"],
        "learnt": rec.goal in learnt,
        "mode": stats["mode"],
        "size": stats["size"],
    }


def _render_timelapse(
    rd: RunDir, body: Body, *, size: tuple[int, int], targets: np.ndarray, stats: dict
) -> Path:
    """Write ``videos/timelapse.mp4`` of (W, H) ``size``; its time and frames go into
    ``stats``. ``targets``: (n_goals, 30) target touch."""
    t0 = time.perf_counter()
    w, h = size
    p = rd.path / "videos" / "timelapse.mp4"
    if not is_line_body(body):
        from mjgoals.analysis.skin_video import write_skin_timelapse

        count = write_skin_timelapse(p, rd, body, size=size, targets=targets)
    else:
        with BodyView(body_width(h, body), h, body) as view:
            count = write_mp4(p, timelapse_frames(rd, view, (w, h), targets), (h, w))
    stats["timelapse_seconds"] = time.perf_counter() - t0
    stats["timelapse_frames"] = count
    return p


def _merge_stats(path: Path, stats: dict) -> dict:
    """This invocation's stats over an earlier render.json: per-goal entries are merged (goals
    not rendered now keep theirs), other keys are this invocation's, mosaic/timelapse timings
    are kept when those videos were not remade."""
    try:  # the run directory's reader layer: a regular file, bounded, standard JSON
        old = read_json(path)
    except UserError:
        old = {}
    if not isinstance(old, dict):
        old = {}
    goals = {**(old.get("goals") or {}), **stats["goals"]}
    return {**old, **stats, "goals": dict(sorted(goals.items(), key=lambda kv: int(kv[0])))}


def timelapse_frames(
    rd: RunDir,
    view: BodyView,
    size: tuple[int, int],
    targets: np.ndarray,
    count: int = TIMELAPSE_FRAMES,
) -> Iterator[np.ndarray]:
    """The body at ``count`` match events spread evenly over the run (posture and touch of the
    matching step), with the matched goal's target, timestep, trial and goal in the panel."""
    m = rd.matches()
    if m["timestep"].size == 0:
        raise UserError(f"{rd.path}: no match events, nothing to show in a time-lapse")
    w, h = size
    bw = body_width(h)
    idx = np.unique(np.round(np.linspace(0, m["timestep"].size - 1, count)).astype(int))
    frame = np.empty((h, w, 3), np.uint8)
    for i in idx:
        g = int(m["goal"][i])
        target = targets[g] if 0 <= g < len(targets) and not np.isnan(targets[g]).any() else None
        frame[:, :bw] = view.render(m["posture"][i], m["touch"][i], target)
        frame[:, bw:] = draw_panel(
            w - bw,
            h,
            title=f"goal {g}",
            lines=[
                (f"timestep {int(m['timestep'][i]):,}", TEXT_RGB),
                (f"trial {int(m['trial'][i])}: match", MATCH_RGB),
            ],
            target=target,
            now=m["touch"][i],
            note="time-lapse: the body at match events over the whole run, in order",
        )
        yield frame
