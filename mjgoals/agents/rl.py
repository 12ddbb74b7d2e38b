"""The ``rl`` agent: model-free, intrinsically motivated reinforcement learning (docs/agents.md).

The paper (§1) names model-free RL driven by an intrinsic reward as an alternative to its
intrinsic goals. This agent is that alternative, built from a standard library:

* **Learner**: stable-baselines3's PPO (its ``ActorCriticPolicy``, ``RolloutBuffer`` with GAE
  and ``PPO.train``, the clipped-surrogate update with Adam), on :class:`TouchNoveltyEnv`, a
  ``gymnasium.Env`` whose ``step`` is one :meth:`TrainingBody.step` (so the run counts every
  step and its coverage).
* **Reward**: count-based novelty on touch. A touched step's cell is the set of sensors whose
  activation is at least half the step's peak activation (``rl.novelty = "pattern"``; or only
  the peak sensor, ``"peak"``); the reward is ``1 / sqrt(N(cell))``, N counting this visit
  too, and 0 on steps without touch.
* **Observation**: the joint angles scaled to [-1, 1] over the joint ranges, then
  ``tanh(touch)`` (in [0, 1) whatever the touch model's scale), float32.
* **Action**: ``Box(-1, 1, (n_joints,))``, -1 / +1 = each joint's lower / upper limit, like
  ``mjgoals.gym.BodyEnv``: target = lower + (a + 1) / 2 * (upper - lower) rad.
* **Episodes**: ``rl.episode_steps`` body steps (100, the paper's trial window), each from the
  rest posture; the time limit is a truncation (bootstrapped with the value, as SB3 does).
* **Recall**: the policy is not goal-conditioned and does not perform the recall. The benchmark
  asks the agent's touch memory (:class:`mjgoals.agents.memory.TouchMemory`, shared with
  babbling and goal-babbling), filled by the policy's exploration: every touch event (touch,
  reached posture) is remembered unless a remembered touch with the same peak sensor is already
  within cosine ``rl.memory_resolution`` of it; a target is answered with the posture of the
  remembered touch nearest by cosine (rule ``nearest-touch``, over the ``recall.capacity``
  entries kept if > 0), held like the babbling agent's. So this row is a touch memory filled by
  a novelty-seeking PPO policy (docs/agents.md, rl).

The rollout loop is this module's own, not ``PPO.learn``: ``learn(body, n)`` must make exactly
n body steps, and stopping and continuing anywhere must not change learning (the runner splits
learning at benchmark evaluations and checkpoints). ``PPO.learn`` collects whole rollouts and
drops a rollout cut short. So this loop keeps the partial rollout in the SB3 buffer across
calls and runs ``PPO.train`` whenever ``n_steps`` transitions are in. The per-step policy is
evaluated in numpy from the torch weights (copied after each update), because a torch forward
of a batch of one costs ~0.2 ms, more than ten body steps; actions are drawn from the agent's
own generator. Everything runs on the CPU with one torch thread.

Randomness (all from the agent's SeedSequence): torch's weight initialisation; the action noise
(a PCG64 generator); the minibatch order of ``PPO.train`` (SB3 draws it from numpy's global
generator: the agent swaps its own MT19937 state in and out around each update, and does the
same for torch's global generator, so other users of those globals neither perturb nor are
perturbed by the agent).
"""

from __future__ import annotations

import json
import math
from typing import ClassVar

import gymnasium
import numpy as np
import stable_baselines3
import torch
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec
from stable_baselines3.common.logger import Logger

from mjgoals.agents.base import BodySpec, TrainingBody
from mjgoals.agents.memory import TouchMemory
from mjgoals.config import Config

__all__ = [
    "AGENT",
    "RlAgent",
    "TouchMemory",
    "TouchNovelty",
    "TouchNoveltyEnv",
    "make_touch_novelty_env",
]

NOVELTY_CELLS = ("pattern", "peak")
PATTERN_FRACTION = 0.5
"""A sensor is in a touch's ``pattern`` cell when its activation is >= this x the peak's."""


class TouchNovelty:
    """Visit counts of touch cells and the count-based novelty reward ``1 / sqrt(N(cell))``.

    ``cell`` is ``"pattern"`` (the sensors with activation >= half the peak: one contact is 1-3
    neighbouring sensors, two contacts are two groups, so a cell is about one place, or pair
    of places, on the body) or ``"peak"`` (the peak sensor alone). Cells are kept as packed
    bit masks over the sensors (exact, any number of sensors).
    """

    def __init__(self, n_sensors: int, *, cell: str = "pattern") -> None:
        if cell not in NOVELTY_CELLS:
            raise ValueError(f"unknown novelty cell {cell!r}; expected one of {NOVELTY_CELLS}")
        self.n_sensors, self.cell = int(n_sensors), cell
        self.counts: dict[bytes, int] = {}

    def key(self, touch: np.ndarray) -> bytes:
        """The cell of a (n_sensors,) touch with some activation > 0."""
        if self.cell == "peak":
            mask = np.zeros(self.n_sensors, dtype=bool)
            mask[int(np.argmax(touch))] = True
        else:
            mask = touch >= PATTERN_FRACTION * float(touch.max())
        return np.packbits(mask).tobytes()

    def reward(self, touch: np.ndarray) -> float:
        """Count this step's touch and return its reward: 1/sqrt(N) if touched, else 0."""
        if not touch.any():
            return 0.0
        k = self.key(touch)
        n = self.counts.get(k, 0) + 1
        self.counts[k] = n
        return 1.0 / math.sqrt(n)

    def state_dict(self) -> dict:
        nb = (self.n_sensors + 7) // 8
        keys = np.frombuffer(b"".join(self.counts), dtype=np.uint8).reshape(-1, nb)
        return {"keys": keys.copy(), "counts": np.array(list(self.counts.values()), np.int64)}

    def load_state_dict(self, keys: np.ndarray, counts: np.ndarray) -> None:
        nb = (self.n_sensors + 7) // 8
        keys = np.asarray(keys, dtype=np.uint8).reshape(-1, nb)
        counts = np.asarray(counts, dtype=np.int64).ravel()
        if keys.shape[0] != counts.shape[0] or (counts < 1).any():
            raise ValueError("novelty state: keys and counts do not match")
        self.counts = {k.tobytes(): int(c) for k, c in zip(keys, counts, strict=True)}


class TouchNoveltyEnv(gymnasium.Env):
    """The training body as a Gymnasium environment with a count-based touch-novelty reward.

    * observation: (n_joints + n_sensors,) float32 in [-1, 1]: joint angles scaled over the
      joint ranges (clipped), then tanh(touch);
    * action: ``Box(-1, 1, (n_joints,), float32)``, normalised joint targets (see
      :meth:`to_joint_targets`);
    * reward: :meth:`TouchNovelty.reward` of the step's touch;
    * episodes: from the rest posture, truncated after ``episode_steps`` steps; never
      terminated. ``info`` has the step's ``touch`` (n_sensors,) and ``posture`` (n_joints,).

    The reward depends on the history (a cell pays less each visit), so the same state and
    action do not pay the same twice: ``spec.nondeterministic`` is True (Gymnasium's flag for
    that). ``body`` is attached with :meth:`attach` (a :class:`TrainingBody`, or anything with
    its ``spec``, ``reset``, ``step`` and ``posture``).
    """

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(self, spec: BodySpec, novelty: TouchNovelty, *, episode_steps: int) -> None:
        if episode_steps < 2:
            raise ValueError(f"episode_steps must be >= 2, got {episode_steps}")
        self.body_spec, self.novelty, self.episode_steps = spec, novelty, int(episode_steps)
        self.body: TrainingBody | None = None
        self._lo, self._half = spec.lower.copy(), (spec.upper - spec.lower) / 2.0
        nj, ns = spec.n_joints, spec.n_sensors
        self.action_space = spaces.Box(-1.0, 1.0, shape=(nj,), dtype=np.float32)
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(nj + ns,), dtype=np.float32)
        self.spec = EnvSpec(
            "mjgoals/TouchNovelty-v0",
            entry_point=make_touch_novelty_env,
            nondeterministic=True,
            max_episode_steps=episode_steps,
            kwargs={
                "body_spec": spec,
                "novelty_cell": novelty.cell,
                "episode_steps": int(episode_steps),
            },
        )
        self._t = 0

    def attach(self, body) -> None:
        """Learn on ``body`` from now on (its spec must be this env's)."""
        s = body.spec
        if s.n_sensors != self.body_spec.n_sensors or s.n_joints != self.body_spec.n_joints:
            raise ValueError(
                f"the body has {s.n_joints} joints / {s.n_sensors} sensors, the agent was "
                f"made for {self.body_spec.n_joints} / {self.body_spec.n_sensors}"
            )
        self.body = body

    def to_joint_targets(self, action) -> np.ndarray:
        """Normalised action (n_joints,) -> float64 joint targets [rad] (clipped to [-1, 1])."""
        a = np.asarray(action, dtype=np.float64).ravel()
        if a.shape != self._lo.shape or not np.isfinite(a).all():
            raise ValueError(f"action must be {self._lo.size} finite numbers, got {a.tolist()}")
        return self._lo + (np.minimum(np.maximum(a, -1.0), 1.0) + 1.0) * self._half

    def observation(self, posture: np.ndarray, touch: np.ndarray) -> np.ndarray:
        """(n_joints + n_sensors,) float32 of a posture [rad] and a touch."""
        nj = self._lo.shape[0]
        out = np.empty(nj + touch.shape[0], dtype=np.float32)
        out[:nj] = np.minimum(np.maximum((posture - self._lo) / self._half - 1.0, -1.0), 1.0)
        out[nj:] = np.tanh(touch)
        return out

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self.body is None:
            raise RuntimeError("TouchNoveltyEnv.reset before attach(body)")
        touch = self.body.reset()
        self._t = 0
        return self.observation(self.body.posture, touch), {}

    def step(self, action):
        if self.body is None:
            raise RuntimeError("TouchNoveltyEnv.step before attach(body)")
        touch = self.body.step(self.to_joint_targets(action))
        posture = self.body.posture
        self._t += 1
        reward = self.novelty.reward(touch)
        truncated = self._t >= self.episode_steps
        info = {"touch": touch, "posture": posture}
        return self.observation(posture, touch), reward, False, truncated, info


def make_touch_novelty_env(
    *, body_spec: BodySpec, novelty_cell: str = "pattern", episode_steps: int = 100
) -> TouchNoveltyEnv:
    """A :class:`TouchNoveltyEnv` with fresh visit counts and no body attached yet (the
    ``entry_point`` of its ``spec``)."""
    novelty = TouchNovelty(body_spec.n_sensors, cell=novelty_cell)
    return TouchNoveltyEnv(body_spec, novelty, episode_steps=episode_steps)


def _sequential_layers(seq: torch.nn.Sequential) -> list[tuple[np.ndarray, np.ndarray]]:
    """(W.T, b) float32 of every Linear of a Linear/Tanh MLP (SB3's default for PPO)."""
    out = []
    for m in seq:
        if isinstance(m, torch.nn.Linear):
            out.append((m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy()))
        elif not isinstance(m, torch.nn.Tanh):
            raise TypeError(f"unsupported layer {type(m).__name__} in the policy network")
    return out


def _block_diag(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.zeros((a.shape[0] + b.shape[0], a.shape[1] + b.shape[1]), dtype=a.dtype)
    out[: a.shape[0], : a.shape[1]] = a
    out[a.shape[0] :, a.shape[1] :] = b
    return out


class RlAgent:
    """PPO on a count-based touch-novelty reward, with a touch -> posture memory for recall.

    See the module docstring; settings are ``cfg.rl`` (mjgoals/config.py, ``[rl]``).
    """

    name: ClassVar[str] = "rl"

    def __init__(self, cfg: Config, spec: BodySpec, seed: np.random.SeedSequence) -> None:
        torch.set_num_threads(1)
        r = cfg.rl
        self.cfg, self.spec, self.settings = cfg, spec, r
        s_torch, s_noise, s_batch = seed.spawn(3)
        self.novelty = TouchNovelty(spec.n_sensors, cell=r.novelty)
        self.memory = TouchMemory(spec.n_sensors, spec.rest, resolution=r.memory_resolution)
        self.recall_capacity = int(cfg.recall.capacity)
        self.recall_seed = int(cfg.recall.capacity_seed)
        self.env = TouchNoveltyEnv(spec, self.novelty, episode_steps=r.episode_steps)
        arch = [r.net_width] * r.net_depth
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(s_torch.generate_state(1, np.uint64)[0] >> np.uint64(1)))
            self.model = stable_baselines3.PPO(
                "MlpPolicy",
                self.env,
                learning_rate=r.learning_rate,
                n_steps=r.n_steps,
                batch_size=r.batch_size,
                n_epochs=r.n_epochs,
                gamma=r.gamma,
                gae_lambda=r.gae_lambda,
                clip_range=r.clip_range,
                ent_coef=r.ent_coef,
                policy_kwargs={
                    "net_arch": {"pi": arch, "vf": arch},
                    "log_std_init": r.log_std_init,
                },
                device="cpu",
                seed=None,
                verbose=0,
            )
            self._torch_rng = torch.get_rng_state().numpy().copy()
        self.model.set_logger(Logger(folder=None, output_formats=[]))
        self.model._current_progress_remaining = 1.0  # constant schedules
        self._noise = np.random.Generator(np.random.PCG64(s_noise))
        self._batch_rng = np.random.RandomState(np.random.MT19937(s_batch)).get_state()
        self.timestep = 0
        self.updates = 0
        self._obs = self.env.observation(spec.rest, np.zeros(spec.n_sensors))
        self._posture = spec.rest.copy()  # the body posture the episode left off at
        self._need_reset = True  # the next step starts an episode from rest
        self._episode_start = True
        self._sync_weights()

    @classmethod
    def create(cls, cfg: Config, spec: BodySpec, seed: np.random.SeedSequence) -> RlAgent:
        return cls(cfg, spec, seed)

    @property
    def memory_size(self) -> int:
        """Touch events in the recall memory."""
        return len(self.memory)

    # ------------------------------------------------------------------ the policy in numpy
    def _sync_weights(self) -> None:
        p = self.model.policy
        pi = _sequential_layers(p.mlp_extractor.policy_net)
        vf = _sequential_layers(p.mlp_extractor.value_net)
        if len(pi) != len(vf) or not pi:
            raise ValueError("the policy and value networks need the same number of layers")
        # both networks side by side, one matmul per layer: [policy | value] hidden units;
        # the heads give (n_joints action means, 1 value)
        layers = [(np.concatenate([pi[0][0], vf[0][0]], axis=1), np.r_[pi[0][1], vf[0][1]])]
        for (wp, bp), (wv, bv) in zip(pi[1:], vf[1:], strict=True):
            layers.append((_block_diag(wp, wv), np.r_[bp, bv]))
        head_w = _block_diag(
            p.action_net.weight.detach().numpy().T, p.value_net.weight.detach().numpy().T
        )
        head_b = np.r_[p.action_net.bias.detach().numpy(), p.value_net.bias.detach().numpy()]
        self._layers, self._head = layers, (head_w, head_b)
        self._log_std = p.log_std.detach().numpy().copy()
        self._std = np.exp(self._log_std)
        # log N(a; mu, std) = -|noise|^2/2 - sum(log std) - n/2 log(2 pi), noise = (a-mu)/std
        self._logp_const = float(
            -self._log_std.sum() - 0.5 * self._log_std.size * np.log(2 * np.pi)
        )

    def _forward(self, obs: np.ndarray) -> tuple[np.ndarray, float]:
        """(action mean (n_joints,), value) of a (n_obs,) float32 observation."""
        x = obs
        for w, b in self._layers:
            x = np.tanh(x @ w + b)
        out = x @ self._head[0] + self._head[1]
        return out[:-1], float(out[-1])

    def _value(self, obs: np.ndarray) -> float:
        return self._forward(obs)[1]

    def act(self, obs: np.ndarray, *, deterministic: bool = False):
        """(action (n_joints,) float32 unclipped, value, log-prob) of the current policy at a
        (n_obs,) observation; ``deterministic`` gives the mean action (no draw)."""
        mu, value = self._forward(obs)
        if deterministic:
            return mu.astype(np.float32), value, 0.0
        noise = self._noise.standard_normal(mu.shape[0])
        action = (mu + self._std * noise).astype(np.float32)
        logp = self._logp_const - 0.5 * float(noise @ noise)
        return action, value, logp

    # ------------------------------------------------------------------ learning
    def learn(self, body: TrainingBody, timesteps: int) -> None:
        """Exactly ``timesteps`` calls of ``body.step``: PPO rollouts, an update every
        ``rl.n_steps`` transitions (a rollout may span calls). If ``body`` is not where the
        agent's episode left off (e.g. a fresh body after a resume), a new episode starts."""
        if isinstance(timesteps, bool) or int(timesteps) != timesteps or timesteps < 0:
            raise ValueError(f"timesteps must be an integer >= 0, got {timesteps!r}")
        torch.set_num_threads(1)
        env, buf, gamma = self.env, self.model.rollout_buffer, self.settings.gamma
        env.attach(body)
        if not self._need_reset and not np.array_equal(body.posture, self._posture):
            self._truncate()
        for _ in range(int(timesteps)):
            if self._need_reset:
                self._obs, _ = env.reset()
                self._need_reset, self._episode_start = False, True
            obs = self._obs
            action, value, logp = self.act(obs)
            new_obs, reward, _, truncated, info = env.step(
                np.minimum(np.maximum(action, -1.0), 1.0)
            )
            touch = info["touch"]
            if touch.any():
                self.memory.add(touch, info["posture"])
            if truncated:  # time limit: bootstrap with the value of the last state (as SB3)
                reward += gamma * self._value(new_obs)
            i = buf.pos
            buf.observations[i, 0] = obs
            buf.actions[i, 0] = action
            buf.rewards[i, 0] = reward
            buf.episode_starts[i, 0] = self._episode_start
            buf.values[i, 0] = value
            buf.log_probs[i, 0] = logp
            buf.pos += 1
            self._obs, self._posture, self._episode_start = new_obs, info["posture"], False
            self._need_reset = truncated
            self.timestep += 1
            if buf.pos == buf.buffer_size:
                self._update(done=truncated)

    def _truncate(self) -> None:
        """End the current episode where it is (bootstrapped like a time limit)."""
        buf = self.model.rollout_buffer
        if buf.pos > 0:
            buf.rewards[buf.pos - 1, 0] += self.settings.gamma * self._value(self._obs)
        self._need_reset = True

    def _update(self, *, done: bool) -> None:
        """GAE on the full buffer, PPO.train, fresh numpy weights, empty buffer."""
        buf = self.model.rollout_buffer
        buf.full = True
        last = torch.as_tensor([[self._value(self._obs)]], dtype=torch.float32)
        buf.compute_returns_and_advantage(last_values=last, dones=np.array([done]))
        outer = np.random.get_state()
        np.random.set_state(self._batch_rng)
        try:
            with torch.random.fork_rng(devices=[]):
                torch.set_rng_state(torch.from_numpy(self._torch_rng.copy()))
                self.model.train()
                self._torch_rng = torch.get_rng_state().numpy().copy()
            self._batch_rng = np.random.get_state()
        finally:
            np.random.set_state(outer)
        self.model.policy.set_training_mode(False)
        self.updates += 1
        buf.reset()
        self._sync_weights()

    # ------------------------------------------------------------------ recall
    def recall(self, target_touch: np.ndarray, *, max_steps: int) -> np.ndarray:
        """(T, n_joints) rad: the posture of the remembered touch nearest ``target_touch``
        (n_sensors,) by cosine (among the ``recall.capacity`` entries kept, if > 0), repeated
        T = min(max_steps, ceil(max joint distance from rest / rl.recall_pace) +
        rl.recall_settle) times; the rest posture once if nothing is remembered or the target
        is all zero. The policy takes no part. Changes nothing."""
        return self.memory.recall(
            target_touch,
            max_steps=max_steps,
            pace=self.settings.recall_pace,
            settle=self.settings.recall_settle,
            capacity=self.recall_capacity,
            seed=self.recall_seed,
        )

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict:
        """Data only: policy parameters, Adam state, the partial rollout, the episode in
        progress, novelty counts, memory, and the three generators' states."""
        d: dict = {"timestep": int(self.timestep), "updates": int(self.updates)}
        policy = self.model.policy
        for k, v in policy.state_dict().items():
            d[f"policy.{k}"] = v.detach().numpy().copy()
        opt = policy.optimizer.state_dict()
        for i, st in opt["state"].items():
            for k, v in st.items():
                d[f"adam.{i}.{k}"] = v.detach().numpy().copy()
        buf = self.model.rollout_buffer
        d["rollout.pos"] = int(buf.pos)
        for k in ("observations", "actions", "rewards", "episode_starts", "values", "log_probs"):
            d[f"rollout.{k}"] = getattr(buf, k)[: buf.pos].copy()
        d["episode.obs"] = self._obs.copy()
        d["episode.posture"] = np.asarray(self._posture, dtype=np.float64).copy()
        d["episode.need_reset"] = bool(self._need_reset)
        d["episode.start"] = bool(self._episode_start)
        d["episode.t"] = int(self.env._t)
        nov = self.novelty.state_dict()
        d["novelty.keys"], d["novelty.counts"] = nov["keys"], nov["counts"]
        d["memory.touch"] = self.memory.touch.copy()  # float32 unit touches
        d["memory.posture"] = self.memory.posture.copy()
        d["rng.noise"] = json.dumps(self._noise.bit_generator.state)
        name, key, pos, has_gauss, gauss = self._batch_rng
        d["rng.batch.key"] = np.asarray(key, dtype=np.uint32).copy()
        d["rng.batch.pos"], d["rng.batch.has_gauss"] = int(pos), int(has_gauss)
        d["rng.batch.gauss"] = float(gauss)
        d["rng.torch"] = self._torch_rng.copy()
        return d

    def load_state_dict(self, state: dict) -> None:
        """Continue from :meth:`state_dict`'s data (a ValueError naming a missing or bad key).

        Learning continues identically if the body is where the agent's episode left off (in
        the same process, or after a resume whose checkpoint fell on an episode boundary);
        otherwise the episode in progress ends there and a new one starts from rest."""
        try:
            policy = self.model.policy
            params = {
                k: torch.as_tensor(np.asarray(state[f"policy.{k}"])) for k in policy.state_dict()
            }
            policy.load_state_dict(params)
            opt = policy.optimizer.state_dict()
            opt["state"] = {}
            for i, _ in enumerate(policy.parameters()):
                keys = [k for k in state if k.startswith(f"adam.{i}.")]
                if keys:
                    opt["state"][i] = {
                        k.split(".", 2)[2]: torch.as_tensor(np.array(state[k])) for k in keys
                    }
            policy.optimizer.load_state_dict(opt)
            buf = self.model.rollout_buffer
            buf.reset()
            pos = int(state["rollout.pos"])
            if not 0 <= pos < buf.buffer_size:
                raise ValueError(f"rollout.pos = {pos} is out of range")
            for k in ("observations", "actions", "rewards", "episode_starts", "values"):
                getattr(buf, k)[:pos] = np.asarray(state[f"rollout.{k}"])
            buf.log_probs[:pos] = np.asarray(state["rollout.log_probs"])
            buf.pos = pos
            self._obs = np.asarray(state["episode.obs"], dtype=np.float32).copy()
            self._posture = np.asarray(state["episode.posture"], dtype=np.float64).copy()
            self._need_reset = bool(state["episode.need_reset"])
            self._episode_start = bool(state["episode.start"])
            self.env._t = int(state["episode.t"])
            self.novelty.load_state_dict(state["novelty.keys"], state["novelty.counts"])
            self.memory.load(state["memory.touch"], state["memory.posture"])
            self._noise.bit_generator.state = json.loads(str(state["rng.noise"]))
            self._batch_rng = (
                "MT19937",
                np.asarray(state["rng.batch.key"], dtype=np.uint32).copy(),
                int(state["rng.batch.pos"]),
                int(state["rng.batch.has_gauss"]),
                float(state["rng.batch.gauss"]),
            )
            self._torch_rng = np.asarray(state["rng.torch"], dtype=np.uint8).copy()
            self.timestep = int(state["timestep"])
            self.updates = int(state["updates"])
            self.model.num_timesteps = self.timestep
        except KeyError as exc:
            raise ValueError(f"rl agent state: missing {exc.args[0]!r}") from None
        except (TypeError, RuntimeError) as exc:
            raise ValueError(f"rl agent state: {str(exc).splitlines()[0]}") from None
        self._sync_weights()


AGENT = RlAgent
