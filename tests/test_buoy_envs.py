"""BuoyEstimate-v0 / BuoyPredict-v0: checkers, seeding, vector env, reward semantics, baselines."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence

from ship_gym.buoy.envs import HEAVE
from ship_gym.buoy.registration import BUOY_ENV_IDS, register_buoy_envs


@pytest.fixture(scope="module", autouse=True)
def registered():
    register_buoy_envs()
    assert all(i in gym.registry for i in BUOY_ENV_IDS)
    assert register_buoy_envs() == []  # idempotent


@pytest.mark.parametrize("env_id", BUOY_ENV_IDS)
def test_gymnasium_and_sb3_check_env(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*normalized")  # physical bounds, not [-1, 1]
        check_env(gym.make(env_id).unwrapped)
        sb3_check_env(gym.make(env_id).unwrapped)


def _rollout(env, seed, n=50):
    obs, info = env.reset(seed=seed)
    out = [(obs, info["state"])]
    for _ in range(n):
        obs, r, term, trunc, info = env.step(np.zeros(env.action_space.shape, np.float32))
        out.append((obs, r, info["state"]))
    return out


@pytest.mark.parametrize("env_id", BUOY_ENV_IDS)
def test_same_seed_same_trajectory(env_id):
    a = _rollout(gym.make(env_id), 7)
    b = _rollout(gym.make(env_id), 7)
    assert data_equivalence(a, b)
    c = _rollout(gym.make(env_id), 8)
    assert not data_equivalence(a, c)


@pytest.mark.parametrize("env_id", BUOY_ENV_IDS)
def test_make_vec_one_env_reproduces_make(env_id):
    env = gym.make(env_id)
    venv = gym.make_vec(env_id, num_envs=1)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    o, i = env.reset(seed=3)
    ov, iv = venv.reset(seed=3)
    assert ov.dtype == np.float32 and o.dtype == np.float32
    np.testing.assert_array_equal(ov[0], o)
    np.testing.assert_array_equal(iv["state"][0], i["state"])
    assert iv["_state"].all()
    for _ in range(300):  # past a noise-block refill
        act = env.action_space.sample()
        o, r, _, _, i = env.step(act)
        ov, rv, _, _, iv = venv.step(act[None])
        np.testing.assert_array_equal(ov[0], o)
        assert rv[0] == pytest.approx(r, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("env_id", BUOY_ENV_IDS)
def test_vector_env_truncates_and_autoresets(env_id):
    venv = gym.make_vec(env_id, num_envs=3, max_episode_steps=5)
    venv.reset(seed=0)
    act = np.zeros(venv.action_space.shape, np.float32)
    for k in range(5):
        obs, r, term, trunc, info = venv.step(act)
        assert trunc.all() == (k == 4) and not term.any()
    sea_before = info["sea"].copy()
    obs, r, term, trunc, info = venv.step(act)  # NEXT_STEP: the reset step
    assert np.all(r == 0) and not trunc.any()
    assert not np.allclose(info["sea"], sea_before)
    assert venv.observation_space.shape == (3, 6)


@pytest.mark.parametrize("env_id", BUOY_ENV_IDS)
def test_same_step_episodes_are_next_step_ones_without_the_reset_step(env_id):
    """Same seed, same actions, over six 7-step episodes: SAME_STEP returns NEXT_STEP's
    observations, rewards and infos bit for bit, NEXT_STEP's reset step skipped; the ended
    episode's last observation and info are in ``final_obs`` / ``final_info``."""
    n, T = 3, 7
    nxt = gym.make_vec(env_id, n, max_episode_steps=T)
    same = gym.make_vec(env_id, n, vectorization_mode="vector_entry_point", max_episode_steps=T,
                        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    assert same.autoreset_mode == same.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    o1, i1 = nxt.reset(seed=5)
    o2, i2 = same.reset(seed=5)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(6 * T):
        a = rng.uniform(-1, 1, nxt.action_space.shape).astype(np.float32)
        o1, r1, _, tr1, i1 = nxt.step(a)
        o2, r2, _, tr2, i2 = same.step(a)
        assert np.array_equal(r1, r2) and np.array_equal(tr1, tr2)
        if tr1.any():
            ends += 1
            assert tr1.all() and i2["_final_obs"].all()
            assert np.array_equal(np.stack(i2["final_obs"]), o1)
            assert all(np.array_equal(i2["final_info"][key], i1[key]) for key in i1 if not key.startswith("_"))
            o1, r1, _, tr1, i1 = nxt.step(np.zeros_like(a))  # NEXT_STEP's reset step
            assert (r1 == 0).all() and not tr1.any()
        np.testing.assert_array_equal(o1, o2)
        assert all(np.array_equal(i1[key], i2[key]) for key in i1)
    assert ends == 6


def test_bad_actions_and_kwargs():
    env = gym.make("BuoyEstimate-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan, 0, 0, 0, 0, 0], np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(5, np.float32))
    venv = gym.make_vec("BuoyPredict-v0", num_envs=2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, 1), np.float32))
    with pytest.raises(ValueError, match="whole number of steps"):
        gym.make("BuoyPredict-v0", horizon=1.3)
    with pytest.raises(ValueError, match="unknown buoy preset"):
        gym.make("BuoyEstimate-v0", body="raft")
    with pytest.raises(ValueError, match="dt"):
        gym.make_vec("BuoyEstimate-v0", num_envs=2, dt=-1.0)


def test_estimate_reward_is_weighted_squared_error():
    env = gym.make("BuoyEstimate-v0", weights=(1, 2, 3, 4, 5, 6)).unwrapped
    _, info = env.reset(seed=1)
    truth = info["state"][:6]
    a = np.array([0.1, -0.2, 0.3, 0.01, 0.02, 0.0], np.float32)
    _, r, _, _, _ = env.step(a)
    assert r == pytest.approx(-np.sum(np.arange(1, 7) * (a.astype(float) - truth) ** 2))
    _, info = env.reset(seed=1)
    _, r, _, _, _ = env.step(info["state"][:6].astype(np.float32))
    assert r == pytest.approx(0.0, abs=1e-10)


def test_predict_reward_paid_h_steps_later():
    env = gym.make("BuoyPredict-v0").unwrapped
    h = env.config.horizon_steps
    assert h == 4
    _, info = env.reset(seed=2)
    preds, targets, rewards, heave = [], [info["target"]], [], [info["state"][2]]
    for k in range(30):
        p = np.array([0.05 * k], np.float32)
        preds.append(float(p[0]))
        _, r, _, _, info = env.step(p)
        rewards.append(r)
        heave.append(info["state"][2])
        targets.append(info["target"])
    assert rewards[:h] == [0.0] * h
    for t in range(h, 30):  # step t pays the prediction made at t - h against the heave at observation t
        assert rewards[t] == pytest.approx(-((preds[t - h] - heave[t]) ** 2))
        assert targets[t - h] == pytest.approx(heave[t])  # info["target"] is what the prediction is scored on
    # perfect predictions from info["target"] earn zero
    _, info = env.reset(seed=2)
    total = 0.0
    for _ in range(20):
        _, r, _, _, info = env.step(np.array([info["target"]], np.float32))
        total += r
    assert total == pytest.approx(0.0, abs=1e-10)


@pytest.mark.parametrize("env_id", BUOY_ENV_IDS)
@pytest.mark.parametrize("name", ["buoy-kalman", "buoy-highpass"])
def test_baselines_with_sb3_evaluate_policy(env_id, name):
    """SB3's evaluate_policy runs the baselines, and its mean return is minus the summed (weighted)
    squared error of their actions, recomputed here from info["state"] on the same episodes."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import DummyVecEnv

    from baselines.buoy import BUOY_BASELINE_NAMES, make_buoy_baseline

    assert name in BUOY_BASELINE_NAMES
    steps, episodes, seed = 120, 2, 5
    est = make_buoy_baseline(name, env_id)
    venv = DummyVecEnv([lambda: gym.make(env_id, max_episode_steps=steps)])
    venv.seed(seed)  # seeds the first reset; the second episode continues the env's generator
    mean, std = evaluate_policy(est, venv, n_eval_episodes=episodes, deterministic=True, warn=False)

    task, env = est.task, gym.make(env_id, max_episode_steps=steps)
    returns = []
    for episode in range(episodes):
        obs, info = env.reset(seed=seed if episode == 0 else None)
        state, actions, truth = None, [], []
        for k in range(steps):
            action, state = est.predict(obs, state, episode_start=k == 0)  # one (6,) sample: unbatched
            actions.append(action.astype(float))
            truth.append(info["state"])
            obs, _, _, _, info = env.step(action)
        actions, truth = np.array(actions), np.array(truth)
        if task.predicts:  # the prediction made at k is scored on the heave at k + h; the last h never
            h = task.horizon_steps
            err = (actions[:-h, 0] - truth[h:, HEAVE]) ** 2
        else:
            err = np.sum(np.asarray(task.weights) * (actions - truth[:, :6]) ** 2, axis=1)
        returns.append(-np.sum(err))
    # DummyVecEnv stores each reward as float32 (relative round-off 6e-8, summed over positive terms)
    assert mean == pytest.approx(np.mean(returns), rel=1e-6)
    assert std == pytest.approx(np.std(returns), abs=1e-6 * abs(mean))


def test_kalman_beats_doing_nothing_on_heave():
    from baselines.buoy import make_buoy_baseline

    venv = gym.make_vec("BuoyEstimate-v0", num_envs=16)
    est = make_buoy_baseline("buoy-kalman", venv)
    obs, info = venv.reset(seed=11)
    state, start = None, np.ones(16, bool)
    err, var = [], []
    for k in range(300):
        act, state = est.predict(obs, state, start)
        start[:] = False
        if k > 60:
            err.append((act[:, 2] - info["state"][:, 2]) ** 2)
            var.append(info["state"][:, 2] ** 2)
        obs, _, _, _, info = venv.step(act)
    assert np.mean(err) < 0.8 * np.mean(var)
    with pytest.raises(ValueError, match="unknown buoy baseline"):
        make_buoy_baseline("oracle", venv)


# -- bad input: the rule of the ship ids (ship_gym.checks), single and vector alike -----------------

BAD_BUOY_ACTIONS = [
    ("1", "real numbers"), (np.array(["0"] * 6), "real numbers"), (np.full(6, 1.0 + 0.5j), "real numbers"),
    (np.zeros(6, bool), "real numbers"), ([0.0] * 5 + [None], "real numbers"),
    (np.array([np.nan, 0, 0, 0, 0, 0]), "finite"), (np.zeros(5), "shape"),
]


@pytest.mark.parametrize("bad,match", BAD_BUOY_ACTIONS, ids=[f"{i}-{m}" for i, (_, m) in enumerate(BAD_BUOY_ACTIONS)])
def test_bad_actions_follow_one_rule_single_and_vector(bad, match):
    env = gym.make("BuoyEstimate-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=f"action.*{match}|{match}"):
        env.step(bad)
    venv = gym.make_vec("BuoyEstimate-v0", num_envs=1)
    venv.reset(seed=0)
    batch = np.asarray(bad)[None] if isinstance(bad, np.ndarray) else [bad]
    with pytest.raises(ValueError, match=f"action.*{match}|{match}"):
        venv.step(batch)
    penv = gym.make("BuoyPredict-v0").unwrapped
    penv.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        penv.step(np.array(["0.1"]) if match != "shape" else np.zeros(2))


def test_integer_actions_score_as_floats():
    env, venv = gym.make("BuoyEstimate-v0"), gym.make_vec("BuoyEstimate-v0", num_envs=1)
    env.reset(seed=5)
    venv.reset(seed=5)
    _, r, *_ = env.step(np.array([1, 0, -1, 0, 0, 0]))
    _, vr, *_ = venv.step([[1, 0, -1, 0, 0, 0]])
    ref = gym.make("BuoyEstimate-v0")
    ref.reset(seed=5)
    _, rf, *_ = ref.step(np.array([1.0, 0, -1.0, 0, 0, 0], np.float32))
    assert r == rf == pytest.approx(vr[0], rel=1e-12)


@pytest.mark.parametrize("kwargs,match", [
    ({"num_envs": True}, "num_envs must be a positive integer"),
    ({"num_envs": 2.0}, "num_envs must be a positive integer"),
    ({"num_envs": "2"}, "num_envs must be a positive integer"),
    ({"num_envs": 2, "max_episode_steps": True}, "max_episode_steps must be a positive integer"),
    ({"num_envs": 2, "max_episode_steps": 7.5}, "max_episode_steps must be a positive integer"),
    ({"num_envs": 2, "horizon": "2"}, "horizon must be a real number"),
    ({"num_envs": 2, "dt": True}, "dt must be a real number"),
    ({"num_envs": 2, "n_components": 3.7}, "n_components must be a positive integer"),
    ({"num_envs": 2, "spread": "10"}, "spread must be a real number"),
    ({"num_envs": 2, "hs_range": (True, 2.0)}, "hs_range must be a real number"),
    ({"num_envs": 2, "hs_range": 1.0}, r"hs_range must be \(low, high\)"),
    ({"num_envs": 2, "weights": ["1"] * 6}, "weights must be a real number"),
])
def test_bad_arguments_raise_naming_them(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make_vec("BuoyPredict-v0", **kwargs)
    single = {k: v for k, v in kwargs.items() if k not in ("num_envs", "max_episode_steps")}
    if single:
        with pytest.raises(ValueError, match=match):
            gym.make("BuoyPredict-v0", **single)


def test_numpy_numbers_are_fine():
    venv = gym.make_vec("BuoyPredict-v0", num_envs=np.int64(2), max_episode_steps=np.int32(9), horizon=np.float32(1.0),
                        n_components=np.int64(8), spread=None)
    assert venv.num_envs == 2 and venv.max_episode_steps == 9 and venv.config.horizon_steps == 2


@pytest.mark.parametrize("options,match", [
    ([1, 2], "options must be a dict or None"), ("reset_mask", "options must be a dict or None"),
    ({"reset_mak": np.array([True, False])}, "unknown reset option.*'reset_mak'"),
    ({"reset_mask": np.array([1, 0])}, "reset_mask must be booleans"),
    ({"reset_mask": np.array([True])}, r"reset_mask must have shape \(2,\)"),
])
def test_vector_reset_options_are_checked(options, match):
    venv = gym.make_vec("BuoyEstimate-v0", num_envs=2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        venv.reset(options=options)


def test_single_reset_options_are_checked():
    env = gym.make("BuoyEstimate-v0")
    for options, match in (([1], "options must be a dict"), ({"reset_mask": np.array([True])}, "unknown reset option")):
        with pytest.raises(ValueError, match=match):
            env.reset(seed=0, options=options)
    a, _ = env.reset(seed=0, options={})
    b, _ = env.reset(seed=0)
    np.testing.assert_array_equal(a, b)


def test_a_reset_mask_before_the_first_reset_starts_every_sub_env():
    masked, full = gym.make_vec("BuoyEstimate-v0", num_envs=2), gym.make_vec("BuoyEstimate-v0", num_envs=2)
    o1, i1 = masked.reset(seed=4, options={"reset_mask": np.array([True, False])})
    o2, i2 = full.reset(seed=4)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(i1["sea"], i2["sea"])


@pytest.mark.parametrize("env_id", BUOY_ENV_IDS)
def test_reset_mask_never_changes_arrays_already_returned(env_id):
    venv = gym.make_vec(env_id, num_envs=3)
    obs, info = venv.reset(seed=1)
    act = np.zeros(venv.action_space.shape, np.float32)
    for _ in range(5):
        obs, _, _, _, info = venv.step(act)
    kept = [obs, *(v for v in info.values() if isinstance(v, np.ndarray))]
    copies = [x.copy() for x in kept]
    new_obs, new_info = venv.reset(options={"reset_mask": np.array([True, False, True])})
    for x, c in zip(kept, copies):
        np.testing.assert_array_equal(x, c)
    np.testing.assert_array_equal(new_obs[1], copies[0][1])


def test_reset_mask_at_a_noise_block_boundary_keeps_the_other_observations():
    venv = gym.make_vec("BuoyEstimate-v0", num_envs=2, max_episode_steps=None)
    venv.reset(seed=0)
    act = np.zeros(venv.action_space.shape, np.float32)
    for _ in range(256):
        obs, *_ = venv.step(act)
    new_obs, _ = venv.reset(options={"reset_mask": np.array([True, False])})
    np.testing.assert_array_equal(new_obs[1], obs[1])
