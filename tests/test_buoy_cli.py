"""``buoy analyze`` command: table, JSON, plots, one-line errors."""

import argparse
import json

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


@pytest.mark.parametrize(
    "argv, match",
    [
        (["analyze", "--preset", "raft", "--hs", "1", "--tp", "8"], "unknown buoy preset"),
        (["analyze", "--preset", "spar-10m", "--hs", "1"], "give --hs and --tp"),
        (["analyze", "--preset", "spar-10m", "--hs", "-1", "--tp", "8"], "significant wave height"),
    ],
)
def test_bad_input_one_line_error(argv, match, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(argv + ["--out", str(tmp_path)])
    msg = str(exc.value.code)
    assert match in msg and "\n" not in msg
