"""A base install (no extras) lists every entrant and runs the leaderboard.

The measured records (the extra ``records``, py3wafo) are made to look absent: the records module
looks for a distribution that does not exist. The registry must then read every shipped
checkpoint without making a recorded env, leave the agents of the recorded ids out in one line
naming the extra, and a small leaderboard must run.
"""

import json

import pytest

import ship_gym
from ship_gym import records
from ship_gym.arena import entrants
from ship_gym.task import task_of

HINT = "pip install 'ship-gym[records]'"


@pytest.fixture
def no_records(monkeypatch):
    """py3wafo's records are not installed; no task of a recorded id is remembered from before."""
    monkeypatch.setattr(records, "DISTRIBUTION", "py3wafo-not-installed")
    monkeypatch.setattr(entrants, "_ANNOUNCED", set())
    task_of.cache_clear()
    with pytest.raises(records.MissingRecordsError):
        records.check_available()
    yield
    task_of.cache_clear()


def test_recorded_env_needs_the_extra(no_records):
    with pytest.raises(records.MissingRecordsError, match="ship-gym\\[records\\]"):
        task_of("ShipEstimateRecorded-v0")


def test_every_shipped_checkpoint_config_reads_without_records(no_records):
    import agents
    from agents.checkpoints import read_config

    ids = {name: read_config(agents.CHECKPOINT_DIR / name)["env_id"] for name in agents.AGENT_NAMES}
    assert set(ship_gym.RECORDED_IDS) <= set(ids.values())


def test_registry_lists_every_agent_and_says_once_which_are_left_out(no_records, capsys):
    import agents

    listed = entrants.default_entrants()
    assert {e.name for e in listed if e.kind == "agent"} == set(agents.AGENT_NAMES)
    lines = [line for line in capsys.readouterr().err.splitlines() if line]
    assert len(lines) == 1, lines
    assert "gru-ShipEstimateRecorded-v0" in lines[0] and HINT in lines[0]
    entrants.default_entrants()  # said once per process
    assert capsys.readouterr().err == ""


def test_registry_says_nothing_with_the_records():
    if entrants._missing_records() is not None:
        pytest.skip("the extra records is not installed here")
    assert "gru-ShipEstimateRecorded-v0" in {e.name for e in entrants.default_entrants()}


def test_leaderboard_runs_without_records(no_records, tmp_path, capsys):
    from ship_gym.cli import main

    status = main(["leaderboard", "--ids", "ShipEstimate-v0", "--episodes", "2", "--no-figures",
                   "--no-progress", "--jobs", "1", "--out", str(tmp_path)])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    notices = [line for line in captured.err.splitlines() if "left out" in line]
    assert len(notices) == 1 and HINT in notices[0]
    rows = json.loads((tmp_path / "leaderboard.json").read_text())
    rows = rows["rows"] if isinstance(rows, dict) else rows
    names = {r["entrant"] for r in rows}
    assert {"kalman-matched", "gru-ShipEstimate-v0"} <= names
    assert not any("Recorded" in r["entrant"] for r in rows)


def test_default_ids_leave_the_recorded_ids_out_in_one_line(no_records):
    from ship_gym.arena.leaderboard import default_ids

    said = []
    ids = default_ids(log=said.append)
    assert not set(ship_gym.RECORDED_IDS) & set(ids) and "ShipEstimate-v0" in ids
    assert len(said) == 1 and HINT in said[0]
