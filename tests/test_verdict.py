"""The verdict block: generated from a run's rows, first in leaderboard.md and on the page."""

import json
import math

from ship_gym.arena.entrants import resolve_entrant
from ship_gym.arena.intervals import gap_db_interval, number_text
from ship_gym.arena.leaderboard import run_leaderboard
from ship_gym.arena.report import render_index
from ship_gym.arena.verdict import CLOSE_DB, verdict, verdict_sentence
from ship_gym.task import EVAL_SEED

NAMES = ["kalman-matched", "bayes", "kalman-paper", "kalman-mismatched", "measurement", "gru-ShipEstimateRandomSea-v0",
         "paper-rmlp-ShipEstimateRandomSea-v0"]


def test_the_verdict_is_the_runs_rows(tmp_path):
    results = {}
    rows = run_leaderboard(ids=["ShipEstimateRandomSea-v0"], entrants=[resolve_entrant(n) for n in NAMES],
                           episodes=6, seed=EVAL_SEED, progress=False, results=results, out_dir=str(tmp_path),
                           meta={"command": "test"})
    table = json.loads((tmp_path / "leaderboard.json").read_text())
    (line,) = table["meta"]["verdict"]
    honest = [r for r in rows if not r["error"] and not r["privileged"]]
    by_name = {r["entrant"]: r for r in rows}
    # the bound of a random sea is bayes; the best is the best other honest row, and its gap is to bayes
    assert line["bound"] == "bayes"
    best = min((r for r in honest if r["entrant"] != "bayes"), key=lambda r: r["position_mse_db"])
    assert line["best"] == best["entrant"] and line["best_gap"] == best["gap_bayes_db"]
    # learned against classical: the best agent against the best baseline other than the bound, paired
    learned = min((r for r in honest if r["kind"] == "agent"), key=lambda r: r["position_mse_db"])
    classical = min((r for r in honest if r["kind"] == "baseline" and r["entrant"] != "bayes"),
                    key=lambda r: r["position_mse_db"])
    assert (line["learned"], line["classical"]) == (learned["entrant"], classical["entrant"])
    x = results[("ShipEstimateRandomSea-v0", learned["entrant"])].episode_position_mse
    y = results[("ShipEstimateRandomSea-v0", classical["entrant"])].episode_position_mse
    assert line["learned_minus_classical_ci"] == list(gap_db_interval(x, y))
    assert math.isclose(line["learned_minus_classical"], learned["position_mse_db"] - classical["position_mse_db"])
    # the cheapest of the rows within CLOSE_DB of the best honest row
    top = min(r["position_mse_db"] for r in honest)
    close = [r for r in honest if r["position_mse_db"] <= top + CLOSE_DB]
    assert line["cheapest"] == max(close, key=lambda r: r["steps_per_second"])["entrant"]
    assert "kalman-matched" not in {line["best"], line["learned"], line["classical"]}  # privileged here
    assert by_name["kalman-matched"]["privileged"]
    # the same verdict from the rows alone, and printed first, as the tables print its numbers
    assert verdict(rows, {k: v.episode_position_mse for k, v in results.items()}) == [
        {k: tuple(v) if isinstance(v, list) else v for k, v in line.items()}]
    md = (tmp_path / "leaderboard.md").read_text()
    assert md.index("## Verdict") < md.index("| id |")
    sentence = verdict_sentence(line)
    assert f"**ShipEstimateRandomSea-v0**: {sentence}" in md
    assert number_text("gap_db", best["gap_bayes_db"], best["gap_bayes_db_ci"]) in sentence
    page = render_index(rows, str(tmp_path), table["meta"])
    assert page.index('id="verdict"') < page.index('class="lead"')


def test_a_damaged_verdict_in_a_json_leaves_the_page_whole(tmp_path):
    page = render_index([], str(tmp_path), {"verdict": [5, {"env_id": "x", "best": "y", "best_gap": "z"}, None]})
    assert 'id="verdict"' not in page and "<h1>ship-gym leaderboard</h1>" in page
