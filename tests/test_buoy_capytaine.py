"""Closed-form coefficients against Capytaine (skips without the ``bem`` extra; results cached)."""

import math
from pathlib import Path

import numpy as np
import pytest

cpt = pytest.importorskip("capytaine")
pytestmark = pytest.mark.slow  # the BEM solver

from ship_gym.buoy.analysis import solve_raos  # noqa: E402
from ship_gym.buoy.geometry import Body, Cylinder, Frustum, preset  # noqa: E402
from ship_gym.buoy.hydrodynamics import (  # noqa: E402
    capytaine_coefficients,
    closed_form,
    closed_form_domain,
    closed_form_max_frequency,
    natural_frequencies,
    viscous_damping_matrix,
)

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


# --- the closed form's domain -------------------------------------------------------------------


def _walled(deg, radius=1.0, draft=2.0):
    """A frustum hull of waterline radius ``radius`` whose wall leans ``deg`` off vertical (> 0: narrower at the keel)."""
    t = math.tan(math.radians(deg))
    height = 1.5 * draft
    bottom = radius - draft * t
    return Body(parts=(Frustum(bottom, bottom + height * t, height),), draft=draft, kg=0.4 * draft, name=f"wall {deg:+g} deg")


def _cylinder(radius, draft):
    return Body(parts=(Cylinder(radius, 1.5 * draft),), draft=draft, kg=0.4 * draft, name=f"cylinder T/R {draft / radius:g}")


BULB = Body(  # 8 m beam, 4.5 m draft, widest at the waterline (a joint), a cone at the keel
    parts=(Frustum(0.0, 2.5, 1.5), Frustum(2.5, 3.5, 1.5, 1.5), Frustum(3.5, 4.0, 1.5, 3.0), Cylinder(4.0, 1.5, 4.5)),
    draft=4.5, kg=2.5, name="bulb",
)
INSIDE = {
    "cylinder T/R 0.5": _cylinder(2.0, 1.0),
    "spar T/R 8": _cylinder(0.5, 4.0),
    "wall +1 deg": _walled(1.0),
    "wall -1 deg": _walled(-1.0),
    "toroid-2m": preset("toroid-2m"),
}
OUTSIDE = {
    "wall +10 deg": _walled(10.0),
    "bulb": BULB,
    "wide over narrow": Body(parts=(Cylinder(1.0, 1.0), Cylinder(2.0, 2.0, 1.0)), draft=2.0, kg=0.8, name="step"),
    "heave plate under a spar": Body(parts=(Cylinder(2.0, 0.3), Cylinder(0.7, 5.0, 0.3)), draft=4.0, kg=1.0, name="plate"),
}


def heave_against_capytaine(body):
    """``(period error, A33 error)`` of the closed form against Capytaine (coarse mesh: about 1 s).

    Frequencies: 5 over ``0.1 .. 1 w_max`` (``k R_eq`` up to 2.5) and 6 over ``0.8 .. 1.3`` times
    the closed form's heave natural frequency ``w_n``. The period error is ``T_closed / T_bem - 1``
    (both roots on that grid), the A33 error ``max |A33_closed / A33_bem - 1|`` over it.
    """
    w_max = closed_form_max_frequency(body)
    w_n = natural_frequencies(body, closed_form(body, np.linspace(0.05, w_max, 400)))["heave"]
    grid = np.unique(np.r_[np.linspace(0.1, 1.0, 5) * w_max, np.linspace(0.8, 1.3, 6) * w_n])
    grid = grid[grid <= w_max]
    draft, radius = body.equilibrium_draft, body.max_radius
    bem = capytaine_coefficients(body, grid, panel_size=max(min(draft, radius) / 3, max(draft, radius) / 20), n_theta=10)
    cf = closed_form(body, grid)
    period = natural_frequencies(body, bem)["heave"] / natural_frequencies(body, cf)["heave"] - 1
    return period, float(np.max(np.abs(cf.added_mass[:, 2, 2] / bem.added_mass[:, 2, 2] - 1)))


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
