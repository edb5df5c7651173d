"""Buoy program input checks: numeric body fields, sizes, the validity range of an analysis."""

import math

import numpy as np
import pytest

from ship_gym.buoy.analysis import DURATION_MAX, N_FREQUENCIES_RANGE, OMEGA_MIN, SPREAD_MAX, TP_RANGE, analyze, probable_amplitudes
from ship_gym.buoy.geometry import Body, Cylinder, Frustum, Toroid, body_from_dict, load_body, preset
from ship_gym.buoy.hydrodynamics import closed_form_max_frequency
from ship_gym.waves import GRAVITY, pierson_moskowitz

SPAR = {"name": "s", "parts": [{"shape": "spar", "length": 10.0, "diameter": 1.0}], "mass": {"draft": 8.5, "kg": 3.0}}
BAD_NUMBERS = [True, False, "8.5", float("nan"), float("inf"), -float("inf"), [1.0]]


def _spec(where: str, key: str, value) -> dict:
    spec = {"name": "s", "parts": [dict(SPAR["parts"][0])], "mass": dict(SPAR["mass"])}
    {"part": spec["parts"][0], "mass": spec["mass"], "top": spec}[where][key] = value
    return spec


FIELDS = [("part", "length"), ("part", "diameter"), ("part", "bottom"), ("mass", "draft"), ("mass", "kg"),
          ("mass", "gyradius_pitch"), ("mass", "gyradius_yaw"), ("top", "rho")]


@pytest.mark.parametrize("where, key", FIELDS)
@pytest.mark.parametrize("value", BAD_NUMBERS, ids=repr)
def test_every_numeric_body_field_refuses_non_numbers(where, key, value):
    """Bools (TOML ``true`` is not 1.0), strings, NaN, infinities: a ValueError naming the field."""
    with pytest.raises(ValueError, match=f"{key}.* must be (a number|finite)"):
        body_from_dict(_spec(where, key, value))


@pytest.mark.parametrize("shape, fields", [
    ("cylinder", {"radius": 1.0, "height": 2.0}),
    ("discus", {"diameter": 3.0, "height": 1.0}),
    ("frustum", {"radius_bottom": 0.5, "radius_top": 1.0, "height": 2.0}),
    ("toroid", {"major_radius": 0.7, "tube_radius": 0.3}),
])
@pytest.mark.parametrize("value", [True, "1.0", float("nan")], ids=repr)
def test_every_part_field_refuses_non_numbers(shape, fields, value):
    for key in fields:
        part = dict(fields, shape=shape, **{key: value})
        with pytest.raises(ValueError, match=f"part 0 \\({shape}\\) field '{key}' must be (a number|finite)"):
            body_from_dict({"parts": [part], "draft": 0.5, "kg": 0.3})


def test_toml_draft_true_is_refused(tmp_path):
    f = tmp_path / "b.toml"
    f.write_text('[[parts]]\nshape = "discus"\ndiameter = 3.0\nheight = 1.2\n[mass]\ndraft = true\nkg = 0.4\n')
    with pytest.raises(ValueError, match="'draft' must be a number, got True"):
        load_body(f)
    f.write_text('[[parts]]\nshape = "discus"\ndiameter = 3.0\nheight = 1.2\n[mass]\ndraft = 0.6\nkg = 0.4\n'
                 '[damping]\nheave = true\n')
    with pytest.raises(ValueError, match=r"viscous_damping\[heave\] must be a number"):
        load_body(f)
    f.write_text('[[parts]]\nshape = "discus"\ndiameter = 3.0\nheight = "1.2"\n[mass]\ndraft = 0.6\n')
    with pytest.raises(ValueError, match="field 'height' must be a number, got '1.2'"):
        load_body(f)


@pytest.mark.parametrize("make, match", [
    (lambda: Cylinder(True, 2.0), "cylinder radius must be a number"),
    (lambda: Cylinder(1.0, "2"), "cylinder height must be a number"),
    (lambda: Frustum(0.5, np.nan, 1.0), "frustum top radius must be finite"),
    (lambda: Toroid(0.7, 0.3, bottom=True), r"part bottom \(height above the keel\) must be a number"),
    (lambda: Body(parts=(Cylinder(1.0, 2.0),), draft=np.inf), "draft must be finite"),
    (lambda: Body(parts=(Cylinder(1.0, 2.0),), mass=True), "mass must be a number"),
    (lambda: Body(parts=(Cylinder(1.0, 2.0),), draft=1.0, rho="1025"), "rho must be a number"),
    (lambda: Body(parts=(Cylinder(1.0, 2.0),), draft=1.0, viscous_damping=(0.05,) * 5 + (True,)), r"viscous_damping\[yaw\]"),
    # sizes that used to divide by zero or overflow
    (lambda: Cylinder(1e-300, 2.0), r"cylinder radius must lie in \[0.001, 1000\] m"),
    (lambda: Cylinder(1e300, 2.0), r"cylinder radius must lie in \[0.001, 1000\] m"),
    (lambda: Body(parts=(Cylinder(1.0, 2.0),), draft=1.0, gyradius_pitch=1e200), r"gyradius_pitch must lie in \[0.001, 1000\]"),
    (lambda: Body(parts=(Cylinder(1.0, 2.0),), mass=1e-300), "draft of 0 m, below 0.001 m"),
    (lambda: Body(parts=(Cylinder(1.0, 2.0),), draft=1.0, rho=1e300), r"rho must lie in \[800, 1300\]"),
    (lambda: Body(parts=(Cylinder(1.0, 2.0),), draft=1.0, viscous_damping=(1e300,) * 6), r"must lie in \[0, 10\]"),
])
def test_python_api_refuses_the_same(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_good_numbers_still_accepted():
    """Integers and numpy scalars are numbers; a cone's zero tip radius and a zero bottom are allowed."""
    b = body_from_dict({"parts": [{"shape": "frustum", "radius_bottom": 0, "radius_top": np.float32(1.0), "height": 2}],
                        "draft": np.int64(1), "kg": 0.8, "damping": [0, 0, 0.1, 0, 0, 0]})
    assert b.equilibrium_draft == 1.0 and b.viscous_damping[2] == 0.1


# --- the validity range of an analysis ---------------------------------------------------------


def test_duration_shorter_than_the_zero_crossing_period_is_refused():
    """``sqrt(2 m ln N)`` with N = D / T_z < 1 has no value; it used to be clamped to 0 (below the RMS)."""
    b = preset("toroid-2m")
    r = analyze(b, hs=2.0, tp=8.0)
    tz = max(v["tz"] for d in r.amplitudes.values() for v in d.values() if math.isfinite(v["tz"]))
    with pytest.raises(ValueError, match=r"duration 3\.6e-06 s is shorter than the zero-crossing period T_z = .* s of the surge displacement"):
        analyze(b, hs=2.0, tp=8.0, duration=3.6e-6)
    with pytest.raises(ValueError, match="shorter than the zero-crossing period"):
        analyze(b, hs=2.0, tp=8.0, duration=0.99 * tz)
    ok = analyze(b, hs=2.0, tp=8.0, duration=1.01 * tz)
    assert all(v["most_probable_max"] >= 0 for d in ok.amplitudes.values() for v in d.values())
    with pytest.raises(ValueError, match="duration 1 s is shorter than the zero-crossing period T_z = 6.283 s"):
        probable_amplitudes(1.0, 1.0, duration=1.0)
    assert probable_amplitudes(0.0, 0.0, duration=1.0)["most_probable_max"] == 0.0  # a DOF that never moves


@pytest.mark.parametrize("kwargs, match", [
    (dict(tp=0.001), r"peak period tp must lie in \[1, 30\] s"),
    (dict(tp=1e6), r"peak period tp must lie in \[1, 30\] s"),
    (dict(tp=math.nan), r"peak period tp must lie in"),
    (dict(hs=1e300), r"significant wave height hs must lie in \(0, 30\] m"),
    (dict(hs=0.0), r"significant wave height hs must lie in"),
    (dict(hs=True), r"significant wave height hs must lie in"),
    (dict(hs=20.0, tp=8.0), r"sea steepness 2 pi hs / \(g tp\^2\) = 0.2 .* exceeds 1/15"),
    (dict(tp=4.5, hs=1.0), r"cutoff 5.585 rad/s exceeds 5.172 rad/s, the top of the validity range k R_eq <= 2.5"),
    (dict(cutoff=1e9), r"cutoff 1e\+09 rad/s exceeds 5.172 rad/s"),
    (dict(n_frequencies=100_000_000), r"number of frequencies must be an integer in \[10, 10000\]"),
    (dict(n_frequencies=True), r"number of frequencies must be an integer"),
    (dict(spread=1e6), r"cos-2s spreading exponent s must lie in \(0, 1000\]"),
    (dict(heading=1e300), r"heading must lie in \[-2 pi, 2 pi\] rad"),
    (dict(duration=1e300), r"duration must lie in \(0, 3\.6e\+06\] s"),
    (dict(duration=math.nan), r"duration must lie in"),
])
def test_analysis_refuses_inputs_outside_its_range(kwargs, match):
    sea = dict(hs=kwargs.pop("hs", 2.0), tp=kwargs.pop("tp", 8.0))
    with pytest.raises(ValueError, match=match):
        analyze(preset("toroid-2m"), **sea, **kwargs)


def test_frequency_range_edges():
    """``w_max = sqrt(2.5 g / R_eq)``: the cutoff may reach it, not pass it; the grid may not start below 0.01 rad/s."""
    b = preset("toroid-2m")
    r_eq = math.sqrt(4 * math.pi * 0.7 * 0.3 / math.pi)  # the torus's largest section: 4 pi R a
    w_max = closed_form_max_frequency(b)
    assert w_max == pytest.approx(math.sqrt(2.5 * GRAVITY / r_eq), rel=1e-6)
    assert analyze(b, hs=2.0, tp=8.0, cutoff=w_max).cutoff == w_max
    with pytest.raises(ValueError, match="exceeds"):
        analyze(b, hs=2.0, tp=8.0, cutoff=1.001 * w_max)
    w = np.linspace(0.01, 0.5, 50)  # a spectrum file peaking at 0.01 rad/s starts its grid at 0.002 rad/s
    with pytest.raises(ValueError, match=f"lowest analysed frequency 0.002 rad/s .* is below {OMEGA_MIN:g} rad/s"):
        analyze(b, spectrum=(w, np.exp(-w / 0.01)))
    s = analyze(b, spectrum=(w, pierson_moskowitz(w, 1.0, 25.0)))
    assert s.omega[0] >= OMEGA_MIN


def test_ranges_are_the_documented_ones():
    """The numbers the docs and --help state (tests/test_buoy_cli.py checks --help against these)."""
    assert TP_RANGE == (1.0, 30.0) and OMEGA_MIN == 0.01 and N_FREQUENCIES_RANGE == (10, 10_000)
    assert SPREAD_MAX == 1000.0 and DURATION_MAX == 1000 * 3600.0
