"""Evaluate a learnt run of today's intrinsic-goal agent on the self-touch benchmark.

    python scripts/benchmark_agent.py RUN_DIR [--mode kinematic|physics] [--max-steps K]
        [--rule final|any] [--replay] [--json OUT.json]

The recall is the agent interface's (``mjgoals.agents.intrinsic_goals``, docs/agents.md): draw
the target touch on the agent's touch retina (paper Fig. 13), take the goal whose SOM prototype
wins on it (paper eq. 4: the largest w.x^ - |w|^2/2), recall that goal from rest
(``Agent.recall``: readout only, no noise, no learning) and return the joint angles of the
recalled trajectory as the commands; a random run's recall is its random exploration.

Coverage: from ``matches.npz`` (the postures of goal matches: a lower bound), and with
``--replay`` over every body step of learning, by re-running the run's agent from its config
and seed with a coverage counter (the replay is checked against the run's final SOM weights).
Loads the agent from the run's checkpoint (``mjgoals.run.runner.load_agent``), so use it only on
run directories you made yourself.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from mjgoals.agent.agent import TRIAL_END, Agent
from mjgoals.agents.intrinsic_goals import paper_agent
from mjgoals.benchmark import (
    CoverageCounter,
    evaluate,
    hand_touch,
    load_targets,
)
from mjgoals.compare.rundata import coverage_from_run
from mjgoals.run.checkpoint import load_agent
from mjgoals.run.rundir import RunDir
from mjgoals.task import make_env


def make_recall(cfg, agent: Agent, max_steps: int, mode: str | None = None):
    """``recall(target_touch) -> (T, 6)`` for the benchmark: the agent interface's recall
    (``mjgoals.agents.intrinsic_goals``: the winning goal's skill, recalled from rest on a
    private environment of ``mode``, cached per goal); records the goal used per target."""
    if mode is not None and mode != cfg.body.mode:
        cfg = dataclasses.replace(cfg, body=dataclasses.replace(cfg.body, mode=mode))
    wrapped = paper_agent(cfg, agent, np.random.SeedSequence(cfg.run.seed))
    goals: list[int] = []

    def recall(target: np.ndarray) -> np.ndarray:
        goals.append(agent.goal_for_touch(target))
        return wrapped.recall(target, max_steps=max_steps)

    recall.goals = goals  # type: ignore[attr-defined]
    return recall


def replay_coverage(run_dir: Path) -> tuple[dict, dict]:
    """Re-run the run's learning (same config and seed, the runner's loop order) counting, at
    every body step, which sensors each hand touched. Returns (coverage, check)."""
    rd = RunDir(run_dir)
    cfg, summary = rd.config(), rd.summary()
    if cfg.run.random:
        raise ValueError("replay is for learning runs")
    env, body = make_env(cfg), rd.body()
    agent = Agent.for_env(cfg, cfg.run.seed, env)
    task, physics = env.task, env.physics
    physics.set_posture(body.rest_posture)
    tm = body.touch_model(dataclasses.replace(cfg.touch, model="gaussian"))
    counter = CoverageCounter(touch_model=tm, body=body)
    touch = np.zeros(body.n_sensors)
    posture = physics.data.qpos[:6]
    end = int(summary["timesteps"])
    rest = cfg.body.trial_reset == "rest"
    collide = body.self_collision(physics) if cfg.motor_controller.collision_restart else None
    collided = False
    while True:  # the runner's loop order (mjgoals/run/runner.py)
        if agent.step(touch, posture, collided) != TRIAL_END:
            touch = task.fast_step(physics, agent.action)
            collided = collide() if collide is not None else False
            if touch.any():
                sens, hands = physics.fast_positions()
                counter.update_hand_touch(hand_touch(sens, hands, tm))
        else:
            collided = False
            if rest:
                physics.set_posture(body.rest_posture)
            if agent.timestep >= end:
                break
    final = load_agent(run_dir)
    check = {
        "timesteps": agent.timestep,
        "run_timesteps": end,
        "som_weights_equal": bool(np.array_equal(agent.som_weights, final.som_weights)),
        "touch_steps": int(counter.steps),
    }
    return counter.covered(), check


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--mode", choices=("kinematic", "physics"), default=None)
    ap.add_argument("--max-steps", type=int, default=100)
    ap.add_argument("--rule", choices=("final", "any"), default="final")
    ap.add_argument("--replay", action="store_true", help="coverage over all of learning")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    cfg = RunDir(args.run_dir).config()
    agent = load_agent(args.run_dir)
    targets = load_targets()
    t0 = time.perf_counter()
    recall = make_recall(cfg, agent, args.max_steps, args.mode)
    res = evaluate(
        recall,
        env=make_env(cfg, args.mode),
        targets=targets,
        max_steps=args.max_steps,
        rule=args.rule,
    )
    out = {
        "run_dir": str(args.run_dir),
        "mode": args.mode or cfg.body.mode,
        "benchmark": res.to_dict(),
        "goals_used": sorted(set(recall.goals)),
        "seconds": round(time.perf_counter() - t0, 2),
    }
    cov = coverage_from_run(args.run_dir, source="matches")
    out["coverage_matches"] = {h: int(v.sum()) for h, v in cov.items()}
    out["coverage_matches_sensors"] = {h: np.flatnonzero(v).tolist() for h, v in cov.items()}
    if args.replay:
        full, check = replay_coverage(args.run_dir)
        out["coverage_learning"] = {h: int(v.sum()) for h, v in full.items()}
        out["coverage_learning_sensors"] = {h: np.flatnonzero(v).tolist() for h, v in full.items()}
        out["replay_check"] = check
    b = out["benchmark"]
    print(
        f"success {b['success_rate']:.2f} ({b['rule']}, K={b['max_steps']}), reached at any "
        f"step {b['reached_any_rate']:.2f}, by hand {b['by_hand']}, goals used "
        f"{len(out['goals_used'])}"
    )
    print(f"coverage (matches only): {out['coverage_matches']}")
    if args.replay:
        print(f"coverage (all of learning): {out['coverage_learning']}; {out['replay_check']}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
