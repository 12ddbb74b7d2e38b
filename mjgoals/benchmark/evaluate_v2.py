"""Evaluate a recall on the self-touch benchmark v2 (docs/benchmark.md, "Version 2").

The task, per target and per start (the rest posture, then each of the set's held-out start
postures): the body starts there, ``recall(query)`` returns the joint-angle commands (T, J)
rad, 1 <= T <= ``max_steps``, executed one per environment step. The query is the target's
touch pattern: ``query="touch"`` (the default, what every agent's ``recall`` takes) gives the
(S,) touch observation the target produces; ``query="hands"`` gives its (H, S) per-hand terms
(row h: what hand h must feel), for a recall that is told which hand to use.

Scores (the ``"final"`` rule: after the last command; ``"any"``: after any command):

* **per hand** (``success``, the headline): every hand the target names feels its part of the
  target: that hand's own touch term (``GaussianTouch.hand_terms`` of the simulated sites)
  matches the target's term of that hand, cosine >= 0.9;
* **hand-blind** (``blind``): the whole touch matches the target's touch, cosine >= 0.9 (the
  v1 criterion).

Touch is computed with the benchmark's touch model (the body's default touch the targets were
made with: the planar body's gaussian touch, whose touch is the sum of the hand terms; the
upper body's kinematic touch, whose touch observation is compared for the hand-blind score),
whatever the environment's own touch model is. Each target is one cell of outcome
space, so a mean over targets weights cells equally; the headline pools the starts (rest and
held-out equally per evaluation) and also reports them separately. In kinematic mode a command
puts the body at the commanded posture, so the result does not depend on the start: the rest
start is executed and its outcome used for every start (tested).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mjgoals.benchmark.criterion import COSINE_THRESHOLD, cosine_similarity
from mjgoals.benchmark.evaluate import recall_commands
from mjgoals.benchmark.targets_v2 import TargetSetV2, load_targets_v2
from mjgoals.body.touch import GaussianTouch

DEFAULT_MAX_STEPS = 100
RULES = ("final", "any")
QUERIES = ("touch", "hands")
STARTS = ("all", "rest", "held-out")

Recall = Callable[[np.ndarray], np.ndarray]


def hand_labels(ts: TargetSetV2) -> list[str]:
    """Short hand names of a set ("left", "right"): its body's hands without "_hand"."""
    return [h.removesuffix("_hand") for h in ts.meta.get("hands", ["left_hand", "right_hand"])]


@dataclass
class BenchmarkResultV2:
    """Per start o (rest first, then the held-out starts) and target i, (O, n) arrays:
    ``success`` bool per-hand success under ``rule``, ``blind`` bool hand-blind success,
    ``steps`` int64 the first step (1-based) at which the per-hand criterion held (-1 if
    never), ``cosine`` (O, n, H) float64 each hand's final cosine with its target term (0 for a
    hand the target does not name), ``ceiling`` bool whether the body reproduces the target
    from that start in this mode (physics: the set's ``reach``; kinematic: all).
    ``hands`` (n, H) bool, ``part`` (n, H) int64 copy the targets'."""

    success: np.ndarray
    blind: np.ndarray
    steps: np.ndarray
    cosine: np.ndarray
    ceiling: np.ndarray
    hands: np.ndarray
    part: np.ndarray
    origins: tuple[str, ...]
    hand_names: tuple[str, ...]
    body_parts: tuple[str, ...]
    mode: str
    set_name: str
    query: str
    max_steps: int
    threshold: float
    rule: str

    @property
    def n_targets(self) -> int:
        return int(self.success.shape[1])

    @property
    def success_rate(self) -> float:
        """The headline: per-hand success over targets (cells equally) and starts, 0-1."""
        return float(self.success.mean())

    @property
    def blind_rate(self) -> float:
        return float(self.blind.mean())

    def rates(self, which: str = "success") -> dict[str, float]:
        """{"pooled", "rest", "held_out"} of ``which`` ("success" | "blind" | "ceiling");
        held_out is NaN without held-out starts."""
        a = getattr(self, which)
        return {
            "pooled": float(a.mean()),
            "rest": float(a[0].mean()),
            "held_out": float(a[1:].mean()) if a.shape[0] > 1 else float("nan"),
        }

    def by_hand(self) -> dict[str, float]:
        """Per-hand success pooled over starts, over the targets that name each hand (one- and
        two-hand targets); NaN for a hand no target names."""
        return {
            h: float(self.success[:, self.hands[:, k]].mean())
            if self.hands[:, k].any()
            else float("nan")
            for k, h in enumerate(self.hand_names)
        }

    def by_kind(self) -> dict[str, float]:
        """Per-hand success pooled over starts: {"one_hand", "two_hand"} (NaN if none)."""
        k = self.hands.sum(axis=1)
        return {
            name: float(self.success[:, k == m].mean()) if (k == m).any() else float("nan")
            for name, m in (("one_hand", 1), ("two_hand", 2))
        }

    def by_part(self) -> dict[str, float]:
        """Per-hand success pooled over starts, over the one-hand targets on each body part."""
        single = self.hands.sum(axis=1) == 1
        part = np.where(self.hands, self.part, -1).max(axis=1)
        return {
            p: float(self.success[:, single & (part == k)].mean())
            for k, p in enumerate(self.body_parts)
            if (single & (part == k)).any()
        }

    def to_dict(self) -> dict:
        """JSON-ready summary."""
        return {
            "version": 2,
            "set": self.set_name,
            "mode": self.mode,
            "query": self.query,
            "rule": self.rule,
            "max_steps": self.max_steps,
            "threshold": self.threshold,
            "n_targets": self.n_targets,
            "starts": list(self.origins),
            "success_rate": self.success_rate,
            "success": self.rates("success"),
            "blind": self.rates("blind"),
            "ceiling": self.rates("ceiling"),
            "reached_any_rate": float((self.steps > 0).mean()),
            "by_hand": self.by_hand(),
            "by_kind": self.by_kind(),
            "by_part": self.by_part(),
        }


def _mode(env) -> str:
    mode = getattr(env.physics, "mode", None)
    if mode not in ("kinematic", "physics"):
        raise ValueError(f"cannot tell the environment's mode (got {mode!r})")
    return mode


def evaluate_v2(
    recall: Recall,
    *,
    env,
    targets: TargetSetV2 | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    threshold: float = COSINE_THRESHOLD,
    rule: str = "final",
    starts: str = "all",
    query: str = "touch",
) -> BenchmarkResultV2:
    """Run the v2 benchmark (module docstring).

    recall: ``f(query) -> (T, J)`` commands [rad] (a (J,) array counts as T = 1), query the
    (S,) target touch (``query="touch"``) or its (H, S) per-hand terms (``"hands"``). env: an
    environment of the targets' body (``mjgoals.load``, either mode). targets: default the
    shipped development set. starts: ``"all"`` (rest and the held-out start postures),
    ``"rest"``, ``"held-out"``. Returns a :class:`BenchmarkResultV2`.
    """
    if rule not in RULES:
        raise ValueError(f"unknown success rule {rule!r}; expected one of {RULES}")
    if query not in QUERIES:
        raise ValueError(f"unknown query {query!r}; expected one of {QUERIES}")
    if starts not in STARTS:
        raise ValueError(f"unknown starts {starts!r}; expected one of {STARTS}")
    if not 0.0 < threshold <= 1.0:
        raise ValueError(f"threshold must be in (0, 1], got {threshold}")
    if int(max_steps) < 1:
        raise ValueError(f"max_steps must be >= 1, got {max_steps}")
    max_steps = int(max_steps)
    ts = targets if targets is not None else load_targets_v2("dev")
    from mjgoals.body import get_body

    body = get_body(ts.meta["body"]["name"], **ts.meta["body"]["params"])
    tm = body.touch_model()
    mode = _mode(env)
    task, phys = env.task, env.physics
    n, n_h, j = len(ts), ts.hands.shape[1], ts.posture.shape[1]
    rest = np.asarray(body.rest_posture, dtype=np.float64)
    all_origins = [("rest", rest)] + [(f"start_{k}", s) for k, s in enumerate(ts.starts)]
    if starts == "rest":
        idx = [0]
    elif starts == "held-out":
        idx = list(range(1, len(all_origins)))
        if not idx:
            raise ValueError("the target set has no held-out start postures")
    else:
        idx = list(range(len(all_origins)))
    origins = [all_origins[k] for k in idx]
    o_n = len(origins)

    commands = []
    for i in range(n):
        q = ts.touch[i].copy() if query == "touch" else ts.hand_touch[i].copy()
        commands.append(recall_commands(recall(q), i, max_steps, n_joints=j))

    success = np.zeros((o_n, n), dtype=bool)
    blind = np.zeros((o_n, n), dtype=bool)
    steps = np.full((o_n, n), -1, dtype=np.int64)
    cosine = np.zeros((o_n, n, n_h))
    replayed: dict[tuple[int, bytes], tuple[np.ndarray, np.ndarray]] = {}
    terms_buf = np.empty((n_h, tm.n_sensors))
    # the whole touch of the hand-blind score: the sum of the hand terms (a body drawn as a
    # line, the gaussian touch) or the benchmark touch model's own observation (module docstring)
    sum_terms = isinstance(tm, GaussianTouch)
    obs_buf = np.empty(tm.n_sensors)
    for oi, (_, start) in enumerate(origins):
        # kinematic mode: the body is at the commanded posture whatever the start (docstring)
        okey = 0 if mode == "kinematic" else oi
        if okey != oi:
            success[oi], blind[oi], steps[oi], cosine[oi] = (
                success[0],
                blind[0],
                steps[0],
                cosine[0],
            )
            continue
        for i in range(n):
            cmds = commands[i]
            key = (okey, cmds.tobytes())
            got = replayed.get(key)
            if got is None:
                env.reset()
                if okey and not np.array_equal(start, rest):
                    phys.set_posture(start)
                terms = np.empty((cmds.shape[0], n_h, tm.n_sensors))
                whole = None if sum_terms else np.empty((cmds.shape[0], tm.n_sensors))
                for t, c in enumerate(cmds):
                    task.fast_step(phys, c)
                    sens, hpos = phys.fast_positions()
                    terms[t] = tm.hand_terms(sens, hpos, out=terms_buf)
                    if whole is not None:
                        whole[t] = tm.observe(phys, obs_buf)
                got = (terms, terms.sum(axis=1) if whole is None else whole)
                replayed[key] = got
            terms, whole = got
            named = np.flatnonzero(ts.hands[i])
            cos = np.stack(
                [cosine_similarity(terms[:, h], ts.hand_touch[i, h])[:, 0] for h in named], axis=1
            )  # (T, named)
            ok = (cos >= threshold).all(axis=1)
            blind_cos = cosine_similarity(whole, ts.touch[i])[:, 0]
            hits = np.flatnonzero(ok)
            if hits.size:
                steps[oi, i] = hits[0] + 1
            cosine[oi, i, named] = cos[-1]
            if rule == "final":
                success[oi, i] = bool(ok[-1])
                blind[oi, i] = bool(blind_cos[-1] >= threshold)
            else:
                success[oi, i] = bool(hits.size)
                blind[oi, i] = bool((blind_cos >= threshold).any())
    if mode == "physics":
        ceiling = ts.reach[:, idx].T.copy()
    else:
        ceiling = np.ones((o_n, n), dtype=bool)
    return BenchmarkResultV2(
        success=success,
        blind=blind,
        steps=steps,
        cosine=cosine,
        ceiling=ceiling,
        hands=ts.hands.copy(),
        part=ts.part.copy(),
        origins=tuple(name for name, _ in origins),
        hand_names=tuple(hand_labels(ts)),
        body_parts=tuple(ts.meta.get("body_parts", [])),
        mode=mode,
        set_name=str(ts.meta.get("set")),
        query=query,
        max_steps=max_steps,
        threshold=float(threshold),
        rule=rule,
    )


# ---------------------------------------------------------------------- random memory
def random_memory(n: int, *, seed: int, body=None) -> dict[str, np.ndarray]:
    """A memory of ``n`` uniformly random postures (``numpy.random.default_rng(seed)``)
    inside the joint ranges with the touch each produces on the kinematic body:
    {"posture" (n, J) rad, "hand_touch" (n, H, S), "touch" (n, S)} (the body's default touch;
    "touch" is what the hand-blind score compares, module docstring). ``body`` default: the
    planar body."""
    from mjgoals.body import get_body

    b = body if body is not None else get_body()
    tm = b.touch_model()
    env = b.environment("kinematic")
    env.reset()
    lo, hi = b.joint_ranges[:, 0], b.joint_ranges[:, 1]
    postures = lo + (hi - lo) * np.random.default_rng(seed).random((n, lo.size))
    terms = np.empty((n, 2, tm.n_sensors))
    sum_terms = isinstance(tm, GaussianTouch)
    whole = None if sum_terms else np.empty((n, tm.n_sensors))
    for k in range(n):
        obs = env.task.fast_step(env.physics, postures[k])
        sens, hpos = env.physics.fast_positions()
        tm.hand_terms(sens, hpos, out=terms[k])
        if whole is not None:
            whole[k] = obs
    return {
        "posture": postures,
        "hand_touch": terms,
        "touch": terms.sum(axis=1) if whole is None else whole,
    }


def nearest_recall(memory: dict[str, np.ndarray], *, query: str = "touch", hold: int = 1):
    """``recall(query) -> (hold, J)``: the posture of the remembered touch with the highest
    cosine similarity to the query (the memory agents' rule, ``mjgoals.agents.babbling``), held
    ``hold`` steps. ``query="touch"`` compares (S,) touches, ``"hands"`` the flattened (H, S)
    per-hand terms. Memories that touch nothing are never answered."""
    if query not in QUERIES:
        raise ValueError(f"unknown query {query!r}; expected one of {QUERIES}")
    keys = (
        memory["touch"]
        if query == "touch"
        else memory["hand_touch"].reshape(memory["hand_touch"].shape[0], -1)
    )
    posture = memory["posture"]

    def recall(q: np.ndarray) -> np.ndarray:
        cos = cosine_similarity(keys, np.asarray(q, dtype=np.float64).reshape(1, -1))[:, 0]
        return np.repeat(posture[int(np.argmax(cos))][None, :], hold, axis=0)

    return recall


def random_memory_curve(
    targets: TargetSetV2,
    *,
    sizes=(50, 100, 200, 500, 1000, 2000, 5000, 10_000),
    seed: int = 0,
    threshold: float = COSINE_THRESHOLD,
) -> dict:
    """Kinematic-mode success of the random-posture memory (nested: the first N of one seeded
    pool) from rest, for each N in ``sizes``: {"sizes", "touch_query": {"success" (per hand),
    "blind"}, "hands_query": {...}} lists of rates. In kinematic mode the final touch is the
    touch of the recalled posture, so this is computed from the memory's stored touches, the
    same numbers ``evaluate_v2`` gives (tested)."""
    sizes = [int(s) for s in sizes]
    if not sizes or min(sizes) < 1:
        raise ValueError("sizes must be >= 1")
    from mjgoals.body import get_body

    meta_body = targets.meta.get("body", {"name": "planar", "params": {}})
    body = (
        None
        if meta_body["name"] == "planar"
        else get_body(meta_body["name"], **meta_body["params"])
    )
    mem = random_memory(max(sizes), seed=seed, body=body)
    out: dict = {"sizes": sizes, "seed": seed}
    flat = mem["hand_touch"].reshape(mem["hand_touch"].shape[0], -1)
    tflat = targets.hand_touch.reshape(len(targets), -1)
    for query in QUERIES:
        keys, q = (mem["touch"], targets.touch) if query == "touch" else (flat, tflat)
        cos_all = cosine_similarity(keys, q)  # (N, n)
        succ, bl = [], []
        for m in sizes:
            pick = np.argmax(cos_all[:m], axis=0)  # (n,)
            got = mem["hand_touch"][pick]  # (n, H, S)
            ok = np.ones(len(targets), dtype=bool)
            for h in range(targets.hands.shape[1]):
                c = np.einsum("ij,ij->i", got[:, h], targets.hand_touch[:, h])
                den = np.linalg.norm(got[:, h], axis=1) * np.linalg.norm(
                    targets.hand_touch[:, h], axis=1
                )
                cos_h = np.where(den > 0, c / np.where(den > 0, den, 1.0), 0.0)
                ok &= ~targets.hands[:, h] | (cos_h >= threshold)
            bt = cosine_similarity(mem["touch"][pick], targets.touch)
            succ.append(float(ok.mean()))
            bl.append(float((np.diagonal(bt) >= threshold).mean()))
        out[f"{query}_query"] = {"success": succ, "blind": bl}
    return out
