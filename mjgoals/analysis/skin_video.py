"""Videos of a body with a skin in three dimensions (a body that is not a
:class:`mjgoals.body.interface.LineDrawing`, e.g. the upper body): ``mjgoals video DIR``.

:mod:`mjgoals.analysis.videos` recalls the goals and times the frames the same way for every
body; this module draws them for a 3D body (docs/report.md, "Videos of a body in 3D"):

- **the view** (left, three quarters of the frame): the body's own fixed camera
  (``body.camera.camera``, an MJCF camera of the body's model, perspective: it means the same
  in every mujoco version), its vertical field of view widened so that the narrower view shows
  what the camera shows across its default frame (``body.camera.width`` x ``height``): both
  arms and the skin stay in the picture.
- **the taxels**, drawn as small spheres added to the scene at their positions (the model's
  taxel sites where it has them, else ``body.sensor_positions``), coloured by activation from
  grey through orange to red (the planar video's ramp, :func:`~mjgoals.analysis.videos.
  activation_rgb`, clipped to 1) and grown with it. The goal's **target** taxels carry a
  green halo, its opacity the target's activation relative to its peak.
- **the panel** (right): goal, step, the match label; the touch per body part as bars (the
  highest activation on the part: the target's in green against now's in the ramp colour);
  the colour legend; an inset of the **target** on the body (the body at the goal's last
  match posture, its taxels lit by the target touch); a note on what is shown.
- **timing**: exactly the planar video's (:func:`~mjgoals.analysis.videos.timeline`), the
  match label and a green border from the matching step on, "no match" in red when the goal
  window ran out.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator

import numpy as np

from mjgoals.analysis import videos as V
from mjgoals.body import Body
from mjgoals.errors import UserError

__all__ = [
    "SkinView",
    "body_map_of",
    "draw_body_map",
    "check_skin_size",
    "draw_skin_panel",
    "goal_target_postures",
    "run_skin_job",
    "part_maxima",
    "skin_goal_frames",
    "skin_timelapse_frames",
    "tile_size",
    "view_width",
    "write_skin_timelapse",
]

PANEL_FRACTION = 0.25  # of the frame width, the side panel
TAXEL_RADIUS = 0.0045  # m, an unlit taxel's sphere
TAXEL_GROWTH = 1.2  # a fully lit taxel is drawn (1 + TAXEL_GROWTH) times larger
HALO_RADIUS = 0.011  # m, the target's green halo around a taxel
HALO_MIN = 0.02  # target activations (relative to the peak) below this draw no halo
MAX_SCENE_GEOMS = 10_000


def view_width(width: int) -> int:
    """Width in pixels (even) of the body view in a ``width``-px frame: the frame less the
    side panel (``PANEL_FRACTION`` of it)."""
    return 2 * int(round(width * (1 - PANEL_FRACTION) / 2))


def check_skin_size(size: tuple[int, int]) -> tuple[int, int]:
    """(W, H) of a 3D goal video, checked: even and at least ``videos.MIN_SIZE``."""
    w, h = (int(v) for v in size)
    if w % 2 or h % 2:
        raise UserError(f"video size must be even, got {w}x{h}")
    if w < V.MIN_SIZE[0] or h < V.MIN_SIZE[1]:
        raise UserError(f"video size {w}x{h} is below the minimum {V.MIN_SIZE[0]}x{V.MIN_SIZE[1]}")
    return w, h


def tile_size(body: Body) -> tuple[int, int]:
    """(W, H) of a mosaic tile of ``body``: ``videos.TILE_HEIGHT`` high, the aspect of the
    body camera's default frame (even width)."""
    cam = body.camera
    h = V.TILE_HEIGHT
    return 2 * int(round(h * cam.width / cam.height / 2)), h


def goal_target_postures(matches: dict[str, np.ndarray], n_goals: int) -> np.ndarray:
    """(n_goals, J) the posture [rad] of each goal's last match event (``matches.npz``), the
    posture the target inset shows; rows of goals that never matched are NaN."""
    goal = np.asarray(matches["goal"]).astype(int)
    posture = np.asarray(matches["posture"], dtype=np.float64)
    out = np.full((n_goals, posture.shape[1] if posture.ndim == 2 else 0), np.nan)
    for k in range(n_goals):
        rows = np.flatnonzero(goal == k)
        if rows.size:
            out[k] = posture[rows[-1]]
    return out


def part_maxima(touch: np.ndarray, parts: np.ndarray, n_parts: int) -> np.ndarray:
    """(n_parts,) the highest activation of ``touch`` (n,) on each body part (``parts`` (n,)
    int index of each taxel's part); 0 on a part without taxels; NaN is 0."""
    t = np.nan_to_num(np.asarray(touch, dtype=np.float64))
    out = np.zeros(n_parts)
    np.maximum.at(out, np.asarray(parts, dtype=np.int64), np.maximum(t, 0.0))
    return out


def _widened_fovy(fovy: float, *, default_aspect: float, aspect: float) -> float:
    """The vertical field of view [deg] of a view of ``aspect`` (W/H) that shows horizontally
    what a view of ``default_aspect`` with ``fovy`` shows (``fovy`` if it is not narrower)."""
    if aspect >= default_aspect:
        return fovy
    half = np.arctan(np.tan(np.radians(fovy) / 2) * default_aspect / aspect)
    return float(np.degrees(2 * half))


class SkinView:
    """Off-screen MuJoCo renderer of a 3D ``body`` with its taxels lit, ``width`` x
    ``height`` pixels, through the body's fixed camera (module docstring).

    ``render(angles, touch, target)``: angles (J,) rad in ``body.joint_names`` order; touch
    (n,) activations (clipped to [0, 1] for the colour and size); target (n,) or None (green
    halos, opacity by activation relative to the target's peak). Returns (H, W, 3) uint8.
    The body's model (``body.physics("kinematic")``) is copied: the body is not changed."""

    def __init__(self, width: int, height: int, body: Body):
        import mujoco

        self._mj = mujoco
        self.body = body
        self.width, self.height = int(width), int(height)
        model = copy.deepcopy(body.physics("kinematic").model.ptr)
        cam = body.camera
        try:
            cam_id = model.camera(cam.camera).id
        except KeyError:
            raise UserError(
                f"the {body.name} body's model has no camera {cam.camera!r} to render with"
            ) from None
        model.cam_fovy[cam_id] = _widened_fovy(
            float(model.cam_fovy[cam_id]),
            default_aspect=cam.width / cam.height,
            aspect=self.width / self.height,
        )
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), self.width)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), self.height)
        self.model = model
        self.data = mujoco.MjData(model)
        self._qadr = np.array([model.joint(j).qposadr[0] for j in body.joint_names], np.int64)
        names = list(body.sensor_names)
        site_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, s) for s in names]
        # the model's own taxel sites where it has them all, else the body's kinematics
        self._site_ids = np.array(site_ids, np.int64) if min(site_ids, default=-1) >= 0 else None
        self.n_sensors = len(names)
        self._renderer = mujoco.Renderer(
            model, height=self.height, width=self.width, max_geom=MAX_SCENE_GEOMS
        )
        self._camera = cam_id
        self._opt = mujoco.MjvOption()
        self._opt.sitegroup[:] = 0  # the model's own sites are not drawn: the taxels are
        self._eye = np.eye(3).ravel()

    def taxel_positions(self, angles: np.ndarray) -> np.ndarray:
        """(n, 3) world positions [m] of the taxels at the posture the view was last posed
        in (``angles`` (J,) rad)."""
        if self._site_ids is not None:
            return self.data.site_xpos[self._site_ids]
        return np.asarray(self.body.sensor_positions(angles), dtype=np.float64)

    def render(self, angles, touch, target=None) -> np.ndarray:
        mj, m, d = self._mj, self.model, self.data
        angles = np.asarray(angles, dtype=np.float64)
        d.qpos[self._qadr] = angles
        mj.mj_kinematics(m, d)
        mj.mj_camlight(m, d)  # the camera's pose (mj_kinematics leaves cameras)
        pos = self.taxel_positions(angles)
        a = np.clip(np.nan_to_num(np.asarray(touch, dtype=np.float64)), 0.0, 1.0)
        rgb = V.activation_rgb(a)
        t = None
        if target is not None:
            t = np.clip(np.nan_to_num(np.asarray(target, dtype=np.float64)), 0.0, None)
            t = t / t.max() if t.max() > 0 else t
        self._renderer.update_scene(d, camera=self._camera, scene_option=self._opt)
        scn = self._renderer.scene
        room = scn.maxgeom - scn.ngeom
        if room < 2 * self.n_sensors:
            raise UserError(f"the scene has room for {room} more geoms, not {2 * self.n_sensors}")
        sphere = mj.mjtGeom.mjGEOM_SPHERE
        size = np.zeros(3)
        rgba = np.ones(4, dtype=np.float32)
        for i in range(self.n_sensors):
            size[0] = TAXEL_RADIUS * (1 + TAXEL_GROWTH * a[i])
            rgba[:3] = rgb[i]
            mj.mjv_initGeom(scn.geoms[scn.ngeom], sphere, size, pos[i], self._eye, rgba)
            scn.ngeom += 1
        if t is not None:
            size[0] = HALO_RADIUS
            rgba[:3] = V.HALO_RGB
            for i in np.flatnonzero(t > HALO_MIN):
                rgba[3] = 0.85 * t[i]
                mj.mjv_initGeom(scn.geoms[scn.ngeom], sphere, size, pos[i], self._eye, rgba)
                scn.ngeom += 1
        return self._renderer.render()

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# ----------------------------------------------------------------------------- the panel
def body_map_of(body: Body) -> np.ndarray | None:
    """(n, 2) the taxels' places on ``body``'s 2-D body map in [0, 1]^2 (``body.sensor_map``,
    u across, v up), or None if the body has none."""
    m = getattr(body, "sensor_map", None)
    if m is None:
        return None
    m = np.asarray(m, dtype=np.float64)
    return m if m.ndim == 2 and m.shape[1] == 2 and len(m) == body.n_sensors else None


def _legend(draw, box: tuple[int, int, int, int], small) -> None:
    """The activation colour ramp in ``box`` (x0, y0, x1, y1), ticks 0, 0.5, 1 under it."""
    x0, y0, x1, y1 = box
    rgb = V.activation_rgb(np.linspace(0.0, 1.0, max(2, x1 - x0)))
    for k, c in enumerate(rgb):
        draw.line((x0 + k, y0, x0 + k, y1), fill=V.rgb255(c))
    for v, anchor in ((0.0, "la"), (0.5, "ma"), (1.0, "ra")):
        draw.text((x0 + v * (x1 - x0), y1 + 2), f"{v:g}", fill=V.DIM_RGB, font=small, anchor=anchor)


def draw_body_map(
    draw, box: tuple[int, int, int, int], sensor_map: np.ndarray, values, *, green: bool
) -> None:
    """Taxels as dots at their body-map places (``sensor_map`` (n, 2) in [0, 1]^2, v up) in
    ``box`` (x0, y0, x1, y1) px, coloured by ``values`` (n,) in [0, 1]: the activation ramp,
    or (``green``) dim to the target's green; stronger dots are larger and drawn last."""
    x0, y0, x1, y1 = box
    draw.rectangle(box, fill=(40, 42, 52))
    v = np.clip(np.nan_to_num(np.asarray(values, dtype=np.float64)), 0.0, 1.0)
    xs = x0 + 3 + sensor_map[:, 0] * (x1 - x0 - 6)
    ys = y1 - 3 - sensor_map[:, 1] * (y1 - y0 - 6)
    r0 = max(1.0, min(x1 - x0, y1 - y0) / 90)
    if green:
        rgb = (1 - v[:, None]) * V.SENSOR_OFF * 0.45 + v[:, None] * V.HALO_RGB
    else:
        rgb = V.activation_rgb(v) * (0.55 + 0.45 * (v[:, None] > 0))
    for i in np.argsort(v, kind="stable"):
        r = r0 * (1 + 1.5 * v[i])
        draw.ellipse((xs[i] - r, ys[i] - r, xs[i] + r, ys[i] + r), fill=V.rgb255(rgb[i]))


def draw_skin_panel(
    width: int,
    height: int,
    *,
    title: str,
    lines: list[tuple[str, tuple[int, int, int]]],
    parts: tuple[str, ...],
    target: np.ndarray | None,
    now: np.ndarray,
    note: str,
    maps: tuple[np.ndarray, np.ndarray | None, np.ndarray] | None = None,
    inset: np.ndarray | None = None,
) -> np.ndarray:
    """(H, W, 3) uint8 side panel of a 3D video: a title, text lines, the touch per body part
    (``target`` and ``now``: (P,) the highest activation on each of the P ``parts``; target
    bars relative to the target's peak), the colour legend, then the target against now on
    the body map (``maps``: (sensor_map (n, 2), target touch (n,) or None, touch now (n,)))
    or, without a body map, the ``inset`` (h, w, 3) image of the target on the body, and a
    ``note`` at the bottom."""
    from PIL import Image, ImageDraw

    img = Image.new("RGB", (width, height), V.PANEL_BG)
    draw = ImageDraw.Draw(img)
    pad = max(4, height // 40)
    big = V.text_font(max(12, height // 16))
    mid = V.text_font(max(10, height // 30))
    small = V.text_font(max(8, height // 52))
    y = pad
    draw.text((pad, y), title, fill=V.TEXT_RGB, font=big)
    y = draw.textbbox((pad, y), title, font=big)[3] + pad // 2
    line_h = draw.textbbox((0, 0), "Ag", font=mid)[3] + pad // 3  # fixed: no layout shift
    for text, rgb in lines:
        draw.text((pad, y), text, fill=rgb, font=mid)
        y += line_h
    y += pad // 2
    small_h = draw.textbbox((0, 0), "Ag", font=small)[3]
    note_lines = V.wrap_text(draw, note, small, width - 2 * pad)
    note_h = len(note_lines) * (small_h + 2) + pad
    # what goes under the bars: the legend, then the maps (or the inset), then the note
    legend_h = 2 * small_h + 10
    if maps is not None:
        map_w = (width - 3 * pad) // 2
        below_h = small_h + 4 + map_w
    elif inset is not None:
        below_h = small_h + 4 + min(inset.shape[0], height // 4)
    else:
        below_h = small_h + 4
    room = height - y - (small_h + 4) - (small_h + 4) - legend_h - below_h - note_h - pad
    row_h = max(4, min(small_h + 6, room // max(1, len(parts))))
    draw.text((pad, y), "touch per body part (highest taxel)", fill=V.TEXT_RGB, font=small)
    y += small_h + 4
    label_w = max(draw.textbbox((0, 0), p.replace("_", " "), font=small)[2] for p in parts) + pad
    bar_x0, bar_x1 = pad + label_w, width - pad
    t = None if target is None else np.clip(np.nan_to_num(target), 0.0, None)
    if t is not None and t.max() > 0:
        t = t / t.max()
    now_rgb = V.activation_rgb(now)
    bar_h = max(1, (row_h - 2) // 2)
    span = bar_x1 - bar_x0
    for i, p in enumerate(parts):
        y0 = y + i * row_h
        if row_h >= small_h:
            draw.text(
                (pad, y0 + row_h // 2), p.replace("_", " "), fill=V.DIM_RGB, font=small, anchor="lm"
            )
        draw.rectangle((bar_x0, y0, bar_x1, y0 + 2 * bar_h), fill=(44, 46, 56))
        if t is not None and t[i] > 0:
            green = V.rgb255(V.HALO_RGB)
            draw.rectangle((bar_x0, y0, bar_x0 + int(span * t[i]), y0 + bar_h - 1), fill=green)
        v = float(np.clip(now[i], 0.0, 1.0))
        if v > 0:
            draw.rectangle(
                (bar_x0, y0 + bar_h, bar_x0 + int(span * v), y0 + 2 * bar_h - 1),
                fill=V.rgb255(now_rgb[i]),
            )
    y += len(parts) * row_h + pad // 2
    draw.text((pad, y), "target", fill=V.MATCH_RGB, font=small)
    draw.text((pad + width // 4, y), "now", fill=V.rgb255(V.SENSOR_MID), font=small)
    draw.text((width - pad, y), "activation", fill=V.DIM_RGB, font=small, anchor="ra")
    y += small_h + 4
    _legend(draw, (pad, y, width - pad, y + small_h), small)
    y += legend_h
    if maps is not None:
        sensor_map, t_touch, n_touch = maps
        draw.text((pad, y), "target (body map)", fill=V.MATCH_RGB, font=small)
        draw.text((2 * pad + map_w, y), "now (body map)", fill=V.rgb255(V.SENSOR_MID), font=small)
        y += small_h + 4
        left = (pad, y, pad + map_w, y + map_w)
        right = (2 * pad + map_w, y, 2 * pad + 2 * map_w, y + map_w)
        if t_touch is None:
            draw.rectangle(left, fill=(40, 42, 52))
            draw.text((pad + 4, y + 4), "none", fill=V.DIM_RGB, font=small)
        else:
            tt = np.clip(np.nan_to_num(t_touch), 0.0, None)
            draw_body_map(draw, left, sensor_map, tt / tt.max() if tt.max() > 0 else tt, green=True)
        draw_body_map(draw, right, sensor_map, n_touch, green=False)
        y += map_w + pad // 2
    else:
        cap = "target on the body (last match)" if inset is not None else "target: none"
        draw.text((pad, y), cap, fill=V.MATCH_RGB if inset is not None else V.DIM_RGB, font=small)
        y += small_h + 4
        if inset is not None:
            ih = min(inset.shape[0], height // 4)
            iw = min(width - 2 * pad, int(round(inset.shape[1] * ih / inset.shape[0])))
            img.paste(Image.fromarray(inset).resize((iw, ih)), (pad, y))
            y += ih + pad // 2
    y = max(y, height - note_h)
    for line in note_lines:
        draw.text((pad, y), line, fill=V.DIM_RGB, font=small)
        y = draw.textbbox((pad, y), line, font=small)[3] + 2
    return np.asarray(img)


# ----------------------------------------------------------------------------- frames
def _inset(view: SkinView, posture: np.ndarray | None, target: np.ndarray | None):
    """The target inset: ``view`` rendered at ``posture`` (J,) with ``target`` (n,) lit, or
    None if either is missing."""
    if posture is None or target is None or np.isnan(posture).any():
        return None
    return view.render(posture, target, target)


def skin_goal_frames(
    view: SkinView,
    inset_view: SkinView | None,
    rec: V.Recalled,
    target: np.ndarray | None,
    target_posture: np.ndarray | None,
    size: tuple[int, int],
) -> Iterator[np.ndarray]:
    """The frames of one goal's 3D video, (H, W, 3) uint8 each, ``videos.n_frames(len(
    rec.angles))`` of them on the planar video's clock. ``target`` (n,) the goal's target
    touch (None: no target). The panel shows the target against the touch now on the body's
    2-D body map (:func:`body_map_of`) if it has one, else an inset of the target on the body:
    ``inset_view`` renders it at ``target_posture`` (J,) (None: no inset)."""
    w, h = size
    bw = view.width
    pw = w - bw
    body = view.body
    parts = np.asarray(body.sensor_parts)
    n_parts = len(body.body_parts)
    sensor_map = body_map_of(body)
    inset = None
    if sensor_map is None and inset_view is not None:
        inset = _inset(inset_view, target_posture, target)
    tparts = None if target is None else part_maxima(target, parts, n_parts)
    frame = np.empty((h, w, 3), np.uint8)
    note = (
        f"Taxels lit by their activation; green halos: the goal's target (mean touch over its "
        f"last {V.TARGET_MATCHES} matches, matches.npz). One step every {V.FRAMES_PER_STEP} "
        f"frames ({V.FPS // V.FRAMES_PER_STEP} steps/s)."
    )
    bw_px = max(3, h // 90)
    panels: dict[tuple[int, bool], np.ndarray] = {}
    last = None
    for pos in V.timeline(len(rec.angles)):
        if pos != last:
            row = int(np.floor(pos))
            angles, touch = V.pose_at(rec, pos)
            img = view.render(angles, touch, target)
            st = V.status_text(rec, row) if pos == row else None
            if st is not None:
                img = V.border(img, st[1], bw_px)
            key = (row, st is not None)
            if key not in panels:
                lines = [(f"step {row} of {len(rec.angles) - 1}", V.TEXT_RGB)]
                lines.append(st if st else ("rest posture" if row == 0 else "", V.DIM_RGB))
                panels[key] = draw_skin_panel(
                    pw,
                    h,
                    title=f"goal {rec.goal}",
                    lines=lines,
                    parts=tuple(body.body_parts),
                    target=tparts,
                    now=part_maxima(touch, parts, n_parts),
                    note=note,
                    maps=None if sensor_map is None else (sensor_map, target, touch),
                    inset=inset,
                )
            frame[:, :bw] = img
            frame[:, bw:] = panels[key]
            last = pos
        yield frame


def skin_timelapse_frames(
    matches: dict[str, np.ndarray],
    view: SkinView,
    size: tuple[int, int],
    targets: np.ndarray,
    count: int = V.TIMELAPSE_FRAMES,
) -> Iterator[np.ndarray]:
    """The body at ``count`` match events spread evenly over the run (``matches``: the
    run's ``matches.npz``), with the matched goal's target halos and its per-part panel."""
    if matches["timestep"].size == 0:
        raise UserError("no match events, nothing to show in a time-lapse")
    w, h = size
    bw = view.width
    body = view.body
    parts = np.asarray(body.sensor_parts)
    n_parts = len(body.body_parts)
    sensor_map = body_map_of(body)
    idx = np.unique(np.round(np.linspace(0, matches["timestep"].size - 1, count)).astype(int))
    frame = np.empty((h, w, 3), np.uint8)
    for i in idx:
        g = int(matches["goal"][i])
        target = targets[g] if 0 <= g < len(targets) and not np.isnan(targets[g]).any() else None
        frame[:, :bw] = view.render(matches["posture"][i], matches["touch"][i], target)
        frame[:, bw:] = draw_skin_panel(
            w - bw,
            h,
            title=f"goal {g}",
            lines=[
                (f"timestep {int(matches['timestep'][i]):,}", V.TEXT_RGB),
                (f"trial {int(matches['trial'][i])}: match", V.MATCH_RGB),
            ],
            parts=tuple(body.body_parts),
            target=None if target is None else part_maxima(target, parts, n_parts),
            now=part_maxima(matches["touch"][i], parts, n_parts),
            note="time-lapse: the body at match events over the whole run, in order",
            maps=None if sensor_map is None else (sensor_map, target, matches["touch"][i]),
        )
        yield frame


# ----------------------------------------------------------------------------- jobs
INSET_SIZE = (320, 180)  # (W, H) the target inset is rendered at (then fitted to the panel)


def run_skin_job(job) -> int:
    """Render one video job of :mod:`mjgoals.analysis.videos` (a goal video or the goal-map
    mosaic) for a 3D body; returns the frames written."""
    w, h = job.size
    if job.kind == "goal":
        rec = job.recs[0]
        target = job.targets[rec.goal]
        target = None if np.isnan(target).any() else target
        posture = None if job.postures is None else job.postures[rec.goal]
        with SkinView(view_width(w), h, job.body) as view:
            if body_map_of(job.body) is not None:  # the panel's body map shows the target
                frames = skin_goal_frames(view, None, rec, target, posture, job.size)
                return V.write_mp4(job.path, frames, (h, w))
            with SkinView(*INSET_SIZE, job.body) as inset_view:
                frames = skin_goal_frames(view, inset_view, rec, target, posture, job.size)
                return V.write_mp4(job.path, frames, (h, w))
    recs = {r.goal: r for r in job.recs}
    with SkinView(w, h, job.body) as view:
        return V.write_mp4(
            job.path,
            V.mosaic_frames(view, recs, job.targets, job.n_goals, job.side),
            (job.side * h, job.side * w),
        )


def write_skin_timelapse(
    path, rd, body: Body, *, size: tuple[int, int], targets: np.ndarray
) -> int:
    """Write the time-lapse of a 3D body's run ``rd`` (a :class:`mjgoals.run.rundir.RunDir`)
    to ``path`` at (W, H) ``size``; ``targets`` (n_goals, n) the goals' target touch.
    Returns the frames written."""
    w, h = size
    matches = rd.matches()
    if matches["timestep"].size == 0:
        raise UserError(f"{rd.path}: no match events, nothing to show in a time-lapse")
    with SkinView(view_width(w), h, body) as view:
        return V.write_mp4(path, skin_timelapse_frames(matches, view, size, targets), (h, w))
