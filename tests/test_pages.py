"""The measured-results pages: the checked-in docs/results and the README's verdict block are what
``ship-gym report`` writes from the run's leaderboard.json beside them, that run is what the code
gives, and bad input is refused in one line with nothing written."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from ship_gym.arena import pages
from ship_gym.arena.report import read_leaderboard
from ship_gym.cli import main

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
README = ROOT / "README.md"


def checked_in_run() -> tuple[list[dict], dict]:
    return read_leaderboard(str(RESULTS / pages.SOURCE))


def run(capsys, argv) -> tuple[int, list[str]]:
    status = main(argv)
    return status, capsys.readouterr().err.strip().splitlines()


def test_the_checked_in_pages_are_those_of_their_run():
    rows, meta = checked_in_run()
    chart = (RESULTS / pages.CHART).is_file()
    assert chart, "docs/results has no chart: the README shows it"
    figures = pages.forecast_figures_in(str(RESULTS))
    assert "forecast_skill.png" in figures and "forecast_reliability.png" in figures
    for name, text in pages.render_pages(rows, meta, chart, figures).items():
        assert (RESULTS / name).read_text() == text, f"docs/results/{name} differs from its run: run ship-gym report"
    block = pages.readme_block(rows, meta, "docs/results", chart)
    assert block in README.read_text(), "README.md's verdict block differs from docs/results' run: run ship-gym report"


def test_report_writes_the_same_pages_again(tmp_path, capsys):
    """The command, from the checked-in source into a fresh directory: the same bytes, and the
    README's block rewritten with a link to where the pages went."""
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n\n{pages.BEGIN}\nstale\n{pages.END}\n\nrest\n")
    status, err = run(capsys, ["report", str(RESULTS), "--docs", str(tmp_path / "site" / "results"),
                               "--readme", str(readme)])
    assert status == 0 and err == []
    for name in (*pages.PAGES, pages.SOURCE, pages.CHART):
        assert (tmp_path / "site" / "results" / name).read_bytes() == (RESULTS / name).read_bytes(), name
    text = readme.read_text()
    assert text.startswith("intro\n\n" + pages.BEGIN) and text.endswith(pages.END + "\n\nrest\n")
    assert "stale" not in text and "](site/results/index.md)" in text


def test_the_run_is_what_the_code_gives():
    """The checked-in run's rows of the paper sea, evaluated again on its episodes and seed (the
    other ids need bayes on random seas: minutes)."""
    from ship_gym.arena import evaluate

    rows, meta = checked_in_run()
    by_key = {(r["env_id"], r["entrant"]): r for r in rows}
    assert meta["episodes"] == 100 and meta["seed"] == meta["eval_seed_default"]  # the seed's protocol, the public seed
    for env_id in ("ShipEstimate-v0", "ShipPredict-v0"):
        oracle = evaluate("kalman-matched", env_id, episodes=meta["episodes"], seed=meta["seed"], oracle=False)
        for entrant in ("kalman-matched", "measurement", f"kalmannet-{env_id}"):
            result = evaluate(entrant, env_id, episodes=meta["episodes"], seed=meta["seed"], reference=oracle)
            row = by_key[(env_id, entrant)]
            assert row["position_mse_db"] == pytest.approx(result.position_mse_db, abs=1e-9), (env_id, entrant)
            assert row["gap_db"] == pytest.approx(result.gap_db, abs=1e-9), (env_id, entrant)
            assert row["gap_db_ci"] == pytest.approx(list(result.gap_db_ci), abs=1e-9), (env_id, entrant)


def _damaged(tmp_path, change) -> Path:
    body = json.loads((RESULTS / pages.SOURCE).read_text())
    change(body)
    out = tmp_path / "run"
    out.mkdir()
    (out / pages.SOURCE).write_text(json.dumps(body))
    return out


@pytest.mark.parametrize("case, expected", [
    ("missing", "no leaderboard at"),
    ("no verdict", "its meta has no verdict"),
    ("bad verdict", "meta.verdict[0] is not a verdict line"),
    ("bad row", "row 0 has env_id 'Nope-v0', not a ship-gym id"),
    ("no markers", "has no block to rewrite"),
    ("docs is a file", "--docs"),
])
def test_bad_input_is_one_line_and_nothing_is_written(tmp_path, capsys, case, expected):
    docs = tmp_path / "docs"
    readme = tmp_path / "README.md"
    readme.write_text("no markers here\n")
    argv_readme = []
    if case == "missing":
        results = tmp_path / "empty"
        results.mkdir()
    elif case == "no verdict":
        results = _damaged(tmp_path, lambda b: b["meta"].pop("verdict"))
    elif case == "bad verdict":
        results = _damaged(tmp_path, lambda b: b["meta"]["verdict"].__setitem__(0, {"env_id": "x", "best": "a",
                                                                                      "best_gap": "wide"}))
    elif case == "bad row":
        results = _damaged(tmp_path, lambda b: b["rows"][0].__setitem__("env_id", "Nope-v0"))
    elif case == "no markers":
        results, argv_readme = RESULTS, ["--readme", str(readme)]
    else:
        results = RESULTS
        docs.write_text("a file")
    status, err = run(capsys, ["report", str(results), "--docs", str(docs), *argv_readme])
    assert status == 2 and len(err) == 1 and err[0].startswith("ship-gym: error: ") and expected in err[0], err
    assert readme.read_text() == "no markers here\n"
    assert docs.is_file() if case == "docs is a file" else not docs.exists()


def test_sim_to_real_names_the_sea_each_agent_was_trained_on():
    assert pages.trained_on("kalmannet-ShipEstimateRecorded-v0") == "ShipEstimateRecorded-v0"
    assert pages.trained_on("gru-ShipPredictIrregular-v0") == "ShipPredictIrregular-v0"
    assert pages.trained_on("kalman-augmented") == ""
    assert pages.short_name("gru-ShipPredict-v0", "ShipPredict-v0") == "gru"
    assert pages.short_name("gru-ShipPredictIrregular-v0", "ShipPredictRecorded-v0") == "gru-ShipPredictIrregular-v0"
    text = (RESULTS / "sim-to-real.md").read_text()
    assert "| gru-ShipEstimateIrregular-v0 | learned | simulation (ShipEstimateIrregular-v0) |" in text
    assert "| gru-ShipEstimateRecorded-v0 | learned | records |" in text
