"""The agent learns on a body it was not written for: 40 sensors, shifted joint ranges."""

import dm_env
import numpy as np
import pytest
from dm_env import specs

from mjgoals.agent.agent import TRIAL_END, Agent
from mjgoals.body.model import JOINT_RANGES, chain_points_at, forward_kinematics, sensor_arclengths
from mjgoals.body.touch import GaussianTouch
from mjgoals.config import load_config


class ShiftedBody(dm_env.Environment):
    """A kinematic planar body with ``n_sensors`` touch sensors whose joint coordinates are
    shifted: theta_env = theta_geometry + shift, range shortened to 95%. Rest = lower limits."""

    def __init__(self, n_sensors=40):
        self.n_sensors = n_sensors
        self.shift = np.array([-0.4, 0.3, -0.2, 0.5, -0.3, 0.1])
        self.lower = self.shift.copy()
        self.upper = self.shift + 0.95 * JOINT_RANGES[:, 1]
        self.touch = GaussianTouch(gap=n_sensors // 4, n_sensors=n_sensors)
        self.arclengths = sensor_arclengths("uniform", n_sensors)
        self.q = self.lower.copy()

    def _obs(self):
        pts = forward_kinematics(self.q - self.shift)
        sensors = np.ascontiguousarray(chain_points_at(pts, self.arclengths))
        hands = np.ascontiguousarray(pts[[0, 7]])
        return {"joint_angles": self.q.copy(), "touch": self.touch.compute(sensors, hands)}

    def reset(self):
        self.q = self.lower.copy()
        return dm_env.restart(self._obs())

    def step(self, action):
        self.q = np.clip(np.asarray(action, float), self.lower, self.upper)
        return dm_env.transition(0.0, self._obs())

    def action_spec(self):
        return specs.BoundedArray((6,), np.float64, self.lower, self.upper, "target")

    def observation_spec(self):
        return {
            "joint_angles": specs.Array((6,), np.float64),
            "touch": specs.Array((self.n_sensors,), np.float64),
        }


def test_agent_reads_its_body_from_the_env():
    env = ShiftedBody()
    agent = Agent.for_env(load_config(), 0, env)
    assert agent.body.n_sensors == 40 and agent.params[0]["sensor_col_x"].shape == (40,)
    assert np.allclose(agent.body.lower, env.lower) and np.allclose(agent.body.rest, env.lower)
    assert np.allclose(agent.params[0]["scale"], env.upper - env.lower)
    with pytest.raises(ValueError, match=r"shape \(40,\)"):
        agent.step(np.zeros(30), env.lower.copy())


@pytest.mark.slow
def test_agent_learns_on_a_40_sensor_body_with_shifted_joint_ranges():
    env = ShiftedBody()
    cfg = load_config(sets=["body.mode=kinematic"])
    agent = Agent.for_env(cfg, 3, env)
    obs = env.reset().observation
    touch, posture = obs["touch"], obs["joint_angles"]
    actions = []
    for _ in range(70_000):
        if agent.step(touch, posture) == TRIAL_END:
            obs = env.reset().observation  # the rest posture between trials
        else:
            actions.append(agent.action.copy())
            obs = env.step(agent.action).observation
        touch, posture = obs["touch"], obs["joint_angles"]
    psi = agent.competence
    assert agent.discovered.sum() >= 15
    assert (psi >= 0.9).sum() >= 5, psi.round(2)
    # commands are in the env's joint coordinates: the rest command is the shifted lower limit
    actions = np.array(actions)
    assert np.allclose(actions[:10], env.lower)
    # learnt skills recall on this body too
    hits = [agent.recall(int(g), env).matched for g in np.flatnonzero(psi >= 0.9)]
    assert np.mean(hits) >= 0.6, hits
