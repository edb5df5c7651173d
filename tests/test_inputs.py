"""The bad inputs a new user still hit: each one a one-line message (exit status 2 for the
command) naming the problem, before anything is written; the inputs handled well stay as they were."""

from __future__ import annotations

import json
import os
import re

import gymnasium as gym
import numpy as np
import pytest

import ship_gym  # noqa: F401  (registers the ids)
from ship_gym.cli import main

SENTINEL = "an earlier run's table\n"


def run(capsys, argv) -> tuple[int, list[str], str]:
    """Exit status, stderr lines and stdout of ``ship-gym argv``."""
    try:
        status = main(argv)
    except SystemExit as exc:
        status = exc.code
    captured = capsys.readouterr()
    return status, captured.err.strip().splitlines(), captured.out


@pytest.fixture
def earlier(tmp_path):
    out = tmp_path / "results"
    out.mkdir()
    (out / "leaderboard.md").write_text(SENTINEL)
    return out


def _untouched(out) -> bool:
    return sorted(os.listdir(out)) == ["leaderboard.md"] and (out / "leaderboard.md").read_text() == SENTINEL


# ------------------------------------------------------------------------------- output paths

def test_out_a_dangling_symlink_is_refused_before_the_run(capsys, tmp_path):
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "missing")
    status, err, _ = run(capsys, ["leaderboard", "--ids", "ShipEstimate-v0", "--episodes", "2", "--out", str(link),
                                  "--no-figures", "--no-progress"])
    assert status == 2 and len(err) == 1, err
    assert err[0] == f"ship-gym: error: --out {link}: {link} is a symbolic link to {tmp_path / 'missing'}, which does not exist"
    assert not (tmp_path / "missing").exists() and link.is_symlink()
    status, err, _ = run(capsys, ["leaderboard", "--ids", "ShipEstimate-v0", "--out", str(link / "sub"), "--no-figures"])
    assert status == 2 and len(err) == 1 and "is a symbolic link to" in err[0], err


def test_out_empty_is_refused(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    status, err, _ = run(capsys, ["leaderboard", "--ids", "ShipEstimate-v0", "--out", "", "--no-figures"])
    assert status == 2 and err == ["ship-gym: error: --out '' is empty: name a directory (e.g. --out results)"]
    assert os.listdir(tmp_path) == []


# ------------------------------------------------------------------------------------ duplicates

def test_duplicate_ids_are_refused(capsys, earlier):
    status, err, _ = run(capsys, ["leaderboard", "--ids", "ShipEstimate-v0", "ShipPredict-v0", "ShipEstimate-v0",
                                  "--out", str(earlier), "--no-figures", "--no-progress"])
    assert status == 2 and err == ["ship-gym: error: --ids names ShipEstimate-v0 more than once"]
    assert _untouched(earlier)


# ------------------------------------------------------------------------------------ horizons

@pytest.mark.parametrize("env_id, horizon", [("ShipPredict-v0", 100.0), ("ShipPredict-v0", 1e9),
                                             ("ShipPredictRandomSea-v0", 150.0), ("BuoyPredict-v0", 300.0),
                                             ("BuoyPredict-v0", 1e9)])
def test_a_horizon_at_or_beyond_the_episode_is_refused(env_id, horizon):
    # 200 steps of 0.5 s for a ship (the reward would always be 0; 1e9 s was a MemoryError), 600 for a buoy
    for make in (lambda: gym.make(env_id, horizon=horizon), lambda: gym.make_vec(env_id, num_envs=2, horizon=horizon)):
        with pytest.raises(ValueError, match=r"prediction horizon .* s is at or beyond the episode .*no prediction "
                                             r"would ever be paid"):
            make()


def test_a_horizon_below_the_episode_still_runs():
    env = gym.make("ShipPredict-v0", horizon=99.5)
    assert env.unwrapped.horizon_steps == 199
    with pytest.raises(ValueError, match=r"horizon 5.0 s is at or beyond the episode \(10 steps"):
        gym.make_vec("ShipPredict-v0", num_envs=2, max_episode_steps=10, horizon=5.0)
    assert gym.make_vec("ShipPredict-v0", num_envs=2, max_episode_steps=10, horizon=4.5).horizon_steps == 9


# ------------------------------------------------------------------------- argument names, dt

@pytest.mark.parametrize("env_id", ["ShipEstimate-v0", "ShipPredictRandomSea-v0", "ShipEstimateIrregular-v0",
                                    "BuoyEstimate-v0", "BuoyPredict-v0"])
def test_an_unknown_argument_name_is_a_type_error_in_pythons_wording_with_the_valid_names(env_id):
    for make in (lambda **kw: gym.make(env_id, **kw), lambda **kw: gym.make_vec(env_id, num_envs=2, **kw)):
        with pytest.raises(TypeError, match=r"__init__\(\) got an unexpected keyword argument 'frameskip'; "
                                            r"the valid arguments are: .*render_mode.*dt") as info:
            make(frameskip=4)
        assert "\n" not in str(info.value)
        with pytest.raises(TypeError, match="unexpected keyword argument 'R'"):
            make(R=0.1)
        with pytest.raises(ValueError, match="dt must be a real number"):  # a bad value stays a ValueError
            make(dt="0.5")


def test_the_ship_valid_names_are_the_ids_own():
    with pytest.raises(TypeError) as info:
        gym.make_vec("ShipPredict-v0", num_envs=2, R=0.1)
    names = str(info.value).split("valid arguments are: ")[1].split(", ")
    assert names[:5] == ["num_envs", "sea", "horizon", "max_episode_steps", "render_mode"]
    assert "measurement_noise" in names and "R" not in names
    with pytest.raises(ValueError, match="an Estimate id .* no prediction horizon"):  # as before
        gym.make("ShipEstimate-v0", horizon=2.0)


def test_every_native_vector_env_declares_its_autoreset_mode():
    from gymnasium.vector import AutoresetMode

    for env_id in ("ShipEstimate-v0", "ShipPredictRandomSea-v0", "BuoyEstimate-v0", "BuoyPredict-v0"):
        venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
        assert venv.autoreset_mode == venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP


def test_a_sample_period_too_large_says_so_with_the_bound():
    for make in (lambda: gym.make("ShipEstimate-v0", dt=1e6), lambda: gym.make_vec("ShipPredict-v0", num_envs=2, dt=1e6)):
        with pytest.raises(ValueError, match=r"sample period dt = 1e\+06 s is too large.*unstable from "
                                             r"dt = pi / max\(sqrt\(c/a\), b/a\) = 5.24 s"):
            make()
    assert gym.make("ShipEstimate-v0", dt=5.0).unwrapped.base_model.dt == 5.0


# ------------------------------------------------------------------------- checkpoint metadata

def _checkpoint(tmp_path, **net_kwargs):
    """A copy of the shipped GRU of ShipEstimate-v0 with ``net_kwargs`` changed; its ``.pt`` path."""
    import shutil

    import agents

    src = agents.CHECKPOINT_DIR / "gru-ShipEstimate-v0"
    shutil.copy(src.with_suffix(".pt"), tmp_path / "mine.pt")
    meta = json.loads(src.with_suffix(".json").read_text())
    meta["net_kwargs"].update(net_kwargs)
    (tmp_path / "mine.json").write_text(json.dumps(meta))
    return tmp_path / "mine.pt"


@pytest.mark.parametrize("change, problem", [
    ({"dt": "64"}, "net_kwargs.dt must be the sample period of ShipEstimate-v0 (0.5 s), got '64'"),
    ({"dt": 0.25}, "net_kwargs.dt must be the sample period of ShipEstimate-v0 (0.5 s), got 0.25"),
    ({"hidden": 64.0}, "net_kwargs.hidden must be an integer in [1, 4096], got 64.0"),
    ({"hidden": [64]}, "net_kwargs.hidden must be an integer, got [64]"),
    ({"layers": True}, "net_kwargs.layers must be an integer in [1, 16], got True"),
    ({"z_scale": "1"}, "net_kwargs.z_scale must be a finite number > 0, got '1'"),
    ({"y_scale": [1.0]}, "net_kwargs.y_scale must be a list of 2 finite numbers > 0, got [1.0]"),
    ({"w_max": float("nan")}, "net_kwargs.w_max must be a finite number > 0, got nan"),
    ({"taps": 5}, "net_kwargs.taps is not an argument of gru (it takes z_scale, y_scale, hidden, layers, n_time, "
                  "w_max, dt, lead_steps)"),
])
def test_checkpoint_metadata_is_checked_by_type_and_range(capsys, tmp_path, earlier, change, problem):
    from agents.checkpoints import load_checkpoint

    pt = _checkpoint(tmp_path, **change)
    message = f"checkpoint config {pt.with_suffix('.json')}: {problem}"
    with pytest.raises(ValueError) as info:
        load_checkpoint(pt)
    assert str(info.value) == message
    status, err, _ = run(capsys, ["leaderboard", "--ids", "ShipEstimate-v0", "--entrant", f"me={pt}", "--episodes", "2",
                                  "--out", str(earlier), "--no-figures", "--no-progress"])
    assert status == 2 and err == [f"ship-gym: error: {message}"]
    assert _untouched(earlier)


def test_checkpoint_metadata_of_other_fields_is_checked(tmp_path):
    from agents.checkpoints import read_config

    pt = _checkpoint(tmp_path)
    js = pt.with_suffix(".json")
    meta = json.loads(js.read_text())
    for key, value, problem in [("out_dim", 2.0, "out_dim 2.0 is not the action size of ShipEstimate-v0 (2)"),
                                ("version", 1.0, "has format 'ship-gym-agent' v1.0, expected 'ship-gym-agent' v1"),
                                ("weights_sha256", 5, "weights_sha256 must be 64 lowercase hexadecimal digits, got 5"),
                                ("history", {}, "history must be a JSON array, got {}"),
                                ("seed", 10_000_000, "seed must be a training seed, an integer in [0, 800), got 10000000")]:
        js.write_text(json.dumps({**meta, key: value}))
        with pytest.raises(ValueError, match=re.escape(problem)):
            read_config(pt)


def test_a_checkpoint_json_nested_too_deeply_is_one_line(capsys, tmp_path):
    pt = _checkpoint(tmp_path)
    pt.with_suffix(".json").write_text("[" * 200_000 + "]" * 200_000)
    status, err, _ = run(capsys, ["evaluate", str(pt), "--env", "ShipEstimate-v0", "--episodes", "2"])
    assert status == 2 and err == [f"ship-gym: error: checkpoint config {pt.with_suffix('.json')} is not a "
                                   "checkpoint config: its JSON is nested too deeply"]


# ------------------------------------------------------------------------------- user entrants

USER_MODULE = '''
import numpy as np


class Answers:
    """Answers ``value`` (of ``dtype``) in the task's action shape."""

    def __init__(self, value, dtype):
        self.value, self.dtype = value, dtype

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.full((len(observation), 2), self.value, self.dtype), state


complex_answer = Answers(1 + 1j, complex)
bool_answer = Answers(True, bool)
huge = Answers(1e39, float)
one_id = Answers(0.0, float)
one_id.env_ids = "ShipEstimate-v0"
no_id = Answers(0.0, float)
no_id.env_ids = []
'''


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "my_entrants.py").write_text(USER_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    return "my_entrants"


def _leaderboard(capsys, out, *entrants):
    # unsandboxed: these are checks of the input, the same with and without the sandbox
    return run(capsys, ["leaderboard", "--ids", "ShipEstimate-v0", "--episodes", "2", "--out", str(out),
                        "--no-figures", "--no-progress", "--unsandboxed"] + [a for e in entrants for a in ("--entrant", e)])


def test_an_entrant_that_cannot_load_is_refused_before_anything_runs(capsys, tmp_path, earlier, user_module):
    (tmp_path / "nopt.json").write_text(
        (__import__("agents").CHECKPOINT_DIR / "gru-ShipEstimate-v0.json").read_text())
    for spec, message in [
        ("m=nonexistent_mod:make", "--entrant m=nonexistent_mod:make cannot load: ValueError: cannot import "
                                   "'nonexistent_mod' for entrant 'nonexistent_mod:make': No module named 'nonexistent_mod'"),
        (f"{user_module}:nothing", f"--entrant {user_module}:nothing cannot load: ValueError: {user_module} has no "
                                   "attribute 'nothing'"),
        (f"={user_module}:huge", f"--entrant ={user_module}:huge has an empty LABEL before '=': name it "
                                 f"LABEL={user_module}:huge, or drop the '='"),
        ("m=nopt.pt", f"checkpoint weights {tmp_path / 'nopt.pt'} do not exist"),
        ("", "--entrant '' is empty: name a baseline, a shipped agent, [LABEL=]module:attribute or "
             "[LABEL=]path/to/checkpoint.pt"),
        (f"{user_module}:no_id", f"--entrant {user_module}:no_id declares env_ids empty: it runs on no id"),
    ]:
        status, err, out = _leaderboard(capsys, earlier, f"{user_module}:one_id", spec)
        assert (status, err, out) == (2, [f"ship-gym: error: {message}"], ""), spec
        assert _untouched(earlier)
    status, err, _ = run(capsys, ["evaluate", "", "--env", "ShipEstimate-v0", "--episodes", "2"])
    assert status == 2 and err == ["ship-gym: error: the entrant '' is empty: name a baseline, a shipped agent, "
                                   "[LABEL=]module:attribute or [LABEL=]path/to/checkpoint.pt"]


def test_two_entrants_of_one_label_are_refused(capsys, earlier, user_module):
    status, err, _ = _leaderboard(capsys, earlier, f"a={user_module}:huge", f"a={user_module}:one_id")
    assert status == 2 and err == ["ship-gym: error: two entrants are named 'a': give each --entrant its own LABEL="]
    assert _untouched(earlier)


def test_env_ids_of_one_string_is_one_id(user_module):
    from ship_gym.arena.entrants import ORACLE, resolve_entrant
    from ship_gym.arena.leaderboard import run_leaderboard

    said = []
    rows = run_leaderboard(ids=["ShipEstimate-v0", "ShipPredict-v0"], entrants=[resolve_entrant(ORACLE)],
                           extra=[f"{user_module}:one_id"], episodes=2, progress=False, log=said.append, sandboxed=False)
    assert [(r["env_id"], r["entrant"], r["error"]) for r in rows if r["entrant"] != ORACLE] == [
        ("ShipEstimate-v0", f"{user_module}:one_id", "")]
    assert [line for line in said if "does not run" in line] == [
        f"ship-gym: {user_module}:one_id does not run on ShipPredict-v0: it runs on ShipEstimate-v0"]


@pytest.mark.parametrize("name, dtype", [("complex_answer", "complex128"), ("bool_answer", "bool")])
def test_the_sealed_channel_refuses_the_actions_the_env_refuses(capsys, user_module, name, dtype):
    env = gym.make("ShipEstimate-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=f"action must be real numbers .*got dtype {dtype}"):  # the env's rule
        env.step(np.ones(2, dtype))
    status, err, out = run(capsys, ["evaluate", f"{user_module}:{name}", "--env", "ShipEstimate-v0", "--episodes", "1",
                                    "--unsandboxed"])
    assert (status, out) == (2, "") and err[-1] == (
        f"ship-gym: error: ValueError: action must be real numbers (a float or integer array), got dtype {dtype}")
    assert not any("error" in line for line in err[:-1])  # the secret seed's notice before it


def test_evaluate_prints_what_the_tables_print(capsys, user_module):
    status, err, out = run(capsys, ["evaluate", f"{user_module}:huge", "--env", "ShipEstimate-v0", "--episodes", "2",
                                    "--seed", "10000000", "--unsandboxed"])
    assert status == 0
    lines = dict(line.split("  ", 1) for line in out.strip().splitlines())
    lines = {k.strip(): v.strip() for k, v in lines.items()}
    assert lines == {"id": "ShipEstimate-v0", "episodes": "2", "seed": "10000000", "entrant": f"{user_module}:huge",
                     "privileged": "no", "position MSE (dB)": "780.00 ± 0.00", "velocity MSE (dB)": "780.00 ± 0.00",
                     "gap to oracle (dB)": lines["gap to oracle (dB)"], "mean episode reward": "-2.00e+80",
                     "estimator env-steps/s": lines["estimator env-steps/s"]}
    assert re.fullmatch(r"\+792\.\d\d ± 0\.\d\d", lines["gap to oracle (dB)"])
    assert re.fullmatch(r"[\d,]+", lines["estimator env-steps/s"])
    status, err, out = run(capsys, ["evaluate", f"{user_module}:huge", "--env", "ShipEstimate-v0", "--episodes", "1",
                                    "--json", "--no-oracle", "--unsandboxed"])
    body = json.loads(out)
    assert status == 0 and body["mean_reward"] == pytest.approx(-2e80) and body["gap_db"] is None


# ------------------------------------------------------------------------------------------- plot

@pytest.mark.parametrize("body, problem", [
    ({"rows": 5}, "rows is int, not a list"),
    ({"rows": [5]}, "row 0 is int, not an object"),
    ({"rows": [{"env_id": "Nope-v0", "entrant": "x"}]}, "row 0 has env_id 'Nope-v0', not a ship-gym id"),
    ({"rows": [], "meta": {"episodes": "100"}}, "meta.episodes is '100', not an integer >= 1"),
    ({"rows": [], "meta": {"seed": None}}, "meta.seed is None, not an integer >= 0"),
    ([1], "it is not a JSON object with rows"),
])
def test_plot_of_a_malformed_leaderboard_is_one_line(capsys, tmp_path, body, problem):
    path = tmp_path / "leaderboard.json"
    path.write_text(json.dumps(body))
    status, err, _ = run(capsys, ["plot", "--out", str(tmp_path)])
    assert status == 2 and err == [f"ship-gym: error: {path} is not a ship-gym leaderboard: {problem}"]
    assert os.listdir(tmp_path) == ["leaderboard.json"]


# ------------------------------------------------------------------------------------------ train

def _train(capsys, *argv):
    return run(capsys, ["train", "gru", "ShipEstimate-v0", "--max-seconds", "0.1", "--no-progress", *argv])


def test_train_save_refuses_a_directory_and_what_is_not_a_regular_path(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "adir").mkdir()
    (tmp_path / "link.pt").symlink_to(os.devnull)
    for save, message in [("adir/", "--save adir/ names a directory: name a checkpoint stem in it, e.g. adir/ARCH-ENV_ID"),
                          ("adir", "--save adir names a directory: name a checkpoint stem in it, e.g. adir/ARCH-ENV_ID"),
                          ("new/", "--save new/ names a directory: name a checkpoint stem in it, e.g. new/ARCH-ENV_ID"),
                          (os.devnull, f"--save {os.devnull}: {os.devnull} is not a regular file (a device, pipe or socket)"),
                          ("link", "--save link: link.pt is not a regular file (a device, pipe or socket)")]:
        status, err, out = _train(capsys, "--save", save)
        assert (status, err, out) == (2, [f"ship-gym train: error: {message}"], ""), save
    assert sorted(os.listdir(tmp_path)) == ["adir", "link.pt"] and os.listdir(tmp_path / "adir") == []
    assert not os.path.exists(os.devnull + ".pt") and not os.path.exists(os.devnull + ".json")


def test_train_of_a_seed_network_on_the_wrong_kind_of_id_prints_no_start_line(capsys):
    for arch, env_id, message in [("paper-tdl", "ShipEstimate-v0", "paper-tdl is the seed's predictor (Simulation II): "
                                                                   "train it on a Predict id"),
                                  ("paper-rmlp", "ShipPredict-v0", "paper-rmlp is the seed's state estimator "
                                                                   "(Simulation I): train it on an Estimate id")]:
        status, err, out = run(capsys, ["train", arch, env_id, "--save", "none"])
        assert (status, err, out) == (2, [f"ship-gym train: error: {message}"], "")


def test_train_help_states_each_default_once(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default 0.005 rmlp / 0.001 tdl) --paper-momentum" in text and "(default None)" not in text
    assert "e.g. bayes (default: none)" in text and "(default 150)" in text


# ------------------------------------------------------------------------------------------- buoy

def test_buoy_analyze_checks_out_before_computing(capsys, tmp_path, monkeypatch):
    import ship_gym.buoy.analysis

    def no_analysis(*args, **kwargs):
        raise AssertionError("analyzed before --out was checked")

    monkeypatch.setattr(ship_gym.buoy.analysis, "analyze", no_analysis)
    afile = tmp_path / "afile"
    afile.write_text(SENTINEL)
    status, err, out = run(capsys, ["buoy", "analyze", "--preset", "spar-10m", "--hs", "2", "--tp", "8",
                                    "--out", str(afile / "sub")])
    assert (status, out) == (2, "") and err == [f"ship-gym buoy analyze: error: --out {afile / 'sub'}: {afile} is a "
                                                "file, not a directory"]
    assert afile.read_text() == SENTINEL


def test_env_ids_empty_says_so_through_the_api(user_module):
    from ship_gym.arena.entrants import ORACLE, resolve_entrant
    from ship_gym.arena.leaderboard import run_leaderboard

    said = []
    rows = run_leaderboard(ids=["ShipEstimate-v0"], entrants=[resolve_entrant(ORACLE)], extra=[f"{user_module}:no_id"],
                           episodes=2, progress=False, log=said.append, sandboxed=False)
    assert [r["entrant"] for r in rows] == [ORACLE]
    assert f"ship-gym: {user_module}:no_id does not run on ShipEstimate-v0: it declares env_ids empty, no id" in said


def test_a_huge_mean_reward_is_written_short_in_the_tables_and_on_the_page():
    from ship_gym.arena.leaderboard import to_markdown
    from ship_gym.arena.report import render_index

    rows = [{"env_id": "ShipEstimate-v0", "entrant": "wild", "kind": "user", "position_mse_db": 780.0,
             "mean_reward": -2e80, "error": ""},
            {"env_id": "ShipEstimate-v0", "entrant": "tame", "kind": "user", "position_mse_db": -12.0,
             "mean_reward": -12.25, "error": ""}]
    table, page = to_markdown(rows), render_index(rows, ".", {}, {})
    assert "| -2.00e+80 |" in table and "| -12.2 |" in table
    assert "\u22122.00e+80" in page and "\u221212.2" in page and "0" * 20 not in table + page


def test_plot_of_a_leaderboard_nested_too_deeply_is_one_line(capsys, tmp_path):
    path = tmp_path / "leaderboard.json"
    path.write_text('{"rows": ' + "[" * 200_000 + "]" * 200_000 + "}")
    status, err, _ = run(capsys, ["plot", "--out", str(tmp_path)])
    assert status == 2 and err == [f"ship-gym: error: {path} is not a ship-gym leaderboard: its JSON is nested too deeply"]
    assert os.listdir(tmp_path) == ["leaderboard.json"]
