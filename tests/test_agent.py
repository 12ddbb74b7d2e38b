"""The trial loop (docs/model.md), driven with hand-made touch and scripted collision flags."""

import copy

import numpy as np
import pytest

from mjgoals.agent.agent import ACTIVE_STEP, REST_STEP, TRIAL_END, Agent, BodySpec
from mjgoals.agent.state import CONSUMERS, consumer_seed
from mjgoals.body.model import JOINT_RANGES
from mjgoals.config import load_config

REST = np.zeros(6)
NO_TOUCH = np.zeros(30)
BODY = BodySpec(30, JOINT_RANGES[:, 0], JOINT_RANGES[:, 1], np.zeros(6))


def _agent(seed=0, *sets):
    return Agent(load_config(sets=["body.mode=kinematic", *sets]), seed, BODY)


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
    assert statuses[:10] == [REST_STEP] * 10 and statuses[10:109] == [ACTIVE_STEP] * 99
    last = agent.last_trial()
    assert (last.goal, last.matched, last.steps, last.start) == (-1, False, 100, 1)
    actions = np.array(actions)
    assert not actions[:10].any()  # the reset window commands the rest posture
    assert actions[10:].any() and (np.abs(actions[10:]) <= 0.5 * np.pi * 1.4).all()
    assert not agent.improvement.any()  # no goal, no xi update
    assert agent.step(NO_TOUCH, REST) == REST_STEP  # the next trial starts with a rest step
    assert agent.timestep == 111


def _run_trial(agent, touch_schedule, posture=None, collided=None):
    """Step one whole trial; touch_schedule(active_step_index) gives the touch to pass in,
    collided(active_step_index) the collision flag. Returns the number of timesteps."""
    k = 0
    reset = agent.cfg.run.reset_window
    posture = np.full(6, 0.3) if posture is None else posture
    while True:
        active = k - reset
        touch = touch_schedule(active) if active >= 0 else NO_TOUCH
        col = bool(collided(active)) if (collided is not None and active >= 0) else False
        if agent.step(touch, posture, col) == TRIAL_END:
            return k + 1
        k += 1


def _force(agent, goal):
    agent.state[0]["forced"] = goal


def _matching_agent(onset=5, goal=7, sets=()):
    """An agent whose goal ``goal`` prototype is the SOM input of a touch onset at sensor 15
    before active step ``onset``; returns (agent, schedule)."""
    schedule = lambda a: _touch_at(15) if a >= onset else NO_TOUCH  # noqa: E731
    probe = _agent(0, *sets)
    _force(probe, goal)
    grab = copy.deepcopy(probe)
    for k in range(10 + onset + 1):
        grab.step(schedule(k - 10) if k >= 10 else NO_TOUCH, np.full(6, 0.3))
    xhat = grab.state[0]["x_hat"].copy()
    assert xhat.any()
    agent = copy.deepcopy(probe)
    agent.som_weights[goal] = xhat
    return probe, agent, schedule


def test_a_touch_onset_matches_the_goal_whose_prototype_it_fits():
    onset = 5  # the body step before active step 5 touched sensor 15
    probe, agent, schedule = _matching_agent(onset)
    # with its random initial prototype, the goal is not matched by the same touch
    untrained = copy.deepcopy(probe)
    assert _run_trial(untrained, schedule) == 110 and not untrained.last_trial().matched
    n = _run_trial(agent, schedule)
    last = agent.last_trial()
    assert last.matched and last.goal == 7 and last.steps == onset + 1 and n == 10 + onset + 1
    assert np.isclose(agent.competence[7], 0.35)  # eq. 19 from psi = 0
    assert np.isclose(agent.improvement[7], 0.2 * 1.0)  # eq. 20, tau_xi = 5
    assert np.isclose(agent.match_mean[7], 0.9)
    assert agent.has_target[7]


def test_posture_memory_command_stores_the_unclipped_command_reached_the_body_posture():
    onset = 5
    reached = np.full(6, 0.3)
    for memory in ("command", "reached"):
        _, agent, schedule = _matching_agent(
            onset, sets=(f"motor_controller.posture_memory={memory}",)
        )
        commands = []
        k = 0
        while True:  # the same trial as _run_trial, keeping every command
            touch = schedule(k - 10) if k >= 10 else NO_TOUCH
            if agent.step(touch, reached) == TRIAL_END:
                break
            commands.append(agent.state[0]["command"].copy())
            k += 1
        assert agent.last_trial().matched
        stored = agent.state[0]["targets"][7]
        if memory == "command":  # the command of the body step whose touch matched
            assert np.array_equal(stored, commands[-1])
            assert not np.allclose(stored, reached / BODY.upper)
        else:
            assert np.allclose(stored, reached / (BODY.upper - BODY.lower))
            assert np.allclose(agent.target_postures()[7], reached)


def test_readout_learns_from_the_12th_active_step_when_the_goal_has_a_target():
    agent = _agent()
    _force(agent, 3)
    s = agent.state[0]
    s["targets"][3] = 0.5
    s["has_target"][3] = 1
    for _ in range(10):
        agent.step(NO_TOUCH, REST)
    changed = []
    while True:
        before = agent.readout_weights.copy()
        code = agent.step(NO_TOUCH, REST)
        changed.append(not np.array_equal(before, agent.readout_weights))
        if code == TRIAL_END:
            break
    assert len(changed) == 100
    assert not any(changed[:11]) and all(changed[11:])


def test_goal_is_selected_once_per_trial_among_discovered_goals():
    agent = _agent(3)
    agent.state[0]["discovered"][[4, 9]] = 1
    goals = []
    for _ in range(40):
        _run_trial(agent, lambda a: NO_TOUCH)
        goals.append(agent.last_trial().goal)
    assert set(goals) == {4, 9}


# ----------------------------------------------------------------------- collision restart
def _noise_trace(agent, collided, steps=60):
    """Active steps of one no-goal trial: (noise, freqs, osc_t) after each step."""
    _force(agent, -2)
    out = []
    for k in range(10 + steps):
        a = k - 10
        col = collided(a) if a >= 0 else True  # flags during the reset window never count
        agent.step(NO_TOUCH, np.full(6, 0.3), col)
        s = agent.state[0]
        if a >= 0:
            out.append((s["noise"].copy(), s["freqs"].copy(), int(s["osc_t"])))
    return out


def test_collision_restart_happens_at_a_collision_and_not_otherwise():
    hit = 20  # the body step of active step 20 self-collided: the flag comes with step 21
    agent = _agent(1)
    trace = _noise_trace(agent, lambda a: a == hit + 1)
    # a flag at the first active step is about the last rest step's body step: no restart
    quiet_agent = _agent(1)
    quiet = _noise_trace(quiet_agent, lambda a: a == 0)
    assert agent.restarts == 1 and quiet_agent.restarts == 0
    for k in range(hit + 1):  # identical until the collision is reported
        assert np.array_equal(trace[k][0], quiet[k][0])
    noise, freqs, t = trace[hit + 1]
    assert not np.array_equal(freqs, quiet[hit + 1][1])  # new frequencies
    assert 1 <= t <= 100  # a random phase index in [0, 100), advanced once
    # the restart starts from the kept posture (the last command) and advances one step
    start = trace[hit][0] * 1.0  # command = noise when there is no goal
    phase = 2 * np.pi * freqs * (t - 1) / 50.0
    expect = np.tanh(start + 0.01 * (-start - 5.0 * np.sin(phase + np.pi)))
    assert np.allclose(noise, expect)


def test_collision_restart_switch_off_reproduces_the_behaviour_without_collisions():
    flags = lambda a: a % 3 == 0  # noqa: E731
    off = _agent(2, "motor_controller.collision_restart=false")
    ref = _agent(2, "motor_controller.collision_restart=false")
    trace_off, trace_ref = _noise_trace(off, flags), _noise_trace(ref, lambda a: False)
    assert off.restarts == 0
    for (n1, f1, t1), (n2, f2, t2) in zip(trace_off, trace_ref, strict=True):
        assert np.array_equal(n1, n2) and np.array_equal(f1, f2) and t1 == t2
    # and with the default (on) the same flags restart on every flagged active step
    on = _agent(2)
    _noise_trace(on, flags)
    assert on.restarts == len([a for a in range(1, 60) if flags(a)])


def test_restart_and_selection_streams_do_not_shift_each_other():
    # goal choices over many trials are the same whether or not collisions restart the noise
    goals = []
    for flags in (lambda a: False, lambda a: a % 2 == 0):
        agent = _agent(5)
        agent.state[0]["discovered"][:] = 1
        seq = []
        for _ in range(15):
            _run_trial(agent, lambda a: NO_TOUCH, collided=flags)
            seq.append(agent.last_trial().goal)
        goals.append(seq)
    assert goals[0] == goals[1]


# ----------------------------------------------------------------------- seeds and state
def test_each_consumer_has_its_own_seed_child():
    root = np.random.SeedSequence(7)
    kids = root.spawn(len(CONSUMERS))
    for i, name in enumerate(CONSUMERS):
        assert np.array_equal(
            consumer_seed(root, name).generate_state(4), kids[i].generate_state(4)
        )
    # a consumer that draws more (a larger reservoir) shifts no other stream
    a, b = _agent(7), _agent(7, "motor_controller.reservoir_size=150")
    assert np.array_equal(a.som_weights, b.som_weights)
    assert np.array_equal(a.state[0]["rng_key"], b.state[0]["rng_key"])


def _drive(agent, inputs):
    codes, actions = [], []
    for touch, posture, col in inputs:
        codes.append(agent.step(touch, posture, col))
        actions.append(agent.action.copy())
    return codes, np.array(actions)


def test_state_dict_round_trip_continues_identically():
    from mjgoals.task import make_env

    cfg = load_config(sets=["body.mode=kinematic"])
    env = make_env(cfg)
    agent = Agent.for_env(cfg, 11, env)
    physics, task = env.physics, env.task
    touch, posture = np.zeros(30), physics.data.qpos[:6]
    inputs = []
    for t in range(6000):  # learn a little, then record the inputs of 2000 more timesteps
        col = t % 17 == 0
        if t >= 4000:
            inputs.append((touch.copy(), posture.copy(), col))
        if t == 4000:
            saved = agent.state_dict()
        if agent.step(touch, posture, col) == TRIAL_END:
            physics.set_posture(np.zeros(6))
        else:
            touch = task.fast_step(physics, agent.action)
    assert agent.has_target.any()
    assert all(isinstance(v, np.ndarray) and v.dtype != object for v in saved.values())
    fresh = Agent.for_env(cfg, 11, env)
    fresh.load_state_dict(saved)
    twin = Agent.from_state_dict(cfg, 11, fresh.body, saved)
    c1, a1 = _drive(fresh, inputs)
    c2, a2 = _drive(twin, inputs)
    assert c1 == c2 and np.array_equal(a1, a2)
    final = agent.state_dict()
    for k, v in fresh.state_dict().items():
        assert np.array_equal(v, final[k], equal_nan=True), k


def test_load_state_dict_names_the_bad_key():
    agent = _agent()
    d = agent.state_dict()
    missing = dict(d)
    del missing["W_out"]
    with pytest.raises(ValueError, match="missing key 'W_out'"):
        agent.load_state_dict(missing)
    with pytest.raises(ValueError, match="'psi' has shape"):
        agent.load_state_dict({**d, "psi": np.zeros(24)})
    with pytest.raises(ValueError, match="unknown key 'nope'"):
        agent.load_state_dict({**d, "nope": np.zeros(1)})
    with pytest.raises(ValueError, match="'timestep' has dtype"):
        agent.load_state_dict({**d, "timestep": np.array(1.5)})
    assert agent.timestep == 0  # nothing was loaded


def test_bad_inputs_are_refused():
    agent = _agent()
    with pytest.raises(ValueError, match=r"touch must be a float64 array of shape \(30,\)"):
        agent.step(np.zeros(29), REST)
    with pytest.raises(ValueError, match="posture"):
        agent.step(NO_TOUCH, np.zeros(6, np.float32))
    assert agent.stepper(np.zeros(29), REST, False) == 3  # the kernel refuses too (BAD_INPUT)
    assert agent.timestep == 0
    with pytest.raises(ValueError, match="lower < upper"):
        BodySpec(30, np.zeros(6), np.zeros(6), np.zeros(6))
    with pytest.raises(ValueError, match="rest posture"):
        BodySpec(30, np.zeros(6), np.ones(6), np.full(6, 2.0))


def test_the_agent_imports_nothing_from_the_body():
    import ast
    from pathlib import Path

    import mjgoals.agent

    for path in Path(mjgoals.agent.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            else:
                continue
            for name in names:
                assert not name.startswith(
                    ("mjgoals.body", "mjgoals.task", "mujoco", "dm_control")
                ), (
                    path.name,
                    name,
                )
