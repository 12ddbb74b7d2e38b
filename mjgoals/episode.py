"""``mjgoals episode``: a headless episode of random smooth motion of the body.

Prints the steps per second and how often each sensor was touched; with ``--video`` renders
off-screen and writes an mp4 with the touched sensor sites lit in proportion to activation.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from mjgoals.errors import UserError

TOUCH_THRESHOLD = 0.1  # a sensor counts as touched at a step if its activation exceeds this

MAX_STEPS = 1_000_000
"""``--steps`` at most: the targets are made up front, (steps, 6) float64 (48 MB here); a
physics episode of this length takes a few minutes."""

DESCRIPTION = (
    "Run a headless episode of random smooth motion of the body (each joint follows a sum of "
    "two random sinusoids inside its range). Prints the steps per second and how often each "
    "sensor was touched; with --video, renders off-screen and writes an mp4 with the touched "
    "sensor sites lit in proportion to their activation."
)


def smooth_random_targets(n_steps: int, rng: np.random.Generator) -> np.ndarray:
    """(n_steps, 6) smooth random target angles [rad] inside the joint ranges: per joint a sum
    of two sinusoids with random periods of 50-100 steps and random phases."""
    from mjgoals.body.model import JOINT_RANGES

    lo, hi = JOINT_RANGES[:, 0], JOINT_RANGES[:, 1]
    t = np.arange(n_steps)[:, None]
    u = np.full((n_steps, 6), 0.5)
    for _ in range(2):
        period = rng.uniform(50, 100, size=6)
        phase = rng.uniform(0, 2 * np.pi, size=6)
        u += 0.25 * np.sin(2 * np.pi * t / period + phase)
    return lo + (hi - lo) * np.clip(u, 0.0, 1.0)


def check_steps(steps: int) -> None:
    """ValueError unless ``steps`` is an integer in [1, MAX_STEPS]."""
    if isinstance(steps, bool) or not isinstance(steps, int) or not 1 <= steps <= MAX_STEPS:
        raise ValueError(f"steps must be an integer in [1, {MAX_STEPS}], got {steps!r:.60}")


def run_episode(
    mode: str = "physics",
    steps: int = 1000,
    *,
    seed: int = 0,
    video: str | None = None,
    width: int = 320,
    height: int = 240,
    fps: float = 50.0,
) -> dict:
    """Run an episode through the fast path. Returns {"steps_per_second", "touch_counts" (30,),
    "steps"}; writes ``video`` (mp4) if given (one frame per step)."""
    check_steps(steps)
    import mjgoals.body  # noqa: F401  (GL backend first)
    from mjgoals.task import load

    env = load(mode, seed=seed)
    env.reset()
    targets = smooth_random_targets(steps, np.random.default_rng(seed))
    counts = np.zeros(30, dtype=np.int64)
    task, physics = env.task, env.physics
    renderer = writer = None
    if video:
        from mjgoals.body.rendering import Renderer, VideoWriter, gl_available

        ok, why = gl_available()
        if not ok:
            raise UserError(f"cannot render: {why}")
        parent = Path(video).resolve().parent
        if not parent.is_dir():
            raise UserError(f"--video {video}: directory {parent} does not exist")
        from mjgoals.run.rundir import atomic_output

        output = atomic_output(video)  # a full disk or a kill never leaves a truncated mp4
        tmp = output.__enter__()
        renderer = Renderer(physics, width, height)
        writer = VideoWriter(str(tmp), (height, width), fps=fps)
        writer.__enter__()
    t0 = time.perf_counter()
    sim_time = 0.0
    try:
        for k in range(steps):
            ts = time.perf_counter()
            touch = task.fast_step(physics, targets[k])
            counts += touch > TOUCH_THRESHOLD
            sim_time += time.perf_counter() - ts
            if renderer is not None:
                writer.add(renderer.render(touch))
    except BaseException as exc:
        if writer is not None:
            renderer.close()
            try:
                writer.__exit__(None, None, None)
            except Exception:  # noqa: BLE001 - the original error is the one to report
                pass
            output.__exit__(type(exc), exc, exc.__traceback__)
        raise
    if writer is not None:
        renderer.close()
        try:
            writer.__exit__(None, None, None)
        except OSError as exc:
            output.__exit__(type(exc), exc, exc.__traceback__)
            raise UserError(f"cannot write {video}: {exc.strerror or exc}") from None
        except Exception as exc:  # the encoder failed (e.g. ffmpeg on a full disk)
            output.__exit__(type(exc), exc, exc.__traceback__)
            raise UserError(f"cannot write {video}: {type(exc).__name__}") from None
        output.__exit__(None, None, None)
    wall = time.perf_counter() - t0
    return {
        "steps": steps,
        "steps_per_second": steps / sim_time if sim_time > 0 else float("inf"),
        "wall_seconds": wall,
        "touch_counts": counts,
    }


def _cmd(args: argparse.Namespace) -> int:
    from mjgoals.errors import UserError

    if not 1 <= args.steps <= MAX_STEPS:
        raise UserError(f"--steps must be in [1, {MAX_STEPS:_}], got {args.steps}")
    if not 0 <= args.seed < 2**32:
        raise UserError(f"--seed must be in 0 .. 2**32 - 1, got {args.seed}")
    if args.video and not str(args.video).endswith(".mp4"):
        raise UserError("--video must name an .mp4 file")
    res = run_episode(args.mode, args.steps, seed=args.seed, video=args.video)
    print(
        f"mode={args.mode} steps={res['steps']} seed={args.seed}: "
        f"{res['steps_per_second']:.0f} steps/s (simulation + touch), "
        f"wall {res['wall_seconds']:.2f} s"
    )
    print(f"touch counts per sensor (steps with activation > {TOUCH_THRESHOLD}):")
    c = res["touch_counts"]
    for i in range(0, 30, 10):
        print("  " + " ".join(f"{i + j:2d}:{c[i + j]:<6d}" for j in range(10)))
    print(f"fraction of steps touched per sensor: mean {c.mean() / res['steps']:.3f}")
    if args.video:
        print(f"video written to {args.video}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``episode`` subcommand."""
    p = subparsers.add_parser(
        "episode",
        help="run a headless episode of random smooth motion of the body",
        description=DESCRIPTION,
    )
    p.add_argument(
        "--mode",
        choices=("physics", "kinematic"),
        default="physics",
        help="physics: MuJoCo dynamics with the position servo; kinematic: each posture set "
        "directly (default: physics)",
    )
    p.add_argument(
        "--steps",
        type=int,
        default=1000,
        help=f"env steps (20 ms each), 1 to {MAX_STEPS:_} (default: 1000)",
    )
    p.add_argument(
        "--seed", type=int, default=0, help="seed of the random motion, 0 to 2**32 - 1 (default: 0)"
    )
    p.add_argument(
        "--video",
        metavar="FILE.mp4",
        default=None,
        help="also render the episode to this mp4, 320x240 at 50 fps (default: no video; "
        "needs a GL backend)",
    )
    p.set_defaults(func=_cmd)
