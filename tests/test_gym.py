"""The native Gymnasium interface (mjgoals.gym)."""

import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import mjgoals.gym  # noqa: E402, F401  (registers the ids)
from mjgoals.body import model as bm  # noqa: E402
from mjgoals.gym import BodyEnv, IntrinsicReward  # noqa: E402


@pytest.mark.parametrize(
    "kwargs",
    [
        {"mode": "physics"},
        {"mode": "kinematic"},
        {"mode": "physics", "contacts": "none", "touch_model": "contact"},
        {"mode": "kinematic", "sensor_layout": "uneven", "n_sensors": 40, "start": "random"},
    ],
)
def test_check_env_passes_without_warnings(kwargs):
    env = gymnasium.make("mjgoals/Body-v0", max_episode_steps=30, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


def test_spaces_have_the_real_bounds():
    env = gymnasium.make("mjgoals/Body-v0")
    a, o = env.action_space, env.observation_space
    assert a.dtype == np.float32 and (a.low == -1).all() and (a.high == 1).all()
    lo = o["joint_angles"].low.astype(float)
    np.testing.assert_allclose(lo, bm.JOINT_RANGES[:, 0] - 0.05, atol=1e-6)
    assert (o["touch"].low == 0).all() and np.isfinite(o["touch"].high).all()
    assert o["hand_positions"].high.max() == 4 and o["hand_positions"].low.min() == -4
    kin = gymnasium.make("mjgoals/BodyKinematic-v0").observation_space["joint_angles"]
    np.testing.assert_allclose(kin.high, bm.JOINT_RANGES[:, 1], atol=1e-6)


def test_actions_are_normalised_to_the_joint_ranges():
    env = gymnasium.make("mjgoals/BodyKinematic-v0").unwrapped
    env.reset(seed=0)
    obs, *_ = env.step(np.array([-1, 1, 0, -1, 1, 3.0], dtype=np.float32))  # 3 is clipped
    lo, hi = bm.JOINT_RANGES[:, 0], bm.JOINT_RANGES[:, 1]
    want = np.array([lo[0], hi[1], (lo[2] + hi[2]) / 2, lo[3], hi[4], hi[5]])
    np.testing.assert_allclose(obs["joint_angles"], want, atol=1e-6)
    with pytest.raises(ValueError, match=r"\(6,\)"):
        env.step(np.zeros(5, dtype=np.float32))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(6, np.nan, dtype=np.float32))


def test_reset_seed_and_start_posture():
    env = gymnasium.make("mjgoals/Body-v0", start="random")
    o1, _ = env.reset(seed=3)
    o2, _ = env.reset(seed=3)
    o3, _ = env.reset(seed=4)
    np.testing.assert_array_equal(o1["joint_angles"], o2["joint_angles"])
    assert np.abs(o1["joint_angles"] - o3["joint_angles"]).max() > 0.1
    rest = gymnasium.make("mjgoals/Body-v0")
    r1, _ = rest.reset(seed=1)
    np.testing.assert_array_equal(r1["joint_angles"], np.zeros(6))
    r2, _ = rest.reset(seed=2, options={"start": "random"})
    assert np.abs(r2["joint_angles"]).max() > 0.1
    # seeded episodes replay identically
    acts = np.random.default_rng(0).uniform(-1, 1, (20, 6)).astype(np.float32)
    runs = []
    for _ in range(2):
        env.reset(seed=5)
        runs.append([env.step(a)[0]["joint_angles"] for a in acts])
    np.testing.assert_array_equal(runs[0], runs[1])


def test_reward_is_zero_and_episodes_truncate_at_max_episode_steps():
    env = gymnasium.make("mjgoals/Body-v0", max_episode_steps=5)
    env.reset(seed=0)
    for _ in range(5):
        _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        assert reward == 0.0 and not terminated
    assert truncated


def test_intrinsic_reward_wrapper_is_the_place_for_a_reward():
    class TouchReward(IntrinsicReward):
        def intrinsic_reward(self, obs, action, info):
            return float(obs["touch"].sum())

    env = TouchReward(gymnasium.make("mjgoals/BodyKinematic-v0"))
    env.reset(seed=0)
    chest = np.array([1.97305403, 1.2997157, 2.08783445, 0.0, 0.0, 0.0])  # left hand on chest
    lo, hi = bm.JOINT_RANGES[:, 0], bm.JOINT_RANGES[:, 1]
    obs, reward, *_ = env.step((2 * (chest - lo) / (hi - lo) - 1).astype(np.float32))
    assert reward > 0.5 and reward == pytest.approx(float(obs["touch"].sum()))


def test_render_rgb_array():
    from mjgoals.body.rendering import gl_available

    ok, why = gl_available()
    if not ok:
        pytest.skip(why)
    env = BodyEnv(mode="kinematic", render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (48, 64, 3) and frame.std() > 2
    env.close()


def test_async_vector_env():
    envs = gymnasium.make_vec(
        "mjgoals/Body-v0", num_envs=2, vectorization_mode="async", max_episode_steps=8
    )
    try:
        obs, _ = envs.reset(seed=0)
        assert obs["touch"].shape == (2, 30)
        truncated = np.zeros(2, bool)
        for _ in range(8):
            obs, reward, terminated, truncated, _ = envs.step(envs.action_space.sample())
        assert truncated.all() and (reward == 0).all()
        assert envs.observation_space["joint_angles"].contains(obs["joint_angles"])
    finally:
        envs.close()


@pytest.mark.slow
def test_stable_baselines3_ppo_trains_on_it():
    sb3 = pytest.importorskip("stable_baselines3")

    class TouchReward(IntrinsicReward):
        def intrinsic_reward(self, obs, action, info):
            return float(obs["touch"].max() > 0.1)

    env = TouchReward(gymnasium.make("mjgoals/Body-v0", max_episode_steps=64))
    model = sb3.PPO("MultiInputPolicy", env, n_steps=64, batch_size=32, n_epochs=2, seed=0)
    model.learn(total_timesteps=128)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(action)
