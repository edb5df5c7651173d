"""The physical limit: kalman-matched attains its Riccati covariance, and nothing beats it.

Monte Carlo over N = 1000 episodes (``ship_gym.arena.evaluation.evaluate``, the leaderboard's code).
Statistical tolerances, all derived from N:

* per step k, under the model the N errors are i.i.d. N(0, P_k), so ``N mse_k / P_k ~ chi2(N)``; every
  one of the T steps must lie within the two-sided chi-square interval of family-wise level 1e-3
  (Bonferroni: level 1e-3 / T per step), i.e. about 1 +- 0.2 at N = 1000;
* over the episode, the mean of the per-episode error sums must be within 4 standard errors
  (``std_reward / sqrt(N)``) of ``sum_k P_k``;
* "no baseline beats kalman-matched": every baseline's MSE >= matched's MSE - 4 standard errors of
  matched's per-episode mean (the baselines run on the very same episodes).
"""

import math

import numpy as np
import pytest
from scipy.stats import chi2

from baselines import BASELINE_NAMES, FORECAST_BASELINE_NAMES, make_baseline
from baselines.kalman import predict_ahead
from ship_gym.arena.evaluation import evaluate

NAMES = tuple(n for n in BASELINE_NAMES if n not in FORECAST_BASELINE_NAMES)  # the forecast-only ones build on Forecast ids alone

N = 1000
SEED = 20_000_000
FAMILY_ALPHA = 1e-3


def riccati_position_variance(est, T: int) -> np.ndarray:
    """P(k|k)[0, 0] (Estimate) or P(k+h|k)[0, 0] (Predict) for the steps the env scores."""
    h = est.horizon_steps
    P_post = est.gains.P_post[est.gains.index(np.arange(T - h))][:, 0]
    F, Q = est.bank.F[0], est.bank.Q[0]
    return np.array([predict_ahead(np.zeros(F.shape[0]), P, F, Q, h)[1][0, 0] for P in P_post])


def run(name, env_id):
    holder = {}

    def factory(task):
        holder["est"] = make_baseline(name, task)
        return holder["est"]

    res = evaluate(factory, env_id, episodes=N, seed=SEED, oracle=False)
    return res, holder["est"]


@pytest.fixture(scope="module")
def results():
    return {(name, env_id): run(name, env_id)
            for env_id in ("ShipEstimate-v0", "ShipPredict-v0") for name in NAMES}


@pytest.mark.parametrize("env_id", ["ShipEstimate-v0", "ShipPredict-v0", "ShipEstimateRandomSea-v0",
                                    "ShipPredictIrregular-v0"])
@pytest.mark.slow
def test_matched_mse_equals_the_riccati_covariance(env_id, results):
    res, est = results[("kalman-matched", env_id)] if ("kalman-matched", env_id) in results else run("kalman-matched", env_id)
    T = 200
    P = riccati_position_variance(est, T)
    ratio = res.per_step_mse / P
    a = FAMILY_ALPHA / len(P)
    lo, hi = chi2.ppf(a / 2, N) / N, chi2.ppf(1 - a / 2, N) / N
    assert lo > 0.75 and hi < 1.25
    assert np.all((ratio > lo) & (ratio < hi)), (env_id, ratio.min(), ratio.max(), lo, hi)
    # the whole episode: sum of per-step MSE vs sum of P, 4 standard errors of the per-episode sums
    total, expected = -res.mean_reward, P.sum()
    assert abs(total - expected) < 4 * res.std_reward / math.sqrt(N), (total, expected)


@pytest.mark.parametrize("env_id", ["ShipEstimate-v0", "ShipPredict-v0"])
def test_no_baseline_beats_kalman_matched(env_id, results):
    ref, _ = results[("kalman-matched", env_id)]
    T_paid = len(ref.per_step_mse)
    ref_mse = float(np.mean(ref.per_step_mse))
    tol = 4 * ref.std_reward / T_paid / math.sqrt(N)
    for name in NAMES:
        res, _ = results[(name, env_id)]
        mse = float(np.mean(res.per_step_mse))
        assert mse >= ref_mse - tol, (name, mse, ref_mse, tol)


def test_mismatched_loses_and_lainiotis_recovers_on_predict(results):
    """Seed Simulation II's claim direction: the mismatched predictor is clearly worse (>= 6 dB), and
    the adaptive Lainiotis bank, not told the sea, recovers most (>= 60 %) of that loss in dB."""
    db = {name: results[(name, "ShipPredict-v0")][0].position_mse_db
          for name in ("kalman-matched", "kalman-mismatched", "lainiotis")}
    loss = db["kalman-mismatched"] - db["kalman-matched"]
    assert loss >= 6.0, db
    recovered = (db["kalman-mismatched"] - db["lainiotis"]) / loss
    assert recovered >= 0.6, (recovered, db)
