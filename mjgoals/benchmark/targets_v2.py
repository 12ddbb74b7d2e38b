"""The self-touch benchmark, version 2: targets in outcome space (docs/benchmark.md, "Version 2").

A target is a cell of outcome space, (hand, location) for one hand or (left location, right
location) for both hands at once, and the touch pattern of a posture that puts the named
hand(s) there. Generation (``generate_targets_v2``, run by ``scripts/make_benchmark.py
--version 2``):

1. **Cells.** Every location a hand can feel (``mjgoals.benchmark.surface``, the planar body's
   :class:`PlanarSurface`)
   on a grid of ``resolution`` locations per sensor spacing, for each hand; plus two-hand cells:
   pairs (left location, right location) on the sensor grid at least ``min_pair_gap`` sensors
   apart, drawn in a seeded order until ``n_pairs`` are solved (or ``max_pair_tries`` tried).
   The development set's grid starts at phase 0, the test set's half a grid step further
   (``phase``): the two sets share no location.
2. **Posture by optimisation.** From ``n_starts`` seeded uniform postures inside the joint
   ranges, damped least squares (``scipy.optimize.least_squares``, bounded by the ranges) puts
   each named hand ``standoff`` link units off the location's chord, on one side (alternating
   over starts): inside the gaussian touch's contact distance, outside the hand's and link's
   collision geoms, so that the physics body can hold the touch. The first solution that
   passes the checks is the target's posture:
   * the residual is below ``1e-6``;
   * the body does not pass through itself (planar: its body line does not intersect
     itself, ``chain_self_intersects``);
   * each named hand's own touch term (``hand_terms``) matches the touch of that hand placed
     exactly at the location (cosine >= ``CONTACT_COSINE``), and every other hand touches
     nothing;
   * it is stable: ``n_perturb`` postures jittered by N(0, ``perturb_sd``) rad per joint still
     match (each named hand's term and the whole touch, cosine >= 0.9).
   A cell no start solves is unreachable and left out (recorded in the JSON).
3. **Start postures**: ``n_start_postures`` uniform postures inside the ranges whose body line
   does not intersect itself and that touch nothing, in kinematic and physics mode.
4. **Reachability in physics** (``mjgoals.benchmark.reach``): from rest and from each start
   posture, the physics body's servo is commanded to the target's posture; ``reach`` records
   whether the named hands' touch then matches.

Seeds: the development set uses ``numpy.random.default_rng(s)`` for s in ``SEED_RANGES["dev"]``
= [0, 1000), the test set [1000, 2000): cell c's starts s = base + c (single-hand cells, c <
``PAIR_SEED_OFFSET``), pair candidate p's base + ``PAIR_SEED_OFFSET`` + p, the pair order
base + ``ORDER_SEED``, the start postures base + ``STARTS_SEED``, the optimiser's pool of starting
postures base + ``POOL_SEED``. A cell's seed draws its uniform starts and its jitter, so each
cell can be regenerated alone.

Arrays (:class:`TargetSetV2`; n targets, H hands, S sensors, J joints, P start postures):
``posture`` (n, J) rad; ``touch`` (n, S) the touch observation (kinematic mode);
``hand_touch`` (n, H, S) each hand's term of it; ``hands`` (n, H) bool the hands the target
names; ``location`` (n, H) float64 [sensor-index units] (-1 where not named); ``part`` (n, H)
int64 index into ``body.body_parts`` (-1 where not named); ``side`` (n, H) int64 (+1 / -1 the
chord side, 0 where not named); ``seed`` (n,) int64; ``starts`` (P, J) rad; ``reach``
(n, 1 + P) bool (physics mode: from rest, then from each start posture).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from mjgoals.benchmark.criterion import COSINE_THRESHOLD, CRITERION, cosine_similarity
from mjgoals.benchmark.surface import Surface, surface_of
from mjgoals.body import Body, get_body

VERSION = 2
SETS = ("dev", "test")
SEED_RANGES = {"dev": (0, 1000), "test": (1000, 2000)}
PAIR_SEED_OFFSET = 200
ORDER_SEED = 900
STARTS_SEED = 901
POOL_SEED = 903

DEFAULT_RESOLUTION = 3
DEFAULT_STANDOFF = 0.1
DEFAULT_N_STARTS = 8
DEFAULT_POOL_SIZE = 20_000
DEFAULT_N_PAIRS = 100
DEFAULT_MAX_PAIR_TRIES = 400
DEFAULT_MIN_PAIR_GAP = 3
DEFAULT_N_START_POSTURES = 4
DEFAULT_PERTURB_SD = 0.02
DEFAULT_N_PERTURB = 4
CONTACT_COSINE = 0.95
RESIDUAL_TOL = 1e-6

ARRAYS = {
    "posture": np.float64,
    "touch": np.float64,
    "hand_touch": np.float64,
    "hands": np.bool_,
    "location": np.float64,
    "part": np.int64,
    "side": np.int64,
    "seed": np.int64,
    "starts": np.float64,
    "reach": np.bool_,
}


BODIES_V2 = ("planar", "upper-body")
"""The bodies with shipped v2 sets (the upper body's: mjgoals.benchmark.skin_targets)."""


def file_stem(set_name: str, body: str = "planar") -> str:
    """The package-data stem of a v2 set: ``selftouch_v2_<set>`` (the planar body's),
    ``selftouch_v2_<body>_<set>`` (another body's)."""
    if body == "planar":
        return f"selftouch_v2_{set_name}"
    return f"selftouch_v2_{body}_{set_name}"


@dataclass(frozen=True)
class TargetSetV2:
    """A v2 target set (arrays: module docstring); ``meta`` is its JSON."""

    posture: np.ndarray
    touch: np.ndarray
    hand_touch: np.ndarray
    hands: np.ndarray
    location: np.ndarray
    part: np.ndarray
    side: np.ndarray
    seed: np.ndarray
    starts: np.ndarray
    reach: np.ndarray
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        problem = _check_arrays(self.arrays())
        if problem:
            raise ValueError(f"benchmark v2 target set: {problem}")

    def __len__(self) -> int:
        return int(self.posture.shape[0])

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k) for k in ARRAYS}

    def subset(self, index) -> TargetSetV2:
        """The targets ``index`` (a sequence of ints) with the same start postures and
        ``meta``."""
        idx = np.asarray(index, dtype=np.int64)
        a = {k: (v if k == "starts" else v[idx]) for k, v in self.arrays().items()}
        return TargetSetV2(**a, meta=dict(self.meta))

    @property
    def n_hands_named(self) -> np.ndarray:
        """(n,) int64: 1 (single-hand target) or 2 (two-hand target)."""
        return self.hands.sum(axis=1).astype(np.int64)

    def ceiling(self) -> dict[str, float]:
        """Physics-mode share of targets the body reproduces: {"rest", "starts" (pooled over
        the start postures), "pooled" (rest and starts)}; kinematic mode is 1 by
        construction."""
        r = self.reach
        return {
            "rest": float(r[:, 0].mean()),
            "starts": float(r[:, 1:].mean()) if r.shape[1] > 1 else float("nan"),
            "pooled": float(r.mean()),
        }


def _check_arrays(a: dict[str, np.ndarray]) -> str | None:
    """The first problem with a set's arrays (shapes, dtypes, values), None if none."""
    for k, dt in ARRAYS.items():
        if not isinstance(a.get(k), np.ndarray):
            return f"missing array {k!r}"
        if a[k].dtype != dt:
            return f"{k} has dtype {a[k].dtype}, expected {np.dtype(dt)}"
    n = a["posture"].shape[0]
    if a["posture"].ndim != 2 or n < 1:
        return "posture must be (n, J) with n >= 1"
    j = a["posture"].shape[1]
    if a["touch"].ndim != 2 or a["touch"].shape[0] != n:
        return f"touch must be ({n}, S)"
    s = a["touch"].shape[1]
    h = a["hands"].shape[1] if a["hands"].ndim == 2 else -1
    expect = {
        "hand_touch": (n, h, s),
        "hands": (n, h),
        "location": (n, h),
        "part": (n, h),
        "side": (n, h),
        "seed": (n,),
    }
    for k, shape in expect.items():
        if a[k].shape != shape:
            return f"{k} must be {shape}, got {a[k].shape}"
    if a["starts"].ndim != 2 or a["starts"].shape[1] != j:
        return f"starts must be (P, {j})"
    if a["reach"].shape != (n, 1 + a["starts"].shape[0]):
        return f"reach must be ({n}, {1 + a['starts'].shape[0]})"
    for k in ("posture", "touch", "hand_touch", "location", "starts"):
        if not np.isfinite(a[k]).all():
            return f"non-finite values in {k}"
    if (a["touch"] < 0).any() or (a["hand_touch"] < 0).any():
        return "negative touch"
    named = a["hands"]
    if not ((named.sum(axis=1) >= 1) & (named.sum(axis=1) <= 2)).all():
        return "every target must name one or two hands"
    if ((a["location"] >= 0) != named).any() or ((a["part"] >= 0) != named).any():
        return "location / part must be set exactly for the named hands"
    if ((np.abs(a["side"]) == 1) != named).any():
        return "side must be +1 or -1 exactly for the named hands"
    if (np.linalg.norm(a["hand_touch"], axis=2)[named] == 0).any():
        return "a named hand's target touch is all zero"
    if (np.linalg.norm(a["hand_touch"], axis=2)[~named] != 0).any():
        return "a hand the target does not name touches"
    return None


# ---------------------------------------------------------------------- generation
def _residual(theta, surf: Surface, goals) -> np.ndarray:
    sens, hands = surf.positions(theta)
    out = []
    for h, x, side, standoff in goals:
        p, nrm = surf.point(sens, x)
        out.append(hands[h] - (p + side * standoff * nrm))
    return np.concatenate(out)


class _Solver:
    """The optimisation and checks of step 2 of the module docstring, for one body and
    touch model. ``pool`` (N, J): seeded uniform postures whose body line does not intersect
    itself; each cell starts from the pool postures that come nearest to putting its hands
    there (and from seeded uniform ones), so that the local optimiser reaches rare cells
    without crossing the arms."""

    def __init__(
        self,
        body: Body,
        tm,
        *,
        standoff: float,
        n_starts: int,
        pool,
        perturb_sd: float,
        n_perturb: int,
    ) -> None:
        self.perturb_sd, self.n_perturb = float(perturb_sd), int(n_perturb)
        self.body, self.tm = body, tm
        self.surf = surface_of(body, tm)
        self.lo, self.hi = body.joint_ranges[:, 0].copy(), body.joint_ranges[:, 1].copy()
        self.standoff, self.n_starts = float(standoff), int(n_starts)
        self.pool = pool
        self.pool_sens, self.pool_hands = self.surf.batch_positions(pool)

    def terms(self, theta) -> np.ndarray:
        sens, hands = self.surf.positions(theta)
        return self.tm.hand_terms(sens, hands)

    def _nearest(self, cell) -> tuple[np.ndarray, np.ndarray]:
        """(indices (k,), sides (k, len(cell))) of the pool postures nearest the cell."""
        total = np.zeros(self.pool.shape[0])
        best_sides = []
        for h, x in cell:
            dist, sides = self.surf.batch_goal_distance(
                self.pool_sens, self.pool_hands, h, x, self.standoff
            )
            best_sides.append(np.where(dist[0] <= dist[1], sides[0], sides[1]))
            total += dist.min(axis=0)
        idx = np.argsort(total, kind="stable")[: self.n_starts]
        return idx, np.stack(best_sides, axis=1)[idx]

    def solve(self, cell: list[tuple[int, float]], seed: int):
        """(posture (J,), sides (len(cell),)) of the first start that passes, or None. The
        cell's generator ``default_rng(seed)`` draws its uniform starts, their sides and the
        stability test's jitter, so a cell's result depends on nothing else."""
        rng = np.random.default_rng(seed)
        idx, near_sides = self._nearest(cell)
        n_rand = max(1, self.n_starts // 2)
        rand = self.lo + (self.hi - self.lo) * rng.random((n_rand, self.lo.size))
        rand_sides = np.where(rng.random((n_rand, len(cell))) < 0.5, 1, -1)
        jitter = rng.normal(0.0, self.perturb_sd, (self.n_perturb, self.lo.size))
        starts = np.vstack([self.pool[idx], rand])
        sides = np.vstack([near_sides, rand_sides])
        named = [h for h, _ in cell]
        for k in range(starts.shape[0]):
            goals = [(h, x, int(sides[k, i]), self.standoff) for i, (h, x) in enumerate(cell)]
            x0 = np.clip(starts[k], self.lo + 1e-9, self.hi - 1e-9)
            sol = least_squares(
                _residual,
                x0,
                bounds=(self.lo, self.hi),
                args=(self.surf, goals),
                method="trf",
                xtol=1e-12,
                ftol=1e-12,
                gtol=1e-12,
                max_nfev=60,
            )
            if not np.max(np.abs(sol.fun)) < RESIDUAL_TOL:
                continue
            theta = np.clip(sol.x, self.lo, self.hi)
            if self.accept(theta, cell, named) and self.stable(
                theta, self.terms(theta), named, jitter
            ):
                return theta, sides[k].astype(np.int64)
        return None

    def accept(self, theta, cell, named) -> bool:
        if self.surf.self_intersects(theta):
            return False
        sens, hands = self.surf.positions(theta)
        terms = self.tm.hand_terms(sens, hands)
        for h in range(terms.shape[0]):
            if h not in named and terms[h].any():
                return False
        for h, x in cell:
            ideal = self.surf.ideal_touch(sens, h, x, self.tm)
            if not cosine_similarity(terms[h], ideal)[0] >= CONTACT_COSINE:
                return False
        return True

    def stable(self, theta, target_terms, named, jitter: np.ndarray) -> bool:
        blind = target_terms.sum(axis=0)
        for d in jitter:
            t = self.terms(np.clip(theta + d, self.lo, self.hi))
            if not cosine_similarity(t.sum(axis=0), blind)[0] >= COSINE_THRESHOLD:
                return False
            for h in named:
                if not cosine_similarity(t[h], target_terms[h])[0] >= COSINE_THRESHOLD:
                    return False
        return True


def _pool(body: Body, surf: Surface, rng, n: int) -> np.ndarray:
    """(n, J) uniform postures inside the joint ranges that do not pass through the body
    (the optimiser's starting points)."""
    lo, hi = body.joint_ranges[:, 0], body.joint_ranges[:, 1]
    out = np.zeros((0, lo.size))
    while out.shape[0] < n:
        cand = lo + (hi - lo) * rng.random((n, lo.size))
        out = np.vstack([out, cand[~surf.batch_self_intersects(cand)]])
    return out[:n].copy()


def _start_postures(body: Body, env, rng, n: int, surf: Surface) -> np.ndarray:
    """``n`` uniform postures whose body line does not intersect itself and that touch
    nothing, kinematic and physics (``body.self_collision``) alike."""
    lo, hi = body.joint_ranges[:, 0], body.joint_ranges[:, 1]
    phys = body.physics("physics")
    collides = body.self_collision(phys)
    out = []
    while len(out) < n:
        p = lo + (hi - lo) * rng.random(lo.size)
        if surf.self_intersects(p):
            continue
        if env.task.fast_step(env.physics, p).any():
            continue
        phys.set_posture(p)
        if collides():
            continue
        out.append(p)
    return np.array(out, dtype=np.float64).reshape(n, lo.size)


def generate_targets_v2(
    set_name: str,
    *,
    resolution: int = DEFAULT_RESOLUTION,
    standoff: float = DEFAULT_STANDOFF,
    n_starts: int = DEFAULT_N_STARTS,
    pool_size: int = DEFAULT_POOL_SIZE,
    n_pairs: int = DEFAULT_N_PAIRS,
    max_pair_tries: int = DEFAULT_MAX_PAIR_TRIES,
    min_pair_gap: int = DEFAULT_MIN_PAIR_GAP,
    n_start_postures: int = DEFAULT_N_START_POSTURES,
    perturb_sd: float = DEFAULT_PERTURB_SD,
    n_perturb: int = DEFAULT_N_PERTURB,
    single_cells: slice | None = None,
    reach: bool = True,
) -> TargetSetV2:
    """Generate the v2 ``set_name`` ("dev" | "test") set of the default planar body
    (module docstring). Deterministic in its arguments. ``single_cells`` (a slice of the
    single-hand cells) and ``n_pairs`` make a partial set (tests); ``reach=False`` skips the
    physics reachability (``reach`` all False)."""
    if set_name not in SETS:
        raise ValueError(f"unknown benchmark set {set_name!r}; expected one of {SETS}")
    if resolution < 1 or n_starts < 1 or n_pairs < 0 or n_start_postures < 0:
        raise ValueError("resolution, n_starts must be >= 1; n_pairs, n_start_postures >= 0")
    if not 0.0 < standoff:
        raise ValueError(f"standoff must be > 0, got {standoff}")
    base, top = SEED_RANGES[set_name]
    phase = 0.0 if set_name == "dev" else 0.5 / resolution
    body = get_body()
    tm = body.touch_model()
    env = body.environment("kinematic")
    env.reset()
    pool = _pool(body, surface_of(body, tm), np.random.default_rng(base + POOL_SEED), pool_size)
    solver = _Solver(
        body,
        tm,
        standoff=standoff,
        n_starts=n_starts,
        pool=pool,
        perturb_sd=perturb_sd,
        n_perturb=n_perturb,
    )
    surf = solver.surf
    n_h = surf.n_hands
    singles = [
        [(h, float(x))]
        for h in range(n_h)
        for x in surf.locations(h, resolution=resolution, phase=phase)
    ]
    if len(singles) > PAIR_SEED_OFFSET:
        raise ValueError(f"{len(singles)} single-hand cells exceed the seed range's room")
    grid = [
        surf.locations(h, resolution=1, phase=0.0 if set_name == "dev" else 0.5) for h in (0, 1)
    ]
    pairs = [
        [(0, float(a)), (1, float(b))]
        for a in grid[0]
        for b in grid[1]
        if abs(a - b) >= min_pair_gap
    ]
    order = np.random.default_rng(base + ORDER_SEED).permutation(len(pairs))
    if max_pair_tries > ORDER_SEED - PAIR_SEED_OFFSET:
        raise ValueError("max_pair_tries exceeds the seed range's room")

    rows: list[dict] = []
    unreachable: list[dict] = []

    def attempt(cell, seed):
        found = solver.solve(cell, seed)
        if found is not None:
            theta, sides = found
            rows.append({"cell": cell, "theta": theta, "sides": sides, "seed": seed})
            return True
        unreachable.append({"cell": [[int(h), float(x)] for h, x in cell], "seed": seed})
        return False

    sel = range(len(singles))[single_cells] if single_cells is not None else range(len(singles))
    for c in sel:
        attempt(singles[c], base + c)
    solved_pairs, tried = 0, 0
    for p in order[:max_pair_tries]:
        if solved_pairs >= n_pairs:
            break
        tried += 1
        solved_pairs += attempt(pairs[int(p)], base + PAIR_SEED_OFFSET + tried - 1)

    starts = _start_postures(
        body, env, np.random.default_rng(base + STARTS_SEED), n_start_postures, surf
    )
    return assemble_targets_v2(
        rows,
        body=body,
        env=env,
        surf=surf,
        tm=tm,
        starts=starts,
        reach=reach,
        set_name=set_name,
        middle={
            "generation": {
                "resolution": resolution,
                "phase": phase,
                "standoff": standoff,
                "n_starts": n_starts,
                "pool_size": pool_size,
                "n_pairs": n_pairs,
                "max_pair_tries": max_pair_tries,
                "min_pair_gap": min_pair_gap,
                "n_start_postures": n_start_postures,
                "perturb_sd": perturb_sd,
                "n_perturb": n_perturb,
                "contact_cosine": CONTACT_COSINE,
                "partial": single_cells is not None,
                "reach_checked": bool(reach),
            },
        },
        tail={
            "single_cells": len(sel),
            "pair_cells_tried": tried,
            "unreachable_cells": unreachable,
        },
    )


def assemble_targets_v2(
    rows: list[dict],
    *,
    body: Body,
    env,
    surf,
    tm,
    starts: np.ndarray,
    reach: bool,
    set_name: str,
    middle: dict,
    tail: dict,
) -> TargetSetV2:
    """The target set of the solved cells ``rows`` (each ``{"cell": [(hand, location), ...],
    "theta": posture, "seed": int}``, and ``"sides"``, each hand's side of its part, where the
    surface has sides; else 1), for every body: the touch and each named hand's term at each
    posture on the kinematic ``env`` (the other hands' terms exactly zero), the physics
    reachability from rest and ``starts`` (``reach``; else all False), and the metadata: the
    common header, then ``middle`` (the generator's settings), the counts, ``tail``, and the
    counts per hand and part and the physics ceiling."""
    from mjgoals.benchmark.reach import physics_reach

    n, s, n_h = len(rows), body.n_sensors, surf.n_hands
    if n == 0:
        raise ValueError("no target found")
    posture = np.array([r["theta"] for r in rows], dtype=np.float64)
    touch = np.zeros((n, s))
    hand_touch = np.zeros((n, n_h, s))
    hands = np.zeros((n, n_h), dtype=bool)
    location = np.full((n, n_h), -1.0)
    part = np.full((n, n_h), -1, dtype=np.int64)
    side = np.zeros((n, n_h), dtype=np.int64)
    for i, r in enumerate(rows):
        touch[i] = env.task.fast_step(env.physics, posture[i])
        sens, hpos = env.physics.fast_positions()
        hand_touch[i] = tm.hand_terms(sens, hpos)
        for k, (h, x) in enumerate(r["cell"]):
            hands[i, h] = True
            location[i, h] = x
            part[i, h] = surf.part_of(x)
            side[i, h] = r["sides"][k] if "sides" in r else 1
        # a named hand's term from the simulated sites, the others exactly zero
        hand_touch[i][~hands[i]] = 0.0
    reach_arr = np.zeros((n, 1 + starts.shape[0]), dtype=bool)
    if reach:
        reach_arr = physics_reach(body, posture, hand_touch, hands, starts)
    meta = {
        "version": VERSION,
        "set": set_name,
        "body": {"name": body.name, "params": body.params},
        "hands": list(body.hands),
        "body_parts": list(body.body_parts),
        "touch_model": repr(tm),
        "criterion": CRITERION,
        "cosine_threshold": COSINE_THRESHOLD,
        "seed_range": list(SEED_RANGES[set_name]),
        **middle,
        "n_targets": n,
        "n_single": int((hands.sum(axis=1) == 1).sum()),
        "n_two_hand": int((hands.sum(axis=1) == 2).sum()),
        **tail,
    }
    ts = TargetSetV2(
        posture=posture,
        touch=touch,
        hand_touch=hand_touch,
        hands=hands,
        location=location,
        part=part,
        side=side,
        seed=np.array([r["seed"] for r in rows], dtype=np.int64),
        starts=starts,
        reach=reach_arr,
        meta=meta,
    )
    meta["counts"] = counts(ts)
    meta["ceiling"] = {"kinematic": 1.0, "physics": ts.ceiling()}
    return ts


def counts(ts: TargetSetV2) -> dict:
    """Targets per named hand and body part: {"single": {hand: {part: n}}, "two_hand": n}."""
    hands, parts = ts.meta.get("hands", []), ts.meta.get("body_parts", [])
    single = ts.hands.sum(axis=1) == 1
    out: dict = {"single": {}, "two_hand": int((~single).sum())}
    for h, hn in enumerate(hands):
        sel = single & ts.hands[:, h]
        out["single"][hn] = {p: int((ts.part[sel, h] == k).sum()) for k, p in enumerate(parts)}
    return out


# ---------------------------------------------------------------------- files
def _digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for k in ARRAYS:
        a = np.ascontiguousarray(arrays[k])
        h.update(k.encode() + str(a.dtype).encode() + str(a.shape).encode() + a.tobytes())
    return h.hexdigest()


def save_targets_v2(ts: TargetSetV2, path: str | Path) -> tuple[Path, Path]:
    """Write ``path`` (.npz, numeric arrays only) and its metadata (.json) beside it; the
    JSON records the arrays' SHA-256 (``arrays_sha256``), checked on reading."""
    p = Path(path).with_suffix(".npz")
    np.savez(p, **ts.arrays())
    meta = dict(ts.meta, arrays_sha256=_digest(ts.arrays()))
    j = p.with_suffix(".json")
    j.write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
    return p, j


def read_targets_v2(path: str | Path) -> TargetSetV2:
    """Read a set written by :func:`save_targets_v2` (``allow_pickle=False``), checked: the
    arrays' names, dtypes, shapes and values, the JSON's version and the arrays' digest. Any
    problem is a one-line ``ValueError`` naming the file."""
    p = Path(path).with_suffix(".npz")
    try:
        with np.load(p, allow_pickle=False) as z:
            extra = sorted(set(z.files) - set(ARRAYS))
            arrays = {k: z[k] for k in ARRAYS if k in z.files}
        meta = json.loads(p.with_suffix(".json").read_text())
    except (OSError, ValueError, EOFError) as exc:
        raise ValueError(f"cannot read benchmark targets {p}: {exc}") from None
    except Exception as exc:  # a corrupt zip raises zipfile.BadZipFile and others
        raise ValueError(f"cannot read benchmark targets {p}: {type(exc).__name__}") from None
    problem = None
    if extra:
        problem = f"unexpected arrays {extra}"
    elif not isinstance(meta, dict) or meta.get("version") != VERSION:
        problem = f"not a version {VERSION} target set"
    elif meta.get("set") not in SETS:
        problem = f"unknown set {meta.get('set')!r}"
    else:
        problem = _check_arrays(arrays)
        if problem is None and meta.get("arrays_sha256") != _digest(arrays):
            problem = "arrays do not match the digest recorded in its JSON"
    if problem:
        raise ValueError(f"bad benchmark targets {p}: {problem}")
    meta = {k: v for k, v in meta.items() if k != "arrays_sha256"}
    return TargetSetV2(**arrays, meta=meta)


def load_targets_v2(set_name: str = "dev", *, body: str = "planar") -> TargetSetV2:
    """The shipped v2 set ``set_name`` ("dev" | "test") of the body named ``body``
    (``BODIES_V2``): package data ``mjgoals/benchmark/<file_stem(set_name, body)>.npz`` +
    ``.json``."""
    if set_name not in SETS:
        raise ValueError(f"unknown benchmark set {set_name!r}; expected one of {SETS}")
    if body not in BODIES_V2:
        raise ValueError(f"the self-touch benchmark v2 has no target sets on the {body} body")
    res = resources.files("mjgoals.benchmark") / f"{file_stem(set_name, body)}.npz"
    with resources.as_file(res) as p:
        ts = read_targets_v2(p)
    if ts.meta.get("set") != set_name:
        raise ValueError(f"bad benchmark targets {p}: holds set {ts.meta.get('set')!r}")
    if ts.meta.get("body", {}).get("name", "planar") != body:
        raise ValueError(f"bad benchmark targets {p}: holds the {ts.meta['body']['name']} body's")
    return ts
