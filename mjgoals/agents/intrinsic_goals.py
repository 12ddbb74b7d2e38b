"""The paper's agent and its two variants behind the agent interface (docs/agents.md).

* ``intrinsic-goals`` (:class:`IntrinsicGoals`): the model of the paper (docs/model.md): SOM
  goal generator, softmax goal selector over competence improvement (paper eq. 7), echo-state
  motor controller, linear competence predictor.
* ``uniform-goals`` (:class:`UniformGoals`): the same agent with the goal selector drawing
  every discovered goal with equal probability (``goal_selector.rule = "uniform"``): no
  competence-improvement signal, an ablation of the selector.
* ``random`` (:class:`RandomAgent`): the agent's random exploration (``run.random``): no goal,
  no learning. The floor of the benchmark.

Each wraps one :class:`mjgoals.agent.agent.Agent`. Their trial loop is :func:`trial_on_body`
(one agent timestep, then, unless the trial ended, one body step and its self-collision test):
:meth:`PaperAgent.learn` runs it on a :class:`mjgoals.agents.base.TrainingBody`, and the
runner (mjgoals.run.runner) runs it, or its compiled form (mjgoals.run.fastloop), with the
per-trial records (``tests/test_agents_paper.py`` checks that both learn the same weights).

Recall (the benchmark's ``recall(target_touch) -> (T, J)`` joint-angle commands):

* intrinsic-goals / uniform-goals, rule ``som-winner`` (``recall.rule``, the default): the
  target touch is drawn on the agent's touch retina (paper Fig. 13) and the goal whose SOM
  prototype wins on it (paper eq. 4) is recalled from rest (``Agent.recall``: readout only, no
  exploration noise, no learning) on a private environment of the run's mode; the commands are
  the joint angles the recalled skill went through (its rest row left out). A target below the
  retina's threshold everywhere gets the rest posture as its one command. Recalls are cached
  per goal until the agent learns again.
* intrinsic-goals / uniform-goals, rule ``nearest-match``: the memory agents' rule on the
  agent's own goal memory. Each discovered goal with a remembered posture (the posture memory
  of eqs. 15-16, clipped to the joint limits) has a match touch: the touch the body senses at
  that posture (set there on the private environment; no body step, no dynamics). The goal
  whose match touch has the highest cosine with the target wins, and its remembered posture is
  held (``recall.pace``, ``recall.settle``; :func:`mjgoals.agents.memory.hold_commands`). No
  goal with a posture: the rest posture once. The match touches are cached until the agent
  learns again.
* random: the first ``max_steps`` commands of one trial of its random exploration from rest,
  on a private environment (self-collision restarts included), whatever the target. The
  exploration's random streams come from their own child SeedSequence (consumer
  ``random_recall`` of mjgoals.agent.state.CONSUMERS, one grandchild per timestep of the
  agent), never from the learning streams: the floor is measured, not assumed.

Neither recall changes the agent (it runs on a copy).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import ClassVar

import numpy as np

from mjgoals.agent.agent import BAD_INPUT, TRIAL_END, Agent, BodySpec
from mjgoals.agent.state import (
    ACTIVE_STEP,
    NO_GOAL,
    STREAM_EXPLORATION,
    STREAM_RESTART,
    consumer_seed,
)
from mjgoals.agents.base import TrainingBody
from mjgoals.agents.memory import hold_commands
from mjgoals.body import body_from_config
from mjgoals.config import AgentConfig, Config, ConfigError, apply_agent_settings
from mjgoals.task import make_env

__all__ = [
    "AGENT",
    "AGENTS_HERE",
    "IntrinsicGoals",
    "LoopCarry",
    "PaperAgent",
    "RandomAgent",
    "UniformGoals",
    "behaviour_name",
    "paper_agent",
    "trial_on_body",
]

_LEARN_KEYS = ("learn/touch", "learn/collided", "learn/body_steps")


def behaviour_name(cfg: Config) -> str:
    """Which of the three agents ``cfg`` runs, from the settings that make them differ:
    ``"random"`` (run.random), ``"uniform-goals"`` (goal_selector.rule uniform) or
    ``"intrinsic-goals"``."""
    if cfg.run.random:
        return "random"
    return "uniform-goals" if cfg.goal_selector.rule == "uniform" else "intrinsic-goals"


@dataclasses.dataclass
class LoopCarry:
    """What the trial loop carries from one timestep to the next besides the agent and the
    body: the last body step's touch (n_sensors,) and its self-collision flag."""

    touch: np.ndarray
    collided: bool = False


def trial_on_body(
    agent: Agent,
    body: TrainingBody,
    left: int,
    carry: LoopCarry,
    *,
    on_active: Callable[[np.ndarray], None] | None = None,
) -> int:
    """At most ``left`` timesteps of the trial loop (docs/model.md) on ``body``, stopping after
    a TRIAL_END (or BAD_INPUT): one agent timestep on ``carry``'s touch and flag and the
    body's posture, then, unless the trial ended, one body step to the agent's action
    (``body.step``, which counts the step and its coverage; ValueError unless the action is 6
    finite numbers), its touch into ``carry.touch``, and its self-collision test into
    ``carry.collided``; ``on_active(touch)`` after each ACTIVE_STEP's body step. Returns the
    last code (-1 if ``left`` is 0). The Python form of the compiled loop
    (mjgoals.run.fastloop.trial_loop): same calls, same order."""
    step, action = agent.stepper, agent.action
    code = -1
    for _ in range(left):
        code = step(carry.touch, body.posture, carry.collided)
        if code >= TRIAL_END:
            break
        carry.touch = body.step(action)
        carry.collided = body.self_collision()
        if on_active is not None and code == ACTIVE_STEP:
            on_active(carry.touch)
    return code


class PaperAgent:
    """One of the paper's agents behind :class:`mjgoals.agents.base.BodyAgent`.

    ``agent`` is the wrapped :class:`Agent` (its state is the learning state); ``cfg`` the
    run's config; ``seed`` the run's root SeedSequence (the random agent's recall streams
    are spawned from it). Build with :meth:`create`, or :meth:`around` for an existing Agent.
    """

    name: ClassVar[str] = "intrinsic-goals"

    def __init__(self, cfg: Config, agent: Agent, seed: np.random.SeedSequence) -> None:
        if behaviour_name(cfg) != self.name:
            raise ConfigError(
                f"the {self.name} agent cannot run a config of the {behaviour_name(cfg)} agent "
                "(run.random / goal_selector.rule)"
            )
        self.cfg = cfg
        self.agent = agent
        self.seed = seed
        self.spec = agent.body
        self._touch = np.zeros(agent.body.n_sensors)
        self._collided = False
        self._body_steps = 0
        self._env = None  # private environment of the recalls (made on first use)
        self._collision = None
        self._cache: dict[int, np.ndarray] = {}
        self._cache_key: tuple | None = None
        self._matches: tuple[tuple, np.ndarray, np.ndarray] | None = None  # nearest-match
        self._loads = 0  # bumped by load_state_dict (invalidates the recall cache)

    # -- construction --------------------------------------------------------------------
    @classmethod
    def create(cls, cfg: Config, spec: BodySpec, seed: np.random.SeedSequence) -> PaperAgent:
        """A new agent for ``spec``. ``cfg`` gets the settings this agent implies
        (mjgoals.config.AGENT_SETTINGS; a contradicting setting is a ConfigError)."""
        if cfg.agent.name != cls.name:
            cfg = apply_agent_settings(dataclasses.replace(cfg, agent=AgentConfig(name=cls.name)))
        return cls(cfg, Agent(cfg, seed, spec), seed)

    @classmethod
    def around(cls, cfg: Config, agent: Agent, seed: np.random.SeedSequence) -> PaperAgent:
        """The interface around an existing ``agent`` (the paper runner's), not copied."""
        return cls(cfg, agent, seed)

    # -- learning ------------------------------------------------------------------------
    @property
    def timestep(self) -> int:
        """Body steps learnt from through :meth:`learn`."""
        return self._body_steps

    def learn(self, body: TrainingBody, timesteps: int) -> None:
        """Exactly ``timesteps`` calls of ``body.step``, through :func:`trial_on_body` (the
        runner's loop order); at a trial end the body goes back to rest
        (``body.trial_reset = "rest"``; the reset is not a timestep)."""
        n = int(timesteps)
        if n < 0:
            raise ValueError(f"timesteps must be >= 0, got {timesteps}")
        agent = self.agent
        rest = self.cfg.body.trial_reset == "rest"
        carry = LoopCarry(self._touch, self._collided)
        agent.check_inputs(carry.touch, body.posture)
        start = body.timestep
        try:
            while body.timestep - start < n:
                code = trial_on_body(agent, body, n - (body.timestep - start), carry)
                if code == BAD_INPUT:
                    raise ValueError("the body's touch or posture does not fit the agent")
                if code == TRIAL_END:
                    carry.collided = False  # a trial starts at rest
                    if rest:
                        body.reset()  # the touch there is not observed (no body step)
        finally:
            self._touch, self._collided = carry.touch, bool(carry.collided)
            self._body_steps += body.timestep - start

    # -- recall --------------------------------------------------------------------------
    def _check_recall(self, target_touch, max_steps) -> tuple[np.ndarray, int]:
        t = np.asarray(target_touch, dtype=np.float64)
        n = self.spec.n_sensors
        if t.shape != (n,) or not np.isfinite(t).all():
            raise ValueError(f"target_touch must be {n} finite numbers, got shape {t.shape}")
        k = int(max_steps)
        if k < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps}")
        return t, k

    def _private_env(self):
        if self._env is None:
            self._env = make_env(self.cfg)
            if self.cfg.motor_controller.collision_restart:
                self._collision = body_from_config(self.cfg).self_collision(self._env.physics)
        return self._env

    def _cached(self, max_steps: int) -> dict[int, np.ndarray]:
        key = (self.agent.timestep, self._loads, max_steps)
        if key != self._cache_key:
            self._cache, self._cache_key = {}, key
        return self._cache

    def match_memory(self) -> tuple[np.ndarray, np.ndarray]:
        """The goal memory of the rule ``nearest-match``: (goals (m,) int64, the discovered goals
        with a remembered posture; match touch (m, n_sensors), the touch the body senses at each
        one's remembered posture (clipped to the joint limits), on the private environment).
        Cached until the agent learns or is loaded again."""
        key = (self.agent.timestep, self._loads)
        if self._matches is None or self._matches[0] != key:
            goals = np.flatnonzero(self.agent.has_target & self.agent.discovered).astype(np.int64)
            postures = self.agent.target_postures()
            env = self._private_env()
            touch = np.zeros((len(goals), self.spec.n_sensors))
            for i, g in enumerate(goals):
                env.physics.set_posture(np.clip(postures[g], self.spec.lower, self.spec.upper))
                touch[i] = env.task.observe_touch(env.physics)
            self._matches = (key, goals, touch)
        return self._matches[1], self._matches[2]

    def nearest_match_goal(self, target_touch: np.ndarray) -> int:
        """The goal the rule ``nearest-match`` recalls for ``target_touch`` (n_sensors,): the
        one whose match touch (:meth:`match_memory`) has the highest cosine with the target
        (the lowest goal index among ties); -1 if no goal has a posture, the target is zero or
        no match touch is felt anywhere."""
        target, _ = self._check_recall(target_touch, 1)
        goals, touch = self.match_memory()
        norm = np.linalg.norm(touch, axis=1) * np.linalg.norm(target)
        if not (norm > 0).any():
            return -1
        cos = np.where(norm > 0, touch @ target / np.where(norm > 0, norm, 1.0), -np.inf)
        return int(goals[int(np.argmax(cos))])

    def recall(self, target_touch: np.ndarray, *, max_steps: int) -> np.ndarray:
        """(T, J) joint angles [rad], 1 <= T <= max_steps, for ``target_touch`` (n_sensors,),
        under ``recall.rule``: ``som-winner``, the recalled skill of the goal that wins on the
        target; ``nearest-match``, the remembered posture of the goal whose match touch is
        nearest the target, held (module docstring)."""
        target, k = self._check_recall(target_touch, max_steps)
        if self.cfg.recall.rule == "nearest-match":
            goal = self.nearest_match_goal(target)
            if goal < 0:
                return self.spec.rest[None, :].copy()
            posture = np.clip(self.agent.target_postures()[goal], self.spec.lower, self.spec.upper)
            r = self.cfg.recall
            return hold_commands(
                posture, rest=self.spec.rest, pace=r.pace, settle=r.settle, max_steps=k
            )
        goal = self.agent.goal_for_touch(target)
        if goal < 0:
            return self.spec.rest[None, :].copy()
        cache = self._cached(k)
        if goal not in cache:
            r = self.agent.recall(goal, self._private_env(), max_steps=k)
            angles = r.joint_angles[1:]  # row 0: the rest posture before the skill
            cache[goal] = angles if len(angles) else r.joint_angles[:1]
        return cache[goal].copy()

    # -- checkpoints ---------------------------------------------------------------------
    def state_dict(self) -> dict:
        """The wrapped agent's :meth:`Agent.state_dict` plus the learning loop's carry-over
        (``learn/touch`` (n_sensors,), ``learn/collided``, ``learn/body_steps``)."""
        d: dict = dict(self.agent.state_dict())
        d["learn/touch"] = self._touch.copy()
        d["learn/collided"] = bool(self._collided)
        d["learn/body_steps"] = int(self._body_steps)
        return d

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict` output (ValueError naming a bad or missing key)."""
        missing = [k for k in _LEARN_KEYS if k not in state]
        if missing:
            raise ValueError(f"agent state: missing key {missing[0]!r}")
        touch = np.asarray(state["learn/touch"], dtype=np.float64)
        if touch.shape != (self.spec.n_sensors,) or not np.isfinite(touch).all():
            raise ValueError(f"agent state: 'learn/touch' has shape {touch.shape}")
        steps = state["learn/body_steps"]
        steps = int(np.asarray(steps)) if np.ndim(steps) == 0 else -1
        if steps < 0:
            raise ValueError("agent state: 'learn/body_steps' must be an integer >= 0")
        self.agent.load_state_dict({k: v for k, v in state.items() if k not in _LEARN_KEYS})
        self._touch = np.ascontiguousarray(touch.copy())
        self._collided = bool(np.asarray(state["learn/collided"]))
        self._body_steps = steps
        self._loads += 1


class IntrinsicGoals(PaperAgent):
    """The paper's agent (softmax goal selection over competence improvement, eq. 7)."""

    name: ClassVar[str] = "intrinsic-goals"


class UniformGoals(PaperAgent):
    """The paper's agent with goals drawn uniformly among the discovered ones."""

    name: ClassVar[str] = "uniform-goals"


class RandomAgent(PaperAgent):
    """Random exploration, no learning; its recall is one trial of that exploration."""

    name: ClassVar[str] = "random"

    def recall(self, target_touch: np.ndarray, *, max_steps: int) -> np.ndarray:
        """(max_steps, J) joint angles [rad]: the first ``max_steps`` commands (clipped to the
        joint limits, as the body clips them) of a trial of random exploration from rest;
        the same for every target at one timestep (module docstring)."""
        _, k = self._check_recall(target_touch, max_steps)
        cache = self._cached(k)
        if 0 not in cache:
            cache[0] = self._explore(k)
        return cache[0].copy()

    def _explore(self, k: int) -> np.ndarray:
        env = self._private_env()
        probe = self.agent.probe()
        p, s = probe.params[0], probe.state[0]
        p["goal_window"] = k + 1  # goal_window - 1 commands, then the trial ends
        s["forced"], s["learning"], s["exploration"] = NO_GOAL, 0, 1
        s["reset_count"] = s["active_count"] = s["goal_chosen"] = s["body_stepped"] = 0
        for name in ("pot", "a", "z", "noise", "image_prev", "delta", "delta_prev", "o"):
            s[name] = 0.0
        root = consumer_seed(self.seed, "random_recall")
        grand = np.random.SeedSequence(
            root.entropy, spawn_key=(*root.spawn_key, self.agent.timestep)
        )
        keys = grand.generate_state(2, np.uint64)
        s["rng_key"][STREAM_EXPLORATION], s["rng_key"][STREAM_RESTART] = keys[0], keys[1]
        s["rng_counter"][STREAM_EXPLORATION] = s["rng_counter"][STREAM_RESTART] = 0
        obs = env.reset().observation
        touch = np.ascontiguousarray(obs["touch"], dtype=np.float64)
        posture = np.ascontiguousarray(obs["joint_angles"], dtype=np.float64)
        collided = False
        commands = []
        while True:
            code = probe.step(touch, posture, collided)
            if code == TRIAL_END:
                break
            action = np.clip(probe.action, self.spec.lower, self.spec.upper)
            if code == ACTIVE_STEP:
                commands.append(action)
            obs = env.step(action).observation
            touch = np.ascontiguousarray(obs["touch"], dtype=np.float64)
            posture = np.ascontiguousarray(obs["joint_angles"], dtype=np.float64)
            collided = self._collision() if self._collision is not None else False
        return np.array(commands[:k]).reshape(-1, self.spec.n_joints)


AGENTS_HERE: dict[str, type[PaperAgent]] = {
    "intrinsic-goals": IntrinsicGoals,
    "uniform-goals": UniformGoals,
    "random": RandomAgent,
}
"""agent.name -> class, for the three agents of this module (mjgoals.agents.agent_class)."""


def paper_agent(cfg: Config, agent: Agent, seed: np.random.SeedSequence) -> PaperAgent:
    """The interface of the agent ``cfg`` runs (:func:`behaviour_name`) around ``agent``."""
    return AGENTS_HERE[behaviour_name(cfg)].around(cfg, agent, seed)


AGENT = IntrinsicGoals
