"""Sealed entrants: a user's estimator runs in a worker that holds no env and no truth, and every
way it can fail becomes its error row while the rest of the leaderboard completes."""

import json
import os
import shutil
import textwrap

import numpy as np
import pytest

import agents
from ship_gym.arena.entrants import ORACLE, Entrant, resolve_entrant
from ship_gym.arena.evaluation import evaluate
from ship_gym.arena.leaderboard import run_leaderboard

USER_MODULE = textwrap.dedent('''
    import gc
    import os
    import signal
    import time

    import numpy as np


    class Zero:
        """Answers zeros of the task's action shape."""

        def __init__(self, task, shape=None):
            self.shape = shape or task.action_shape

        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.zeros((len(observation),) + tuple(self.shape), np.float32), state


    def envs_in_this_process():
        import gymnasium
        from gymnasium.vector import VectorEnv

        return [o for o in gc.get_objects()
                if issubclass(type(o), (gymnasium.Env, VectorEnv)) or type(o).__name__ == "ShipSimulator"]


    def spy(task):
        found = envs_in_this_process()
        if found:
            raise RuntimeError(f"found {len(found)} envs, e.g. {type(found[0]).__name__}")
        return Zero(task)


    class Hang(Zero):
        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            time.sleep(3600)


    def hang(task):
        return Hang(task)


    def exits(task):
        raise SystemExit(3)


    def segfault(task):
        os.kill(os.getpid(), signal.SIGSEGV)


    def hog(task):
        block = np.ones(2**31 // 8)  # 2 GiB, beyond the worker's limit in the test
        return Zero(task)


    def wrong_shape(task):
        return Zero(task, shape=(5,))


    wrong_shape.env_ids = ("ShipEstimate-v0",)  # declared, so it is not probed: it runs and fails


    def two_outputs(task):
        return Zero(task, shape=(2,))


    def matched(task):
        import baselines

        return baselines.make_baseline("kalman-matched", task)


    def bayes(task):
        import baselines

        return baselines.make_baseline("bayes", task)
''')


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "sealed_entrants.py").write_text(USER_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    return "sealed_entrants"


def _own(said):
    """What the run said about its entrants (without its secret seed's commitment and reveal)."""
    return [line for line in said if "secret seed" not in line]


def oracle_only():
    return [resolve_entrant(ORACLE)]


@pytest.mark.slow
def test_a_sealed_entrant_finds_no_env_in_its_process(user_module):
    import importlib

    spy = importlib.import_module(user_module).spy
    rows = run_leaderboard(ids=["ShipEstimate-v0"], entrants=oracle_only() + [Entrant("in-process", "user", make=spy)],
                           extra=[f"sealed={user_module}:spy"], episodes=2, progress=False)
    by_name = {r["entrant"]: r for r in rows}
    # the same search in this process finds the evaluation's env: the search works ...
    assert by_name["in-process"]["error"].startswith("RuntimeError: found ")
    # ... and in the worker it finds nothing
    assert by_name["sealed"]["error"] == ""
    assert by_name["sealed"]["kind"] == "user" and by_name["sealed"]["privileged"] is False


@pytest.mark.slow
def test_every_failure_is_an_error_row_and_the_rest_completes(user_module):
    specs = [f"{name}={user_module}:{name}" for name in ("hang", "exits", "segfault", "hog", "wrong_shape")]
    entrants = oracle_only() + [resolve_entrant(s, timeout=4.0, memory=2**30) for s in specs]
    rows = run_leaderboard(ids=["ShipEstimate-v0"], entrants=entrants, episodes=2, progress=False)
    errors = {r["entrant"]: r["error"] for r in rows}
    assert errors[ORACLE] == ""
    assert errors["hang"].startswith("timeout: no answer within the entrant time limit of 4 s")
    assert errors["exits"].startswith("SystemExit: 3")
    assert errors["segfault"] == "the worker was killed by signal SIGSEGV"
    assert errors["hog"].startswith("MemoryError") or "Unable to allocate" in errors["hog"]
    assert errors["wrong_shape"] == ("ValueError: wrong_shape returned actions of shape (2, 5), "
                                     "ShipEstimate-v0 needs (2, 2)")


def test_sealed_equals_in_process_bit_for_bit(user_module):
    env_id = "ShipPredictRandomSea-v0"
    inside = evaluate("bayes", env_id, episodes=4, oracle=False)
    entrant = resolve_entrant(f"{user_module}:bayes")
    try:
        sealed = evaluate(entrant, env_id, episodes=4, oracle=False)
    finally:
        entrant.close()
    assert not sealed.privileged and not inside.privileged
    assert sealed.position_mse_db == inside.position_mse_db
    assert np.array_equal(sealed.per_step_mse, inside.per_step_mse)


def test_a_user_entrant_that_declares_itself_privileged_gets_no_sea(user_module):
    # the clairvoyant filter in a user's module: it declares privileged = True and waits for the seas
    rows = run_leaderboard(ids=["ShipEstimateRandomSea-v0"], entrants=oracle_only(),
                           extra=[f"claims={user_module}:matched"], episodes=2, progress=False)
    row = {r["entrant"]: r for r in rows}["claims"]
    assert row["privileged"] is False
    assert "is privileged: it needs each episode's sea at its start" in row["error"]


def test_an_entrant_is_probed_and_skipped_with_a_reason(user_module):
    said = []
    rows = run_leaderboard(ids=["ShipEstimate-v0", "ShipPredict-v0"], entrants=oracle_only(),
                           extra=[f"{user_module}:two_outputs"], episodes=2, progress=False, log=said.append)
    assert [(r["env_id"], r["entrant"]) for r in rows] == [
        ("ShipEstimate-v0", ORACLE), ("ShipEstimate-v0", f"{user_module}:two_outputs"), ("ShipPredict-v0", ORACLE)]
    assert _own(said) == [f"ship-gym: {user_module}:two_outputs does not run on ShipPredict-v0: "
                    "it answers actions of shape (2,), the id needs (1,)"]


def _copy_checkpoint(tmp_path, name="gru-ShipEstimate-v0", stem="mine", **changes):
    src = agents.CHECKPOINT_DIR / name
    shutil.copy(src.with_suffix(".pt"), tmp_path / f"{stem}.pt")
    meta = json.loads(src.with_suffix(".json").read_text())
    for key, value in changes.items():
        if key in meta["net_kwargs"]:
            meta["net_kwargs"][key] = value
        else:
            meta[key] = value
    (tmp_path / f"{stem}.json").write_text(json.dumps(meta))
    return str(tmp_path / f"{stem}.pt")


def test_a_checkpoint_on_another_id_says_so(tmp_path):
    said = []
    rows = run_leaderboard(ids=["ShipPredict-v0"], entrants=oracle_only(), extra=[f"me={_copy_checkpoint(tmp_path)}"],
                           episodes=2, progress=False, log=said.append)
    assert [r["entrant"] for r in rows] == [ORACLE]
    assert _own(said) == ["ship-gym: me does not run on ShipPredict-v0: it runs on ShipEstimate-v0",
                    "ship-gym: me runs on none of the ids ShipPredict-v0"]


@pytest.mark.slow
def test_a_user_checkpoint_runs_sealed_and_scores_as_the_shipped_one(tmp_path):
    shipped = evaluate("gru-ShipEstimate-v0", "ShipEstimate-v0", episodes=4, oracle=False)
    entrant = resolve_entrant(f"mine={_copy_checkpoint(tmp_path)}")
    try:
        sealed = evaluate(entrant, "ShipEstimate-v0", episodes=4, oracle=False)
    finally:
        entrant.close()
    assert entrant.sealed and sealed.entrant == "mine"
    assert sealed.position_mse_db == shipped.position_mse_db


def test_a_malicious_checkpoint_json_imports_nothing(tmp_path, monkeypatch):
    marker = tmp_path / "imported"
    (tmp_path / "evilmod.py").write_text(f"open({str(marker)!r}, 'w').write('ran')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    evil = _copy_checkpoint(tmp_path, stem="evil", env_id="evilmod:ShipEstimate-v0")
    for load in (resolve_entrant, lambda p: agents.load_agent(p[:-3])):
        with pytest.raises(ValueError, match=r"evil\.json: env_id 'evilmod:ShipEstimate-v0' is not a ship-gym ship id"):
            load(evil)
    assert not marker.exists()
    rows = run_leaderboard(ids=["ShipEstimate-v0"], entrants=oracle_only(), extra=[], episodes=2, progress=False)
    assert not marker.exists() and len(rows) == 1


@pytest.mark.parametrize("changes, message", [
    ({"hidden": 10**6}, r"net_kwargs\.hidden must be an integer in \[1, 4096\], got 1000000"),
    ({"out_dim": 5}, r"out_dim 5 is not the action size of ShipEstimate-v0 \(2\)"),
    ({"arch": "transformer"}, r"arch 'transformer' is not one of"),
])
def test_checkpoint_metadata_is_validated_before_anything_is_built(tmp_path, changes, message):
    bad = _copy_checkpoint(tmp_path, stem="bad", **changes)
    with pytest.raises(ValueError, match=r"bad\.json: " + message):
        resolve_entrant(bad)


def test_an_interrupted_leaderboard_keeps_its_finished_rows(tmp_path):
    def interrupt_on_predict(task):
        if task.env_id == "ShipPredict-v0":
            raise KeyboardInterrupt
        return resolve_entrant("measurement").build(task)

    entrants = oracle_only() + [Entrant("interrupt", "user", make=interrupt_on_predict)]
    with pytest.raises(KeyboardInterrupt):
        run_leaderboard(ids=["ShipEstimate-v0", "ShipPredict-v0"], entrants=entrants, episodes=2, progress=False,
                        out_dir=str(tmp_path), meta={"command": "test"})
    rows = json.loads((tmp_path / "leaderboard.json").read_text())["rows"]
    assert [(r["env_id"], r["entrant"]) for r in rows] == [
        ("ShipEstimate-v0", ORACLE), ("ShipEstimate-v0", "interrupt"), ("ShipPredict-v0", ORACLE)]
    assert sorted(os.listdir(tmp_path)) == ["leaderboard.csv", "leaderboard.json", "leaderboard.md"]


def test_a_path_hidden_after_a_worker_was_built_is_hidden_from_the_next_one(user_module, tmp_path):
    """The CLI loads every entrant before the run, and the run hides its output directory then:
    the worker built for the load must not be the one that runs, with a sandbox that shows it."""
    entrant = resolve_entrant(f"{user_module}:matched")
    first = entrant.worker
    out = str(tmp_path / "out")
    entrant.hide([out])
    assert entrant.worker is not first and out in entrant.worker.sandbox.hidden
    again = entrant.worker
    entrant.hide([out])  # nothing new: the worker stays
    assert entrant.worker is again
