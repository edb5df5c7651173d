"""``buoy analyze`` command: table, JSON, plots, one-line errors."""

import argparse
import json
import math
import subprocess
import sys

import pytest

from ship_gym.buoy.cli import add_buoy_parser, main


def _strict_json(path):
    """The file's JSON, refusing the NaN / Infinity extensions that json.loads accepts by default."""
    def refuse(name):
        raise ValueError(f"{path.name} contains {name}, which is not JSON")

    return json.loads(path.read_text(), parse_constant=refuse)


def test_parser_plugs_into_a_parent_cli(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="ship-gym")
    add_buoy_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["buoy", "analyze", "--preset", "toroid-2m", "--hs", "2", "--tp", "8", "--out", str(tmp_path)])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "heave   displacement" in out and "MPM" in out
    data = _strict_json(tmp_path / "toroid-2m_analysis.json")
    assert data["amplitudes"]["heave"]["displacement"]["significant"] > 0
    # head seas: sway never moves, its zero-crossing period (0/0) is written as null, not NaN
    assert data["amplitudes"]["sway"]["displacement"]["tz"] is None
    assert (tmp_path / "toroid-2m_rao.png").stat().st_size > 1000
    assert (tmp_path / "toroid-2m_response_spectra.png").stat().st_size > 1000
    # the three outputs and nothing else: no temporary file of the atomic writes is left behind
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "toroid-2m_analysis.json", "toroid-2m_rao.png", "toroid-2m_response_spectra.png"]


def test_body_file_and_spectrum_file(tmp_path):
    body = tmp_path / "d.json"
    body.write_text('{"name": "disc", "parts": [{"shape": "discus", "diameter": 3, "height": 1.2}], "mass": {"draft": 0.5, "kg": 0.3}}')
    spec = tmp_path / "s.txt"
    spec.write_text("0.3 0.0\n0.6 0.5\n0.8 1.0\n1.2 0.3\n2.0 0.01\n")
    assert main(["analyze", "--body", str(body), "--spectrum-file", str(spec), "--out", str(tmp_path), "--no-plots"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.json", "disc_analysis.json", "s.txt"]
    data = _strict_json(tmp_path / "disc_analysis.json")
    assert data["body"]["name"] == "disc" and data["sea"]["kind"] == "tabulated"
    assert data["amplitudes"]["heave"]["displacement"]["rms"] > 0


BAD_INPUTS = [
    (["analyze", "--preset", "raft", "--hs", "1", "--tp", "8"], "unknown buoy preset"),
    (["analyze", "--preset", "spar-10m", "--hs", "1"], "give --hs and --tp"),
    (["analyze", "--preset", "spar-10m", "--hs", "-1", "--tp", "8"], "significant wave height"),
    (["analyze", "--preset", "toroid-2m", "--hs", "2", "--tp", "8", "--duration", "1e-9"],
     "duration 3.6e-06 s is shorter than the zero-crossing period T_z = "),
    (["analyze", "--preset", "toroid-2m", "--hs", "2", "--tp", "1e6"], "peak period tp must lie in [1, 30] s"),
    (["analyze", "--preset", "toroid-2m", "--hs", "1", "--tp", "0.001"], "peak period tp must lie in [1, 30] s"),
    (["analyze", "--preset", "toroid-2m", "--hs", "2", "--tp", "8", "--cutoff", "1e9"], "k R_eq <= 2.5"),
    (["analyze", "--preset", "toroid-2m", "--hs", "2", "--tp", "8", "--frequencies", "100000000"],
     "--frequencies must lie in [10, 10000], got 100000000"),
    (["analyze", "--preset", "toroid-2m", "--hs", "2", "--tp", "8", "--duration", "1e308"], "--duration must lie in (0, 1000] hours"),
    (["analyze", "--preset", "toroid-2m", "--hs", "2", "--tp", "8", "--heading", "1e300"], "--heading must lie in [-360, 360] deg"),
    (["analyze", "--preset", "toroid-2m", "--hs", "2", "--tp", "8", "--spread", "1e6"], "spreading exponent s must lie in (0, 1000]"),
    (["analyze", "--preset", "toroid-2m", "--hs", "2", "--tp", "8", "--frequencies", "1e8"], "invalid int value"),  # argparse's own
]


@pytest.mark.parametrize("argv, match", BAD_INPUTS)
def test_bad_input_one_line_error_status_2_nothing_written(argv, match, tmp_path, capsys):
    """Both entry points, ``python -m ship_gym.buoy.cli`` (:func:`main`) and ``ship-gym buoy``, go
    through :func:`run_analyze` and end the same way: one line on stderr, status 2, no file."""
    from ship_gym.cli import main as ship_gym_main

    out = tmp_path / "out"
    for entry, args in ((main, argv), (ship_gym_main, ["buoy"] + argv)):
        status = _status(entry, args + ["--out", str(out)])
        err = capsys.readouterr().err
        assert status == 2, (entry.__module__, err)
        assert err.count("\n") == 1 and "error: " in err and match in err, err
        assert not out.exists()


def _status(entry, argv):
    """The exit status of a CLI entry point (argparse's own errors raise SystemExit)."""
    try:
        return entry(argv)
    except SystemExit as exc:
        return exc.code


def test_module_entry_point_exits_2(tmp_path):
    """The real ``python -m ship_gym.buoy.cli`` process (it used to exit 1: an uncaught SystemExit string)."""
    proc = subprocess.run([sys.executable, "-m", "ship_gym.buoy.cli", "analyze", "--preset", "toroid-2m", "--hs", "1",
                           "--tp", "0.001", "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.splitlines() == ["ship-gym buoy analyze: error: peak period tp must lie in [1, 30] s, got 0.001"]
    assert proc.stdout == "" and not (tmp_path / "out").exists()


def test_help_states_the_analysis_ranges():
    """--help is written without importing the analysis (scipy); its ranges must be the analysis's."""
    from ship_gym.buoy import analysis as an
    from ship_gym.buoy.cli import RANGE_HELP

    assert RANGE_HELP["hs"].startswith(f"0 < Hs <= {an.HS_MAX:g}") and f"1/{1 / an.STEEPNESS_MAX:g}" in RANGE_HELP["hs"]
    assert RANGE_HELP["tp"] == f"{an.TP_RANGE[0]:g} <= Tp <= {an.TP_RANGE[1]:g}"
    assert RANGE_HELP["spread"] == f"0 < s <= {an.SPREAD_MAX:g}"
    assert RANGE_HELP["duration"].endswith(f"{an.DURATION_MAX / 3600:g} h")
    assert f"[{an.OMEGA_MIN:g}, sqrt({an.FIT_KR_MAX:g} g / R_eq)]" in RANGE_HELP["cutoff"]
    assert RANGE_HELP["frequencies"] == f"{an.N_FREQUENCIES_RANGE[0]} to {an.N_FREQUENCIES_RANGE[1]}"
    from ship_gym.buoy.hydrodynamics import WALL_ANGLE_MAX_DEG
    assert f"walls within {WALL_ANGLE_MAX_DEG:g} deg of vertical" in RANGE_HELP["source"]
    assert f"{an.HEADING_MAX:.6f}" == f"{math.radians(360):.6f}" and RANGE_HELP["heading"] == "|heading| <= 360"


BULB_TOML = """name = "bulb"
[[parts]]
shape = "frustum"
radius_bottom = 0.0
radius_top = 2.5
height = 1.5
[[parts]]
shape = "frustum"
radius_bottom = 2.5
radius_top = 3.5
height = 1.5
[[parts]]
shape = "frustum"
radius_bottom = 3.5
radius_top = 4.0
height = 1.5
[[parts]]
shape = "cylinder"
radius = 4.0
height = 1.5
[mass]
draft = 4.5
kg = 2.5
"""


def test_hull_outside_the_closed_forms_domain(tmp_path, capsys):
    """A cone-ended stack of frusta: by default one line naming ``--source capytaine``, status 2,
    an earlier ``--out`` untouched; asked for explicitly, the closed form runs and says so in the
    table's first line and in the JSON's ``warnings``."""
    body = tmp_path / "bulb.toml"
    body.write_text(BULB_TOML)
    out = tmp_path / "out"
    out.mkdir()
    (out / "bulb_analysis.json").write_text("earlier")
    argv = ["analyze", "--body", str(body), "--hs", "2", "--tp", "11", "--no-plots", "--out", str(out)]
    assert _status(main, argv) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1, captured
    assert "lies outside the closed form's domain" in captured.err and "--source capytaine" in captured.err
    assert (out / "bulb_analysis.json").read_text() == "earlier"

    assert main(argv + ["--source", "closed-form"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith("warning: body 'bulb' lies outside the closed form's domain") and "--source capytaine" in first
    data = _strict_json(out / "bulb_analysis.json")
    assert data["source"] == "closed-form" and len(data["warnings"]) == 1 and data["warnings"][0] in first


def test_the_presets_lie_inside_the_closed_forms_domain(tmp_path):
    from ship_gym.buoy.geometry import PRESETS, preset
    from ship_gym.buoy.hydrodynamics import closed_form_domain

    assert all(closed_form_domain(preset(name)) is None for name in PRESETS)
    assert main(["analyze", "--preset", "spar-10m", "--hs", "2", "--tp", "8", "--no-plots", "--out", str(tmp_path)]) == 0
    assert _strict_json(tmp_path / "spar-10m_analysis.json")["warnings"] == []
