"""The Gymnasium ids: API checkers, determinism, vector semantics, rewards, bad input."""

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import ship_gym
from ship_gym.envs import ACTION_BOUND

IDS = list(ship_gym.ENV_IDS)
# Warnings the checkers print that are justified (README, "Checker warnings"): actions are in
# physical units (m, m/s), not [-1, 1]; a Gaussian measurement has unbounded support.
JUSTIFIED = ("symmetric and normalized", "is -infinity", "is infinity")


def _rollout(env, seed, steps=60):
    rng = np.random.default_rng(seed)
    out = [env.reset(seed=seed)]
    for _ in range(steps):
        out.append(env.step(rng.uniform(-5, 5, env.action_space.shape).astype(np.float32)))
    return out


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_and_sb3_checkers(env_id):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gym.make(env_id).unwrapped, skip_render_check=False)
        sb3_check_env(gym.make(env_id))
    unexpected = [str(w.message) for w in caught if not any(j in str(w.message) for j in JUSTIFIED)]
    assert not unexpected, unexpected


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_trajectory(env_id):
    a, b = _rollout(gym.make(env_id), 11), _rollout(gym.make(env_id), 11)
    assert data_equivalence(a, b, exact=True)
    c = _rollout(gym.make(env_id), 12)
    assert not data_equivalence(a, c)


@pytest.mark.parametrize("env_id", IDS)
def test_pickle_round_trip_continues_identically(env_id):
    env = gym.make(env_id)
    _rollout(env, 5, steps=70)  # past a chunk boundary
    clone = pickle.loads(pickle.dumps(env))
    action = np.full(env.action_space.shape, 0.5, dtype=np.float32)
    for _ in range(80):
        assert data_equivalence(env.step(action), clone.step(action), exact=True)


@pytest.mark.parametrize("env_id", IDS)
def test_make_vec_one_env_reproduces_make(env_id):
    """Across two episode ends: the single env's reset() is the vector env's NEXT_STEP autoreset."""
    env, venv = gym.make(env_id), gym.make_vec(env_id, num_envs=1)
    obs, info = env.reset(seed=21)
    vobs, vinfo = venv.reset(seed=21)
    rng = np.random.default_rng(0)
    for _ in range(450):
        a = rng.uniform(-3, 3, env.action_space.shape).astype(np.float32)
        obs, r, term, trunc, info = env.step(a)
        vobs, vr, vterm, vtrunc, vinfo = venv.step(a[None])
        assert np.array_equal(obs, vobs[0]) and r == vr[0] and trunc == vtrunc[0] and term == vterm[0]
        assert np.array_equal(info["state"], vinfo["state"][0]) and np.array_equal(info["sea"], vinfo["sea"][0])
        if trunc:
            obs, info = env.reset()
            vobs, vr, vterm, vtrunc, vinfo = venv.step(a[None])
            assert np.array_equal(obs, vobs[0]) and vr[0] == 0.0 and not vtrunc[0]
            assert np.array_equal(info["state"], vinfo["state"][0])


def test_vector_env_metadata_and_spaces():
    venv = gym.make_vec("ShipPredictRandomSea-v0", num_envs=7)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    obs, info = venv.reset(seed=0)
    assert obs.shape == (7, 1) and obs.dtype == np.float32
    assert venv.action_space.shape == (7, 1) and venv.single_action_space.dtype == np.float32
    assert info["state"].shape == (7, 2) and info["_state"].all() and info["sea"].shape == (7, 14)
    assert np.isfinite(venv.single_action_space.high).all() and venv.single_action_space.high[0] == ACTION_BOUND


def test_next_step_autoreset_step_by_step():
    T = 5
    venv = gym.make_vec("ShipEstimateRandomSea-v0", num_envs=3, max_episode_steps=T)
    obs, info = venv.reset(seed=3)
    first_sea = info["sea"].copy()
    for t in range(1, T + 1):
        obs, r, term, trunc, info = venv.step(np.zeros((3, 2), np.float32))
        assert not term.any()
        assert trunc.all() == (t == T) and trunc.any() == (t == T)
        assert (r < 0).all()
        np.testing.assert_array_equal(info["sea"], first_sea)
    # The next step resets: the action is ignored, the reward is 0, a new sea and episode begin.
    obs, r, term, trunc, info = venv.step(np.full((3, 2), 1e3, np.float32))
    np.testing.assert_array_equal(r, 0.0)
    assert not trunc.any() and not (info["sea"] == first_sea).all()
    obs, r, term, trunc, info = venv.step(np.zeros((3, 2), np.float32))
    assert (r < 0).all() and not trunc.any()


def test_reset_mask_restarts_only_masked_envs():
    venv = gym.make_vec("ShipEstimateRandomSea-v0", num_envs=4)
    _, info0 = venv.reset(seed=1)
    for _ in range(3):
        venv.step(np.zeros((4, 2), np.float32))
    _, info = venv.reset(options={"reset_mask": np.array([True, False, True, False])})
    assert not np.array_equal(info["sea"][0], info0["sea"][0])
    np.testing.assert_array_equal(info["sea"][1], info0["sea"][1])


@pytest.mark.parametrize("env_id", ["ShipEstimate-v0", "ShipEstimateIrregular-v0"])
def test_estimate_reward_is_squared_position_error(env_id):
    env = gym.make(env_id)
    obs, info = env.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(150):
        a = rng.normal(size=2).astype(np.float32)
        q = info["state"][0]
        obs, r, _, _, info = env.step(a)
        assert r == -((float(a[0]) - q) ** 2) or r == pytest.approx(-((float(a[0]) - q) ** 2), rel=1e-15)


@pytest.mark.parametrize("env_id", ["ShipPredict-v0", "ShipPredictRandomSea-v0"])
def test_prediction_is_paid_exactly_h_steps_later(env_id):
    env = gym.make(env_id)
    h = env.unwrapped.horizon_steps
    assert h == 4
    obs, info = env.reset(seed=0)
    actions, states, rewards = [], [info["state"][0]], []
    for t in range(200):
        a = np.array([10.0 + t], dtype=np.float32)
        obs, r, _, trunc, info = env.step(a)
        actions.append(float(a[0]))
        rewards.append(r)
        states.append(info["state"][0])
    assert trunc
    assert rewards[:h] == [0.0] * h
    for t in range(h, 200):
        assert rewards[t] == pytest.approx(-((actions[t - h] - states[t]) ** 2), rel=1e-14)
    # vector env, same rule
    venv = gym.make_vec(env_id, num_envs=2)
    venv.reset(seed=0)
    for t in range(12):
        _, r, *_ = venv.step(np.full((2, 1), 1.0, np.float32))
        assert (r == 0).all() == (t < h)


def test_kwargs_override_model_parameters():
    env = gym.make("ShipEstimate-v0", dt=0.25, measurement_noise=0.2)
    assert env.unwrapped.model.dt == 0.25 and env.unwrapped.model.measurement_noise == 0.2
    assert gym.make("ShipPredict-v0", dt=0.25).unwrapped.horizon_steps == 8
    venv = gym.make_vec("ShipPredict-v0", num_envs=2, dt=0.25, horizon=1.0)
    assert venv.horizon_steps == 4 and venv.base_model.dt == 0.25
    assert gym.make("ship_gym:ShipEstimate-v0").unwrapped.model == ship_gym.ShipModel()


@pytest.mark.parametrize("kwargs,match", [
    ({"a": 0.0}, "virtual mass"), ({"measurement_noise": -0.1}, "measurement noise"),
    ({"dt": 0.0}, "dt"), ({"process_noise": -1.0}, "process noise"), ({"mass": 2.0}, "mass"),
])
def test_bad_parameters_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("ShipEstimate-v0", **kwargs)


def test_horizon_must_be_whole_steps():
    with pytest.raises(ValueError, match="whole number of steps"):
        gym.make("ShipPredict-v0", horizon=1.3)
    with pytest.raises(ValueError, match="per episode"):
        gym.make("ShipEstimateRandomSea-v0", speed=3.0)


@pytest.mark.parametrize("bad", [np.array([np.nan, 0.0]), np.array([0.0, np.inf]), np.zeros(3), np.zeros((1, 2)), [1.0]])
def test_bad_actions_raise(bad):
    env = gym.make("ShipEstimate-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)
    venv = gym.make_vec("ShipEstimate-v0", num_envs=2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        venv.step(np.stack([np.zeros(2), np.full(2, np.nan)]))
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, 2)))


def test_million_steps_without_drift_or_overflow():
    """The unwrapped env runs 10^6 steps (no time limit): q stays at its stationary spread."""
    env = gym.make("ShipEstimate-v0").unwrapped
    obs, info = env.reset(seed=9)
    a = np.zeros(2, np.float32)
    qs = np.empty(10**6)
    for t in range(10**6):
        obs, r, term, trunc, info = env.step(a)
        qs[t] = info["state"][0]
    assert np.isfinite(qs).all() and np.isfinite(obs).all()
    first, last = qs[: 5 * 10**5], qs[5 * 10**5 :]
    # the forced response is periodic and the noise part stationary: both halves have the same spread
    assert abs(first.std() / last.std() - 1) < 0.05
    assert abs(first.mean() - last.mean()) < 0.2


def test_render_rgb_array_shows_the_episode():
    env = gym.make("ShipPredict-v0", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(20):
        env.step(np.zeros(1, np.float32))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 10  # lines and text, not a blank canvas
    env.close()


def test_step_before_reset_raises():
    env = gym.make("ShipEstimate-v0").unwrapped
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(2, np.float32))
