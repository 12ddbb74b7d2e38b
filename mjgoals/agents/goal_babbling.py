"""``goal-babbling``: goal babbling with competence progress, IMGEP / SAGG-RIAC style
(docs/agents.md, goal-babbling).

The literature's competence-based alternative to the paper's agent (Baranes & Oudeyer 2013,
SAGG-RIAC; Forestier et al., IMGEP): goals are sampled in the space of touch outcomes, an
inverse model proposes a posture for each, and the competence reached on them steers where the
next goals are sampled.

* **Goal space.** A contact location x on the skin, a coordinate along the sensor array in
  [0, n_sensors - 1] (sensor spacings; sensor i is at x = i). A goal's touch is a gaussian bump
  of std ``goal_width`` sensor spacings centred at x: the touch one contact makes.
* **Inverse model.** Nearest neighbour over the agent's experience (explauto's
  nearest-neighbour sensorimotor model): the remembered touch with the highest cosine
  similarity to the goal touch gives its posture; gaussian exploration noise of std
  ``explore_sigma`` x (joint range) is added. A share ``motor_babbling`` of episodes (and every
  episode while nothing is remembered) tries a uniform random posture instead, with no goal.
* **Episode.** The command moves in a straight line from the last command to that posture,
  at most ``speed`` rad per joint per step, then holds it ``hold`` steps. Every touched step is
  remembered: its touch direction and the posture reached. The outcome is the touch at the last
  step; the competence is its cosine similarity with the goal touch (0 for no touch). A body
  left more than ``stuck_tolerance`` rad from the posture is put back at rest.
* **Competence progress (SAGG-RIAC).** The goal space is cut into regions; each keeps its
  goals and their competences in order. A region holding more than ``region_goals`` goals
  splits at the cut (a quantile of its goals) that maximises the difference of the two
  halves' interests, unless a half would be narrower than ``min_width``. A region's interest
  is |mean of the older - mean of the newer| of its last 2 x ``window`` competences. A goal's
  region is drawn uniformly with probability ``random_goals`` (or when no region has interest),
  otherwise with probability proportional to interest; the goal is uniform in the region.

Recall is the memory agents' rule ``nearest-touch`` (:meth:`mjgoals.agents.memory.TouchMemory.
recall`), over the whole memory or the ``recall.capacity`` entries it is reduced to.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from mjgoals.agents.base import BodySpec, TrainingBody
from mjgoals.agents.memory import TouchMemory
from mjgoals.config import Config

__all__ = ["AGENT", "GoalBabbling", "GoalRegions", "interest"]

_QUANTILES = np.arange(1, 8) / 8.0  # candidate cuts of a region: 7 quantiles of its goals


def interest(competences: np.ndarray, *, window: int) -> float:
    """SAGG-RIAC's interest of a region: |mean(older half) - mean(newer half)| of its last
    2 x ``window`` competences (in the order they came; (n,) float). 0 for fewer than 2."""
    c = np.asarray(competences, dtype=np.float64)[-2 * window :]
    if len(c) < 2:
        return 0.0
    h = len(c) // 2
    return abs(float(c[:h].mean()) - float(c[h:].mean()))


class GoalRegions:
    """SAGG-RIAC's regions of a box-shaped goal space (dims D).

    Leaves only (the tree's inner nodes are not needed to sample): ``lo``, ``hi`` (L, D) the
    leaves' boxes, and per leaf its goals (k, D) and competences (k,), oldest first.
    """

    def __init__(
        self,
        lo: np.ndarray,
        hi: np.ndarray,
        *,
        max_goals: int,
        window: int,
        min_width: float,
    ) -> None:
        self.max_goals, self.window, self.min_width = int(max_goals), int(window), float(min_width)
        lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
        self.lo, self.hi = [lo.copy()], [hi.copy()]
        self.goals: list[list[np.ndarray]] = [[]]
        self.comps: list[list[float]] = [[]]
        self.splits = 0

    @property
    def n_leaves(self) -> int:
        return len(self.lo)

    def interests(self) -> np.ndarray:
        """(L,) the interest of every leaf (:func:`interest`)."""
        return np.array([interest(np.array(c), window=self.window) for c in self.comps])

    def choose(self, rng: np.random.Generator, *, epsilon: float) -> np.ndarray:
        """A goal (D,): a leaf drawn uniformly with probability ``epsilon`` (or when no leaf has
        interest), else by interest; then uniform in its box."""
        w = self.interests()
        if rng.random() < epsilon or not w.sum() > 0.0:
            leaf = int(rng.integers(self.n_leaves))
        else:
            leaf = int(rng.choice(self.n_leaves, p=w / w.sum()))
        lo, hi = self.lo[leaf], self.hi[leaf]
        return lo + (hi - lo) * rng.random(len(lo))

    def leaf_of(self, goal: np.ndarray) -> int:
        """The leaf whose box holds ``goal`` (D,) (the upper face belongs to a leaf only at the
        space's upper bound)."""
        top = np.max(np.array(self.hi), axis=0)
        for i, (lo, hi) in enumerate(zip(self.lo, self.hi, strict=True)):
            if (goal >= lo).all() and ((goal < hi) | (hi >= top)).all():
                return i
        raise ValueError(f"goal {goal} is outside the goal space")

    def add(self, goal: np.ndarray, competence: float) -> None:
        """Record a goal (D,) and the competence reached on it; split its leaf when full."""
        i = self.leaf_of(goal)
        self.goals[i].append(np.array(goal, dtype=np.float64))
        self.comps[i].append(float(competence))
        if len(self.comps[i]) > self.max_goals and not self._split(i):
            del self.goals[i][0], self.comps[i][0]  # too narrow to split: a sliding window

    def _split(self, i: int) -> bool:
        g, c = np.array(self.goals[i]), np.array(self.comps[i])
        lo, hi = self.lo[i], self.hi[i]
        best, best_score = None, -1.0
        for d in range(len(lo)):
            for cut in np.quantile(g[:, d], _QUANTILES):
                if cut - lo[d] < self.min_width or hi[d] - cut < self.min_width:
                    continue
                left = g[:, d] < cut
                if left.sum() < 2 or (~left).sum() < 2:
                    continue
                score = abs(
                    interest(c[left], window=self.window) - interest(c[~left], window=self.window)
                )
                if score > best_score:
                    best, best_score = (d, float(cut)), score
        if best is None:
            return False
        d, cut = best
        left = g[:, d] < cut
        hi_left, lo_right = hi.copy(), lo.copy()
        hi_left[d], lo_right[d] = cut, cut
        self.lo[i : i + 1], self.hi[i : i + 1] = [lo, lo_right], [hi_left, hi]
        self.goals[i : i + 1] = [list(g[left]), list(g[~left])]
        self.comps[i : i + 1] = [list(c[left]), list(c[~left])]
        self.splits += 1
        return True

    def state(self) -> dict:
        """The leaves as arrays: lo, hi (L, D); goal (E, D), comp (E,), leaf (E,) int64."""
        dim = len(self.lo[0])
        goals = [np.array(g, dtype=np.float64).reshape(-1, dim) for g in self.goals]
        return {
            "regions_lo": np.array(self.lo),
            "regions_hi": np.array(self.hi),
            "regions_goal": np.concatenate(goals),
            "regions_comp": np.concatenate([np.array(c, dtype=np.float64) for c in self.comps]),
            "regions_leaf": np.repeat(np.arange(self.n_leaves), [len(c) for c in self.comps]),
            "regions_splits": int(self.splits),
        }

    def load(self, state: dict) -> None:
        """Restore :meth:`state` (a ValueError naming a bad entry)."""
        lo, hi = np.asarray(state["regions_lo"]), np.asarray(state["regions_hi"])
        goal, comp = np.asarray(state["regions_goal"]), np.asarray(state["regions_comp"])
        leaf = np.asarray(state["regions_leaf"])
        dim = len(self.lo[0])
        if lo.ndim != 2 or lo.shape[1] != dim or hi.shape != lo.shape or len(lo) < 1:
            raise ValueError("goal-babbling state regions_lo / regions_hi: bad shape")
        if goal.shape != (len(comp), dim) or leaf.shape != comp.shape:
            raise ValueError("goal-babbling state regions_goal / comp / leaf: bad shape")
        if leaf.dtype.kind != "i" or (len(leaf) and (leaf.min() < 0 or leaf.max() >= len(lo))):
            raise ValueError("goal-babbling state regions_leaf: bad leaf index")
        if not (np.isfinite(lo).all() and np.isfinite(hi).all() and np.isfinite(comp).all()):
            raise ValueError("goal-babbling state regions: non-finite values")
        self.lo, self.hi = [r.astype(np.float64) for r in lo], [r.astype(np.float64) for r in hi]
        self.goals = [list(goal[leaf == i].astype(np.float64)) for i in range(len(lo))]
        self.comps = [[float(x) for x in comp[leaf == i]] for i in range(len(lo))]
        self.splits = int(state["regions_splits"])


class GoalBabbling:
    """Goal babbling in touch-outcome space with a nearest-neighbour inverse model and
    SAGG-RIAC competence progress (module docstring).

    Memory (the inverse model's data): ``touch`` (n, n_sensors) float32 unit vectors, ``posture``
    (n, n_joints) float64 rad the postures reached at those touched steps.
    """

    name: ClassVar[str] = "goal-babbling"

    def __init__(self, cfg: Config, spec: BodySpec, seed: np.random.SeedSequence) -> None:
        s = cfg.goal_babbling
        self.spec = spec
        self.settings = s
        self._x = np.arange(spec.n_sensors, dtype=np.float64)  # sensor coordinates
        (child,) = seed.spawn(1)  # one consumer: goals, regions, noise, random postures
        self._rng = np.random.Generator(np.random.PCG64(child))
        self.regions = GoalRegions(
            np.zeros(1),
            np.array([spec.n_sensors - 1.0]),
            max_goals=s.region_goals,
            window=s.window,
            min_width=s.min_width,
        )
        nj = spec.n_joints
        self._timestep = 0
        self._episodes = 0
        self._command = spec.rest.copy()  # the last command sent (rad)
        self._plan = np.zeros((0, nj))  # the current episode's commands
        self._done = 0  # commands of the plan already sent
        self._goal = np.zeros(1)  # the current episode's goal (sensor coordinate)
        self._has_goal = False  # False: a motor-babbling episode
        self.touch_memory = TouchMemory(spec.n_sensors, spec.rest)
        self.recall_capacity = int(cfg.recall.capacity)
        self.recall_seed = int(cfg.recall.capacity_seed)

    # ------------------------------------------------------------------ the interface
    @classmethod
    def create(cls, cfg: Config, spec: BodySpec, seed: np.random.SeedSequence) -> GoalBabbling:
        """A new agent for a body with ``spec``; settings from ``cfg.goal_babbling``."""
        return cls(cfg, spec, seed)

    @property
    def timestep(self) -> int:
        """Body timesteps learnt from so far."""
        return self._timestep

    @property
    def episodes(self) -> int:
        """Episodes finished so far."""
        return self._episodes

    @property
    def memory_size(self) -> int:
        """Touched steps remembered."""
        return len(self.touch_memory)

    def goal_touch(self, goal: np.ndarray) -> np.ndarray:
        """(n_sensors,) the touch of a goal (1,) sensor coordinate: a gaussian bump."""
        return np.exp(-0.5 * ((self._x - goal[0]) / self.settings.goal_width) ** 2)

    def learn(self, body: TrainingBody, timesteps: int) -> None:
        """Run goal-babbling episodes for exactly ``timesteps`` body steps (an episode cut by
        the end of the call goes on at the next call)."""
        left = int(timesteps)
        if left < 0:
            raise ValueError(f"timesteps must be >= 0, got {timesteps}")
        while left > 0:
            if self._done >= len(self._plan):
                self._start_episode()
            cmd = self._plan[self._done]
            touch = body.step(cmd)
            posture = body.posture
            if touch.any():
                self.touch_memory.add(touch, posture)
            self._command = cmd.copy()
            self._done += 1
            self._timestep += 1
            left -= 1
            if self._done == len(self._plan):
                self._end_episode(body, touch, posture)

    def recall(self, target_touch: np.ndarray, *, max_steps: int) -> np.ndarray:
        """(T, n_joints) rad: the memory agents' rule (:meth:`mjgoals.agents.memory.
        TouchMemory.recall`) on this agent's memory. Changes nothing."""
        s = self.settings
        return self.touch_memory.recall(
            target_touch,
            max_steps=max_steps,
            pace=s.recall_pace,
            settle=s.recall_settle,
            margin=s.recall_margin,
            capacity=self.recall_capacity,
            seed=self.recall_seed,
        )

    def state_dict(self) -> dict:
        """Data only: memory, regions, the episode in progress, the generator's state."""
        bg = self._rng.bit_generator.state
        return {
            "timestep": self._timestep,
            "episodes": self._episodes,
            "command": self._command.copy(),
            "plan": self._plan.copy(),
            "plan_done": self._done,
            "goal": self._goal.copy(),
            "has_goal": self._has_goal,
            "memory_touch": self.touch_memory.touch.copy(),
            "memory_posture": self.touch_memory.posture.copy(),
            **self.regions.state(),
            "rng_state": str(bg["state"]["state"]),
            "rng_inc": str(bg["state"]["inc"]),
            "rng_has_uint32": int(bg["has_uint32"]),
            "rng_uinteger": int(bg["uinteger"]),
        }

    def load_state_dict(self, state: dict) -> None:
        """Continue exactly where :meth:`state_dict` was taken; a ValueError naming the first
        missing or ill-shaped entry."""
        nj, ns = self.spec.n_joints, self.spec.n_sensors
        try:
            timestep, episodes = _int(state["timestep"]), _int(state["episodes"])
            done = _int(state["plan_done"])
            command = _array(state["command"], np.float64, (nj,), "command")
            plan = _array(state["plan"], np.float64, (None, nj), "plan")
            goal = _array(state["goal"], np.float64, (1,), "goal")
            has_goal = state["has_goal"]
            touch = _array(state["memory_touch"], np.float32, (None, ns), "memory_touch")
            posture = _array(state["memory_posture"], np.float64, (None, nj), "memory_posture")
            rng = {
                "bit_generator": "PCG64",
                "state": {"state": int(state["rng_state"]), "inc": int(state["rng_inc"])},
                "has_uint32": _int(state["rng_has_uint32"]),
                "uinteger": _int(state["rng_uinteger"]),
            }
            regions = GoalRegions(
                self.regions.lo[0],
                self.regions.hi[0],
                max_goals=self.regions.max_goals,
                window=self.regions.window,
                min_width=self.regions.min_width,
            )
            regions.load(state)
        except KeyError as exc:
            raise ValueError(f"goal-babbling state lacks {exc.args[0]!r}") from None
        if not isinstance(has_goal, bool | np.bool_):
            raise ValueError("goal-babbling state has_goal: expected a bool")
        if touch.shape[0] != posture.shape[0]:
            raise ValueError("goal-babbling state: memory_touch and memory_posture differ")
        if not 0 <= done <= len(plan) or timestep < 0 or episodes < 0:
            raise ValueError("goal-babbling state: timestep or episode position out of range")
        self.touch_memory.load(touch, posture)
        self._rng.bit_generator.state = rng
        self.regions = regions
        self._timestep, self._episodes, self._done = timestep, episodes, done
        self._command, self._plan, self._goal = command.copy(), plan.copy(), goal.copy()
        self._has_goal = bool(has_goal)

    # ------------------------------------------------------------------ internals
    def _start_episode(self) -> None:
        s, lo, hi = self.settings, self.spec.lower, self.spec.upper
        memory = self.touch_memory
        if len(memory) == 0 or self._rng.random() < s.motor_babbling:
            self._has_goal = False
            target = lo + (hi - lo) * self._rng.random(self.spec.n_joints)
        else:
            self._goal = self.regions.choose(self._rng, epsilon=s.random_goals)
            self._has_goal = True
            g = self.goal_touch(self._goal)
            cos = memory.touch @ (g / np.linalg.norm(g)).astype(np.float32)
            nearest = memory.posture[int(np.argmax(cos))]
            noise = s.explore_sigma * (hi - lo) * self._rng.standard_normal(self.spec.n_joints)
            target = np.clip(nearest + noise, lo, hi)
        start = self._command
        m = max(1, math.ceil(float(np.abs(target - start).max()) / s.speed))
        path = start + (target - start) * (np.arange(1, m + 1)[:, None] / m)
        self._plan = np.concatenate([path, np.repeat(target[None, :], s.hold, axis=0)])
        self._done = 0

    def _end_episode(self, body: TrainingBody, touch: np.ndarray, posture: np.ndarray) -> None:
        if self._has_goal:
            g = self.goal_touch(self._goal)
            norm = float(np.linalg.norm(touch)) * float(np.linalg.norm(g))
            competence = float(touch @ g) / norm if norm > 0.0 else 0.0
            self.regions.add(self._goal, competence)
        self._episodes += 1
        if float(np.abs(posture - self._plan[-1]).max()) > self.settings.stuck_tolerance:
            body.reset()  # a hand caught on the body (physics mode): back to rest
            self._command = self.spec.rest.copy()


def _int(v) -> int:
    if isinstance(v, bool | np.bool_) or not isinstance(v, int | np.integer):
        if isinstance(v, np.ndarray) and v.shape == () and v.dtype.kind == "i":
            return int(v)
        raise ValueError(f"expected an integer, got {v!r}")
    return int(v)


def _array(v, dtype, shape: tuple, name: str) -> np.ndarray:
    a = np.asarray(v)
    if a.dtype != np.dtype(dtype) or a.ndim != len(shape):
        raise ValueError(
            f"goal-babbling state {name}: expected {np.dtype(dtype)} of {len(shape)} dims"
        )
    if any(w is not None and h != w for h, w in zip(a.shape, shape, strict=True)):
        raise ValueError(f"goal-babbling state {name}: shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"goal-babbling state {name}: non-finite values")
    return a


AGENT = GoalBabbling
