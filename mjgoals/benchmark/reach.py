"""Reachability of v2 targets in physics mode (docs/benchmark.md, "Version 2").

The optimiser finds each target's posture on the closed-form body (kinematic mode). In physics
mode the body moves by its servo and a hand cannot pass through a link, so a posture found in
kinematics may not be reachable from where the body starts. ``physics_reach`` drives the
physics body from rest and from each start posture: teleport to the start
(``set_posture``), then command the target's posture for ``hold`` environment steps; the
target is reproduced when each hand it names then feels a touch that matches that hand's
target term (cosine >= 0.9, the benchmark's criterion). The share of reproduced targets is the
ceiling of physics mode: what an agent that knew every target's posture and commanded it
directly would score.
"""

from __future__ import annotations

import numpy as np

from mjgoals.benchmark.criterion import COSINE_THRESHOLD, cosine_similarity
from mjgoals.body import Body

DEFAULT_HOLD = 40
"""Environment steps the target posture is commanded (the servo settles in ~20)."""


def physics_reach(
    body: Body,
    posture: np.ndarray,
    hand_touch: np.ndarray,
    hands: np.ndarray,
    starts: np.ndarray,
    *,
    hold: int = DEFAULT_HOLD,
) -> np.ndarray:
    """(n, 1 + P) bool: target i reproduced in physics mode from rest (column 0) and from each
    start posture (columns 1..P).

    posture (n, J) rad, hand_touch (n, H, S) each hand's target term, hands (n, H) bool the
    named hands, starts (P, J) rad; ``hold`` >= 1 steps of commanding the posture.
    """
    if hold < 1:
        raise ValueError(f"hold must be >= 1, got {hold}")
    env = body.environment("physics")
    env.reset()
    task, phys = env.task, env.physics
    tm = task.touch_model
    origins = np.vstack([np.asarray(body.rest_posture, dtype=np.float64)[None, :], starts])
    out = np.zeros((posture.shape[0], origins.shape[0]), dtype=bool)
    for i in range(posture.shape[0]):
        for k, start in enumerate(origins):
            phys.set_posture(start)
            for _ in range(hold):
                task.fast_step(phys, posture[i])
            sens, hpos = phys.fast_positions()
            terms = tm.hand_terms(sens, hpos)
            ok = True
            for h in np.flatnonzero(hands[i]):
                if not cosine_similarity(terms[h], hand_touch[i, h])[0] >= COSINE_THRESHOLD:
                    ok = False
                    break
            out[i, k] = ok
    return out
