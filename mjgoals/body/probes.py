"""Probes of the physics body: joint-limit overshoot and tracking, shared by the tests and
``scripts/bench.py tracking``.

Overshoot of a posture q (6,) [rad]: how far the joint furthest outside its range is outside
it, ``max_j max(lo_j - q_j, q_j - hi_j, 0)``. The probes of models/README.md:

* ``random_targets``: a new uniformly random target inside the action spec every env step;
* ``corner_targets``: a new random corner of the action spec every env step (each joint at its
  lower or upper limit, :func:`corner_targets`): every joint swings its full range toward a
  limit at once, the hardest case for the limits;
* ``smooth``: a smooth random trajectory over the full joint ranges (:func:`smooth_trajectory`);
* ``push``: the left hand lowered onto the right upper link (its shoulder at its lower limit,
  0 rad), pushing the link toward the limit, at three points along the link.

Each probe reads the posture at the end of every env step (what an observation sees) or, with
``within_step=True``, the worst posture over the step's MuJoCo substeps (physics mode).
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjgoals.body.model import JOINT_RANGES, forward_kinematics

__all__ = [
    "corner_target_probe",
    "corner_targets",
    "hand_link_crossings",
    "left_hand_ik",
    "overshoot",
    "push_probe",
    "random_target_probe",
    "smooth_probe",
    "smooth_trajectory",
]

LO, HI = JOINT_RANGES[:, 0], JOINT_RANGES[:, 1]


def overshoot(q) -> float:
    """Largest distance [rad] of a joint of q (6,) outside its range (0 if all inside)."""
    q = np.asarray(q, dtype=np.float64)
    return float(max(0.0, (LO - q).max(), (q - HI).max()))


def smooth_trajectory(n_steps: int, seed: int = 0) -> np.ndarray:
    """(n_steps, 6) smooth random targets [rad]: per joint a sum of two sinusoids with random
    periods of 50-100 env steps, spanning most of the joint range (like the agent's random
    exploration, whose targets change over ~50-100 steps), clipped to the full range."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_steps)[:, None]
    u = np.zeros((n_steps, 6))
    for _ in range(2):
        period = rng.uniform(50, 100, size=6)
        phase = rng.uniform(0, 2 * np.pi, size=6)
        u += 0.25 * np.sin(2 * np.pi * t / period + phase)
    u = 0.5 + u  # in [0, 1]
    return LO + (HI - LO) * np.clip(u, 0.0, 1.0)


def corner_targets(n_steps: int, seed: int = 0) -> np.ndarray:
    """(n_steps, 6) random corners of the action spec [rad]: each joint independently at its
    lower or upper limit, a fresh draw every env step."""
    rng = np.random.default_rng(seed)
    return np.where(rng.random((n_steps, 6)) < 0.5, LO, HI)


def _run(env, targets, within_step: bool = False) -> np.ndarray:
    task, physics = env.task, env.physics
    out = np.empty(len(targets))
    if not within_step:
        for k, a in enumerate(targets):
            task.fast_step(physics, a)
            out[k] = overshoot(physics.data.qpos[:6])
        return out
    # the same physics as ``fast_step``, one MuJoCo substep at a time (touch is not computed:
    # it is an observation and does not act on the body)
    m, d = physics.model.ptr, physics.data.ptr
    for k, a in enumerate(targets):
        physics.apply_target(a)
        worst = 0.0
        for _ in range(physics.substeps):
            mujoco.mj_step(m, d)
            worst = max(worst, overshoot(d.qpos[:6]))
        mujoco.mj_kinematics(m, d)
        out[k] = worst
    return out


def random_target_probe(
    env, n: int = 2000, *, seed: int = 0, within_step: bool = False
) -> np.ndarray:
    """(n,) overshoot [rad] after each of n env steps with a fresh uniformly random target in
    the joint ranges (the action spec) each step, from rest. ``within_step``: the worst over
    each step's MuJoCo substeps instead (physics mode only)."""
    env.reset()
    targets = np.random.default_rng(seed).uniform(LO, HI, size=(n, 6))
    return _run(env, targets, within_step)


def corner_target_probe(
    env, n: int = 2000, *, seed: int = 0, within_step: bool = False
) -> np.ndarray:
    """(n,) overshoot [rad] after each of n env steps with a fresh random corner of the action
    spec (:func:`corner_targets`) each step, from rest; ``within_step`` as in
    :func:`random_target_probe`."""
    env.reset()
    return _run(env, corner_targets(n, seed), within_step)


def smooth_probe(env, n: int = 5000, *, seed: int = 0, within_step: bool = False) -> np.ndarray:
    """(n,) overshoot [rad] along :func:`smooth_trajectory` (n steps), from rest;
    ``within_step`` as in :func:`random_target_probe`."""
    env.reset()
    return _run(env, smooth_trajectory(n, seed), within_step)


def left_hand_ik(point, *, n: int = 100_000, seed: int = 0) -> tuple[np.ndarray, float]:
    """(left-arm angles (3,) rad, error) of the best of n random left-arm postures for putting
    the left hand at ``point`` (x, y) (closed-form kinematics)."""
    rng = np.random.default_rng(seed)
    th = rng.uniform(LO[:3], HI[:3], size=(n, 3))
    phi = -th
    phi[:, 0] += np.pi  # the left arm is mirrored (models/README.md)
    c = np.cumsum(phi, axis=1)
    hand = np.array([-1.0, 0.0]) + np.stack([np.cos(c).sum(1), np.sin(c).sum(1)], axis=1)
    err = np.linalg.norm(hand - np.asarray(point), axis=1)
    k = int(np.argmin(err))
    return th[k], float(err[k])


def push_probe(
    env, xs=(1.2, 1.5, 1.8), *, steps: int = 120, within_step: bool = False
) -> np.ndarray:
    """(len(xs),) worst overshoot [rad] while the left hand, starting 0.35 above the right upper
    link at x, is lowered smoothly (over 40 steps) to a target 0.4 below it and held there:
    the hand presses the link toward its shoulder's lower limit (right arm at rest, 0 rad);
    ``within_step`` as in :func:`random_target_probe`."""
    worst = []
    for x in xs:
        above, _ = left_hand_ik((x, 0.35))
        below, _ = left_hand_ik((x, -0.4))
        start = np.concatenate([above, np.zeros(3)])
        end = np.concatenate([below, np.zeros(3)])
        env.reset()
        env.physics.set_posture(start)
        ramp = np.clip((np.arange(steps) - 10) / 40.0, 0.0, 1.0)[:, None]
        worst.append(_run(env, start + (end - start) * ramp, within_step).max())
    return np.array(worst)


# Body-line segments (mjgoals.body.model: 8 points, 7 segments) a hand can pass through: all
# but its own arm's. (hand point, segments)
_FOREIGN_SEGMENTS = ((0, np.array([3, 4, 5, 6])), (7, np.array([0, 1, 2, 3])))


def _sides(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(projection parameter t, side sign, distance) of each hand to each foreign segment."""
    t, sign, dist = [], [], []
    for h, seg in _FOREIGN_SEGMENTS:
        a, ab = points[seg], points[seg + 1] - points[seg]
        rel = points[h] - a
        length2 = (ab * ab).sum(axis=1)
        cross = ab[:, 0] * rel[:, 1] - ab[:, 1] * rel[:, 0]
        t.append((rel * ab).sum(axis=1) / length2)
        sign.append(np.sign(cross))
        dist.append(np.abs(cross) / np.sqrt(length2))
    return np.concatenate(t), np.concatenate(sign), np.concatenate(dist)


def hand_link_crossings(env, targets) -> int:
    """How many times a hand passed through a link or the torso not on its own arm while the
    physics followed ``targets`` (n, 6) [rad] from rest: between two MuJoCo substeps the hand
    changed sides of the segment while its projection fell on the segment and it was within
    0.3 link units of it (going round a link's end does not count). Physics mode."""
    env.reset()
    physics = env.physics
    m, d = physics.model.ptr, physics.data.ptr
    prev = _sides(forward_kinematics(d.qpos[:6]))
    count = 0
    for a in targets:
        physics.apply_target(a)
        for _ in range(physics.substeps):
            mujoco.mj_step(m, d)
            cur = _sides(forward_kinematics(d.qpos[:6]))
            on = (cur[0] >= 0) & (cur[0] <= 1) & (prev[0] >= 0) & (prev[0] <= 1)
            near = (cur[2] < 0.3) & (prev[2] < 0.3)
            count += int((on & near & (cur[1] != prev[1]) & (cur[1] != 0)).sum())
            prev = cur
        mujoco.mj_kinematics(m, d)
    return count
