"""Learned estimators: learnability on a small budget, the seed's training rule, the CLI."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import ship_gym  # noqa: F401
from agents.training import TrainConfig, main, train

from ship_gym.task import EVAL_SEED  # noqa: E402


def rollout(est, env_id: str, n_envs: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """One episode per sub-env: the estimator's position output and the true position (N, T)."""
    venv = gym.make_vec(env_id, num_envs=n_envs)
    obs, info = venv.reset(seed=seed)
    T = venv.max_episode_steps if hasattr(venv, "max_episode_steps") else 200
    q_hat, q = np.empty((T, n_envs)), np.empty((T, n_envs))
    state = None
    for k in range(T):
        act, state = est.predict(obs, state, np.full(n_envs, k == 0))
        q_hat[k], q[k] = act[:, 0], info["state"][:, 0]
        obs, _, _, _, info = venv.step(act)
    venv.close()
    return q_hat.T, q.T


@pytest.fixture(scope="module")
def small_gru():
    torch.set_num_threads(1)
    return train(arch="gru", env_id="ShipEstimate-v0", seed=1, train_episodes=256, val_episodes=64,
                 batch_size=64, max_iters=60, eval_every=20, hidden=32, max_seconds=1e9, progress=False, log=lambda *a: None)


@pytest.mark.slow
def test_gru_learns_to_beat_the_measurement(small_gru):
    """A GRU trained for a few seconds beats the `measurement` baseline: position MSE < R = 0.1."""
    q_hat, q = rollout(small_gru, "ShipEstimate-v0", 64, EVAL_SEED)
    mse = np.mean((q_hat - q) ** 2)
    assert mse < 0.1, f"GRU position MSE {mse:.4f} is not below the measurement noise R = 0.1"
    assert small_gru.config["metrics"]["iterations"] <= 60


@pytest.mark.slow
def test_training_is_deterministic_for_a_seed(small_gru):
    again = train(arch="gru", env_id="ShipEstimate-v0", seed=1, train_episodes=256, val_episodes=64,
                  batch_size=64, max_iters=60, eval_every=20, hidden=32, max_seconds=1e9, progress=False, log=lambda *a: None)
    for (k, a), b in zip(small_gru.net.state_dict().items(), again.net.state_dict().values()):
        assert torch.equal(a, b), k


def test_paper_rmlp_trains_by_the_seed_rule():
    est = train(arch="paper-rmlp", env_id="ShipEstimate-v0", seed=0, val_episodes=32, progress=False, log=lambda *a: None)
    m = est.config["metrics"]
    assert (m["lr"], m["momentum"], m["pairs"]) == (0.005, 0.2, 150)
    assert [layer.out_features for layer in est.net.mlp if isinstance(layer, torch.nn.Linear)] == [10, 10, 2]
    assert est.net.mlp[0].in_features == 2
    if m["stop_reason"] == "tolerance":
        assert m["train_error"] < 0.01 and m["passes"] <= 5000
    else:
        assert m["stop_reason"] == "max_passes" and m["passes"] == 5000 and m["train_error"] >= 0.01
    # the tolerance rule: a loose tolerance stops at the first pass
    loose = train(arch="paper-rmlp", env_id="ShipEstimate-v0", seed=0, val_episodes=8, paper_tolerance=1e3,
                  progress=False, log=lambda *a: None)
    assert loose.config["metrics"]["stop_reason"] == "tolerance" and loose.config["metrics"]["passes"] == 1


def test_paper_tdl_uses_the_seed_topology():
    est = train(arch="paper-tdl", env_id="ShipPredict-v0", seed=0, val_episodes=16, paper_max_passes=50,
                progress=False, log=lambda *a: None)
    m = est.config["metrics"]
    assert (m["lr"], m["momentum"]) == (0.001, 0.1) and m["passes"] == 50
    assert [layer.out_features for layer in est.net.mlp if isinstance(layer, torch.nn.Linear)] == [10, 10, 10, 1]
    assert est.net.mlp[0].in_features == 5


def test_linear_filter_learns_and_a_teacher_sets_the_targets():
    """A learned linear filter trained on a clairvoyant teacher's outputs beats the measurement;
    the targets are the teacher's actions under the paid-step mask."""
    from agents.training import collect_episodes, targets, task_info

    est = train(arch="linear-filter", env_id="ShipEstimateIrregular-v0", seed=1, train_episodes=128, val_episodes=32,
                batch_size=64, bptt=200, max_iters=60, eval_every=20, n_waves=4, teacher="kalman-matched", lr=0.03,
                max_seconds=1e9, progress=False, log=lambda *a: None)
    assert est.config["train_config"]["teacher"] == "kalman-matched" and est.net.n_gains == 200
    q_hat, q = rollout(est, "ShipEstimateIrregular-v0", 32, EVAL_SEED)
    assert np.mean((q_hat - q) ** 2) < 0.1  # below the measurement noise R
    task = task_info("ShipPredictIrregular-v0")
    ep, teacher = collect_episodes(task, 8, 5, reference="kalman-matched", all_outputs=True)
    y, mask = targets(task, ep, teacher)
    assert y.shape == (8, 200, 1) and np.array_equal(y, teacher)
    assert mask[:, :196].all() and not mask[:, 196:].any()
    with pytest.raises(ValueError, match="teacher outputs must have shape"):
        targets(task, ep, teacher[:, :10])


@pytest.mark.parametrize("overrides, message", [
    ({"teacher": "oracle"}, "teacher must be a baseline"),
    ({"arch": "paper-rmlp", "teacher": "bayes"}, "takes no teacher"),
    ({"arch": "lstm9"}, "unknown architecture"),
    ({"seed": 10_000_000}, "training seed"),
    ({"env_id": "NoSuchShip-v0"}, "unknown env id"),
    ({"arch": "paper-rmlp", "env_id": "ShipPredict-v0"}, "Estimate id"),
    ({"lr": -1.0}, "lr must be"),
    ({"arch": "gru", "output_adapt": 0.5}, "kalmannet option"),
    ({"arch": "kalmannet", "output_adapt": 0.5}, "ShipEstimate-v0 is an Estimate id"),
    ({"arch": "kalmannet", "output_adapt": -1.0}, "output_adapt must be >= 0"),
])
def test_bad_arguments_raise_value_error(overrides, message):
    with pytest.raises(ValueError, match=message):
        train(TrainConfig(val_episodes=4, train_episodes=4, progress=False, **overrides), log=lambda *a: None)


def test_cli_bad_argument_is_one_line_error(capsys):
    assert main(["train", "gru", "NoSuchShip-v0", "--save", "none", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown env id" in err[0]
    with pytest.raises(SystemExit) as exc:
        main(["train", "gru", "ShipEstimate-v0", "--lr", "abc"])
    assert exc.value.code != 0
