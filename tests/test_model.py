"""The ship-wave model against independent computations (seed eq. 1-9)."""

import numpy as np
import pytest
import scipy.integrate
from filterpy.common import van_loan_discretization

from ship_gym.model import (
    COUPLING_CANCELLATION_LIMIT,
    ShipModel,
    discretize_blocks,
    discretize_seas,
    discretize_seas_blocks,
    psd_sqrt,
    seas_initial_mean,
    simulate,
    wave_blocks,
)
from ship_gym.waves import (
    GRAVITY,
    PAPER_SEA,
    encounter_frequency,
    irregular_sea_components,
    jonswap,
    pierson_moskowitz,
    sample_irregular_sea,
    sample_random_sea,
    significant_height,
)

MODELS = {
    "paper": ShipModel(),
    "moving": ShipModel(speed=6.0, heading=0.7, amplitudes=(0.3, 0.6), frequencies=(0.5, 1.1), phases=(0.2, 2.0)),
    "fine-dt": ShipModel(dt=0.1, b=0.3, process_noise=0.7),
}


@pytest.mark.parametrize("name", MODELS)
def test_discretization_matches_fine_step_integration(name):
    """F from integrating x' = A x over dt with an adaptive ODE solver; Q from quadrature of
    Phi(s) G qc G^T Phi(s)^T; and both against filterpy's Van Loan helper."""
    model = MODELS[name]
    lgm = model.discretize()
    A, G, qc = model.continuous()
    n = model.dim_x

    def phi(t):
        sol = scipy.integrate.solve_ivp(lambda _, y: (A @ y.reshape(n, n)).ravel(), (0, t), np.eye(n).ravel(),
                                        rtol=1e-12, atol=1e-13, method="DOP853")
        return sol.y[:, -1].reshape(n, n)

    np.testing.assert_allclose(lgm.F, phi(model.dt), atol=1e-9)
    s = np.linspace(0, model.dt, 201)
    integrand = np.stack([phi(t) @ G @ G.T @ phi(t).T * qc for t in s])
    Q_quad = scipy.integrate.simpson(integrand, x=s, axis=0)
    np.testing.assert_allclose(lgm.Q, Q_quad, atol=1e-9)
    F_fp, Q_fp = van_loan_discretization(A, G * np.sqrt(qc), model.dt)
    np.testing.assert_allclose(lgm.F, F_fp, atol=1e-12)
    np.testing.assert_allclose(lgm.Q, Q_fp, atol=1e-12)


def test_paper_model_is_simulation_one():
    A, G, qc = ShipModel().continuous()
    np.testing.assert_array_equal(A[:2, :2], [[0, 1], [-0.36, -0.06]])
    assert qc == 0.25 and ShipModel().measurement_noise == 0.1 and ShipModel().dt == 0.5
    # eq. (9): a_{2i-1} sin + a_{2i} cos with a_{2i-1} = A cos b_i, a_{2i} = A sin b_i is A sin(w t + b_i).
    m = ShipModel()
    t = 3.7
    xi = sum(0.5 * np.cos(b) * np.sin(np.pi / 4 * t) + 0.5 * np.sin(b) * np.cos(np.pi / 4 * t) for b in PAPER_SEA["phases"])
    assert m.wave_state(t)[0::2].sum() == pytest.approx(xi, abs=1e-12)


def test_wave_states_follow_the_exosystem():
    """Without noise, the wave states of the discrete model are A sin(w_e t + b) exactly."""
    m = MODELS["moving"]
    lgm = m.discretize()
    x = lgm.m0.copy()
    for k in range(1, 400):
        x = lgm.F @ x
        np.testing.assert_allclose(x[2:], m.wave_state(k * m.dt), atol=1e-9)


def test_encounter_frequency_eq4():
    w, v, chi = 0.8, 5.0, np.pi / 3
    assert encounter_frequency(w, v, chi) == pytest.approx(abs(w - w**2 * v * np.cos(chi) / GRAVITY))
    assert encounter_frequency(w, 0.0, 1.0) == w
    # head seas (chi = pi) raise the frequency, following seas lower it
    assert encounter_frequency(w, v, np.pi) > w > encounter_frequency(w, v, 0.0)
    m = ShipModel(speed=v, heading=chi, frequencies=(w, w, w))
    # the wave block of F rotates by w_e dt per step
    eig = np.linalg.eigvals(m.discretize().F[2:4, 2:4])
    assert np.abs(np.angle(eig)).max() == pytest.approx(encounter_frequency(w, v, chi) * m.dt, rel=1e-12)


def test_batched_discretization_equals_per_sea():
    rng = np.random.default_rng(4)
    for sea in (sample_random_sea(rng, 6), sample_irregular_sea(rng, 6, stiffness=0.36)):
        base = ShipModel()
        lgm = discretize_seas(base, sea["amplitudes"], sea["frequencies"], sea["phases"], sea["speed"], sea["heading"])
        for i in range(6):
            one = base.replace(amplitudes=sea["amplitudes"][i], frequencies=sea["frequencies"][i],
                               phases=sea["phases"][i], speed=sea["speed"][i], heading=sea["heading"][i]).discretize()
            np.testing.assert_allclose(lgm.F[i], one.F, atol=1e-13)
            np.testing.assert_allclose(lgm.m0[i], one.m0, atol=1e-13)
            np.testing.assert_allclose(lgm.Q, one.Q, atol=1e-15)


def test_monte_carlo_mean_and_variance_of_q():
    """Over many episodes, mean(q(k)) is the deterministic forced response F^k m0 and var(q(k)) the
    propagated covariance P(k) = F P(k-1) F^T + Q; tolerances are 5 standard errors."""
    model = ShipModel()
    lgm = model.discretize()
    n, steps = 20000, 120
    states, meas = simulate(lgm, n, steps, np.random.default_rng(7))
    m, P = lgm.m0.copy(), lgm.P0.copy()
    for k in range(steps + 1):
        q = states[:, k, 0]
        se_mean = np.sqrt(P[0, 0] / n)
        assert abs(q.mean() - m[0]) < 5 * se_mean + 1e-12, k
        if P[0, 0] > 0:
            assert abs(q.var() / P[0, 0] - 1) < 5 * np.sqrt(2 / n), k
        r = meas[:, k, 0] - q
        assert abs(r.var() / model.measurement_noise - 1) < 5 * np.sqrt(2 / n)
        m, P = lgm.F @ m, lgm.F @ P @ lgm.F.T + lgm.Q


@pytest.mark.parametrize("hs,tp", [(1.0, 6.0), (2.5, 9.0), (4.0, 14.0)])
def test_spectra_recover_hs(hs, tp):
    w = np.linspace(1e-3, 30.0, 300_001)
    assert significant_height(w, pierson_moskowitz(w, hs, tp)) == pytest.approx(hs, rel=0.02)
    for gamma in (1.0, 3.3, 7.0):
        assert significant_height(w, jonswap(w, hs, tp, gamma)) == pytest.approx(hs, rel=0.02)
    # the discretized irregular sea keeps Hs too
    _, zeta, _ = irregular_sea_components(hs, tp)
    assert 4 * np.sqrt(np.sum(zeta**2) / 2) == pytest.approx(hs, rel=0.02)


def test_jonswap_peaks_at_tp():
    w = np.linspace(0.2, 3.0, 20001)
    assert w[np.argmax(jonswap(w, 2.0, 8.0))] == pytest.approx(2 * np.pi / 8.0, rel=1e-3)


@pytest.mark.parametrize("bad", [
    {"a": 0.0}, {"a": -1.0}, {"b": -0.1}, {"c": -0.1}, {"b": 0.0, "c": 0.0}, {"process_noise": -1.0},
    {"measurement_noise": 0.0}, {"dt": 0.0}, {"dt": float("nan")}, {"speed": -1.0},
    {"amplitudes": (0.5, 0.5)}, {"amplitudes": (-0.5, 0.5, 0.5)}, {"initial_var": (1.0, -1.0)},
    {"a": "heavy"},
])
def test_non_physical_parameters_raise(bad):
    with pytest.raises(ValueError):
        ShipModel(**bad)


def test_unknown_parameter_named():
    with pytest.raises(ValueError, match="mass"):
        ShipModel().replace(mass=3.0)


def test_psd_sqrt_rejects_indefinite():
    with pytest.raises(ValueError, match="positive semi-definite"):
        psd_sqrt(np.array([[1.0, 2.0], [2.0, 1.0]]))
    S = psd_sqrt(ShipModel().discretize().Q)
    np.testing.assert_allclose(S @ S.T, ShipModel().discretize().Q, atol=1e-15)


# -- the same discretization by blocks (what the simulator propagates) ---------------------------

BLOCK_MODELS = dict(MODELS, **{
    "undamped-at-resonance": ShipModel(b=0.0, frequencies=(0.6, 0.6, 0.7)),  # c/a = 0.36: w = 0.6 is the natural frequency
    "no-restoring-force-at-rest": ShipModel(c=0.0, frequencies=(0.0, 1e-6, 0.5)),
    "one-component": ShipModel(amplitudes=(0.5,), frequencies=(0.9,), phases=(1.0,), speed=3.0, heading=2.0),
    "no-components": ShipModel(amplitudes=(), frequencies=(), phases=()),
})


@pytest.mark.parametrize("name", BLOCK_MODELS)
def test_blocks_are_the_discretization(name):
    """The closed-form blocks assemble into ShipModel.discretize()'s F (scipy's Van Loan
    exponential) to 1e-13, the ill-conditioned components (an undamped resonance, zero frequency
    without restoring force) through the 4x4 exponential fallback."""
    model = BLOCK_MODELS[name]
    blocks = discretize_blocks(model)
    F = model.discretize().F
    np.testing.assert_allclose(blocks.transition(), F, rtol=0, atol=1e-13)
    assert blocks.transition().shape == F.shape and blocks.dim_x == model.dim_x
    # the structure: the wave rows hold nothing but their own rotation
    np.testing.assert_array_equal(F[2:, :2], 0.0)
    np.testing.assert_allclose(np.abs(blocks.rotation), 1.0, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(blocks.ship, blocks.transition()[:2, :2])


def test_fallback_is_taken_exactly_where_the_closed_form_cancels():
    w = np.array([0.6, 0.61, 0.9])
    blocks = wave_blocks(1.0, 0.0, 0.36, w, 0.5)  # undamped: w = 0.6 is singular, 0.61 is fine
    assert np.all(np.isfinite(blocks.coupling))
    denom = np.abs(0.36 - w**2) * 0.5
    assert (np.sqrt(1 + w**2) >= COUPLING_CANCELLATION_LIMIT * denom).tolist() == [True, False, False]


def test_batched_blocks_equal_per_sea_discretization():
    rng = np.random.default_rng(11)
    base = ShipModel()
    for sea in (sample_random_sea(rng, 40), sample_irregular_sea(rng, 40, stiffness=0.36)):
        blocks = discretize_seas_blocks(base, sea["frequencies"], sea["speed"], sea["heading"])
        dense = discretize_seas(base, sea["amplitudes"], sea["frequencies"], sea["phases"], sea["speed"], sea["heading"])
        np.testing.assert_allclose(blocks.transition(), dense.F, rtol=0, atol=1e-13)
        np.testing.assert_array_equal(seas_initial_mean(base, sea["amplitudes"], sea["phases"]), dense.m0)
        for i in range(0, 40, 13):
            one = base.replace(amplitudes=sea["amplitudes"][i], frequencies=sea["frequencies"][i],
                               phases=sea["phases"][i], speed=sea["speed"][i], heading=sea["heading"][i]).discretize()
            np.testing.assert_allclose(blocks.transition()[i], one.F, rtol=0, atol=1e-13)


def test_coupling_phasors_are_the_ship_rows_on_the_waves():
    """``coupling @ x_w = Re(gamma @ p)`` with the phasors ``p_i = c_i + j s_i``."""
    rng = np.random.default_rng(2)
    blocks = discretize_blocks(MODELS["moving"])
    xw = rng.standard_normal(blocks.dim_x - 2)
    p = xw[1::2] + 1j * xw[0::2]
    np.testing.assert_allclose((blocks.coupling_phasors() @ p).real, blocks.coupling @ xw, rtol=0, atol=1e-15)
    # and a wave block turns p by the rotation: R_i [s, c] <-> rotation_i * (c + j s)
    R = blocks.transition()[2:4, 2:4]
    s, c = R @ xw[:2]
    assert c + 1j * s == pytest.approx(blocks.rotation[0] * p[0], abs=1e-15)
