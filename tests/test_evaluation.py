"""The evaluation function and the leaderboard."""

import json
import os
import textwrap

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

import baselines
from ship_gym.arena.entrants import Entrant
from ship_gym.arena.evaluation import evaluate, make_vector_env, rollout
from ship_gym.arena.leaderboard import run_leaderboard, to_markdown, write_outputs
from ship_gym.io import atomic_write
from ship_gym.task import EVAL_SEED


class ScaledTruth:
    """A hand-made 'estimator' that reads the simulator (tests only, through ``rollout``, which
    scores whatever its caller trusts; the arena never hands an entrant an env): q_hat = scale * q."""

    def __init__(self, venv, scale):
        self.venv, self.scale, self.name = venv, scale, f"truth-x{scale}"

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        sim = self.venv._sim
        q = sim.state[sim.col]
        return (self.scale * q).astype(np.float32), None


def test_normalized_error_index_eq10_on_hand_made_cases():
    for scale, expected in [(0.0, 1.0), (0.9, 0.1), (1.25, -0.25)]:
        venv = make_vector_env("ShipEstimate-v0", 8)
        res = rollout(ScaledTruth(venv, scale), venv, venv.task, episodes=8, seed=0)
        # (x - x_hat) / x = 1 - scale at every step and in every run
        np.testing.assert_allclose(res.normalized_error, expected, atol=1e-5)
        np.testing.assert_allclose(res.normalized_rmse, abs(expected), rtol=1e-4)


def test_evaluate_agrees_with_sb3_evaluate_policy():
    env_id, seed, episodes = "ShipPredict-v0", 123, 3
    ours = evaluate(lambda task: baselines.make_baseline("kalman-paper", task), env_id, episodes=episodes,
                    seed=seed, num_envs=1, oracle=False)
    venv = DummyVecEnv([lambda: Monitor(gym.make(env_id))])
    venv.seed(seed)
    est = baselines.make_baseline("kalman-paper", env_id)
    rewards, _ = evaluate_policy(est, venv, n_eval_episodes=episodes, deterministic=True, return_episode_rewards=True)
    assert ours.mean_reward == pytest.approx(np.mean(rewards), rel=1e-5)
    # and the position MSE is minus the mean reward per paid prediction
    paid = 200 - 4
    assert 10 ** (ours.position_mse_db / 10) == pytest.approx(-ours.mean_reward / paid, rel=1e-9)


def test_evaluate_rejects_bad_input():
    with pytest.raises(ValueError, match="unknown env id"):
        evaluate(lambda task: None, "NoSuchShip-v0")
    with pytest.raises(ValueError, match="episodes"):
        evaluate("measurement", "ShipEstimate-v0", episodes=0)
    with pytest.raises(ValueError, match="unknown entrant"):
        evaluate("no-such-entrant", "ShipEstimate-v0")


class Broken:
    name = "broken"

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        raise RuntimeError("this entrant always fails")


def _entrants(*names):
    return [Entrant(n, "baseline", (lambda task, n=n: baselines.make_baseline(n, task))) for n in names]


def test_leaderboard_is_bit_identical_twice_and_survives_a_broken_entrant():
    kwargs = dict(ids=["ShipEstimate-v0", "ShipPredictRandomSea-v0"], episodes=6, progress=False, seed=EVAL_SEED)
    entrants = _entrants("kalman-matched", "measurement") + [Entrant("broken", "user", lambda task: Broken())]
    a = run_leaderboard(entrants=entrants, **kwargs)
    b = run_leaderboard(entrants=entrants, **kwargs)
    timing = {"steps_per_second", "seconds"}
    strip = lambda rows: [{k: v for k, v in r.items() if k not in timing} for r in rows]  # noqa: E731
    assert strip(a) == strip(b)
    broken = [r for r in a if r["entrant"] == "broken"]
    assert len(broken) == 2 and all("always fails" in r["error"] for r in broken)
    ok = [r for r in a if r["entrant"] != "broken"]
    assert len(ok) == 4 and all(not r["error"] for r in ok)
    oracle = [r for r in a if r["entrant"] == "kalman-matched"]
    assert all(r["gap_db"] == 0.0 for r in oracle)
    assert "always fails" in to_markdown(a)


def test_user_estimator_from_module_attribute_is_ranked(tmp_path, monkeypatch):
    (tmp_path / "my_estimators.py").write_text(textwrap.dedent("""
        import numpy as np

        class Zero:
            name = "zero"
            def predict(self, observation, state=None, episode_start=None, deterministic=True):
                return np.zeros((len(observation), 2), np.float32), None

        zero = Zero()
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    rows = run_leaderboard(ids=["ShipEstimate-v0"], entrants=_entrants("kalman-matched", "measurement"),
                           extra=["my_estimators:zero"], episodes=5, progress=False)
    names = [r["entrant"] for r in rows]
    assert "my_estimators:zero" in names
    table = to_markdown(rows)
    # ranked by MSE: the oracle first, the zero estimator last
    lines = [l for l in table.splitlines() if l.startswith("| Ship")]
    assert "kalman-matched" in lines[0] and "my_estimators:zero" in lines[-1]
    rows = run_leaderboard(ids=["ShipEstimate-v0"], entrants=[], extra=["my_estimators:nothing"], episodes=2, progress=False)
    assert [r["entrant"] for r in rows] == ["kalman-matched", "my_estimators:nothing"]
    assert rows[1]["error"] == "ValueError: my_estimators has no attribute 'nothing'"


def test_outputs_are_written_atomically(tmp_path, monkeypatch):
    path = tmp_path / "leaderboard.md"
    atomic_write(str(path), "old table\n")

    class Interrupted(Exception):
        pass

    def fail(*args, **kwargs):
        raise Interrupted

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(Interrupted):
        atomic_write(str(path), "new half-written table")
    assert path.read_text() == "old table\n"
    assert sorted(os.listdir(tmp_path)) == ["leaderboard.md"]  # no temp file left behind
    monkeypatch.undo()
    rows = run_leaderboard(ids=["ShipEstimate-v0"], entrants=_entrants("kalman-matched"), episodes=2, progress=False)
    paths = write_outputs(rows, str(tmp_path), {"command": "test"})
    data = json.loads(open(paths["json"]).read())
    assert data["rows"][0]["entrant"] == "kalman-matched"
    assert open(paths["csv"]).read().startswith("env_id,rank,entrant")


def test_cli_errors_are_one_line(capsys):
    from ship_gym.cli import main

    assert main(["evaluate", "nonsense", "--env", "ShipEstimate-v0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown entrant" in err[0]
    assert main(["evaluate", "measurement", "--env", "NoShip-v0"]) == 2
    assert "unknown env id" in capsys.readouterr().err
    assert main(["leaderboard", "--entrant", "/no/such/file.pt", "--ids", "ShipEstimate-v0", "--no-figures"]) == 2
    assert "no checkpoint" in capsys.readouterr().err
    for command in ["leaderboard", "evaluate", "train", "plot"]:
        with pytest.raises(SystemExit) as exc:
            main([command, "--help"])
        assert exc.value.code == 0


def test_batches_played_apart_and_merged_are_the_one_run(monkeypatch):
    """A run split into batches (each played from the env's state at its start, as on Ray) and
    merged gives every number of the one-process run, the per-step curves included, bit for bit."""
    from ship_gym.arena import evaluation, ray_backend

    monkeypatch.setattr(evaluation, "EVAL_BATCH", 4)
    monkeypatch.setattr(ray_backend, "EVAL_BATCH", 4)
    env_id, episodes = "ShipPredictRandomSea-v0", 10
    entrant = _entrants("kalman-matched")[0]
    one = evaluate(entrant, env_id, episodes=episodes, seed=EVAL_SEED, oracle=False)
    sizes = ray_backend.batch_sizes(episodes)
    starts = [None] + list(ray_backend.batch_starts(env_id, episodes, EVAL_SEED))
    batches = [ray_backend.run_batch(entrant, env_id, m, EVAL_SEED, False, start) for m, start in zip(sizes, starts)]
    merged = ray_backend.combine_batches(batches)
    assert sizes == [4, 4, 2] and one.num_envs == merged.num_envs == 4
    ours, theirs = one.to_dict(), merged.to_dict()
    ours.pop("steps_per_second"), theirs.pop("steps_per_second")
    assert json.dumps(ours) == json.dumps(theirs)  # NaN included
    # and a batch on its own is not the whole run: the merge is not vacuous
    assert batches[0].result.episodes == 4 and batches[0].result.per_step_mse.tolist() != one.per_step_mse.tolist()
