"""The PolicyPredictor wrapper, checkpoints and the shipped agents."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv

import agents
import ship_gym  # noqa: F401
from agents.checkpoints import load_checkpoint, save_checkpoint
from agents.estimator import LearnedEstimator
from agents.networks import build_network
from ship_gym.arena.evaluation import evaluate

from ship_gym.task import EVAL_SEED  # noqa: E402


def _net(arch: str, env_id: str, options: dict | None = None):
    """A small network of ``arch`` for ``env_id`` with every weight nonzero (``options``: more
    constructor arguments, e.g. KalmanNet's output_adapt)."""
    torch.manual_seed(0)
    predict = "Predict" in env_id
    kwargs = {"z_scale": 4.0, "y_scale": [4.0] if predict else [4.0, 3.0]}
    if arch == "gru":
        kwargs.update(hidden=16, n_time=4)
    if arch == "kalmannet":
        kwargs.update(hidden=8, n_waves=3, horizon=4 if predict else 0)
    if arch == "linear-filter":  # fewer gains than steps: the last one holds after
        kwargs.update(n_waves=3, horizon=4 if predict else 0, n_gains=12)
    kwargs.update(options or {})
    net = build_network(arch, 1 if predict else 2, **kwargs)
    with torch.no_grad():  # make the untrained gain non-trivial
        for p in net.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return net.eval(), kwargs


CASES = [("gru", "ShipEstimate-v0", None), ("paper-rmlp", "ShipEstimate-v0", None), ("paper-tdl", "ShipPredict-v0", None),
         ("kalmannet", "ShipEstimate-v0", None), ("kalmannet", "ShipPredict-v0", None),
         ("kalmannet", "ShipPredictRandomSea-v0", {"output_adapt": 0.5}), ("gru", "ShipPredictRandomSea-v0", None),
         ("kalmannet", "ShipEstimateRandomSea-v0", {"feature_clip": 0.0}),
         ("linear-filter", "ShipEstimateIrregular-v0", None), ("linear-filter", "ShipPredictIrregular-v0", None)]


def _observations(n_envs: int, steps: int, seed: int, env_id: str):
    venv = gym.make_vec(env_id, num_envs=n_envs)
    obs, _ = venv.reset(seed=seed)
    act = np.zeros((n_envs,) + venv.single_action_space.shape, dtype=np.float32)
    out = [obs.copy()]
    for _ in range(steps - 1):
        obs, *_ = venv.step(act)
        out.append(obs.copy())
    return np.stack(out)  # (steps, n_envs, 1)


@pytest.mark.parametrize("arch, env_id, options", CASES)
def test_batched_predict_matches_one_env_at_a_time(arch, env_id, options):
    net, _ = _net(arch, env_id, options)
    est = LearnedEstimator(net, env_id)
    n, T = 4, 30
    z = _observations(n, T, 1, env_id)
    starts = np.zeros((T, n), dtype=bool)
    starts[0] = True
    starts[[7, 19], 1] = True  # sub-env 1 starts new episodes mid-stream
    starts[12, 3] = True
    batched, state = [], None
    for k in range(T):
        a, state = est.predict(z[k], state, starts[k])
        assert a.dtype == np.float32 and a.shape == (n, net.out_dim)
        batched.append(a)
    batched = np.stack(batched)
    for i in range(n):
        single, s = [], None
        for k in range(T):
            a, s = est.predict(z[k, i], s, starts[k, i:i + 1])
            assert a.shape == (net.out_dim,)
            single.append(a)
        np.testing.assert_allclose(np.stack(single), batched[:, i], rtol=1e-5, atol=1e-5)
    # a reset gives the same output as a fresh estimator on the same measurements
    fresh, s = [], None
    for k in range(7, 19):
        a, s = est.predict(z[k, 1:2], s, np.array([k == 7]))
        fresh.append(a[0])
    np.testing.assert_allclose(np.stack(fresh), batched[7:19, 1], rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("arch, env_id, options", CASES)
def test_predict_steps_equal_the_network_on_the_whole_sequence(arch, env_id, options):
    """``predict`` step by step (the folded inference steps of the linear filter and KalmanNet,
    ``step`` for the others) gives what the network's ``forward`` gives on the whole episode at
    once (what training runs)."""
    net, _ = _net(arch, env_id, options)
    est = LearnedEstimator(net, env_id)
    z = _observations(3, 30, 2, env_id)
    state, steps = None, []
    for k in range(30):
        a, state = est.predict(z[k], state, np.full(3, k == 0))
        steps.append(a)
    with torch.no_grad():
        whole, final = net(torch.from_numpy(np.ascontiguousarray(z.transpose(1, 0, 2))), net.initial_state(3))
    np.testing.assert_allclose(np.stack(steps, axis=1), whole.numpy(), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(state, final.numpy(), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("arch", ["kalmannet", "linear-filter"])
def test_predict_follows_a_network_trained_after_it(arch):
    """The folded constants of ``predict`` are read again when the network's weights change."""
    net, _ = _net(arch, "ShipPredictIrregular-v0")
    est = LearnedEstimator(net, "ShipPredictIrregular-v0")
    z = np.ones((2, 1), dtype=np.float32)
    before, _ = est.predict(z)
    with torch.no_grad():
        for p in net.parameters():
            p.mul_(0.5)
    after, _ = est.predict(z)
    with torch.no_grad():
        y, _ = net.step(torch.from_numpy(z), net.initial_state(2))
    assert not np.allclose(after, before)
    np.testing.assert_allclose(after, y.numpy(), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("arch, env_id", [("kalmannet", "ShipPredictIrregular-v0"), ("kalmannet", "ShipEstimateRandomSea-v0"),
                                           ("linear-filter", "ShipEstimateIrregular-v0")])
def test_predict_gives_the_same_answer_for_a_state_in_any_memory_layout(arch, env_id):
    """KalmanNet's step returns its state column-major (Fortran order); a caller's C-ordered copy
    of it, or a state assembled row by row, is read the same."""
    net, _ = _net(arch, env_id)
    est = LearnedEstimator(net, env_id)
    z = _observations(3, 5, 3, env_id)
    state = None
    for k in range(4):
        _, state = est.predict(z[k], state)
    a, s_a = est.predict(z[4], state)
    b, s_b = est.predict(z[4], np.ascontiguousarray(state))
    c, s_c = est.predict(z[4], np.asfortranarray(state))
    for y, s in ((b, s_b), (c, s_c)):
        np.testing.assert_array_equal(y, a)
        np.testing.assert_array_equal(s, s_a)
    assert a.shape == (3, net.out_dim)


@pytest.mark.parametrize("arch", ["kalmannet", "linear-filter"])
def test_predict_never_changes_the_callers_state(arch):
    net, _ = _net(arch, "ShipEstimateIrregular-v0")
    est = LearnedEstimator(net, "ShipEstimateIrregular-v0")
    _, state = est.predict(np.ones((3, 1), dtype=np.float32))
    kept = state.copy()
    est.predict(np.ones((3, 1), dtype=np.float32), state, np.array([True, False, True]))
    est.predict(np.ones((3, 1), dtype=np.float32), state, None)
    assert np.array_equal(state, kept)


def test_the_prediction_row_correction_starts_at_the_plain_kalmannet():
    """``output_adapt``'s correction starts at zero: the network is then the plain KalmanNet with
    the same weights; it is refused on an Estimate id, where there is no prediction row."""
    torch.manual_seed(3)
    kwargs = {"z_scale": 2.0, "n_waves": 3, "horizon": 4, "hidden": 8}
    plain = build_network("kalmannet", 1, **kwargs)
    with_option = build_network("kalmannet", 1, **kwargs, output_adapt=0.5)
    missing, unexpected = with_option.load_state_dict(plain.state_dict(), strict=False)
    assert sorted(missing) == ["fc_pred.bias", "fc_pred.weight"] and not unexpected
    z = torch.from_numpy(np.ascontiguousarray(_observations(2, 30, 4, "ShipPredict-v0").transpose(1, 0, 2)))
    with torch.no_grad():
        y0, _ = plain(z, plain.initial_state(2))
        y1, _ = with_option(z, with_option.initial_state(2))
    torch.testing.assert_close(y1, y0, rtol=0, atol=1e-6)
    with pytest.raises(ValueError, match="needs a Predict id"):
        build_network("kalmannet", 2, output_adapt=0.5)


def test_predict_rejects_bad_input():
    est = LearnedEstimator(_net("gru", "ShipEstimate-v0")[0], "ShipEstimate-v0")
    with pytest.raises(ValueError, match="shape"):
        est.predict(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="NaN"):
        est.predict(np.array([[np.nan]]))
    with pytest.raises(ValueError, match="state must have shape"):
        est.predict(np.zeros((2, 1)), state=np.zeros((3, est.state_dim)))


@pytest.mark.parametrize("arch, env_id, options", CASES)
def test_checkpoint_round_trip_is_bit_identical(tmp_path, arch, env_id, options):
    net, kwargs = _net(arch, env_id, options)
    cfg = {"arch": arch, "env_id": env_id, "out_dim": net.out_dim, "net_kwargs": kwargs, "seed": 0}
    save_checkpoint(tmp_path / "ck", net, cfg)
    loaded, meta = load_checkpoint(tmp_path / "ck.pt")
    assert meta["env_id"] == env_id
    a, b = LearnedEstimator(net, env_id), LearnedEstimator(loaded, env_id)
    z = _observations(3, 40, 5, env_id)
    sa = sb = None
    for k in range(40):
        ya, sa = a.predict(z[k], sa, np.full(3, k == 0))
        yb, sb = b.predict(z[k], sb, np.full(3, k == 0))
        assert np.array_equal(ya, yb) and np.array_equal(sa, sb)
    assert not list(tmp_path.glob("*.tmp"))  # atomic writes leave no temporary files


@pytest.fixture
def saved(tmp_path):
    net, kwargs = _net("gru", "ShipEstimate-v0")
    save_checkpoint(tmp_path / "ck", net, {"arch": "gru", "env_id": "ShipEstimate-v0", "out_dim": 2,
                                           "net_kwargs": kwargs, "seed": 0})
    return tmp_path / "ck"


def test_truncated_weights_give_a_clear_error(saved):
    pt = saved.with_suffix(".pt")
    pt.write_bytes(pt.read_bytes()[:100])
    with pytest.raises(ValueError, match=r"ck\.pt.*(truncated|corrupt)"):
        load_checkpoint(saved)


def test_corrupt_weights_with_matching_hash_give_a_clear_error(saved):
    import hashlib

    pt, js = saved.with_suffix(".pt"), saved.with_suffix(".json")
    junk = b"not a torch file at all" * 10
    pt.write_bytes(junk)
    meta = json.loads(js.read_text())
    meta["weights_sha256"] = hashlib.sha256(junk).hexdigest()
    js.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"ck\.pt cannot be read"):
        load_checkpoint(saved)


def test_corrupt_json_gives_a_clear_error(saved):
    saved.with_suffix(".json").write_text("{ not json")
    with pytest.raises(ValueError, match=r"ck\.json is not valid JSON"):
        load_checkpoint(saved)
    saved.with_suffix(".json").write_text(json.dumps({"format": "ship-gym-agent"}))
    with pytest.raises(ValueError, match="lacks key"):
        load_checkpoint(saved)


def test_mismatched_architecture_gives_a_clear_error(saved):
    js = saved.with_suffix(".json")
    meta = json.loads(js.read_text())
    meta["net_kwargs"]["hidden"] = 24
    js.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"ck\.pt do not fit architecture 'gru'.*wrong shape"):
        load_checkpoint(saved)
    meta["arch"], meta["net_kwargs"] = "paper-rmlp", {}
    js.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="do not fit architecture 'paper-rmlp'.*missing"):
        load_checkpoint(saved)


def test_missing_weights_and_wrong_env_id(saved):
    with pytest.raises(ValueError, match="trained for ShipEstimate-v0, not ShipPredict-v0"):
        load_checkpoint(saved, env_id="ShipPredict-v0")
    saved.with_suffix(".pt").unlink()
    with pytest.raises(ValueError, match=r"ck\.pt do not exist"):
        load_checkpoint(saved)


def test_unknown_agent_name():
    with pytest.raises(ValueError, match="unknown agent"):
        agents.load_agent("no-such-agent")


@pytest.mark.slow
def test_every_shipped_agent_scores_under_evaluate_policy_as_in_the_arena():
    assert agents.AGENT_NAMES, "no shipped checkpoints"
    for name in agents.AGENT_NAMES:
        est = agents.load_agent(name)
        assert name.endswith(est.env_id)
        env = DummyVecEnv([lambda: gym.make(est.env_id)])
        env.seed(EVAL_SEED)
        returns, _ = evaluate_policy(est, env, n_eval_episodes=1, deterministic=True, warn=False,
                                     return_episode_rewards=True)
        arena = evaluate(name, est.env_id, episodes=1, seed=EVAL_SEED, num_envs=1, oracle=False)
        assert returns[0] == pytest.approx(arena.mean_reward, rel=1e-6), name


@pytest.mark.parametrize("arch", ["ppo", "recurrent-ppo"])
@pytest.mark.slow
def test_rl_route_round_trip(tmp_path, arch):
    from agents.rl import load_rl_agent, train_rl

    est = train_rl(arch, "ShipEstimate-v0", timesteps=400, n_envs=2, save=str(tmp_path / arch))
    loaded = agents.load_agent(str(tmp_path / arch))
    assert isinstance(loaded, type(load_rl_agent(tmp_path / arch)))
    z = _observations(3, 20, 2, "ShipEstimate-v0")
    sa = sb = None
    for k in range(20):
        ya, sa = est.predict(z[k], sa, np.full(3, k == 0))
        yb, sb = loaded.predict(z[k], sb, np.full(3, k == 0))
        assert ya.dtype == np.float32 and ya.shape == (3, 2)
        assert np.array_equal(ya, yb)
