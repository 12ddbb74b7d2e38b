"""The ``knowledge`` agent: knowledge-based intrinsic motivation in the IAC family (docs/agents.md).

The paper (§1) names knowledge-based intrinsic motivations, driven by the novelty or the
prediction error of a learnt model of the world, as the main alternative to its intrinsic goals.
This agent is that alternative on the same body, in the style of Oudeyer's Intelligent Adaptive
Curiosity (IAC) and its robust variant R-IAC:

* **Forward model** posture (n_joints,) -> touch (n_sensors,), learnt online from the agent's own
  experience: a memory of (posture, touch) samples; a prediction is the gaussian-weighted mean
  touch of the nearest stored postures (:class:`ForwardModel`). Every ``sample_every``-th body
  step is a sample; every ``batch`` body steps the model first predicts the batch's touches (the
  prediction errors), then stores the samples it predicted badly (error > ``store_error``).
* **Regions** of posture space (:class:`Regions`): a tree of boxes over the normalised joint
  angles. Each leaf keeps its recent prediction errors; a leaf that has seen ``split_samples``
  samples splits in two, at the cut that best separates its high-error from its low-error
  samples. The interest of a leaf is its learning progress, the change of the mean error between
  the older and the newer half of its last ``2 * window`` errors (R-IAC's absolute progress;
  ``interest = "decrease"``: IAC's decrease only; ``"error"``: the plain mean error).
* **Exploration**: with probability ``epsilon`` a target posture uniform over the joint ranges,
  otherwise a leaf drawn with probability proportional to its interest and a target uniform in
  its box. The body moves there in a straight line, at most ``step_size`` rad per joint per step.
* **Recall** (the benchmark): a search over postures through the forward model for the one
  with the best expected match to the target (the kernel-weighted mean cosine of its
  neighbours' touches with the target, shrunk towards 0 far from the data): it starts from the
  stored samples whose touch is closest to the target plus random postures, then a few rounds of
  gaussian refinement around the best so far (cross-entropy style). It returns the best
  posture, held long enough for the physics servo to get there. Its randomness comes from a
  generator seeded by the agent's recall seed and the target itself, so recall never changes
  the agent.
"""

from __future__ import annotations

import json
import zlib
from typing import ClassVar

import numpy as np
from scipy.spatial import cKDTree

from mjgoals.agents.base import BodySpec, TrainingBody
from mjgoals.config import Config, KnowledgeConfig

__all__ = ["ForwardModel", "KnowledgeAgent", "Regions"]

INTERESTS = ("progress", "decrease", "error")
LEAFSIZE = 32  # kd-tree leaf size: measured faster queries than scipy's default 16 in 6-D
PRIOR_WEIGHT = float(np.exp(-0.5))
SPLIT_QUANTILES = (0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875)  # candidate cuts per joint


def _rng_from_state(state: str) -> np.random.Generator:
    bg = np.random.PCG64()
    bg.state = json.loads(state)
    return np.random.Generator(bg)


class ForwardModel:
    """k-nearest-neighbour memory posture -> touch.

    Postures are normalised joint angles (n, n_joints) in [0, 1]; touches (n, n_sensors). The
    stored samples live in two kd-trees: the main one over ``pos[:n_main]``, rebuilt only when the
    recent samples reach a quarter of it, and a small one over ``pos[n_main:size]``, rebuilt
    after every addition, so that learning costs O(N log N) overall, not a full rebuild per
    batch. Both trees are functions of the stored data alone (rebuilt identically on load).
    """

    def __init__(
        self, n_joints: int, n_sensors: int, *, capacity: int, neighbours: int, bandwidth: float
    ) -> None:
        self.n_joints, self.n_sensors = int(n_joints), int(n_sensors)
        self.capacity = int(capacity)
        self.k = int(neighbours)
        self.h = float(bandwidth)
        self.pos = np.zeros((min(self.capacity, 4096), self.n_joints))
        self.touch = np.zeros((self.pos.shape[0], self.n_sensors))
        self.size = 0
        self.n_main = 0
        self._main: cKDTree | None = None
        self._recent: cKDTree | None = None

    # -- learning ----------------------------------------------------------------------------
    def add(self, x: np.ndarray, y: np.ndarray) -> int:
        """Store samples x (n, n_joints) normalised, y (n, n_sensors) while there is room;
        returns how many were stored."""
        n = min(len(x), self.capacity - self.size)
        if n <= 0:
            return 0
        need = self.size + n
        if need > self.pos.shape[0]:
            cap = min(self.capacity, max(need, 2 * self.pos.shape[0]))
            self.pos = np.concatenate(
                [self.pos, np.zeros((cap - self.pos.shape[0], self.n_joints))]
            )
            self.touch = np.concatenate(
                [self.touch, np.zeros((cap - self.touch.shape[0], self.n_sensors))]
            )
        self.pos[self.size : need] = x[:n]
        self.touch[self.size : need] = y[:n]
        self.size = need
        if self.size - self.n_main > max(1024, self.n_main // 4):
            self.n_main = self.size
        self._build()
        return n

    def _build(self) -> None:
        if self._main is None or self._main.n != self.n_main:
            self._main = (
                cKDTree(self.pos[: self.n_main], leafsize=LEAFSIZE) if self.n_main else None
            )
        recent = self.pos[self.n_main : self.size]
        self._recent = cKDTree(recent, leafsize=LEAFSIZE) if len(recent) else None

    # -- prediction --------------------------------------------------------------------------
    def neighbours(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distances and memory indices (n, k') of the k' = min(k, size) stored postures
        nearest to each row of x (n, n_joints), nearest first."""
        k = min(self.k, self.size)
        parts_d, parts_i = [], []
        for tree, offset in ((self._main, 0), (self._recent, self.n_main)):
            if tree is None:
                continue
            kk = min(k, tree.n)
            d, i = tree.query(x, k=kk)
            if kk == 1:
                d, i = d[:, None], i[:, None]
            parts_d.append(d)
            parts_i.append(i + offset)
        d = np.concatenate(parts_d, axis=1)
        i = np.concatenate(parts_i, axis=1)
        if d.shape[1] > k:
            sel = np.argsort(d, axis=1, kind="stable")[:, :k]
            d = np.take_along_axis(d, sel, axis=1)
            i = np.take_along_axis(i, sel, axis=1)
        return d, i

    def weights(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Kernel weights (n, k') summing to 1 and memory indices (n, k') of the neighbours of
        the normalised postures x (n, n_joints): exp(-(d^2 - d_min^2) / 2h^2), normalised."""
        d, i = self.neighbours(np.atleast_2d(x))
        w = np.exp(-0.5 * (d**2 - d[:, :1] ** 2) / self.h**2)
        return w / w.sum(axis=1, keepdims=True), i

    def predict(self, x: np.ndarray) -> np.ndarray:
        """Predicted touch (n, n_sensors) at the normalised postures x (n, n_joints): the mean
        of the nearest stored touches weighted by exp(-(d^2 - d_min^2) / 2h^2); zeros while the
        memory is empty."""
        x = np.atleast_2d(x)
        if self.size == 0:
            return np.zeros((len(x), self.n_sensors))
        w, i = self.weights(x)
        return np.einsum("nk,nks->ns", w, self.touch[i])

    # -- state -------------------------------------------------------------------------------
    def state(self, prefix: str) -> dict:
        return {
            f"{prefix}pos": self.pos[: self.size].copy(),
            f"{prefix}touch": self.touch[: self.size].copy(),
            f"{prefix}n_main": int(self.n_main),
        }

    def load(self, d: dict, prefix: str) -> None:
        pos = np.asarray(d[f"{prefix}pos"], dtype=np.float64).reshape(-1, self.n_joints)
        touch = np.asarray(d[f"{prefix}touch"], dtype=np.float64).reshape(-1, self.n_sensors)
        if len(pos) != len(touch) or len(pos) > self.capacity:
            raise ValueError("knowledge agent state: forward-model memory has inconsistent sizes")
        self.size = len(pos)
        cap = min(self.capacity, max(4096, self.size))
        self.pos = np.zeros((cap, self.n_joints))
        self.touch = np.zeros((cap, self.n_sensors))
        self.pos[: self.size], self.touch[: self.size] = pos, touch
        self.n_main = int(d[f"{prefix}n_main"])
        if not 0 <= self.n_main <= self.size:
            raise ValueError("knowledge agent state: forward-model n_main out of range")
        self._main = self._recent = None
        self._build()


class Regions:
    """IAC's regions: a binary tree of boxes over the normalised posture space [0, 1]^n_joints.

    Nodes (the first ``n_nodes`` rows): ``lo``/``hi`` (nodes, n_joints) box, ``dim``/``cut`` the
    split of an inner node, ``left``/``right`` its children (-1 for a leaf), ``slot`` its history
    slot (-1 for an inner node). Every leaf's slot holds its last ``2 * window`` prediction
    errors in order (``hist_err``), with their postures (``hist_pos``, used to place a split),
    and ``seen``, the samples it has had (it splits at ``split_samples``). Arrays grow by
    doubling; a split reuses the parent's slot for its left child.
    """

    NODE_KEYS = ("lo", "hi", "dim", "cut", "left", "right", "slot")
    SLOT_KEYS = ("hist_err", "hist_pos", "hist_n", "head", "seen", "splittable")

    def __init__(
        self, n_joints: int, *, window: int, split_samples: int, min_width: float, interest: str
    ) -> None:
        if interest not in INTERESTS:
            raise ValueError(f"interest must be one of {INTERESTS}, got {interest!r}")
        self.J = int(n_joints)
        self.w = int(window)
        self.H = 2 * self.w
        self.split_samples = int(split_samples)
        self.min_width = float(min_width)
        self.interest_rule = interest
        self._alloc_nodes(64)
        self._alloc_slots(32)
        self.n_nodes, self.n_slots = 1, 1
        self.lo[0], self.hi[0] = 0.0, 1.0
        self.slot[0] = 0

    def _alloc_nodes(self, cap: int) -> None:
        new = {
            "lo": np.zeros((cap, self.J)),
            "hi": np.ones((cap, self.J)),
            "dim": np.full(cap, -1, dtype=np.int64),
            "cut": np.zeros(cap),
            "left": np.full(cap, -1, dtype=np.int64),
            "right": np.full(cap, -1, dtype=np.int64),
            "slot": np.full(cap, -1, dtype=np.int64),
        }
        for k, a in new.items():
            old = getattr(self, k, None)
            if old is not None:
                a[: len(old)] = old
            setattr(self, k, a)

    def _alloc_slots(self, cap: int) -> None:
        new = {
            "hist_err": np.zeros((cap, self.H)),
            "hist_pos": np.zeros((cap, self.H, self.J)),
            "hist_n": np.zeros(cap, dtype=np.int64),
            "head": np.zeros(cap, dtype=np.int64),
            "seen": np.zeros(cap, dtype=np.int64),
            "splittable": np.ones(cap, dtype=bool),
        }
        for k, a in new.items():
            old = getattr(self, k, None)
            if old is not None:
                a[: len(old)] = old
            setattr(self, k, a)

    @property
    def leaves(self) -> np.ndarray:
        """Node indices of the leaves."""
        return np.flatnonzero(self.left[: self.n_nodes] < 0)

    def leaf_of(self, x: np.ndarray) -> np.ndarray:
        """The leaf node (n,) holding each normalised posture of x (n, n_joints)."""
        node = np.zeros(len(x), dtype=np.int64)
        idx = np.arange(len(x))
        active = self.left[node] >= 0
        while active.any():
            idx = idx[active]
            nd = node[idx]
            go_right = x[idx, self.dim[nd]] >= self.cut[nd]
            node[idx] = np.where(go_right, self.right[nd], self.left[nd])
            active = self.left[node[idx]] >= 0
        return node

    def ordered(self, s: int) -> np.ndarray:
        """Indices into slot ``s``'s ring buffer of its history entries, oldest first."""
        n = int(self.hist_n[s])
        return (self.head[s] - n + np.arange(n)) % self.H

    def record(self, x: np.ndarray, err: np.ndarray) -> None:
        """Add the samples x (n, n_joints) with their prediction errors err (n,), in order, to
        their leaves' histories; then split the leaves that have seen enough samples."""
        s = self.slot[self.leaf_of(x)]
        order = np.argsort(s, kind="stable")
        s_sorted = s[order]
        counts = np.bincount(s, minlength=self.n_slots)
        first = np.cumsum(counts) - counts
        rank = np.arange(len(s)) - first[s_sorted]
        keep = rank >= counts[s_sorted] - self.H  # only the last H of a slot count
        ks, kr, ko = s_sorted[keep], rank[keep], order[keep]
        where = (self.head[ks] + kr) % self.H
        self.hist_err[ks, where] = err[ko]
        self.hist_pos[ks, where] = x[ko]
        used = slice(0, self.n_slots)
        self.head[used] = (self.head[used] + counts) % self.H
        self.hist_n[used] = np.minimum(self.hist_n[used] + counts, self.H)
        self.seen[used] += counts
        ready = (counts > 0) & (self.seen[used] >= self.split_samples) & self.splittable[used]
        for slot in np.flatnonzero(ready):
            self._split(int(np.flatnonzero(self.slot[: self.n_nodes] == slot)[0]))

    def _fill(self, s: int, x: np.ndarray, err: np.ndarray) -> None:
        """Make entries (oldest first) the whole history of slot ``s``."""
        n = min(len(err), self.H)
        self.hist_err[s, :n], self.hist_pos[s, :n] = err[len(err) - n :], x[len(err) - n :]
        self.hist_n[s], self.head[s] = n, n % self.H

    def _split(self, leaf: int) -> None:
        s = int(self.slot[leaf])
        idx = self.ordered(s)
        n = len(idx)
        pos, err = self.hist_pos[s, idx], self.hist_err[s, idx]
        lo, hi = self.lo[leaf].copy(), self.hi[leaf].copy()
        width = hi - lo
        best_score, j_best, c_best = -1.0, -1, 0.0
        for j in np.flatnonzero(width >= 2 * self.min_width):
            for q in SPLIT_QUANTILES:
                c = float(np.quantile(pos[:, j], q)) if n else 0.5 * (lo[j] + hi[j])
                c = min(max(c, lo[j] + self.min_width), hi[j] - self.min_width)
                side = pos[:, j] >= c
                nr = int(side.sum())
                nl = n - nr
                score = 0.0
                if nl and nr:  # between-group variance of the errors
                    score = nl * nr / n**2 * (err[~side].mean() - err[side].mean()) ** 2
                if score > best_score:
                    best_score, j_best, c_best = score, int(j), c
        if j_best < 0:  # too narrow along every joint
            self.splittable[s] = False
            return
        if best_score <= 0.0:  # nothing to separate: halve the widest side
            j_best = int(np.argmax(width))
            c_best = 0.5 * (lo[j_best] + hi[j_best])
        side = pos[:, j_best] >= c_best
        seen = int(self.seen[s])
        self.dim[leaf], self.cut[leaf] = j_best, c_best
        self.slot[leaf] = -1
        kids = []
        for right, slot in ((False, s), (True, -1)):
            clo, chi = lo.copy(), hi.copy()
            if right:
                clo[j_best] = c_best
            else:
                chi[j_best] = c_best
            mask = side if right else ~side
            share = float(mask.mean()) if n else 0.5
            kids.append(self._new_leaf(clo, chi, slot, pos[mask], err[mask], round(seen * share)))
        self.left[leaf], self.right[leaf] = kids

    def _new_leaf(self, lo, hi, slot: int, pos, err, seen: int) -> int:
        if self.n_nodes == len(self.dim):
            self._alloc_nodes(2 * len(self.dim))
        node = self.n_nodes
        self.n_nodes += 1
        if slot < 0:
            if self.n_slots == len(self.hist_n):
                self._alloc_slots(2 * len(self.hist_n))
            slot = self.n_slots
            self.n_slots += 1
        self.lo[node], self.hi[node] = lo, hi
        self.slot[node] = slot
        self.seen[slot] = seen
        self.splittable[slot] = True
        self._fill(slot, pos, err)
        return node

    def interest(self) -> tuple[np.ndarray, np.ndarray]:
        """The leaves (m,) and their interest (m,) >= 0 (module docstring): from the newer
        and the older half of each leaf's last min(2 window, n) errors."""
        leaves = self.leaves
        s = self.slot[leaves]
        n = self.hist_n[s]
        half = np.minimum(self.w, n // 2)
        # errors oldest first, right-aligned: column H-1 is the newest
        cols = (self.head[s, None] - self.H + np.arange(self.H)[None, :]) % self.H
        e = np.take_along_axis(self.hist_err[s], cols, axis=1)
        c = np.concatenate([np.zeros((len(s), 1)), np.cumsum(e[:, ::-1], axis=1)], axis=1)
        sum_new = np.take_along_axis(c, half[:, None], axis=1)[:, 0]
        sum_old = np.take_along_axis(c, 2 * half[:, None], axis=1)[:, 0] - sum_new
        ok = half >= 1
        h = np.where(ok, half, 1)
        new, old = sum_new / h, sum_old / h
        if self.interest_rule == "error":
            w = np.minimum(self.w, n)
            tot = np.take_along_axis(c, w[:, None], axis=1)[:, 0]
            out = np.where(n >= 1, tot / np.maximum(w, 1), 0.0)
        elif self.interest_rule == "progress":
            out = np.where(ok, np.abs(old - new), 0.0)
        else:
            out = np.where(ok, np.maximum(old - new, 0.0), 0.0)
        return leaves, out

    def state(self, prefix: str) -> dict:
        d = {f"{prefix}{k}": getattr(self, k)[: self.n_nodes].copy() for k in self.NODE_KEYS}
        d.update({f"{prefix}{k}": getattr(self, k)[: self.n_slots].copy() for k in self.SLOT_KEYS})
        return d

    def load(self, d: dict, prefix: str) -> None:
        arrays = {k: np.asarray(d[f"{prefix}{k}"]) for k in self.NODE_KEYS + self.SLOT_KEYS}
        nodes, slots = len(arrays["dim"]), len(arrays["hist_n"])
        ok = (
            nodes >= 1
            and slots >= 1
            and arrays["lo"].shape == (nodes, self.J)
            and arrays["hi"].shape == (nodes, self.J)
            and all(len(arrays[k]) == nodes for k in ("cut", "left", "right", "slot"))
            and arrays["hist_err"].shape == (slots, self.H)
            and arrays["hist_pos"].shape == (slots, self.H, self.J)
            and all(len(arrays[k]) == slots for k in ("head", "seen", "splittable"))
            and ((arrays["head"] >= 0) & (arrays["head"] < self.H)).all()
            and ((arrays["slot"] >= -1) & (arrays["slot"] < slots)).all()
            and ((arrays["left"] >= -1) & (arrays["left"] < nodes)).all()
            and ((arrays["right"] >= -1) & (arrays["right"] < nodes)).all()
            and ((arrays["dim"] >= -1) & (arrays["dim"] < self.J)).all()
            and ((arrays["hist_n"] >= 0) & (arrays["hist_n"] <= self.H)).all()
        )
        if not ok:
            raise ValueError("knowledge agent state: region tree arrays are inconsistent")
        for k in self.NODE_KEYS + self.SLOT_KEYS:
            setattr(self, k, None)
        self._alloc_nodes(max(64, nodes))
        self._alloc_slots(max(32, slots))
        for k in self.NODE_KEYS:
            getattr(self, k)[:nodes] = arrays[k]
        for k in self.SLOT_KEYS:
            getattr(self, k)[:slots] = arrays[k]
        self.n_nodes, self.n_slots = nodes, slots


class KnowledgeAgent:
    """Knowledge-based intrinsic motivation (IAC / R-IAC style), module docstring.

    ``create(cfg, spec, seed)``: settings from ``cfg.knowledge``; ``seed`` spawns two children,
    the exploration stream and the recall seed. The forward model and the regions work on
    normalised joint angles u = (theta - lower) / (upper - lower) in [0, 1].
    """

    name: ClassVar[str] = "knowledge"

    def __init__(self, kc: KnowledgeConfig, spec: BodySpec, seed: np.random.SeedSequence) -> None:
        self.kc = kc
        self.spec = spec
        self.J, self.S = spec.n_joints, spec.n_sensors
        self.lower, self.range = spec.lower.copy(), spec.upper - spec.lower
        explore, recall = seed.spawn(2)
        self.rng = np.random.Generator(np.random.PCG64(explore))
        self.recall_entropy = recall.generate_state(4).astype(np.int64)
        self.model = ForwardModel(
            self.J,
            self.S,
            capacity=kc.memory_size,
            neighbours=kc.neighbours,
            bandwidth=kc.bandwidth,
        )
        self.regions = Regions(
            self.J,
            window=kc.window,
            split_samples=kc.split_samples,
            min_width=kc.min_width,
            interest=kc.interest,
        )
        self._timestep = 0
        self.command = spec.rest.copy()  # the last command sent [rad]
        self.path = np.zeros((0, self.J))  # commands still to send towards the current target
        self.path_pos = 0
        cap = kc.batch // kc.sample_every + 1  # samples of one batch at most
        self.buf_pos = np.zeros((cap, self.J))
        self.buf_touch = np.zeros((cap, self.S))
        self.fill = 0
        self.targets = 0  # targets chosen so far
        self.resets = 0  # times the body was put back at rest because it did not follow
        self.error_trace: list[float] = []  # mean prediction error of each batch (before learning)
        self._leaves, self._interest = self.regions.interest()

    @classmethod
    def create(cls, cfg: Config, spec: BodySpec, seed: np.random.SeedSequence) -> KnowledgeAgent:
        return cls(cfg.knowledge, spec, seed)

    @property
    def timestep(self) -> int:
        return self._timestep

    # -- exploration -------------------------------------------------------------------------
    def _new_target(self) -> None:
        """Choose the next target posture (epsilon: uniform; else a region by interest) and the
        straight path to it at <= step_size rad per joint per step."""
        kc = self.kc
        total = float(self._interest.sum())
        if self.rng.random() < kc.epsilon or total <= 0.0:
            u = self.rng.random(self.J)
        else:
            k = int(np.searchsorted(np.cumsum(self._interest), self.rng.random() * total))
            leaf = self._leaves[min(k, len(self._leaves) - 1)]
            lo, hi = self.regions.lo[leaf], self.regions.hi[leaf]
            u = lo + (hi - lo) * self.rng.random(self.J)
        target = self.lower + self.range * u
        delta = target - self.command
        n = max(1, int(np.ceil(np.abs(delta).max() / kc.step_size)))
        self.path = self.command + delta * (np.arange(1, n + 1)[:, None] / n)
        self.path_pos = 0
        self.targets += 1

    def learn(self, body: TrainingBody, timesteps: int) -> None:
        """Exactly ``timesteps`` body steps: move towards the current target; every
        ``sample_every``-th step is a sample (reached posture, touch); every ``batch`` steps the
        model predicts the batch's samples, learns, and the regions and their interests are
        updated."""
        timesteps = int(timesteps)
        if timesteps < 0:
            raise ValueError(f"timesteps must be >= 0, got {timesteps}")
        batch, every = self.kc.batch, self.kc.sample_every
        for _ in range(timesteps):
            if self.path_pos >= len(self.path):
                if np.abs(body.posture - self.command).max() > self.kc.stuck_tolerance:
                    # the body did not follow (physics mode: a hand caught on the body): back
                    # to rest, like the paper's agent between trials (docs/model.md)
                    body.reset()
                    self.command = self.spec.rest.copy()
                    self.resets += 1
                self._new_target()
            self.command = self.path[self.path_pos]
            self.path_pos += 1
            touch = body.step(self.command)
            self._timestep += 1
            if self._timestep % every == 0:
                self.buf_pos[self.fill] = body.posture
                self.buf_touch[self.fill] = touch
                self.fill += 1
            if self._timestep % batch == 0:
                self._update()

    def _update(self) -> None:
        if self.fill == 0:
            return
        x = (self.buf_pos[: self.fill] - self.lower) / self.range
        np.clip(x, 0.0, 1.0, out=x)
        y = self.buf_touch[: self.fill]
        err = self.prediction_error(x, y)
        self.error_trace.append(float(err.mean()))
        new = err > self.kc.store_error
        if new.any():
            self.model.add(x[new], y[new])
        self.regions.record(x, err)
        self._leaves, self._interest = self.regions.interest()
        self.fill = 0

    def prediction_error(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """RMS over sensors (n,) of the forward model's error at normalised postures x
        (n, n_joints) with touches y (n, n_sensors)."""
        return np.sqrt(((self.model.predict(x) - y) ** 2).mean(axis=1))

    def predict_touch(self, postures: np.ndarray) -> np.ndarray:
        """The forward model's touch (n, n_sensors) at joint angles (n, n_joints) [rad]."""
        p = np.atleast_2d(np.asarray(postures, dtype=np.float64))
        if p.shape[1] != self.J or not np.isfinite(p).all():
            raise ValueError(f"postures must be finite (n, {self.J}) joint angles")
        return self.model.predict(np.clip((p - self.lower) / self.range, 0.0, 1.0))

    # -- recall ------------------------------------------------------------------------------
    def _cosine(self, pred: np.ndarray, target: np.ndarray) -> np.ndarray:
        norm = np.linalg.norm(pred, axis=1) * np.linalg.norm(target)
        return np.where(norm > 0, pred @ target / np.where(norm > 0, norm, 1.0), 0.0)

    def search(self, target_touch: np.ndarray) -> tuple[np.ndarray, float]:
        """The posture [rad] (n_joints,) with the best expected match to ``target_touch``
        (n_sensors,) under the forward model, and that score in [-1, 1] (the kernel-weighted
        mean cosine of its neighbours' touches with the target, shrunk towards 0 far from the
        data; 0 with an empty memory). Deterministic in (agent, target); does not change the
        agent."""
        kc = self.kc
        t = np.asarray(target_touch, dtype=np.float64)
        digest = zlib.crc32(t.tobytes())
        rng = np.random.default_rng([*self.recall_entropy.tolist(), digest])
        m = self.model
        cand = [rng.random((kc.recall_candidates, self.J))]
        if m.size:
            cs = self._cosine(m.touch[: m.size], t)  # each stored touch's cosine with t
            k = min(kc.recall_seeds, m.size)
            top = np.argpartition(-cs, k - 1)[:k] if k < m.size else np.arange(m.size)
            cand.append(m.pos[top])
        x = np.concatenate(cand)
        if m.size == 0:
            return self.lower + self.range * x[0], 0.0

        def score_of(u: np.ndarray) -> np.ndarray:
            # the expected match under the model's predictive distribution at u: the
            # kernel-weighted mean of the neighbours' cosines with the target, with a prior
            # pseudo-neighbour of cosine 0 at distance `bandwidth` (far from data: no match)
            d, i = m.neighbours(u)
            w = np.exp(-0.5 * (d / m.h) ** 2)
            return (w * cs[i]).sum(axis=1) / (w.sum(axis=1) + PRIOR_WEIGHT)

        score = score_of(x)
        sigma = kc.recall_sigma
        n_elite = max(1, min(kc.recall_seeds, len(x)))
        for _ in range(kc.recall_rounds):
            elite = np.argsort(-score, kind="stable")[:n_elite]
            parents = x[elite[rng.integers(0, n_elite, kc.recall_candidates)]]
            kids = np.clip(parents + sigma * rng.standard_normal(parents.shape), 0.0, 1.0)
            x = np.concatenate([x[elite], kids])
            score = np.concatenate([score[elite], score_of(kids)])
            sigma *= 0.5
        best = int(np.argmax(score))
        return self.lower + self.range * x[best], float(score[best])

    def recall(self, target_touch: np.ndarray, *, max_steps: int) -> np.ndarray:
        """Commands (T, n_joints) [rad] that reach the searched posture from rest: the posture
        repeated for the way there at ``recall_pace`` rad/step plus ``recall_hold`` steps,
        1 <= T <= max_steps."""
        t = np.asarray(target_touch, dtype=np.float64)
        if t.shape != (self.S,) or not np.isfinite(t).all():
            raise ValueError(f"target_touch must be {self.S} finite numbers, got shape {t.shape}")
        if int(max_steps) < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps}")
        posture, _ = self.search(t)
        posture = np.clip(posture, self.spec.lower, self.spec.upper)
        way = int(np.ceil(np.abs(posture - self.spec.rest).max() / self.kc.recall_pace))
        n = max(1, min(int(max_steps), way + self.kc.recall_hold))
        return np.tile(posture, (n, 1))

    # -- state -------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        d = {
            "timestep": int(self._timestep),
            "rng": json.dumps(self.rng.bit_generator.state),
            "recall_entropy": self.recall_entropy.copy(),
            "command": self.command.copy(),
            "path": self.path.copy(),
            "path_pos": int(self.path_pos),
            "buf_pos": self.buf_pos[: self.fill].copy(),
            "buf_touch": self.buf_touch[: self.fill].copy(),
            "targets": int(self.targets),
            "resets": int(self.resets),
            "error_trace": np.array(self.error_trace, dtype=np.float64),
        }
        d.update(self.model.state("model_"))
        d.update(self.regions.state("regions_"))
        return d

    def load_state_dict(self, state: dict) -> None:
        try:
            self.rng = _rng_from_state(str(state["rng"]))
            self.recall_entropy = np.asarray(state["recall_entropy"], dtype=np.int64).copy()
            self.command = np.asarray(state["command"], dtype=np.float64).reshape(self.J).copy()
            self.path = np.asarray(state["path"], dtype=np.float64).reshape(-1, self.J).copy()
            self.path_pos = int(state["path_pos"])
            buf_pos = np.asarray(state["buf_pos"], dtype=np.float64).reshape(-1, self.J)
            buf_touch = np.asarray(state["buf_touch"], dtype=np.float64).reshape(-1, self.S)
            self.model.load(state, "model_")
            self.regions.load(state, "regions_")
            timestep = int(state["timestep"])
            targets = int(state["targets"])
            resets = int(state["resets"])
            trace = np.asarray(state["error_trace"], dtype=np.float64).ravel()
        except KeyError as exc:
            raise ValueError(f"knowledge agent state: missing {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise ValueError(f"knowledge agent state: {exc}") from None
        if len(buf_pos) != len(buf_touch) or len(buf_pos) >= len(self.buf_pos):
            raise ValueError(
                "knowledge agent state: the batch buffer does not fit [knowledge].batch"
            )
        if not 0 <= self.path_pos <= len(self.path) or timestep < 0:
            raise ValueError("knowledge agent state: path position or timestep out of range")
        self.fill = len(buf_pos)
        self.buf_pos[: self.fill], self.buf_touch[: self.fill] = buf_pos, buf_touch
        self._timestep, self.targets, self.resets = timestep, targets, resets
        self.error_trace = trace.tolist()
        self._leaves, self._interest = self.regions.interest()


AGENT = KnowledgeAgent
