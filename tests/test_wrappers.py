"""SB3VecEnv: SB3's VecEnv conventions over the native vector env, checked against the native env."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor

from ship_gym.wrappers import SB3VecEnv

ENV = "ShipEstimate-v0"
T = 200  # the registered max_episode_steps


def native(n, seed):
    env = gym.make_vec(ENV, num_envs=n, vectorization_mode="vector_entry_point")
    obs, info = env.reset(seed=seed)
    return env, obs, info


def random_actions(rng, n):
    return rng.normal(0.0, 2.0, size=(n, 2)).astype(np.float32)


def test_spaces_dtypes_and_nan_check():
    venv = VecCheckNan(SB3VecEnv(ENV, 3, seed=5), raise_exception=True)
    assert venv.num_envs == 3
    assert venv.observation_space.shape == (1,) and venv.action_space.shape == (2,)
    obs = venv.reset()
    assert obs.shape == (3, 1) and obs.dtype == np.float32
    for _ in range(3):
        obs, rew, done, infos = venv.step(np.stack([venv.action_space.sample() * 0 for _ in range(3)]))
        assert obs.dtype == np.float32 and rew.dtype == np.float32 and done.dtype == bool
        assert obs.shape == (3, 1) and rew.shape == (3,) and done.shape == (3,)
        assert isinstance(infos, list) and len(infos) == 3 and infos[0]["state"].shape == (2,)
    assert venv.get_attr("render_mode") == [None] * 3 and venv.render() is None
    assert venv.env_is_wrapped(gym.Wrapper) == [False] * 3
    venv.close()


def test_autoreset_mapping_matches_the_native_env():
    """done on the ending step, next episode's first obs returned, ended one's last obs in the info;
    the rewards are the native ones, the native autoreset step (reward 0) is not an SB3 step."""
    n, seed, rng = 4, 11, np.random.default_rng(0)
    venv = SB3VecEnv(ENV, n)
    assert venv.seed(seed)[0] == seed
    obs = venv.reset()
    ref, ref_obs, ref_info = native(n, seed)
    np.testing.assert_array_equal(obs, ref_obs)
    np.testing.assert_array_equal(np.stack([i["state"] for i in venv.reset_infos]), ref_info["state"])
    ends = 0
    for t in range(2 * T + 5):
        a = random_actions(rng, n)
        obs, rew, done, infos = venv.step(a)
        ref_obs, ref_rew, _, ref_trunc, _ = ref.step(a)
        np.testing.assert_array_equal(rew, ref_rew.astype(np.float32))
        np.testing.assert_array_equal(done, ref_trunc)
        if done.any():
            assert (t + 1) % T == 0 and done.all()
            ends += 1
            for i in range(n):
                np.testing.assert_array_equal(infos[i]["terminal_observation"], ref_obs[i])
                assert infos[i]["TimeLimit.truncated"] is True
            ref_obs, ref_rew, _, _, ref_info = ref.step(random_actions(rng, n))  # the native autoreset step
            assert not ref_rew.any()
            np.testing.assert_array_equal(np.stack([i["state"] for i in infos]), ref_info["state"])
        else:
            assert not any("terminal_observation" in i for i in infos)
        np.testing.assert_array_equal(obs, ref_obs)
    assert ends == 2


def test_partial_autoreset_uses_the_reset_mask():
    """Episodes out of step (a partial native reset): only the ended ones restart, the others go on."""
    n, seed, rng = 3, 2, np.random.default_rng(1)
    venv = SB3VecEnv(ENV, n, seed=seed)
    venv.reset()
    ref, _, _ = native(n, seed)
    mask = np.array([True, False, False])
    for t in range(T + 10):
        if t == 50:  # desynchronise both the same way
            venv.venv.reset(options={"reset_mask": mask})
            ref.reset(options={"reset_mask": mask})
        a = random_actions(rng, n)
        obs, rew, done, infos = venv.step(a)
        ref_obs, ref_rew, _, ref_trunc, _ = ref.step(a)
        np.testing.assert_array_equal(rew, ref_rew.astype(np.float32))
        np.testing.assert_array_equal(done, ref_trunc)
        if done.any():
            assert t == T - 1 and done.tolist() == [False, True, True]
            for i in (1, 2):
                np.testing.assert_array_equal(infos[i]["terminal_observation"], ref_obs[i])
            ref_obs, _ = ref.reset(options={"reset_mask": ref_trunc})
        np.testing.assert_array_equal(obs, ref_obs)


def test_vec_monitor_returns_are_the_native_returns():
    n, seed, rng = 2, 4, np.random.default_rng(2)
    venv = VecMonitor(SB3VecEnv(ENV, n, seed=seed))
    venv.reset()
    ref, _, _ = native(n, seed)
    total = np.zeros(n)
    for _ in range(T):
        a = random_actions(rng, n)
        _, rew, done, infos = venv.step(a)
        total += ref.step(a)[1]
    assert done.all()
    for i in range(n):
        assert infos[i]["episode"]["l"] == T
        assert infos[i]["episode"]["r"] == pytest.approx(total[i], rel=1e-5)


def test_seas_and_attributes():
    from baselines.estimators import env_sea_source

    venv = SB3VecEnv(ENV, 3, seed=8)
    venv.reset()
    sea = venv._native.sea
    np.testing.assert_array_equal(np.stack(venv.get_attr("sea", [2, 0])), sea[[2, 0]])
    np.testing.assert_array_equal(env_sea_source(venv)(np.array([1]), 3), sea[[1]])
    assert venv.get_attr("horizon_steps", 1) == [0]
    assert venv.get_attr("task")[0].env_id == ENV
    assert len(venv.get_attr("model")) == 3
    with pytest.raises(AttributeError):
        venv.get_attr("no_such_attribute")
    assert not venv.has_attr("no_such_attribute")
    with pytest.raises(ValueError, match="all sub-environments"):
        venv.set_attr("horizon_steps", 0, indices=[0])
    with pytest.raises(ValueError, match="out of range"):
        venv.get_attr("sea", [3])
    with pytest.raises(ValueError, match="num_envs"):
        SB3VecEnv(ENV, 0)
    with pytest.raises(ValueError, match="env id or a native vector env"):
        SB3VecEnv(3)
    with pytest.raises(ValueError):
        SB3VecEnv("CartPole-v1", 2)
    venv.set_options({"reset_mask": [True, False, True]})
    with pytest.raises(ValueError, match="reset options"):
        venv.reset()


@pytest.mark.parametrize("name", ["measurement", "kalman-matched"])
def test_evaluate_policy_equals_the_arena(name):
    """SB3's evaluate_policy over SB3VecEnv(n, seed s) runs the arena's episodes of (s, num_envs=n):
    both continue through the native autoreset, so 2n episodes are the same 2n, and the mean return
    is the arena's mean_reward = -(episode steps) * (position MSE)."""
    from stable_baselines3.common.evaluation import evaluate_policy

    from baselines import make_baseline
    from ship_gym.arena import evaluate

    n, seed = 8, 10_000_000
    venv = VecMonitor(SB3VecEnv(ENV, n, seed=seed))
    est = make_baseline(name, venv)
    rewards, _ = evaluate_policy(est, venv, n_eval_episodes=2 * n, deterministic=True, return_episode_rewards=True)
    arena = evaluate(name, ENV, episodes=2 * n, seed=seed, num_envs=n, oracle=False)
    assert np.mean(rewards) == pytest.approx(arena.mean_reward, rel=1e-5)
    assert 10 * np.log10(-np.mean(rewards) / T) == pytest.approx(arena.position_mse_db, abs=1e-4)


def test_short_ppo_run():
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    venv = SB3VecEnv(ENV, 8)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=128, n_epochs=2, gamma=0.0, seed=0, device="cpu")
    model.learn(512)
    assert model.num_timesteps == 512
