"""``mjgoals video`` on a small real run: sizes, framing, the goal's touch strip, the match label at
the match step, the final hold, the mosaic; and the one-line errors."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from mjgoals.analysis import videos as V
from mjgoals.body.model import JOINT_RANGES, N_SENSORS, REST_POSTURE
from mjgoals.cli import main
from mjgoals.config import load_config
from mjgoals.run.rundir import CHECKPOINT

SMALL = (640, 360)  # test size: the same layout as the default, fewer pixels


def _gl():
    from mjgoals.body.rendering import gl_available

    return gl_available()


@pytest.fixture(scope="module")
def gl():
    ok, why = _gl()
    if not ok:
        pytest.skip(f"no off-screen GL backend: {why}")


@pytest.fixture(scope="module")
def learnt(tmp_path_factory):
    from mjgoals.run.runner import run

    out = tmp_path_factory.mktemp("vid") / "run"
    run(
        load_config(sets=["body.mode=kinematic", "run.timesteps=30000", "run.seed=5"]),
        out,
        progress=False,
    )
    return out


def _read(path):
    import imageio_ffmpeg
    import mediapy

    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    return mediapy.read_video(str(path))


def _green_rows(f, min_px: int) -> np.ndarray:
    """Rows of ``f`` with more than ``min_px`` saturated green pixels: target cells of the
    strip (the green "target" header text is too thin to count)."""
    f = f.astype(int)
    g = (f[..., 1] > f[..., 0] + 60) & (f[..., 1] > 150)
    return np.flatnonzero(g.sum(axis=1) > min_px)


def _green(px) -> bool:
    r, g, b = (int(v) for v in px)
    return g > 170 and r < 150 and b < 170


# ----------------------------------------------------------------------------- geometry, timing
def test_sizes_and_timing_constants():
    assert V.SIZE[0] >= 1280 and V.SIZE[1] >= 720
    assert V.TILE_HEIGHT >= 256 and V.body_width(V.TILE_HEIGHT) >= 256
    assert V.HOLD_FRAMES / V.FPS == pytest.approx(1.0, abs=0.25)
    tl = V.timeline(5)
    assert len(tl) == V.n_frames(5) == V.INTRO_FRAMES + 4 * V.FRAMES_PER_STEP + V.HOLD_FRAMES
    assert (tl[: V.INTRO_FRAMES] == 0).all() and (tl[-V.HOLD_FRAMES :] == 4).all()
    assert (np.diff(tl) >= 0).all()
    for row in range(5):  # first_frame_at is the first frame that shows the row
        f = V.first_frame_at(5, row)
        assert tl[f] == row and (f == 0 or tl[f - 1] < row)
    with pytest.raises(Exception, match="too narrow"):
        V.check_size((800, 720))
    with pytest.raises(Exception, match="even"):
        V.check_size((1281, 720))


def test_view_box_holds_every_posture():
    """Both arms at full stretch in every direction, and random postures: every body-line point
    (+ the hand's radius) lies inside the framed box."""
    from mjgoals.body.model import forward_kinematics

    x0, x1, y0, y1 = V.view_box()
    rng = np.random.default_rng(0)
    lo, hi = JOINT_RANGES[:, 0], JOINT_RANGES[:, 1]
    postures = [REST_POSTURE, lo, hi] + list(rng.uniform(lo, hi, (2000, 6)))
    postures += [np.array([a, 0, 0, a, 0, 0]) for a in np.linspace(lo[0], hi[0], 50)]
    r = V.HAND_RADIUS
    for p in postures:
        pts = forward_kinematics(p)
        assert (pts[:, 0] - r > x0).all() and (pts[:, 0] + r < x1).all()
        assert (pts[:, 1] - r > y0).all() and (pts[:, 1] + r < y1).all()
    # tight: at rest the hands reach within 2 margins of the box's sides
    assert x1 - (4 + r) <= 2 * V.VIEW_MARGIN


def test_rendered_body_is_never_clipped(gl):
    """Rendered frames: the outermost pixels are floor at rest and in extreme postures; hands
    are blue, lit sensors red, target halos green."""
    h = 120
    w = V.body_width(h)
    lo, hi = JOINT_RANGES[:, 0], JOINT_RANGES[:, 1]
    rng = np.random.default_rng(1)
    stretched = [np.array([a, 0, 0, b, 0, 0]) for a, b in rng.uniform(lo[0], hi[0], (12, 2))]
    with V.BodyView(w, h) as view:
        floor = view.render(REST_POSTURE, np.zeros(N_SENSORS))[0, 0].astype(int)
        for p in [REST_POSTURE, lo, hi, *stretched]:
            f = view.render(p, np.zeros(N_SENSORS)).astype(int)
            edge = np.concatenate([f[:2].reshape(-1, 3), f[-2:].reshape(-1, 3)])
            edge = np.concatenate([edge, f[:, :2].reshape(-1, 3), f[:, -2:].reshape(-1, 3)])
            assert np.abs(edge - floor).max() <= 3, p
        big = V.BodyView(640, 480)
        try:
            rest = big.render(REST_POSTURE, np.zeros(N_SENSORS)).astype(int)
            touch = np.zeros(N_SENSORS)
            touch[14] = 1.0
            lit = big.render(REST_POSTURE, touch).astype(int)
            target = np.zeros(N_SENSORS)
            target[3] = 1.0
            halo = big.render(REST_POSTURE, np.zeros(N_SENSORS), target).astype(int)
        finally:
            big.close()

    def count(f, cond):
        r, g, b = f[..., 0], f[..., 1], f[..., 2]
        return int(cond(r, g, b).sum())

    def blue(r, g, b):
        return (b > r + 80) & (b > g + 30)

    def red(r, g, b):
        return (r > 180) & (g < 90) & (b < 90)

    def green(r, g, b):
        return (g > r + 60) & (g > b + 40)

    assert count(rest, blue) > 200  # two hands, distinct from the limbs
    assert count(rest, red) == 0 and count(lit, red) > 30
    assert count(rest, green) == 0 and count(halo, green) > 30
    # limbs thick enough: at rest the torso is a dark band >= 1.5 % of the height
    col = rest[:, rest.shape[1] // 2].sum(axis=1)
    assert (col < 300).sum() >= 0.015 * rest.shape[0]


def test_panel_strip_shows_target_and_now():
    h, w = 360, 180
    target = np.zeros(N_SENSORS)
    target[[4, 5]] = 1.0
    now = np.zeros(N_SENSORS)
    now[20] = 1.0
    p = V.draw_panel(w, h, title="goal 3", lines=[], target=target, now=now, note="n").astype(int)
    empty = V.draw_panel(w, h, title="goal 3", lines=[], target=None, now=now, note="n")
    empty = empty.astype(int)

    g_rows = _green_rows(p, w // 5)
    r_rows = np.flatnonzero(((p[..., 0] > 180) & (p[..., 1] < 90)).sum(axis=1) > w // 5)
    assert g_rows.size >= 2 * (h // 60) and r_rows.size >= h // 60
    assert g_rows.max() < r_rows.min()  # sensors 4-5 above sensor 20 (left hand at the top)
    assert _green_rows(empty, w // 5).size == 0


def test_goal_targets_from_matches():
    touch = np.zeros((5, N_SENSORS))
    touch[:, 0] = [1, 2, 3, 4, 5]
    m = {"goal": np.array([0, 1, 0, 0, 1]), "touch": touch}
    t = V.goal_targets(m, 3, last=2)
    assert t[0, 0] == pytest.approx(3.5)  # matches 2 and 3 (the last two of goal 0)
    assert t[1, 0] == pytest.approx(3.5)
    assert np.isnan(t[2]).all()


# ----------------------------------------------------------------------------- the command
@pytest.mark.slow
def test_goal_videos_and_mosaic(learnt, gl):
    from mjgoals.run.checkpoint import load_agent
    from mjgoals.run.rundir import RunDir
    from mjgoals.task import make_env

    targets = RunDir(learnt).snapshots()["targets"][-1]
    learnt_goals = [k for k in range(25) if not np.isnan(targets[k]).any()]
    assert len(learnt_goals) >= 3
    agent, env = load_agent(learnt), make_env(RunDir(learnt).config())
    # two learnt goals whose skill is recalled (which ones depends on the seed)
    recalled = [g for g in learnt_goals if V.recall_goal(agent, g, env).matched]
    assert len(recalled) >= 2
    ga, gb = recalled[0], recalled[-1]
    vids = learnt / "videos"
    shutil.rmtree(vids, ignore_errors=True)
    size = ["--size", f"{SMALL[0]}x{SMALL[1]}"]
    assert main(["video", str(learnt), "--goal", str(ga), str(gb), "--timelapse", *size]) == 0
    agent, env = load_agent(learnt), make_env(RunDir(learnt).config())
    stats = json.loads((vids / "render.json").read_text())
    bw = V.body_width(SMALL[1])
    for g in (ga, gb):
        rec = V.recall_goal(agent, g, env)
        v = _read(vids / f"goal_{g:02d}.mp4")
        assert v.shape == (V.n_frames(len(rec.angles)), SMALL[1], SMALL[0], 3)
        body, panel = v[:, :, :bw], v[:, :, bw:]
        assert body.std() > 5 and panel.std() > 5  # not blank
        assert np.abs(v[0].astype(int) - v[-1].astype(int)).mean() > 0.1  # the body moved
        # the last posture is held ~1 s
        tail = v[-V.HOLD_FRAMES :].astype(int)
        assert np.abs(tail - tail[0]).mean() < 1.0
        assert np.abs(v[-V.HOLD_FRAMES - 3].astype(int) - tail[0]).mean() > 0.05
        # the match label (green border) appears at the match step, not before
        assert rec.matched
        mf = V.first_frame_at(len(rec.angles), rec.match_row)
        assert stats["goals"][str(g)]["match_frame"] == mf
        assert not any(_green(v[i, 1, bw // 2]) for i in range(mf))
        assert all(_green(v[i, 1, bw // 2]) for i in range(mf, len(v)))
        # the target column is green in the panel from the first frame (the goal is shown)
        assert _green_rows(panel[0], panel.shape[2] // 5).size >= 3
    # a --goal subset of the learnt goals makes no mosaic (it would show the rest as "no skill")
    if set(learnt_goals) > {ga, gb}:
        assert not (vids / "all_goals.mp4").exists()
    tl = _read(vids / "timelapse.mp4")
    assert tl.shape[0] > 10 and tl.std() > 5
    assert set(stats["goals"]) == {str(ga), str(gb)} and "timelapse_seconds" in stats
    assert (learnt / "report.html").is_file()  # the video command refreshes the page

    # every learnt goal: the mosaic, on one clock with the goal videos
    assert main(["video", str(learnt), *size]) == 0
    lengths = {g: V.n_frames(len(V.recall_goal(agent, g, env).angles)) for g in learnt_goals}
    mosaic = _read(vids / "all_goals.mp4")
    th, tw = V.TILE_HEIGHT, V.body_width(V.TILE_HEIGHT)
    assert mosaic.shape == (max(lengths.values()), 5 * th, 5 * tw, 3)
    stats = json.loads((vids / "render.json").read_text())
    assert stats["mosaic_frames"] == max(lengths.values())
    assert {int(k): e["frames"] for k, e in stats["goals"].items()} == lengths
    assert "timelapse_seconds" in stats  # merged, not replaced
    # goal 0 bottom-left: its tile gets its green match border at its match frame
    g0 = V.recall_goal(agent, 0, env)
    if 0 in learnt_goals and g0.matched:
        mf = V.first_frame_at(len(g0.angles), g0.match_row)
        r0, c0 = 4 * th, 0
        assert not _green(mosaic[mf - 1, r0 + 1, c0 + tw // 2])
        assert _green(mosaic[mf, r0 + 1, c0 + tw // 2])
        assert _green(mosaic[-1, r0 + 1, c0 + tw // 2])  # held to the end of the mosaic

    # a later --goal run keeps the full mosaic and the other goals' stats
    before = (vids / "all_goals.mp4").stat().st_mtime_ns
    assert main(["video", str(learnt), "--goal", str(gb), *size]) == 0
    assert (vids / "all_goals.mp4").stat().st_mtime_ns == before
    assert set(json.loads((vids / "render.json").read_text())["goals"]) == set(stats["goals"])


def test_no_learnt_goals_and_unlearnt_goal_notes(tmp_path, capsys, gl):
    from mjgoals.run.runner import run

    out = tmp_path / "short"
    run(load_config(sets=["body.mode=kinematic", "run.timesteps=60"]), out, progress=False)
    capsys.readouterr()
    assert main(["video", str(out)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no learnt goals" in err[0]
    assert main(["video", str(out), "--goal", "3", "--no-mosaic", "--size", "640x360"]) == 0
    err = capsys.readouterr().err
    assert "warning: goal 3 has no learnt target" in err
    v = _read(out / "videos" / "goal_03.mp4")
    assert v.shape[1:] == (360, 640, 3)
    # no target for an unmatched goal: the panel's target column has no green
    panel = v[0, :, V.body_width(360) :]
    assert _green_rows(panel, panel.shape[1] // 5).size == 0


def test_video_errors_are_one_line(learnt, tmp_path, capsys):
    assert main(["video", str(learnt), "--goal", "99"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "99" in err
    assert main(["video", str(learnt), "--size", "500x480"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "too narrow" in err
    broken = tmp_path / "broken"
    shutil.copytree(learnt, broken, ignore=shutil.ignore_patterns("videos"))
    (broken / CHECKPOINT).unlink()
    assert main(["video", str(broken)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and CHECKPOINT in err
