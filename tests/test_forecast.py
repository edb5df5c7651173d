"""The forecast ids' scoring rules and the timing of their rewards (ship_gym.forecast, ship_gym.envs.ship_forecast)."""

import gymnasium as gym
import numpy as np
import pytest
from scipy import integrate, stats

import ship_gym
from ship_gym.forecast import LOG_STD_BOUNDS, crps, interval_half_widths, log_score


def test_log_score_is_the_gaussian_log_density():
    y, m, ls = np.array([0.3, -2.0, 5.0]), np.array([0.0, -1.0, 4.0]), np.array([-1.0, 0.0, 0.5])
    np.testing.assert_allclose(log_score(y, m, ls), stats.norm.logpdf(y, m, np.exp(ls)), rtol=1e-12)


def test_crps_is_the_integral_of_the_squared_cdf_difference():
    for y, m, s in [(0.3, 0.0, 1.0), (-2.0, 1.0, 0.5), (4.0, 4.2, 3.0)]:
        value, _ = integrate.quad(lambda x: (stats.norm.cdf(x, m, s) - (x >= y)) ** 2, -60, 60, points=[y], limit=400)
        assert crps(y, m, np.log(s)) == pytest.approx(value, rel=1e-7)


def test_log_std_is_clipped_so_an_overconfident_forecast_costs_a_finite_score():
    assert np.isfinite(log_score(1.0, 0.0, -1e6))
    assert log_score(1.0, 0.0, -1e6) == log_score(1.0, 0.0, LOG_STD_BOUNDS[0])
    assert log_score(1.0, 0.0, 1e6) == log_score(1.0, 0.0, LOG_STD_BOUNDS[1])


def test_half_widths_of_the_central_intervals():
    np.testing.assert_allclose(interval_half_widths(), [stats.norm.ppf(0.75), stats.norm.ppf(0.95)], rtol=1e-12)


def test_each_lead_is_paid_when_its_truth_arrives():
    """Actions whose means are marked by the step they were made at: the reward of step t is the
    mean log score of lead l of the forecast made at t - l, for l <= min(t, L)."""
    L = 3
    env = gym.make("ShipForecast-v0", lead_time=L * 0.5)
    _, info = env.reset(seed=5)
    made = []
    for t in range(12):
        a = np.zeros((2, L + 1), dtype=np.float32)
        a[0] = 0.1 * t + 0.01 * np.arange(L + 1)
        a[1] = -0.5 + 0.1 * np.arange(L + 1)
        made.append(a.astype(float))
        q = info["state"][0]
        _, reward, _, _, info = env.step(a)
        due = [log_score(q, made[t - l][0, l], made[t - l][1, l]) for l in range(min(t, L) + 1)]
        assert reward == pytest.approx(np.mean(due), rel=1e-12)


@pytest.mark.parametrize("env_id", ship_gym.FORECAST_IDS)
def test_a_single_env_and_the_vector_env_of_one_pay_the_same_bits(env_id):
    env = gym.make(env_id)
    venv = gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point")
    assert env.action_space == venv.single_action_space and env.action_space.shape == (2, 41)
    o1, _ = env.reset(seed=3)
    o2, _ = venv.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(200):
        a = np.concatenate([rng.normal(size=(1, 41)), rng.uniform(-9, 6, size=(1, 41))]).astype(np.float32)
        o1, r1, _, t1, _ = env.step(a)
        o2, r2, _, t2, _ = venv.step(a[None])
        assert r1 == r2[0] and np.array_equal(o1, o2[0]) and t1 == t2[0]
    assert t1


def test_the_vector_env_pays_zero_on_its_reset_step_and_nothing_of_the_last_episode():
    venv = gym.make_vec("ShipForecast-v0", num_envs=3, vectorization_mode="vector_entry_point")
    venv.reset(seed=1)
    a = np.zeros((3, 2, 41), dtype=np.float32)
    for _ in range(200):
        _, r, _, trunc, info = venv.step(a)
    assert trunc.all()
    q0 = None
    _, r, _, _, info = venv.step(a)  # the autoreset step
    assert np.all(r == 0)
    q0 = info["state"][:, 0]
    _, r, _, _, _ = venv.step(a)  # lead 0 of this step's forecast only: log N(q(0); 0, 1)
    np.testing.assert_allclose(r, log_score(q0, 0.0, 0.0), rtol=1e-12)


@pytest.mark.parametrize("bad, message", [(0.3, "whole number of steps"), (100.0, "beyond the episode"),
                                          (-1.0, "positive"), ("20", "real number"), (None, "real number")])
def test_a_bad_lead_time_is_refused_by_name(bad, message):
    with pytest.raises(ValueError, match=message):
        gym.make("ShipForecast-v0", lead_time=bad)


def test_the_task_declares_the_leads():
    task = gym.make("ShipForecastRandomSea-v0", lead_time=5.0).unwrapped.task
    assert task.forecasts and not task.predicts and task.lead_steps == 10 and task.velocity_state is None
    np.testing.assert_array_equal(task.lead_times, 0.5 * np.arange(11))
    assert task.action_shape == (2, 11)


def test_the_climatological_variance_of_the_paper_sea_is_its_stationary_variance():
    """Var(q) = the ship's stationary noise response (discrete Lyapunov equation of its block) plus
    the forced response |G(j w)|^2 |sum_i A_i e^(j b_i)|^2 / 2 of eq. (9)'s three in-phase-frequency components."""
    import scipy.linalg

    from ship_gym.forecast import climatology
    from ship_gym.task import task_of

    task = task_of("ShipForecast-v0")
    m, lgm = task.model, task.model.discretize()
    noise = scipy.linalg.solve_discrete_lyapunov(lgm.F[:2, :2], lgm.Q[:2, :2])[0, 0]
    w = m.frequencies[0]
    forced = abs(1 / (m.a * (1j * w) ** 2 + m.b * 1j * w + m.c)) ** 2 * abs(np.sum(np.multiply(m.amplitudes, np.exp(1j * np.asarray(m.phases))))) ** 2 / 2
    clim = climatology(task)
    assert clim.stationary_variance == pytest.approx(noise + forced, rel=0.01)
    assert clim.persistence[0] == pytest.approx(m.measurement_noise, rel=0.03)  # lead 0: persistence errs by v(k)
    assert clim.lead_variance.shape == clim.persistence.shape == (task.lead_steps + 1,)


@pytest.mark.parametrize("env_id, name", [("ShipEstimate-v0", "lead_time"), ("ShipPredictRandomSea-v0", "lead_time"),
                                          ("ShipForecast-v0", "horizon")])
def test_the_other_familys_argument_is_an_unknown_keyword(env_id, name):
    for make in (lambda: gym.make(env_id, **{name: 5.0}),
                 lambda: gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", **{name: 5.0})):
        with pytest.raises(TypeError, match=f"unexpected keyword argument '{name}'"):
            make()
