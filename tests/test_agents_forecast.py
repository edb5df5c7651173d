"""The learned estimators' multi-lead Gaussian head on the Forecast ids: its shapes, its loss (minus
the mean log score of exactly the paid forecasts), its training and its shipped checkpoints."""

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch

import agents
import ship_gym
from agents.checkpoints import action_size, config_problem, load_checkpoint, read_config
from agents.estimator import LearnedEstimator
from agents.networks import build_network
from agents.training import forecast_loss, forecast_metrics, forecast_targets, train
from ship_gym import records
from ship_gym.errors import UserInputError
from ship_gym.forecast import LOG_STD_BOUNDS, log_score
from ship_gym.task import task_of

L = 40
FORECAST_CHECKPOINTS = [f"gru-{env_id}" for env_id in ship_gym.FORECAST_IDS]


def _head(seed: int = 0, scale: float = 2.0):
    torch.manual_seed(seed)
    return build_network("gru", 2 * (L + 1), z_scale=1.5, y_scale=[scale], hidden=8, n_time=4, lead_steps=L)


def test_head_shapes_batched_and_unbatched():
    net = _head()
    y, state = net(torch.randn(3, 7, 1), net.initial_state(3))
    assert y.shape == (3, 7, 2 * (L + 1)) and state.shape == (3, net.state_dim)
    est = LearnedEstimator(net, "ShipForecast-v0")
    obs = np.array([[0.3], [-1.0], [2.0]], dtype=np.float32)
    action, state = est.predict(obs)
    assert action.shape == (3, 2, L + 1) and action.dtype == np.float32
    assert np.all((action[:, 1] >= LOG_STD_BOUNDS[0]) & (action[:, 1] <= LOG_STD_BOUNDS[1]))
    one, one_state = est.predict(obs[1])  # one unbatched observation: one unbatched forecast
    assert one.shape == (2, L + 1)
    np.testing.assert_allclose(one, action[1], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(one_state[0], state[1], rtol=1e-6, atol=1e-6)


def test_a_zero_head_forecasts_the_scale():
    """Normalised units: a zero output is N(0, s_q^2) at every lead, whatever the input."""
    net = _head(scale=2.0)
    torch.nn.init.zeros_(net.head.weight)
    torch.nn.init.zeros_(net.head.bias)
    action, _ = LearnedEstimator(net, "ShipForecast-v0").predict(np.array([[1.7]], dtype=np.float32))
    np.testing.assert_allclose(action[0, 0], 0.0, atol=1e-7)
    np.testing.assert_allclose(action[0, 1], math.log(2.0), rtol=1e-6)


def test_a_head_asks_for_its_leads():
    with pytest.raises(UserInputError, match="out_dim 82"):
        build_network("gru", 2 * L, lead_steps=L)
    with pytest.raises(UserInputError, match="y_scale must hold 1"):
        build_network("gru", 2 * (L + 1), y_scale=[1.0, 2.0], lead_steps=L)


def test_targets_and_loss_are_the_paid_forecasts_by_hand():
    """T = 4 steps, L = 2: forecast (k, l) is paid iff k + l <= 3; the loss is minus the mean of
    log_score over exactly those 9 of the 12, clipping included."""
    task = SimpleNamespace(episode_steps=4, lead_steps=2, scored_state=0)
    rng = np.random.default_rng(1)
    states = rng.normal(size=(2, 5, 2))  # z(0..T): T + 1 states
    y, mask = forecast_targets(task, states)
    assert y.shape == mask.shape == (2, 4, 3)
    expected_mask = np.array([[k + l <= 3 for l in range(3)] for k in range(4)])
    assert (mask == expected_mask).all() and mask[0].sum() == 9
    for k in range(4):
        for l in range(3):
            if k + l <= 3:
                np.testing.assert_array_equal(y[:, k, l], states[:, k + l, 0].astype(np.float32))
    mean = rng.normal(size=(2, 4, 3))
    log_std = rng.normal(size=(2, 4, 3))
    log_std[0, 0, 0], log_std[1, 1, 1] = -9.0, 5.0  # beyond the bounds: clipped as the scorer clips
    out = torch.from_numpy(np.concatenate([mean, log_std], axis=-1))
    loss = float(forecast_loss(out, torch.from_numpy(y.astype(float)), torch.from_numpy(mask)))
    paid = [log_score(states[n, k + l, 0], mean[n, k, l], log_std[n, k, l])
            for n in range(2) for k in range(4) for l in range(3) if k + l <= 3]
    assert len(paid) == 18
    assert loss == pytest.approx(-np.mean(paid), rel=1e-6)
    out_unpaid = out.clone()
    out_unpaid[:, 3, 1:3] += 100.0  # forecasts (3, 1), (3, 2): their truth lies beyond the episode
    assert float(forecast_loss(out_unpaid, torch.from_numpy(y.astype(float)), torch.from_numpy(mask))) == pytest.approx(loss)
    metrics = forecast_metrics(task, SimpleNamespace(states=states), np.stack([mean, log_std], axis=2))
    assert metrics["log_score"] == pytest.approx(-loss, rel=1e-6)


def test_forecast_ids_take_only_the_forecast_head():
    with pytest.raises(UserInputError, match="no forecast head"):
        train("kalmannet", "ShipForecast-v0", 0, max_iters=1, progress=False)
    with pytest.raises(UserInputError, match="no teacher"):
        train("gru", "ShipForecast-v0", 0, max_iters=1, teacher="kalman-matched", progress=False)


def test_config_validation_of_forecast_checkpoints():
    meta = read_config(agents.CHECKPOINT_DIR / "gru-ShipForecast-v0")
    assert meta["out_dim"] == action_size("ShipForecast-v0") == 2 * (L + 1)
    assert meta["net_kwargs"]["lead_steps"] == task_of("ShipForecast-v0").lead_steps == L
    assert len(meta["net_kwargs"]["y_scale"]) == 1
    assert meta["command"].startswith("python -m agents.training train gru ShipForecast-v0 ")
    bad = json.loads(json.dumps(meta))
    bad["net_kwargs"]["lead_steps"] = 20
    assert "lead_steps must be the longest lead of ShipForecast-v0 in steps (40)" in config_problem(bad)
    del bad["net_kwargs"]["lead_steps"]
    assert "lead_steps" in config_problem(bad)
    bad = json.loads(json.dumps(meta))
    bad["arch"] = "kalmannet"
    assert "no forecast head" in config_problem(bad)
    bad = json.loads(json.dumps(meta))
    bad["out_dim"] = 2
    assert "out_dim 2 is not the action size" in config_problem(bad)
    other = read_config(agents.CHECKPOINT_DIR / "gru-ShipPredict-v0")
    other["net_kwargs"]["lead_steps"] = L
    assert "lead_steps must be the longest lead of ShipPredict-v0 in steps (0)" in config_problem(other)


@pytest.mark.parametrize("name", FORECAST_CHECKPOINTS)
def test_shipped_forecast_checkpoints_load_and_forecast(name, monkeypatch):
    loads = []
    real_load = torch.load
    monkeypatch.setattr(torch, "load", lambda *a, **kw: loads.append(kw.get("weights_only")) or real_load(*a, **kw))
    net, meta = load_checkpoint(agents.CHECKPOINT_DIR / name)
    assert loads == [True]
    assert meta["seed"] < 800 and meta["seeds"]["train_env_seeds"][0] < ship_gym.task.EVAL_SEED
    est = agents.load_agent(name)
    rng = np.random.default_rng(0)
    state = None
    for _ in range(5):
        action, state = est.predict(rng.normal(size=(1,)).astype(np.float32), state=state)
        assert action.shape == (2, L + 1) and action.dtype == np.float32 and np.isfinite(action).all()


def test_forecast_checkpoint_config_reads_without_records(monkeypatch):
    monkeypatch.setattr(records, "DISTRIBUTION", "py3wafo-not-installed")
    task_of.cache_clear()
    try:
        with pytest.raises(records.MissingRecordsError):
            task_of("ShipForecastRecorded-v0")
        meta = read_config(agents.CHECKPOINT_DIR / "gru-ShipForecastRecorded-v0")
        assert meta["env_id"] == "ShipForecastRecorded-v0" and meta["net_kwargs"]["lead_steps"] == L
        assert action_size("ShipForecastRecorded-v0") == 2 * (L + 1)
    finally:
        task_of.cache_clear()


@pytest.mark.slow
def test_a_tiny_training_run_improves_the_validation_log_score():
    """Slow: a training run (40 batches from 256 paper-sea episodes, validated every 10), 6 s on an idle
    core and over a minute on two cores shared with other runs."""
    est = train("gru", "ShipForecast-v0", 0, train_episodes=256, val_episodes=64, max_iters=40, eval_every=10,
                hidden=16, progress=False, log=lambda *a: None)
    metrics, history = est.config["metrics"], est.config["history"]
    scores = [row[3] for row in history]
    assert len(scores) == 4 and max(scores[1:]) > scores[0] + 0.05
    assert metrics["val_log_score"] == pytest.approx(max(scores), abs=1e-4)
    assert metrics["val_log_score"] > metrics["climatology_val_log_score"] + 0.3
