"""The README as a reader meets it: short, its Quickstart's test command the one CI runs, and its
"Your own estimator" section run as written (its file saved, its command run from that file's
directory, the row read back from the tables). Its verdict block is checked against its run by
tests/test_pages.py."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MAX_README_BYTES = 25_000


def section(title: str) -> str:
    text = README.read_text()
    start = text.index(f"## {title}\n")
    end = text.find("\n## ", start + 1)
    return text[start:end]


def blocks(text: str, language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", text, flags=re.S)


@pytest.mark.slow
def test_your_own_estimator_section_runs_as_written(tmp_path):
    own = section("Your own estimator")
    (code,) = blocks(own, "python")[:1]
    (command,) = blocks(own, "bash")[:1]
    assert "Save this as `my_estimator.py`" in own
    (tmp_path / "my_estimator.py").write_text(code)
    argv = shlex.split(command.strip())
    assert argv[0] == "ship-gym"
    ship_gym_cli = Path(sys.executable).parent / "ship-gym"
    proc = subprocess.run([str(ship_gym_cli), *argv[1:]], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = tmp_path / argv[argv.index("--out") + 1]
    rows = json.loads((out / "leaderboard.json").read_text())["rows"]
    ids = argv[argv.index("--ids") + 1: argv.index("--entrant")]
    for env_id in ids:
        by_name = {r["entrant"]: r for r in rows if r["env_id"] == env_id}
        mine = by_name["mine"]
        assert mine["kind"] == "user" and not mine["error"]
        # a real estimator: better than the raw measurement, not better than the oracle beyond noise
        assert mine["position_mse_db"] < by_name["measurement"]["position_mse_db"] - 1.0
        assert mine["gap_db"] > -0.05
    assert "| mine |" in (out / "leaderboard.md").read_text()


def test_the_training_data_table_matches_the_code():
    """The how-to's seed table (the README links to it) names the seeds the code uses."""
    from agents.config import MAX_TRAIN_SEED, SEED_STRIDE, TRAIN_SEED_BASE, VALIDATION_SEED
    from ship_gym.forecast import CLIMATOLOGY_SEED
    from ship_gym.task import EVAL_SEED

    howto = (ROOT / "docs" / "howto" / "estimator.md").read_text()
    own = howto[howto.index("## Training data"):howto.index("## Score it")]
    last_train = TRAIN_SEED_BASE + (MAX_TRAIN_SEED - 1) * SEED_STRIDE
    for value in (TRAIN_SEED_BASE, last_train, VALIDATION_SEED, CLIMATOLOGY_SEED, EVAL_SEED, TRAIN_SEED_BASE - 1):
        assert f"{value:,}".replace(",", " ") in own, value
    assert "docs/howto/estimator.md#training-data" in section("Your own estimator")


def test_readme_is_a_short_guide():
    size = len(README.read_bytes())
    assert size <= MAX_README_BYTES, f"README.md is {size} bytes, over {MAX_README_BYTES}: move the detail to docs/"


def test_quickstart_is_two_commands_and_the_second_is_what_ci_runs():
    (code,) = blocks(section("Quickstart"), "bash")[:1]
    commands = [line for line in code.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    assert len(commands) == 2, commands
    install, tests = commands
    assert "pip install" in install and install.endswith("ship-gym leaderboard")
    ci = [line for line in (ROOT / ".ci" / "run").read_text().splitlines() if line and not line.startswith(("#", "set ", "cd "))]
    assert ci == [tests], "the Quickstart's second command and .ci/run differ"
    assert tests.endswith("pytest -n 2 -q") and "bwrap" in tests and "chromium" in tests
