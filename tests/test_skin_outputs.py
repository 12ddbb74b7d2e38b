"""What people see of a body with a skin (the upper body): the 3D video (frames 1280x720,
taxels lit by their touch, the target's halos, the match timed as the planar video), the skin
figures and the report page, on a short real upper-body run."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from mjgoals.analysis import skin_figures as SF
from mjgoals.analysis import skin_video as S
from mjgoals.analysis import videos as V
from mjgoals.body import get_body
from mjgoals.cli import main
from mjgoals.config import load_config
from mjgoals.errors import UserError


@pytest.fixture(scope="module")
def gl():
    from mjgoals.body.rendering import gl_available

    ok, why = gl_available()
    if not ok:
        pytest.skip(f"no off-screen GL backend: {why}")


@pytest.fixture(scope="module")
def body():
    return get_body("upper-body")


def _red(img: np.ndarray) -> np.ndarray:
    """Pixels of a fully lit taxel (the ramp's red end)."""
    f = img.astype(int)
    return (f[..., 0] > 170) & (f[..., 1] < 90) & (f[..., 2] < 90)


def _green(img: np.ndarray) -> np.ndarray:
    """Pixels of the target's green (halos, bars, the match border)."""
    f = img.astype(int)
    return (f[..., 1] > f[..., 0] + 60) & (f[..., 1] > f[..., 2] + 40) & (f[..., 1] > 120)


def _part(body, name: str) -> np.ndarray:
    return np.asarray(body.sensor_parts) == body.body_parts.index(name)


# ----------------------------------------------------------------------------- the view
def test_taxels_light_up_where_touched(gl, body):
    """Touching the chest's taxels turns pixels red on the chest, nowhere else; a target on
    the belly draws green halos there; nothing of the kind without touch."""
    with S.SkinView(S.view_width(1280), 720, body) as view:
        assert (view.width, view.height) == (960, 720)
        rest = body.rest_posture
        off = view.render(rest, np.zeros(body.n_sensors))
        touch = np.where(_part(body, "chest"), 1.0, 0.0)
        on = view.render(rest, touch)
        target = np.where(_part(body, "belly"), 1.0, 0.0)
        halo = view.render(rest, np.zeros(body.n_sensors), target)
    assert off.shape == (720, 960, 3) and off.dtype == np.uint8
    assert _red(off).sum() == 0 and _green(off).sum() == 0
    lit = _red(on)
    assert lit.sum() > 300, lit.sum()  # dozens of chest taxels, each a red disc
    # the lit pixels are where the chest is: project the chest taxels' centre
    ys, xs = np.nonzero(lit)
    changed = np.abs(on.astype(int) - off.astype(int)).sum(axis=2) > 30
    assert changed[ys, xs].all()
    assert _green(halo).sum() > 200
    gy, _ = np.nonzero(_green(halo))
    assert np.median(gy) > np.median(ys)  # the belly's halos are below the chest's red


def test_the_view_does_not_change_the_body(gl, body):
    """SkinView renders a copy of the body's model: the body's camera keeps its field of
    view, and a second view renders the same pixels."""
    phys = body.physics("kinematic")
    cam = phys.model.ptr.camera(body.camera.camera).id
    fovy = float(phys.model.ptr.cam_fovy[cam])
    with S.SkinView(640, 480, body) as a:
        img_a = a.render(body.rest_posture, np.full(body.n_sensors, 0.5))
    assert float(body.physics("kinematic").model.ptr.cam_fovy[cam]) == fovy
    with S.SkinView(640, 480, body) as b:
        img_b = b.render(body.rest_posture, np.full(body.n_sensors, 0.5))
    assert np.array_equal(img_a, img_b)


def test_goal_frames_are_timed_like_the_planar_video(gl, body):
    """A synthetic recall of 4 rows: frames 1280x720, as many as the planar clock gives; no
    match border before the matching step, the green border from its first frame on; the
    panel's body map shows the target in green and the touch now in red."""
    n = body.n_sensors
    q = body.rest_posture.copy()
    angles = np.stack([q, q, q, q])
    touch = np.zeros((4, n))
    touch[3, _part(body, "left_hand")] = 1.0
    rec = V.Recalled(2, angles, touch, True, 4)
    target = np.where(_part(body, "left_hand"), 0.8, 0.0)
    with S.SkinView(S.view_width(1280), 720, body) as view:
        frames = [f.copy() for f in S.skin_goal_frames(view, None, rec, target, q, (1280, 720))]
    assert len(frames) == V.n_frames(4)
    assert all(f.shape == (720, 1280, 3) for f in frames)
    match = V.first_frame_at(4, 3)
    border = max(3, 720 // 90)

    def green_border(f):
        return _green(f[:border, : S.view_width(1280)]).mean() > 0.9

    assert not any(green_border(f) for f in frames[:match])
    assert all(green_border(f) for f in frames[match:])
    # the panel: more red (the bar and the body map's dots; the legend is always there) once
    # the hand is touched
    panel = slice(S.view_width(1280), 1280)
    assert _red(frames[match][:, panel]).sum() > _red(frames[0][:, panel]).sum() + 20
    assert _green(frames[0][:, panel]).sum() > 50  # the target bars and map


def test_mosaic_tiles_the_3d_view(gl, body):
    """The planar mosaic's tiling drives the 3D view: goal k's tile at its goal-map cell, the
    goal without a recall dark."""
    n = body.n_sensors
    q = body.rest_posture
    touch = np.zeros((2, n))
    touch[1, _part(body, "chest")] = 1.0
    recs = {0: V.Recalled(0, np.stack([q, q]), touch, True, 2)}
    tw, th = S.tile_size(body)
    assert (tw, th) == (456, 256)
    with S.SkinView(tw, th, body) as view:
        frames = [f.copy() for f in V.mosaic_frames(view, recs, np.zeros((4, n)), 4, 2)]
    assert frames[-1].shape == (2 * th, 2 * tw, 3)
    r0, c0 = (v * s for v, s in zip(V.map_cell(0, 2), (th, tw), strict=True))
    tile = frames[-1][r0 : r0 + th, c0 : c0 + tw]
    assert _red(tile).sum() > 20  # the lit chest
    r1, c1 = (v * s for v, s in zip(V.map_cell(3, 2), (th, tw), strict=True))
    assert frames[-1][r1 : r1 + th, c1 : c1 + tw].mean() < 40  # no skill: dark


class _NoMap:
    """The upper body without its body map (a 3D body that has none)."""

    def __init__(self, body):
        self._body = body

    def __getattr__(self, name):
        if name == "sensor_map":
            raise AttributeError(name)
        return getattr(self._body, name)


def test_without_a_body_map(body):
    """A 3D body without a body map: the panel shows the target inset instead of the maps,
    and the figures draw the rest posture seen from the front."""
    nomap = _NoMap(body)
    assert S.body_map_of(body) is not None and S.body_map_of(nomap) is None
    inset = np.zeros((180, 320, 3), np.uint8)
    inset[..., 2] = 255  # pure blue: nothing else in the panel is
    kw = dict(
        title="goal 1",
        lines=[("step 0", V.TEXT_RGB)],
        parts=body.body_parts,
        target=np.ones(len(body.body_parts)),
        now=np.zeros(len(body.body_parts)),
        note="n",
    )
    with_inset = S.draw_skin_panel(320, 720, inset=inset, **kw)
    blue = (with_inset[..., 2] > 200) & (with_inset[..., 0] < 30) & (with_inset[..., 1] < 30)
    assert blue.sum() > 0.9 * 180 * (320 - 2 * 18)
    pts, what = SF.body_map_points(nomap)
    assert "front" in what and pts.shape == (body.n_sensors, 2)
    pos = body.sensor_positions(body.rest_posture)
    assert np.allclose(pts, np.stack([-pos[:, 1], pos[:, 2]], axis=1))


def test_skin_size_checks():
    assert S.check_skin_size((1280, 720)) == (1280, 720)
    with pytest.raises(UserError, match="even"):
        S.check_skin_size((1281, 720))
    with pytest.raises(UserError, match="minimum"):
        S.check_skin_size((100, 60))


# ----------------------------------------------------------------------------- numbers
def test_part_maxima_and_coverage_by_part():
    parts = np.array([0, 0, 1, 2, 2, 2])
    t = np.array([0.1, 0.7, 0.0, 0.2, np.nan, 0.9])
    assert np.allclose(S.part_maxima(t, parts, 4), [0.7, 0.0, 0.9, 0.0])
    counts = np.array([[1, 0, 0, 3, 0, 0], [0, 0, 5, 1, 1, 1]])
    frac, steps = SF.coverage_by_part(counts, parts, 3)
    assert np.allclose(frac, [[0.5, 0.0, 1 / 3], [0.0, 1.0, 1.0]])
    assert steps.tolist() == [[1, 0, 3], [0, 5, 3]]


def test_parts_over_time_windows():
    parts = np.array([0, 1])
    matches = {
        "timestep": np.array([5, 15, 16, 35]),
        "touch": np.array([[0.5, 0.0], [0.0, 0.05], [0.2, 0.3], [0.0, 0.9]]),
    }
    edges, share, events = SF.parts_over_time(matches, parts, 2, last_timestep=40, windows=4)
    assert edges.tolist() == [0, 10, 20, 30, 40]
    assert events.tolist() == [1, 2, 0, 1]
    assert share[:, 0].tolist() == [1.0, 0.0]
    assert share[:, 1].tolist() == [0.5, 0.5]
    assert np.isnan(share[:, 2]).all()
    assert share[:, 3].tolist() == [0.0, 1.0]


# ----------------------------------------------------------------------------- a real run
@pytest.fixture(scope="module")
def ub_run(tmp_path_factory):
    from mjgoals.run.runner import run

    out = tmp_path_factory.mktemp("skin") / "run"
    cfg = load_config(
        sets=[
            "body.name=upper-body",
            "body.mode=kinematic",
            "run.timesteps=2000",
            "run.seed=3",
        ]
    )
    run(cfg, out, progress=False)
    return out


def _learnt_goal(path) -> int:
    snaps = np.load(path / "snapshots.npz")
    learnt = np.flatnonzero(~np.isnan(snaps["targets"][-1]).any(axis=1))
    assert learnt.size, "the short run learnt no goal"
    return int(learnt[0])


@pytest.mark.slow
def test_video_of_an_upper_body_run(gl, ub_run, tmp_path, capsys):
    """``mjgoals video`` on an upper-body run takes the 3D path: 1280x720 H.264 frames, the
    planar clock, the time-lapse one frame per match event, render.json says so, the report
    page carries the 3D note."""
    import imageio_ffmpeg
    import mediapy

    run = tmp_path / "run"
    shutil.copytree(ub_run, run)
    g = _learnt_goal(run)
    assert main(["video", str(run), "--goal", str(g), "--no-mosaic", "--timelapse"]) == 0
    mp4 = run / "videos" / f"goal_{g:02d}.mp4"
    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    frames = mediapy.read_video(str(mp4))
    assert frames.shape[1:] == (720, 1280, 3)
    stats = json.loads((run / "videos" / "render.json").read_text())
    assert stats["view"] == "3d" and stats["body"] == "upper-body"
    entry = stats["goals"][str(g)]
    assert len(frames) == entry["frames"] == V.n_frames(entry["body_steps"] + 1)
    lapse = mediapy.read_video(str(run / "videos" / "timelapse.mp4"))
    events = np.load(run / "matches.npz")["timestep"].size
    assert lapse.shape == (min(events, V.TIMELAPSE_FRAMES), 720, 1280, 3)
    page = (run / "report.html").read_text()
    assert "through its fixed camera" in page and "from above" not in page


@pytest.mark.slow
def test_figures_and_report_of_an_upper_body_run(ub_run, tmp_path):
    """``mjgoals figures`` draws the skin figures (and no sensor-line figure) with their
    numbers; the coverage figure's numbers are coverage.npz's; ``mjgoals report`` marks the
    sensor-line claims not measurable; the page shows the figures, its text escaped."""
    from mjgoals.analysis.figures import draw_figures
    from mjgoals.analysis.report import write_report
    from mjgoals.analysis.report_page import write_report_page

    run = tmp_path / "run <b>&'x"
    shutil.copytree(ub_run, run)
    pngs = {p.name for p in draw_figures(run, None)}
    assert {
        "skin_body_map.png",
        "skin_parts.png",
        "skin_goal_maps.png",
        "skin_coverage.png",
        "fig6_competence.png",
    } <= pngs
    assert not any(n.startswith(("fig3", "fig4", "fig10", "fig11", "fig12")) for n in pngs)
    body = get_body("upper-body")
    counts = np.load(run / "coverage.npz")["counts"]
    rows = (run / "figures" / "skin_coverage.csv").read_text().splitlines()
    assert rows[0] == "hand,part,taxels,fraction_touched,taxel_steps,own_part"
    want, _ = SF.coverage_by_part(counts, body.sensor_parts, len(body.body_parts))
    got = np.array([float(r.split(",")[3]) for r in rows[1:]]).reshape(want.shape)
    assert np.allclose(got, want)
    doc = write_report(run)
    verdicts = {c["id"]: (c["verdict"], c["detail"]) for c in doc["claims"]}
    for k in (6, 10, 11):
        assert verdicts[k][0] == "not measurable"
        assert "no sensor line" in verdicts[k][1]
    page = write_report_page(run).read_text()
    assert "skin_goal_maps.png" in page and "fig3b" not in page
    assert "<b>&'x" not in page and "&lt;b&gt;&amp;" in page


@pytest.mark.slow
def test_skin_figures_refuse_a_random_run_of_another_body(ub_run, tmp_path):
    from mjgoals.analysis.figures import draw_figures
    from mjgoals.run.runner import run as run_

    rnd = tmp_path / "random"
    run_(
        load_config(sets=["body.mode=kinematic", "run.timesteps=200", "run.random=true"]),
        rnd,
        progress=False,
    )
    run = tmp_path / "run"
    shutil.copytree(ub_run, run)
    with pytest.raises(UserError, match="planar body") as err:
        draw_figures(run, rnd)
    assert "\n" not in str(err.value)
