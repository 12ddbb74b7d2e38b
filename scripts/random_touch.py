"""Touch statistics of the random exploration, with and without the restart at self-collision.

A standalone check of ``mjgoals.body.collision`` (not the product: ``mjgoals run --random`` is).
It replays the agent's random behaviour with no learning, in kinematic mode with the default
gaussian touch: per trial a rest window of 10 steps (body at theta = 0), then 100 active steps
(the last one without a body step) driven by the random trajectory generator of the motor
controller (new frequencies per trial, state 0, phase index 0; the first active step outputs
the fresh state). With ``restart``, every active body step that self-collides (the chain test)
restarts the generator from the current command with new frequencies at a random phase index in
[0, 100), as the original model does (docs/self_collision.md). ``--mode physics`` runs the same
with MuJoCo dynamics and the contact test.

Reports, over active body steps: the share with any touch, the restart rate, the most and least
touched sensors and each arm's least touched sensor on its upper and middle links (sensors 4-10
and 19-25; the distal links carry the hands), for the touch frequency (activation > 0.1) and
for the mean activation over touched steps (Fig. 3B).

    PYTHONPATH=. python scripts/random_touch.py --trials 3000

``--memory-curve`` instead measures the random-posture-memory curve of the self-touch benchmark
v2 (docs/benchmark.md, "Version 2"): N uniformly random postures remembered with their touch,
each target answered by the nearest remembered touch, for N = 50 ... 10,000 (nested, one
seeded pool), per hand and hand-blind, asked by touch and by per-hand touch, on the
development and the test set; kinematic from rest, and with ``--physics`` also physics mode
from rest and the held-out starts (each posture held 40 steps). Writes ``--json`` and the
figure ``--png``:

    PYTHONPATH=. python scripts/random_touch.py --memory-curve --physics \
        --json docs/benchmark_v2_memory_curve.json --png docs/benchmark_v2_memory_curve.png
"""

from __future__ import annotations

import argparse

import numpy as np

import mjgoals
from mjgoals.agent.motor_controller import NOISE_LEAKY_TANH, noise_step
from mjgoals.body import get_body
from mjgoals.body.collision import make_self_collision
from mjgoals.body.model import REST_POSTURE

RESET, ACTIVE, BETA, THRESHOLD = 10, 100, 50.0, 0.1
_RANGES = get_body().joint_ranges
JOINT_SPAN = _RANGES[:, 1] - _RANGES[:, 0]  # rad, hi - lo (lo = 0): scaled units -> angles


def simulate(trials: int, *, restart: bool, seed: int, mode: str = "kinematic") -> dict:
    env = mjgoals.load(mode)
    physics, task = env.physics, env.task
    collides = make_self_collision(physics)
    rng = np.random.default_rng(seed)
    n, freqs, command = np.zeros(6), np.zeros(6), np.zeros(6)
    steps = touched = restarts = 0
    count, total = np.zeros(30), np.zeros(30)
    for _ in range(trials):
        physics.set_posture(REST_POSTURE)
        for _ in range(RESET):
            task.fast_step(physics, REST_POSTURE)
        n[:] = 0.0
        freqs[:] = rng.random(6)
        t, fresh = 0, True
        for _ in range(ACTIVE - 1):
            if not fresh:
                noise_step(n, freqs, t, BETA, NOISE_LEAKY_TANH)
                t += 1
            fresh = False
            np.multiply(n, JOINT_SPAN, out=command)
            touch = task.fast_step(physics, command)
            steps += 1
            if touch.sum() > 0.0:
                touched += 1
                total += touch
                count += touch > THRESHOLD
            if restart and collides():
                restarts += 1  # n keeps the current (unclipped) command, scaled units
                t = int(rng.integers(0, 100))
                freqs[:] = rng.random(6)
    return {"steps": steps, "touched": touched, "restarts": restarts, "count": count, "sum": total}


def describe(name: str, r: dict) -> None:
    steps = r["steps"]
    freq = r["count"] / steps
    mean = r["sum"] / max(r["touched"], 1)
    print(
        f"{name}: {steps} active steps, any touch {r['touched'] / steps:.1%}, "
        f"restarts {r['restarts'] / steps:.1%} of steps"
    )
    for label, prof in (("frequency", freq), ("mean when touched", mean)):
        order = np.argsort(prof)
        print(
            f"  {label:>17}: most {order[::-1][:4].tolist()}, least {order[:4].tolist()}, "
            f"arm minima {4 + int(np.argmin(prof[4:11]))} and {19 + int(np.argmin(prof[19:26]))}"
        )


SIZES = (50, 100, 200, 500, 1000, 2000, 5000, 10_000)
PHYSICS_SIZES = (50, 200, 1000, 5000, 10_000)


def memory_curve(*, seed: int, physics: bool) -> dict:
    """The v2 random-posture-memory curve (module docstring) as a JSON-ready dict."""
    from mjgoals.benchmark.evaluate_v2 import (
        evaluate_v2,
        nearest_recall,
        random_memory,
        random_memory_curve,
    )
    from mjgoals.benchmark.targets_v2 import SETS, load_targets_v2

    out: dict = {"seed": seed, "sizes": list(SIZES), "kinematic": {}, "physics": {}}
    mem = random_memory(max(SIZES), seed=seed) if physics else None
    env = mjgoals.load("physics") if physics else None
    for name in SETS:
        ts = load_targets_v2(name)
        out["kinematic"][name] = random_memory_curve(ts, sizes=SIZES, seed=seed)
        out["ceiling_physics_" + name] = ts.ceiling()
        if not physics:
            continue
        rows: dict = {"sizes": list(PHYSICS_SIZES)}
        for q in ("touch", "hands"):
            got: dict = {"success": [], "blind": [], "success_rest": [], "success_held_out": []}
            for n in PHYSICS_SIZES:
                m = {k: v[:n] for k, v in mem.items()}
                res = evaluate_v2(nearest_recall(m, query=q, hold=40), env=env, targets=ts, query=q)
                r = res.rates("success")
                got["success"].append(r["pooled"])
                got["success_rest"].append(r["rest"])
                got["success_held_out"].append(r["held_out"])
                got["blind"].append(res.rates("blind")["pooled"])
            rows[f"{q}_query"] = got
        out["physics"][name] = rows
    return out


def plot_curve(curve: dict, png: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, name in zip(axes, ("test", "dev"), strict=True):
        k = curve["kinematic"][name]
        x = k["sizes"]
        ax.plot(
            x,
            k["hands_query"]["success"],
            "o-",
            c="C0",
            label="kinematic, per hand (asked by hand)",
        )
        ax.plot(
            x,
            k["touch_query"]["success"],
            "s--",
            c="C0",
            label="kinematic, per hand (asked by touch)",
        )
        ax.plot(
            x,
            k["touch_query"]["blind"],
            "^:",
            c="C7",
            label="kinematic, hand-blind (asked by touch)",
        )
        ax.axhline(1.0, c="C0", lw=0.8)
        p = curve["physics"].get(name)
        if p:
            ax.plot(
                p["sizes"],
                p["hands_query"]["success"],
                "o-",
                c="C3",
                label="physics, per hand (asked by hand)",
            )
            ax.plot(
                p["sizes"],
                p["touch_query"]["success"],
                "s--",
                c="C3",
                label="physics, per hand (asked by touch)",
            )
            ax.axhline(
                curve["ceiling_physics_" + name]["pooled"],
                c="C3",
                lw=0.8,
                ls="-.",
                label="physics ceiling (target posture commanded)",
            )
        ax.set_xscale("log")
        ax.set_xlabel("remembered random postures N")
        ax.set_title(f"{name} set")
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("benchmark v2 success (pooled over starts)")
    axes[0].legend(fontsize=7, loc="upper left")
    fig.suptitle("Random-posture memory on the self-touch benchmark v2 (nearest remembered touch)")
    fig.tight_layout()
    fig.savefig(png, dpi=110)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=2000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--mode", choices=("kinematic", "physics"), default="kinematic")
    p.add_argument("--memory-curve", action="store_true", help="the v2 random-memory curve")
    p.add_argument("--physics", action="store_true", help="with --memory-curve: physics too")
    p.add_argument("--json", help="with --memory-curve: write the numbers here")
    p.add_argument("--png", help="with --memory-curve: write the figure here")
    args = p.parse_args()
    if args.memory_curve:
        import json

        curve = memory_curve(seed=args.seed, physics=args.physics)
        text = json.dumps(curve, indent=1, sort_keys=True)
        if args.json:
            with open(args.json, "w") as fh:
                fh.write(text + "\n")
        else:
            print(text)
        if args.png:
            plot_curve(curve, args.png)
        return
    for restart in (False, True):
        describe(
            "with restart" if restart else "without restart",
            simulate(args.trials, restart=restart, seed=args.seed, mode=args.mode),
        )


if __name__ == "__main__":
    main()
