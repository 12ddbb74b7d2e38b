"""The trial loop of reference §3, driven with hand-made touch (no body)."""

import copy

import numpy as np

from mjgoals.agent.agent import (
    BODY_STEP,
    FORCED,
    TRIAL_END,
    Agent,
)
from mjgoals.config import load_config

REST = np.zeros(6)
NO_TOUCH = np.zeros(30)


def _agent(seed=0):
    return Agent(load_config(sets=["body.mode=kinematic"]), seed)


def _touch_at(i, value=1.0):
    t = np.zeros(30)
    t[i] = value
    return t


def test_a_trial_without_goals_is_10_rest_steps_then_100_active_steps():
    agent = _agent()
    statuses, actions = [], []
    while True:
        s = agent.step(NO_TOUCH, REST)
        statuses.append(s)
        if s == TRIAL_END:
            break
        actions.append(agent.action.copy())
    assert len(statuses) == 110 and statuses.count(TRIAL_END) == 1
    goal, matched, steps, start = agent.last_trial()
    assert (goal, matched, steps, start) == (-1, False, 100, 1)
    actions = np.array(actions)
    assert not actions[:10].any()  # the reset window commands the rest posture
    assert actions[10:].any() and (np.abs(actions[10:]) <= 0.5 * np.pi * 1.4).all()
    assert not agent.predictor.xi.any()  # no goal, no xi update
    assert agent.step(NO_TOUCH, REST) == BODY_STEP  # the next trial starts with a rest step


def _run_trial(agent, touch_schedule):
    """Step one whole trial; touch_schedule(active_step_index) gives the touch to pass in."""
    k = 0
    reset = agent.cfg.run.reset_window
    while True:
        active = k - reset
        touch = touch_schedule(active) if active >= 0 else NO_TOUCH
        if agent.step(touch, np.full(6, 0.3)) == TRIAL_END:
            return k + 1
        k += 1


def test_a_touch_onset_matches_the_goal_whose_prototype_it_fits():
    onset = 5  # the body step before active step 5 touched sensor 15
    schedule = lambda a: _touch_at(15) if a >= onset else NO_TOUCH  # noqa: E731
    probe = _agent()
    probe.ctr[FORCED] = 7
    _run_trial(copy.deepcopy(probe), schedule)
    # find the SOM input at the onset step and make it goal 7's prototype
    grab = copy.deepcopy(probe)
    for _ in range(10 + onset + 1):
        grab.step(schedule(_ - 10) if _ >= 10 else NO_TOUCH, np.full(6, 0.3))
    xhat = grab.goal_generator.xhat.copy()
    assert xhat.any()
    agent = copy.deepcopy(probe)
    agent.goal_generator.weights[7] = xhat
    n = _run_trial(agent, schedule)
    goal, matched, steps, _ = agent.last_trial()
    assert matched and goal == 7 and steps == onset + 1 and n == 10 + onset + 1
    assert np.isclose(agent.predictor.psi[7], 0.35)  # eq. 19 from psi = 0
    assert np.isclose(agent.predictor.xi[7], 0.2 * 1.0)  # eq. 20, tau_xi = 5
    assert np.isclose(agent.motor_controller.match_mean[7], 0.9)
    mc = agent.motor_controller
    assert mc.has_target[7] and np.allclose(mc.targets[7] * mc.scale, 0.3)  # posture stored


def test_readout_learns_from_the_12th_active_step_when_the_goal_has_a_target():
    agent = _agent()
    agent.ctr[FORCED] = 3
    mc = agent.motor_controller
    mc.targets[3] = 0.5
    mc.has_target[3] = True
    for _ in range(10):
        agent.step(NO_TOUCH, REST)
    changed = []
    while True:
        before = mc.W_out.copy()
        if agent.step(NO_TOUCH, REST) == TRIAL_END:
            changed.append(not np.array_equal(before, mc.W_out))
            break
        changed.append(not np.array_equal(before, mc.W_out))
    assert len(changed) == 100
    assert not any(changed[:11]) and all(changed[11:])


def test_goal_is_selected_once_per_trial_among_discovered_goals():
    agent = _agent(3)
    agent.goal_selector.discovered[[4, 9]] = True
    goals = []
    for _ in range(40):
        agent.draw_trial_randoms()
        _run_trial(agent, lambda a: NO_TOUCH)
        goals.append(agent.last_trial()[0])
    assert set(goals) == {4, 9}
