"""Typed run configuration: dataclasses, TOML loading, ``--set`` overrides, validation.

Every parameter of a run lives here, one section per part of the model. Defaults are the values
of the authors' published code; ``PRESETS["paper"]`` turns every code-versus-paper switch to the
paper's version (the table of switches is in ``docs/model.md``). Validation happens once, in
:func:`validate`, and raises :class:`ConfigError` with a one-line message: every value's type,
every switch against its choices (``CHOICES``), every number against its documented bounds
(``RANGES``, printed by ``mjgoals config --bounds``). The string choices of
every switch (``CHOICES``) are also the integer codes the agent's kernel compares against
(:func:`choice_code`), so there is one mapping from names to numbers.
"""

from __future__ import annotations

import dataclasses
import math
import reprlib
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any


class ConfigError(ValueError):
    """A bad config file, key or value. The message is one line, naming the problem."""


@dataclass(frozen=True)
class BodyConfig:
    mode: str = "physics"  # "physics" (MuJoCo dynamics) | "kinematic" (postures set directly)
    sensor_layout: str = "uniform"  # "uniform" | "uneven" (Figs 11/12 as plotted) | "uneven_text"
    contacts: str = "hands"  # physics mode only: "none" | "hands" | "all" (models/README.md)
    substeps: int = 10  # physics mode only: MuJoCo steps (2 ms) per timestep
    # trial end: "rest" puts the body back at theta = 0, at rest (the code's body reset);
    # "move" leaves it where it is, so in physics mode the reset window has to bring it back
    trial_reset: str = "rest"
    name: str = "planar"  # the body (docs/bodies.md): one of mjgoals.body.BODIES


@dataclass(frozen=True)
class TouchConfig:
    model: str = "gaussian"  # "gaussian" (docs/model.md, touch) | "contact" (MuJoCo's contacts)
    contact_sigma: float = 0.36  # contact model: gaussian width, link units of arc length
    sigma: float = 0.06  # gaussian width in partial-chain arc length units
    contact_distance: float = 0.05  # |cross| tolerance of the hand-to-chord test
    gap: int = 7  # sensors next to each hand that feel only the other hand


@dataclass(frozen=True)
class GoalGeneratorConfig:
    grid_side: int = 5  # SOM is grid_side x grid_side units = goals
    retina_rows: int = 20
    retina_cols: int = 20
    retina_x: tuple[float, float] = (-5.0, 5.0)
    retina_y: tuple[float, float] = (-2.0, 4.0)
    retina_sensor_y: float = 1.0
    retina_sigma_x: float = 0.2  # sigma_x = 1e-5 + 0.2 * touch (paper Fig. 13)
    retina_sigma_y: float = 0.6  # sigma_y = 1e-5 + 0.6 * touch
    touch_threshold: float = 0.1  # a sensor enters the retina only if touch > threshold
    input_change: str = "second_difference"  # code | "first_difference" (paper, §4.1.1)
    learning_rule: str = "code"  # "code" (gaussian, 0.25(1-psi_sel)) | "paper" (eq. 6)
    learning_rate: float = 0.25  # eta_som
    neighbourhood_baseline: float = 0.01  # sigma = baseline + scale * (1 - mean psi)
    neighbourhood_scale: float = 5.0
    match_threshold: float = 0.1  # theta_o on the winner's activation w.x - |w|^2/2
    init_scale: float = 0.001  # initial weights init_scale * N(0, 1)


@dataclass(frozen=True)
class GoalSelectorConfig:
    temperature: float = 0.01  # softmax temperature gamma (paper eq. 7)
    discovered_only: bool = True  # code: select among discovered goals only (paper: all)
    # "softmax" (paper eq. 7, on competence improvement) | "uniform" (every eligible goal
    # equally likely: the uniform-goals ablation, docs/agents.md)
    rule: str = "softmax"


@dataclass(frozen=True)
class MotorControllerConfig:
    reservoir_size: int = 200  # code (paper Table 2: 150)
    tau: float = 100.0  # reservoir time constant tau_dr, in timesteps
    symmetric_share: float = 0.04  # W_rr = 0.04 sym + 0.96 antisym (docs/model.md)
    epsilon: float = 1e-10  # spectral-radius margin of eq. 10
    goal_gain: float = 5.0  # gain of the goal input to the reservoir
    readout_init: float = 0.1  # W_out initial scale
    readout_rectify: bool = False  # code: z = tanh(W a); paper eq. 11: z = [tanh(W a)]^+
    readout_learning_rate: float = 4.0  # alpha of eq. 12
    readout_learn_start: int = 10  # readout learns when the active-step counter > this
    readout_stop_competence: float = 0.98  # readout frozen once mean psi > this
    noise: str = "leaky_tanh"  # code | "cosine" (paper eq. 13)
    noise_period_scale: float = 50.0  # beta of eq. 13
    mix_weight: str = "match_mean"  # code: "match_mean" | "competence" (paper eq. 14)
    command_scale: str = "joint_range"  # code: "joint_range" | "pi" (paper eq. 14)
    target_rate: str = "match_mean"  # code: "match_mean" | "competence" (eqs. 15-16)
    match_decay: float = 0.9  # rate of the leaky match average per goal
    # code: at every active step whose last body step self-collided, the random trajectory
    # restarts from the current posture with new frequencies at a random phase index in
    # [0, collision_restart_phases); the paper does not describe it (docs/model.md)
    collision_restart: bool = True
    collision_restart_phases: int = 100
    # the posture the agent keeps of the last body step, stored as a goal's posture at a match
    # (eqs. 15-16) and used as the restart point above: "command" (code: the motor command
    # before the joint limits clip it) | "reached" (the body's clipped/reached joint angles)
    posture_memory: str = "command"


@dataclass(frozen=True)
class PredictorConfig:
    learning_rate: float = 0.35  # eta_pred (paper eq. 19)
    tau_xi: float = 5.0  # smoothing of competence improvement (paper eq. 20), >= 1


@dataclass(frozen=True)
class RunConfig:
    seed: int = 0
    timesteps: int = 1_000_000
    trials: int = 0  # > 0: stop after this many trials instead of timesteps
    goal_window: int = 100  # max active steps per trial
    reset_window: int = 10  # rest steps before each trial
    stop_when_converged: bool = True
    converged_hold: int = 50_000  # stop once all goals stayed psi >= 0.9 for this many steps
    snapshot_every: int = 100  # trials between snapshots of the learnt state
    checkpoint_seconds: float = 120.0
    random: bool = False  # exploration only, no learning (the random baseline of Figs 3B, 10)


# ---- agent "babbling" (mjgoals/agents/babbling.py, docs/agents.md#babbling) ---------------
@dataclass(frozen=True)
class BabblingConfig:
    # Random motor babbling: a new uniformly random target posture every `hold` timesteps,
    # approached at `speed` rad per timestep per joint (the physics servo's top pace is
    # 0.24 rad/step: MAX_TARGET_SPEED 12 rad/s x 20 ms), storing (touch, posture) at every
    # touched step. Recall returns the stored posture of the touch nearest the target, held for
    # ceil(distance from rest / recall_pace) + recall_settle commands (<= benchmark.max_steps).
    # Chosen (docs/agents.md#tuning, the grids and numbers): at 1M kinematic timesteps the
    # benchmark is saturated (1.00, seeds 0-2; every grid setting is at 0.81-1.00 after 2k
    # steps), so hold and speed were ranked on the early kinematic learning curve (hold 3,
    # speed 0.24: 0.76 after 100 steps, >= 0.9 from 300) and recall_margin on physics
    # success at 30k steps (0 -> 0.20, 0.05 -> 0.37), keeping kinematic success (0.1 loses
    # 8 points early on).
    hold: int = 3
    speed: float = 0.24
    recall_pace: float = 0.24
    recall_settle: int = 10
    # recall: among the remembered touches whose cosine to the target is within recall_margin
    # of the best, take the posture nearest the rest posture (max-norm); 0: the best touch
    recall_margin: float = 0.05


# ---------------------------------------------------------------- rl agent (docs/agents.md#rl)
@dataclass(frozen=True)
class RlConfig:
    # Model-free intrinsically motivated RL: stable-baselines3 PPO on a count-based touch
    # novelty reward 1/sqrt(N(cell)) (mjgoals/agents/rl.py). Recall asks its touch -> posture
    # memory (the posture of the nearest remembered touch by cosine, held
    # ceil(distance from rest / recall_pace) + recall_settle commands, like babbling's).
    # Chosen on benchmark success and coverage at 100k physics timesteps, seed 0 (kinematic
    # saturates: success 1.00 and full coverage within 5k steps whatever the settings); the
    # grid and its numbers are in docs/agents.md#rl. n_epochs 5 x batch 512 instead of SB3's
    # 10 x 64 (or 10 x 256) is for speed: ~1.4x the timesteps/s, no loss measured.
    episode_steps: int = 100  # body steps per episode, each from rest (the paper's trial window)
    novelty: str = "pattern"  # cell: "pattern" (sensors >= half the peak) | "peak" (peak sensor)
    n_steps: int = 2048  # PPO rollout length (transitions per update)
    batch_size: int = 512  # PPO minibatch
    n_epochs: int = 5  # PPO epochs per update
    learning_rate: float = 3e-4  # Adam
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    log_std_init: float = 0.0  # initial log std of the gaussian policy (normalised actions)
    net_width: int = 64  # hidden units per layer, policy and value networks
    net_depth: int = 2  # hidden layers
    memory_resolution: float = 0.99  # keep a touch event unless a stored one has cosine >= this
    recall_pace: float = 0.24  # rad per command (the physics servo's top pace)
    recall_settle: int = 10


# ---- [knowledge]: the knowledge-based agent (mjgoals/agents/knowledge.py, docs/agents.md) ----
# A k-nearest-neighbour forward model posture -> touch, exploration by its learning progress over
# regions of posture space (R-IAC style), recall by a search over postures through the model.
# Values chosen on the benchmark (kinematic mode, seeds 0-1, 1M timesteps and earlier; the table
# is in docs/agents.md, knowledge): store_error, sample_every and recall_rounds by measurement;
# the benchmark saturates (0.95-1.0) for every exploration variant tried at 1M, so interest,
# epsilon and window are R-IAC's choices, not tuned ones.
@dataclass(frozen=True)
class KnowledgeConfig:
    # forward model: memory of (posture, touch) samples; a prediction is the gaussian-weighted
    # mean touch of the `neighbours` nearest stored postures (normalised joint angles, 0-1)
    neighbours: int = 4
    bandwidth: float = 0.05  # kernel width, normalised joint-angle units
    store_error: float = 0.1  # a sample is stored when its prediction error (RMS) exceeds this
    memory_size: int = 400_000  # stored samples at most (the memory stops growing when full)
    batch: int = 2000  # body steps between model updates (the model predicts, then learns)
    # the model learns from every n-th body step (for speed; consecutive steps are <= 0.24 rad
    # apart, so every 2nd loses little: benchmark 0.99 with 2, 0.97 with 4, seed 0)
    sample_every: int = 2
    # exploration (IAC / R-IAC): regions of posture space, split when they hold split_samples
    interest: str = "progress"  # "progress" (R-IAC: |change| of the mean error) | "decrease"
    # (IAC: decrease of the mean error) | "error" (plain prediction error)
    window: int = 40  # errors per half-window of the learning-progress estimate
    split_samples: int = 250  # a region splits when it has seen this many samples
    min_width: float = 0.02  # regions narrower than this (normalised) along a joint do not split
    epsilon: float = 0.2  # share of targets drawn uniformly over all postures
    step_size: float = 0.24  # rad per step: the largest joint move towards a target
    # rad: a target missed by more than this at the end of its path puts the body back at rest
    # (physics mode: a hand caught on the body; never in kinematic mode)
    stuck_tolerance: float = 0.5
    # recall: search over postures for the best expected match (cosine) with the target
    recall_seeds: int = 32  # stored samples whose touch is closest to the target start the search
    recall_candidates: int = 256  # postures evaluated per round
    # refinement rounds around the best candidates; 0 measured best (benchmark 1.0 vs 0.99 with
    # 4 at 1M steps, seed 0; 1.0 vs 0.98 at 200k): in kinematic mode the stored samples are exact
    recall_rounds: int = 0
    recall_sigma: float = 0.03  # first round's perturbation, normalised units (halved per round)
    recall_pace: float = 0.24  # rad per step the body's servo covers (physics mode)
    recall_hold: int = 20  # steps the target posture is held after the way there


# ---- [goal_babbling]: goal babbling, IMGEP / SAGG-RIAC (mjgoals/agents/goal_babbling.py) ----
# Goals are contact locations on the skin (a coordinate along the sensor array); a goal's touch
# is a gaussian bump there. A nearest-neighbour inverse model (the posture of the remembered
# touch nearest the goal, by cosine) plus gaussian exploration noise gives the posture tried;
# SAGG-RIAC regions of the goal space, split when they hold too many goals, are sampled by
# competence progress. Values are the literature's usual ones (docs/agents.md, goal-babbling).
@dataclass(frozen=True)
class GoalBabblingConfig:
    goal_width: float = 1.0  # sensor spacings: std of a goal touch's gaussian bump
    explore_sigma: float = 0.05  # exploration noise std, share of each joint's range
    motor_babbling: float = 0.1  # share of episodes with a uniform random posture instead
    random_goals: float = 0.2  # epsilon: share of goals in a region drawn uniformly
    region_goals: int = 40  # a region splits when it holds more goals than this
    window: int = 10  # competences per half-window of the competence-progress estimate
    min_width: float = 1.0  # sensor spacings: regions narrower than this do not split
    speed: float = 0.24  # rad per step: the largest joint move towards a posture
    hold: int = 3  # steps the posture is held at the end of an episode
    stuck_tolerance: float = 0.5  # rad: missed by more than this at an episode's end -> rest
    recall_pace: float = 0.24  # recall as babbling's (docs/agents.md, babbling)
    recall_settle: int = 10
    recall_margin: float = 0.05


# ---- [recall]: how an agent answers a benchmark target (docs/agents.md, "Recall rules") -----
@dataclass(frozen=True)
class RecallConfig:
    # rule: "default" (the agent's own, resolved when the config is loaded, so config.toml
    # records the rule used) or one of the agent's RECALL_RULES: intrinsic-goals /
    # uniform-goals "som-winner" | "nearest-match"; random "random-trial"; babbling /
    # goal-babbling / rl "nearest-touch"; knowledge "model-search".
    rule: str = "default"
    # memory agents (babbling, goal-babbling, rl) only: reduce the touch memory to this many
    # entries before recall (seeded k-means in touch space, each cluster's stored entry nearest
    # its centre); 0: unbounded, the whole memory
    capacity: int = 0
    capacity_seed: int = 0  # the k-means' seed
    # nearest-match (the paper's agents): the goal's remembered posture is held for
    # ceil(distance from rest / pace) + settle commands, as the memory agents hold theirs
    pace: float = 0.24
    settle: int = 10


@dataclass(frozen=True)
class AgentConfig:
    # which agent learns on the body (docs/agents.md): "intrinsic-goals" (the paper's model)
    # | "random" | "babbling" | "uniform-goals" | "knowledge" | "rl" | "goal-babbling"
    name: str = "intrinsic-goals"


@dataclass(frozen=True)
class BenchmarkConfig:
    # the self-touch benchmark (docs/benchmark.md) evaluated along learning, and at the end:
    # schedule "log": 1-2-5 per decade from 1,000 timesteps (1k, 2k, 5k, 10k, ...; from 10
    # trials with run.trials); "linear": at every run.timesteps / evaluations timesteps
    # (evaluations 0: only at the end; it applies to "linear" only)
    schedule: str = "log"
    evaluations: int = 10
    max_steps: int = 100  # K: commands a recall may return
    rule: str = "final"  # "final" | "any" (docs/benchmark.md)
    # which benchmark (docs/benchmark.md): 2 (targets in outcome space, scored per hand) | 1
    version: int = 2
    # version 2's target set: "dev" (for choosing settings) | "test" (for reported numbers)
    set: str = "dev"
    # version 2's starts: "all" (rest and the set's held-out start postures) | "rest"
    starts: str = "all"


@dataclass(frozen=True)
class Config:
    body: BodyConfig = field(default_factory=BodyConfig)
    touch: TouchConfig = field(default_factory=TouchConfig)
    goal_generator: GoalGeneratorConfig = field(default_factory=GoalGeneratorConfig)
    goal_selector: GoalSelectorConfig = field(default_factory=GoalSelectorConfig)
    motor_controller: MotorControllerConfig = field(default_factory=MotorControllerConfig)
    predictor: PredictorConfig = field(default_factory=PredictorConfig)
    run: RunConfig = field(default_factory=RunConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    benchmark: BenchmarkConfig = field(default_factory=BenchmarkConfig)
    babbling: BabblingConfig = field(default_factory=BabblingConfig)
    rl: RlConfig = field(default_factory=RlConfig)
    knowledge: KnowledgeConfig = field(default_factory=KnowledgeConfig)
    goal_babbling: GoalBabblingConfig = field(default_factory=GoalBabblingConfig)
    recall: RecallConfig = field(default_factory=RecallConfig)

    @property
    def n_goals(self) -> int:
        return self.goal_generator.grid_side**2


#: Named sets of overrides. ``paper`` switches every code-versus-paper disagreement that changes
#: behaviour to the paper's equations (docs/model.md, table of switches).
PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "paper": {
        "motor_controller": {
            "reservoir_size": 150,  # Table 2
            "readout_rectify": True,  # eq. 11
            "mix_weight": "competence",  # eq. 14
            "command_scale": "pi",  # eq. 14
            "target_rate": "competence",  # eqs. 15-16
            "noise": "cosine",  # eq. 13
            "readout_learn_start": 0,  # eq. 12: learn "at each step" of the trial
            "readout_stop_competence": math.inf,  # eq. 12: never frozen by a threshold
            "posture_memory": "reached",  # eqs. 15-16: "the experienced postures p"
        },
        "goal_generator": {
            "learning_rule": "paper",  # eq. 6
            "input_change": "first_difference",  # §4.1.1: "positive change" of the touch
        },
    },
}

CHOICES: dict[tuple[str, str], tuple[str, ...]] = {
    ("body", "mode"): ("physics", "kinematic"),
    ("body", "sensor_layout"): ("uniform", "uneven", "uneven_text"),
    ("body", "contacts"): ("none", "hands", "all"),
    ("body", "trial_reset"): ("rest", "move"),
    ("body", "name"): (
        "planar",
        "upper-body",
    ),  # mjgoals.body.BODIES (tests/test_body_interface.py)
    ("touch", "model"): ("gaussian", "contact"),
    ("goal_generator", "input_change"): ("second_difference", "first_difference"),
    ("goal_generator", "learning_rule"): ("code", "paper"),
    ("motor_controller", "noise"): ("leaky_tanh", "cosine"),
    ("motor_controller", "mix_weight"): ("match_mean", "competence"),
    ("motor_controller", "command_scale"): ("joint_range", "pi"),
    ("motor_controller", "target_rate"): ("match_mean", "competence"),
    ("motor_controller", "posture_memory"): ("command", "reached"),
    ("goal_selector", "rule"): ("softmax", "uniform"),
    ("agent", "name"): (
        "intrinsic-goals",
        "random",
        "babbling",
        "uniform-goals",
        "knowledge",
        "rl",
        "goal-babbling",
    ),
    ("benchmark", "rule"): ("final", "any"),
    # every agent's recall rules (RECALL_RULES); which apply is the agent's (check_recall)
    ("recall", "rule"): (
        "default",
        "som-winner",
        "nearest-match",
        "random-trial",
        "nearest-touch",
        "model-search",
    ),
    ("benchmark", "schedule"): ("log", "linear"),  # mjgoals.run.schedule.SCHEDULES
    ("benchmark", "set"): ("dev", "test"),
    ("benchmark", "starts"): ("all", "rest"),
    ("rl", "novelty"): ("pattern", "peak"),
    ("knowledge", "interest"): ("progress", "decrease", "error"),
}


#: settings an agent implies (docs/agents.md): applied by :func:`load_config` and
#: :func:`from_dict` so that config.toml records what runs; contradicting them is a ConfigError.
AGENT_SETTINGS: dict[str, dict[tuple[str, str], Any]] = {
    "uniform-goals": {("goal_selector", "rule"): "uniform"},
    "random": {("run", "random"): True},
}


#: the recall rules of each agent (docs/agents.md, "Recall rules"); the first is its default
RECALL_RULES: dict[str, tuple[str, ...]] = {
    "intrinsic-goals": ("som-winner", "nearest-match"),
    "uniform-goals": ("som-winner", "nearest-match"),
    "random": ("random-trial",),
    "babbling": ("nearest-touch",),
    "goal-babbling": ("nearest-touch",),
    "rl": ("nearest-touch",),
    "knowledge": ("model-search",),
}
#: agents whose recall is their touch memory, which ``recall.capacity`` can reduce
MEMORY_AGENTS = ("babbling", "goal-babbling", "rl")


def recall_setting_applies(agent: str, key: str, value: Any) -> str | None:
    """Why ``recall.<key> = value`` does not apply to ``agent`` (one line), or None if it does
    (``rule``: one of the agent's RECALL_RULES or "default"; ``capacity``: 0, or > 0 for a
    memory agent; every other key applies to every agent)."""
    if key == "rule" and value != "default" and value not in RECALL_RULES.get(agent, ()):
        rules = ", ".join(RECALL_RULES.get(agent, ()))
        return f"recall.rule = {value} does not apply to agent {agent} (its rules: {rules})"
    if key == "capacity" and value != 0 and agent not in MEMORY_AGENTS:
        return (
            f"recall.capacity = {value} does not apply to agent {agent} (only to the memory "
            f"agents {', '.join(MEMORY_AGENTS)})"
        )
    return None


def apply_agent_settings(cfg: Config) -> Config:
    """``cfg`` with the settings its agent implies (``AGENT_SETTINGS``) and its recall rule
    resolved (``recall.rule = "default"`` -> the agent's first RECALL_RULES); a value the user
    set to something else is a ConfigError naming both."""
    if cfg.recall.rule == "default" and cfg.agent.name in RECALL_RULES:
        rule = RECALL_RULES[cfg.agent.name][0]
        cfg = _apply(cfg, {"recall": {"rule": rule}}, f"agent {cfg.agent.name}")
    implied = AGENT_SETTINGS.get(cfg.agent.name, {})
    defaults = Config()
    changes: dict[str, dict[str, Any]] = {}
    for (section, key), value in implied.items():
        current = getattr(getattr(cfg, section), key)
        if current != value and current != getattr(getattr(defaults, section), key):
            raise ConfigError(
                f"agent {cfg.agent.name} implies {section}.{key} = {_toml_value(value)}, "
                f"got {_toml_value(current)}"
            )
        changes.setdefault(section, {})[key] = value
    return _apply(cfg, changes, f"agent {cfg.agent.name}") if changes else cfg


def choice_code(section: str, key: str, value: str) -> int:
    """The integer code of a switch's value: its position in ``CHOICES[(section, key)]``.

    The agent's kernel compares against constants made with this function, so the config and
    the kernel share one mapping. Raises ConfigError for an unknown value."""
    choices = CHOICES[(section, key)]
    if value not in choices:
        raise ConfigError(f"{section}.{key} must be one of {', '.join(choices)}, got {value!r}")
    return choices.index(value)


# keys for which infinity is meaningful (never stop / never checkpoint by time)
INFINITE_OK = {("motor_controller", "readout_stop_competence"), ("run", "checkpoint_seconds")}

# The bounds of every numeric setting: (section, key) -> (low, high), both inclusive (a list's
# bounds hold for each of its numbers). Every int and float setting has both; only the keys of
# INFINITE_OK may be inf. The bounds are wide (what a researcher could want, usually 10-1000x
# the default) but finite: each one caps a loop, an allocation or a wait. Memory and time
# per setting, measured or counted on the default body (30 sensors, 6 joints):
#  - run.reset_window + run.goal_window: the longest trial; the compiled loop serves signals,
#    checkpoints and the progress bar only at trial ends, and every benchmark recall runs
#    reset_window + benchmark.max_steps body steps per goal in Python (~40 kB of logs per
#    thousand steps). 1,000 + 10,000 keep a trial under ~1 s of physics.
#  - run.timesteps 1e9 (~3 h kinematic at ~100k timesteps/s); run.trials 1e8 (~200 bytes of
#    logs per trial in memory).
#  - goal_generator: grid_side <= 20 (400 goals) x retina 200 x 200 is a 128 MB SOM.
#  - knowledge.memory_size 1e7 samples of (posture, touch): ~2.9 GB of float64.
# `mjgoals config --bounds` prints this table with each default.
RANGES: dict[tuple[str, str], tuple[float, float]] = {
    ("body", "substeps"): (1, 100),
    ("touch", "sigma"): (1e-9, 100.0),
    ("touch", "contact_sigma"): (1e-9, 100.0),
    ("touch", "contact_distance"): (0.0, 100.0),
    ("touch", "gap"): (0, 1000),  # checked against the body's sensor count by the runner
    ("goal_generator", "grid_side"): (2, 20),
    ("goal_generator", "retina_rows"): (2, 200),
    ("goal_generator", "retina_cols"): (2, 200),
    ("goal_generator", "retina_x"): (-1000.0, 1000.0),  # link units (the reach is +-4)
    ("goal_generator", "retina_y"): (-1000.0, 1000.0),
    ("goal_generator", "retina_sensor_y"): (-1000.0, 1000.0),
    ("goal_generator", "retina_sigma_x"): (0.0, 1000.0),
    ("goal_generator", "retina_sigma_y"): (0.0, 1000.0),
    ("goal_generator", "touch_threshold"): (0.0, 100.0),
    ("goal_generator", "learning_rate"): (0.0, 1.0),
    ("goal_generator", "neighbourhood_baseline"): (1e-6, 1000.0),
    ("goal_generator", "neighbourhood_scale"): (0.0, 1000.0),
    ("goal_generator", "match_threshold"): (-1e6, 0.5),
    ("goal_generator", "init_scale"): (0.0, 100.0),
    ("goal_selector", "temperature"): (1e-6, 1e6),
    ("motor_controller", "reservoir_size"): (8, 4000),
    ("motor_controller", "tau"): (1.0, 1e6),
    ("motor_controller", "symmetric_share"): (0.0, 1.0),
    ("motor_controller", "epsilon"): (1e-15, 0.5),
    ("motor_controller", "goal_gain"): (0.0, 1e4),
    ("motor_controller", "readout_init"): (0.0, 100.0),
    ("motor_controller", "readout_learning_rate"): (0.0, 1e4),
    ("motor_controller", "readout_learn_start"): (0, 1_000_000),
    ("motor_controller", "readout_stop_competence"): (0.0, math.inf),
    ("motor_controller", "noise_period_scale"): (1e-6, 1e6),
    ("motor_controller", "match_decay"): (0.0, 1.0),
    ("motor_controller", "collision_restart_phases"): (1, 1_000_000),
    ("predictor", "learning_rate"): (1e-9, 1.0),
    ("predictor", "tau_xi"): (1.0, 1e6),
    ("run", "seed"): (0, 2**32 - 1),
    ("run", "timesteps"): (0, 1_000_000_000),
    ("run", "trials"): (0, 100_000_000),
    ("run", "goal_window"): (1, 10_000),
    ("run", "reset_window"): (1, 1_000),
    ("run", "converged_hold"): (0, 1_000_000_000),
    ("run", "snapshot_every"): (1, 100_000_000),
    ("run", "checkpoint_seconds"): (0.0, math.inf),
    ("benchmark", "evaluations"): (0, 1000),
    ("benchmark", "max_steps"): (1, 10_000),
    ("benchmark", "version"): (1, 2),
    ("babbling", "hold"): (1, 1_000_000),
    ("babbling", "speed"): (1e-6, 10.0),  # rad per timestep (a joint range is <= 1.4 pi)
    ("babbling", "recall_pace"): (1e-6, 10.0),
    ("babbling", "recall_settle"): (0, 10_000),
    ("babbling", "recall_margin"): (0.0, 1.0),
    ("rl", "episode_steps"): (2, 100_000),
    ("rl", "n_steps"): (2, 1_000_000),
    ("rl", "batch_size"): (2, 1_000_000),
    ("rl", "n_epochs"): (1, 1000),
    ("rl", "learning_rate"): (1e-9, 1.0),
    ("rl", "gamma"): (0.0, 1.0),
    ("rl", "gae_lambda"): (0.0, 1.0),
    ("rl", "clip_range"): (1e-6, 10.0),
    ("rl", "ent_coef"): (0.0, 10.0),
    ("rl", "log_std_init"): (-10.0, 2.0),
    ("rl", "net_width"): (1, 4096),
    ("rl", "net_depth"): (1, 16),
    ("rl", "memory_resolution"): (0.0, 1.0),
    ("rl", "recall_pace"): (1e-6, 10.0),
    ("rl", "recall_settle"): (0, 10_000),
    ("knowledge", "neighbours"): (1, 64),
    ("knowledge", "bandwidth"): (1e-6, 10.0),
    ("knowledge", "store_error"): (0.0, 100.0),
    ("knowledge", "memory_size"): (1, 10_000_000),
    ("knowledge", "batch"): (1, 1_000_000),
    ("knowledge", "sample_every"): (1, 1000),
    ("knowledge", "window"): (1, 100_000),
    ("knowledge", "split_samples"): (4, 10_000_000),
    ("knowledge", "min_width"): (1e-6, 1.0),
    ("knowledge", "epsilon"): (0.0, 1.0),
    ("knowledge", "step_size"): (1e-6, 10.0),
    ("knowledge", "stuck_tolerance"): (0.0, 100.0),
    ("knowledge", "recall_seeds"): (1, 100_000),
    ("knowledge", "recall_candidates"): (1, 1_000_000),
    ("knowledge", "recall_rounds"): (0, 1000),
    ("knowledge", "recall_sigma"): (0.0, 10.0),
    ("knowledge", "recall_pace"): (1e-6, 10.0),
    ("knowledge", "recall_hold"): (1, 10_000),
    ("goal_babbling", "goal_width"): (1e-3, 1000.0),
    ("goal_babbling", "explore_sigma"): (0.0, 10.0),
    ("goal_babbling", "motor_babbling"): (0.0, 1.0),
    ("goal_babbling", "random_goals"): (0.0, 1.0),
    ("goal_babbling", "region_goals"): (4, 10_000_000),
    ("goal_babbling", "window"): (1, 100_000),
    ("goal_babbling", "min_width"): (1e-3, 1000.0),
    ("goal_babbling", "speed"): (1e-6, 10.0),
    ("goal_babbling", "hold"): (1, 10_000),
    ("goal_babbling", "stuck_tolerance"): (0.0, 100.0),
    ("goal_babbling", "recall_pace"): (1e-6, 10.0),
    ("goal_babbling", "recall_settle"): (0, 10_000),
    ("goal_babbling", "recall_margin"): (0.0, 1.0),
    # recall.capacity: k-means over the memory, O(memory x capacity) per iteration
    ("recall", "capacity"): (0, 100_000),
    ("recall", "capacity_seed"): (0, 2**32 - 1),
    ("recall", "pace"): (1e-6, 10.0),
    ("recall", "settle"): (0, 10_000),
}

#: the longest value an error message quotes (a bad value may be a huge string or list)
_SHOWN = reprlib.Repr()
_SHOWN.maxstring = _SHOWN.maxother = 60
_SHOWN.maxlist = _SHOWN.maxtuple = _SHOWN.maxdict = 6


def shown(value: Any) -> str:
    """``repr(value)`` cut to a readable length, safe for values nested any depth."""
    return _SHOWN.repr(value)


def _to_bool(where: str, value: Any) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.lower() in ("true", "false", "1", "0", "yes", "no"):
        return value.lower() in ("true", "1", "yes")
    raise ConfigError(f"{where} must be true or false, got {shown(value)}")


def _int_from_text(where: str, text: str) -> int:
    """``"12"``, ``"1_000"`` or an integral float text (``"1e3"``) -> int."""
    try:
        return int(text.replace("_", ""))
    except ValueError:
        pass
    try:
        f = float(text)
    except ValueError:
        raise ConfigError(f"{where} must be an integer, got {shown(text)}") from None
    if not f.is_integer():
        raise ConfigError(f"{where} must be an integer, got {shown(text)}")
    return int(f)


def _to_int(where: str, value: Any) -> int:
    if isinstance(value, str):
        value = _int_from_text(where, value)
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{where} must be an integer, got {shown(value)}")
    return value


def _to_float(where: str, value: Any, *, infinite_ok: bool) -> float:
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise ConfigError(f"{where} must be a number, got {shown(value)}") from None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where} must be a number, got {shown(value)}")
    value = float(value)
    if math.isnan(value) or (math.isinf(value) and not infinite_ok):
        raise ConfigError(f"{where} must be a finite number, got {shown(value)}")
    return value


def _to_tuple(section: str, key: str, value: Any, default: tuple) -> tuple:
    if isinstance(value, str):
        value = [p for p in value.strip("[]() ").split(",") if p.strip()]
    if not isinstance(value, list | tuple) or len(value) != len(default):
        raise ConfigError(
            f"{section}.{key} must be a list of {len(default)} numbers, got {shown(value)}"
        )
    return tuple(_coerce(section, key, v, d) for v, d in zip(value, default, strict=True))


def _to_str(where: str, value: Any) -> str:
    if not isinstance(value, str):
        raise ConfigError(f"{where} must be a string, got {shown(value)}")
    return value


def _coerce(section: str, key: str, value: Any, default: Any) -> Any:
    """Convert ``value`` (from TOML or a ``--set`` string) to the type of ``default``."""
    where = f"{section}.{key}"
    if isinstance(default, bool):  # before int: a bool is an int
        return _to_bool(where, value)
    if isinstance(default, int):
        return _to_int(where, value)
    if isinstance(default, float):
        return _to_float(where, value, infinite_ok=(section, key) in INFINITE_OK)
    if isinstance(default, tuple):
        return _to_tuple(section, key, value, default)
    if isinstance(default, str):
        return _to_str(where, value)
    raise ConfigError(f"{where}: unsupported type")  # pragma: no cover


def _apply_section(current: Any, section: str, values: dict[str, Any], origin: str) -> Any:
    """``current`` (one section's dataclass) with ``values`` coerced and applied."""
    known = {f.name for f in fields(current)}
    changes = {}
    for key, value in values.items():
        if key not in known:
            raise ConfigError(
                f"{origin}: unknown key {section}.{shown(key)[1:-1]} "
                f"(known: {', '.join(sorted(known))})"
            )
        changes[key] = _coerce(section, key, value, getattr(current, key))
    return dataclasses.replace(current, **changes)


def _apply(cfg: Config, updates: dict[str, Any], origin: str) -> Config:
    """Return ``cfg`` with a nested ``{section: {key: value}}`` mapping applied."""
    sections = {f.name for f in fields(Config)}
    new_sections = {}
    for section, values in updates.items():
        if section not in sections:
            raise ConfigError(
                f"{origin}: unknown config section [{shown(section)[1:-1]}] "
                f"(known: {', '.join(sorted(sections))})"
            )
        if not isinstance(values, dict):
            raise ConfigError(f"{origin}: [{section}] must be a table of key = value")
        current = new_sections.get(section, getattr(cfg, section))
        new_sections[section] = _apply_section(current, section, values, origin)
    new = dataclasses.replace(cfg, **new_sections)
    # a new agent without a recall rule of its own: the old agent's default rule (resolved by
    # apply_agent_settings) goes back to "default", to be resolved for the new agent
    if (
        new.agent.name != cfg.agent.name
        and "rule" not in (updates.get("recall") or {})
        and cfg.recall.rule == RECALL_RULES.get(cfg.agent.name, ("default",))[0]
    ):
        new = dataclasses.replace(new, recall=dataclasses.replace(new.recall, rule="default"))
    return new


def _type_ok(value: Any, default: Any) -> bool:
    """Whether ``value`` has the type of a setting whose default is ``default`` (an int is a
    valid float setting; a list setting is a tuple of the same length)."""
    if isinstance(default, tuple):
        return (
            isinstance(value, tuple)
            and len(value) == len(default)
            and all(map(_type_ok, value, default))
        )
    if isinstance(default, float):
        return isinstance(value, int | float) and not isinstance(value, bool)
    return type(value) is type(default)


def _bound_text(x: float) -> str:
    if isinstance(x, int):
        return f"{x:_}" if abs(x) >= 10_000 else str(x)
    return "inf" if math.isinf(x) else f"{x:g}"


def _check_types(cfg: Config) -> None:
    defaults = Config()
    for sec in fields(Config):
        section, default_section = getattr(cfg, sec.name), getattr(defaults, sec.name)
        for f in fields(default_section):
            value, default = getattr(section, f.name), getattr(default_section, f.name)
            if not _type_ok(value, default):
                raise ConfigError(
                    f"{sec.name}.{f.name} must be of type {type(default).__name__}, "
                    f"got {shown(value)}"
                )


def _finite_enough(section: str, key: str, x: float) -> bool:
    """False for NaN, and for inf where the setting does not mean something by it."""
    if not isinstance(x, float) or math.isfinite(x):
        return True
    return not math.isnan(x) and (section, key) in INFINITE_OK


def _check_ranges(cfg: Config) -> None:
    for (section, key), (lo, hi) in RANGES.items():
        value = getattr(getattr(cfg, section), key)
        for x in value if isinstance(value, tuple) else (value,):
            if not _finite_enough(section, key, x):
                raise ConfigError(f"{section}.{key} must be a finite number, got {shown(x)}")
            if not lo <= x <= hi:
                raise ConfigError(
                    f"{section}.{key} = {shown(value)} is out of range "
                    f"[{_bound_text(lo)}, {_bound_text(hi)}]"
                )


def _check_choices(cfg: Config) -> None:
    for (section, key), choices in CHOICES.items():
        value = getattr(getattr(cfg, section), key)
        if value not in choices:
            raise ConfigError(
                f"{section}.{key} must be one of {', '.join(choices)}, got {shown(value)}"
            )


def _check_together(cfg: Config) -> None:
    """The rules that tie several settings together."""
    gg = cfg.goal_generator
    if gg.retina_x[0] >= gg.retina_x[1] or gg.retina_y[0] >= gg.retina_y[1]:
        raise ConfigError("goal_generator.retina_x / retina_y must be increasing [low, high]")
    mc = cfg.motor_controller
    if 2 * cfg.n_goals > mc.reservoir_size:
        raise ConfigError(
            f"motor_controller.reservoir_size = {mc.reservoir_size} is too small for "
            f"{cfg.n_goals} goals (needs >= {2 * cfg.n_goals})"
        )
    if cfg.rl.n_steps % cfg.rl.batch_size:
        raise ConfigError(
            f"rl.batch_size = {cfg.rl.batch_size} must divide rl.n_steps = {cfg.rl.n_steps}"
        )
    if cfg.run.timesteps == 0 and cfg.run.trials == 0:
        raise ConfigError("run.timesteps and run.trials are both 0: nothing to run")
    if cfg.body.name != "planar" and cfg.benchmark.version == 1:
        # the v1 targets are touch patterns of the planar body's 30 sensors (docs/benchmark.md)
        raise ConfigError(
            f"benchmark.version = 1 is the planar body's benchmark; the {cfg.body.name} body "
            "has version 2 only"
        )
    for (section, key), value in AGENT_SETTINGS.get(cfg.agent.name, {}).items():
        if getattr(getattr(cfg, section), key) != value:
            raise ConfigError(
                f"agent {cfg.agent.name} implies {section}.{key} = {_toml_value(value)}"
            )
    for key in ("rule", "capacity"):
        why = recall_setting_applies(cfg.agent.name, key, getattr(cfg.recall, key))
        if why is not None:
            raise ConfigError(why)


def validate(cfg: Config) -> Config:
    """Check every value's type, its allowed choices or range (``CHOICES``, ``RANGES``) and
    the rules that tie settings together; return ``cfg`` unchanged. A failure is a one-line
    ConfigError naming the setting."""
    if not isinstance(cfg, Config):
        raise ConfigError(f"expected a mjgoals.config.Config, got {type(cfg).__name__}")
    _check_types(cfg)
    if cfg.agent.name in RECALL_RULES:  # a bad recall rule names the agent's own rules
        why = recall_setting_applies(cfg.agent.name, "rule", cfg.recall.rule)
        if why is not None:
            raise ConfigError(why)
    _check_choices(cfg)
    _check_ranges(cfg)
    _check_together(cfg)
    return cfg


def bounds_table() -> list[tuple[str, str, str, str]]:
    """(setting, default, low, high) of every numeric setting, as TOML-like text: the
    documented bounds (``RANGES``)."""
    defaults = Config()
    return [
        (
            f"{section}.{key}",
            _toml_value(getattr(getattr(defaults, section), key)),
            _bound_text(lo),
            _bound_text(hi),
        )
        for (section, key), (lo, hi) in RANGES.items()
    ]


def parse_set(items: list[str]) -> dict[str, dict[str, str]]:
    """Parse ``--set section.key=value`` strings into a nested mapping."""
    out: dict[str, dict[str, str]] = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected section.key=value")
        name, value = item.split("=", 1)
        if "." not in name:
            raise ConfigError(f"--set {item!r}: expected section.key=value")
        section, key = name.strip().split(".", 1)
        out.setdefault(section, {})[key.strip()] = value.strip()
    return out


BODY_DEFAULTS: dict[str, dict[tuple[str, str], Any]] = {
    "upper-body": {("goal_generator", "grid_side"): 5},
}
"""Settings whose default depends on the body (``body.name``): applied by
:func:`load_config` where neither the preset, the config file nor ``--set`` sets the key, so
the resolved config (a run's config.toml) records the value used. Why these values:
docs/bodies.md ("The goal map")."""


def _keys_of(data: dict[str, Any]) -> set[tuple[str, str]]:
    return {
        (section, key)
        for section, values in data.items()
        if isinstance(values, dict)
        for key in values
    }


def apply_body_defaults(cfg: Config, given: set[tuple[str, str]]) -> Config:
    """``cfg`` with the defaults of its body (:data:`BODY_DEFAULTS`) for every key not in
    ``given`` (the (section, key) pairs the user set)."""
    defaults = {k: v for k, v in BODY_DEFAULTS.get(cfg.body.name, {}).items() if k not in given}
    if not defaults:
        return cfg
    data: dict[str, dict[str, Any]] = {}
    for (section, key), value in defaults.items():
        data.setdefault(section, {})[key] = value
    return _apply(cfg, data, f"the {cfg.body.name} body's defaults")


def load_config(
    path: str | Path | None = None,
    sets: list[str] | None = None,
    preset: str | None = None,
    base: Config | None = None,
) -> Config:
    """Build a validated config: defaults <- preset <- TOML file <- ``--set`` overrides; then
    the body's own defaults (:data:`BODY_DEFAULTS`) for the keys none of them set."""
    cfg = base or Config()
    given: set[tuple[str, str]] = set()
    if preset is not None:
        if preset not in PRESETS:
            raise ConfigError(f"unknown preset {preset!r} (known: {', '.join(PRESETS)})")
        cfg = _apply(cfg, PRESETS[preset], f"preset {preset}")
        given |= _keys_of(PRESETS[preset])
    if path is not None:
        data = read_toml(path)
        cfg = _apply(cfg, data, str(path))
        given |= _keys_of(data)
    if sets:
        parsed = parse_set(sets)
        cfg = _apply(cfg, parsed, "--set")
        given |= _keys_of(parsed)
    if base is None:  # a base config (a run's, a sweep's) has its body defaults already
        cfg = apply_body_defaults(cfg, given)
    return validate(apply_agent_settings(cfg))


MAX_TOML_BYTES = 1 << 20
"""The largest config file read (1 MiB; a full config.toml is about 4 kB)."""


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; a missing, oversized or malformed file raises ConfigError (arrays
    nested deeper than Python's parser recurses are malformed here too)."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config file not found: {p}")
    with p.open("rb") as fh:
        data = fh.read(MAX_TOML_BYTES + 1)
    if len(data) > MAX_TOML_BYTES:
        raise ConfigError(f"{p}: larger than {MAX_TOML_BYTES} bytes; not a config file")
    try:
        return tomllib.loads(data.decode("utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML ({exc})") from None
    except RecursionError:
        raise ConfigError(f"{p}: not valid TOML (values nested too deeply)") from None


#: settings a recorded config (a run directory's config.toml, a checkpoint's or a sweep
#: spec's config) may lack because it was recorded before the setting existed, with the value
#: such a run ran with (not today's default): before ``benchmark.schedule``, every run
#: evaluated on the linear schedule; before ``benchmark.version``, on the v1 targets.
RECORDED_BEFORE: dict[tuple[str, str], Any] = {
    ("benchmark", "schedule"): "linear",
    ("benchmark", "version"): 1,
}


def from_dict(data: dict[str, Any]) -> Config:
    """Rebuild a config from :func:`to_dict` output (e.g. a run directory's config.toml); a
    setting of :data:`RECORDED_BEFORE` it lacks takes the value the run had then."""
    if isinstance(data, dict):
        data = dict(data)
        body = data.get("body")
        planar = not isinstance(body, dict) or body.get("name", "planar") == "planar"
        for (section, key), value in RECORDED_BEFORE.items():
            values = data.get(section)
            if isinstance(values, dict) and key not in values:
                # v1 is the planar body's: a run on another body never had it (no evaluations)
                if (section, key) == ("benchmark", "version") and not planar:
                    value = 2
                data[section] = {**values, key: value}
    return validate(apply_agent_settings(_apply(Config(), data, "config")))


def to_dict(cfg: Config) -> dict[str, dict[str, Any]]:
    """Nested plain mapping of every section and key (tuples become lists)."""
    out: dict[str, dict[str, Any]] = {}
    for f in fields(cfg):
        sec = getattr(cfg, f.name)
        out[f.name] = {
            k.name: list(v) if isinstance(v := getattr(sec, k.name), tuple) else v
            for k in fields(sec)
        }
    return out


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(type(v))  # pragma: no cover


def to_toml(cfg: Config) -> str:
    """Serialise a config to TOML text that :func:`load_config` reads back identically."""
    lines = []
    for section, values in to_dict(cfg).items():
        lines.append(f"[{section}]")
        lines.extend(f"{k} = {_toml_value(v)}" for k, v in values.items())
        lines.append("")
    return "\n".join(lines)
