"""Closed-form coefficients against Capytaine (skips without the ``bem`` extra; results cached)."""

import math
from pathlib import Path

import numpy as np
import pytest

cpt = pytest.importorskip("capytaine")

from ship_gym.buoy.analysis import solve_raos  # noqa: E402
from ship_gym.buoy.geometry import Body, Cylinder  # noqa: E402
from ship_gym.buoy.hydrodynamics import capytaine_coefficients, closed_form, natural_frequencies, viscous_damping_matrix  # noqa: E402

BODIES = {
    "cylinder": (Body(parts=(Cylinder(1.0, 3.0),), draft=2.0, kg=0.8, gyradius_pitch=0.8, gyradius_yaw=0.7, name="cyl"), 0.25),
    "spar": (Body(parts=(Cylinder(0.5, 11.0),), draft=10.0, kg=3.0, gyradius_pitch=3.0, gyradius_yaw=0.35, name="spar"), 0.4),
}
RAO_TOLERANCE = 0.08  # max |RAO_closed - RAO_bem| in heave, relative to max(1, peak RAO)


@pytest.fixture(scope="module")
def results():
    # BEM results are cached under $SHIP_GYM_CACHE/capytaine (default ~/.cache/ship-gym/capytaine)
    out = {}
    for name, (body, h) in BODIES.items():
        grid = np.linspace(0.3, 2.8, 8)
        bem = capytaine_coefficients(body, grid, panel_size=h, n_theta=16)
        out[name] = (body, closed_form(body, grid), bem)
    return out


@pytest.mark.parametrize("name", sorted(BODIES))
def test_heave_natural_period_within_3_percent(results, name):
    body, cf, bem = results[name]
    t_cf = 2 * math.pi / natural_frequencies(body, cf)["heave"]
    t_bem = 2 * math.pi / natural_frequencies(body, bem)["heave"]
    assert t_cf == pytest.approx(t_bem, rel=0.03)


@pytest.mark.parametrize("name", sorted(BODIES))
def test_heave_rao_shape(results, name):
    body, cf, bem = results[name]
    bv = viscous_damping_matrix(body, bem)  # the same viscous damping for both sources
    r_cf = np.abs(solve_raos(body, cf, bv)[:, 2])
    r_bem = np.abs(solve_raos(body, bem, bv)[:, 2])
    assert np.max(np.abs(r_cf - r_bem)) < RAO_TOLERANCE * max(1.0, r_bem.max())


@pytest.mark.parametrize("name", sorted(BODIES))
def test_documented_heave_natural_periods_are_the_fine_grid_ones(name):
    """docs/buoy.md gives each test body's heave natural period, closed form / Capytaine (test
    mesh), found on a grid of 0.2 % steps around the resonance: the 8-point grid of the fixture
    puts the root of ``w^2 (m + A33(w)) = C33`` by linear interpolation over 0.36 rad/s steps
    (3.236 s for the cylinder instead of 3.224 s)."""
    body, h = BODIES[name]
    w0 = natural_frequencies(body, closed_form(body, np.linspace(0.05, 8.0, 4000)))["heave"]
    fine = np.linspace(0.97 * w0, 1.03 * w0, 31)
    t_cf = 2 * math.pi / natural_frequencies(body, closed_form(body, fine))["heave"]
    t_bem = 2 * math.pi / natural_frequencies(body, capytaine_coefficients(body, fine, panel_size=h, n_theta=16))["heave"]
    docs = (Path(__file__).resolve().parents[1] / "docs" / "buoy.md").read_text()
    assert f"{t_cf:.3f} s / {t_bem:.3f} s" in docs, (t_cf, t_bem)


def test_cache_round_trip(results, tmp_path, monkeypatch):
    """A solve writes one file to an empty cache; the same call then reads it back exactly,
    without solving. (Against the fixture's possibly cached result this could not fail.)"""
    body, _, bem = results["cylinder"]
    monkeypatch.setenv("SHIP_GYM_CACHE", str(tmp_path))
    grid = bem.omega[:2]
    solved = capytaine_coefficients(body, grid, panel_size=0.25, n_theta=16)
    files = sorted(p.name for p in (tmp_path / "capytaine").iterdir())
    assert len(files) == 1 and files[0].endswith(".npz") and not files[0].startswith(".")  # no temporary left

    def no_solver(*args, **kwargs):
        pytest.fail("the cached result was solved again")

    monkeypatch.setattr(cpt, "BEMSolver", no_solver)
    again = capytaine_coefficients(body, grid, panel_size=0.25, n_theta=16)
    for name in ("omega", "added_mass", "radiation_damping", "excitation"):
        np.testing.assert_array_equal(getattr(again, name), getattr(solved, name))
    # each frequency is its own BEM problem: the same numbers as in the fixture's longer solve
    np.testing.assert_allclose(solved.added_mass, bem.added_mass[:2], rtol=1e-9, atol=1e-9 * np.abs(bem.added_mass).max())
    np.testing.assert_allclose(solved.excitation, bem.excitation[:2], rtol=1e-9, atol=1e-9 * np.abs(bem.excitation).max())
