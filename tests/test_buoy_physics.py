"""Buoy program: hydrostatics, closed form vs Capytaine, spectra, time domain, bad input."""

import math

import numpy as np
import pytest

from ship_gym.buoy.analysis import (
    analysis_grid,
    analyze,
    directional_raos,
    load_spectrum_file,
    motion_coefficients,
    solve_raos,
    spreading_factors,
    spreading_function,
    spreading_norm,
)
from ship_gym.buoy.geometry import PRESETS, Body, Cylinder, Frustum, Toroid, load_body, preset
from ship_gym.buoy.hydrodynamics import closed_form, interp_linear
from ship_gym.buoy.hydrostatics import hydrostatics  # the function: the package's lazy name can resolve to the module
from ship_gym.buoy.timedomain import component_coefficients, sample_spread_directions, simulate
from ship_gym.waves import GRAVITY, jonswap, pierson_moskowitz

RHO = 1025.0


def test_cylinder_hydrostatics_closed_form():
    R, T, KG = 1.0, 2.0, 0.8
    b = Body(parts=(Cylinder(R, 3.0),), draft=T, kg=KG, gyradius_pitch=0.8, gyradius_yaw=0.7)
    hs = hydrostatics(b)
    V = math.pi * R**2 * T
    assert hs.volume == pytest.approx(V, rel=1e-12)
    assert hs.mass == pytest.approx(RHO * V, rel=1e-12)
    assert hs.waterplane_area == pytest.approx(math.pi * R**2, rel=1e-12)
    assert hs.kb == pytest.approx(T / 2, rel=1e-12)
    assert hs.bm == pytest.approx(R**2 / (4 * T), rel=1e-12)
    assert hs.gm == pytest.approx(T / 2 + R**2 / (4 * T) - KG, rel=1e-12)
    assert hs.c33 == pytest.approx(RHO * GRAVITY * math.pi * R**2, rel=1e-12)
    assert hs.c55 == pytest.approx(RHO * GRAVITY * V * hs.gm, rel=1e-12)


def test_mass_gives_draft_and_toroid_volume():
    b = Body(parts=(Cylinder(0.5, 10.0),), mass=RHO * math.pi * 0.25 * 6.0, kg=2.0)
    assert b.equilibrium_draft == pytest.approx(6.0, rel=1e-10)
    t = Toroid(0.7, 0.3)
    tb = Body(parts=(t,), draft=t.height * 0.999, kg=0.3)
    assert tb.volume_below(t.top) == pytest.approx(2 * math.pi**2 * 0.7 * 0.3**2, rel=1e-10)
    half = Body(parts=(t,), draft=0.3, kg=0.1)  # tube centre at the waterline
    hs = hydrostatics(half)
    assert hs.volume == pytest.approx(math.pi**2 * 0.7 * 0.09, rel=1e-10)
    assert hs.waterplane_area == pytest.approx(math.pi * (1.0**2 - 0.4**2), rel=1e-12)
    assert hs.waterplane_inertia == pytest.approx(math.pi / 4 * (1.0**4 - 0.4**4), rel=1e-12)
    assert hs.kb == pytest.approx(0.3 - 4 * 0.3 / (3 * math.pi), rel=1e-9)  # semicircle centroid


def test_frustum_stack_volume():
    b = Body(parts=(Frustum(0.5, 1.0, 1.0), Cylinder(1.0, 1.0, bottom=1.0)), draft=1.5, kg=0.5)
    cone = math.pi * 1.0 / 3 * (0.25 + 0.5 + 1.0)
    assert hydrostatics(b).volume == pytest.approx(cone + math.pi * 0.5, rel=1e-12)


def test_waterline_on_a_joint_is_counted_once():
    """A waterline on the joint of two stacked parts has one section, not the two parts' sum:
    the stack floats, and its closed form sees, exactly as the single cylinder of the same shape."""
    stack = Body(parts=(Cylinder(1.0, 2.0), Cylinder(1.0, 1.0, bottom=2.0)), draft=2.0, kg=0.8, name="stack")
    single = Body(parts=(Cylinder(1.0, 3.0),), draft=2.0, kg=0.8, name="single")
    assert hydrostatics(stack).waterplane_area == pytest.approx(math.pi, rel=1e-12)
    assert hydrostatics(stack).c33 == pytest.approx(hydrostatics(single).c33, rel=1e-12)
    w = np.linspace(0.3, 2.5, 12)
    a, b = closed_form(stack, w), closed_form(single, w)
    np.testing.assert_allclose(a.added_mass, b.added_mass, rtol=1e-9, atol=1e-9 * np.abs(b.added_mass).max())
    np.testing.assert_allclose(a.excitation, b.excitation, rtol=1e-9, atol=1e-9 * np.abs(b.excitation).max())
    assert stack.section(np.array([3.0]))[0][0] == pytest.approx(math.pi)  # the hull's top keeps its section


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: Cylinder(-1.0, 2.0), "radius must be positive"),
        (lambda: Cylinder(1.0, 0.0), "height must be positive"),
        (lambda: Toroid(0.3, 0.5), "self-intersecting"),
        (lambda: Frustum(0.5, 1.0, -1.0), "height must be positive"),
        (lambda: Body(parts=(Cylinder(1.0, 2.0),), draft=2.5), "sink"),
        (lambda: Body(parts=(Cylinder(1.0, 2.0),), mass=RHO * math.pi * 2.5), "does not float"),
        (lambda: Body(parts=(Cylinder(1.0, 2.0),)), "exactly one of mass and draft"),
        (lambda: Body(parts=(Cylinder(1.0, 2.0),), draft=1.0, kg=-1.0), "kg must be positive"),
    ],
)
def test_bad_bodies(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_unstable_body_raises():
    spar = Body(parts=(Cylinder(0.5, 12.0),), draft=10.0, kg=6.0)
    with pytest.raises(ValueError, match="unstable: GM"):
        hydrostatics(spar)
    with pytest.raises(ValueError, match="unstable"):
        analyze(spar, hs=2.0, tp=8.0)


def test_body_file_toml_and_errors(tmp_path):
    f = tmp_path / "b.toml"
    f.write_text('name = "d"\n[[parts]]\nshape = "discus"\ndiameter = 3.0\nheight = 1.2\n[mass]\ndraft = 0.6\nkg = 0.4\n')
    b = load_body(f)
    assert b.name == "d" and b.equilibrium_draft == 0.6
    bad = tmp_path / "bad.json"
    bad.write_text('{"parts": [{"shape": "cylinder", "radius": -1, "height": 2}], "draft": 1}')
    with pytest.raises(ValueError, match="field 'radius' must be positive"):
        load_body(bad)
    bad.write_text('{"parts": [{"shape": "blob"}], "draft": 1}')
    with pytest.raises(ValueError, match="unknown shape"):
        load_body(bad)


def test_spectrum_file_errors(tmp_path):
    f = tmp_path / "s.txt"
    f.write_text("# nothing\n\n")
    with pytest.raises(ValueError, match="empty"):
        load_spectrum_file(str(f))
    f.write_text("0.5 1\n0.4 2\n0.7 1\n")
    with pytest.raises(ValueError, match="not strictly increasing"):
        load_spectrum_file(str(f))
    f.write_text("0.5 1\n0.6 -2\n0.7 1\n")
    with pytest.raises(ValueError, match="negative"):
        load_spectrum_file(str(f))
    w = np.linspace(0.2, 3.0, 300)
    f.write_text("\n".join(f"{a / (2 * np.pi)},{b * 2 * np.pi}" for a, b in zip(w, pierson_moskowitz(w, 2.0, 9.0))))
    ws, ss = load_spectrum_file(str(f), units="hz")
    np.testing.assert_allclose(ss, pierson_moskowitz(w, 2.0, 9.0), rtol=1e-12)
    r = analyze(preset("toroid-2m"), spectrum=(ws, ss))
    r2 = analyze(preset("toroid-2m"), hs=2.0, tp=9.0, cutoff=r.cutoff)
    assert r.amplitudes["heave"]["displacement"]["rms"] == pytest.approx(r2.amplitudes["heave"]["displacement"]["rms"], rel=0.02)


@pytest.mark.parametrize("gamma", [None, 3.3])
def test_hs_is_four_sqrt_m0(gamma):
    r = analyze(preset("spar-10m"), hs=2.5, tp=9.0, gamma=gamma)
    assert r.hs == pytest.approx(2.5, rel=0.01)


def test_head_seas_no_sway_roll_yaw_and_spread():
    r = analyze(preset("toroid-2m"), hs=2.0, tp=8.0, heading=0.0)
    for dof in ("sway", "roll", "yaw"):
        assert np.all(np.abs(r.rao[:, ("surge", "sway", "heave", "roll", "pitch", "yaw").index(dof)]) == 0)
        assert all(v["rms"] == 0 for v in r.amplitudes[dof].values())
    assert r.amplitudes["surge"]["displacement"]["rms"] > 0.1
    s = analyze(preset("toroid-2m"), hs=2.0, tp=8.0, spread=4.0)
    assert s.amplitudes["sway"]["displacement"]["rms"] > 0.2 * s.amplitudes["surge"]["displacement"]["rms"]
    assert s.amplitudes["roll"]["angle"]["rms"] > 0
    assert s.amplitudes["yaw"]["angle"]["rms"] == 0
    # energy is conserved by the spreading: surge^2 + sway^2 equals the long-crested surge^2
    tot = s.moments[0, 0] + s.moments[1, 0]
    assert tot == pytest.approx(r.moments[0, 0], rel=1e-6)


def test_probable_amplitude_ratios_and_cutoff():
    r = analyze(preset("spar-27m"), hs=3.0, tp=10.0, gamma=3.3)
    d = r.amplitudes["heave"]["displacement"]
    assert d["significant"] == pytest.approx(2 * d["rms"]) and d["highest_tenth"] == pytest.approx(2.55 * d["rms"])
    n = r.duration / (2 * math.pi * math.sqrt(r.moments[2, 0] / r.moments[2, 1]))
    assert d["most_probable_max"] == pytest.approx(math.sqrt(2 * r.moments[2, 0] * math.log(n)))
    assert r.cutoff == pytest.approx(4 * 2 * math.pi / 10.0)
    with pytest.raises(ValueError, match="cutoff"):
        analysis_grid(0.6, cutoff=0.05)
    with pytest.raises(ValueError, match="hs"):
        analyze(preset("spar-27m"), hs=-1.0, tp=8.0)


def test_long_wave_limit_wave_follower():
    """In long waves a small buoy heaves with the surface and pitches with the slope."""
    b = preset("toroid-2m")
    w = np.array([0.2, 0.3])
    coeffs, bv, _ = motion_coefficients(b, w)
    rao = solve_raos(b, coeffs, bv)
    np.testing.assert_allclose(np.abs(rao[:, 2]), 1.0, atol=0.01)
    k = w**2 / GRAVITY
    np.testing.assert_allclose(np.abs(rao[:, 4]) / k, 1.0, atol=0.05)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_long_wave_limits_of_every_dof(name):
    """In waves much longer than the buoy every preset moves with the water, in all six DOFs.

    Conventions of the code: elevation ``eta = Re{e^{i(w t - k (x cos b + y sin b))}}`` for waves
    toward heading ``b`` (1 at the buoy, x = y = 0), responses ``x_j = Re{xi_j e^{i w t}}``, deep
    water ``k = w^2 / g``. As ``w -> 0``:

    * surge, sway -> the surface particle displacement ``-i (cos b, sin b)`` (1 at -90 deg): the
      particle velocity is ``w e^{kz}`` along the waves, its displacement ``w / (i w) = -i``. The
      surge equation is ``[-w^2 (m + A11) + i w B_v] xi_1 = i w^2 (m + A11) + B_v U`` (Froude-Krylov
      plus Taylor diffraction on the left of ``+``, the relative-velocity viscous term on the right,
      ``U -> w``), so ``xi_1 = -i``. Before the fix ``B_v`` acted on the absolute velocity, giving
      ``xi_1 = -i / (1 - i nu / w)``: 0.71 at -45 deg for ``nu = w = 0.05``.
    * heave -> 1: ``xi_3 = (C33 - k rho g V - w^2 A33 e^{-kT}) / (C33 - w^2 (m + A33) + i w B_33)``
      with ``k rho g V = w^2 m`` (free floating), i.e. ``1 + O(2 zeta w / w_n)``.
    * pitch, roll -> the wave slope, the body axis along the surface normal: pitch ``= -d eta / dx
      = i k cos b``, roll ``= d eta / dy = -i k sin b``. The Froude-Krylov moment tends to
      ``i k rho g (V (z_B - z_G) + I_wp) = i k C55`` (``Q(z) -> -i k I(z)``); with surge following
      the water the added-mass and diffraction moments cancel (``-w^2 A15 (xi_1 + i) = 0``), so
      ``xi_5 = i k C55 / (C55 - w^2 I_eff + i w B_55) -> i k (1 + O(w^2 / w_n^2, 2 zeta w / w_n))``.
      (Before the fix the surge error entered at O(1): ``w^2 A15 (xi_1 + i) / (k C55)`` = 0.6 for spar-10m.)
    * yaw -> 0 exactly: a body of revolution feels no first-order yaw moment.

    The residual errors grow like ``w`` (the damping terms ``2 zeta w / w_n``), at most ``0.28 w`` s
    (spar-27m's pitch: 1.4 % at 0.05 rad/s), so the tolerance is ``0.4 w``.
    """
    b = preset(name)
    w = np.array([0.01, 0.02, 0.05])
    k = w**2 / GRAVITY
    beta = math.radians(30.0)  # an oblique heading: sway and roll move too
    c, s = math.cos(beta), math.sin(beta)
    coeffs, bv, _ = motion_coefficients(b, w)
    rao = directional_raos(solve_raos(b, coeffs, bv), beta)
    ones = np.ones_like(w)
    expected = np.stack([-1j * c * ones, -1j * s * ones, ones, -1j * k * s, 1j * k * c], axis=1)
    err = np.abs(rao[:, :5] / expected - 1)
    assert np.all(err <= 0.4 * w[:, None]), (name, err)
    np.testing.assert_array_equal(rao[:, 5], 0.0)


@pytest.mark.parametrize("spread", [None, 6.0])
def test_time_domain_reproduces_spectral_moments(spread):
    b = preset("toroid-2m")
    hs, tp = 2.0, 8.0
    wp = 2 * np.pi / tp
    lo, hi, K = 0.5 * wp, 3.0 * wp, 400
    grid = np.linspace(0.05, 4.0, 800)
    coeffs, bv, _ = motion_coefficients(b, grid)
    inline = solve_raos(b, coeffs, bv)
    dw = (hi - lo) / K
    t = np.arange(0.0, 2 * np.pi / dw, 0.25)  # one repeat period of the equal bins
    rng = np.random.default_rng(0)
    sim = simulate(rng, lambda w: jonswap(w, hs, tp), grid, inline, t, lo, hi, K, heading=0.3, spread=spread, jitter=False)
    w = lo + dw * (np.arange(K) + 0.5)
    xi = np.abs(np.stack([np.interp(w, grid, np.abs(inline[:, j])) for j in range(6)], axis=1)) ** 2
    S = jonswap(w, hs, tp)
    if spread is None:
        dirs = np.full(K, 0.3)
    else:
        dirs = sim["direction"]
    fac = np.stack([np.cos(dirs) ** 2, np.sin(dirs) ** 2, np.ones(K), np.sin(dirs) ** 2, np.cos(dirs) ** 2, 0 * dirs], axis=1)
    for j, src in ((0, 0), (1, 0), (2, 2), (3, 4), (4, 4)):
        resp = xi[:, src] * S * fac[:, j]
        for order, name in enumerate(("displacement", "velocity", "acceleration")):
            m = np.sum(w ** (2 * order) * resp) * dw
            assert np.std(sim[name][:, j]) == pytest.approx(math.sqrt(m), rel=0.03), (j, name)
    # and the elevation record has Hs = 4 sqrt(m0)
    assert 4 * np.std(sim["elevation"]) == pytest.approx(4 * math.sqrt(np.sum(S) * dw), rel=0.01)


@pytest.mark.slow
def test_time_domain_jittered_matches_analysis():
    b = preset("spar-10m")
    hs, tp = 2.0, 9.0
    r = analyze(b, hs=hs, tp=tp)
    t = np.arange(0.0, 4 * 3600.0, 0.5)
    sim = simulate(np.random.default_rng(1), lambda w: pierson_moskowitz(w, hs, tp), r.omega, r.rao_inline, t, r.omega[0], r.omega[-1], 400)
    for order, name in enumerate(("displacement", "velocity", "acceleration")):
        assert np.std(sim[name][:, 2]) == pytest.approx(math.sqrt(r.moments[2, order]), rel=0.03)


def test_closed_form_cylinder_limits():
    """Closed-form coefficients: long-wave FK limits and Haskind damping."""
    b = Body(parts=(Cylinder(1.0, 3.0),), draft=2.0, kg=0.8)
    c = closed_form(b, np.array([0.05]))
    hs = hydrostatics(b)
    assert c.excitation[0, 2].real == pytest.approx(hs.c33, rel=0.01)
    assert c.radiation_damping[0, 2, 2] == pytest.approx(0.05**3 * abs(c.excitation[0, 2]) ** 2 / (2 * RHO * GRAVITY**3))
    assert np.all(c.added_mass[:, 1, 1] == c.added_mass[:, 0, 0])
    assert c.added_mass[0, 1, 3] == -c.added_mass[0, 0, 4]


def test_directional_raos_one_rotation_for_a_heading_or_one_per_component():
    b = preset("toroid-2m")
    grid = np.linspace(0.1, 3.0, 50)
    inline = solve_raos(b, *motion_coefficients(b, grid)[:2])
    heads = np.array([0.0, 0.7, -2.0, np.pi])
    turned = directional_raos(inline[None], heads[:, None])  # (4, 50, 6): one heading per row
    for i, h in enumerate(heads):
        np.testing.assert_array_equal(turned[i], directional_raos(inline, float(h)))
    c, s = np.cos(0.7), np.sin(0.7)
    np.testing.assert_array_equal(turned[1], np.stack([inline[:, 0] * c, inline[:, 0] * s, inline[:, 2], -inline[:, 4] * s,
                                                      inline[:, 4] * c, 0 * inline[:, 5]], axis=1))
    # the time domain uses the same rotation: unit-amplitude, zero-phase components are the turned RAOs
    w = np.array([[0.5, 1.1, 2.9]])
    theta = np.array([[0.3, -1.2, 2.5]])
    c_kj = component_coefficients(w, np.ones_like(w), np.zeros_like(w), theta, grid, inline)
    np.testing.assert_array_equal(c_kj, directional_raos(interp_linear(w, grid, inline), theta))


def test_cos2s_spreading_is_a_density_and_the_sampler_follows_it():
    theta = np.linspace(-np.pi, np.pi, 20001)
    for s in (1.0, 4.5, 10.0):
        d = spreading_function(theta, s)
        assert np.trapezoid(d, theta) == pytest.approx(1.0, rel=1e-9)
        np.testing.assert_array_equal(d, spreading_norm(s) * spreading_function(theta, s, normalised=False))
        # about heading 0, <cos^2> = (1 + <cos 2 theta>) / 2 with <cos 2 theta> = s (s - 1) / ((s + 1) (s + 2))
        c2, s2 = spreading_factors(0.0, s)
        assert c2 == pytest.approx(0.5 + 0.5 * s * (s - 1) / ((s + 1) * (s + 2)), rel=1e-6) and c2 + s2 == 1.0
    dirs = sample_spread_directions(np.random.default_rng(0), 200_000, 0.0, 4.0)
    assert np.mean(np.cos(dirs) ** 2) == pytest.approx(spreading_factors(0.0, 4.0)[0], abs=3e-3)


def test_interp_linear_real_and_complex():
    grid = np.array([0.0, 1.0, 3.0])
    values = np.array([[1.0 + 2.0j, -1.0], [3.0 - 1.0j, 0.0], [7.0 + 3.0j, 4.0]])
    x = np.array([[0.5, 2.0], [3.0, -1.0]])
    out = interp_linear(x, grid, values)
    assert out.shape == (2, 2, 2) and out.dtype == complex
    np.testing.assert_array_equal(out[..., 0], [[2.0 + 0.5j, 5.0 + 1.0j], [7.0 + 3.0j, 1.0 + 2.0j]])  # ends held
    np.testing.assert_array_equal(out[..., 1], [[-0.5, 2.0], [4.0, -1.0]])
    real = interp_linear(x, grid, values.real.reshape(3, 1, 2))
    assert real.shape == (2, 2, 1, 2) and real.dtype == float
    np.testing.assert_array_equal(real[:, :, 0], out.real)
    # HydroCoefficients.interpolate is this interpolation of each coefficient
    b = preset("spar-10m")
    c = closed_form(b, np.linspace(0.2, 2.0, 30))
    w = np.array([0.25, 1.234, 1.9])
    ci = c.interpolate(w)
    np.testing.assert_array_equal(ci.excitation, interp_linear(w, c.omega, c.excitation))
    np.testing.assert_array_equal(ci.added_mass, interp_linear(w, c.omega, c.added_mass))
