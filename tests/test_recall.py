"""Goal recall through the env's public interface (mjgoals.agent.recall)."""

import numpy as np
import pytest

from mjgoals.agent.recall import recall
from mjgoals.config import load_config
from mjgoals.run.checkpoint import load_agent
from mjgoals.run.runner import run
from mjgoals.task import make_env


@pytest.fixture(scope="module")
def learnt(tmp_path_factory):
    out = tmp_path_factory.mktemp("recall") / "run"
    # goal postures as reached (the recall of the default "command" memory, which stores
    # commands beyond the joint limits, is measured in the README)
    sets = ["body.mode=kinematic", "run.timesteps=60000", "run.seed=1"]
    run(
        load_config(sets=[*sets, "motor_controller.posture_memory=reached"]),
        out,
        progress=False,
    )
    agent = load_agent(out)
    return agent, make_env(agent.cfg)


def test_recall_of_competent_goals_matches_and_leaves_the_agent_alone(learnt):
    agent, env = learnt
    before = agent.state_dict()
    competent = np.flatnonzero(agent.competence >= 0.9)
    assert competent.size >= 3
    results = [recall(agent, int(g), env) for g in competent]
    assert np.mean([r.matched for r in results]) >= 0.8
    for r in results:
        assert r.joint_angles.shape == (r.steps, 6) and r.touch.shape == (r.steps, 30)
        assert np.allclose(r.joint_angles[0], 0.0)  # the rest posture, then the skill
    after = agent.state_dict()
    assert all(np.array_equal(before[k], after[k], equal_nan=True) for k in before)


def test_recall_max_steps_and_start_posture(learnt):
    agent, env = learnt
    g = int(np.argmax(agent.competence))
    r = recall(agent, g, env, max_steps=3)
    assert r.steps <= 3 and len(r.joint_angles) == r.steps
    start = np.array([0.3, 0.2, 0.1, 0.25, 0.15, 0.05])
    r = recall(agent, g, env, start_posture=start)
    assert np.allclose(r.joint_angles[0], start)  # the reset window held the start posture
    # the controller has no proprioceptive input: in kinematic mode the skill's commands, and
    # so its postures, do not depend on where it started
    full = recall(agent, g, env)
    assert np.allclose(r.joint_angles[1:], full.joint_angles[1:]) and r.matched == full.matched


def test_recall_refuses_bad_arguments(learnt):
    agent, env = learnt
    with pytest.raises(ValueError, match="goal 25 out of range"):
        recall(agent, 25, env)
    with pytest.raises(ValueError, match="max_steps must be >= 1"):
        recall(agent, 0, env, max_steps=0)
    with pytest.raises(ValueError, match="start_posture must have shape"):
        recall(agent, 0, env, start_posture=np.zeros(5))
    with pytest.raises(ValueError, match="outside the joint limits"):
        recall(agent, 0, env, start_posture=np.full(6, -1.0))
