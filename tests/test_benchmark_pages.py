"""The benchmark pages of docs/benchmarks: each checked-in page is what its script renders from
the data of its run (the JSON beside it; for the checkpoints page, the shipped checkpoints' own
JSON files), each is in the site's toctree, the checkpoints page renders checkpoints of every kind
(a forecast one scored by its log score, one that records almost nothing), and ``--page`` that
cannot be written is one error line before any run, with nothing written."""

from __future__ import annotations

import importlib
import json
import re
import shlex
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / "benchmarks"
PAGES = ROOT / "docs" / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))

import checkpoints_page  # noqa: E402
import harness  # noqa: E402

SCRIPTS_WITH_PAGES = ("bayes_bound", "bayes_convergence", "buoy_analysis", "buoy_capytaine", "checkpoints_page",
                      "filter_throughput", "forecast_targets", "ray_scaling", "run_all", "sim_to_real")
DATA_PAGES = sorted(p.with_suffix(".md") for p in PAGES.glob("*.json"))


def script_of(command: str) -> str:
    """``bayes_bound`` of ``python benchmarks/bayes_bound.py ...``."""
    words = shlex.split(command)
    assert words[:1] == ["python"] and words[1].startswith("benchmarks/") and words[1].endswith(".py"), command
    return Path(words[1]).stem


def test_there_are_pages_with_their_data():
    assert DATA_PAGES, "docs/benchmarks holds no page with its data"
    for page in DATA_PAGES:
        assert page.is_file(), f"{page.with_suffix('.json')} lies beside no page"


@pytest.mark.parametrize("page", DATA_PAGES, ids=lambda p: p.name)
def test_each_page_is_what_its_script_renders_from_its_data(page):
    data = json.loads(page.with_suffix(".json").read_text())
    command = data["meta"]["command"]
    words = shlex.split(command)
    assert words[words.index("--page") + 1] == f"docs/benchmarks/{page.name}", f"{page.name}: {command} writes another page"
    module = importlib.import_module(script_of(command))
    assert module.render_page(data) == page.read_text(), \
        f"docs/benchmarks/{page.name} differs from its data: run `{command}` again"


def test_the_checkpoints_page_is_that_of_the_shipped_checkpoints():
    """The integrator's one command after new checkpoints: the one in the page's header."""
    text = (PAGES / "checkpoints.md").read_text()
    assert checkpoints_page.render_page() == text, \
        "docs/benchmarks/checkpoints.md differs from agents/checkpoints/*.json: run " \
        "python benchmarks/checkpoints_page.py --page docs/benchmarks/checkpoints.md"
    names = sorted(p.stem for p in (ROOT / "agents" / "checkpoints").glob("*.json"))
    assert re.findall(r"^\| `([^`]+)` \|", text, re.M) == names


def test_every_page_is_in_the_sites_toctree():
    index = (PAGES / "index.md").read_text()
    toctree = index[index.index("```{toctree}"):]
    pages = sorted(p.stem for p in PAGES.glob("*.md") if p.name != "index.md")
    assert sorted(line for line in toctree.splitlines() if line and not line.startswith((":", "`"))) == pages
    assert "benchmarks/index" in (ROOT / "docs" / "index.md").read_text()


def test_a_checkpoint_of_any_kind_gets_its_row(tmp_path):
    forecast = {"arch": "gru", "env_id": "ShipForecast-v0", "seed": 0, "net_kwargs": {"lead_steps": 40},
                "command": "ship-gym train gru ShipForecast-v0 --max-seconds 300",
                "metrics": {"stop_reason": "max_seconds", "total_seconds": 301.25, "val_log_score": -1.23456,
                            "climatology_val_log_score": -2.5}}
    (tmp_path / "gru-ShipForecast-v0.json").write_text(json.dumps(forecast))
    (tmp_path / "gru-ShipForecast-v0.pt").write_bytes(b"x" * 2500)
    (tmp_path / "bare.json").write_text(json.dumps({"arch": "gru"}))
    configured = {"arch": "kalmannet", "env_id": "ShipEstimate-v0", "seed": 2,
                  "train_config": {"arch": "kalmannet", "env_id": "ShipEstimate-v0", "seed": 2, "lr": 0.001,
                                   "hidden": 64, "teacher": "bayes", "save": "somewhere", "progress": False},
                  "metrics": {"val_position_mse_db": -12.0, "kalman_matched_val_db": -12.07}}
    (tmp_path / "kalmannet-ShipEstimate-v0.json").write_text(json.dumps(configured))
    rows = [line for line in checkpoints_page.render_page(tmp_path, "cmd").splitlines() if line.startswith("| `")]
    assert rows == [
        "| `bare` | - | - | - | - | `-` | - | - | - | - |",
        "| `gru-ShipForecast-v0` | ShipForecast-v0 | 40 | 0 | 2 | `ship-gym train gru ShipForecast-v0 --max-seconds 300` "
        "| max_seconds | 301.2 | -1.2346 nats | climatology -2.5000 nats |",
        "| `kalmannet-ShipEstimate-v0` | ShipEstimate-v0 | - | 2 | - | `ship-gym train kalmannet ShipEstimate-v0 --seed 2 "
        "--lr 0.001 --teacher bayes` | - | - | -12.000 dB | kalman-matched -12.070 dB |",
    ]


@pytest.fixture
def quiet_threads(monkeypatch):
    """The scripts' ``as_ship_gym_process`` sets thread variables for good: here, for this test only."""
    from ship_gym.threads import THREAD_VARIABLES

    for name in THREAD_VARIABLES:
        monkeypatch.setenv(name, "1")


@pytest.mark.parametrize("script", SCRIPTS_WITH_PAGES)
@pytest.mark.parametrize("case", ["directory", "under a file", "empty"])
def test_a_page_that_cannot_be_written_is_one_line_and_nothing_is_written(tmp_path, capsys, quiet_threads, script, case):
    blocker = tmp_path / "a-file"
    blocker.write_text("kept\n")
    page = {"directory": str(tmp_path), "under a file": str(blocker / "page.md"), "empty": ""}[case]
    before = sorted(p.name for p in tmp_path.rglob("*"))
    with pytest.raises(SystemExit) as exc:
        importlib.import_module(script).main(["--page", page])
    err = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 2 and err[-1].split(": error: ")[-1].startswith("--page"), err
    assert sorted(p.name for p in tmp_path.rglob("*")) == before and blocker.read_text() == "kept\n"


def test_the_page_header_names_the_command_machine_and_versions():
    meta = harness.page_meta("sim_to_real.py", ["--episodes", "10", "--page", "docs/benchmarks/a b.md"])
    assert meta["command"] == "python benchmarks/sim_to_real.py --episodes 10 --page 'docs/benchmarks/a b.md'"
    head = harness.page_header("Title", meta, "About.")
    assert head.startswith("# Title\n\n*Written by `python benchmarks/sim_to_real.py")
    assert f"Versions: python {meta['versions']['python']}" in head and "usable CPUs" in head


def test_a_page_and_its_data_are_written_together(tmp_path):
    page = tmp_path / "sub" / "p.md"
    harness.write_page(page, "# p\n", {"meta": {}, "x": 1})
    assert page.read_text() == "# p\n" and json.loads((tmp_path / "sub" / "p.json").read_text()) == {"meta": {}, "x": 1}
    assert sorted(p.name for p in (tmp_path / "sub").iterdir()) == ["p.json", "p.md"]
