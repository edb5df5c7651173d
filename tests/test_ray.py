"""Ray (the optional extra): a sweep on Ray Tune writes its table and best checkpoints and resumes
after an interruption without re-running finished trials; the leaderboard's Ray backend writes the
local backend's tables bit for bit (timing aside), runs split into batches included; the sweep's
TOML is validated field by field; without Ray the Ray options say which extra to install.

One local Ray (2 CPUs) serves the module; the sweeps are tiny (1 s of training per trial)."""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")
pytestmark = pytest.mark.slow  # a Ray cluster per module

import torch  # noqa: E402

import agents  # noqa: E402
from ship_gym.arena.entrants import resolve_entrant  # noqa: E402
from ship_gym.arena.leaderboard import run_leaderboard  # noqa: E402
from ship_gym.arena.ray_backend import splits  # noqa: E402
from ship_gym.arena.sweep import ENDED, load_config, run_sweep  # noqa: E402
from ship_gym.cli import main  # noqa: E402
from ship_gym.io import json_value  # noqa: E402
from ship_gym.task import EVAL_SEED  # noqa: E402

TIMING = ("seconds", "steps_per_second")

TINY = """
[evaluation]
episodes = 20
[train]
env_id = "ShipEstimate-v0"
max_seconds = 1.0
train_episodes = 32
val_episodes = 16
batch_size = 16
eval_every = 5
[grid]
arch = ["gru", "kalmannet"]
hidden = [4, 8]
"""


@pytest.fixture(scope="module")
def local_ray():
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=2, include_dashboard=False, logging_level=logging.WARNING)
    yield
    if started:
        ray.shutdown()


class InterruptOnce(ray.tune.Callback):
    """Ctrl-C as the first trial ends (once: Tune saves its callbacks with the experiment)."""

    def __init__(self, flag: str):
        self.flag = flag

    def on_trial_complete(self, iteration, trials, trial, **info):
        if not os.path.exists(self.flag):
            Path(self.flag).touch()
            os.kill(os.getpid(), signal.SIGINT)


def test_sweep_resumes_after_interruption_then_writes_table_and_best(local_ray, tmp_path):
    config = tmp_path / "tiny.toml"
    config.write_text(TINY)
    out = tmp_path / "out"
    first = run_sweep(str(config), str(out), progress=False, callbacks=[InterruptOnce(str(tmp_path / "flag"))])
    assert first.interrupted and 1 <= first.done < first.trials == 4
    assert not (out / "sweep.md").exists() and not (out / "best").exists()  # nothing half done
    # the trials the saved experiment holds as ended (a trial that ended in the very moment of the
    # interruption may have written its results but be saved as running: it is run again, as it should)
    ended = [t.trial_id for t in ray.tune.ExperimentAnalysis(str(out / "trials")).trials if t.status in ENDED]
    finished = {tid: (out / "trials" / tid / "result.json").read_text() for tid in ended}
    assert len(finished) == first.done and all('"finished": true' in text for text in finished.values())

    with pytest.raises(ValueError, match="--resume"):  # the same --out without --resume
        run_sweep(str(config), str(out), progress=False)
    done = run_sweep(str(config), str(out), resume=True, progress=False)
    assert not done.interrupted and done.trials == 4
    for trial_id, text in finished.items():  # finished trials were not run again
        assert (out / "trials" / trial_id / "result.json").read_text() == text

    rows = done.rows
    assert sorted((r["arch"], r["config"]["hidden"]) for r in rows) == [("gru", 4), ("gru", 8), ("kalmannet", 4),
                                                                        ("kalmannet", 8)]
    assert all(r["status"] == "finished" and not r["error"] for r in rows)
    for r in rows:  # the held-out score with its interval
        lo, hi = r["position_mse_db_ci"]
        assert lo < r["position_mse_db"] < hi and r["gap_db_ci"][0] < r["gap_db"] < r["gap_db_ci"][1]
    md, csv = (out / "sweep.md").read_text(), (out / "sweep.csv").read_text()
    assert md.count("| finished |") == 4 and len(csv.strip().splitlines()) == 5 and "position_mse_db_ci_lo" in csv
    for arch in ("gru", "kalmannet"):
        stem = out / "best" / f"{arch}-ShipEstimate-v0"
        best = min((r for r in rows if r["arch"] == arch), key=lambda r: r["best_val_mse_db"])
        assert best["best"] and sum(r["best"] for r in rows if r["arch"] == arch) == 1
        state = torch.load(f"{stem}.pt", weights_only=True)
        assert all(isinstance(v, torch.Tensor) for v in state.values())
        agent = agents.load_agent(str(stem))
        assert agent.env_id == "ShipEstimate-v0" and agent.config["train_config"]["hidden"] == best["config"]["hidden"]
        assert json.loads(Path(f"{stem}.json").read_text())["metrics"]["val_position_mse_db"] == pytest.approx(
            best["best_val_mse_db"], abs=1e-3)


def _rows(out: Path) -> list[dict]:
    rows = json.loads((out / "leaderboard.json").read_text())["rows"]
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def test_leaderboard_ray_backend_writes_the_local_tables(local_ray, tmp_path):
    mine = f"mine={agents.CHECKPOINT_DIR / 'gru-ShipEstimate-v0'}"  # a user entrant: sealed, in its worker
    common = ["leaderboard", "--ids", "ShipEstimate-v0", "--episodes", "20", "--entrant", mine, "--no-figures",
              "--no-progress", "--seed", "10000000"]  # one public seed for both runs
    assert main(common + ["--out", str(tmp_path / "local")]) == 0
    assert main(common + ["--out", str(tmp_path / "ray"), "--backend", "ray"]) == 0
    local, remote = _rows(tmp_path / "local"), _rows(tmp_path / "ray")
    assert local == remote and any(r["entrant"] == "mine" and r["kind"] == "user" and not r["error"] for r in local)


def test_runs_split_into_batches_give_the_local_numbers(local_ray):
    names = ["kalman-matched", "lainiotis", "measurement"]
    kwargs = {"ids": ["ShipPredictRandomSea-v0"], "episodes": 2100, "seed": EVAL_SEED, "progress": False,
              "log": lambda message: None}
    local = run_leaderboard(entrants=[resolve_entrant(n) for n in names], **kwargs)
    remote = run_leaderboard(entrants=[resolve_entrant(n) for n in names], backend="ray", **kwargs)
    strip = lambda rows: [json_value({k: v for k, v in r.items() if k not in TIMING}) for r in rows]  # noqa: E731  (NaN: None)
    assert strip(local) == strip(remote) and len(local) == 3 and not any(r["error"] for r in local)
    assert splits(resolve_entrant("lainiotis")) and not splits(resolve_entrant("bayes"))


@pytest.mark.parametrize("body, field", [
    ("[grid]\nhidden = [16, 0]", "grid.hidden[1]"),
    ("[train]\nmax-seconds = 3", "train.max-seconds"),
    ("[sweep]\nscheduler = \"hyperband\"", "sweep.scheduler"),
    ("[random]\nlr = {normal = [0, 1]}", "random.lr"),
    ("[train]\nlr = \"fast\"", "train.lr"),
    ("[grid]\narch = [\"paper-tdl\"]\n[train]\nenv_id = \"ShipEstimate-v0\"", "grid.arch x train.env_id"),
    ("[evaluation]\nseed = 3", "evaluation.seed"),
    ("[bogus]\nx = 1", "bogus"),
    ("", "train"),  # an empty file: it named no arch and trained the default for 600 s
    ("[train]\nenv_id = \"ShipEstimate-v0\"", "train"),
])
def test_sweep_config_errors_name_the_field(tmp_path, body, field):
    path = tmp_path / "bad.toml"
    path.write_text(body + "\n")
    with pytest.raises(ValueError) as err:
        load_config(str(path))
    message = str(err.value)
    assert message.startswith(f"{path}: {field}: ") and "\n" not in message


def test_an_empty_sweep_names_what_it_lacks(tmp_path, capsys):
    path = tmp_path / "empty.toml"
    path.write_text("")
    out = tmp_path / "sw"
    out.mkdir()
    (out / "sweep.md").write_text("an earlier sweep\n")
    assert main(["sweep", str(path), "--out", str(out), "--no-progress"]) == 2
    assert capsys.readouterr().err == (f"ship-gym: error: {path}: train: names no arch: set arch in [train], [grid] or "
                                       "[random] (what is trained on what is the search's to say, not a default's)\n")
    assert os.listdir(out) == ["sweep.md"] and (out / "sweep.md").read_text() == "an earlier sweep\n"


def test_a_sweep_asking_more_cpus_than_the_cluster_has_is_refused(local_ray, tmp_path, capsys):
    config = tmp_path / "big.toml"
    config.write_text(TINY + "[sweep]\ncpus_per_trial = 1000\n")
    out = tmp_path / "sw"
    out.mkdir()
    (out / "sweep.md").write_text("an earlier sweep\n")
    assert main(["sweep", str(config), "--out", str(out), "--no-progress"]) == 2
    assert capsys.readouterr().err == (f"ship-gym: error: {config}: sweep.cpus_per_trial: 1000 CPUs per trial is more "
                                       "than the Ray cluster has (2): no trial could start\n")
    assert os.listdir(out) == ["sweep.md"] and (out / "sweep.md").read_text() == "an earlier sweep\n"


def test_without_ray_the_ray_options_name_the_extra(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray fails
    config = tmp_path / "tiny.toml"
    config.write_text(TINY)
    assert main(["leaderboard", "--backend", "ray", "--out", str(tmp_path / "lb"), "--no-figures"]) == 2
    assert capsys.readouterr().err == "ship-gym: error: --backend ray needs Ray: pip install 'ship-gym[ray]'\n"
    assert main(["sweep", str(config), "--out", str(tmp_path / "sw")]) == 2
    assert capsys.readouterr().err == "ship-gym: error: sweep needs Ray: pip install 'ship-gym[ray]'\n"
    assert not (tmp_path / "lb").exists() and not (tmp_path / "sw").exists()


def test_sweep_help_imports_neither_ray_nor_torch():
    code = ("import sys\nfrom ship_gym.cli import main\n"
            "try:\n    main(['sweep', '--help'])\nexcept SystemExit:\n    pass\n"
            "print('HEAVY', sorted(m for m in ('ray', 'torch') if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "HEAVY []" in out
