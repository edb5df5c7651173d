"""The README as a reader meets it: short, its Quickstart's test command the one CI runs, and its
"Your own estimator" section run as written (its file saved, its command run from that file's
directory, the row read back from the tables)."""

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
    from agents.config import MAX_TRAIN_SEED, SEED_STRIDE, TRAIN_SEED_BASE, VALIDATION_SEED
    from ship_gym.task import EVAL_SEED

    own = section("Your own estimator")
    last_train = TRAIN_SEED_BASE + (MAX_TRAIN_SEED - 1) * SEED_STRIDE
    for value in (TRAIN_SEED_BASE, last_train, VALIDATION_SEED, EVAL_SEED, TRAIN_SEED_BASE - 1):
        assert f"{value:,}".replace(",", " ") in own, value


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


def _verdict_rows() -> dict[str, list[str]]:
    """The verdict table: env id -> its cells after the id."""
    verdict = section("The verdict at a glance")
    rows = [line.strip("|").split("|") for line in verdict.splitlines() if line.startswith("| Ship")]
    return {cells[0].strip(): [c.strip() for c in cells[1:]] for cells in rows}


def test_the_verdict_on_the_paper_sea_is_what_the_code_gives():
    """The paper sea's rows and gaps of the verdict, evaluated again (100 episodes, the public
    seed: what ship-gym leaderboard runs); the other ids' rows need bayes on random seas, minutes."""
    import ship_gym
    from ship_gym.arena import evaluate

    verdict = section("The verdict at a glance")
    assert "`ship-gym leaderboard`" in verdict and "100 episodes per run" in verdict
    rows = _verdict_rows()
    assert set(rows) == set(ship_gym.ENV_IDS + ship_gym.RECORDED_IDS), sorted(rows)

    def cell(result):
        lo, hi = result.position_mse_db_ci
        return f"{result.position_mse_db:.2f} ± {(hi - lo) / 2:.2f}"

    def gap(result):
        lo, hi = result.gap_db_ci
        return f"{result.gap_db:+.3f} ± {(hi - lo) / 2:.3f} dB"

    for env_id in ("ShipEstimate-v0", "ShipPredict-v0"):
        oracle, bayes, classical, learned, measurement = rows[env_id]
        reference = evaluate("kalman-matched", env_id, oracle=False)
        assert oracle == cell(reference)
        for text, entrant in ((bayes, "bayes"), (measurement, "measurement"),
                              (classical, classical.split()[0]), (learned, f"{learned.split()[0]}-{env_id}")):
            assert text.endswith(cell(evaluate(entrant, env_id, oracle=False))), (env_id, entrant, text)
        for arch in ("kalmannet", "gru"):
            assert gap(evaluate(f"{arch}-{env_id}", env_id, reference=reference)) in verdict, (env_id, arch)
    reference = evaluate("kalman-matched", "ShipEstimate-v0", oracle=False)
    for entrant in ("paper-rmlp-ShipEstimate-v0", "measurement"):  # the seed's network against the raw measurement
        result = evaluate(entrant, "ShipEstimate-v0", reference=reference)
        lo, hi = result.gap_db_ci
        assert f"{result.gap_db:+.2f} ± {(hi - lo) / 2:.2f} dB" in verdict, entrant
