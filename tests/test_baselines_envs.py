"""The named baselines on the ship ids: SB3 protocol, resets, clairvoyance, shapes."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv

import ship_gym
from baselines import BASELINE_NAMES, FORECAST_BASELINE_NAMES, PRIVILEGED_ON_RANDOM_SEAS, make_baseline
from ship_gym.arena.evaluation import evaluate
from test_baselines_kalman import filterpy_run

NAMES = tuple(n for n in BASELINE_NAMES if n not in FORECAST_BASELINE_NAMES)  # the forecast-only ones build on Forecast ids alone

IDS = ship_gym.ENV_IDS


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.slow
def test_evaluate_policy_scores_every_baseline_as_the_arena_does(env_id):
    """SB3's evaluate_policy on a seeded DummyVecEnv (the baseline built from that env, reading its
    seas when privileged) gives the episode returns of the arena's sealed run on the same episodes."""
    seed = 77
    for name in NAMES:
        env = DummyVecEnv([lambda: gym.make(env_id)])
        env.seed(seed)
        est = make_baseline(name, env)
        assert est.name == name and est.env_id == env_id
        assert est.privileged == (name in PRIVILEGED_ON_RANDOM_SEAS and "Estimate-v0" not in env_id
                                  and "Predict-v0" not in env_id)
        returns, _ = evaluate_policy(est, env, n_eval_episodes=2, warn=False, return_episode_rewards=True)
        arena = evaluate(name, env_id, episodes=2, seed=seed, num_envs=1, oracle=False)
        assert np.mean(returns) == pytest.approx(arena.mean_reward, rel=1e-6), name
        env.close()


def test_id_string_builds_with_gym_make_and_single_observations_are_unbatched():
    est = make_baseline("kalman-matched", "ShipEstimateRandomSea-v0")
    assert est.privileged and est.env is not None
    obs, _ = est.env.reset(seed=1)
    a, state = est.predict(obs)
    assert a.shape == (2,) and a.dtype == np.float32
    a2, _ = est.predict(obs[None], None)
    assert np.array_equal(a, a2[0])
    for name in NAMES:
        est = make_baseline(name, "ShipPredict-v0")
        a, state = est.predict(np.zeros(1, dtype=np.float32))
        assert a.shape == (1,) and a.dtype == np.float32
        a, state = est.predict(np.zeros((3, 1), dtype=np.float32))
        assert a.shape == (3, 1)
    with pytest.raises(ValueError, match="unknown baseline"):
        make_baseline("kalman-magic", "ShipEstimate-v0")


@pytest.mark.parametrize("name", NAMES)
def test_episode_start_resets_in_a_staggered_batch(name):
    """A batch whose environments restart at different steps equals each environment run alone."""
    n, T = 4, 60
    rng = np.random.default_rng(7)
    zs = rng.normal(0.0, 2.0, (T, n, 1)).astype(np.float32)
    starts = np.zeros((T, n), dtype=bool)
    starts[0] = True
    for i, ks in enumerate(([], [17], [5, 41], [30, 31])):
        starts[ks, i] = True
    est = make_baseline(name, "ShipPredict-v0" if name == "lainiotis" else "ShipEstimate-v0")
    state, batched = None, []
    for t in range(T):
        a, state = est.predict(zs[t], state, starts[t])
        batched.append(a)
    batched = np.stack(batched)
    for i in range(n):
        state = None
        for t in range(T):
            a, state = est.predict(zs[t, i:i + 1], state, starts[t, i:i + 1])
            assert np.array_equal(a[0], batched[t, i]), (name, i, t)


@pytest.mark.parametrize("env_id", ["ShipEstimateRandomSea-v0", "ShipPredictIrregular-v0"])
def test_clairvoyant_filter_reads_each_episodes_sea(env_id):
    """kalman-matched on per-episode seas equals filterpy on each episode's true model, with partial
    resets (reset_mask) so that episodes start at different steps."""
    n, T = 3, 50
    venv = gym.make_vec(env_id, num_envs=n)
    est = make_baseline("kalman-matched", venv)
    assert est.privileged
    h = est.horizon_steps
    obs, _ = venv.reset(seed=3)
    start = np.ones(n, dtype=bool)
    episodes = [[(m.discretize(), [], [])] for m in venv.unwrapped.models]
    state = None
    for t in range(T):
        a, state = est.predict(obs, state, start)
        for i in range(n):
            model, z, out = episodes[i][-1]
            z.append(float(obs[i, 0]))
            out.append(est.means(state)[0, i].copy())
        mask = {15: [True, False, False], 33: [False, True, True]}.get(t)
        if mask is None:
            obs, _, term, trunc, _ = venv.step(a)
            start = term | trunc
        else:
            obs, _ = venv.reset(options={"reset_mask": np.array(mask)})
            start = np.array(mask)
            models = venv.unwrapped.models
            for i in np.flatnonzero(mask):
                episodes[i].append((models[i].discretize(), [], []))
    checked = 0
    for i in range(n):
        for model, z, out in episodes[i]:
            ref, _ = filterpy_run(model, np.array(z))
            assert np.max(np.abs(np.array(out) - ref)) <= 1e-9
            checked += 1
    assert checked == 6
    # the prediction of the last step is F^h x(k|k) of the episode's own F
    Fh = np.linalg.matrix_power(episodes[0][-1][0].F, h)
    assert np.allclose(a[0, 0], (Fh @ est.means(state)[0, 0])[0], atol=1e-5)


def test_privileged_filter_refuses_a_model_with_another_ship():
    venv = gym.make_vec("ShipEstimateRandomSea-v0", num_envs=2)
    est = make_baseline("kalman-matched", venv)
    other = gym.make_vec("ShipEstimateRandomSea-v0", num_envs=2, c=0.5)
    with pytest.raises(ValueError, match=r"ship differs .*\bc\b"):
        est.bind(other)
    with pytest.raises(ValueError, match="nothing to bind"):
        make_baseline("lainiotis", venv).bind(venv)


def test_clairvoyant_filter_on_an_sb3_vecenv():
    """Built from an SB3 DummyVecEnv, the clairvoyant filter reads each sub-env's sea through get_attr:
    its episode error sum is the Riccati sum_k P(k|k)[0, 0] = 12.30 (a filter reading a wrong sea
    scores about 30, the mismatched paper-sea filter)."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    env_id = "ShipEstimateRandomSea-v0"
    venv = DummyVecEnv([lambda: gym.make(env_id) for _ in range(2)])
    est = make_baseline("kalman-matched", venv)
    assert est.privileged and est.env_id == env_id
    venv.seed(11)
    mean, _ = evaluate_policy(est, venv, n_eval_episodes=8, warn=False)
    expected = est.gains.P_post[est.gains.index(np.arange(200))][:, 0, 0, 0].sum()
    assert abs(-mean - expected) < 4.0, (mean, expected)
