"""The agent's named state: two numpy record layouts, the switch codes, and the random streams.

The whole agent lives in two one-element numpy structured arrays that the compiled trial loop
takes as its only state arguments:

* ``params`` (:func:`param_dtype`): everything fixed for a run, from the config, the body and
  the initial random draws (switch codes, rates, the reservoir's weights, the retina grid, the
  joint mapping).
* ``state`` (:func:`state_dtype`): everything that changes: the trial-loop counters, each
  component's arrays and the counters of the random streams. ``Agent.state_dict()`` is this
  record, field by field.

Fields are named after the paper's symbols where it has one (``docs/model.md`` gives the list).
Booleans are stored as ``uint8`` (numba cannot nest boolean arrays in a record). Field shapes
come from :class:`Dims`, so a body with another sensor count or another number of joints gets its
own layout (and its own compiled kernel).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from mjgoals.config import choice_code

# ------------------------------------------------------------------ switch codes (config names)
INPUT_SECOND_DIFFERENCE = choice_code("goal_generator", "input_change", "second_difference")
INPUT_FIRST_DIFFERENCE = choice_code("goal_generator", "input_change", "first_difference")
RULE_CODE = choice_code("goal_generator", "learning_rule", "code")
RULE_PAPER = choice_code("goal_generator", "learning_rule", "paper")
NOISE_LEAKY_TANH = choice_code("motor_controller", "noise", "leaky_tanh")
NOISE_COSINE = choice_code("motor_controller", "noise", "cosine")
MIX_MATCH_MEAN = choice_code("motor_controller", "mix_weight", "match_mean")
MIX_COMPETENCE = choice_code("motor_controller", "mix_weight", "competence")
TRATE_MATCH_MEAN = choice_code("motor_controller", "target_rate", "match_mean")
TRATE_COMPETENCE = choice_code("motor_controller", "target_rate", "competence")
MEMORY_COMMAND = choice_code("motor_controller", "posture_memory", "command")
MEMORY_REACHED = choice_code("motor_controller", "posture_memory", "reached")
SELECT_SOFTMAX = choice_code("goal_selector", "rule", "softmax")
SELECT_UNIFORM = choice_code("goal_selector", "rule", "uniform")

# ------------------------------------------------------------------ trial-loop codes
REST_STEP = 0  # a reset-window timestep: the body must step to ``action`` (the rest posture)
ACTIVE_STEP = 1  # a goal-window timestep: the body must step to ``action``
TRIAL_END = 2  # the trial ended this timestep: no body step
BAD_INPUT = 3  # touch or posture has the wrong shape: nothing was done

# goal-choice mode (state field ``forced``)
CHOOSE = -1  # the goal selector chooses (a learning run)
NO_GOAL = -2  # no goal at all: random motor behaviour

# ------------------------------------------------------------------ random streams
#: The run's SeedSequence gets one child per consumer, at a fixed spawn index, so adding a
#: consumer (at the end) shifts no other stream. The first three draw numpy Generators once,
#: when the agent is built; the next three are counter-based streams drawn inside the kernel;
#: the last seeds the random agent's benchmark recall (never a learning stream).
CONSUMERS = (
    "som_init",
    "reservoir_init",
    "readout_init",
    "goal_selection",
    "exploration",
    "collision_restart",
    "random_recall",  # the random agent's benchmark recall (mjgoals.agents.intrinsic_goals)
)
STREAM_SELECTION, STREAM_EXPLORATION, STREAM_RESTART = 0, 1, 2
N_STREAMS = 3

GOLDEN = np.uint64(0x9E3779B97F4A7C15)
MIX1 = np.uint64(0xBF58476D1CE4E5B9)
MIX2 = np.uint64(0x94D049BB133111EB)
S30, S27, S31, S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
ONE = np.uint64(1)
INV_2_53 = 1.0 / 9007199254740992.0


def consumer_seed(root: np.random.SeedSequence, name: str) -> np.random.SeedSequence:
    """The child SeedSequence of consumer ``name`` (see :data:`CONSUMERS`)."""
    i = CONSUMERS.index(name)
    return np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, i))


@njit(cache=True)
def splitmix_draw(key, counter):
    """Draw number ``counter`` (1-based) of the counter-based stream ``key``, in [0, 1): the
    top 53 bits of SplitMix64 of ``key + counter * 0x9E3779B97F4A7C15`` (uint64 arithmetic,
    wrapping). Both arguments np.uint64. The one implementation of the agent's randomness:
    :func:`uniform` (compiled code) and the plain-numpy reference (``agent/reference.py``,
    called from Python) draw through it."""
    z = key + counter * GOLDEN
    z = (z ^ (z >> S30)) * MIX1
    z = (z ^ (z >> S27)) * MIX2
    z = z ^ (z >> S31)
    return float(z >> S11) * INV_2_53


@njit(cache=True)
def uniform(s, stream):
    """Next U[0, 1) draw of counter-based stream ``stream`` (:func:`splitmix_draw`).

    ``s`` is the state record; its ``rng_counter[stream]`` advances by one.
    """
    c = s.rng_counter[stream] + ONE
    s.rng_counter[stream] = c
    return splitmix_draw(s.rng_key[stream], c)


# ------------------------------------------------------------------ layouts
@dataclass(frozen=True)
class Dims:
    """Sizes that shape the records: goals N, retina pixels D = rows * cols, sensors S, joints
    J, reservoir units n."""

    n_goals: int
    rows: int
    cols: int
    n_sensors: int
    n_joints: int
    n_units: int

    @property
    def pixels(self) -> int:
        return self.rows * self.cols


def param_dtype(d: Dims) -> np.dtype:
    """The fixed parameters of a run (not part of the checkpointed state)."""
    N, S, J, n = d.n_goals, d.n_sensors, d.n_joints, d.n_units
    return np.dtype(
        [
            # switch codes and window lengths
            ("input_change", "i8"),
            ("learning_rule", "i8"),
            ("noise", "i8"),
            ("mix_weight", "i8"),
            ("target_rate", "i8"),
            ("posture_memory", "i8"),
            ("readout_rectify", "i8"),
            ("discovered_only", "i8"),
            ("selector_rule", "i8"),  # goal_selector.rule: 0 softmax (eq. 7), 1 uniform
            ("collision_restart", "i8"),
            ("restart_phases", "i8"),
            ("goal_window", "i8"),
            ("reset_window", "i8"),
            ("readout_learn_start", "i8"),
            # rates and thresholds
            ("som_rate", "f8"),  # eta_som
            ("sigma_base", "f8"),  # neighbourhood sigma = base + scale (1 - mean psi)
            ("sigma_scale", "f8"),
            ("match_threshold", "f8"),  # theta_o
            ("readout_rate", "f8"),  # alpha, eq. 12
            ("readout_stop", "f8"),  # readout frozen once mean psi >= this
            ("beta", "f8"),  # period scale of the random trajectory, eq. 13
            ("match_decay", "f8"),
            ("predictor_rate", "f8"),  # eta_pred, eq. 19
            ("xi_rate", "f8"),  # 1 / tau_xi, eq. 20
            ("temperature", "f8"),  # gamma, eq. 7
            ("h", "f8"),  # dt / tau_dr, eqs. 8-9
            ("retina_sensor_y", "f8"),
            ("retina_sigma_x", "f8"),
            ("retina_sigma_y", "f8"),
            ("touch_threshold", "f8"),
            # fixed arrays
            ("grid", "f8", (N, 2)),  # map coordinates of each SOM unit
            ("col_x", "f8", (d.cols,)),  # retina column x
            ("row_y", "f8", (d.rows,)),  # retina row y
            ("sensor_col_x", "f8", (S,)),  # retina x of each sensor
            ("sensor_row_y", "f8", (S,)),  # retina y of each sensor (the body map's)
            ("W_rr_T", "f8", (n, n)),  # recurrent weights W_rr (eq. 10), transposed
            ("W_gr", "f8", (N, n)),  # goal-to-reservoir weights, one row per goal
            ("lower", "f8", (J,)),  # theta = lower + u * scale (rad)
            ("scale", "f8", (J,)),
            ("rest", "f8", (J,)),  # reset-window command (rad)
        ],
        align=True,
    )


def state_dtype(d: Dims) -> np.dtype:
    """Everything that changes during a run."""
    N, D, J, n = d.n_goals, d.pixels, d.n_joints, d.n_units
    return np.dtype(
        [
            # trial loop
            ("timestep", "i8"),  # timesteps done
            ("reset_count", "i8"),  # reset-window steps done in this trial
            ("active_count", "i8"),  # goal-window (active) steps done in this trial
            ("goal", "i8"),  # the trial's goal, -1 if none
            ("goal_chosen", "i8"),  # 1 once this trial's goal is chosen
            ("body_stepped", "i8"),  # 1 if the last timestep asked for a body step
            ("body_step_active", "i8"),  # 1 if that body step was an active step's
            ("trial_start", "i8"),  # timestep of this trial's first reset step
            ("prediction", "f8"),  # the predictor's output for this trial, psi . g
            # the last ended trial
            ("ended_goal", "i8"),
            ("ended_matched", "i8"),
            ("ended_steps", "i8"),  # active steps of that trial
            ("psi_before", "f8", (N,)),  # psi before that trial's update
            # modes
            ("forced", "i8"),  # CHOOSE, NO_GOAL or a goal index (recall)
            ("learning", "i8"),  # 0: nothing learns (random behaviour, recall)
            ("exploration", "i8"),  # 0: command = readout only (recall)
            # goal generator
            ("W_som", "f8", (N, D)),  # prototypes w_j
            ("image_prev", "f8", (D,)),  # touch retina of the last body step
            ("delta", "f8", (D,)),  # its change since the body step before
            ("delta_prev", "f8", (D,)),  # the change seen by the SOM's previous step
            ("x", "f8", (D,)),  # SOM input
            ("x_hat", "f8", (D,)),  # x / |x|
            ("image", "f8", (D,)),  # scratch: the newest retina
            ("col_scratch", "f8", (d.cols,)),  # scratch of encode_touch
            ("y", "f8", (N,)),  # activations, eq. 4
            ("neighbourhood", "f8", (N,)),  # gaussian around the winner
            ("o", "f8", (N,)),  # thresholded winner (goal-outcome pattern)
            # goal selector
            ("discovered", "u1", (N,)),
            # motor controller
            ("pot", "f8", (n,)),  # reservoir potentials, eq. 8
            ("a", "f8", (n,)),  # reservoir activations, eq. 9
            ("drive", "f8", (n,)),  # scratch: W_rr a
            ("W_out", "f8", (J, n)),  # readout weights
            ("z", "f8", (J,)),  # readout, eq. 11
            ("noise", "f8", (J,)),  # random trajectory, eq. 13
            ("freqs", "f8", (J,)),
            ("osc_t", "i8"),  # phase index of the random trajectory
            ("osc_fresh", "i8"),  # 1: created this timestep, does not advance yet
            ("restarts", "i8"),  # collision restarts so far (a readout)
            ("command", "f8", (J,)),  # last motor command u, before the body clips it
            ("action", "f8", (J,)),  # last command in radians (lower + u * scale)
            ("remembered", "f8", (J,)),  # scratch: the kept posture (remembered_posture)
            ("targets", "f8", (N, J)),  # goal postures d_j in command units (nan: none)
            ("has_target", "u1", (N,)),
            ("match_mean", "f8", (N,)),  # leaky match average per goal
            # predictor
            ("psi", "f8", (N,)),  # competence, eq. 19
            ("xi", "f8", (N,)),  # competence improvement, eq. 20
            # random streams
            ("rng_key", "u8", (N_STREAMS,)),
            ("rng_counter", "u8", (N_STREAMS,)),
        ],
        align=True,
    )
