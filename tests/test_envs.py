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
from ship_gym.envs import simulator as sim_base
from ship_gym.envs.simulator import CHUNK, ShipSimulator, _column_space
from ship_gym.model import (
    ShipModel,
    discretize_blocks,
    discretize_sea_vectors,
    discretize_seas,
    discretize_seas_blocks,
    psd_sqrt,
    sea_independent_part,
)
from ship_gym.waves import sample_irregular_sea, sample_random_sea

IDS = list(dict.fromkeys(ship_gym.ENV_IDS + ship_gym.RECORDED_IDS + ship_gym.FORECAST_IDS))
# Warnings the checkers print that are justified (README, "The ids"): actions are in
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
    # (a ResourceWarning is the garbage collector's, about an earlier test's objects, not the env's)
    unexpected = [str(w.message) for w in caught
                  if not issubclass(w.category, ResourceWarning) and not any(j in str(w.message) for j in JUSTIFIED)]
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


def _same_step(env_id, num_envs, **kwargs):
    return gym.make_vec(env_id, num_envs, vectorization_mode="vector_entry_point",
                        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP, **kwargs)


@pytest.mark.parametrize("env_id", IDS)
def test_same_step_episodes_are_next_step_ones_without_the_reset_step(env_id):
    """Same seed, same actions, across two episode ends: SAME_STEP returns NEXT_STEP's observations,
    rewards and infos bit for bit, with NEXT_STEP's reset step (reward 0, action ignored) skipped:
    the step that ends an episode returns the next one's first observation (NEXT_STEP's reset step's),
    the ended one's last in ``final_obs`` / ``final_info``."""
    n = 3
    nxt, same = gym.make_vec(env_id, n), _same_step(env_id, n)
    o1, i1 = nxt.reset(seed=5)
    o2, i2 = same.reset(seed=5)
    assert np.array_equal(o1, o2)
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(450):
        a = rng.uniform(-3, 3, nxt.action_space.shape).astype(np.float32)
        o1, r1, te1, tr1, i1 = nxt.step(a)
        o2, r2, te2, tr2, i2 = same.step(a)
        assert np.array_equal(r1, r2) and np.array_equal(tr1, tr2) and not te1.any() and not te2.any()
        if tr1.any():
            ends += 1
            assert tr1.all() and i2["_final_obs"].all() and i2["_final_info"].all()
            assert i2["final_obs"].dtype == object and np.array_equal(np.stack(i2["final_obs"]), o1)
            for key in ("state", "sea"):
                assert np.array_equal(i2["final_info"][key], i1[key]) and i2["final_info"][f"_{key}"].all()
            o1, r1, _, tr1, i1 = nxt.step(np.full_like(a, 1e3))  # NEXT_STEP's reset step
            assert (r1 == 0).all() and not tr1.any()
        else:
            assert "final_obs" not in i2 and "final_info" not in i2
        assert np.array_equal(o1, o2)
        assert np.array_equal(i1["state"], i2["state"]) and np.array_equal(i1["sea"], i2["sea"])
    assert ends == 2


@pytest.mark.parametrize("env_id", ["ShipEstimate-v0", "ShipPredictRandomSea-v0"])
def test_native_same_step_is_gymnasiums_sync_vector_env_of_the_single_env(env_id):
    """``make_vec(id, 1, autoreset_mode=SAME_STEP)`` against Gymnasium's own SAME_STEP vector env of
    ``gym.make(id)`` (whose autoreset is the single env's ``reset()``), across two episode ends."""
    sync = gym.vector.SyncVectorEnv([lambda: gym.make(env_id)], autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    native = _same_step(env_id, 1)
    assert sync.metadata["autoreset_mode"] == native.metadata["autoreset_mode"] == native.autoreset_mode
    o1, i1 = sync.reset(seed=8)
    o2, i2 = native.reset(seed=8)
    assert np.array_equal(o1, o2)
    rng = np.random.default_rng(2)
    ends = 0
    for _ in range(450):
        a = rng.uniform(-3, 3, sync.action_space.shape).astype(np.float32)
        o1, r1, te1, tr1, i1 = sync.step(a)
        o2, r2, te2, tr2, i2 = native.step(a)
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(tr1, tr2)
        assert np.array_equal(te1, te2) and sorted(i1) == sorted(i2)
        assert np.array_equal(i1["state"], i2["state"]) and np.array_equal(i1["sea"], i2["sea"])
        if tr1.any():
            ends += 1
            assert np.array_equal(i1["_final_obs"], i2["_final_obs"]) and np.array_equal(i1["final_obs"][0], i2["final_obs"][0])
            for key in ("state", "sea"):
                assert np.array_equal(i1["final_info"][key], i2["final_info"][key])
                assert np.array_equal(i1["final_info"][f"_{key}"], i2["final_info"][f"_{key}"])
    assert ends == 2


def test_same_step_resets_only_the_sub_envs_that_end():
    """Staggered by a masked reset, the sub-environments end on different steps: the step that ends
    some returns the next episode's first observation for them only; ``final_obs`` is None for the others."""
    T = 5
    venv = _same_step("ShipEstimateRandomSea-v0", 3, max_episode_steps=T)
    venv.reset(seed=4)
    a = np.zeros((3, 2), np.float32)
    venv.step(a)
    venv.step(a)
    venv.reset(options={"reset_mask": np.array([True, False, False])})  # env 0 ends 2 steps after the others
    for t in range(3, T + 1):
        _, r, _, trunc, info = venv.step(a)
    ends = np.array([False, True, True])
    np.testing.assert_array_equal(trunc, ends)
    assert (r < 0).all()  # the ending step's own rewards
    last_sea = info["final_info"]["sea"]
    np.testing.assert_array_equal(info["_final_obs"], ends)
    np.testing.assert_array_equal(info["final_info"]["_state"], ends)
    assert info["final_obs"][0] is None and info["final_obs"][1].shape == (1,)
    assert np.array_equal(info["sea"][0], last_sea[0]) and not np.array_equal(info["sea"][1:], last_sea[1:])
    _, r, _, trunc, info = venv.step(a)  # no reset step: every sub-env pays
    assert (r < 0).all() and not trunc.any() and "final_obs" not in info
    _, r, _, trunc, info = venv.step(a)
    np.testing.assert_array_equal(trunc, ~ends)
    np.testing.assert_array_equal(info["_final_obs"], ~ends)


@pytest.mark.parametrize("mode", [gym.vector.AutoresetMode.NEXT_STEP, gym.vector.AutoresetMode.SAME_STEP, "SameStep"])
def test_every_native_vector_env_declares_the_autoreset_mode_it_takes(mode):
    from ship_gym.registration import BUOY_ENV_IDS

    for env_id in [*IDS, *BUOY_ENV_IDS]:
        venv = gym.make_vec(env_id, 2, vectorization_mode="vector_entry_point", autoreset_mode=mode)
        assert venv.autoreset_mode == venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode(mode)
        assert gym.make_vec(env_id, 2).autoreset_mode == gym.vector.AutoresetMode.NEXT_STEP  # the class keeps its default


@pytest.mark.parametrize("env_id", ["ShipEstimate-v0", "ShipPredict-v0", "BuoyEstimate-v0"])
@pytest.mark.parametrize("mode", [gym.vector.AutoresetMode.DISABLED, "Disabled", "same_step", 1, None])
def test_an_unsupported_autoreset_mode_is_refused(env_id, mode):
    with pytest.raises(ValueError, match=r"^autoreset_mode must be AutoresetMode.NEXT_STEP \('NextStep'\) or "
                                         r"AutoresetMode.SAME_STEP \('SameStep'\), got "):
        gym.make_vec(env_id, 2, vectorization_mode="vector_entry_point", autoreset_mode=mode)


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
    ({"dt": 0.0}, "dt"), ({"process_noise": -1.0}, "process noise"),
])
def test_bad_parameters_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("ShipEstimate-v0", **kwargs)
    with pytest.raises(TypeError, match="unexpected keyword argument 'mass'"):  # an unknown name: Python's own error
        gym.make("ShipEstimate-v0", mass=2.0)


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


@pytest.mark.slow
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


# -- bad input: one rule for the single and the vector env, a ValueError naming the argument ----------

ESTIMATE_IDS = [i for i in IDS if "Estimate" in i]
PREDICT_IDS = [i for i in IDS if "Predict" in i]


def _both(env_id, **kwargs):
    """The single and the vector env of an id, each made with ``kwargs`` (a function per env)."""
    return [lambda: gym.make(env_id, **kwargs), lambda: gym.make_vec(env_id, num_envs=2, **kwargs)]


@pytest.mark.parametrize("env_id", ESTIMATE_IDS)
@pytest.mark.parametrize("horizon", [2.0, "2", None])
def test_an_estimate_id_takes_no_horizon(env_id, horizon):
    for make in _both(env_id, horizon=horizon):
        with pytest.raises(ValueError, match="horizon: an Estimate id .* no prediction horizon"):
            make()


@pytest.mark.parametrize("env_id", ["ShipPredict-v0", "ShipPredictRandomSea-v0"])
@pytest.mark.parametrize("horizon", ["2", "2.0", True, None, [2.0], np.array([2.0])])
def test_a_predict_horizon_must_be_a_number(env_id, horizon):
    for make in _both(env_id, horizon=horizon):
        with pytest.raises(ValueError, match="horizon must be a real number"):
            make()


def test_a_predict_horizon_may_be_a_numpy_number():
    for horizon in (np.float32(1.0), np.float64(1.0), np.int64(1), 1):
        env = gym.make("ShipPredict-v0", horizon=horizon)
        venv = gym.make_vec("ShipPredict-v0", num_envs=2, horizon=horizon)
        assert env.unwrapped.horizon_steps == venv.horizon_steps == 2


@pytest.mark.parametrize("name,value", [
    ("dt", True), ("dt", "0.5"), ("measurement_noise", np.True_), ("a", None), ("speed", "3"),
    ("process_noise", [0.25]), ("amplitudes", "111"), ("amplitudes", [True, 1.0, 1.0]),
    ("frequencies", ["0.3", "0.6", "0.9"]), ("initial_var", np.array([True, True])),
    ("initial_mean", [[0.0, 0.0]]), ("phases", [0.0, None, 0.0]),
])
def test_numeric_model_arguments_reject_bools_and_strings(name, value):
    for env_id in ("ShipEstimate-v0", "ShipPredict-v0"):
        for make in _both(env_id, **{name: value}):
            with pytest.raises(ValueError, match=f"^{name} must be a real number"):
                make()


def test_numeric_model_arguments_take_numpy_numbers():
    kwargs = {"dt": np.float32(0.25), "a": np.int64(1), "measurement_noise": np.float64(0.2),
              "amplitudes": np.array([0.1, 0.2, 0.3], np.float32), "initial_var": (np.float64(1.0), 2)}
    env, venv = gym.make("ShipEstimate-v0", **kwargs), gym.make_vec("ShipEstimate-v0", num_envs=2, **kwargs)
    assert env.unwrapped.model == venv.base_model
    assert env.unwrapped.model.dt == 0.25 and env.unwrapped.model.initial_var == (1.0, 2.0)


@pytest.mark.parametrize("num_envs", [True, False, np.True_, 2.0, "2", 0, -1, None])
def test_num_envs_must_be_a_positive_integer(num_envs):
    with pytest.raises(ValueError, match="num_envs must be a positive integer"):
        gym.make_vec("ShipEstimate-v0", num_envs=num_envs)


def test_num_envs_and_max_episode_steps_may_be_numpy_integers():
    venv = gym.make_vec("ShipEstimate-v0", num_envs=np.int64(3), max_episode_steps=np.int32(5))
    assert venv.num_envs == 3 and type(venv.num_envs) is int and venv.max_episode_steps == 5
    for bad in (True, 2.5, "5", 0):
        with pytest.raises(ValueError, match="max_episode_steps must be a positive integer or None"):
            gym.make_vec("ShipEstimate-v0", num_envs=2, max_episode_steps=bad)


@pytest.mark.parametrize("options,match", [
    ([1, 2], "options must be a dict or None"), ((), "options must be a dict or None"),
    ("reset_mask", "options must be a dict or None"),
    ({"reset_mak": np.array([True, False])}, "unknown reset option.*'reset_mak'"),
    ({"reset_mask": np.array([True, False]), "seed": 3}, "unknown reset option.*'seed'"),
    ({"reset_mask": np.array([1, 0])}, "reset_mask must be booleans"),
    ({"reset_mask": np.array([True, False, True])}, r"reset_mask must have shape \(2,\)"),
])
def test_vector_reset_options_are_checked(options, match):
    venv = gym.make_vec("ShipEstimateRandomSea-v0", num_envs=2)
    with pytest.raises(ValueError, match=match):
        venv.reset(seed=0, options=options)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        venv.reset(options=options)


def test_vector_reset_options_that_are_fine():
    venv = gym.make_vec("ShipEstimateRandomSea-v0", num_envs=2)
    for options in (None, {}, {"reset_mask": None}, {"reset_mask": [True, False]}):
        obs, info = venv.reset(seed=0, options=options)
        assert obs.shape == (2, 1)


@pytest.mark.parametrize("options,match", [
    ([1, 2], "options must be a dict or None"), ("x", "options must be a dict or None"),
    ({"reset_mask": np.array([True])}, "unknown reset option.*'reset_mask'.*takes: none"),
    ({"sea": "random"}, "unknown reset option.*'sea'"),
])
def test_single_reset_options_are_checked(options, match):
    env = gym.make("ShipEstimate-v0")
    with pytest.raises(ValueError, match=match):
        env.reset(seed=0, options=options)
    a, _ = env.reset(seed=0, options={})
    b, _ = gym.make("ShipEstimate-v0").reset(seed=0, options=None)
    assert np.array_equal(a, b)


BAD_ACTIONS = [  # (2,) actions of ShipEstimate-v0 and what is wrong with them
    ("1", "real numbers"), (["1", "2"], "real numbers"), (np.array(["1.0", "2.0"]), "real numbers"),
    (np.array([1.0 + 0.5j, 2.0]), "real numbers"), (np.array([1.0 + 0j, 2.0]), "real numbers"),
    (np.array([True, False]), "real numbers"), ([True, False], "real numbers"),
    (np.array([1.0, 2.0], dtype=object), "real numbers"), ([1.0, None], "real numbers"),
    ([1.0, [2.0, 3.0]], "action must be"), (None, "real numbers"),
    (np.array([np.nan, 0.0]), "finite"), (np.array([0.0, -np.inf], np.float32), "finite"),
    (np.zeros(3), "shape"), (np.zeros((1, 2)), "shape"), (0.5, "shape"),
]


@pytest.mark.parametrize("bad,match", BAD_ACTIONS, ids=[f"{i}-{m}" for i, (_, m) in enumerate(BAD_ACTIONS)])
def test_bad_actions_follow_one_rule_single_and_vector(bad, match):
    env = gym.make("ShipEstimate-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=f"action.*{match}|{match}"):
        env.step(bad)
    venv = gym.make_vec("ShipEstimate-v0", num_envs=1)
    venv.reset(seed=0)
    batch = np.asarray(bad)[None] if isinstance(bad, np.ndarray) else [bad]
    with pytest.raises(ValueError, match=f"action.*{match}|{match}"):
        venv.step(batch)


def test_bad_actions_leave_the_env_where_it_was():
    env, venv = gym.make("ShipEstimate-v0"), gym.make_vec("ShipEstimate-v0", num_envs=1)
    env.reset(seed=4)
    venv.reset(seed=4)
    for bad in ("1", np.array([1 + 1j, 0]), np.array([True, False]), np.array([np.nan, 0.0])):
        with pytest.raises(ValueError):
            env.step(bad)
        with pytest.raises(ValueError):
            venv.step(np.asarray(bad)[None])
    a = np.array([0.25, -1.0], np.float32)
    obs, r, *_ = env.step(a)
    vobs, vr, *_ = venv.step(a[None])
    assert np.array_equal(obs, vobs[0]) and r == vr[0]


def test_integer_and_list_actions_score_as_the_same_floats_single_and_vector():
    rewards = []
    for action in (np.array([1, -2]), [1, -2], np.array([1.0, -2.0], np.float32), (1.0, -2.0)):
        env, venv = gym.make("ShipEstimate-v0"), gym.make_vec("ShipEstimate-v0", num_envs=1)
        env.reset(seed=8)
        venv.reset(seed=8)
        _, r, *_ = env.step(action)
        _, vr, *_ = venv.step(np.asarray(action)[None])
        assert type(r) is float and r == vr[0]
        rewards.append(r)
    assert len(set(rewards)) == 1


def test_the_vector_action_check_names_the_first_non_finite_entry():
    venv = gym.make_vec("ShipEstimate-v0", num_envs=5)
    venv.reset(seed=0)
    a = np.zeros((5, 2), np.float32)
    a[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"finite.*1 of 10, first at index \(3, 1\)"):
        venv.step(a)
    a[3, 1] = 0.0
    venv.step(a)


@pytest.mark.parametrize("env_id", ["ShipEstimate-v0", "ShipPredictRandomSea-v0", "ShipEstimateIrregular-v0"])
@pytest.mark.parametrize("steps", [3, 63])  # inside a chunk, and at the last column of one
def test_reset_mask_never_changes_arrays_already_returned(env_id, steps):
    venv = gym.make_vec(env_id, num_envs=4)
    obs0, info0 = venv.reset(seed=2)
    kept0 = (obs0, info0["state"], info0["sea"])
    copies0 = [x.copy() for x in kept0]
    a = np.zeros(venv.action_space.shape, np.float32)
    for _ in range(steps):
        obs, _, _, _, info = venv.step(a)
    kept = (obs, info["state"], info["sea"])
    copies = [x.copy() for x in kept]
    new_obs, new_info = venv.reset(options={"reset_mask": np.array([True, False, True, False])})
    for x, c in zip(kept + kept0, copies + copies0):
        np.testing.assert_array_equal(x, c)
    # the reset sub-envs start anew, the others return what they returned last
    assert not np.array_equal(new_info["state"][[0, 2]], copies[1][[0, 2]])
    np.testing.assert_array_equal(new_obs[[1, 3]], copies[0][[1, 3]])
    np.testing.assert_array_equal(new_info["state"][[1, 3]], copies[1][[1, 3]])
    kept = (new_obs, new_info["state"])
    copies = [x.copy() for x in kept]
    venv.step(a)
    venv.reset(options={"reset_mask": np.array([False, True, False, False])})
    for x, c in zip(kept, copies):
        np.testing.assert_array_equal(x, c)


def test_reset_mask_keeps_the_pending_autoreset_of_the_other_envs():
    """As Gymnasium's vector envs: reset(mask) clears the autoreset of the masked sub-envs only."""
    venv = gym.make_vec("ShipEstimateRandomSea-v0", num_envs=2, max_episode_steps=3)
    venv.reset(seed=0)
    a = np.zeros((2, 2), np.float32)
    for _ in range(3):
        _, _, _, trunc, info = venv.step(a)
    assert trunc.all()
    sea = info["sea"].copy()
    venv.reset(options={"reset_mask": np.array([True, False])})
    _, r, _, trunc, info = venv.step(a)  # env 1's NEXT_STEP autoreset is still due: reward 0, a new sea
    assert r[0] < 0 and r[1] == 0.0 and not trunc.any()
    assert not np.array_equal(info["sea"][1], sea[1])


# -- the simulator: its structured propagation against the dense product --------------------------


class DenseSimulator:
    """The simulator's draw contract, propagated eagerly by the dense product ``x <- F x + w``
    (one F per sub-environment): the reference of the structured simulator. ``blocks=True`` takes
    F from the structured blocks (the same model), otherwise from ``discretize_seas`` (the dense
    exponential of every reset's batch of seas, as the simulator did before it used the blocks)."""

    def __init__(self, base, sea_kind, n, blocks):
        self.base, self.kind, self.n, self.blocks = base, sea_kind, n, blocks
        N = base.n_components if sea_kind == "paper" else (3 if sea_kind == "random" else 12)
        shared = base.discretize() if sea_kind == "paper" else sea_independent_part(base, N)
        self.d = shared.dim_x
        S = _column_space(psd_sqrt(shared.Q))
        self.rows = np.flatnonzero(np.any(S != 0, axis=1))
        self.S, self.P = S[self.rows], _column_space(psd_sqrt(shared.P0))
        self.k = self.S.shape[1]
        self.F = np.zeros((n, self.d, self.d))
        self.m0 = np.zeros((n, self.d))
        if sea_kind == "paper":
            self.F[:] = discretize_blocks(base).transition() if blocks else shared.F
            self.m0[:] = shared.m0
        self.std = np.sqrt(base.measurement_noise)

    def _seas(self, rng, idx, m):
        if self.kind == "paper":
            return
        sea = sample_random_sea(rng, m) if self.kind == "random" else sample_irregular_sea(rng, m, stiffness=self.base.c)
        dense = discretize_seas(self.base, sea["amplitudes"], sea["frequencies"], sea["phases"], sea["speed"], sea["heading"])
        self.F[idx] = discretize_seas_blocks(self.base, sea["frequencies"], sea["speed"], sea["heading"]).transition() \
            if self.blocks else dense.F
        self.m0[idx] = dense.m0

    def _propagate(self, idx, x, c, e, v):
        F = self.F[idx]
        for j in range(c, CHUNK):
            if j > c:
                x = np.einsum("mij,mj->mi", F, x)
                x[:, self.rows] += (self.S @ e[:, j - c - 1]).T
            self.state[j, idx] = x[:, :2]
            self.z[j, idx] = x[:, 0] + self.std * v[j - c]
        self.x_end[idx] = x

    def start(self, rng):
        self.col = 0
        self.state, self.z, self.x_end = np.zeros((CHUNK, self.n, 2)), np.zeros((CHUNK, self.n)), np.zeros((self.n, self.d))
        self.reset(rng, np.arange(self.n))

    def reset(self, rng, idx):
        m, c = len(idx), self.col
        self._seas(rng, idx, m)
        x = self.m0[idx] + rng.standard_normal((m, self.P.shape[1])) @ self.P.T
        normals = rng.standard_normal(self.k * (CHUNK - 1 - c) * m + (CHUNK - c) * m)
        e = normals[: self.k * (CHUNK - 1 - c) * m].reshape(self.k, CHUNK - 1 - c, m)
        self._propagate(idx, x, c, e, normals[self.k * (CHUNK - 1 - c) * m:].reshape(CHUNK - c, m))

    def advance(self, rng):
        self.col += 1
        if self.col == CHUNK:
            n, k = self.n, self.k
            normals = rng.standard_normal(k * n + k * (CHUNK - 1) * n + CHUNK * n)
            x = np.einsum("mij,mj->mi", self.F, self.x_end)
            x[:, self.rows] += (self.S @ normals[: k * n].reshape(k, n)).T
            e = normals[k * n: k * n + k * (CHUNK - 1) * n].reshape(k, CHUNK - 1, n)
            self.col = 0
            self._propagate(np.arange(n), x, 0, e, normals[k * n + k * (CHUNK - 1) * n:].reshape(CHUNK, n))


def _drive(sims, steps, seed, n, resets=True):
    """Step the simulators alike (the same generator seed each) through chunk ends, blocks and
    masked resets at random columns; yield the states and measurements of every column."""
    rngs = [np.random.default_rng(seed) for _ in sims]
    plan = np.random.default_rng(seed + 1)
    for s, r in zip(sims, rngs):
        s.start(r)
    for t in range(steps):
        if t:
            for s, r in zip(sims, rngs):
                s.advance(r)
        if resets and t and plan.random() < 0.04:
            idx = np.flatnonzero(plan.random(n) < 0.5)
            if len(idx):
                for s, r in zip(sims, rngs):
                    s.reset(r, idx)
        yield [(np.array(s.state[s.col]), np.array(s.z[s.col]).reshape(n)) for s in sims]


SEA_MODELS = [("paper", ShipModel()), ("random", ShipModel()), ("irregular", ShipModel()),
              ("random", ShipModel(b=0.01, dt=0.25, process_noise=0.5)), ("paper", ShipModel(wave_prior_var=0.3))]


@pytest.mark.parametrize("sea_kind,base", SEA_MODELS)
@pytest.mark.parametrize("n", [1, 7, 40])  # whole-block products up to SMALL sub-environments, steps above
def test_simulator_equals_the_dense_product(sea_kind, base, n):
    """The structured simulator (rotations, 2x2 ship block, its coupling) against the dense
    product on the same draws, through 5 chunks with masked resets: with the same model (F
    assembled from the blocks) the states agree to 1e-12 (in practice 1e-13); with the dense
    exponential of discretize_seas (itself 1e-15 off the exact F) to 1e-12 of the largest state;
    the float32 measurements to one unit in the last place."""
    steps = 5 * CHUNK
    fast, same, dense = ShipSimulator(base, sea_kind, n), DenseSimulator(base, sea_kind, n, True), DenseSimulator(base, sea_kind, n, False)
    worst_same = worst_dense = scale = 0.0
    for (xf, zf), (xs, zs), (xd, zd) in _drive([fast, same, dense], steps, seed=3, n=n):
        worst_same = max(worst_same, np.abs(xf - xs).max())
        worst_dense = max(worst_dense, np.abs(xf - xd).max())
        scale = max(scale, np.abs(xd).max())
        np.testing.assert_array_max_ulp(zf.astype(np.float32), zs.astype(np.float32), maxulp=1)
    assert worst_same <= 1e-12, worst_same
    assert worst_dense <= 1e-12 * scale, (worst_dense, scale)


@pytest.mark.parametrize("sea_kind", ["paper", "random", "irregular"])
def test_simulator_arithmetic_does_not_depend_on_the_blocks(sea_kind, monkeypatch):
    """Every sum runs in a fixed order: propagating one column at a time instead of a block
    gives the same bits (above SMALL sub-environments; up to it a block is the whole chunk)."""
    n, steps = 40, 3 * CHUNK + 5
    ref = [x for x in _drive([ShipSimulator(ShipModel(), sea_kind, n)], steps, seed=8, n=n)]
    monkeypatch.setattr(sim_base, "BLOCK", 1)
    for (a,), (b,) in zip(ref, _drive([ShipSimulator(ShipModel(), sea_kind, n)], steps, seed=8, n=n)):
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])


@pytest.mark.parametrize("env_id", ["ShipEstimate-v0", "ShipPredictRandomSea-v0", "ShipEstimateIrregular-v0"])
def test_vector_env_pickle_mid_chunk_continues_identically(env_id):
    """Pickled with blocks of the chunk still to propagate, and after a masked reset."""
    venv = gym.make_vec(env_id, num_envs=5)
    venv.reset(seed=4)
    a = np.zeros(venv.action_space.shape, np.float32)
    for _ in range(20):
        venv.step(a)
    venv.reset(options={"reset_mask": np.array([True, False, False, True, False])})
    clone = pickle.loads(pickle.dumps(venv))
    for _ in range(150):
        assert data_equivalence(venv.step(a), clone.step(a), exact=True)


def test_observations_held_by_the_caller_never_change():
    """Observations and states once returned stay as they were through chunk refills."""
    venv = gym.make_vec("ShipEstimateRandomSea-v0", num_envs=3)
    a = np.zeros((3, 2), np.float32)
    obs, info = venv.reset(seed=0)
    held = [(obs, info["state"], obs.copy(), info["state"].copy())]
    for t in range(4 * CHUNK):
        obs, _, _, _, info = venv.step(a)
        if t % 5 == 0:
            held.append((obs, info["state"], obs.copy(), info["state"].copy()))
    for o, s, oc, sc in held:
        np.testing.assert_array_equal(o, oc)
        np.testing.assert_array_equal(s, sc)


def test_vector_env_lgm_is_the_dense_model_of_its_seas():
    venv = gym.make_vec("ShipEstimateIrregular-v0", num_envs=4)
    _, info = venv.reset(seed=1)
    lgm = venv.unwrapped.lgm
    ref = discretize_sea_vectors(venv.unwrapped.base_model, info["sea"])
    np.testing.assert_array_equal(lgm.F, ref.F)
    np.testing.assert_array_equal(lgm.m0, ref.m0)
    assert lgm.F.shape == (4, 26, 26) and venv.unwrapped.lgm is lgm  # built once per set of seas
    venv.reset(options={"reset_mask": np.array([True, False, False, False])})
    assert not np.array_equal(venv.unwrapped.lgm.F[0], lgm.F[0])


def test_simulator_takes_any_number_of_components():
    for sea_kind, N in [("random", 1), ("random", 17), ("irregular", 5), ("random", 0)]:
        sim = ShipSimulator(ShipModel(), sea_kind, 6, n_components=N)
        rng = np.random.default_rng(0)
        sim.start(rng)
        for _ in range(2 * CHUNK):
            sim.advance(rng)
        assert sim.sea.shape == (6, 2 + 4 * N) and np.isfinite(sim.state[sim.col]).all()
        assert sim.nbytes() > 0
    with pytest.raises(ValueError, match="paper sea"):
        ShipSimulator(ShipModel(), "paper", 2, n_components=5)
