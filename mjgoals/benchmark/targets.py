"""The benchmark's target set: touch patterns of reachable, non-self-intersecting postures.

Generation (``generate_targets``, run by ``scripts/make_benchmark.py``; see docs/benchmark.md):

The targets are defined on the default planar body (``mjgoals.body.get_body()``: 30 sensors,
uniform layout).

1. Draw ``n_samples`` postures uniformly inside its joint ranges (``numpy`` generator seeded
   with ``seed``) and step the kinematic body to each (``task.fast_step``): its ``touch``.
2. Keep a posture if its touch is non-zero, exactly one hand causes it (``hand_touch``), its
   body line does not intersect itself (non-adjacent segments, ``chain_self_intersects``), and
   it is stable: each of ``n_perturb`` postures jittered by N(0, ``perturb_sd``) rad per joint
   still matches its touch (the criterion of ``mjgoals.benchmark.criterion``).
3. Sort the kept postures into cells (hand, peak sensor of that hand's touch) and give every
   reachable cell the same share of ``n_targets`` (the remainder to cells drawn at random),
   drawing that many postures of the cell at random.

Arrays (``TargetSet``): touch (n, 30), posture (n, 6) rad, hand (n,) 0 = left / 1 = right,
peak (n,) sensor index, region (n,) index into ``REGIONS``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from mjgoals.benchmark.criterion import COSINE_THRESHOLD, CRITERION, cosine_similarity
from mjgoals.benchmark.geometry import HANDS, chain_self_intersects, hand_touch
from mjgoals.body import get_body, line_drawing

VERSION = "selftouch_v1"
DEFAULT_SEED = 20180607
DEFAULT_N_TARGETS = 100
DEFAULT_N_SAMPLES = 60_000
DEFAULT_PERTURB_SD = 0.02
DEFAULT_N_PERTURB = 4

REGIONS = (
    "left_distal",
    "left_middle",
    "left_upper",
    "torso",
    "right_upper",
    "right_middle",
    "right_distal",
)
"""Body regions, the 7 segments of the body line from the left hand tip."""

ARRAYS = ("touch", "posture", "hand", "peak", "region")


def sensor_regions(layout: str = "uniform") -> np.ndarray:
    """(30,) region index (into ``REGIONS``) of every sensor of the planar body with sensor
    ``layout``, from its arc length (link units: 8 times its fraction of the body line)."""
    s = line_drawing(get_body("planar", sensor_layout=layout)).sensor_arclength * 8.0
    starts = np.array([0.0, 1.0, 2.0, 3.0, 5.0, 6.0, 7.0])
    return np.clip(np.searchsorted(starts, s, side="right") - 1, 0, 6).astype(np.int64)


@dataclass(frozen=True)
class TargetSet:
    """A benchmark target set (see module docstring for the arrays); ``meta`` is its JSON."""

    touch: np.ndarray
    posture: np.ndarray
    hand: np.ndarray
    peak: np.ndarray
    region: np.ndarray
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = self.touch.shape[0]
        body = get_body()  # the benchmark's body
        s, j = body.n_sensors, len(body.joint_names)
        if self.touch.shape != (n, s) or self.posture.shape != (n, j):
            raise ValueError(
                f"target set: touch must be (n, {s}) and posture (n, {j}), got "
                f"{self.touch.shape} and {self.posture.shape}"
            )
        for name in ("hand", "peak", "region"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"target set: {name} must be ({n},)")
        if not (np.isfinite(self.touch).all() and np.isfinite(self.posture).all()):
            raise ValueError("target set: non-finite touch or posture")
        if (np.linalg.norm(self.touch, axis=1) == 0).any():
            raise ValueError("target set: a target touch is all zero")

    def __len__(self) -> int:
        return int(self.touch.shape[0])

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k) for k in ARRAYS}

    def counts(self) -> dict[str, dict[str, int]]:
        """Number of targets per hand and region: {"left": {region: n}, "right": {...}}."""
        return {
            h: {
                r: int(((self.hand == hi) & (self.region == ri)).sum())
                for ri, r in enumerate(REGIONS)
            }
            for hi, h in enumerate(HANDS)
        }


def _stable(task, physics, posture, touch, jitter: np.ndarray) -> bool:
    for d in jitter:
        t = task.fast_step(physics, posture + d)
        if not cosine_similarity(t, touch)[0] >= COSINE_THRESHOLD:
            return False
    return True


def generate_targets(
    *,
    seed: int = DEFAULT_SEED,
    n_targets: int = DEFAULT_N_TARGETS,
    n_samples: int = DEFAULT_N_SAMPLES,
    perturb_sd: float = DEFAULT_PERTURB_SD,
    n_perturb: int = DEFAULT_N_PERTURB,
) -> TargetSet:
    """Generate the target set from the body model (kinematic mode, default touch and sensor
    layout). Deterministic in its arguments."""
    if n_targets < 1 or n_samples < 1 or n_perturb < 0 or perturb_sd < 0:
        raise ValueError("n_targets, n_samples must be >= 1; n_perturb, perturb_sd >= 0")

    body = get_body()
    line = line_drawing(body)
    env = body.environment("kinematic")
    env.reset()
    task, physics = env.task, env.physics
    tm = task.touch_model
    pose_ss, jitter_ss, pick_ss = np.random.SeedSequence(seed).spawn(3)
    lo, hi = body.joint_ranges[:, 0], body.joint_ranges[:, 1]
    j = len(body.joint_names)
    postures = lo + (hi - lo) * np.random.default_rng(pose_ss).random((n_samples, j))
    jitter = np.random.default_rng(jitter_ss).normal(0.0, perturb_sd, (n_samples, n_perturb, j))
    cells: dict[tuple[int, int], list[int]] = {}
    touches = np.zeros((n_samples, body.n_sensors))
    for k in range(n_samples):
        t = task.fast_step(physics, postures[k])
        if not t.any():
            continue
        touches[k] = t
        sens, hands = physics.fast_positions()
        per_hand = hand_touch(sens, hands, tm)
        touching = per_hand.any(axis=1)
        if touching.sum() != 1:
            continue
        h = int(np.argmax(touching))
        if chain_self_intersects(line.forward_kinematics(postures[k])):
            continue
        if not _stable(task, physics, postures[k], touches[k], jitter[k]):
            continue
        cells.setdefault((h, int(np.argmax(per_hand[h]))), []).append(k)
    keys = sorted(cells)
    if not keys:
        raise ValueError("no target posture found; increase n_samples")
    rng = np.random.default_rng(pick_ss)
    quota = np.full(len(keys), n_targets // len(keys))
    quota[rng.permutation(len(keys))[: n_targets % len(keys)]] += 1
    chosen = []
    for key, q in zip(keys, quota, strict=True):
        cand = np.array(cells[key])
        take = min(int(q), cand.size)
        chosen.extend(np.sort(rng.choice(cand, size=take, replace=False)).tolist())
    idx = np.array(chosen, dtype=np.int64)
    regions = sensor_regions()
    cell_of = {k: key for key, members in cells.items() for k in members}
    hand = np.array([cell_of[k][0] for k in idx], dtype=np.int64)
    peak = np.array([cell_of[k][1] for k in idx], dtype=np.int64)
    posture = postures[idx]
    touch = touches[idx]
    meta = {
        "version": VERSION,
        "seed": seed,
        "n_targets": int(idx.size),
        "n_samples": n_samples,
        "perturb_sd": perturb_sd,
        "n_perturb": n_perturb,
        "criterion": CRITERION,
        "cosine_threshold": COSINE_THRESHOLD,
        "mode_generated": "kinematic",
        "touch_model": repr(tm),
        "sensor_layout": "uniform",
        "regions": list(REGIONS),
        "cells_reachable": {HANDS[h]: sorted(p for (hh, p) in keys if hh == h) for h in (0, 1)},
        "candidates_per_cell": {f"{HANDS[h]}:{p}": len(cells[(h, p)]) for (h, p) in keys},
        "targets": [
            {
                "index": i,
                "hand": HANDS[int(hand[i])],
                "peak": int(peak[i]),
                "region": REGIONS[int(regions[peak[i]])],
                "sample": int(idx[i]),
            }
            for i in range(idx.size)
        ],
    }
    ts = TargetSet(
        touch=touch,
        posture=posture,
        hand=hand.astype(np.int64),
        peak=peak.astype(np.int64),
        region=regions[peak].astype(np.int64),
        meta=meta,
    )
    meta["counts"] = ts.counts()
    return ts


def save_targets(ts: TargetSet, path: str | Path) -> tuple[Path, Path]:
    """Write ``path`` (.npz, numeric arrays only) and its metadata beside it (.json)."""
    p = Path(path).with_suffix(".npz")
    np.savez(p, **ts.arrays())
    j = p.with_suffix(".json")
    j.write_text(json.dumps(ts.meta, indent=1, sort_keys=True) + "\n")
    return p, j


def read_targets(path: str | Path) -> TargetSet:
    """Read a target set written by ``save_targets`` (no pickle: ``allow_pickle=False``)."""
    p = Path(path).with_suffix(".npz")
    try:
        with np.load(p, allow_pickle=False) as z:
            arrays = {k: z[k] for k in ARRAYS}
        meta = json.loads(p.with_suffix(".json").read_text())
    except (OSError, KeyError, ValueError) as exc:
        raise ValueError(f"cannot read benchmark targets {p}: {exc}") from None
    return TargetSet(
        touch=arrays["touch"].astype(np.float64),
        posture=arrays["posture"].astype(np.float64),
        hand=arrays["hand"].astype(np.int64),
        peak=arrays["peak"].astype(np.int64),
        region=arrays["region"].astype(np.int64),
        meta=meta,
    )


def load_targets(version: str = VERSION) -> TargetSet:
    """The shipped target set (package data ``mjgoals/benchmark/<version>.npz`` + ``.json``)."""
    if version != VERSION:
        raise ValueError(f"unknown benchmark version {version!r}; expected {VERSION!r}")
    with resources.as_file(resources.files("mjgoals.benchmark") / f"{version}.npz") as p:
        return read_targets(p)
