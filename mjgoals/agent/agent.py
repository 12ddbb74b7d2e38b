"""The intrinsic-goal agent: the four components wired into one timestep of the trial loop.

One call of :meth:`Agent.step` is one timestep of the trial loop (``docs/model.md``): a reset
window of ``reset_window`` rest steps, goal selection once per trial, a goal window of at most
``goal_window`` active steps, a goal match ends the trial early. The body is outside: the agent
gets the touch, the joint angles and the self-collision flag of the last body step and returns
the next joint-angle command (or ends the trial, in which case no body step happens that
timestep). Everything the agent knows about the body (sensor count, joint limits, rest posture)
comes from :class:`BodySpec`, usually read from the environment by :meth:`Agent.for_env`.
"""

from __future__ import annotations

import copy
import functools
from dataclasses import dataclass

import numpy as np

from mjgoals.agent.goal_generator import encode_touch, init_goal_generator
from mjgoals.agent.kernel import change_since, trial_step
from mjgoals.agent.motor_controller import MEMO_BYTES, ReservoirMemo, init_motor_controller
from mjgoals.agent.recall import RecallResult, recall
from mjgoals.agent.state import (
    ACTIVE_STEP,
    BAD_INPUT,
    CHOOSE,
    NO_GOAL,
    REST_STEP,
    STREAM_EXPLORATION,
    STREAM_RESTART,
    STREAM_SELECTION,
    TRIAL_END,
    Dims,
    consumer_seed,
    param_dtype,
    state_dtype,
)
from mjgoals.config import Config, choice_code

__all__ = [
    "ACTIVE_STEP",
    "BAD_INPUT",
    "REST_STEP",
    "TRIAL_END",
    "Agent",
    "BodySpec",
    "LastTrial",
    "RecallResult",
    "change_since",
]


@dataclass(frozen=True)
class BodySpec:
    """What the agent needs to know about a body.

    n_sensors: length of the touch vector; lower, upper (J,) joint limits [rad] (lower need not
    be 0); rest (J,) the rest posture [rad] the reset window commands. sensor_map: None, or
    (n_sensors, 2) float64 in [0, 1]^2, where each sensor sits on a 2-D map of the body (the
    touch retina's x and y ranges, docs/bodies.md "The body map"); None: the sensors in index
    order along one retina row (the planar body, whose sensors are in order along its body
    line: the paper's retina, Fig. 13).
    """

    n_sensors: int
    lower: np.ndarray
    upper: np.ndarray
    rest: np.ndarray
    sensor_map: np.ndarray | None = None

    def __post_init__(self) -> None:
        lo = np.asarray(self.lower, dtype=np.float64).ravel()
        hi = np.asarray(self.upper, dtype=np.float64).ravel()
        rest = np.asarray(self.rest, dtype=np.float64).ravel()
        if int(self.n_sensors) < 2:
            raise ValueError(f"the body needs at least 2 touch sensors, got {self.n_sensors}")
        if lo.shape != hi.shape or lo.shape != rest.shape or lo.size == 0:
            raise ValueError(
                f"joint limits and rest posture must have one entry per joint, got "
                f"{lo.shape}, {hi.shape}, {rest.shape}"
            )
        if not (np.isfinite(lo).all() and np.isfinite(hi).all() and (hi > lo).all()):
            raise ValueError("every joint needs finite limits with lower < upper")
        if not (np.isfinite(rest).all() and (rest >= lo).all() and (rest <= hi).all()):
            raise ValueError("the rest posture lies outside the joint limits")
        if self.sensor_map is not None:
            smap = np.array(self.sensor_map, dtype=np.float64)
            if smap.shape != (int(self.n_sensors), 2) or not (
                np.isfinite(smap).all() and (smap >= 0).all() and (smap <= 1).all()
            ):
                raise ValueError(
                    f"the sensor map must be ({int(self.n_sensors)}, 2) numbers in [0, 1], "
                    f"got shape {smap.shape}"
                )
            smap.setflags(write=False)
            object.__setattr__(self, "sensor_map", smap)
        object.__setattr__(self, "n_sensors", int(self.n_sensors))
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        object.__setattr__(self, "rest", rest)

    @property
    def n_joints(self) -> int:
        return int(self.lower.shape[0])

    @classmethod
    def from_env(cls, env) -> BodySpec:
        """From a ``dm_env`` environment: the action spec's bounds are the joint limits, and
        ``env.reset()``'s observation gives the touch vector's length and the rest posture
        (observation keys ``touch`` and ``joint_angles``); the body map is the task's
        ``sensor_map`` if it has one (:class:`mjgoals.task.BodyTask`). Resets ``env``."""
        spec = env.action_spec()
        obs = env.reset().observation
        try:
            touch, angles = obs["touch"], obs["joint_angles"]
        except (KeyError, TypeError):
            raise ValueError(
                "the environment's observation needs 'touch' and 'joint_angles'"
            ) from None
        return cls(
            n_sensors=int(np.asarray(touch).shape[0]),
            lower=np.asarray(spec.minimum, dtype=np.float64) * np.ones(spec.shape),
            upper=np.asarray(spec.maximum, dtype=np.float64) * np.ones(spec.shape),
            rest=np.asarray(angles, dtype=np.float64),
            sensor_map=getattr(getattr(env, "task", None), "sensor_map", None),
        )


@dataclass(frozen=True)
class LastTrial:
    """The trial that ended last: its goal (-1: none), whether it matched, its active steps and
    the timestep of its first reset step."""

    goal: int
    matched: bool
    steps: int
    start: int


class Agent:
    """Goal Generator + Goal Selector + Motor Controller + Predictor, one trial-loop state.

    ``seed`` (int or SeedSequence) seeds one child SeedSequence per random consumer
    (``mjgoals.agent.state.CONSUMERS``): SOM init, reservoir init, readout init, and the
    in-kernel streams of goal selection, exploration frequencies and collision restarts.

    State lives in two one-element record arrays, ``params`` (fixed) and ``state`` (changes);
    their fields are listed in ``mjgoals.agent.state``. Use the readouts below rather than
    the fields. ``memo`` is the reservoir's trajectory memo
    (:class:`mjgoals.agent.motor_controller.ReservoirMemo`), a cache of ``params``.
    """

    def __init__(
        self,
        cfg: Config,
        seed: int | np.random.SeedSequence,
        body: BodySpec,
        *,
        memo_bytes: int = MEMO_BYTES,
    ):
        self.cfg = cfg
        self.memo_bytes = int(memo_bytes)
        self.body = body
        root = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        gg, mc = cfg.goal_generator, cfg.motor_controller
        dims = Dims(
            n_goals=cfg.n_goals,
            rows=gg.retina_rows,
            cols=gg.retina_cols,
            n_sensors=body.n_sensors,
            n_joints=body.n_joints,
            n_units=mc.reservoir_size,
        )
        self.dims = dims
        params = np.zeros(1, dtype=param_dtype(dims))
        state = np.zeros(1, dtype=state_dtype(dims))
        p, s = params[0], state[0]
        # switch codes: the config's CHOICES order (mjgoals.config.choice_code)
        p["input_change"] = choice_code("goal_generator", "input_change", gg.input_change)
        p["learning_rule"] = choice_code("goal_generator", "learning_rule", gg.learning_rule)
        p["noise"] = choice_code("motor_controller", "noise", mc.noise)
        p["mix_weight"] = choice_code("motor_controller", "mix_weight", mc.mix_weight)
        p["target_rate"] = choice_code("motor_controller", "target_rate", mc.target_rate)
        p["posture_memory"] = choice_code("motor_controller", "posture_memory", mc.posture_memory)
        p["discovered_only"] = int(cfg.goal_selector.discovered_only)
        p["temperature"] = cfg.goal_selector.temperature
        p["selector_rule"] = choice_code("goal_selector", "rule", cfg.goal_selector.rule)
        p["goal_window"] = cfg.run.goal_window
        p["reset_window"] = cfg.run.reset_window
        p["predictor_rate"] = cfg.predictor.learning_rate
        p["xi_rate"] = 1.0 / cfg.predictor.tau_xi
        init_goal_generator(
            gg,
            p,
            s,
            n_sensors=body.n_sensors,
            rng=np.random.default_rng(consumer_seed(root, "som_init")),
            sensor_map=body.sensor_map,
        )
        init_motor_controller(
            mc,
            p,
            s,
            n_goals=cfg.n_goals,
            grid_side=gg.grid_side,
            reservoir_rng=np.random.default_rng(consumer_seed(root, "reservoir_init")),
            readout_rng=np.random.default_rng(consumer_seed(root, "readout_init")),
        )
        p["lower"] = body.lower
        p["scale"] = (
            body.upper - body.lower
            if mc.command_scale == "joint_range"
            else np.full(dims.n_joints, np.pi)
        )
        p["rest"] = body.rest
        s["goal"] = -1
        s["ended_goal"] = -1
        s["forced"] = NO_GOAL if cfg.run.random else CHOOSE
        s["learning"] = 0 if cfg.run.random else 1
        s["exploration"] = 1
        for name, stream in (
            ("goal_selection", STREAM_SELECTION),
            ("exploration", STREAM_EXPLORATION),
            ("collision_restart", STREAM_RESTART),
        ):
            s["rng_key"][stream] = consumer_seed(root, name).generate_state(1, np.uint64)[0]
        self.params = params
        self.state = state
        self.memo = self._empty_memo()
        self._bind()

    @classmethod
    def for_env(
        cls, cfg: Config, seed: int | np.random.SeedSequence, env, *, memo_bytes: int = MEMO_BYTES
    ) -> Agent:
        """An agent for the body of ``env`` (see :meth:`BodySpec.from_env`; resets ``env``).
        ``memo_bytes``: the most memory its reservoir memo may take (0: none; results are the
        same bits either way, see :class:`mjgoals.agent.motor_controller.ReservoirMemo`)."""
        return cls(cfg, seed, BodySpec.from_env(env), memo_bytes=memo_bytes)

    # -- views, pickling -------------------------------------------------------------------
    def _empty_memo(self) -> ReservoirMemo:
        # k = active steps - 1 of a trial's reservoir steps: 0 .. goal_window - 2
        steps = max(int(self.cfg.run.goal_window) - 1, 0)
        return ReservoirMemo.empty(
            self.dims.n_goals, self.dims.n_units, steps=steps, max_bytes=self.memo_bytes
        )

    def probe(self) -> Agent:
        """A deep copy that shares this agent's reservoir memo (both have the same fixed
        parameters): for recalls and other throw-away trials that must leave this agent
        unchanged. Changes to the copy's ``params`` other than ``goal_window``, ``rest`` and
        the switch codes outside the reservoir need a memo of their own."""
        other = copy.deepcopy(self)
        other.memo = self.memo
        other._bind()
        return other

    def _bind(self) -> None:
        s = self.state[0]
        #: (J,) rad: the command of the last REST_STEP/ACTIVE_STEP (a view, overwritten)
        self.action = s["action"]
        #: the fast path: ``stepper(touch, posture, collided) -> code`` without input checks.
        #: Check the buffers once with :meth:`check_inputs` before a loop.
        self.stepper = functools.partial(trial_step, self.params, self.state, self.memo)

    def __getstate__(self) -> dict:
        return {
            "cfg": self.cfg,
            "body": self.body,
            "dims": self.dims,
            "memo_bytes": self.memo_bytes,
            "params": self.params,
            "state": self.state,
        }

    def __setstate__(self, d: dict) -> None:
        self.__dict__.update(d)
        self.__dict__.setdefault("memo_bytes", MEMO_BYTES)
        self.memo = self._empty_memo()  # a cache, not pickled
        self._bind()

    # -- stepping --------------------------------------------------------------------------
    def check_inputs(self, touch: np.ndarray, posture: np.ndarray) -> None:
        """ValueError unless touch is (S,) and posture (J,) C-contiguous float64 arrays."""
        for name, arr, n in (
            ("touch", touch, self.dims.n_sensors),
            ("posture", posture, self.dims.n_joints),
        ):
            if not isinstance(arr, np.ndarray) or arr.dtype != np.float64 or arr.shape != (n,):
                got = getattr(arr, "shape", type(arr).__name__)
                raise ValueError(f"{name} must be a float64 array of shape ({n},), got {got}")
            if not arr.flags.c_contiguous:
                raise ValueError(f"{name} must be C-contiguous")

    def step(self, touch: np.ndarray, posture: np.ndarray, collided: bool = False) -> int:
        """One timestep. touch (S,) and posture (J,) rad are the last body step's, collided
        whether it self-collided. Returns REST_STEP or ACTIVE_STEP (then ``self.action`` (J,)
        rad is the next command) or TRIAL_END (no body step)."""
        self.check_inputs(touch, posture)
        return self.stepper(touch, posture, bool(collided))

    # -- readouts --------------------------------------------------------------------------
    @property
    def timestep(self) -> int:
        """Timesteps done."""
        return int(self.state[0]["timestep"])

    @property
    def in_reset_window(self) -> bool:
        """True if the next timestep is a reset-window (rest) step."""
        s = self.state[0]
        return bool(s["reset_count"] < self.params[0]["reset_window"])

    @property
    def goal(self) -> int:
        """The current trial's goal (-1: none or not chosen yet)."""
        return int(self.state[0]["goal"]) if self.state[0]["goal_chosen"] else -1

    @property
    def restarts(self) -> int:
        """Exploration restarts at self-collisions so far."""
        return int(self.state[0]["restarts"])

    def last_trial(self) -> LastTrial:
        """The trial that ended last."""
        s = self.state[0]
        return LastTrial(
            int(s["ended_goal"]),
            bool(s["ended_matched"]),
            int(s["ended_steps"]),
            int(s["trial_start"]),
        )

    @property
    def competence(self) -> np.ndarray:
        """(N,) psi, the predicted probability of matching each goal (a live view)."""
        return self.state[0]["psi"]

    @property
    def competence_before_last_trial(self) -> np.ndarray:
        """(N,) psi before the last ended trial's update (a live view)."""
        return self.state[0]["psi_before"]

    @property
    def improvement(self) -> np.ndarray:
        """(N,) xi, the competence improvement (a live view)."""
        return self.state[0]["xi"]

    @property
    def som_weights(self) -> np.ndarray:
        """(N, rows*cols) SOM prototypes (a live view)."""
        return self.state[0]["W_som"]

    def retina_image(self, touch: np.ndarray) -> np.ndarray:
        """The (rows*cols,) touch retina of a (S,) touch vector (paper Fig. 13), as the goal
        generator encodes it; a one-line ValueError for a touch of the wrong shape."""
        t = np.ascontiguousarray(touch, dtype=np.float64)
        if t.shape != (self.body.n_sensors,) or not np.isfinite(t).all():
            raise ValueError(
                f"touch must be {self.body.n_sensors} finite numbers, got shape {t.shape}"
            )
        p = self.params[0]
        image = np.zeros(self.som_weights.shape[1])
        encode_touch(
            t,
            p["sensor_col_x"],
            p["col_x"],
            p["row_y"],
            p["sensor_row_y"],
            p["retina_sigma_x"],
            p["retina_sigma_y"],
            p["touch_threshold"],
            image,
            np.zeros(p["col_x"].shape[0]),
        )
        return image

    def goal_for_touch(self, touch: np.ndarray) -> int:
        """The goal whose SOM prototype wins on ``touch``'s retina image (paper eq. 4:
        argmax w.x - |w|^2/2 on the normalised image); -1 if the touch is below the retina's
        threshold everywhere."""
        x = self.retina_image(touch)
        n = np.linalg.norm(x)
        if n == 0.0:
            return -1
        W = self.som_weights
        return int(np.argmax(W @ (x / n) - 0.5 * np.einsum("ij,ij->i", W, W)))

    @property
    def readout_weights(self) -> np.ndarray:
        """(J, n) readout weights W_out (a live view)."""
        return self.state[0]["W_out"]

    @property
    def discovered(self) -> np.ndarray:
        """(N,) bool, goals the selector may choose (a copy)."""
        return self.state[0]["discovered"].astype(bool)

    @property
    def has_target(self) -> np.ndarray:
        """(N,) bool, goals with a stored posture (a copy)."""
        return self.state[0]["has_target"].astype(bool)

    @property
    def match_mean(self) -> np.ndarray:
        """(N,) leaky average of each goal's match outcome (a copy)."""
        return self.state[0]["match_mean"].copy()

    def target_postures(self) -> np.ndarray:
        """(N, J) goal postures in radians (nan where a goal has no target yet); values may
        lie outside the joint limits with posture_memory = "command"."""
        p = self.params[0]
        return p["lower"] + self.state[0]["targets"] * p["scale"]

    # -- checkpoints ----------------------------------------------------------------------
    def state_dict(self) -> dict[str, np.ndarray]:
        """Every changing field as a numpy array (0-d for scalars), copies; includes the
        random streams' keys and counters (``rng_key``, ``rng_counter``)."""
        s = self.state[0]
        return {name: np.array(s[name]) for name in self.state.dtype.names}

    def load_state_dict(self, d: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state_dict` output in place (into an agent built from the same config,
        seed and body). ValueError naming the key on a missing, unknown or mis-shaped entry."""
        names = self.state.dtype.names
        unknown = sorted(set(d) - set(names))
        if unknown:
            raise ValueError(f"agent state: unknown key {unknown[0]!r}")
        values = {}
        for name in names:
            if name not in d:
                raise ValueError(f"agent state: missing key {name!r}")
            v = np.asarray(d[name])
            ft = self.state.dtype.fields[name][0]
            want = ft.shape
            base = ft.base if ft.subdtype is not None else ft
            if v.shape != want:
                raise ValueError(f"agent state: {name!r} has shape {v.shape}, expected {want}")
            if not np.can_cast(v.dtype, base, casting="same_kind"):
                raise ValueError(f"agent state: {name!r} has dtype {v.dtype}, expected {base}")
            values[name] = v
        s = self.state[0]
        for name, v in values.items():
            s[name] = v

    @classmethod
    def from_state_dict(
        cls, cfg: Config, seed: int | np.random.SeedSequence, body: BodySpec, d: dict
    ) -> Agent:
        """An agent for ``cfg``/``seed``/``body`` with ``d`` (see :meth:`state_dict`) loaded."""
        agent = cls(cfg, seed, body)
        agent.load_state_dict(d)
        return agent

    # -- goal recall (paper §5: goals as pointers to skills) -------------------------------
    def recall(
        self,
        goal: int,
        env,
        *,
        max_steps: int | None = None,
        start_posture: np.ndarray | None = None,
    ) -> RecallResult:
        """See :func:`mjgoals.agent.recall.recall`; this agent is left unchanged."""
        return recall(self, goal, env, max_steps=max_steps, start_posture=start_posture)
