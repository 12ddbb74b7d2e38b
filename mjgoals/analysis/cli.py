"""``mjgoals video DIR`` (``mjgoals figures``, which may launch a reference run, is registered
by mjgoals.run.cli: the analysis only reads run directories)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mjgoals.errors import UserError


def register(sub) -> None:
    v = sub.add_parser(
        "video",
        help="render videos of the learnt goals",
        description="Recall each learnt goal from the rest posture and render it "
        "off-screen to DIR/videos/goal_KK.mp4, plus a mosaic all_goals.mp4.",
    )
    v.add_argument("dir", metavar="DIR", help="run directory")
    v.add_argument(
        "--goal",
        type=int,
        nargs="+",
        action="extend",
        default=None,
        metavar="K",
        help="only these goals (default: every goal with a target)",
    )
    v.add_argument(
        "--mode",
        choices=("physics", "kinematic"),
        default=None,
        help="body mode for the recall (default: the run's mode)",
    )
    v.add_argument(
        "--timelapse",
        action="store_true",
        help="also render a time-lapse of development (DIR/videos/timelapse.mp4)",
    )
    v.add_argument("--no-mosaic", action="store_true", help="skip all_goals.mp4")
    v.add_argument(
        "--size",
        default=None,
        metavar="WxH",
        help="frame size of the per-goal videos (default 1280x720)",
    )
    v.set_defaults(func=_video)


def _log(msg: str) -> None:
    print(msg, file=sys.stderr)


def _parse_size(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise UserError(f"--size must look like 320x240, got {text!r}") from None
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise UserError(f"--size out of range: {text}")
    return w, h


def _video(args: argparse.Namespace) -> int:
    from mjgoals.analysis.videos import render_videos
    from mjgoals.run.checkpoint import require_paper_agent

    require_paper_agent(Path(args.dir), command="video")
    paths = render_videos(
        Path(args.dir),
        goals=args.goal,
        mode=args.mode,
        timelapse=args.timelapse,
        mosaic=not args.no_mosaic,
        size=_parse_size(args.size),
        log=_log,
    )
    for p in paths:
        print(p)
    return 0
