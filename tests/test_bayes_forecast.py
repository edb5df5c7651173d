"""bayes on the Forecast ids: the moment-matched mixture of its particles' Kalman forecasts, checked
against dense Kalman filters, and consistent with its own estimate and prediction."""

import gymnasium as gym
import numpy as np
import pytest

import ship_gym
from baselines import make_baseline
from baselines.bayes import BayesEstimator
from baselines.kalman import innovation_loglik, kf_predict, kf_update
from ship_gym.forecast import gaussian_forecast
from ship_gym.model import SHIP_STATES, continuous_matrix, expm_batched, sea_independent_part
from ship_gym.task import task_of
from test_baselines_bayes import _observations


def _dense_forecast(F, Q, x, P, leads):
    """``e_0^T F^l x`` and ``[F^l P F^lT + sum_{i<l} F^i Q F^iT]_00`` for l = 0..leads, by dense powers."""
    mean, var = np.empty(leads + 1), np.empty(leads + 1)
    Fl, noise = np.eye(len(x)), np.zeros_like(P)
    for lead in range(leads + 1):
        mean[lead] = (Fl @ x)[0]
        var[lead] = (Fl @ P @ Fl.T + noise)[0, 0]
        noise = noise + Fl @ Q @ Fl.T
        Fl = F @ Fl
    return mean, var


def _particle_F(est, phi):
    """The dense one-step F of every particle's model ``(n, P, d, d)``, from its encounter frequencies."""
    we, _, _ = est.sea.components(phi)  # (N, n, P)
    model = est.task.model
    return expm_batched(continuous_matrix(model.a, model.b, model.c, np.moveaxis(we, 0, -1)) * model.dt)


def test_paper_sea_is_the_exact_kalman_forecast():
    """One particle on the known sea: the forecast is the matched Kalman filter's, from the dense
    model of ``task.model.discretize()`` and the filter's covariance, to 1e-9, with a staggered restart."""
    task = task_of("ShipForecast-v0")
    est = BayesEstimator(task, 64)
    assert est.n_particles == 1 and est.lead_steps == task.lead_steps == 40
    lgm = task.model.discretize()
    n, T, L = 2, 70, task.lead_steps
    z = _observations("ShipForecast-v0", n, T, seed=3).astype(float)
    starts = np.zeros((T, n), dtype=bool)
    starts[0] = True
    starts[33, 1] = True
    state, dense = None, [None] * n
    for t in range(T):
        a, state = est.predict(z[t], state, starts[t])
        mean, var = est.forecast_moments(state)
        x_j, P_j = est.particle_gaussians(state)
        for e in range(n):
            if starts[t, e]:
                x, P = lgm.m0.copy(), lgm.P0.copy()
            else:
                x, P = kf_predict(*dense[e], lgm.F, lgm.Q)
            x, P, _, _ = kf_update(x, P, z[t, e], lgm.H, lgm.R)
            dense[e] = (x, P)
            assert np.max(np.abs(x_j[e, 0] - x)) <= 1e-9 and np.max(np.abs(P_j[e, 0] - P)) <= 1e-9, (t, e)
            ref_mean, ref_var = _dense_forecast(lgm.F, lgm.Q, x, P, L)
            assert np.max(np.abs(mean[e] - ref_mean)) <= 1e-9, (t, e)
            assert np.max(np.abs(var[e] - ref_var)) <= 1e-9, (t, e)
        assert np.array_equal(a, gaussian_forecast(mean, var))


@pytest.mark.parametrize("env_id", ["ShipForecastRandomSea-v0", "ShipForecastIrregular-v0"])
def test_mixture_is_the_particles_dense_kalman_forecasts(env_id):
    """Without moves each particle is the dense Kalman filter of its own F(theta): the mixture's mean
    and variance are the weighted moments of their dense forecasts, with weights from their dense
    innovation likelihoods; the action is that mixture."""
    task = task_of(env_id)
    n, P, T, L = 2, 3, 30, task.lead_steps
    est = BayesEstimator(task, P, ess_threshold=0.0, seed=5, dtype="float64")
    z = _observations(env_id, n, T, seed=2).astype(float)
    N = est.n_components
    shared = sea_independent_part(task.model, N)
    state, filters = None, None
    for t in range(T):
        a, state = est.predict(z[t], state)
        if t == 0:
            F = _particle_F(est, state.phi)
            _, var0, _ = est.sea.components(state.phi)
            var0 = np.broadcast_to(np.asarray(var0).reshape(np.shape(var0) + (1, 1)[: 3 - np.ndim(var0)]), (N, n, P))
            filters = {}
            for e in range(n):
                for j in range(P):
                    P0 = shared.P0.copy()
                    P0[SHIP_STATES:, SHIP_STATES:] = np.diag(np.repeat(var0[:, e, j], 2))
                    filters[e, j] = [shared.m0.copy(), P0, 0.0]
        mean, var = est.forecast_moments(state)
        assert np.array_equal(a, gaussian_forecast(mean, var))
        x_j, P_j = est.particle_gaussians(state)
        for e in range(n):
            means, variances = np.empty((P, L + 1)), np.empty((P, L + 1))
            for j in range(P):
                x, C, loglik = filters[e, j]
                if t:
                    x, C = kf_predict(x, C, F[e, j], shared.Q)
                x, C, nu, S = kf_update(x, C, z[t, e], shared.H, shared.R)
                filters[e, j] = [x, C, loglik + innovation_loglik(nu, S)]
                assert np.max(np.abs(x_j[e, j] - x)) <= 1e-9 * max(1.0, np.abs(x).max()), (t, e, j)
                assert np.max(np.abs(P_j[e, j] - C)) <= 1e-9 * np.abs(C).max(), (t, e, j)
                means[j], variances[j] = _dense_forecast(F[e, j], shared.Q, x, C, L)
            lw = np.array([filters[e, j][2] for j in range(P)])
            w = np.exp(lw - lw.max())
            w /= w.sum()
            ref_mean = w @ means
            ref_var = w @ (variances + (means - ref_mean) ** 2)
            assert np.allclose(np.exp(state.log_w[e]), w, rtol=1e-8, atol=1e-12), (t, e)
            assert np.max(np.abs(mean[e] - ref_mean)) <= 1e-8 * max(1.0, np.abs(ref_mean).max()), (t, e)
            assert np.max(np.abs(var[e] - ref_var)) <= 1e-8 * ref_var.max(), (t, e)


@pytest.mark.parametrize("env_id", ["ShipForecastRandomSea-v0", "ShipForecastIrregular-v0"])
def test_mixture_moments_after_moves(env_id):
    """In float32 with resampling and moves: the mixture moments of the belief equal the weighted
    moments of the dense forecasts ``e_0^T F_j^l x_j``, ``[F_j^l P_j F_j^lT + sum F^i Q F^iT]_00`` of its
    particles' Gaussians and current F(theta_j)."""
    task = task_of(env_id)
    est = make_baseline("bayes", task, particles=16)
    n, T, L = 2, 80, task.lead_steps
    z = _observations(env_id, n, T, seed=6)
    Q = sea_independent_part(task.model, est.n_components).Q
    state, resampled = None, 0
    for t in range(T):
        before = None if state is None else state.phi.copy()
        a, state = est.predict(z[t], state)
        resampled += before is not None and not np.array_equal(before, state.phi)
        if t % 20 != 19:
            continue
        mean, var = est.forecast_moments(state)
        x, cov = est.particle_gaussians(state)
        F = _particle_F(est, state.phi)
        w = np.exp(state.log_w)
        pm, pv = est.particle_forecasts(state)
        for e in range(n):
            dense = [_dense_forecast(F[e, j], Q, x[e, j], cov[e, j], L) for j in range(est.n_particles)]
            means, variances = (np.array(d) for d in zip(*dense))
            ref_mean = w[e] @ means
            ref_var = w[e] @ (variances + (means - ref_mean) ** 2)
            scale = max(1.0, np.abs(ref_mean).max())
            assert np.max(np.abs(pm[e] - means)) <= 1e-4 * scale and np.max(np.abs(pv[e] / variances - 1)) <= 1e-4
            assert np.max(np.abs(mean[e] - ref_mean)) <= 1e-4 * scale, (t, e)
            assert np.max(np.abs(var[e] / ref_var - 1)) <= 1e-4, (t, e)
    assert resampled, "no episode resampled: the moves went untested"


@pytest.mark.parametrize("env_id", ship_gym.FORECAST_IDS)
def test_shapes_and_finite_on_every_forecast_id(env_id):
    """``(n, 2, L + 1)`` float32 in the action space, finite, from the env's own episodes (the
    recorded id included), and ``(2, L + 1)`` for one observation."""
    task = task_of(env_id)
    est = make_baseline("bayes", task, particles=8)
    venv = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=1)
    state, rewards = None, []
    for _ in range(50):
        a, state = est.predict(obs, state)
        assert a.shape == (3,) + task.action_shape and a.dtype == np.float32 and np.all(np.isfinite(a))
        assert venv.single_action_space.contains(a[0])
        obs, reward, *_ = venv.step(a)
        rewards.append(reward)
    venv.close()
    assert np.all(np.isfinite(rewards))
    single, _ = est.predict(np.zeros(1, dtype=np.float32))
    assert single.shape == task.action_shape and single.dtype == np.float32
    with pytest.raises(ValueError, match="not a forecast id"):
        make_baseline("bayes", task_of("ShipEstimateRandomSea-v0"), particles=8).forecast_moments(state)


@pytest.mark.parametrize("forecast_id, estimate_id", [
    ("ShipForecast-v0", "ShipEstimate-v0"),
    ("ShipForecastRandomSea-v0", "ShipEstimateRandomSea-v0"),
    ("ShipForecastIrregular-v0", "ShipEstimateIrregular-v0"),
    ("ShipForecastRecorded-v0", "ShipEstimateRecorded-v0"),
])
def test_lead_zero_is_the_estimate(forecast_id, estimate_id):
    """On the same episodes (the same env seed gives the same measurements), the forecast's lead-0
    mean is bayes' position estimate on the Estimate id, resampling and moves included."""
    z = _observations(forecast_id, 3, 60, seed=7)
    assert np.array_equal(z, _observations(estimate_id, 3, 60, seed=7))
    fc = make_baseline("bayes", task_of(forecast_id), particles=32)
    es = make_baseline("bayes", task_of(estimate_id), particles=32)
    sf = se = None
    for t in range(len(z)):
        a, sf = fc.predict(z[t], sf)
        b, se = es.predict(z[t], se)
        assert np.max(np.abs(a[:, 0, 0] - b[:, 0])) <= 1e-5 * max(1.0, np.abs(b[:, 0]).max()), t
    assert np.array_equal(sf.log_w, se.log_w) and np.array_equal(sf.phi, se.phi)


def test_lead_h_is_the_prediction():
    """Lead h of the forecast is bayes' h-step prediction on the Predict id of the same sea."""
    predict = task_of("ShipPredictRandomSea-v0")
    h = predict.horizon_steps
    z = _observations("ShipForecastRandomSea-v0", 3, 40, seed=8)
    fc = make_baseline("bayes", task_of("ShipForecastRandomSea-v0"), particles=32)
    pr = make_baseline("bayes", predict, particles=32)
    sf = sp = None
    for t in range(len(z)):
        a, sf = fc.predict(z[t], sf)
        b, sp = pr.predict(z[t], sp)
        assert np.max(np.abs(a[:, 0, h] - b[:, 0])) <= 1e-5 * max(1.0, np.abs(b[:, 0]).max()), t


def test_blocks_of_environments_change_nothing():
    """The forecast over blocks of environments (two and a partial one here) is bit for bit the
    forecast of one block."""
    env_id = "ShipForecastIrregular-v0"
    z = _observations(env_id, 5, 30, seed=9)
    one, blocks = (make_baseline("bayes", task_of(env_id), particles=16) for _ in range(2))
    blocks.forecast_block = 2
    s1 = s2 = None
    for t in range(len(z)):
        a, s1 = one.predict(z[t], s1)
        b, s2 = blocks.predict(z[t], s2)
        assert np.array_equal(a, b), t
    assert all(np.array_equal(x, y) for x, y in zip(one.particle_forecasts(s1), blocks.particle_forecasts(s2)))


def test_a_shorter_lead_time_is_the_first_leads():
    """With ``lead_time`` 5 s (L = 10) the forecast is the first 11 leads of the default one."""
    env_id = "ShipForecastRandomSea-v0"
    venv = gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point", lead_time=5.0)
    short_task = venv.task
    venv.close()
    assert short_task.lead_steps == 10
    z = _observations(env_id, 3, 30, seed=4)
    short = make_baseline("bayes", short_task, particles=16)
    full = make_baseline("bayes", task_of(env_id), particles=16)
    s1 = s2 = None
    for t in range(len(z)):
        a, s1 = short.predict(z[t], s1)
        b, s2 = full.predict(z[t], s2)
        assert a.shape == (3, 2, 11) and np.array_equal(a, b[..., :11]), t
