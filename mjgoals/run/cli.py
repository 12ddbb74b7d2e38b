"""``mjgoals run`` and ``mjgoals evaluate``."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from datetime import datetime
from pathlib import Path

from mjgoals.agents import AGENTS, PAPER_AGENTS, agent_class
from mjgoals.config import (
    CHOICES,
    PRESETS,
    RANGES,
    Config,
    ConfigError,
    bounds_table,
    load_config,
    parse_set,
    to_toml,
)
from mjgoals.errors import RunInterrupted, UserError

BODIES = CHOICES[("body", "name")]

MAX_REPEATS = 1000
"""``evaluate --repeats`` at most (each repeat recalls every goal once)."""

MAX_START_NOISE = 1.0
"""rad: ``evaluate --start-noise`` at most (a joint range is 1.2-1.4 pi rad)."""


def add_config_options(p: argparse.ArgumentParser, *, per_run: bool = True) -> None:
    """The options that build a run's config (shared with ``mjgoals sweep``, which passes
    ``per_run=False``: it derives each run's seed itself and has no random mode). Each help
    text names the config key it sets and its default."""
    d = Config()
    p.add_argument(
        "--config",
        metavar="FILE.toml",
        help="TOML file with config sections (default: none, every key at its default; "
        "'mjgoals config' prints them all)",
    )
    p.add_argument(
        "--set",
        metavar="SECTION.KEY=VALUE",
        action="append",
        default=[],
        dest="sets",
        help="override one config value (repeatable); 'mjgoals config --bounds' lists every "
        "numeric key with its default and allowed range",
    )
    p.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        help="'paper': every code-vs-paper switch set to the paper's equations (default: "
        "none, the authors' code's values)",
    )
    if per_run:
        p.add_argument(
            "--agent",
            metavar="NAME",
            help="the agent that learns (agent.name; default intrinsic-goals, the paper's): "
            + ", ".join(AGENTS),
        )
        p.add_argument("--seed", type=int, help=f"run seed (run.seed; default {d.run.seed})")
    p.add_argument(
        "--mode",
        choices=["physics", "kinematic"],
        help=f"body mode (body.mode; default {d.body.mode})",
    )
    p.add_argument(
        "--body",
        metavar="NAME",
        help=f"the body (body.name; default {d.body.name}): " + ", ".join(BODIES),
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--timesteps",
        type=int,
        help=f"run length in timesteps (run.timesteps; default {d.run.timesteps:_})",
    )
    g.add_argument(
        "--trials",
        type=int,
        help="run length in trials, instead of timesteps (run.trials; default "
        f"{d.run.trials}: the run is counted in timesteps)",
    )
    if per_run:
        p.add_argument(
            "--random",
            action="store_true",
            help="random motor behaviour: exploration only, no learning (run.random; default off)",
        )


def config_from_args(args: argparse.Namespace) -> Config:
    """Defaults <- preset <- --config <- --set <- the dedicated options."""
    sets = list(args.sets)
    parse_set(sets)  # a malformed --set is reported before anything else
    agent = getattr(args, "agent", None)
    if agent is not None:
        if agent not in AGENTS:
            raise UserError(f"unknown agent {agent!r}; expected one of {', '.join(AGENTS)}")
        sets.append(f"agent.name={agent}")
    if getattr(args, "seed", None) is not None:
        sets.append(f"run.seed={args.seed}")
    if args.mode is not None:
        sets.append(f"body.mode={args.mode}")
    body = getattr(args, "body", None)
    if body is not None:
        if body not in BODIES:
            raise UserError(f"unknown body {body!r}; expected one of {', '.join(BODIES)}")
        sets.append(f"body.name={body}")
    if args.timesteps is not None:
        sets += [f"run.timesteps={args.timesteps}", "run.trials=0"]
    if args.trials is not None:
        sets.append(f"run.trials={args.trials}")
    if getattr(args, "random", False):
        sets.append("run.random=true")
    try:
        return load_config(args.config, sets, args.preset)
    except UnicodeDecodeError:
        raise ConfigError(f"--config {args.config}: not UTF-8 text") from None
    except OSError as exc:
        raise ConfigError(f"--config {args.config}: {exc.strerror or exc}") from None


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run an agent on the body (the main job; default the paper's intrinsic-goal agent)",
        description="Run the agent (--agent, default intrinsic-goals) headless; writes a run "
        "directory (docs/rundir.md, docs/agents.md).",
    )
    add_config_options(p)
    p.add_argument(
        "--out", metavar="DIR", help="run directory (default: runs/<time>-<mode>-s<seed>)"
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="replace --out if it is an mjgoals run or sweep directory (nothing else)",
    )
    p.add_argument(
        "--resume",
        metavar="DIR",
        help="continue an interrupted run directory; on a finished one, regenerate "
        "missing or damaged derived files from its checkpoint",
    )
    p.add_argument(
        "--no-progress", action="store_true", help="no progress bar (default: a bar on stderr)"
    )
    p.set_defaults(func=_run)

    c = sub.add_parser(
        "config",
        help="print the resolved config as TOML",
        description="Print the config a run with these options would use; the "
        "output is a valid --config file.",
    )
    add_config_options(c)
    c.add_argument(
        "--bounds",
        action="store_true",
        help="print every numeric key with its default and allowed range instead",
    )
    c.set_defaults(func=_config)

    e = sub.add_parser(
        "evaluate",
        help="recall every learnt goal and tabulate success",
        description="Recall each goal from the rest posture (no exploration, "
        "no learning) and write DIR/evaluation.csv.",
    )
    e.add_argument("dir", metavar="DIR", help="a finished run directory")
    e.add_argument(
        "--repeats",
        type=int,
        default=10,
        help=f"recalls per goal, 1 to {MAX_REPEATS} (default 10)",
    )
    e.add_argument(
        "--start-noise",
        type=float,
        default=0.02,
        help="|N(0, s)| rad added to the rest posture for each repeat after the "
        f"first, 0 to {MAX_START_NOISE:g} (default 0.02; 0 = every repeat identical)",
    )
    e.add_argument(
        "--mode",
        choices=["physics", "kinematic"],
        help="body mode for the recall (default: the run's)",
    )
    e.add_argument(
        "--max-steps",
        type=int,
        help=f"active steps per recall, 1 to {RANGES[('run', 'goal_window')][1]:_} (default: "
        "the run's goal window)",
    )
    e.add_argument(
        "--set",
        dest="benchmark_set",
        choices=["dev", "test"],
        help="instead, evaluate the self-touch benchmark v2 on this target set "
        "(docs/benchmark.md) and write DIR/evaluation-benchmark_SET.csv and .json",
    )
    e.set_defaults(func=_evaluate)
    register_figures(sub)


def _config(args: argparse.Namespace) -> int:
    """``mjgoals config``: the resolved config as TOML, or (``--bounds``) the bounds table."""
    cfg = config_from_args(args)
    if not args.bounds:
        print(to_toml(cfg), end="")
        return 0
    rows = [("key", "default", "min", "max"), *bounds_table()]
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    for row in rows:
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip())
    return 0


def _run(args: argparse.Namespace) -> int:
    from mjgoals.errors import RunInterrupted
    from mjgoals.run.runner import run

    command = ["mjgoals", *sys.argv[1:]]
    if args.resume is not None:
        extra = (
            args.out,
            args.config,
            args.sets,
            args.preset,
            args.force,
            args.agent,
            args.seed,
            args.mode,
            args.timesteps,
            args.trials,
            args.random,
        )
        if any(v not in (None, False, []) for v in extra):
            raise UserError(
                "--resume DIR takes no config or output options: the run "
                "continues with its own config.toml"
            )
        if not args.resume:
            raise UserError("--resume needs a directory (got an empty string)")
        out = Path(args.resume)
        cfg = None
    else:
        if args.out is not None and not args.out.strip():
            raise UserError("--out needs a directory (got an empty string)")
        cfg = config_from_args(args)
        if cfg.agent.name not in PAPER_AGENTS:
            agent_class(cfg.agent.name)  # a missing optional extra: one line, before any file
        if args.out is not None:
            out = Path(args.out)
        else:
            stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
            out = Path("runs") / f"{stamp}-{cfg.body.mode}-s{cfg.run.seed}"
    try:
        summary = run(
            cfg,
            out,
            resume=args.resume is not None,
            force=args.force,
            progress=not args.no_progress,
            command=command,
        )
    except RunInterrupted as exc:
        print(exc.advice(), file=sys.stderr)
        return 130
    if summary.get("repaired"):
        print(f"{out}: repaired {', '.join(summary['repaired'])} from the checkpoint")
    _print_summary(out, summary)
    return 0


def _print_summary(out: Path, s: dict) -> None:
    if s.get("agent") not in (None, *PAPER_AGENTS):
        cov = s["coverage"]
        success = s["benchmark_success"]
        print(
            f"{out}: agent {s['agent']}, {s['timesteps']} timesteps in {s['wall_seconds']:.1f} s "
            f"({s['timesteps_per_second']} timesteps/s)"
        )
        print(
            f"  benchmark success {'-' if success is None else f'{success:.2f}'}, coverage "
            f"left {cov['left']} right {cov['right']} sensors"
        )
        return
    conv = (
        f"converged at timestep {s['converged_timestep']} (trial {s['converged_trial']})"
        if s["converged"]
        else "not converged"
    )
    print(
        f"{out}: {s['trials']} trials, {s['timesteps']} timesteps in {s['wall_seconds']:.1f} s "
        f"({s['timesteps_per_second']} timesteps/s)"
    )
    if not s.get("random"):
        print(
            f"  goals discovered {s['goals_discovered']}, competent {s['goals_competent']}/"
            f"{len(s['competence'])}, mean competence {s['mean_competence']:.3f}, {conv}"
        )


def _evaluate(args: argparse.Namespace) -> int:
    from mjgoals.run.checkpoint import require_paper_agent
    from mjgoals.run.evaluate import evaluate

    check_evaluate_options(args)
    require_paper_agent(Path(args.dir), command="evaluate")
    if args.benchmark_set is not None:
        from mjgoals.run.evaluate import evaluate_benchmark

        out = evaluate_benchmark(Path(args.dir), set_name=args.benchmark_set, mode=args.mode)
        print(json.dumps({k: out[k] for k in ("set", "mode", "success", "blind", "ceiling")}))
        return 0
    table = evaluate(
        Path(args.dir),
        repeats=args.repeats,
        start_noise=args.start_noise,
        mode=args.mode,
        max_steps=args.max_steps,
    )
    print(json.dumps(table["summary"]))
    return 0


def check_evaluate_options(args: argparse.Namespace) -> None:
    """One-line UserErrors for ``evaluate`` options outside their bounds."""
    if not math.isfinite(args.start_noise):
        raise UserError(f"--start-noise must be a finite number, got {args.start_noise}")
    if not 0.0 <= args.start_noise <= MAX_START_NOISE:
        raise UserError(
            f"--start-noise must be in [0, {MAX_START_NOISE:g}] rad, got {args.start_noise:g}"
        )
    if not 1 <= args.repeats <= MAX_REPEATS:
        raise UserError(f"--repeats must be in [1, {MAX_REPEATS}], got {args.repeats}")
    hi = RANGES[("run", "goal_window")][1]
    if args.max_steps is not None and not 1 <= args.max_steps <= hi:
        raise UserError(f"--max-steps must be in [1, {hi}], got {args.max_steps}")


# ----------------------------------------------------------------------------- mjgoals figures
RANDOM_TIMESTEPS = 50_000  # length of the random-behaviour run made when none is given


def register_figures(sub: argparse._SubParsersAction) -> None:
    """``mjgoals figures DIR``: registered here, with the runs, because it may launch the
    random-behaviour reference run (:func:`ensure_random_run`); the figures themselves
    (mjgoals.analysis) only read run directories."""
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
        from mjgoals.run.checkpoint import require_paper_agent
        from mjgoals.run.rundir import RunDir

        if args.random_timesteps is not None and args.random_timesteps <= 0:
            raise UserError("--random-timesteps must be positive")
        rd = RunDir(d)  # one-line errors for a missing or non-run directory before any work
        require_paper_agent(d, command="figures")
        rd.body()  # a run of a body this version does not know: one line before any work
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
