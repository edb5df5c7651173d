"""The arena's scores of the Forecast ids (ship_gym.arena.forecast_score) against a direct computation."""

import math

import numpy as np
import pytest
from scipy import stats

from ship_gym.arena.evaluation import evaluate, make_vector_env, rollout
from ship_gym.forecast import climatology


class RandomForecaster:
    """Forecasts that depend on the measurement and a generator: anything the scorer must score exactly."""

    name = "random-forecaster"

    def __init__(self, task, seed=0):
        self.L, self.rng = task.lead_steps, np.random.default_rng(seed)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        n = obs.shape[0]
        a = np.empty((n, 2, self.L + 1), dtype=np.float32)
        a[:, 0] = obs[:, :1] * self.rng.uniform(0.5, 1.0, size=(n, self.L + 1))
        a[:, 1] = self.rng.uniform(-1.5, 1.5, size=(n, self.L + 1))
        return a, None


class Climatology:
    name = "clim"

    def __init__(self, task):
        self.L, self.log_std = task.lead_steps, 0.5 * math.log(climatology(task).stationary_variance)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        a = np.zeros((obs.shape[0], 2, self.L + 1), dtype=np.float32)
        a[:, 1] = self.log_std
        return a, None


def test_every_score_is_that_of_the_paid_forecasts():
    venv = make_vector_env("ShipForecastRandomSea-v0", 6, {"lead_time": 3.0})
    task = venv.task
    res = rollout(RandomForecaster(task), venv, task, 6, 123, keep_trace=True)
    a, q = res.trace["forecast"], res.trace["position"]  # (4, T, 2, L+1), (4, T+1)
    T, L = task.episode_steps, task.lead_steps
    for lead in (0, 3, L):
        m, s, y = a[:, :T - lead, 0, lead], np.exp(a[:, :T - lead, 1, lead]), q[:, lead:T]
        np.testing.assert_allclose(np.mean(stats.norm.logpdf(y, m, s), axis=1).mean(),
                                   res.score.sums["ls"][0][:4, lead].mean(), rtol=1e-10)
        inside = np.abs(y - m) <= stats.norm.ppf(0.95) * s
        np.testing.assert_allclose(np.mean(inside, axis=1), res.score.sums["cover_90"][0][:4, lead])
    per_lead = res.per_lead
    assert per_lead["rmse"].shape == (L + 1,) and per_lead["skill_ci"].shape == (L + 1, 2)
    assert np.all(per_lead["skill_ci"][:, 0] <= per_lead["skill"]) and np.all(per_lead["skill"] <= per_lead["skill_ci"][:, 1])
    np.testing.assert_allclose(per_lead["skill"], 1 - per_lead["rmse"] ** 2 / res.climatological_variance)
    assert res.log_score == pytest.approx(float(np.mean(res.episode_log_score)))


def test_the_stationary_distribution_has_about_no_skill_and_a_horizon_at_lead_zero():
    res = evaluate(lambda task: Climatology(task), "ShipForecastIrregular-v0", episodes=200, oracle=False)
    assert np.all(np.abs(res.per_lead["skill"]) < 0.2)
    assert res.usable_horizon_s == 0.0
    assert res.summary()["calibration_error"] >= 0


def test_a_forecaster_is_compared_with_the_reference_on_the_same_episodes():
    ref = evaluate(lambda task: Climatology(task), "ShipForecast-v0", episodes=8, oracle=False)
    other = evaluate(lambda task: RandomForecaster(task), "ShipForecast-v0", episodes=8, oracle=False, reference=ref)
    assert other.gap_nats == pytest.approx(ref.log_score - other.log_score)
    lo, hi = other.gap_nats_ci
    assert lo < other.gap_nats < hi


def test_the_json_keeps_the_row_scalars_apart_from_the_curves():
    res = evaluate(lambda task: Climatology(task), "ShipForecast-v0", episodes=3, oracle=False)
    d = res.to_dict()
    assert d["log_score"] == res.log_score and d["crps"] == res.crps
    assert len(d["curves"]["log_score"]) == 41 and len(d["episode_log_score"]) == 3


def test_a_forecast_id_ranks_higher_log_scores_first_and_flags_the_impossible():
    """On a Forecast id the metric is the log score: higher is better, the rank and the impossibility
    guard read it that way round (an entrant far above the oracle cannot be honest)."""
    from ship_gym.arena.leaderboard import impossible, rank_with_ties
    from ship_gym.arena.metric import LOG_SCORE, metric_of

    assert metric_of("ShipForecastIrregular-v0") is LOG_SCORE
    rng = np.random.default_rng(0)
    oracle = rng.normal(-1.8, 0.3, 200)
    honest = oracle - 0.2 + rng.normal(0, 0.05, 200)
    cheat = oracle + 0.5 + rng.normal(0, 0.05, 200)
    near = oracle + rng.normal(0, 0.05, 200)  # the oracle's own level: noise, not a cheat
    assert impossible(cheat, oracle, LOG_SCORE) and not impossible(honest, oracle, LOG_SCORE)
    assert not impossible(near, oracle, LOG_SCORE)
    env_id = "ShipForecastIrregular-v0"
    per_episode = {(env_id, "oracle"): oracle, (env_id, "honest"): honest, (env_id, "worse"): honest - 0.5}
    rows = [{"env_id": env_id, "entrant": name, "log_score": float(np.mean(x)), "error": ""}
            for (_, name), x in per_episode.items()]
    rank_with_ties(rows, env_id, per_episode)
    assert [r["rank"] for r in rows] == [1, 2, 3]
