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
"""

from __future__ import annotations

import argparse

import numpy as np

import mjgoals
from mjgoals.agent.motor_controller import JOINT_SPAN, NOISE_LEAKY_TANH, noise_step
from mjgoals.body.collision import make_self_collision
from mjgoals.body.model import REST_POSTURE

RESET, ACTIVE, BETA, THRESHOLD = 10, 100, 50.0, 0.1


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


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=2000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--mode", choices=("kinematic", "physics"), default="kinematic")
    args = p.parse_args()
    for restart in (False, True):
        describe(
            "with restart" if restart else "without restart",
            simulate(args.trials, restart=restart, seed=args.seed, mode=args.mode),
        )


if __name__ == "__main__":
    main()
