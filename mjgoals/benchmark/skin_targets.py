"""The self-touch benchmark v2 on the upper body: its target sets (docs/benchmark.md,
"Version 2 on the upper body").

The targets are cells of outcome space, as on the planar body (mjgoals.benchmark.targets_v2),
on the 3D skin's fine points (:class:`mjgoals.benchmark.skin_surface.UpperBodySurface`).
Generation (``generate_upper_body_targets_v2``, run by ``scripts/make_benchmark.py --version 2
--body upper-body``):

1. **Cells**, balanced over (hand, part): for each hand and each part it can feel alone, the
   set's locations on that part in a seeded order, tried until ``per_part`` are solved or
   ``max_part_tries`` tried. A location no pool posture brings the hand within ``PREFILTER``
   (3 cm) of is still tried (from the nearest pool postures and the seeded uniform starts);
   the JSON counts them (``single_cells_out_of_reach``). The
   development set's locations are the even points of each part, the test set's the odd
   ones: the sets share no location.
2. **Posture by optimisation** (one-hand cells). Both arms move: the other arm's joints are
   free within their ranges, so a hand can reach the other arm's upper arm and forearm and
   the other arm can stand clear of the place. From the ``n_starts`` pool postures (seeded
   uniform postures of both arms) nearest the goal and ``n_starts // 2`` seeded uniform
   ones, bounded least squares (``scipy.optimize.least_squares`` over all 10 arm joints)
   puts the hand centre
   ``standoff`` m off the location along its outward normal (the ideal touch's centre,
   ``UpperBodySurface.ideal_touch``), draws the fingertip toward the same line (weight
   ``TIP_WEIGHT``: the hand points at the place as far as the arm allows) and keeps every pair
   of parts apart (``CLEARANCE``; the named hand may sink ``CLEARANCE_HAND`` into the
   location's part and keeps ``CLEARANCE_AWAY`` from the others, the other hand
   ``CLEARANCE_OTHER`` from every part). The first
   solution that passes the checks is the target's posture:
   * the hand centre is within ``POSITION_TOL`` m of its goal;
   * the body does not collide with itself (``SelfCollision``: a hand may sink 1 cm);
   * each named hand's own term (``BodyTouch.hand_terms``) matches the ideal touch at the
     location (cosine >= ``CONTACT_COSINE``), and every other hand's term is zero;
   * the touch observation (the kinematic touch) touches the location's part, and nothing but
     the parts on the location's geom and the named hands' own skin;
   * it is stable: ``n_perturb`` postures jittered by N(0, ``perturb_sd``) rad per joint
     still match (each named hand's term and the touch observation, cosine >= 0.9).
   A cell no start solves is recorded in the JSON (``unreachable_cells``).
3. **Two-hand cells**: a solved left-hand cell and a solved right-hand cell of the set, drawn
   in a seeded order (locations at least ``min_pair_distance`` m apart at rest), each arm's
   joints from its own solution (a hand's place depends on its own arm only; a one-hand
   cell on an arm's skin is not paired: its place moves with that arm, which the other
   cell's solution sets), kept if the posture passes the same checks for both hands; until
   ``n_pairs`` are kept or ``max_pair_tries`` tried.
4. **Start postures**: seeded uniform postures that do not collide, touch nothing and give no
   hand term, in kinematic and physics mode.
5. **Reachability in physics**: :func:`mjgoals.benchmark.reach.physics_reach`.

Seeds (``base`` = 0 for the development set, 1000 for the test set): the c-th one-hand cell
tried draws its starts and jitter from ``default_rng(base + c)`` (c < ``PAIR_SEED_OFFSET``), the
p-th two-hand cell tried its jitter from ``base + PAIR_SEED_OFFSET + p``; the location orders
``base + ORDER_SEED``, the pair order ``[base + ORDER_SEED, 1]``, the start postures
``base + STARTS_SEED``, the optimiser's pool ``base + POOL_SEED``. A one-hand cell's result
depends on its seed and the pool only, so it can be regenerated alone (:func:`solve_cell`).

The arrays are :class:`mjgoals.benchmark.targets_v2.TargetSetV2`'s; ``location`` holds the
fine-point index (``UpperBodySurface`` locations), ``side`` +1 (the outward side) for each named
hand.
"""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.optimize import least_squares

from mjgoals.benchmark.criterion import COSINE_THRESHOLD, cosine_similarity
from mjgoals.benchmark.skin_surface import UpperBodySurface
from mjgoals.benchmark.targets_v2 import SEED_RANGES, SETS, TargetSetV2, assemble_targets_v2
from mjgoals.body import Body, get_body

BODY = "upper-body"
PAIR_SEED_OFFSET = 500
ORDER_SEED = 900
STARTS_SEED = 901
POOL_SEED = 903

DEFAULT_PER_PART = 8
DEFAULT_MAX_PART_TRIES = 27
DEFAULT_N_PAIRS = 100
DEFAULT_MAX_PAIR_TRIES = 300
DEFAULT_MIN_PAIR_DISTANCE = 0.1
DEFAULT_STANDOFF = 0.04
"""m: the hand centre's goal distance off the skin: the ideal touch's centre (the hand's touch
sphere, 0.047 m, pressed 7 mm into the skin, ``skin_surface.PRESS``)."""
FINGER_DEPTH = 0.007
"""m: how far inside the skin the fingertip sphere's surface is drawn (its centre 15 mm off the
skin when the hand points along the normal, consistent with ``DEFAULT_STANDOFF``)."""
DEFAULT_N_STARTS = 10
DEFAULT_POOL_SIZE = 6000
DEFAULT_N_START_POSTURES = 4
DEFAULT_PERTURB_SD = 0.01
DEFAULT_N_PERTURB = 4
CONTACT_COSINE = 0.95
MAX_NFEV = 100
CLEARANCE = 0.002
"""m: how far apart the optimiser keeps two parts that are not a hand and a part it touches."""
CLEARANCE_HAND = 0.008
"""m: how far the optimiser lets a named hand sink into the location's part (the collision
test allows 1 cm)."""
CLEARANCE_AWAY = 0.012
"""m: how far the optimiser keeps the named hand from the parts beside the location's (the
touch observation may touch only the location's part; the touch's gate is 1 cm)."""
CLEARANCE_OTHER = 0.04
"""m: how far the optimiser keeps the other hand's capsule from every part (its term must be
zero: it is nonzero within the 1 cm gate of the 4.7 cm sphere round the hand centre, which
reaches 2.5 cm past the capsule's side)."""
PREFILTER = 0.03
"""m: a location is tried only if some pool posture brings the hand centre this near its goal."""
POSITION_TOL = 5e-4
"""m: how close to its goal the optimiser must bring each named hand's centre."""
TIP_WEIGHT = 0.05
"""Weight of the fingertip's residual beside the hand centre's: the centre must be at its goal,
the fingertip comes as near its own as the arm allows (the hand points at the place)."""


def arm_joints(body: Body) -> list[np.ndarray]:
    """(H,) index arrays of the joints that move each hand (``<side>_*`` joints)."""
    names = list(body.joint_names)
    return [
        np.array([k for k, n in enumerate(names) if n.startswith(h.removesuffix("hand"))])
        for h in body.hands
    ]


class _Solver:
    """Step 2 of the module docstring for one upper body (``surf``) and its kinematic touch."""

    def __init__(
        self,
        surf: UpperBodySurface,
        *,
        standoff: float,
        n_starts: int,
        pool: np.ndarray,
        perturb_sd: float,
        n_perturb: int,
    ) -> None:
        self.surf, self.body, self.tm = surf, surf.body, surf.tm
        self.lo = surf.body.joint_ranges[:, 0].copy()
        self.hi = surf.body.joint_ranges[:, 1].copy()
        self.standoff, self.n_starts = float(standoff), int(n_starts)
        self.perturb_sd, self.n_perturb = float(perturb_sd), int(n_perturb)
        self.arms = arm_joints(surf.body)
        self.rest = np.asarray(surf.body.rest_posture, dtype=np.float64).copy()
        # the optimiser moves every arm joint (module docstring, step 2); joints of no arm
        # (none on this body) stay at rest
        self.free = np.unique(np.concatenate(self.arms))
        ph = np.repeat(self.rest[None, :], pool.shape[0], axis=0)
        ph[:, self.free] = pool[:, self.free]
        frames = [surf.frame(p) for p in ph]
        self.pool = ph
        self.pool_sens = np.array([f[0] for f in frames])
        self.pool_hands = np.array([f[1] for f in frames])
        self.pool_tips = np.array([f[2] for f in frames])
        kt = self.tm.kinematic
        self.kt = kt
        self.obs_buf = np.zeros(kt.n_taxels)
        skin = kt.skin
        g = kt.geometry
        geom_of_taxel = np.searchsorted(g.skin_start, np.arange(skin.n), side="right") - 1
        self.geom_of_taxel = geom_of_taxel
        self.hand_taxels = [skin.part == surf.body.body_parts.index(h) for h in surf.body.hands]
        self.clearance = np.where(g.touch_pair, CLEARANCE_AWAY, CLEARANCE)
        self.hand_geoms = np.flatnonzero(g.is_hand)

    def clearance_of(self, cell) -> np.ndarray:
        """(P,) [m] the least distance the optimiser keeps each pair of parts at for ``cell``
        (negative: how far a named hand may sink into its location's part)."""
        out = self.clearance.copy()
        pairs = self.kt.geometry.pairs
        named = [h for h, _ in cell]
        for h, hg in enumerate(self.hand_geoms):
            if h not in named:
                out[(pairs == hg).any(axis=1)] = CLEARANCE_OTHER
        for h, x in cell:
            part = self.surf.part_of(x)
            geom = self.geom_of_taxel[np.flatnonzero(self.kt.skin.part == part)[0]]
            hg = self.hand_geoms[h]
            mine = ((pairs[:, 0] == hg) & (pairs[:, 1] == geom)) | (
                (pairs[:, 1] == hg) & (pairs[:, 0] == geom)
            )
            out[mine] = -CLEARANCE_HAND
        return out

    def goals(self, sens: np.ndarray, cell) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """(hand, centre goal (3,), fingertip goal (3,)) [m] of each of the cell's hands."""
        out = []
        for h, x in cell:
            p, nrm = self.surf.point(sens, x)
            tip_off = self.tm.kinematic.geometry.radius[self._hand_geom(h)] - FINGER_DEPTH
            out.append((h, p + self.standoff * nrm, p + tip_off * nrm))
        return out

    def _hand_geom(self, h: int) -> int:
        g = self.tm.kinematic.geometry
        return int(np.flatnonzero(g.is_hand)[h])

    def residual(
        self, q: np.ndarray, theta: np.ndarray, idx: np.ndarray, cell, clearance: np.ndarray
    ) -> np.ndarray:
        full = theta.copy()
        full[idx] = q
        sens, hands, tips = self.surf.frame(full)
        out = []
        for h, centre, tip in self.goals(sens, cell):
            out.append(hands[h] - centre)
            out.append(TIP_WEIGHT * (tips[h] - tip))
        # keep the body out of itself: each pair of parts closer than allowed (a hand on the
        # skin may sink CLEARANCE_HAND, other parts must stay CLEARANCE apart)
        g = self.kt.geometry
        dist = g.update(self.surf.kin[1])
        out.append(np.minimum(0.0, dist - clearance))
        return np.concatenate(out)

    def on_arm(self, x: float) -> bool:
        """Whether location ``x`` moves with an arm's joints (it is on an arm's skin): its point
        at rest and with every arm joint 0.1 rad off rest differ."""
        theta = np.clip(self.rest + 0.1, self.lo, self.hi)
        a = self.surf.point(self.surf.positions(self.rest)[0], x)[0]
        b = self.surf.point(self.surf.positions(theta)[0], x)[0]
        return bool(np.linalg.norm(a - b) > 1e-9)

    def pool_distance(self, h: int, x: float) -> tuple[np.ndarray, np.ndarray]:
        """((N,) centre distances, (N,) centre + fingertip distances) [m] of hand ``h``'s
        pool postures to the goals of location ``x``."""
        i = int(x)
        sens = self.pool_sens
        p = np.einsum("n,Nnd->Nd", self.surf.w_point[i], sens)
        nrm = np.einsum("n,Nnd->Nd", self.surf.w_normal[i], sens)
        nrm /= np.linalg.norm(nrm, axis=1)[:, None]
        tip_off = self.tm.kinematic.geometry.radius[self._hand_geom(h)] - FINGER_DEPTH
        centre = np.linalg.norm(self.pool_hands[:, h] - (p + self.standoff * nrm), axis=1)
        tip = np.linalg.norm(self.pool_tips[:, h] - (p + tip_off * nrm), axis=1)
        return centre, centre + tip

    def nearest(self, h: int, x: float) -> np.ndarray:
        """(k,) indices of hand ``h``'s pool postures that come nearest the goals of ``x``."""
        return np.argsort(self.pool_distance(h, x)[1], kind="stable")[: self.n_starts]

    def within_reach(self, h: int, x: float) -> bool:
        """Whether some pool posture puts hand ``h``'s centre within ``PREFILTER`` m of its
        goal at ``x`` (counted in the JSON; such a location is still tried)."""
        return bool(self.pool_distance(h, x)[0].min() < PREFILTER)

    def observe(self, theta: np.ndarray) -> np.ndarray:
        """(n,) the kinematic touch observation of a posture (a copy)."""
        m, d, qpos, *_ = self.surf.kin
        d.qpos[qpos] = np.clip(theta, self.lo, self.hi)
        mujoco.mj_kinematics(m, d)
        return self.kt.observe(m, d, self.obs_buf).copy()

    def terms(self, theta: np.ndarray) -> np.ndarray:
        sens, hands = self.surf.positions(theta)
        return self.tm.hand_terms(sens, hands)

    def solve(self, cell: list[tuple[int, float]], seed: int) -> np.ndarray | None:
        """The posture (J,) [rad] of the first start that passes the checks, or None, for a
        one-hand cell ``[(hand, location)]`` (both arms free). The cell's
        ``default_rng(seed)`` draws its uniform starts and the jitter."""
        if len(cell) != 1:
            raise ValueError("solve takes a one-hand cell; two-hand cells are composed")
        rng = np.random.default_rng(seed)
        h, x = cell[0]
        idx = self.free
        n_rand = max(1, self.n_starts // 2)
        rand = np.repeat(self.rest[None, :], n_rand, axis=0)
        rand[:, idx] = self.lo[idx] + (self.hi[idx] - self.lo[idx]) * rng.random((n_rand, idx.size))
        jitter = rng.normal(0.0, self.perturb_sd, (self.n_perturb, self.lo.size))
        named = [h]
        clearance = self.clearance_of(cell)
        for start in np.vstack([self.pool[self.nearest(h, x)], rand]):
            theta = np.clip(start, self.lo + 1e-9, self.hi - 1e-9)
            sol = least_squares(
                self.residual,
                theta[idx],
                bounds=(self.lo[idx], self.hi[idx]),
                args=(theta, idx, cell, clearance),
                method="trf",
                xtol=1e-10,
                ftol=1e-10,
                gtol=1e-10,
                max_nfev=MAX_NFEV,
            )
            if not np.max(np.abs(sol.fun[:3])) < POSITION_TOL:
                continue
            theta[idx] = sol.x
            theta = np.clip(theta, self.lo, self.hi)
            if self.accept(theta, cell, named) and self.stable(theta, named, jitter):
                return theta
        return None

    def compose(self, thetas: list[np.ndarray], cell, seed: int) -> np.ndarray | None:
        """The posture (J,) of a two-hand cell ``[(0, a), (1, b)]`` from its hands' one-hand
        solutions ``thetas`` (each arm's joints from its own), if it passes the checks (the
        jitter drawn by ``default_rng(seed)``), else None. Each hand's place depends on its own
        arm's joints only, so each hand is at its goal by construction."""
        theta = self.rest.copy()
        for (h, _), t in zip(cell, thetas, strict=True):
            theta[self.arms[h]] = t[self.arms[h]]
        rng = np.random.default_rng(seed)
        jitter = rng.normal(0.0, self.perturb_sd, (self.n_perturb, self.lo.size))
        named = [h for h, _ in cell]
        if self.accept(theta, cell, named) and self.stable(theta, named, jitter):
            return theta
        return None

    def allowed(self, cell, named) -> np.ndarray:
        """(n,) bool the taxels the cell's touch observation may touch."""
        ok = np.zeros(self.kt.n_taxels, dtype=bool)
        for _, x in cell:
            part = self.surf.part_of(x)
            geom = self.geom_of_taxel[np.flatnonzero(self.kt.skin.part == part)[0]]
            ok |= self.geom_of_taxel == geom
        for h in named:
            ok |= self.hand_taxels[h]
        return ok

    def accept(self, theta, cell, named) -> bool:
        if self.surf.self_intersects(theta):
            return False
        sens, hands = self.surf.positions(theta)
        terms = self.tm.hand_terms(sens, hands)
        for h in range(terms.shape[0]):
            if h not in named and terms[h].any():
                return False
        for h, x in cell:
            ideal = self.surf.ideal_touch(sens, h, x)
            if not cosine_similarity(terms[h], ideal)[0] >= CONTACT_COSINE:
                return False
        obs = self.observe(theta)
        if obs[~self.allowed(cell, named)].any():
            return False
        for _, x in cell:
            if not obs[self.kt.skin.part == self.surf.part_of(x)].any():
                return False
        return True

    def stable(self, theta, named, jitter: np.ndarray) -> bool:
        target_terms, target_obs = self.terms(theta), self.observe(theta)
        for d in jitter:
            q = np.clip(theta + d, self.lo, self.hi)
            t = self.terms(q)
            if not cosine_similarity(self.observe(q), target_obs)[0] >= COSINE_THRESHOLD:
                return False
            for h in named:
                if not cosine_similarity(t[h], target_terms[h])[0] >= COSINE_THRESHOLD:
                    return False
        return True


def _quiet(surf: UpperBodySurface, solver_obs, p: np.ndarray) -> bool:
    """Whether posture ``p`` does not collide, touches nothing and gives no hand term."""
    if surf.self_intersects(p):
        return False
    sens, hands = surf.positions(p)
    if surf.tm.hand_terms(sens, hands).any():
        return False
    return not solver_obs(p).any()


def _start_postures(surf: UpperBodySurface, observe, rng, n: int) -> np.ndarray:
    """``n`` seeded uniform quiet postures (:func:`_quiet`) that do not collide in physics."""
    body = surf.body
    lo, hi = body.joint_ranges[:, 0], body.joint_ranges[:, 1]
    phys = body.physics("physics")
    collides = body.self_collision(phys)
    out = []
    while len(out) < n:
        p = lo + (hi - lo) * rng.random(lo.size)
        if not _quiet(surf, observe, p):
            continue
        phys.set_posture(p)
        if collides():
            continue
        out.append(p)
    return np.array(out, dtype=np.float64).reshape(n, lo.size)


def make_solver(set_name: str, **kwargs) -> tuple[_Solver, int]:
    """(solver, base seed) of the upper body's ``set_name`` set: its surface, pool and
    optimiser settings (``standoff``, ``n_starts``, ``pool_size``, ``perturb_sd``,
    ``n_perturb``; defaults as :func:`generate_upper_body_targets_v2`)."""
    if set_name not in SETS:
        raise ValueError(f"unknown benchmark set {set_name!r}; expected one of {SETS}")
    base = SEED_RANGES[set_name][0]
    body = get_body(BODY)
    surf = UpperBodySurface.of(body, body.touch_model())
    lo, hi = body.joint_ranges[:, 0], body.joint_ranges[:, 1]
    n = int(kwargs.get("pool_size", DEFAULT_POOL_SIZE))
    pool = lo + (hi - lo) * np.random.default_rng(base + POOL_SEED).random((n, lo.size))
    solver = _Solver(
        surf,
        standoff=kwargs.get("standoff", DEFAULT_STANDOFF),
        n_starts=kwargs.get("n_starts", DEFAULT_N_STARTS),
        pool=pool,
        perturb_sd=kwargs.get("perturb_sd", DEFAULT_PERTURB_SD),
        n_perturb=kwargs.get("n_perturb", DEFAULT_N_PERTURB),
    )
    return solver, base


def cell_order(surf: UpperBodySurface, set_name: str) -> dict[tuple[int, int], list[float]]:
    """{(hand, part): the set's locations on the part that the hand feels, in seeded order}
    of ``set_name`` (module docstring, step 1)."""
    base = SEED_RANGES[set_name][0]
    phase = 0.0 if set_name == "dev" else 0.5
    rng = np.random.default_rng(base + ORDER_SEED)
    singles: dict[tuple[int, int], list[float]] = {}
    for h in range(surf.n_hands):
        locs = surf.locations(h, phase=phase)
        for k in range(len(surf.body.body_parts)):
            on = locs[surf.point_part[locs.astype(np.int64)] == k]
            if on.size:
                singles[(h, k)] = [float(x) for x in rng.permutation(on)]
    return singles


def solve_cell(set_name: str, cell: list[tuple[int, float]], seed: int, **kwargs):
    """The posture (J,) [rad] the generator finds for ``cell`` with ``seed`` (or None): one
    cell regenerated alone (module docstring, "Seeds"); ``kwargs`` as :func:`make_solver`."""
    solver, _ = make_solver(set_name, **kwargs)
    return solver.solve(cell, seed)


def generate_upper_body_targets_v2(
    set_name: str,
    *,
    per_part: int = DEFAULT_PER_PART,
    max_part_tries: int = DEFAULT_MAX_PART_TRIES,
    n_pairs: int = DEFAULT_N_PAIRS,
    max_pair_tries: int = DEFAULT_MAX_PAIR_TRIES,
    min_pair_distance: float = DEFAULT_MIN_PAIR_DISTANCE,
    standoff: float = DEFAULT_STANDOFF,
    n_starts: int = DEFAULT_N_STARTS,
    pool_size: int = DEFAULT_POOL_SIZE,
    n_start_postures: int = DEFAULT_N_START_POSTURES,
    perturb_sd: float = DEFAULT_PERTURB_SD,
    n_perturb: int = DEFAULT_N_PERTURB,
    reach: bool = True,
) -> TargetSetV2:
    """Generate the upper body's v2 ``set_name`` ("dev" | "test") set (module docstring).
    Deterministic in its arguments. Smaller ``per_part`` / ``n_pairs`` / ``pool_size`` make
    a partial set (tests); ``reach=False`` skips the physics reachability (all False)."""
    if set_name not in SETS:
        raise ValueError(f"unknown benchmark set {set_name!r}; expected one of {SETS}")
    if per_part < 0 or n_pairs < 0 or n_starts < 1 or n_start_postures < 0 or pool_size < 1:
        raise ValueError("per_part, n_pairs, n_start_postures must be >= 0; n_starts >= 1")
    if not 0.0 < standoff:
        raise ValueError(f"standoff must be > 0 m, got {standoff}")
    solver, base = make_solver(
        set_name,
        standoff=standoff,
        n_starts=n_starts,
        pool_size=pool_size,
        perturb_sd=perturb_sd,
        n_perturb=n_perturb,
    )
    surf, body, tm = solver.surf, solver.body, solver.tm
    singles = cell_order(surf, set_name)
    if len(singles) * max_part_tries > PAIR_SEED_OFFSET:
        raise ValueError("max_part_tries exceeds the seed range's room")
    if max_pair_tries > ORDER_SEED - PAIR_SEED_OFFSET:
        raise ValueError("max_pair_tries exceeds the seed range's room")
    rows: list[dict] = []
    unreachable: list[dict] = []
    out_of_reach = 0
    tried_single = 0
    library: list[list[dict]] = [[] for _ in range(surf.n_hands)]
    per_cell: dict[str, list[int]] = {}
    for (h, k), order in singles.items():
        solved = tried = 0
        for x in order:
            if solved >= per_part or tried >= max_part_tries:
                break
            if not solver.within_reach(h, x):
                out_of_reach += 1
            seed = base + tried_single
            theta = solver.solve([(h, x)], seed)
            tried += 1
            tried_single += 1
            if theta is None:
                unreachable.append({"cell": [[h, x]], "seed": seed})
                continue
            row = {"cell": [(h, x)], "theta": theta, "seed": seed}
            rows.append(row)
            if not solver.on_arm(x):
                library[h].append(row)
            solved += 1
        per_cell[f"{body.hands[h]}/{body.body_parts[k]}"] = [solved, tried]
    # two-hand cells: a left and a right one-hand solution together (module docstring)
    rng = np.random.default_rng([base + ORDER_SEED, 1])
    rest_sens, _ = surf.positions(solver.rest)
    seen: set[tuple[int, int]] = set()
    solved_pairs = tried_pairs = 0
    left, right = library
    while left and right and solved_pairs < n_pairs and tried_pairs < max_pair_tries:
        i, j = int(rng.integers(len(left))), int(rng.integers(len(right)))
        if (i, j) in seen:
            continue
        seen.add((i, j))
        a, b = left[i]["cell"][0], right[j]["cell"][0]
        pa, pb = surf.point(rest_sens, a[1])[0], surf.point(rest_sens, b[1])[0]
        if np.linalg.norm(pa - pb) < min_pair_distance:
            continue
        cell = [a, b]
        seed = base + PAIR_SEED_OFFSET + tried_pairs
        tried_pairs += 1
        theta = solver.compose([left[i]["theta"], right[j]["theta"]], cell, seed)
        if theta is None:
            unreachable.append({"cell": [list(a), list(b)], "seed": seed})
            continue
        rows.append({"cell": cell, "theta": theta, "seed": seed})
        solved_pairs += 1

    env = body.environment("kinematic")
    env.reset()
    starts = _start_postures(
        surf, solver.observe, np.random.default_rng(base + STARTS_SEED), n_start_postures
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
            "locations": {
                "fine_points": surf.n_locations,
                "taxels": int(surf.is_taxel.sum()),
                "phase": 0.0 if set_name == "dev" else 0.5,
                "per_hand": [
                    int(surf.locations(h, phase=0.0 if set_name == "dev" else 0.5).size)
                    for h in range(surf.n_hands)
                ],
            },
            "generation": {
                "per_part": per_part,
                "max_part_tries": max_part_tries,
                "n_pairs": n_pairs,
                "max_pair_tries": max_pair_tries,
                "min_pair_distance": min_pair_distance,
                "standoff": standoff,
                "finger_depth": FINGER_DEPTH,
                "n_starts": n_starts,
                "pool_size": pool_size,
                "n_start_postures": n_start_postures,
                "perturb_sd": perturb_sd,
                "n_perturb": n_perturb,
                "contact_cosine": CONTACT_COSINE,
                "position_tol": POSITION_TOL,
                "reach_checked": bool(reach),
            },
        },
        tail={
            "single_cells": tried_single,
            "single_cells_out_of_reach": out_of_reach,
            "single_cells_by_hand_part": per_cell,
            "pair_cells_tried": tried_pairs,
            "unreachable_cells": unreachable,
        },
    )
