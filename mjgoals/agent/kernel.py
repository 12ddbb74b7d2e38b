"""The trial loop: one compiled timestep, in the order of ``docs/model.md`` (Trial loop).

``trial_step(params, state, memo, touch, posture, collided)`` is one timestep. ``params`` and
``state`` are the agent's one-element record arrays (``mjgoals.agent.state``), ``memo`` its
:class:`mjgoals.agent.motor_controller.ReservoirMemo` (a cache: results do not depend on what
it holds); ``touch`` (S,) and
``posture`` (J,) rad are the last body step's, ``collided`` says whether that body step
self-collided. It returns REST_STEP or ACTIVE_STEP (then ``state.action`` (J,) rad is the next
command for the body) or TRIAL_END (no body step this timestep), or BAD_INPUT if a shape is
wrong (nothing is done).

A trial is ``reset_window`` rest steps, then at most ``goal_window`` active steps; a goal match
ends it early. The body is outside: the agent sees it only through these arguments.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mjgoals.agent.goal_generator import observe_touch, som_input, som_learn, som_step
from mjgoals.agent.goal_selector import select_goal, update_discovered
from mjgoals.agent.motor_controller import (
    noise_step,
    readout,
    readout_learn,
    reservoir_step_memo,
    restart_noise,
    update_target,
)
from mjgoals.agent.predictor import predictor_update
from mjgoals.agent.state import (
    ACTIVE_STEP,
    BAD_INPUT,
    CHOOSE,
    MEMORY_COMMAND,
    MIX_MATCH_MEAN,
    NO_GOAL,
    REST_STEP,
    RULE_CODE,
    STREAM_EXPLORATION,
    STREAM_RESTART,
    STREAM_SELECTION,
    TRATE_MATCH_MEAN,
    TRIAL_END,
    uniform,
)


@njit(cache=True)
def remembered_posture(p, s, posture, out):
    """The posture the agent keeps of the last body step, in command units (out (J,)): the
    motor command before the joint limits clip it (posture_memory "command", the code) or the
    reached joint angles unscaled, (theta - lower) / scale ("reached")."""
    if p.posture_memory == MEMORY_COMMAND:
        for j in range(out.shape[0]):
            out[j] = s.command[j]
    else:
        for j in range(out.shape[0]):
            out[j] = (posture[j] - p.lower[j]) / p.scale[j]


@njit(cache=True)
def choose_goal(p, s):
    """Once per trial, at its first active step: the goal (paper eq. 7) and a fresh random
    trajectory (new frequencies, t = 0, n = 0, not advanced on this step)."""
    if s.forced == CHOOSE:
        coin = uniform(s, STREAM_SELECTION)
        s.goal = select_goal(
            s.xi, s.discovered, p.discovered_only == 1, p.temperature, coin, p.selector_rule
        )
    elif s.forced == NO_GOAL:
        s.goal = -1
    else:
        s.goal = s.forced
    s.goal_chosen = 1
    for j in range(s.freqs.shape[0]):
        s.freqs[j] = uniform(s, STREAM_EXPLORATION)
        s.noise[j] = 0.0
    s.osc_t = 0
    s.osc_fresh = 1


@njit(cache=True)
def goal_generator_step(p, s, mean_psi):
    """SOM on the positive touch change (paper eqs. 4-6); sets s.o."""
    g = s.goal
    if som_input(s.delta, s.delta_prev, s.x, p.input_change):
        sigma = max(p.sigma_base + p.sigma_scale * (1.0 - mean_psi), 1e-6)
        win = som_step(
            s.W_som, s.x, s.x_hat, s.y, s.neighbourhood, s.o, p.grid, sigma, p.match_threshold
        )
    else:
        s.neighbourhood[:] = 0.0
        s.o[:] = 0.0
        win = -1
    if s.learning == 1 and win >= 0:
        if p.learning_rule == RULE_CODE:
            rate = p.som_rate * (1.0 - (s.psi[g] if g >= 0 else 0.0))
        else:
            rate = 1.0 - mean_psi
        radius = p.sigma_scale * (1.0 - mean_psi)
        som_learn(
            s.W_som, s.x_hat, s.neighbourhood, p.grid, s.psi, rate, p.learning_rule, win, radius
        )


@njit(cache=True)
def end_trial(p, s, matched, posture):
    """Trial end: predictor (eqs. 19-20), goal-posture memory (eqs. 15-16), match average,
    then every per-trial state back to its start value."""
    g = s.goal
    for j in range(s.psi.shape[0]):
        s.psi_before[j] = s.psi[j]
    s.ended_goal = g
    s.ended_matched = 1 if matched else 0
    s.ended_steps = s.active_count
    if s.learning == 1 and g >= 0:
        m = 1.0 if matched else 0.0
        predictor_update(s.psi, s.xi, g, m, s.prediction, p.predictor_rate, p.xi_rate)
        if matched:
            if p.target_rate == TRATE_MATCH_MEAN:  # the code: match_mean before its update
                rate = 1.0 - s.match_mean[g]
            else:  # paper: the competence, as just updated by this trial's match
                rate = 1.0 - s.psi[g]
            remembered_posture(p, s, posture, s.remembered)
            update_target(s.targets, s.has_target, g, s.remembered, rate)
        s.match_mean[g] += p.match_decay * (m - s.match_mean[g])
    s.goal_chosen = 0
    s.active_count = 0
    s.reset_count = 0
    s.pot[:] = 0.0
    s.a[:] = 0.0
    s.z[:] = 0.0
    s.noise[:] = 0.0
    s.image_prev[:] = 0.0


@njit(cache=True)
def motor_step(p, s, memo):
    """Reservoir (eqs. 8-9; the trial's k-th step, k = active steps - 1, through ``memo``),
    readout (eq. 11), random trajectory (eq. 13) and their mix (eq. 14) into the next
    command."""
    g = s.goal
    k = s.active_count - 1
    reservoir_step_memo(p.W_rr_T, p.W_gr, g, s.pot, s.a, p.h, s.drive, k, memo)
    readout(s.W_out, s.a, s.z, p.readout_rectify == 1)
    if s.osc_fresh == 1:
        s.osc_fresh = 0
    else:
        noise_step(s.noise, s.freqs, s.osc_t, p.beta, p.noise)
        s.osc_t += 1
    if s.exploration == 0:
        m = 1.0
    elif g < 0:
        m = 0.0
    elif p.mix_weight == MIX_MATCH_MEAN:
        m = s.match_mean[g]
    else:
        m = s.psi[g]
    for j in range(s.command.shape[0]):
        u = m * s.z[j] + (1.0 - m) * s.noise[j]
        s.command[j] = u
        s.action[j] = p.lower[j] + u * p.scale[j]


@njit(cache=True)
def trial_step(params, state, memo, touch, posture, collided):
    """One timestep of the trial loop (docs/model.md). See the module docstring."""
    p = params[0]
    s = state[0]
    if touch.shape[0] != p.sensor_col_x.shape[0] or posture.shape[0] != p.lower.shape[0]:
        return BAD_INPUT
    s.timestep += 1
    # 1. what the last body step did: its touch, and a self-collision restart
    if s.body_stepped == 1:
        observe_touch(p, s, touch)
        if collided and s.body_step_active == 1 and p.collision_restart == 1:
            remembered_posture(p, s, posture, s.remembered)
            s.osc_t = restart_noise(
                s.noise, s.freqs, s.remembered, s, STREAM_RESTART, p.restart_phases
            )
            s.osc_fresh = 0
            s.restarts += 1
        s.body_stepped = 0
    # 2. reset window: the SOM sees a zero input, the body rests
    if s.reset_count < p.reset_window:
        s.neighbourhood[:] = 0.0
        s.o[:] = 0.0
        s.delta_prev[:] = 0.0
        if s.reset_count == 0:
            s.trial_start = s.timestep
        s.reset_count += 1
        for j in range(s.action.shape[0]):
            s.action[j] = p.rest[j]
            s.command[j] = (p.rest[j] - p.lower[j]) / p.scale[j]
        s.body_stepped = 1
        s.body_step_active = 0
        return REST_STEP
    # 3. active step: discovered goals, the trial's goal, its prediction
    if s.learning == 1:
        update_discovered(s.discovered, s.o)
    if s.goal_chosen == 0:
        choose_goal(p, s)
    g = s.goal
    if s.active_count == 0:
        s.prediction = s.psi[g] if g >= 0 else 0.0
    mean_psi = s.psi.mean()
    # 4. Goal Generator
    goal_generator_step(p, s, mean_psi)
    # 5. readout learning toward the goal's stored posture (eq. 12)
    if (
        s.learning == 1
        and g >= 0
        and s.active_count > p.readout_learn_start
        and s.has_target[g] == 1
        and mean_psi < p.readout_stop
    ):
        readout_learn(s.W_out, s.a, s.z, s.targets[g], p.readout_rate, p.readout_rectify == 1)
    s.active_count += 1
    # 6. a match (eq. 17) or the end of the goal window ends the trial
    matched = g >= 0 and s.o[g] > 0.0
    if matched or s.active_count >= p.goal_window:
        end_trial(p, s, matched, posture)
        return TRIAL_END
    # 7. the next motor command
    motor_step(p, s, memo)
    s.body_stepped = 1
    s.body_step_active = 1
    return ACTIVE_STEP


@njit(cache=True)
def change_since(current, previous):
    """Frobenius norm of current - previous (2-D arrays of one shape); then previous <- current.
    The runner's per-trial weight-change log, without temporaries."""
    total = 0.0
    for i in range(current.shape[0]):
        for j in range(current.shape[1]):
            d = current[i, j] - previous[i, j]
            total += d * d
            previous[i, j] = current[i, j]
    return np.sqrt(total)
