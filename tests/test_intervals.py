"""Intervals over episodes: the delta method against the paired bootstrap, coverage, pairing,
ties, and the batched evaluation that feeds them one number per episode."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines import make_baseline
from ship_gym.arena.evaluation import evaluate
from ship_gym.arena.intervals import bootstrap_gap_interval, gap_db_interval, mse_db_interval, tied
from ship_gym.arena.leaderboard import cell, rank_with_ties
from ship_gym.data import play_episodes


def test_delta_method_agrees_with_the_paired_bootstrap_on_one_id():
    a = evaluate("lainiotis", "ShipEstimateRandomSea-v0", episodes=300, oracle=False)
    b = evaluate("kalman-matched", "ShipEstimateRandomSea-v0", episodes=300, oracle=False)
    x, y = a.episode_position_mse, b.episode_position_mse
    for delta, boot in ((gap_db_interval(x, y), bootstrap_gap_interval(x, y)),
                        (mse_db_interval(x), bootstrap_gap_interval(x, None))):
        half = (delta[1] - delta[0]) / 2
        assert half > 0
        assert abs(delta[0] - boot[0]) < 0.15 * half and abs(delta[1] - boot[1]) < 0.15 * half, (delta, boot)


def test_intervals_cover_the_truth_95_percent_of_the_time():
    # per-episode MSEs of a known mean: scaled chi-square with 10 degrees of freedom (skewed, like squared errors)
    rng = np.random.default_rng(1)
    true_db = 10 * math.log10(2.0)
    hits = 0
    trials = 2000
    for _ in range(trials):
        x = 2.0 * rng.chisquare(10, size=100) / 10
        lo, hi = mse_db_interval(x)
        hits += lo <= true_db <= hi
    assert 0.93 <= hits / trials <= 0.97, hits / trials


def test_the_paired_interval_is_much_tighter_than_the_difference_of_intervals():
    rng = np.random.default_rng(2)
    shared = rng.chisquare(4, size=200)  # the episode's sea and noise, common to both entrants
    x = shared * (1.05 + 0.02 * rng.standard_normal(200))
    y = shared
    paired = gap_db_interval(x, y)
    (xlo, xhi), (ylo, yhi) = mse_db_interval(x), mse_db_interval(y)
    assert (paired[1] - paired[0]) < 0.2 * ((xhi - xlo) + (yhi - ylo)) / 2
    assert not tied(paired) and paired[0] > 0  # x is 5% worse, and the pairing can tell
    with pytest.raises(ValueError, match="same episodes"):
        gap_db_interval(x, y[:-1])
    with pytest.raises(ValueError, match="at least 2 episodes"):
        mse_db_interval(x[:1])


def test_ties_share_a_rank_and_are_marked():
    rng = np.random.default_rng(3)
    shared = rng.chisquare(4, size=400)
    noise = rng.standard_normal((2, 400))
    per_episode = {("id", "a"): shared, ("id", "b"): shared * (1.0005 + 0.05 * noise[0]), ("id", "c"): shared * 1.3,
                   ("id", "d"): shared * 1.3 * (1.0005 + 0.05 * noise[1])}
    rows = [{"env_id": "id", "entrant": k[1], "error": "", "position_mse_db": 10 * math.log10(v.mean())}
            for k, v in per_episode.items()]
    rank_with_ties(rows, "id", per_episode)
    by = {r["entrant"]: r for r in rows}
    assert [(by[n]["rank"], by[n]["tie"]) for n in "abcd"] == [(1, True), (1, True), (3, True), (3, True)]
    assert cell(by["a"], "rank") == cell(by["b"], "rank") == "=1" and cell(by["c"], "rank") == "=3"


def test_a_high_variance_row_between_two_clearly_different_entrants_does_not_chain_their_ranks():
    # the case of ShipEstimateRecorded-v0: measurement -10.03 +- 0.09, a GRU +- 2.87 between,
    # kalman-mismatched -9.14 +- 0.13; each pair of neighbours tied, the outer two clearly apart
    rng = np.random.default_rng(4)
    shared = rng.chisquare(4, size=100)
    measurement = 0.1 * shared * (1 + 0.02 * rng.standard_normal(100))
    gru = 0.1 * shared * 1.1 * np.exp(1.2 * rng.standard_normal(100)) / np.exp(0.72)
    mismatched = measurement * 1.23 * (1 + 0.03 * rng.standard_normal(100))
    per_episode = {("id", "measurement"): measurement, ("id", "gru"): gru, ("id", "kalman-mismatched"): mismatched}
    rows = [{"env_id": "id", "entrant": k[1], "error": "", "position_mse_db": 10 * math.log10(v.mean())}
            for k, v in per_episode.items()]
    assert rows[0]["position_mse_db"] < rows[1]["position_mse_db"] < rows[2]["position_mse_db"]
    assert tied(gap_db_interval(gru, measurement)) and tied(gap_db_interval(mismatched, gru))
    assert not tied(gap_db_interval(mismatched, measurement))  # the old rule's chain: all three "=1"
    rank_with_ties(rows, "id", per_episode)
    by = {r["entrant"]: r for r in rows}
    assert [cell(by[n], "rank") for n in ("measurement", "gru", "kalman-mismatched")] == ["=1", "=1", "2"]


def test_ranks_shared_only_by_rows_whose_own_interval_contains_zero():
    rng = np.random.default_rng(5)
    for draw in range(20):
        shared = rng.chisquare(4, size=50)
        per_episode = {("id", str(k)): shared * rng.uniform(1, 1.5) * np.exp(rng.uniform(0, 0.5) * rng.standard_normal(50))
                       for k in range(8)}
        rows = [{"env_id": "id", "entrant": k[1], "error": "", "position_mse_db": 10 * math.log10(v.mean())}
                for k, v in per_episode.items()]
        rank_with_ties(rows, "id", per_episode)
        for r in rows:
            better = [s for s in rows if gap_db_interval(per_episode[("id", r["entrant"])],
                                                         per_episode[("id", s["entrant"])])[0] > 0]
            assert r["rank"] == 1 + len(better)
            for s in rows:
                if s is not r and s["rank"] == r["rank"]:
                    assert tied(gap_db_interval(per_episode[("id", r["entrant"])], per_episode[("id", s["entrant"])]))
                    assert r["tie"] and s["tie"]


def test_batched_evaluation_scores_each_episode_as_the_env_played_it():
    # 7 episodes, 3 at a time: three batches, the last one partial
    result = evaluate("measurement", "ShipPredict-v0", episodes=7, num_envs=3, oracle=False)
    ep, actions = play_episodes("ShipPredict-v0", 7, 10_000_000, num_envs=3,
                          make_estimator=lambda venv: make_baseline("measurement", venv))
    h = 4
    expected = np.mean((actions[:, : 200 - h, 0] - ep.states[:, h:200, 0]) ** 2, axis=1)
    np.testing.assert_allclose(result.episode_position_mse, expected, rtol=1e-12)
    assert result.position_mse_db == pytest.approx(10 * math.log10(expected.mean()), abs=1e-12)
    lo, hi = result.position_mse_db_ci
    assert lo < result.position_mse_db < hi


def test_leaderboard_rows_carry_intervals_and_the_gap_to_bayes():
    from ship_gym.arena.entrants import resolve_entrant
    from ship_gym.arena.leaderboard import run_leaderboard

    entrants = [resolve_entrant(n) for n in ("measurement", "kalman-matched", "bayes")]
    rows = run_leaderboard(ids=["ShipEstimateRandomSea-v0", "ShipEstimate-v0"], entrants=entrants, episodes=20, progress=False)
    random_sea = {r["entrant"]: r for r in rows if r["env_id"] == "ShipEstimateRandomSea-v0"}
    assert [r["entrant"] for r in rows[:2]] == ["kalman-matched", "bayes"]  # the references run first
    for r in random_sea.values():
        lo, hi = r["gap_bayes_db_ci"]
        assert lo <= r["gap_bayes_db"] <= hi and r["position_mse_db_ci"][0] < r["position_mse_db"] < r["position_mse_db_ci"][1]
    assert random_sea["bayes"]["gap_bayes_db"] == 0.0
    assert random_sea["kalman-matched"]["gap_bayes_db"] < 0 < random_sea["measurement"]["gap_bayes_db"]
    assert all("gap_bayes_db" not in r for r in rows if r["env_id"] == "ShipEstimate-v0")  # the paper sea: bayes is the oracle
