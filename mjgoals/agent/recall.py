"""Goal recall (paper §5, "goals as pointers to skills"): run one goal's learnt skill.

The recall uses only the environment's public ``dm_env`` interface (``reset``, ``step`` and the
``touch`` / ``joint_angles`` observations), so it works for any body the agent was built for.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjgoals.agent.state import TRIAL_END


@dataclass
class RecallResult:
    """One recalled skill. joint_angles (T, J) rad and touch (T, S): the start posture (the
    last reset-window step), then one row per active step's body step."""

    goal: int
    matched: bool
    steps: int
    joint_angles: np.ndarray
    touch: np.ndarray


def recall(
    agent,
    goal: int,
    env,
    *,
    max_steps: int | None = None,
    start_posture: np.ndarray | None = None,
) -> RecallResult:
    """Run the learnt skill of ``goal``: readout only, no exploration noise, no learning.

    A copy of ``agent`` runs one trial on ``env`` (reset first): its reset window commands
    ``start_posture`` (J,) rad (default: the agent's rest posture), then at most ``max_steps``
    active steps (default: the goal window) end at the goal's match or time out. ``agent`` is
    left unchanged; ``env`` is stepped.
    """
    n_goals = agent.cfg.n_goals
    if not 0 <= int(goal) < n_goals:
        raise ValueError(f"goal {goal} out of range 0..{n_goals - 1}")
    probe = agent.probe()
    p, s = probe.params[0], probe.state[0]
    if max_steps is not None:
        if int(max_steps) < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps}")
        p["goal_window"] = int(max_steps)
    if start_posture is not None:
        start = np.asarray(start_posture, dtype=np.float64)
        body = agent.body
        if start.shape != body.rest.shape:
            raise ValueError(f"start_posture must have shape {body.rest.shape}, got {start.shape}")
        if not (
            np.isfinite(start).all() and (start >= body.lower).all() and (start <= body.upper).all()
        ):
            raise ValueError("start_posture lies outside the joint limits")
        p["rest"] = start
    s["forced"], s["learning"], s["exploration"] = int(goal), 0, 0
    s["reset_count"] = s["active_count"] = s["goal_chosen"] = s["body_stepped"] = 0
    for name in ("pot", "a", "z", "image_prev", "delta", "delta_prev", "o", "neighbourhood"):
        s[name] = 0.0
    obs = env.reset().observation
    touch = np.ascontiguousarray(obs["touch"], dtype=np.float64)
    posture = np.ascontiguousarray(obs["joint_angles"], dtype=np.float64)
    angles, touches = [], []
    while probe.step(touch, posture, False) != TRIAL_END:  # the reset window, then the skill
        obs = env.step(probe.action.copy()).observation
        touch = np.ascontiguousarray(obs["touch"], dtype=np.float64)
        posture = np.ascontiguousarray(obs["joint_angles"], dtype=np.float64)
        angles.append(posture)
        touches.append(touch)
    last = probe.last_trial()
    first = int(p["reset_window"]) - 1
    return RecallResult(
        int(goal), last.matched, last.steps, np.array(angles[first:]), np.array(touches[first:])
    )
