"""Evaluate any recall function on the self-touch benchmark (docs/benchmark.md).

The task: from the rest posture, given a target touch pattern ``T`` (n_sensors,), produce a
touch that matches ``T`` within ``max_steps`` environment steps. ``recall(T)`` returns the
joint-angle commands (T_steps, 6) rad, 1 <= T_steps <= max_steps; they are executed from
``env.reset()`` (the rest posture) through ``env.step``.

Success rule (``rule``): ``"final"`` (default) -- the ``touch`` observation after the *last*
command matches ``T`` (``criterion.matches``): the recall must end in the target touch, it
commits to one answer. ``"any"`` -- the touch after any of the commands matches. The default is
``"final"`` because recall is open loop and touch is frequent on this body: a third of uniformly
random postures touch something, so a recall that just sweeps through 100 random postures
reaches ~65% of the targets under ``"any"`` but ~2% under ``"final"`` (docs/benchmark.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mjgoals.benchmark.criterion import COSINE_THRESHOLD, cosine_similarity
from mjgoals.benchmark.geometry import HANDS
from mjgoals.benchmark.targets import REGIONS, TargetSet, load_targets

DEFAULT_MAX_STEPS = 100
"""K: the paper's agent's goal window (``run.goal_window``), the longest a trial lasts."""
RULES = ("final", "any")

Recall = Callable[[np.ndarray], np.ndarray]


@dataclass
class BenchmarkResult:
    """Per target: ``success`` (n,) bool (under ``rule``), ``steps`` (n,) int64 (1-based step
    of the first match, -1 if none), ``final_cosine`` / ``best_cosine`` (n,) the cosine after
    the last command / the highest one on the way, ``n_commands`` (n,) commands the recall
    returned. ``hand`` / ``region`` (n,) copy the targets'."""

    success: np.ndarray
    steps: np.ndarray
    final_cosine: np.ndarray
    best_cosine: np.ndarray
    n_commands: np.ndarray
    hand: np.ndarray
    region: np.ndarray
    max_steps: int
    threshold: float
    rule: str

    @property
    def success_rate(self) -> float:
        """Fraction of targets reached, 0-1."""
        return float(self.success.mean()) if self.success.size else 0.0

    def by_hand(self) -> dict[str, float]:
        """Success rate over the targets generated with each hand."""
        return {h: float(self.success[self.hand == i].mean()) for i, h in enumerate(HANDS)}

    def by_region(self) -> dict[str, float]:
        """Success rate over the targets of each body region (regions without targets left
        out)."""
        return {
            r: float(self.success[self.region == i].mean())
            for i, r in enumerate(REGIONS)
            if (self.region == i).any()
        }

    def to_dict(self) -> dict:
        """JSON-ready summary and per-target values."""
        ok = self.steps[self.steps > 0]
        return {
            "success_rate": self.success_rate,
            "reached_any_rate": float((self.steps > 0).mean()) if self.steps.size else 0.0,
            "n_targets": int(self.success.size),
            "max_steps": self.max_steps,
            "threshold": self.threshold,
            "rule": self.rule,
            "mean_first_match_step": float(ok.mean()) if ok.size else None,
            "by_hand": self.by_hand(),
            "by_region": self.by_region(),
            "success": self.success.tolist(),
            "steps": self.steps.tolist(),
            "final_cosine": [round(float(c), 6) for c in self.final_cosine],
            "best_cosine": [round(float(c), 6) for c in self.best_cosine],
        }


def recall_commands(out, i: int, max_steps: int, *, n_joints: int = 6) -> np.ndarray:
    """A recall's answer to target ``i`` as (T, n_joints) float64 commands [rad], 1 <= T <=
    ``max_steps`` (one (n_joints,) posture is T = 1); a ValueError naming the target for
    anything else (not numbers, a wrong shape, too many or no commands, NaN or inf)."""
    j = n_joints
    try:
        c = np.asarray(out, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"recall for target {i} did not return an array of numbers") from None
    if c.ndim == 1 and c.shape == (j,):
        c = c[None, :]
    if c.ndim != 2 or c.shape[1] != j:
        raise ValueError(f"recall for target {i} returned shape {c.shape}; expected (T, {j})")
    if not 1 <= c.shape[0] <= max_steps:
        raise ValueError(
            f"recall for target {i} returned {c.shape[0]} commands; expected 1..{max_steps}"
        )
    if not np.isfinite(c).all():
        raise ValueError(f"recall for target {i} returned non-finite joint angles")
    return c


def evaluate(
    recall: Recall,
    *,
    env,
    targets: TargetSet | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    threshold: float = COSINE_THRESHOLD,
    rule: str = "final",
) -> BenchmarkResult:
    """Run the benchmark.

    recall: ``f(target_touch (n_sensors,)) -> (T, 6)`` joint-angle commands [rad] (a (6,)
    array counts as T = 1); the body clips commands to its joint ranges. env: an environment
    from ``mjgoals.load`` (either mode); it is reset before every target. targets: default the
    shipped set. rule: ``"final"`` | ``"any"`` (module docstring). Returns a
    :class:`BenchmarkResult`.
    """
    if rule not in RULES:
        raise ValueError(f"unknown success rule {rule!r}; expected one of {RULES}")
    if not 0.0 < threshold <= 1.0:
        raise ValueError(f"threshold must be in (0, 1], got {threshold}")
    if int(max_steps) < 1:
        raise ValueError(f"max_steps must be >= 1, got {max_steps}")
    max_steps = int(max_steps)
    ts = targets if targets is not None else load_targets()
    n = len(ts)
    success = np.zeros(n, dtype=bool)
    steps = np.full(n, -1, dtype=np.int64)
    best = np.zeros(n)
    final = np.zeros(n)
    n_cmd = np.zeros(n, dtype=np.int64)
    # The body is deterministic from env.reset(), so a command sequence that several targets
    # share (a goal's recall, a target-independent floor) is executed once and its touches kept.
    replayed: dict[bytes, np.ndarray] = {}
    for i in range(n):
        target = ts.touch[i]
        cmds = recall_commands(recall(target.copy()), i, max_steps)
        n_cmd[i] = cmds.shape[0]
        key = cmds.tobytes()
        touches = replayed.get(key)
        if touches is None:
            env.reset()
            touches = np.array([env.step(c).observation["touch"] for c in cmds], dtype=float)
            replayed[key] = touches
        cos = cosine_similarity(touches, target)[:, 0]  # (T,) after each command
        hits = np.flatnonzero(cos >= threshold)
        last = len(cos) - 1
        if hits.size:
            steps[i] = hits[0] + 1
            if rule == "any":
                last = hits[0]  # the replay stops at the first match
        best[i] = max(0.0, float(cos[: last + 1].max()))
        final[i] = float(cos[last])
        success[i] = steps[i] > 0 if rule == "any" else final[i] >= threshold
    return BenchmarkResult(
        success=success,
        steps=steps,
        final_cosine=final,
        best_cosine=best,
        n_commands=n_cmd,
        hand=ts.hand.copy(),
        region=ts.region.copy(),
        max_steps=max_steps,
        threshold=float(threshold),
        rule=rule,
    )


def random_posture_match_rate(
    targets: TargetSet | None = None,
    *,
    n_postures: int = 20_000,
    seed: int = 0,
    threshold: float = COSINE_THRESHOLD,
) -> dict:
    """False-positive rate of the criterion: how often the touch of a uniformly random posture
    (kinematic body) matches a target.

    Returns {"pair_rate": fraction of (posture, target) pairs that match, "pair_rate_no_self":
    the same over non-self-intersecting postures, "worst_target_rate": the highest rate of one
    target, "median_target_rate", "any_target_rate": fraction of postures matching at least one
    target, "touching_rate": fraction of postures with any touch, "n_postures", "seed"}.
    """
    from mjgoals.benchmark.geometry import chain_self_intersects
    from mjgoals.body import get_body, line_drawing

    if n_postures < 1:
        raise ValueError(f"n_postures must be >= 1, got {n_postures}")
    ts = targets if targets is not None else load_targets()
    body = get_body()  # the benchmark's body (mjgoals.benchmark.targets)
    line = line_drawing(body)
    env = body.environment("kinematic")
    env.reset()
    task, physics = env.task, env.physics
    lo, hi = body.joint_ranges[:, 0], body.joint_ranges[:, 1]
    j = len(body.joint_names)
    postures = lo + (hi - lo) * np.random.default_rng(seed).random((n_postures, j))
    touch = np.array([task.fast_step(physics, p).copy() for p in postures])
    clean = np.array([not chain_self_intersects(line.forward_kinematics(p)) for p in postures])
    m = cosine_similarity(touch, ts.touch) >= threshold
    per_target = m.mean(axis=0)
    return {
        "pair_rate": float(m.mean()),
        "pair_rate_no_self": float(m[clean].mean()) if clean.any() else 0.0,
        "worst_target_rate": float(per_target.max()),
        "median_target_rate": float(np.median(per_target)),
        "any_target_rate": float(m.any(axis=1).mean()),
        "touching_rate": float(touch.any(axis=1).mean()),
        "n_postures": int(n_postures),
        "seed": int(seed),
    }
