"""``mjgoals video`` on a small real run: mp4s decode to the expected frames, not blank."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from mjgoals.cli import main
from mjgoals.config import load_config


def _gl():
    from mjgoals.body.rendering import gl_available

    return gl_available()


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


def test_goal_videos_and_mosaic(learnt):
    ok, why = _gl()
    if not ok:
        pytest.skip(f"no off-screen GL backend: {why}")
    from mjgoals.analysis.videos import HOLD_FRAMES
    from mjgoals.run.rundir import RunDir
    from mjgoals.run.runner import load_agent, make_env

    targets = RunDir(learnt).snapshots()["targets"][-1]
    learnt_goals = [k for k in range(25) if not np.isnan(targets[k]).any()]
    assert len(learnt_goals) >= 3
    ga, gb = learnt_goals[0], learnt_goals[-1]  # two learnt goals (which ones depends on the seed)
    vids = learnt / "videos"
    shutil.rmtree(vids, ignore_errors=True)
    assert main(["video", str(learnt), "--goal", str(ga), str(gb), "--timelapse"]) == 0
    agent, env = load_agent(learnt), make_env(RunDir(learnt).config())
    lengths = []
    for g in (ga, gb):
        expected = len(agent.recall(g, env).joint_angles) + HOLD_FRAMES
        v = _read(vids / f"goal_{g:02d}.mp4")
        assert v.shape == (expected, 240, 320, 3)
        assert v.std() > 5  # not a blank frame
        assert np.abs(v[0].astype(int) - v[-1].astype(int)).mean() > 0.1  # the body moved
        lengths.append(expected)
    # a --goal subset of the learnt goals makes no mosaic (it would show the rest as "no skill")
    if set(learnt_goals) > {ga, gb}:
        assert not (vids / "all_goals.mp4").exists()
    tl = _read(vids / "timelapse.mp4")
    assert tl.shape[0] > 10 and tl.std() > 5
    stats = json.loads((vids / "render.json").read_text())
    assert stats["render_fps"] > 0 and set(stats["goals"]) == {str(ga), str(gb)}
    assert "timelapse_seconds" in stats

    # every learnt goal: the mosaic
    assert main(["video", str(learnt)]) == 0
    lengths = [len(agent.recall(g, env).joint_angles) + HOLD_FRAMES for g in learnt_goals]
    mosaic = _read(vids / "all_goals.mp4")
    assert mosaic.shape == (max(lengths), 600, 800, 3)
    assert mosaic.std() > 5
    stats = json.loads((vids / "render.json").read_text())
    assert set(stats["goals"]) == {str(g) for g in learnt_goals}
    assert stats["mosaic_seconds"] < stats["total_seconds"]
    assert "timelapse_seconds" in stats  # merged, not replaced

    # a later --goal run keeps the full mosaic and the other goals' stats
    before = (vids / "all_goals.mp4").stat().st_mtime_ns
    assert main(["video", str(learnt), "--goal", str(gb)]) == 0
    assert (vids / "all_goals.mp4").stat().st_mtime_ns == before
    assert set(json.loads((vids / "render.json").read_text())["goals"]) == set(stats["goals"])


def test_no_learnt_goals_and_unlearnt_goal_notes(tmp_path, capsys):
    ok, why = _gl()
    if not ok:
        pytest.skip(f"no off-screen GL backend: {why}")
    from mjgoals.run.runner import run

    out = tmp_path / "short"
    run(load_config(sets=["body.mode=kinematic", "run.timesteps=60"]), out, progress=False)
    capsys.readouterr()
    assert main(["video", str(out)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no learnt goals" in err[0]
    assert main(["video", str(out), "--goal", "3", "--no-mosaic"]) == 0
    err = capsys.readouterr().err
    assert "warning: goal 3 has no learnt target" in err
    assert (out / "videos" / "goal_03.mp4").is_file()


def test_video_errors_are_one_line(learnt, tmp_path, capsys):
    assert main(["video", str(learnt), "--goal", "99"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "99" in err
    broken = tmp_path / "broken"
    shutil.copytree(learnt, broken, ignore=shutil.ignore_patterns("videos"))
    (broken / "checkpoint.pkl").unlink()
    assert main(["video", str(broken)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "checkpoint.pkl" in err
