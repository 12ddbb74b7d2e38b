"""The intrinsic-goal agent: the four components wired into one timestep of the trial loop.

One call of :meth:`Agent.step` is one timestep of reference §3, in the reference's order:
reset window (``reset_window`` rest steps), goal selection once per trial, a goal window of at
most ``goal_window`` active steps, a goal match ends the trial early, and every update happens
where the authors' code does it. The body is outside: the agent gets the touch and the joint
angles of the last body step and returns the next joint-angle command (or ends the trial, in
which case no body step happens that timestep).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from numba import njit

from mjgoals.agent.goal_generator import (
    RULE_CODE,
    GoalGenerator,
    observe_touch,
    som_input,
    som_learn,
    som_step,
)
from mjgoals.agent.goal_selector import GoalSelector, select_goal
from mjgoals.agent.motor_controller import (
    MotorController,
    noise_step,
    readout,
    readout_learn,
    reservoir_step,
    update_target,
)
from mjgoals.agent.predictor import Predictor, predictor_update
from mjgoals.body.model import N_SENSORS, REST_POSTURE
from mjgoals.config import Config

# agent_step return codes
BODY_STEP = 0  # ``action`` holds the next command: step the body, pass back its touch/posture
TRIAL_END = 1  # the trial ended this timestep; no body step

# integer state (ctr) slots
TIMESTEP, RWC, GWC, SEL, SELECTED, PENDING, OSC_T, OSC_FRESH = range(8)
TRIAL_START, MATCHED, ENDED_GOAL, FORCED, LEARNING, EXPLORATION, ENDED_STEPS = range(8, 15)
N_CTR = 15
FORCE_SELECT = -1  # FORCED value: the goal selector chooses
FORCE_NONE = -2  # no goal at all (random motor behaviour)

# integer parameter (ipar) slots
(
    P_INPUT,
    P_RULE,
    P_NOISE,
    P_MIX,
    P_TRATE,
    P_RECTIFY,
    P_DISC_ONLY,
    P_GOAL_WINDOW,
    P_RESET_WINDOW,
    P_LEARN_START,
) = range(10)
# float parameter (fpar) slots
(
    F_SOM_LR,
    F_NB_BASE,
    F_NB_SCALE,
    F_MATCH_TH,
    F_RO_LR,
    F_RO_STOP,
    F_BETA,
    F_MATCH_DECAY,
    F_PRED_LR,
    F_XI_RATE,
    F_TEMP,
    F_H,
) = range(12)


@njit(cache=True)
def agent_step(
    ctr,
    pred,
    ipar,
    fpar,
    touch,
    posture,
    action,
    trial_rand,
    psi_before,
    W,
    image_prev,
    delta,
    raw_last,
    x,
    xhat,
    y,
    out,
    o,
    scratch,
    grid,
    sensor_col_x,
    col_x,
    row_y,
    enc,
    discovered,
    Wrr,
    Win_t,
    zero_in,
    pot,
    a,
    Wout,
    z,
    noise,
    freqs,
    targets,
    has_target,
    match_mean,
    scale,
    psi,
    xi,
):
    """One timestep of the trial loop (reference §3). Returns BODY_STEP or TRIAL_END."""
    ctr[TIMESTEP] += 1
    if ctr[PENDING] == 1:  # encode the touch of the last body step (ref §1.4)
        observe_touch(touch, sensor_col_x, col_x, row_y, enc, image_prev, delta, scratch)
        ctr[PENDING] = 0
    learning = ctr[LEARNING] == 1
    active = ctr[RWC] >= ipar[P_RESET_WINDOW]
    if active:
        if learning:
            for j in range(o.shape[0]):
                if o[j] > 0.0:
                    discovered[j] = True
        if ctr[SELECTED] == 0:
            forced = ctr[FORCED]
            if forced == FORCE_SELECT:
                sel = select_goal(
                    xi, discovered, ipar[P_DISC_ONLY] == 1, fpar[F_TEMP], trial_rand[0]
                )
            elif forced == FORCE_NONE:
                sel = -1
            else:
                sel = forced
            ctr[SEL] = sel
            ctr[SELECTED] = 1
            for j in range(6):
                freqs[j] = trial_rand[1 + j]
                noise[j] = 0.0
            ctr[OSC_T] = 0
            ctr[OSC_FRESH] = 1
        sel = ctr[SEL]
        if ctr[GWC] == 0:
            pred[0] = psi[sel] if sel >= 0 else 0.0
        mean_psi = psi.mean()
        # Goal Generator: SOM on the positive touch change
        win = -1
        if som_input(delta, raw_last, x, ipar[P_INPUT]):
            sigma = max(fpar[F_NB_BASE] + fpar[F_NB_SCALE] * (1.0 - mean_psi), 1e-6)
            win = som_step(W, x, xhat, y, out, o, grid, sigma, fpar[F_MATCH_TH])
        else:
            out[:] = 0.0
            o[:] = 0.0
        if learning and win >= 0:
            if ipar[P_RULE] == RULE_CODE:
                rate = fpar[F_SOM_LR] * (1.0 - (psi[sel] if sel >= 0 else 0.0))
            else:
                rate = 1.0 - mean_psi
            som_learn(
                W,
                xhat,
                out,
                grid,
                psi,
                rate,
                ipar[P_RULE],
                win,
                fpar[F_NB_SCALE] * (1.0 - mean_psi),
            )
        # Motor Controller: readout learning toward the goal's stored posture (eq. 12)
        if (
            learning
            and sel >= 0
            and ctr[GWC] > ipar[P_LEARN_START]
            and has_target[sel]
            and mean_psi < fpar[F_RO_STOP]
        ):
            readout_learn(Wout, a, z, targets[sel], fpar[F_RO_LR], ipar[P_RECTIFY] == 1)
        ctr[GWC] += 1
        matched = sel >= 0 and o[sel] > 0.0  # eq. 17
        if matched or ctr[GWC] >= ipar[P_GOAL_WINDOW]:
            psi_before[:] = psi
            ctr[ENDED_GOAL] = sel
            ctr[MATCHED] = 1 if matched else 0
            ctr[ENDED_STEPS] = ctr[GWC]
            if learning and sel >= 0:
                m = 1.0 if matched else 0.0
                predictor_update(psi, xi, sel, m, pred[0], fpar[F_PRED_LR], fpar[F_XI_RATE])
                if matched:  # eqs. 15-16; the code's rate uses match_mean before its update
                    if ipar[P_TRATE] == 0:
                        rate = 1.0 - match_mean[sel]
                    else:  # paper: competence, as just updated by this trial's match
                        rate = 1.0 - psi[sel]
                    update_target(targets, has_target, sel, posture / scale, rate)
                match_mean[sel] += fpar[F_MATCH_DECAY] * (m - match_mean[sel])
            ctr[SELECTED] = 0
            ctr[GWC] = 0
            ctr[RWC] = 0
            pot[:] = 0.0
            a[:] = 0.0
            z[:] = 0.0
            noise[:] = 0.0
            image_prev[:] = 0.0
            return TRIAL_END
    else:
        out[:] = 0.0  # reset window: the SOM sees a zero input
        o[:] = 0.0
        raw_last[:] = 0.0
        if ctr[RWC] == 0:
            ctr[TRIAL_START] = ctr[TIMESTEP]
        ctr[RWC] += 1
    if active:
        sel = ctr[SEL]
        reservoir_step(Wrr, Win_t[sel] if sel >= 0 else zero_in, pot, a, fpar[F_H])
        readout(Wout, a, z, ipar[P_RECTIFY] == 1)
        if ctr[OSC_FRESH] == 1:
            ctr[OSC_FRESH] = 0
        else:
            noise_step(noise, freqs, ctr[OSC_T], fpar[F_BETA], ipar[P_NOISE])
            ctr[OSC_T] += 1
        if ctr[EXPLORATION] == 0:
            m = 1.0
        elif sel < 0:
            m = 0.0
        elif ipar[P_MIX] == 0:
            m = match_mean[sel]
        else:
            m = psi[sel]
        for j in range(6):
            action[j] = (m * z[j] + (1.0 - m) * noise[j]) * scale[j]  # eq. 14
    else:
        action[:] = 0.0
    ctr[PENDING] = 1
    return BODY_STEP


@dataclass
class RecallResult:
    """One recalled skill. joint_angles (T, 6) rad and touch (T, 30): the rest posture, then one
    row per active step's body step."""

    goal: int
    matched: bool
    steps: int
    joint_angles: np.ndarray
    touch: np.ndarray


class Agent:
    """Goal Generator + Goal Selector + Motor Controller + Predictor, with one trial-loop state.

    ``seed`` seeds a ``numpy.random.SeedSequence`` whose children initialise the SOM, the
    reservoir and readout, and (``trial_rng``) draw each trial's selection coin and noise
    frequencies.
    """

    def __init__(self, cfg: Config, seed: int | np.random.SeedSequence):
        self.cfg = cfg
        root = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        som_ss, motor_ss, trial_ss = root.spawn(3)
        n = cfg.n_goals
        gg, mc = cfg.goal_generator, cfg.motor_controller
        self.goal_generator = GoalGenerator(gg, np.random.default_rng(som_ss))
        self.goal_selector = GoalSelector(cfg.goal_selector, n)
        self.motor_controller = MotorController(
            mc, n, gg.grid_side, np.random.default_rng(motor_ss)
        )
        self.predictor = Predictor(cfg.predictor, n)
        self.trial_rng = np.random.default_rng(trial_ss)
        self.ctr = np.zeros(N_CTR, dtype=np.int64)
        self.ctr[SEL] = -1
        self.ctr[FORCED] = FORCE_NONE if cfg.run.random else FORCE_SELECT
        self.ctr[LEARNING] = 0 if cfg.run.random else 1
        self.ctr[EXPLORATION] = 1
        self.pred = np.zeros(1)
        self.ipar = np.array(
            [
                self.goal_generator.input_mode,
                self.goal_generator.rule,
                self.motor_controller.noise_kind,
                0 if mc.mix_weight == "match_mean" else 1,
                0 if mc.target_rate == "match_mean" else 1,
                int(mc.readout_rectify),
                int(cfg.goal_selector.discovered_only),
                cfg.run.goal_window,
                cfg.run.reset_window,
                mc.readout_learn_start,
            ],
            dtype=np.int64,
        )
        self.fpar = np.array(
            [
                gg.learning_rate,
                gg.neighbourhood_baseline,
                gg.neighbourhood_scale,
                gg.match_threshold,
                mc.readout_learning_rate,
                mc.readout_stop_competence,
                mc.noise_period_scale,
                mc.match_decay,
                cfg.predictor.learning_rate,
                self.predictor.xi_rate,
                cfg.goal_selector.temperature,
                self.motor_controller.h,
            ]
        )
        self.trial_rand = np.zeros(7)
        self.psi_before = np.zeros(n)
        self.action = np.zeros(6)
        self.draw_trial_randoms()
        self._bind()

    def _bind(self) -> None:
        self._args = (self.ctr, self.pred, self.ipar, self.fpar)
        self._state = (
            self.trial_rand,
            self.psi_before,
            *self.goal_generator.arrays(),
            self.goal_selector.discovered,
            *self.motor_controller.arrays(),
            self.predictor.psi,
            self.predictor.xi,
        )

    def __getstate__(self) -> dict:
        d = self.__dict__.copy()
        d.pop("_args", None)
        d.pop("_state", None)
        return d

    def __setstate__(self, d: dict) -> None:
        self.__dict__.update(d)
        self._bind()

    # -- hot path ------------------------------------------------------------------------
    def step(self, touch: np.ndarray, posture: np.ndarray) -> int:
        """One timestep. touch (30,) and posture (6,) rad are the last body step's; returns
        BODY_STEP (then ``self.action`` (6,) rad is the command) or TRIAL_END."""
        return agent_step(*self._args, touch, posture, self.action, *self._state)

    def draw_trial_randoms(self) -> None:
        """Draw the next trial's selection coin and 6 noise frequencies U[0, 1)."""
        self.trial_rand[:] = self.trial_rng.random(7)

    # -- readouts -------------------------------------------------------------------------
    @property
    def timestep(self) -> int:
        return int(self.ctr[TIMESTEP])

    def last_trial(self) -> tuple[int, bool, int, int]:
        """(goal, matched, active steps, start timestep) of the trial that just ended."""
        return (
            int(self.ctr[ENDED_GOAL]),
            bool(self.ctr[MATCHED]),
            int(self.ctr[ENDED_STEPS]),
            int(self.ctr[TRIAL_START]),
        )

    # -- goal recall (paper §5: goals as pointers to skills) -------------------------------
    def recall(
        self, goal: int, env, max_steps: int | None = None, start_posture: np.ndarray | None = None
    ) -> RecallResult:
        """Run the learnt skill for ``goal`` from the rest posture: readout only, no exploration
        noise, no learning; this agent is left unchanged. ``env`` is an environment from
        ``mjgoals.load`` (its physics is reset to the start posture)."""
        if not 0 <= goal < self.cfg.n_goals:
            raise ValueError(f"goal {goal} out of range 0..{self.cfg.n_goals - 1}")
        probe = copy.deepcopy(self)
        if max_steps is not None:
            probe.ipar[P_GOAL_WINDOW] = max_steps
        c = probe.ctr
        c[FORCED], c[LEARNING], c[EXPLORATION] = goal, 0, 0
        c[RWC], c[GWC], c[SELECTED], c[PENDING] = 0, 0, 0, 0
        for arr in (
            probe.motor_controller.pot,
            probe.motor_controller.a,
            probe.motor_controller.z,
            probe.goal_generator.image_prev,
            probe.goal_generator.delta,
            probe.goal_generator.raw_last,
            probe.goal_generator.o,
        ):
            arr[:] = 0.0
        physics, task = env.physics, env.task
        physics.set_posture(REST_POSTURE if start_posture is None else start_posture)
        touch, posture = np.zeros(N_SENSORS), physics.data.qpos[:6]  # posture: a live view
        angles, touches = [], []
        while probe.step(touch, posture) == BODY_STEP:  # reset window, then the skill
            touch = task.fast_step(physics, probe.action)
            angles.append(posture.copy())
            touches.append(touch.copy())
        _, matched, steps, _ = probe.last_trial()
        first = probe.ipar[P_RESET_WINDOW] - 1  # the last rest step, then the active steps
        return RecallResult(
            goal, matched, steps, np.array(angles[first:]), np.array(touches[first:])
        )
