"""The classical baselines' Gaussian forecasts on the Forecast ids.

The Kalman family's forecast is exact on its own model: mean ``H F^l x(k|k)``, variance
``H (F^l P(k|k) F^lT + sum_{j<l} F^j Q F^jT) H^T``. The references here are written out directly:
the dense transition of each episode (the clairvoyant filter), the known forcing propagated step
by step (the recorded sea), matrix powers per hypothesis and the mixture's moments by their
definition (the bank), the Riccati recursion of a plain loop (the matched filter's scores).
Episodes restart at different steps, at the wave-forcing blocks' boundaries and inside them.
"""

import gymnasium as gym
import numpy as np
import pytest

import ship_gym
from baselines import BASELINE_NAMES, FORECAST_BASELINE_NAMES, make_baseline
from baselines.kalman import riccati_step
from ship_gym.envs.recorded import recorded_forcing
from ship_gym.errors import UserInputError
from ship_gym.forecast import NOMINAL_COVERAGE, climatology, clip_log_std, gaussian_forecast, interval_half_widths, log_score
from ship_gym.model import discretize_sea_vectors
from ship_gym.play import play
from ship_gym.task import task_of
from test_baselines_clairvoyant import record

SEED = 31_000_000
EPISODES = 1000
FORECASTERS = tuple(n for n in BASELINE_NAMES if n != "bayes")  # bayes's forecasts: tests/test_bayes_forecast.py


def run_moments(est, zs, starts, seas):
    """Per step of a recording (``test_baselines_clairvoyant.record``): ``(action, state, mean,
    var)``, the float64 moments the action was built from; seas through the privileged channel."""
    state, out = None, []
    for z, start, sea in zip(zs, starts, seas):
        if est.privileged and start.any():
            idx = np.flatnonzero(start)
            est.observe_seas(idx, sea[idx])
        a, state = est.predict(z[:, None].astype(np.float32), state, start)
        mean, var = est.forecast_moments(state)
        assert np.array_equal(a, gaussian_forecast(mean, var))
        out.append((a, state, mean, var))
    return out


def propagate(F, Q, x, P, L):
    """``([x(k+l|k)]_0, [P(k+l|k)]_00)`` for l = 0..L by the one-step recursions
    ``x <- F x``, ``P <- F P F^T + Q``; ``F (n, d, d)``, ``Q (d, d)``, ``x (n, d)``, ``P (n, d, d)``."""
    mean, var = np.empty((len(x), L + 1)), np.empty((len(x), L + 1))
    for l in range(L + 1):
        mean[:, l], var[:, l] = x[:, 0], P[:, 0, 0]
        x = np.einsum("nij,nj->ni", F, x)
        P = F @ P @ np.swapaxes(F, -1, -2) + Q
    return mean, var


# ---------------------------------------------------------------------------------------------
# the matched filter on the paper sea: calibrated, and scored at its Riccati value
def riccati_lead_variances(task, T):
    """``var (T, L + 1)``: ``[F^l P(k|k) F^lT + sum_{j<l} F^j Q F^jT]_00`` from the Riccati recursion
    of the paper sea's model, a plain loop."""
    m = task.model.discretize()
    L = task.lead_steps
    var, P = np.empty((T, L + 1)), m.P0
    for k in range(T):
        _, _, P_post, P = riccati_step(P, m.F, m.H, m.Q, m.R)
        S = P_post
        for l in range(L + 1):
            var[k, l] = S[0, 0]
            S = m.F @ S @ m.F.T + m.Q
    return var


def paid_forecasts(name, env_id, episodes=EPISODES):
    """``name`` over ``episodes`` episodes of ``env_id`` (privileged ones through the arena's
    channel): per lead the paid forecasts' standardized errors ``u = (q(k+l) - m_l(k)) / s_l(k)``
    ``(T - l, episodes)``, their log scores, and the log standard deviations reported ``(T,
    episodes, L + 1)``."""
    task = task_of(env_id)
    venv = gym.make_vec(env_id, num_envs=episodes, vectorization_mode="vector_entry_point")
    est = make_baseline(name, task)
    (b,) = list(play(est, venv, task, episodes, SEED, privileged=est.privileged))
    venv.close()
    T, L = task.episode_steps, task.lead_steps
    q = b.states[:, :, task.scored_state]
    u = [(q[l:T] - b.actions[:T - l, :, 0, l]) * np.exp(-b.actions[:T - l, :, 1, l]) for l in range(L + 1)]
    scores = [log_score(q[l:T], b.actions[:T - l, :, 0, l], b.actions[:T - l, :, 1, l]) for l in range(L + 1)]
    return task, u, scores, b.actions[:, :, 1, :]


def assert_covered(u, tolerance=0.015):
    for p, z in zip(NOMINAL_COVERAGE, interval_half_widths()):
        coverage = np.array([np.mean(np.abs(e) <= z) for e in u])
        assert np.all(np.abs(coverage - p) <= tolerance), (p, coverage.min(), coverage.max())


@pytest.fixture(scope="module")
def matched_paper():
    return paid_forecasts("kalman-matched", "ShipForecast-v0")


def test_matched_central_intervals_cover_their_nominal_level_at_every_lead(matched_paper):
    """Coverage of the central 50 % and 90 % intervals within 1.5 points at every lead over 1000
    episodes. The tolerance: a lead's 1000 (T - l) >= 160 000 hits would be binomial with a
    standard deviation of 0.1 points at 50 % if independent, but the forecasts of one episode
    share most of their error (successive steps, and neighbouring leads), so the episodes are the
    independent unit: their spread gives 0.13-0.34 points (0.08-0.22 at 90 %) per lead, and
    1.5 points is over four of them (the 400-episode standard errors, up to 0.53 points, would
    leave three)."""
    assert_covered(matched_paper[1])


@pytest.mark.parametrize("env_id", ["ShipForecastRandomSea-v0", "ShipForecastIrregular-v0", "ShipForecastRecorded-v0"])
def test_the_oracles_are_calibrated_at_every_lead(env_id):
    """The clairvoyant filter (random, irregular seas) and the known-input filter (the recorded
    sea) likewise: their central 50 % and 90 % intervals within 1.5 points at every lead over
    1000 episodes (the episodes' spread: at most 0.34 points per lead)."""
    assert_covered(paid_forecasts("kalman-matched", env_id)[1])


def test_matched_log_score_is_its_riccati_value(matched_paper):
    """The filter reports the Riccati variances (to float32), and its mean log score over the paid
    (k, l) equals ``mean of -log(2 pi var_l(k)) / 2 - 1/2`` over them within 0.01 nats: 2.5
    standard errors of the mean over 1000 episodes (0.004 nats from the spread of the episodes'
    means, which are the independent unit)."""
    task, _, scores, log_std = matched_paper
    T, L = task.episode_steps, task.lead_steps
    var = riccati_lead_variances(task, T)
    assert np.max(np.abs(log_std - np.float32(0.5 * np.log(var))[:, None, :])) <= 1e-6
    expected = np.concatenate([-0.5 * np.log(2 * np.pi * var[:T - l, l]) - 0.5 for l in range(L + 1)]).mean()
    realized = np.concatenate([s.mean(axis=1) for s in scores]).mean()
    assert abs(realized - expected) <= 0.01, (realized, expected)


# ---------------------------------------------------------------------------------------------
# exact forecasts against their references
@pytest.mark.parametrize("env_id", ["ShipForecastRandomSea-v0", "ShipForecastIrregular-v0"])
def test_clairvoyant_forecast_is_the_dense_models(env_id):
    """The clairvoyant filter's eta recursion on the phasors equals ``e_0^T F^l x(k|k)`` with each
    episode's dense F, and its ship-block variance the dense recursion (P and Q vanish on the
    waves), to 1e-9, with episodes restarting inside and at the edges of the wave blocks."""
    task, zs, starts, seas = record(env_id)
    est = make_baseline("kalman-matched", task)
    assert est.clairvoyant and est.lead_steps == task.lead_steps == 40
    k = np.zeros(zs.shape[1], dtype=np.int64)
    for (a, state, mean, var), start, sea in zip(run_moments(est, zs, starts, seas), starts, seas):
        k = np.where(start, 0, k + 1)
        model = discretize_sea_vectors(task.model, sea)
        P = est.gains.P_post[est.gains.index(k), 0]
        want_mean, want_var = propagate(model.F, model.Q, est.means(state)[0], P, task.lead_steps)
        assert np.max(np.abs(mean - want_mean)) <= 1e-9
        assert np.max(np.abs(var - want_var)) <= 1e-9


def test_known_input_forecast_propagates_the_recorded_forcing():
    """On the recorded sea: ``x(k+l+1|k) = F x(k+l|k) + g(k+l)`` step by step from x(k|k), with the
    window's forcing (zero past it), equals ``[F^l x(k|k)]_0 + f_l(k)`` to 1e-9."""
    task, zs, starts, seas = record("ShipForecastRecorded-v0")
    est = make_baseline("kalman-matched", task)
    L, n = task.lead_steps, zs.shape[1]
    F, Q = est.bank.F[0], est.bank.Q[0]
    k = np.zeros(n, dtype=np.int64)
    for (a, state, mean, var), start, sea in zip(run_moments(est, zs, starts, seas), starts, seas):
        k = np.where(start, 0, k + 1)
        g = recorded_forcing(sea, task.model)
        g = np.concatenate([g, np.zeros((n, L, 2))], axis=1)
        x = est.means(state)[0]
        want = np.empty((n, L + 1))
        for l in range(L + 1):
            want[:, l] = x[:, 0]
            x = x @ F.T + g[np.arange(n), k + l]
        assert np.max(np.abs(mean - want)) <= 1e-9
        P = est.gains.P_post[est.gains.index(k), 0]
        assert np.max(np.abs(var - propagate(np.broadcast_to(F, (n, 2, 2)), Q, est.means(state)[0], P, L)[1])) <= 1e-9


@pytest.mark.parametrize("name, env_id", [("lainiotis", "ShipForecastRandomSea-v0"),
                                          ("kalman-augmented", "ShipForecastRandomSea-v0"),
                                          ("kalman-steady-state", "ShipForecast-v0"),
                                          ("kalman-paper", "ShipForecast-v0")])
def test_bank_forecast_is_the_mixture_of_its_hypotheses(name, env_id):
    """Per hypothesis ``m_il = H F_i^l x_i`` and ``v_il = H (F_i^l P_i F_i^lT + sum_{j<l} F_i^j Q_i
    F_i^jT) H^T`` by matrix powers; the forecast is their moment-matched mixture under the
    posterior weights, ``m = sum_i w_i m_i``, ``v = sum_i w_i (v_i + (m_i - m)^2)`` (M = 1: the one
    filter's), to 1e-9 relative."""
    task, zs, starts, seas = record(env_id, steps=95)
    est = make_baseline(name, task)
    bank, L = est.bank, task.lead_steps
    M = est.n_hypotheses
    assert (M > 1) == (name == "lainiotis")
    k = np.zeros(zs.shape[1], dtype=np.int64)
    for t, ((a, state, mean, var), start) in enumerate(zip(run_moments(est, zs, starts, seas), starts)):
        k = np.where(start, 0, k + 1)
        if t not in (0, 16, 39, 40, 41, 63, 70, 94):
            continue
        x, w = est.means(state), est.weights(state)  # (M, n, d), (M, n)
        P = est.gains.P_post[est.gains.index(k)]  # (n, M, d, d)
        m_i, v_i = np.empty((M, len(k), L + 1)), np.empty((M, len(k), L + 1))
        for l in range(L + 1):
            Fl = np.linalg.matrix_power(bank.F, l)  # (M, d, d)
            HFl = (bank.H @ Fl)[:, 0]  # (M, d)
            noise = sum((bank.H @ np.linalg.matrix_power(bank.F, j) @ bank.Q @ np.swapaxes(
                np.linalg.matrix_power(bank.F, j), -1, -2) @ np.swapaxes(bank.H, -1, -2))[:, 0, 0] for j in range(l))
            m_i[:, :, l] = np.einsum("md,mnd->mn", HFl, x)
            v_i[:, :, l] = np.einsum("md,nmde,me->mn", HFl, P, HFl) + np.reshape(noise, (-1, 1))
        want_mean = np.sum(w[..., None] * m_i, axis=0)
        want_var = np.sum(w[..., None] * (v_i + (m_i - want_mean) ** 2), axis=0)
        assert np.allclose(mean, want_mean, rtol=1e-9, atol=1e-9 * np.abs(want_mean).max()), (name, t)
        assert np.allclose(var, want_var, rtol=1e-9, atol=0), (name, t)


# ---------------------------------------------------------------------------------------------
# the naive anchors
def test_persistence_and_climatology_forecasts():
    """measurement forecasts ``N(z(k), persistence MSE_l)``, climatology ``N(0, E[q(k + l)^2])`` at
    every lead l; climatology is a forecast baseline only."""
    task = task_of("ShipForecast-v0")
    clim = climatology(task)
    var_q, persistence = clim.lead_variance, clim.persistence
    z = np.random.default_rng(3).normal(0.0, 2.0, (5, 1)).astype(np.float32)
    a, _ = make_baseline("measurement", task).predict(z)
    assert a.shape == (5, 2, task.lead_steps + 1) and a.dtype == np.float32
    assert np.array_equal(a[:, 0], np.broadcast_to(z, (5, task.lead_steps + 1)))
    assert np.array_equal(a[:, 1], np.broadcast_to(np.float32(clip_log_std(0.5 * np.log(persistence))), (5, 41)))
    a, state = make_baseline("climatology", task).predict(z)
    assert np.array_equal(a[:, 0], np.zeros((5, 41))) and np.all(a[:, 1] == np.float32(0.5 * np.log(var_q)))
    a1, _ = make_baseline("climatology", task).predict(z[0])
    assert a1.shape == (2, 41)
    for env_id in ("ShipEstimate-v0", "ShipPredictRecorded-v0"):
        with pytest.raises(UserInputError, match="climatology is a forecast baseline"):
            make_baseline("climatology", env_id)
    assert "climatology" in BASELINE_NAMES and FORECAST_BASELINE_NAMES == ("climatology",)


# ---------------------------------------------------------------------------------------------
# every forecaster plays every forecast id
@pytest.mark.parametrize("env_id", ship_gym.FORECAST_IDS)
def test_every_baseline_plays_every_forecast_id(env_id):
    """Each forecaster (privileged ones through the arena's channel) plays 8 episodes with finite
    ``(2, L + 1)`` actions; its mean log score beats nothing in particular but is finite."""
    task = task_of(env_id)
    venv = gym.make_vec(env_id, num_envs=8, vectorization_mode="vector_entry_point")
    for name in FORECASTERS:
        est = make_baseline(name, task)
        assert est.lead_steps == task.lead_steps
        (b,) = list(play(est, venv, task, 8, SEED, privileged=est.privileged))
        assert b.actions.shape == (task.episode_steps, 8, 2, task.lead_steps + 1), name
        assert np.all(np.isfinite(b.actions)) and np.all(np.isfinite(b.rewards)), name
    venv.close()


def test_a_shorter_lead_time_shortens_every_forecast():
    """``lead_time=5`` (L = 10): each Kalman forecaster answers ``(2, 11)`` (one observation
    unbatched: ``(2, 11)``, the batch's row), the first 11 leads of its 20 s forecast (the naive
    ones read the task's leads the same way, but their climatology of other leads costs seconds)."""
    venv = gym.make_vec("ShipForecast-v0", num_envs=2, vectorization_mode="vector_entry_point", lead_time=5.0)
    task = venv.task
    assert task.lead_steps == 10
    obs, _ = venv.reset(seed=SEED)
    for name in FORECASTERS:
        if name in ("measurement", "climatology"):
            continue
        a, state = make_baseline(name, task).predict(obs)
        assert a.shape == (2, 2, 11) and np.all(np.isfinite(a)), name
        one, _ = make_baseline(name, task).predict(obs[1])
        assert one.shape == (2, 11) and np.array_equal(one, a[1]), name
    long = make_baseline("kalman-matched", task_of("ShipForecast-v0"))
    short = make_baseline("kalman-matched", task)
    a_long, _ = long.predict(obs)
    a_short, _ = short.predict(obs)
    assert np.allclose(a_long[..., :11], a_short, rtol=1e-6, atol=1e-6)
    venv.close()


@pytest.mark.parametrize("name", ["kalman-matched", "lainiotis"])
def test_sb3_evaluate_policy_scores_a_bound_forecaster_as_the_arena_does(name):
    """Built from an SB3 DummyVecEnv (the clairvoyant reading the seas of the env it is bound to),
    SB3's evaluate_policy gives the episode returns of the arena's run on the same episodes."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import DummyVecEnv

    from ship_gym.arena.evaluation import evaluate

    env = DummyVecEnv([lambda: gym.make("ShipForecastRandomSea-v0")])
    env.seed(77)
    est = make_baseline(name, env)
    returns, _ = evaluate_policy(est, env, n_eval_episodes=2, warn=False, return_episode_rewards=True)
    arena = evaluate(name, "ShipForecastRandomSea-v0", episodes=2, seed=77, num_envs=1, oracle=False)
    assert np.mean(returns) == pytest.approx(arena.mean_reward, rel=1e-6)
    env.close()
