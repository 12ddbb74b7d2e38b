"""The memory agents' touch memory and its recall (docs/agents.md, "Recall rules").

One class, :class:`TouchMemory`, used by ``babbling``, ``goal-babbling`` and ``rl``: rows of
(touch direction, posture reached) of touched body steps, the recall rule ``nearest-touch``
over them (the row whose touch has the highest cosine with the target; its posture held), and
the capacity reduction of ``recall.capacity`` (:func:`reduce_memory`: seeded k-means in touch
space, each cluster represented by its stored row nearest the cluster's centre, so a reduced
memory holds K real remembered postures, not averages).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["KMEANS_ITERATIONS", "TouchMemory", "hold_commands", "reduce_memory"]

_INITIAL_CAPACITY = 4096
KMEANS_ITERATIONS = 50
"""Lloyd iterations of :func:`reduce_memory` at most (it stops earlier when nothing moves)."""


def hold_commands(
    posture: np.ndarray, *, rest: np.ndarray, pace: float, settle: int, max_steps: int
) -> np.ndarray:
    """(T, n_joints) rad: ``posture`` (n_joints,) repeated T = min(max_steps, ceil(max joint
    distance from ``rest`` / ``pace``) + ``settle``) times (at least once): the way there at
    the physics servo's pace [rad per command], then held."""
    far = float(np.max(np.abs(np.asarray(posture) - rest)))
    steps = math.ceil(far / pace) + int(settle)
    row = np.asarray(posture, dtype=np.float64)[None, :]
    return np.repeat(row, max(1, min(int(max_steps), steps)), axis=0)


def reduce_memory(touch: np.ndarray, *, capacity: int, seed: int) -> np.ndarray:
    """Indices (min(n, capacity),) int64, increasing, of the rows of ``touch`` (n, n_sensors)
    unit vectors that a memory of ``capacity`` entries keeps: k-means (k-means++ start from
    ``numpy.random.default_rng(seed)``, at most :data:`KMEANS_ITERATIONS` Lloyd iterations,
    euclidean in touch space, which for unit vectors orders like the cosine), then for each
    cluster the member nearest its centre. An empty cluster is refilled with the row farthest
    from its own centre, so the result has exactly ``capacity`` distinct rows when n >=
    capacity. All rows when n <= capacity. Deterministic in (touch, capacity, seed)."""
    x = np.asarray(touch, dtype=np.float64)
    n, k = x.shape[0], int(capacity)
    if k < 1:
        raise ValueError(f"capacity must be >= 1, got {capacity}")
    if n <= k:
        return np.arange(n, dtype=np.int64)
    rng = np.random.default_rng(int(seed))
    sq = np.einsum("ij,ij->i", x, x)
    # k-means++: each next centre drawn with probability proportional to the squared distance
    centres = np.empty((k, x.shape[1]))
    centres[0] = x[int(rng.integers(n))]
    d2 = np.maximum(sq - 2.0 * x @ centres[0] + centres[0] @ centres[0], 0.0)
    for c in range(1, k):
        total = float(d2.sum())
        i = int(rng.choice(n, p=d2 / total)) if total > 0.0 else int(rng.integers(n))
        centres[c] = x[i]
        d2 = np.minimum(d2, np.maximum(sq - 2.0 * x @ x[i] + sq[i], 0.0))
    label = np.full(n, -1, dtype=np.int64)
    for _ in range(KMEANS_ITERATIONS):
        dist = sq[:, None] - 2.0 * x @ centres.T + np.einsum("ij,ij->i", centres, centres)
        new = np.argmin(dist, axis=1)
        counts = np.bincount(new, minlength=k)
        for c in np.flatnonzero(counts == 0):  # refill: the row farthest from its centre
            own = dist[np.arange(n), new]
            far = int(np.argmax(np.where(counts[new] > 1, own, -np.inf)))
            counts[new[far]] -= 1
            new[far] = c
            counts[c] = 1
        if np.array_equal(new, label):
            break
        label = new
        centres = np.zeros_like(centres)
        np.add.at(centres, label, x)
        centres /= np.bincount(label, minlength=k)[:, None]
    dist = np.einsum("ij,ij->i", x - centres[label], x - centres[label])
    order = np.lexsort((np.arange(n), dist, label))  # by cluster, then distance, then index
    first = np.ones(n, dtype=bool)
    first[1:] = label[order][1:] != label[order][:-1]
    return np.sort(order[first]).astype(np.int64)


class TouchMemory:
    """Rows of (touch direction, posture) remembered from touched body steps.

    ``touch`` (n, n_sensors) float32, each touch scaled to unit length (only its direction
    matters for the cosine); ``posture`` (n, n_joints) float64 rad, the joint angles the body
    reached at that step; ``far`` (n,) rad, each posture's max-norm distance from ``rest``.
    Preallocated, grown by doubling.

    What :meth:`add` keeps (``resolution``): None, every touched step except one that repeats
    the last row's posture exactly (the body holding still adds nothing; babbling,
    goal-babbling); a float r, every touched step unless a row with the same peak sensor has a
    touch within cosine r of it (a bounded memory; rl). Every test is computed from the stored
    float32 rows, so a memory rebuilt from its arrays (:meth:`load`) adds exactly as the
    original would.
    """

    def __init__(
        self, n_sensors: int, rest: np.ndarray, *, resolution: float | None = None
    ) -> None:
        self.n_sensors = int(n_sensors)
        self.rest = np.asarray(rest, dtype=np.float64).copy()
        self.resolution = None if resolution is None else float(resolution)
        nj = self.rest.shape[0]
        self._n = 0
        self._touch = np.zeros((_INITIAL_CAPACITY, self.n_sensors), dtype=np.float32)
        self._posture = np.zeros((_INITIAL_CAPACITY, nj), dtype=np.float64)
        self._far = np.zeros(_INITIAL_CAPACITY)
        self._peak = np.zeros(_INITIAL_CAPACITY, dtype=np.int64)
        self._reduced: tuple[tuple, np.ndarray] | None = None  # (key, indices) of reduce()

    def __len__(self) -> int:
        return self._n

    @property
    def touch(self) -> np.ndarray:
        """(n, n_sensors) float32 unit touches, a read-only view."""
        t = self._touch[: self._n]
        t.flags.writeable = False
        return t

    @property
    def posture(self) -> np.ndarray:
        """(n, n_joints) float64 rad, a read-only view."""
        p = self._posture[: self._n]
        p.flags.writeable = False
        return p

    def add(self, touch: np.ndarray, posture: np.ndarray) -> bool:
        """Remember one touched step: ``touch`` (n_sensors,) not all zero, ``posture``
        (n_joints,) rad. Returns whether a row was added (class docstring)."""
        n = self._n
        unit = (touch / np.linalg.norm(touch)).astype(np.float32)
        peak = int(np.argmax(unit))
        if self.resolution is None:
            if n and np.array_equal(posture, self._posture[n - 1]):
                return False
        elif n:
            same = self._peak[:n] == peak
            if same.any() and float((self._touch[:n][same] @ unit).max()) >= self.resolution:
                return False
        if n == self._touch.shape[0]:
            self._grow(2 * n)
        self._touch[n], self._posture[n], self._peak[n] = unit, posture, peak
        self._far[n] = np.abs(posture - self.rest).max()
        self._n = n + 1
        return True

    def load(self, touch: np.ndarray, posture: np.ndarray) -> None:
        """Replace the rows by ``touch`` (n, n_sensors) (any positive scale: rescaled to unit
        length) and ``posture`` (n, n_joints) rad; a ValueError for wrong shapes, non-finite
        values or a touch row that is all zero."""
        t = np.asarray(touch)
        p = np.asarray(posture, dtype=np.float64)
        nj = self.rest.shape[0]
        if t.ndim != 2 or t.shape[1] != self.n_sensors or p.shape != (t.shape[0], nj):
            raise ValueError(
                f"memory: touch {t.shape} / posture {p.shape} are not (n, {self.n_sensors}) / "
                f"(n, {nj})"
            )
        if not (np.isfinite(t).all() and np.isfinite(p).all()):
            raise ValueError("memory: non-finite values")
        norm = np.linalg.norm(t.astype(np.float64), axis=1)
        if (norm == 0).any():
            raise ValueError("memory: a touch row is all zero")
        n = t.shape[0]
        self._grow(max(_INITIAL_CAPACITY, 1 << max(0, n - 1).bit_length()), keep=0)
        unit = t if t.dtype == np.float32 else (t / norm[:, None]).astype(np.float32)
        self._touch[:n], self._posture[:n] = unit, p
        self._peak[:n] = np.argmax(unit, axis=1) if n else 0
        self._far[:n] = np.abs(p - self.rest).max(axis=1) if n else 0.0
        self._n = n
        self._reduced = None

    def reduce(self, capacity: int, *, seed: int) -> np.ndarray:
        """Indices (K,) of the rows a memory of ``capacity`` entries keeps
        (:func:`reduce_memory`), cached until the memory changes; all rows for capacity 0."""
        if capacity == 0:
            return np.arange(self._n, dtype=np.int64)
        key = (self._n, int(capacity), int(seed))
        if self._reduced is None or self._reduced[0] != key:
            self._reduced = (key, reduce_memory(self.touch, capacity=capacity, seed=seed))
        return self._reduced[1]

    def recall(
        self,
        target_touch: np.ndarray,
        *,
        max_steps: int,
        pace: float,
        settle: int,
        margin: float = 0.0,
        capacity: int = 0,
        seed: int = 0,
    ) -> np.ndarray:
        """The rule ``nearest-touch``: (T, n_joints) rad commands for ``target_touch``
        (n_sensors,). Among the rows kept at ``capacity`` (:meth:`reduce`; 0: all), the touch
        with the highest cosine with the target wins; with ``margin`` > 0, among the touches
        within ``margin`` of the best, the posture nearest rest (max-norm). Its posture is held
        (:func:`hold_commands`); the rest posture once if nothing is remembered or the target
        is zero. A ValueError for a target of the wrong size or not finite, or ``max_steps``
        < 1. Changes nothing but the reduction's cache."""
        target = np.asarray(target_touch, dtype=np.float64)
        if target.shape != (self.n_sensors,) or not np.isfinite(target).all():
            raise ValueError(
                f"target touch must be {self.n_sensors} finite numbers, got shape "
                f"{np.shape(target_touch)}"
            )
        if isinstance(max_steps, bool) or int(max_steps) != max_steps or max_steps < 1:
            raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
        norm = float(np.linalg.norm(target))
        if self._n == 0 or norm == 0.0:
            return self.rest[None, :].copy()
        keep = self.reduce(capacity, seed=seed)
        n = self._n
        touch = self._touch[:n] if capacity == 0 else self._touch[keep]
        far = self._far[:n] if capacity == 0 else self._far[keep]
        cos = touch @ (target / norm).astype(np.float32)
        best = int(np.argmax(cos))
        if margin > 0.0:  # among the near-best touches, the posture nearest rest
            near = cos >= cos[best] - np.float32(margin)
            best = int(np.argmin(np.where(near, far, np.inf)))
        row = best if capacity == 0 else int(keep[best])
        return hold_commands(
            self._posture[row], rest=self.rest, pace=pace, settle=settle, max_steps=int(max_steps)
        )

    def _grow(self, size: int, *, keep: int | None = None) -> None:
        n = self._n if keep is None else keep
        nj = self.rest.shape[0]
        touch = np.zeros((size, self.n_sensors), dtype=np.float32)
        posture = np.zeros((size, nj), dtype=np.float64)
        far, peak = np.zeros(size), np.zeros(size, dtype=np.int64)
        touch[:n], posture[:n] = self._touch[:n], self._posture[:n]
        far[:n], peak[:n] = self._far[:n], self._peak[:n]
        self._touch, self._posture, self._far, self._peak = touch, posture, far, peak
