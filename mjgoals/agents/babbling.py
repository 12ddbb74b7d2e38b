"""``babbling``: random motor babbling with an episodic memory of touch (docs/agents.md).

Exploration is a smooth random trajectory through the joint space: every ``babbling.hold``
timesteps a new target posture is drawn uniformly inside the joint limits, and the command
moves toward it by at most ``babbling.speed`` rad per timestep on each joint (the pace of the
physics body's servo, 0.24 rad per timestep, by default), then stays there until the next
target. Every body step whose touch is not zero is remembered: its touch direction and the
posture the body reached (a step that repeats the last remembered posture exactly, the body
holding still, adds nothing and is skipped). Nothing else is learnt.

Recall of a target touch (rule ``nearest-touch``, :meth:`mjgoals.agents.memory.TouchMemory.
recall`): the remembered touch with the highest cosine similarity to the target (the benchmark's
own measure, docs/benchmark.md), then the command to go to its posture and hold it, repeated
long enough for the physics body to get there from rest; with ``recall.capacity`` K > 0, over
the K entries the memory is reduced to.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from mjgoals.agents.base import BodySpec, TrainingBody
from mjgoals.agents.memory import TouchMemory
from mjgoals.config import Config

__all__ = ["AGENT", "Babbling"]


class Babbling:
    """Random motor babbling plus an episodic (touch, posture) memory.

    Memory: a :class:`mjgoals.agents.memory.TouchMemory` (``touch`` (n, n_sensors) float32
    unit vectors, ``posture`` (n, n_joints) float64 rad, the joint angles the body reached).
    """

    name: ClassVar[str] = "babbling"

    def __init__(self, cfg: Config, spec: BodySpec, seed: np.random.SeedSequence) -> None:
        b = cfg.babbling
        self.spec = spec
        self.hold = int(b.hold)
        self.speed = float(b.speed)
        self.recall_pace = float(b.recall_pace)
        self.recall_settle = int(b.recall_settle)
        self.recall_margin = float(b.recall_margin)
        self.recall_capacity = int(cfg.recall.capacity)
        self.recall_seed = int(cfg.recall.capacity_seed)
        (child,) = seed.spawn(1)  # one consumer: the target postures
        self._rng = np.random.Generator(np.random.PCG64(child))
        self._timestep = 0
        self._command = spec.rest.copy()  # the last command sent (rad)
        self._start = spec.rest.copy()  # where the current segment started (a command)
        self._target = spec.rest.copy()  # the current segment's target posture
        self._elapsed = self.hold  # steps into the current segment (hold: draw a new target)
        self.touch_memory = TouchMemory(spec.n_sensors, spec.rest)

    # ------------------------------------------------------------------ the interface
    @classmethod
    def create(cls, cfg: Config, spec: BodySpec, seed: np.random.SeedSequence) -> Babbling:
        """A new agent for a body with ``spec``; settings from ``cfg.babbling``."""
        return cls(cfg, spec, seed)

    @property
    def timestep(self) -> int:
        """Body timesteps learnt from so far."""
        return self._timestep

    @property
    def memory_size(self) -> int:
        """Touch events remembered."""
        return len(self.touch_memory)

    @property
    def memory(self) -> tuple[np.ndarray, np.ndarray]:
        """(touch (n, n_sensors) float32 unit vectors, posture (n, n_joints) float64 rad),
        read-only views."""
        return self.touch_memory.touch, self.touch_memory.posture

    def learn(self, body: TrainingBody, timesteps: int) -> None:
        """Babble for exactly ``timesteps`` body steps, remembering every touched step."""
        left = int(timesteps)
        if left < 0:
            raise ValueError(f"timesteps must be >= 0, got {timesteps}")
        lo, hi = self.spec.lower, self.spec.upper
        while left > 0:
            if self._elapsed >= self.hold:  # a new segment: draw its target
                self._start = self._command.copy()
                self._target = lo + (hi - lo) * self._rng.random(self.spec.n_joints)
                self._elapsed = 0
            n = min(self.hold - self._elapsed, left)
            cmds = self._segment_commands(self._elapsed + 1, self._elapsed + n)
            for i in range(n):
                touch = body.step(cmds[i])
                if touch.any():
                    self.touch_memory.add(touch, body.posture)
            self._command = cmds[-1].copy()
            self._elapsed += n
            self._timestep += n
            left -= n

    def recall(self, target_touch: np.ndarray, *, max_steps: int) -> np.ndarray:
        """(T, n_joints) rad: the posture of the remembered touch nearest ``target_touch``
        (cosine similarity; among the ``recall.capacity`` entries kept, if > 0), repeated T =
        min(max_steps, ceil(max joint distance from rest / recall_pace) + recall_settle)
        times; the rest posture once if nothing was remembered. Changes nothing."""
        return self.touch_memory.recall(
            target_touch,
            max_steps=max_steps,
            pace=self.recall_pace,
            settle=self.recall_settle,
            margin=self.recall_margin,
            capacity=self.recall_capacity,
            seed=self.recall_seed,
        )

    def state_dict(self) -> dict:
        """Data only: the memory rows in use, the trajectory state and the generator's state."""
        bg = self._rng.bit_generator.state
        return {
            "timestep": self._timestep,
            "elapsed": self._elapsed,
            "command": self._command.copy(),
            "start": self._start.copy(),
            "target": self._target.copy(),
            "memory_touch": self.touch_memory.touch.copy(),
            "memory_posture": self.touch_memory.posture.copy(),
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
            timestep = _int(state["timestep"])
            elapsed = _int(state["elapsed"])
            command = _array(state["command"], np.float64, (nj,), "command")
            start = _array(state["start"], np.float64, (nj,), "start")
            target = _array(state["target"], np.float64, (nj,), "target")
            touch = _array(state["memory_touch"], np.float32, (None, ns), "memory_touch")
            posture = _array(state["memory_posture"], np.float64, (None, nj), "memory_posture")
            rng = {
                "bit_generator": "PCG64",
                "state": {"state": int(state["rng_state"]), "inc": int(state["rng_inc"])},
                "has_uint32": _int(state["rng_has_uint32"]),
                "uinteger": _int(state["rng_uinteger"]),
            }
        except KeyError as exc:
            raise ValueError(f"babbling state lacks {exc.args[0]!r}") from None
        if touch.shape[0] != posture.shape[0]:
            raise ValueError("babbling state: memory_touch and memory_posture differ in length")
        if not 0 <= elapsed <= self.hold or timestep < 0:
            raise ValueError("babbling state: timestep or segment position out of range")
        self.touch_memory.load(touch, posture)
        self._rng.bit_generator.state = rng
        self._timestep, self._elapsed = timestep, elapsed
        self._command, self._start, self._target = command.copy(), start.copy(), target.copy()

    # ------------------------------------------------------------------ internals
    def _segment_commands(self, first: int, last: int) -> np.ndarray:
        """(last - first + 1, n_joints) commands of steps first..last (1-based) of the current
        segment: each joint moves from the segment's start toward its target by at most
        ``speed`` rad per step, then stays there."""
        d = self._target - self._start
        reach = self.speed * np.arange(first, last + 1, dtype=np.float64)[:, None]
        return self._start + np.sign(d) * np.minimum(np.abs(d), reach)


def _int(v) -> int:
    if isinstance(v, bool | np.bool_) or not isinstance(v, int | np.integer):
        if isinstance(v, np.ndarray) and v.shape == () and v.dtype.kind == "i":
            return int(v)
        raise ValueError(f"expected an integer, got {v!r}")
    return int(v)


def _array(v, dtype, shape: tuple, name: str) -> np.ndarray:
    a = np.asarray(v)
    if a.dtype != np.dtype(dtype) or a.ndim != len(shape):
        raise ValueError(f"babbling state {name}: expected {np.dtype(dtype)} of {len(shape)} dims")
    if any(w is not None and h != w for h, w in zip(a.shape, shape, strict=True)):
        raise ValueError(f"babbling state {name}: shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"babbling state {name}: non-finite values")
    return a


AGENT = Babbling
