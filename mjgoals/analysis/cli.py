"""``mjgoals figures DIR`` and ``mjgoals video DIR``."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from mjgoals.errors import RunInterrupted, UserError

RANDOM_TIMESTEPS = 50_000  # length of the random-behaviour run made when none is given


def register(sub) -> None:
    p = sub.add_parser(
        "figures",
        help="draw the paper's figures from a run directory",
        description="Draw the paper's figures (PNG + their numbers as CSV/JSON) "
        "into DIR/figures/, with an index.html. A sweep directory (with "
        "sweep_spec.json) gets the sweep figures instead.",
    )
    p.add_argument("dir", metavar="DIR", help="run directory (or sweep directory)")
    p.add_argument(
        "--random-run",
        metavar="RDIR",
        type=Path,
        default=None,
        help="random-behaviour run (`mjgoals run --random`) for the reference line "
        "of Figs 3B/10; default: make one in DIR/figures/random_run (reused later; "
        "this command makes it, the figures only read it)",
    )
    p.add_argument(
        "--random-timesteps",
        type=int,
        default=None,
        metavar="N",
        help="length of the random run made when --random-run is not given "
        "(default 50000; a cached DIR/figures/random_run of another length is "
        "remade)",
    )
    p.set_defaults(func=_figures)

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


def _figures(args: argparse.Namespace) -> int:
    d = Path(args.dir)
    from mjgoals.run.rundir import RANDOM_TOUCH
    from mjgoals.sweep.plan import SPEC

    if (d / SPEC).is_file():  # written first: also a sweep killed before sweep.json
        from mjgoals.analysis.sweep_figures import draw_sweep_figures

        paths = draw_sweep_figures(d)
    else:
        from mjgoals.analysis.figures import draw_figures
        from mjgoals.run.loader import require_paper_agent
        from mjgoals.run.rundir import RunDir

        if args.random_timesteps is not None and args.random_timesteps <= 0:
            raise UserError("--random-timesteps must be positive")
        rd = RunDir(d)  # one-line errors for a missing or non-run directory before any work
        require_paper_agent(d, command="figures")
        if rd.config().run.random or rd.has(RANDOM_TOUCH):
            raise UserError(
                f"{rd.path}: a random-behaviour run has no goals to plot; pass it as --random-run"
            )
        random_run = args.random_run
        if random_run is None:
            random_run = ensure_random_run(d, timesteps=args.random_timesteps, log=_log)
        paths = draw_figures(d, random_run=random_run, log=_log)
    from mjgoals.analysis.report_page import write_report_page

    for p in [*paths, write_report_page(d)]:
        print(p)
    return 0


def ensure_random_run(run_dir: Path, *, timesteps: int | None, log) -> Path:
    """The random-behaviour reference of ``run_dir`` in ``run_dir/figures/random_run``: made
    with the run's config and ``run.random = true`` when missing, resumed when interrupted,
    repaired when damaged, remade when ``timesteps`` is given and differs from its length
    (None: reuse what is there, else RANDOM_TIMESTEPS). The one place that launches a run for
    the figures: the figures themselves only read run directories."""
    from mjgoals.run.rundir import RANDOM_RUN, RunDir, output_dir, read_summary, run_status
    from mjgoals.run.runner import run as run_model

    # figures/ and figures/random_run: real directories of the run, never links
    out = output_dir(run_dir, *RANDOM_RUN.split("/"), create=False)
    status = run_status(out)
    if status == "foreign":
        raise UserError(
            f"{out} is not a random-behaviour run directory; remove it or pass --random-run RDIR"
        )
    have = None
    if status in ("finished", "damaged", "interrupted"):
        try:
            have = int(RunDir(out).config().run.timesteps)
            if status == "finished":
                have = int((read_summary(out) or {}).get("timesteps", have))
        except UserError:
            status = "new"
    if status != "absent" and timesteps is not None and have != timesteps:
        log(f"figures: remaking {out} ({timesteps} timesteps asked, the cached one has {have})")
        status = "new"
    try:
        if status == "finished":
            return out
        if status in ("interrupted", "damaged"):
            log(f"figures: continuing the random run {out}")
            run_model(None, out, resume=True, progress=False)
            return out
        cfg = RunDir(run_dir).config()
        rcfg = dataclasses.replace(
            cfg,
            run=dataclasses.replace(
                cfg.run,
                random=True,
                trials=0,
                stop_when_converged=False,
                timesteps=int(timesteps or RANDOM_TIMESTEPS),
            ),
        )
        output_dir(out.parent.parent, out.parent.name)
        log(f"figures: making the random-behaviour reference run {out}")
        run_model(rcfg, out, force=status != "absent", progress=False)
    except RunInterrupted as exc:
        raise UserError(f"the random reference run was interrupted; {exc.advice()}") from None
    return out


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
    from mjgoals.run.loader import require_paper_agent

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
