"""The ``ship-gym`` command as a user meets it: bad input is one line and exit status 2 and
overwrites nothing; --help is light; training writes where the user is, never into the package."""

from __future__ import annotations

import io
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from tqdm import tqdm

from ship_gym.cli import main

SENTINEL = "an earlier run's table\n"


def run(capsys, argv, out: list | None = None) -> tuple[int, list[str]]:
    """Exit status and stderr lines of ``ship-gym argv`` (argparse's exits included); stdout
    appended to ``out``."""
    try:
        status = main(argv)
    except SystemExit as exc:
        status = exc.code
    captured = capsys.readouterr()
    if out is not None:
        out.append(captured.out)
    return status, captured.err.strip().splitlines()


@pytest.fixture
def earlier_results(tmp_path):
    out = tmp_path / "results"
    out.mkdir()
    (out / "leaderboard.md").write_text(SENTINEL)
    return out


@pytest.mark.parametrize("args, says", [
    (["--episodes", "0"], "--episodes: 0 is outside"),
    (["--episodes", "-5"], "--episodes: -5 is outside"),
    (["--episodes", "many"], "'many' is not an integer"),
    (["--seed", "-1"], "--seed: -1 is outside"),
    (["--entrant-timeout", "0"], "not a positive number of seconds"),
    (["--ids", "NoShip-v0"], "unknown env id"),
    (["--jobs", "0"], "--jobs: 0 is outside"),
    (["--jobs", "2", "--backend", "ray"], "--jobs is for the local backend"),
])
def test_leaderboard_bad_input_is_one_line_and_overwrites_nothing(capsys, earlier_results, args, says):
    status, err = run(capsys, ["leaderboard", "--out", str(earlier_results), "--no-figures", "--no-progress", *args])
    assert status == 2 and len(err) == 1 and says in err[0], err
    assert (earlier_results / "leaderboard.md").read_text() == SENTINEL


@pytest.mark.slow
def test_leaderboard_in_worker_processes_writes_the_one_process_tables(capsys, tmp_path):
    """--jobs 2 (runs in two worker processes, a sealed user entrant among them) gives the rows of
    --jobs 1 (every run in this process), bit for bit but for the timing columns, on one public seed."""
    import agents

    mine = f"mine={agents.CHECKPOINT_DIR / 'gru-ShipEstimate-v0'}"
    common = ["leaderboard", "--ids", "ShipEstimate-v0", "ShipPredictRandomSea-v0", "--episodes", "6",
              "--entrant", mine, "--no-figures", "--no-progress", "--seed", "10000000"]
    tables = []
    for jobs in ("1", "2"):
        status, _ = run(capsys, common + ["--jobs", jobs, "--out", str(tmp_path / jobs)])
        assert status == 0
        rows = json.loads((tmp_path / jobs / "leaderboard.json").read_text())["rows"]
        tables.append([{k: v for k, v in r.items() if k not in ("seconds", "steps_per_second")} for r in rows])
    assert tables[0] == tables[1] and len(tables[0]) > 20 and not any(r["error"] for r in tables[0])
    assert any(r["entrant"] == "mine" and r["kind"] == "user" for r in tables[0])


@pytest.mark.parametrize("quick", [False, True])
@pytest.mark.slow
def test_leaderboard_figures_drawn_after_the_runs(capsys, tmp_path, quick):
    """The chart is the one drawn from the written table. The seed's Figs. 1-3 of
    ShipEstimate-v0 come with the leaderboard, not with --quick (ship-gym plot draws them)."""
    from PIL import Image

    from ship_gym.arena.figures import leaderboard_chart

    status, _ = run(capsys, ["leaderboard", "--ids", "ShipEstimate-v0", "BuoyEstimate-v0", "ShipEstimateIrregular-v0",
                             "--episodes", "3", "--jobs", "2", "--no-progress", "--out", str(tmp_path)]
                    + (["--quick"] if quick else []))
    assert status == 0
    written = sorted(os.listdir(tmp_path))
    seed_figures = [f for f in written if f.startswith("fig")]
    assert seed_figures == ([] if quick else ["fig1_ShipEstimate_neural.png", "fig2_ShipEstimate_kalman.png",
                                              "fig3_normalized_error.png"])
    assert {"leaderboard_mse.png", "index.html", "leaderboard.json"} <= set(written)
    rows = json.loads((tmp_path / "leaderboard.json").read_text())["rows"]
    at_once = leaderboard_chart(rows, str(tmp_path / "at_once.png"))
    assert np.array_equal(np.asarray(Image.open(at_once)), np.asarray(Image.open(tmp_path / "leaderboard_mse.png")))
    page = (tmp_path / "index.html").read_text()
    assert "leaderboard_mse.png" in page and ("fig1_" in page) != quick


def test_every_runner_carries_a_failure_back_as_the_same_error_row():
    """A run in a worker process answers what the same run in this process answers: the result,
    bit for bit but for its throughput, or the failure as the same error text."""
    from ship_gym.arena.entrants import Entrant, _MakeBaseline, resolve_entrant
    from ship_gym.arena.runs import InProcess, ProcessPool, Run
    from ship_gym.io import json_value
    from ship_gym.task import task_of

    task = task_of("ShipPredict-v0")
    runs = [Run(task, resolve_entrant("measurement")), Run(task, Entrant("missing", "baseline", _MakeBaseline("none")))]
    answers = []
    for runner in (InProcess(), ProcessPool(2)):
        try:
            answers.append(list(runner.outcomes(runs, 3, 7, keep_trace=False)))
        finally:
            runner.close()
    (ran, failed), (ran_there, failed_there) = answers
    assert failed.result is None and failed.error and failed.error == failed_there.error
    assert not ran.error and not ran_there.error
    summary = lambda r: json_value({k: v for k, v in r.summary().items() if k != "steps_per_second"})  # noqa: E731
    assert summary(ran.result) == summary(ran_there.result)
    assert np.array_equal(ran.result.per_step_mse, ran_there.result.per_step_mse)


def test_leaderboard_out_is_checked_before_the_run(capsys, tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    for out, says in [(a_file, "is a file, not a directory"), (a_file / "sub", "is a file, not a directory"),
                      (Path("/proc/ship-gym-results"), "cannot write in /proc")]:
        status, err = run(capsys, ["leaderboard", "--ids", "ShipEstimate-v0", "--out", str(out), "--no-progress"])
        assert status == 2 and len(err) == 1 and says in err[0], err
    assert a_file.read_text() == "x"


def test_evaluate_bad_seed_and_strict_json(capsys):
    status, err = run(capsys, ["evaluate", "measurement", "--env", "ShipEstimate-v0", "--seed", "-1"])
    assert status == 2 and len(err) == 1 and "--seed" in err[0]
    out = []
    status, _ = run(capsys, ["evaluate", "measurement", "--env", "ShipPredict-v0", "--episodes", "2", "--json", "--no-oracle"], out)
    assert status == 0
    (text,) = out

    def no_constants(name):
        raise AssertionError(f"not strict JSON: {name}")

    summary = json.loads(text, parse_constant=no_constants)
    assert summary["velocity_mse_db"] is None  # a Predict id scores no velocity: null, not NaN


def test_plot_without_a_leaderboard_says_so_and_creates_nothing(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for argv in (["plot"], ["plot", "--out", str(tmp_path / "no" / "such" / "dir")]):
        status, err = run(capsys, argv)
        assert status == 2 and len(err) == 1 and "no leaderboard at" in err[0], err
    assert list(tmp_path.iterdir()) == []


HEAVY = ("torch", "matplotlib", "scipy", "capytaine", "stable_baselines3", "filterpy")


def heavy_modules_after(code: str, heavy=HEAVY) -> list[str]:
    """The modules of ``heavy`` that a fresh interpreter has imported after running ``code``."""
    code += f"\nimport sys\nprint('HEAVY', ','.join(m for m in {tuple(heavy)!r} if m in sys.modules))\n"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return [m for m in proc.stdout.strip().splitlines()[-1].removeprefix("HEAVY").strip().split(",") if m]


def test_help_imports_no_heavy_module():
    code = ("from ship_gym.cli import main\n"
            "for argv in (['--help'], ['leaderboard', '--help'], ['evaluate', '--help'], ['train', '--help'],"
            " ['plot', '--help'], ['buoy', 'analyze', '--help']):\n"
            "    try:\n        main(argv)\n    except SystemExit as exc:\n        assert exc.code == 0, argv\n")
    assert heavy_modules_after(code) == []


def test_the_leaderboard_plan_imports_no_torch():
    """The leaderboard's own process reads the shipped checkpoints' configs, not their networks:
    with workers (``--jobs``), torch is imported where the networks run (a worker process)."""
    code = ("from ship_gym.arena.entrants import default_entrants\n"
            "from ship_gym.arena.leaderboard import default_ids, plan\n"
            "runs = plan(list(default_ids(recorded=False)), default_entrants())\n"
            "assert any(e.kind == 'agent' for _, e in runs)\n")
    assert heavy_modules_after(code, ("torch",)) == []


TINY = ["--max-seconds", "2", "--val-episodes", "4", "--paper-pairs", "20", "--paper-max-passes", "20", "--no-progress"]


@pytest.mark.slow
def test_train_writes_to_the_working_directory_and_never_overwrites(capsys, tmp_path, monkeypatch):
    import agents

    monkeypatch.chdir(tmp_path)
    shipped = {p: p.stat().st_mtime_ns for p in agents.CHECKPOINT_DIR.iterdir()}
    status, err = run(capsys, ["train", "paper-rmlp", "ShipEstimate-v0", *TINY])
    assert status == 0, err
    pt, js = tmp_path / "checkpoints" / "paper-rmlp-ShipEstimate-v0.pt", tmp_path / "checkpoints" / "paper-rmlp-ShipEstimate-v0.json"
    assert pt.is_file() and js.is_file()
    before = pt.read_bytes()
    status, err = run(capsys, ["train", "paper-rmlp", "ShipEstimate-v0", *TINY])
    assert status == 2 and len(err) == 1 and "exists; pass --force" in err[0], err
    assert pt.read_bytes() == before
    status, err = run(capsys, ["train", "paper-rmlp", "ShipEstimate-v0", "--seed", "1", "--force", *TINY])
    assert status == 0 and pt.read_bytes() != before
    # the same stem for --save and --entrant, a dotted stem included
    status, err = run(capsys, ["train", "paper-rmlp", "ShipEstimate-v0", "--save", "runs/net.best", *TINY])
    assert status == 0 and (tmp_path / "runs" / "net.best.pt").is_file() and (tmp_path / "runs" / "net.best.json").is_file()
    out = []
    status, _ = run(capsys, ["evaluate", "mine=runs/net.best", "--env", "ShipEstimate-v0", "--episodes", "2", "--no-oracle"], out)
    assert status == 0 and "mine" in out[0]
    # never into the installed package, not even by asking
    for stem in (str(agents.CHECKPOINT_DIR / "paper-rmlp-ShipEstimate-v0"), str(Path(agents.__file__).parent / "x")):
        status, err = run(capsys, ["train", "paper-rmlp", "ShipEstimate-v0", "--save", stem, "--force", *TINY])
        assert status == 2 and "refusing to write into the installed package" in err[-1], err
    assert {p: p.stat().st_mtime_ns for p in agents.CHECKPOINT_DIR.iterdir()} == shipped


@pytest.mark.parametrize("flag, value", [("--hidden", "100000000"), ("--train-episodes", "0"), ("--layers", "64")])
def test_train_sizes_are_bounded(capsys, tmp_path, monkeypatch, flag, value):
    monkeypatch.chdir(tmp_path)
    status, err = run(capsys, ["train", "gru", "ShipEstimate-v0", flag, value, "--no-progress"])
    assert status == 2 and len(err) == 1 and flag[2:].replace("-", "_") in err[0], err
    assert not (tmp_path / "checkpoints").exists()


def test_training_bar_counts_the_binding_budget():
    from agents.training import _BudgetBar

    bar = _BudgetBar(tqdm(total=100_000, file=io.StringIO()), max_iters=100_000, max_seconds=60.0)
    bar.update(10, 0.001)  # 10 batches in 1 ms: the iterations bind
    assert (bar.bar.total, bar.bar.n, bar.bar.unit) == (100_000, 10, "it")
    bar.update(243, 55.0)  # at this rate 100 000 batches take hours: the 60 s budget binds
    assert (bar.bar.total, bar.bar.n, bar.bar.unit) == (60.0, 55.0, "s")
    bar.update(250, 61.0)
    assert bar.bar.n == 60.0


def test_markdown_rows_are_one_line_and_json_keeps_infinities_apart(tmp_path):
    from ship_gym.arena.leaderboard import to_markdown, write_outputs

    rows = [{"env_id": "ShipEstimate-v0", "entrant": "a|b", "kind": "user", "error": "Boom: line one\nline | two"},
            {"env_id": "ShipEstimate-v0", "entrant": "big", "kind": "user", "error": "", "position_mse_db": float("inf"),
             "gap_db": float("-inf"), "velocity_mse_db": float("nan")}]
    table = to_markdown(rows).splitlines()
    assert len(table) == 4
    assert "a\\|b" in table[3] and "Boom: line one line \\| two" in table[3]
    cells = [len(re.split(r"(?<!\\)\|", line)) for line in table]
    assert cells == [cells[0]] * len(table)  # no row gained a column from an unescaped "|"
    write_outputs(rows, str(tmp_path), {})
    body = json.loads((tmp_path / "leaderboard.json").read_text())
    big = next(r for r in body["rows"] if r["entrant"] == "big")
    assert (big["position_mse_db"], big["gap_db"], big["velocity_mse_db"]) == ("inf", "-inf", None)


def test_data_episodes_are_the_envs_own_and_refuse_evaluation_seeds():
    import gymnasium as gym

    from ship_gym.data import episodes
    from ship_gym.task import EVAL_SEED

    z, states, seas = episodes("ShipPredictRandomSea-v0", 3, seed=5)
    assert z.shape == (3, 201, 1) and z.dtype == np.float32 and states.shape == (3, 201, 2) and seas.shape[0] == 3
    venv = gym.make_vec("ShipPredictRandomSea-v0", num_envs=3, vectorization_mode="vector_entry_point")
    obs, info = venv.reset(seed=5)
    np.testing.assert_array_equal(z[:, 0], obs)
    np.testing.assert_array_equal(states[:, 0], info["state"])
    for _ in range(7):
        obs, _, _, _, info = venv.step(np.zeros((3, 1), dtype=np.float32))
    np.testing.assert_array_equal(z[:, 7], obs)
    np.testing.assert_array_equal(states[:, 7], info["state"])
    venv.close()
    z2, _, _ = episodes("ShipPredictRandomSea-v0", 3, seed=5)
    np.testing.assert_array_equal(z, z2)
    for seed in (EVAL_SEED, EVAL_SEED + 5, -1, 1.5, True):
        with pytest.raises(ValueError, match="seed must be an integer in"):
            episodes("ShipEstimate-v0", 2, seed=seed)
    with pytest.raises(ValueError, match="unknown env id"):
        episodes("NoShip-v0", 2, seed=0)


@pytest.mark.parametrize("bug", [ValueError("bug"), KeyError("bug")])
def test_a_bug_stays_a_traceback_and_only_bad_input_is_one_line(capsys, tmp_path, monkeypatch, bug):
    import ship_gym.arena.pages

    status, err = run(capsys, ["report", str(tmp_path / "none"), "--docs", str(tmp_path / "docs")])
    assert status == 2 and len(err) == 1 and err[0].startswith("ship-gym: error: no leaderboard at"), err

    def broken(*args, **kwargs):
        raise bug

    monkeypatch.setattr(ship_gym.arena.pages, "write_pages", broken)
    with pytest.raises(type(bug), match="bug") as caught:
        main(["report", str(tmp_path / "none"), "--docs", str(tmp_path / "docs")])
    assert caught.value is bug


@pytest.mark.parametrize("bug", [ValueError("bug"), KeyError("bug")])
def test_a_bug_in_the_buoy_analysis_stays_a_traceback(capsys, tmp_path, monkeypatch, bug):
    import ship_gym.buoy.analysis
    from ship_gym.buoy.cli import main as buoy_main

    argv = ["analyze", "--preset", "spar-10m", "--hs", "2", "--tp", "8", "--no-plots", "--out", str(tmp_path)]
    assert buoy_main(argv[:3] + ["--duration", "-1"] + argv[3:]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "ship-gym buoy analyze: error: --duration must lie in (0, 1000] hours, got -1"]

    def broken(*args, **kwargs):
        raise bug

    monkeypatch.setattr(ship_gym.buoy.analysis, "analyze", broken)
    with pytest.raises(type(bug), match="bug"):
        buoy_main(argv)
