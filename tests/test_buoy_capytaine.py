"""Closed-form coefficients against Capytaine (skips without the ``bem`` extra; results cached)."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

cpt = pytest.importorskip("capytaine")
pytestmark = pytest.mark.slow  # the BEM solver

from ship_gym.buoy.analysis import solve_raos  # noqa: E402
from ship_gym.buoy.hydrodynamics import (  # noqa: E402
    capytaine_coefficients,
    closed_form,
    closed_form_domain,
    natural_frequencies,
    viscous_damping_matrix,
)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from buoy_capytaine import INSIDE, OUTSIDE, TEST_BODIES, heave_against_capytaine  # noqa: E402

BODIES = {name: (body, mesh["panel_size"]) for name, (body, mesh) in TEST_BODIES.items()}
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
    """The buoy-capytaine benchmark page gives each test body's heave natural period, closed form / Capytaine (test
    mesh), found on a grid of 0.2 % steps around the resonance: the 8-point grid of the fixture
    puts the root of ``w^2 (m + A33(w)) = C33`` by linear interpolation over 0.36 rad/s steps
    (3.236 s for the cylinder instead of 3.224 s)."""
    body, h = BODIES[name]
    w0 = natural_frequencies(body, closed_form(body, np.linspace(0.05, 8.0, 4000)))["heave"]
    fine = np.linspace(0.97 * w0, 1.03 * w0, 31)
    t_cf = 2 * math.pi / natural_frequencies(body, closed_form(body, fine))["heave"]
    t_bem = 2 * math.pi / natural_frequencies(body, capytaine_coefficients(body, fine, panel_size=h, n_theta=16))["heave"]
    docs = (Path(__file__).resolve().parents[1] / "docs" / "benchmarks" / "buoy-capytaine.md").read_text()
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


# --- the closed form's domain (the hulls and the comparison: benchmarks/buoy_capytaine.py) -------------------


@pytest.mark.parametrize("name", sorted(INSIDE))
def test_closed_form_holds_inside_its_domain(name):
    """Vertical cylinders (walls within 1 deg of vertical): A33 within 15 %, the heave natural
    period within 1.5 %. The toroid, the seed's other family, only to its period (3.5 %): Capytaine's
    A33 changes sign near k R_eq = 2, the closed form's does not."""
    body = INSIDE[name]
    assert closed_form_domain(body) is None
    period, a33 = heave_against_capytaine(body)
    if name == "toroid-2m":
        assert abs(period) <= 0.035, period
    else:
        assert abs(period) <= 0.015 and a33 <= 0.15, (period, a33)


@pytest.mark.parametrize("name", sorted(OUTSIDE))
def test_closed_form_is_refused_outside_its_domain_where_it_fails(name):
    """Each hull outside the domain is named by :func:`closed_form_domain`, and there the closed
    form is off in both: the heave natural period by more than 4 %, A33 by more than 25 %."""
    body = OUTSIDE[name]
    assert "immersed radius runs from" in closed_form_domain(body)
    period, a33 = heave_against_capytaine(body)
    assert abs(period) > 0.04 and a33 > 0.25, (period, a33)
