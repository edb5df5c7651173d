"""Buoy baselines: built from the task, unbatched answers for one sample, the shared Kalman core."""

import gymnasium as gym
import numpy as np
import pytest

from baselines.buoy import (
    BUOY_BASELINE_NAMES,
    DISPLACEMENT,
    DISPLACEMENTS,
    N_DOF,
    N_STATES,
    PITCH,
    ROLL,
    make_buoy_baseline,
    state_index,
)
from ship_gym.buoy.envs import HEAVE
from ship_gym.buoy.registration import BUOY_ENV_IDS
from ship_gym.task import env_task
from ship_gym.waves import GRAVITY


def _observations(env_id, n_envs=4, steps=40, seed=3):
    """``(steps, n_envs, 6)`` IMU samples of one vector-env rollout (they do not depend on the actions)."""
    venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=seed)
    out = [obs]
    for _ in range(steps - 1):
        obs, *_ = venv.step(np.zeros(venv.action_space.shape, np.float32))
        out.append(obs)
    return np.array(out)


def _run(est, observations):
    """Actions and the final state of ``est`` over a batch of observation sequences, one episode."""
    state, actions = None, []
    for k, obs in enumerate(observations):
        a, state = est.predict(obs, state, episode_start=np.full(len(obs), k == 0))
        actions.append(a)
    return np.array(actions), state


@pytest.mark.parametrize("env_id", BUOY_ENV_IDS)
@pytest.mark.parametrize("name", BUOY_BASELINE_NAMES)
def test_task_env_and_id_give_the_same_baseline(env_id, name):
    env = gym.make(env_id)
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    sources = (env_task(env), env.unwrapped.task, env, env.unwrapped, venv, venv.task, env_id)
    built = [make_buoy_baseline(name, s) for s in sources]
    obs = _observations(env_id)
    runs = [_run(b, obs)[0] for b in built]
    predicts = env_id == "BuoyPredict-v0"
    assert runs[0].shape == (len(obs), obs.shape[1], 1 if predicts else N_DOF) and runs[0].dtype == np.float32
    for est, actions in zip(built, runs):
        assert est.name == name and est.privileged is False and est.env_id == env_id
        assert est.task.family == "buoy" and est.task.predicts == predicts
        assert est.task.model == env.unwrapped.config
        np.testing.assert_array_equal(actions, runs[0])


def test_other_families_and_unknown_names_are_refused():
    ship = env_task(gym.make("ShipEstimate-v0"))
    assert ship.family == "ship"
    for bad in (ship, "ShipPredict-v0", gym.make("ShipEstimate-v0")):
        with pytest.raises(ValueError, match="buoy baselines need a buoy task .* 'ship' task") as err:
            make_buoy_baseline("buoy-kalman", bad)
        assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="not a ship-gym environment"):
        make_buoy_baseline("buoy-highpass", object())
    with pytest.raises(ValueError, match="unknown buoy baseline 'oracle'") as err:
        make_buoy_baseline("oracle", "BuoyEstimate-v0")
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("env_id", BUOY_ENV_IDS)
@pytest.mark.parametrize("name", BUOY_BASELINE_NAMES)
def test_one_sample_is_answered_unbatched(env_id, name):
    obs = _observations(env_id, n_envs=1, steps=12)
    est = make_buoy_baseline(name, env_id)
    batched, _ = _run(est, obs)
    state, single = None, []
    for k, o in enumerate(obs[:, 0]):
        a, state = est.predict(o, state, episode_start=k == 0)
        single.append(a)
    single = np.array(single)
    assert single.shape == (len(obs),) + est.task.action_shape and single.dtype == np.float32
    np.testing.assert_array_equal(single, batched[:, 0])
    for shape in ((5,), (2, 7), (1, 2, 6), (0, 6)):
        with pytest.raises(ValueError, match="shape"):
            est.predict(np.zeros(shape, np.float32))
    with pytest.raises(ValueError, match="NaN or inf"):
        est.predict(np.full((2, 6), np.nan, np.float32))


def test_kalman_gains_are_the_joseph_form_recursion():
    est = make_buoy_baseline("buoy-kalman", "BuoyEstimate-v0")
    F, H, Q, R, P = est.F, est.H, est.Q, est.R, est.P0.copy()
    assert F.shape == Q.shape == P.shape == (N_STATES, N_STATES) and H.shape == (N_DOF, N_STATES)
    eye = np.eye(N_STATES)
    for k in range(8):
        if k:
            P = F @ P @ F.T + Q
        S = H @ P @ H.T + R
        K = np.linalg.solve(S, H @ P).T
        P = (eye - K @ H) @ P @ (eye - K @ H).T + K @ R @ K.T
        np.testing.assert_allclose(est.gains.K[k], K, rtol=0, atol=1e-12)
    # the table covers an episode before the first step (precomputed, not grown mid-episode)
    assert len(est.gains) >= est.task.episode_steps


def test_kalman_model_variances_update_and_prediction():
    est = make_buoy_baseline("buoy-kalman", "BuoyEstimate-v0")
    pred = make_buoy_baseline("buoy-kalman", "BuoyPredict-v0")
    # the prior of each displacement is its nominal variance m0 (the stationary resonator output)
    y = state_index(np.arange(N_DOF), DISPLACEMENT)
    np.testing.assert_array_equal(y, DISPLACEMENTS)
    np.testing.assert_allclose(np.diag(est.P0)[y], est.m0, rtol=1e-9)
    obs = _observations("BuoyEstimate-v0", n_envs=3, steps=30)
    actions, (x, k) = _run(est, obs)
    assert np.all(k == len(obs))
    np.testing.assert_array_equal(actions[-1], x[:, DISPLACEMENTS].astype(np.float32))
    # one more step by hand: x <- F x; x <- x + K_k (z - H x), the vertical channel levelled first
    z = obs[-1].astype(float)
    a, (x1, _) = est.predict(z, (x, k))
    xp = x @ est.F.T
    roll, pitch = xp[:, state_index(ROLL, DISPLACEMENT)], xp[:, state_index(PITCH, DISPLACEMENT)]
    f = z[:, :3]  # the earth-frame vertical acceleration, third row of R(roll, pitch) f - g e_z
    z[:, HEAVE] = (-np.sin(pitch) * f[:, 0] + np.cos(pitch) * np.sin(roll) * f[:, 1]
                   + np.cos(pitch) * np.cos(roll) * f[:, 2] - GRAVITY)
    expected = xp + (est.gains.K[len(obs)] @ (z - xp @ est.H.T)[..., None])[..., 0]
    np.testing.assert_allclose(x1, expected, rtol=1e-12, atol=1e-12)
    # BuoyPredict: the same filter, answering H_z F^h x (h = 4 steps)
    assert pred.task.horizon_steps == 4
    p_actions, (xq, _) = _run(pred, obs)
    np.testing.assert_array_equal(xq, x)
    ahead = (x @ np.linalg.matrix_power(est.F, 4).T)[:, state_index(HEAVE, DISPLACEMENT)]
    np.testing.assert_allclose(p_actions[-1, :, 0], ahead.astype(np.float32), rtol=1e-6, atol=1e-7)
