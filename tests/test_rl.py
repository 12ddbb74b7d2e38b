"""The rl agent (mjgoals/agents/rl.py): PPO on a touch-novelty reward, recall from its memory."""

from __future__ import annotations

import sys
import warnings

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("torch")

from mjgoals.agents import agent_class  # noqa: E402
from mjgoals.agents.base import BodyAgent, TrainingBody  # noqa: E402
from mjgoals.benchmark import evaluate  # noqa: E402
from mjgoals.benchmark.coverage import CoverageCounter  # noqa: E402
from mjgoals.config import ConfigError, load_config  # noqa: E402
from mjgoals.errors import UserError  # noqa: E402
from mjgoals.task import make_env  # noqa: E402

SMALL = ["rl.n_steps=64", "rl.batch_size=32", "rl.n_epochs=2", "rl.net_width=16"]


def _cfg(*sets: str, mode: str = "kinematic"):
    return load_config(sets=[f"body.mode={mode}", "agent.name=rl", *SMALL, *sets])


def _body(cfg) -> TrainingBody:
    return TrainingBody(make_env(cfg), coverage=CoverageCounter())


def _agent(cfg, body, seed: int = 0):
    return agent_class("rl").create(cfg, body.spec, np.random.SeedSequence(seed))


def res_target(cfg) -> np.ndarray:
    from mjgoals.benchmark import load_targets

    return load_targets().touch[0].copy()


def _same_state(a: dict, b: dict) -> bool:
    if a.keys() != b.keys():
        return False
    for k in a:
        x, y = a[k], b[k]
        if isinstance(x, np.ndarray):
            if not (isinstance(y, np.ndarray) and x.shape == y.shape and np.array_equal(x, y)):
                return False
        elif x != y:
            return False
    return True


def test_env_passes_check_env_without_warnings():
    from gymnasium.utils.env_checker import check_env

    from mjgoals.agents.rl import TouchNovelty, TouchNoveltyEnv

    cfg = _cfg()
    body = _body(cfg)
    env = TouchNoveltyEnv(body.spec, TouchNovelty(body.spec.n_sensors), episode_steps=100)
    env.attach(body)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=True)
    # the observation part of a step is deterministic; the reward is the novelty's
    obs0, _ = env.reset(seed=3)
    assert obs0.dtype == np.float32 and env.observation_space.contains(obs0)
    assert body.timestep > 0  # check_env stepped the training body itself


def test_novelty_reward_decays_with_visits_and_is_zero_without_touch():
    from mjgoals.agents.rl import TouchNovelty

    nov = TouchNovelty(30)
    touch = np.zeros(30)
    assert nov.reward(touch) == 0.0
    touch[[4, 5, 6]] = [0.3, 1.0, 0.6]
    assert [nov.reward(touch) for _ in range(4)] == pytest.approx([1, 2**-0.5, 3**-0.5, 0.5])
    other = np.zeros(30)
    other[20] = 1.0
    assert nov.reward(other) == 1.0
    peak = TouchNovelty(30, cell="peak")
    assert peak.key(touch) == peak.key(touch * np.r_[np.ones(6), 0.1, np.ones(23)])
    assert nov.key(touch) != nov.key(touch * np.r_[np.ones(6), 0.1, np.ones(23)])


def test_short_run_counts_exact_steps_learns_and_recalls_valid_commands():
    cfg = _cfg()
    body = _body(cfg)
    agent = _agent(cfg, body)
    assert isinstance(agent, BodyAgent) and agent.name == "rl"
    w0 = agent.model.policy.action_net.weight.detach().numpy().copy()
    body.reset()
    agent.learn(body, 150)
    agent.learn(body, 0)
    assert body.timestep == agent.timestep == 150
    assert agent.updates == 2  # 150 // n_steps = 64
    assert not np.array_equal(w0, agent.model.policy.action_net.weight.detach().numpy())
    assert len(agent.memory) > 0 and body.coverage.counts.sum() > 0
    spec = body.spec
    before = agent.state_dict()
    res = evaluate(lambda t: agent.recall(t, max_steps=100), env=make_env(cfg))
    for t in (np.ones(spec.n_sensors), np.zeros(spec.n_sensors), res_target(cfg)):
        cmds = agent.recall(t, max_steps=7)
        assert cmds.ndim == 2 and cmds.shape[1] == spec.n_joints and 1 <= cmds.shape[0] <= 7
        assert np.isfinite(cmds).all() and cmds.dtype == np.float64
        assert (cmds >= spec.lower).all() and (cmds <= spec.upper).all()
    assert _same_state(before, agent.state_dict())  # recall changed nothing
    # the memory's postures reproduce their touches in kinematic mode: recall works
    assert res.success_rate > 0.05
    with pytest.raises(ValueError, match="finite"):
        agent.recall(np.full(spec.n_sensors, np.nan), max_steps=10)
    with pytest.raises(ValueError, match="max_steps"):
        agent.recall(np.ones(spec.n_sensors), max_steps=0)
    with pytest.raises(ValueError, match="timesteps"):
        agent.learn(body, -1)


def test_learning_does_not_depend_on_how_it_is_split_into_calls():
    cfg = _cfg()
    a_body, b_body = _body(cfg), _body(cfg)
    a, b = _agent(cfg, a_body), _agent(cfg, b_body)
    a.learn(a_body, 333)
    for n in (1, 63, 130, 139):  # across rollout and episode boundaries
        b.learn(b_body, n)
    assert _same_state(a.state_dict(), b.state_dict())
    assert np.array_equal(a_body.coverage.counts, b_body.coverage.counts)


def test_deterministic_given_the_seed_and_leaves_global_generators_alone():
    import torch

    cfg = _cfg()
    np.random.seed(123)
    torch.manual_seed(7)
    outer_np, outer_torch = np.random.get_state()[1].copy(), torch.get_rng_state().clone()
    states = []
    for seed in (0, 0, 1):
        body = _body(cfg)
        agent = _agent(cfg, body, seed)
        agent.learn(body, 140)
        states.append(agent.state_dict())
    assert _same_state(states[0], states[1])
    assert not _same_state(states[0], states[2])
    assert np.array_equal(np.random.get_state()[1], outer_np)
    assert torch.equal(torch.get_rng_state(), outer_torch)


def test_state_round_trip_continues_bit_identically_at_an_episode_boundary():
    cfg = _cfg()
    ref_body = _body(cfg)
    ref = _agent(cfg, ref_body)
    ref.learn(ref_body, 200)  # two whole episodes, mid-rollout (200 = 3 * 64 + 8)
    state = ref.state_dict()
    for k, v in state.items():  # data only
        assert isinstance(v, np.ndarray | int | float | str | bool), k
        if isinstance(v, np.ndarray):
            assert v.dtype != object, k
    body = _body(cfg)  # a fresh body at rest, as after a resume
    resumed = _agent(cfg, body, seed=99)
    resumed.load_state_dict(state)
    assert _same_state(resumed.state_dict(), state)
    ref.learn(ref_body, 150)
    resumed.learn(body, 150)
    assert _same_state(ref.state_dict(), resumed.state_dict())


@pytest.mark.parametrize("mode", ["kinematic", "physics"])
def test_resume_mid_episode_with_the_body_restored_is_bit_identical(mode):
    # what the generic runner does: it checkpoints the body's full physics state too
    cfg = _cfg(mode=mode)
    ref_body = _body(cfg)
    ref = _agent(cfg, ref_body)
    ref.learn(ref_body, 170)  # mid-episode, mid-rollout
    state, phys = ref.state_dict(), ref_body.physics.get_full_state()
    body = _body(cfg)
    body.physics.set_full_state(phys)
    resumed = _agent(cfg, body, seed=99)
    resumed.load_state_dict(state)
    ref.learn(ref_body, 100)
    resumed.learn(body, 100)
    assert _same_state(ref.state_dict(), resumed.state_dict())


def test_resume_mid_episode_continues_learning_without_reset():
    cfg = _cfg()
    ref_body = _body(cfg)
    ref = _agent(cfg, ref_body)
    ref.learn(ref_body, 170)  # mid-episode
    state = ref.state_dict()
    body = _body(cfg)
    resumed = _agent(cfg, body, seed=99)
    resumed.load_state_dict(state)
    w = resumed.model.policy.action_net.weight.detach().numpy().copy()
    assert np.array_equal(w, ref.model.policy.action_net.weight.detach().numpy())
    resumed.learn(body, 30)  # the body is at rest, not where the episode was: new episode
    assert resumed.timestep == 200 and body.timestep == 30
    assert resumed.updates == ref.updates + 1 == 3  # the partial rollout was kept
    assert len(resumed.memory) >= len(ref.memory)
    assert (resumed.novelty.state_dict()["counts"].sum()) >= state["novelty.counts"].sum()


def test_load_state_dict_rejects_bad_state_with_one_line():
    cfg = _cfg()
    body = _body(cfg)
    agent = _agent(cfg, body)
    state = agent.state_dict()
    del state["memory.touch"]
    with pytest.raises(ValueError, match="missing 'memory.touch'"):
        agent.load_state_dict(state)
    state = agent.state_dict()
    state["rollout.pos"] = 10_000
    with pytest.raises(ValueError, match="rollout.pos"):
        agent.load_state_dict(state)


def test_config_checks_minibatch_divides_rollout():
    with pytest.raises(ConfigError, match="rl.batch_size"):
        load_config(sets=["rl.n_steps=100", "rl.batch_size=64"])
    with pytest.raises(ConfigError, match="rl.novelty"):
        load_config(sets=["rl.novelty=bogus"])


@pytest.mark.parametrize("missing", ["torch", "stable_baselines3"])
def test_agent_class_names_the_extra_when_a_dependency_is_missing(monkeypatch, missing):
    monkeypatch.delitem(sys.modules, "mjgoals.agents.rl", raising=False)
    monkeypatch.setitem(sys.modules, missing, None)
    with pytest.raises(UserError, match=r"mjgoals\[rl\]") as exc:
        agent_class("rl")
    assert "\n" not in str(exc.value) and missing in str(exc.value)


def test_numpy_policy_is_the_sb3_policy():
    import torch

    cfg = _cfg()
    body = _body(cfg)
    agent = _agent(cfg, body)
    agent.learn(body, 140)  # after two updates
    obs = np.random.default_rng(1).uniform(-1, 1, (5, 36)).astype(np.float32)
    acts = [agent.act(o) for o in obs]
    with torch.no_grad():
        dist = agent.model.policy.get_distribution(torch.as_tensor(obs))
        mean = dist.distribution.mean.numpy()
        logp = dist.log_prob(torch.as_tensor(np.array([a for a, _, _ in acts]))).numpy()
        value = agent.model.policy.predict_values(torch.as_tensor(obs)).numpy().ravel()
    det = np.array([agent.act(o, deterministic=True)[0] for o in obs])
    np.testing.assert_allclose(det, mean, atol=1e-5)
    np.testing.assert_allclose([v for _, v, _ in acts], value, atol=1e-5)
    np.testing.assert_allclose([lp for _, _, lp in acts], logp, atol=1e-4)


def test_learns_the_upper_body_through_the_runner(tmp_path):
    """The rl agent learns the 3D upper body with no body-specific code: through the runner,
    its specs (10 joints, 376 taxels) from the body's environment."""
    from mjgoals.run.runner import run

    out = tmp_path / "r"
    s = run(_cfg("body.name=upper-body", "run.timesteps=300"), out, progress=False)
    assert s["finished"] and s["timesteps"] == 300
    with np.load(out / "coverage.npz", allow_pickle=False) as z:
        assert z["counts"].shape[0] == 2 and z["counts"].dtype == np.int64
