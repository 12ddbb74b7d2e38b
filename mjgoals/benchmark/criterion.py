"""The benchmark's match criterion, in touch space (see docs/benchmark.md).

A touch ``x`` matches a target touch ``T`` (both (n_sensors,) non-negative activations, as the
environment's ``touch`` observation gives them) when both are non-zero and their cosine
similarity ``x . T / (|x| |T|)`` is at least ``COSINE_THRESHOLD``.

Why cosine >= 0.9: a touch event of the gaussian touch model is a bump of width sigma = 0.06
of the hand's partial sensor chain, i.e. about 1.3 sensor spacings. Two single-point touches a
distance d (in sensor spacings) apart have cosine ~ exp(-d^2 / (4 sigma^2)), so >= 0.9 asks for
the touch point within ~0.85 sensor spacings (~0.24 link units of body) of the target's, about
the resolution the body can feel; a touch that adds a second contact elsewhere, or misses a
second contact of the target, fails. The amplitude is ignored (a hand on a chord end registers
on two chords and doubles the bump; that is the same place on the body). The hand is not part of
the criterion: the touch observation sums both hands and the two hands' patterns for one place
are almost identical, so a recall given only ``T`` could not know which hand is asked for.
"""

from __future__ import annotations

import numpy as np

COSINE_THRESHOLD = 0.9
CRITERION = f"cosine similarity >= {COSINE_THRESHOLD} between touch and target (both non-zero)"


def cosine_similarity(touch: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Cosine similarity of touches with targets.

    touch (..., n) and targets (m, n) -> (..., m); 0 where either vector is all zero.
    """
    x = np.asarray(touch, dtype=np.float64)
    t = np.asarray(targets, dtype=np.float64)
    if t.ndim == 1:
        t = t[None, :]
    if x.shape[-1] != t.shape[-1]:
        raise ValueError(f"touch has {x.shape[-1]} sensors, targets {t.shape[-1]}")
    nx = np.linalg.norm(x, axis=-1)
    nt = np.linalg.norm(t, axis=-1)
    dots = x @ t.T
    denom = nx[..., None] * nt
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.where(denom > 0.0, dots / np.where(denom > 0.0, denom, 1.0), 0.0)
    return cos


def matches(touch: np.ndarray, target: np.ndarray, *, threshold: float = COSINE_THRESHOLD) -> bool:
    """True if the (n,) ``touch`` matches the (n,) ``target`` (cosine >= threshold)."""
    return bool(cosine_similarity(touch, target)[..., 0] >= threshold)
