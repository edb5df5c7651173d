"""The batched Kalman core (baselines.kalman) and the filter bank against filterpy, and its numerics."""

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter, MMAEFilterBank

from baselines.estimators import KalmanEstimator, mixture_moments
from baselines.kalman import (
    GainSequence,
    check_psd,
    covariance_support,
    kf_predict,
    kf_update,
    predict_ahead,
    riccati_step,
    steady_state_covariance,
    validate_model,
)
from ship_gym.model import LinearGaussianModel, ShipModel, simulate

TOL = 1e-9


def random_model(rng, d=4, m=1) -> LinearGaussianModel:
    """A random stable model with full-rank noise (no ship structure)."""
    A = rng.standard_normal((d, d))
    F = 0.95 * A / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.standard_normal((d, d))
    C = rng.standard_normal((d, d))
    return LinearGaussianModel(F, rng.standard_normal((m, d)), 0.1 * B @ B.T, np.eye(m) * 0.3 + 0.0,
                               rng.standard_normal(d), C @ C.T)


def filterpy_run(model: LinearGaussianModel, zs: np.ndarray):
    """filterpy KalmanFilter with the estimator timing: update z(0), then predict + update."""
    kf = KalmanFilter(dim_x=model.dim_x, dim_z=model.dim_z)
    kf.F, kf.H, kf.Q, kf.R = model.F.copy(), model.H.copy(), model.Q.copy(), model.R.copy()
    kf.x, kf.P = model.m0.copy()[:, None], model.P0.copy()
    xs, Ps = [], []
    for k, z in enumerate(zs):
        if k:
            kf.predict()
        kf.update(np.atleast_1d(z))
        xs.append(kf.x[:, 0].copy())
        Ps.append(kf.P.copy())
    return np.array(xs), np.array(Ps)


@pytest.mark.parametrize("m", [1, 2])
def test_pure_functions_match_filterpy(m):
    rng = np.random.default_rng(1)
    model = random_model(rng, d=4, m=m)
    _, zs = simulate(model, 3, 60, rng)
    x = np.tile(model.m0, (3, 1))
    P = np.tile(model.P0, (3, 1, 1))
    for k in range(zs.shape[1]):
        if k:
            x, P = kf_predict(x, P, model.F, model.Q)
        x, P, nu, S = kf_update(x, P, zs[:, k], model.H, model.R)
        if k == 0:
            xs = [x]
        else:
            xs.append(x)
    xs = np.stack(xs, axis=1)
    for e in range(3):
        ref_x, ref_P = filterpy_run(model, zs[e])
        assert np.max(np.abs(xs[e] - ref_x)) <= TOL
        assert np.max(np.abs(P[e] - ref_P[-1])) <= TOL


def test_predict_ahead_matches_filterpy():
    rng = np.random.default_rng(2)
    model = random_model(rng)
    kf = KalmanFilter(dim_x=4, dim_z=1)
    kf.F, kf.Q = model.F, model.Q
    kf.x, kf.P = model.m0[:, None].copy(), model.P0.copy()
    for _ in range(4):
        kf.predict()
    x, P = predict_ahead(model.m0, model.P0, model.F, model.Q, 4)
    assert np.max(np.abs(x - kf.x[:, 0])) <= TOL and np.max(np.abs(P - kf.P)) <= TOL
    Fh = model.transition_power(4)
    assert np.allclose(x, Fh @ model.m0, atol=1e-12)
    with pytest.raises(ValueError, match="horizon"):
        predict_ahead(model.m0, model.P0, model.F, model.Q, -1)


def test_shared_gain_estimator_matches_filterpy_on_the_paper_sea():
    """kalman-matched's path (shared gains, one matmul for the means) vs filterpy, random trajectories."""
    model = ShipModel().discretize()
    rng = np.random.default_rng(3)
    n, T = 8, 200
    _, zs = simulate(model, n, T - 1, rng)
    est = KalmanEstimator("kalman-matched", LinearGaussianModel.stack([model]))
    state = None
    got = []
    for k in range(T):
        a, state = est.predict(zs[:, k].astype(np.float32), state)
        assert a.dtype == np.float32 and a.shape == (n, 2)
        got.append(est.means(state)[0].copy())
    got = np.stack(got, axis=1)
    for e in range(n):
        # the estimator sees the float32 observation, as from the env
        ref_x, ref_P = filterpy_run(model, zs[e].astype(np.float32).astype(np.float64))
        assert np.max(np.abs(got[e] - ref_x)) <= TOL
    P_post = est.gains.P_post[est.gains.index(np.array([T - 1]))][0, 0]
    assert np.max(np.abs(P_post - ref_P[-1])) <= TOL


def test_gain_sequence_converges_to_the_dare():
    model = ShipModel().discretize()
    g = GainSequence(model.F, model.H, model.Q, model.R, model.P0)
    g.index(np.array([500]))
    assert g.converged and len(g) < 500
    S = covariance_support(model.F, model.Q, model.P0)
    assert list(S) == [0, 1]  # the wave states of the paper sea are known: the covariance is the ship block
    P = steady_state_covariance(model.F[:2, :2], model.H[:, :2], model.Q[:2, :2], model.R)
    assert np.max(np.abs(g.P_prior[-1][:2, :2] - P)) <= 1e-10
    assert np.all(g.P_prior[:, 2:, :] == 0) and np.all(g.P_prior[:, :, 2:] == 0)
    steady = GainSequence(model.F, model.H, model.Q, model.R, model.P0, steady=True)
    assert np.max(np.abs(steady.K[0] - g.K[-1])) <= 1e-10


def test_bank_equals_filterpy_mmae_state_estimate():
    """Three hypotheses (paper sea at three frequencies), no floor; filterpy's weights are linear-space,
    so the case is chosen short enough that none underflows. filterpy's P is wrong: x only."""
    base = ShipModel()
    models = [base.replace(frequencies=np.full(3, w), wave_prior_var=0.2).discretize() for w in (0.6, np.pi / 4, 1.0)]
    truth = base.discretize()
    rng = np.random.default_rng(4)
    _, zs = simulate(truth, 1, 40, rng)
    zs = zs[0, :, 0].astype(np.float32).astype(np.float64)
    est = KalmanEstimator("lainiotis", LinearGaussianModel.stack(models), weight_floor=0.0)
    filters = []
    for m in models:
        kf = KalmanFilter(dim_x=m.dim_x, dim_z=1)
        kf.F, kf.H, kf.Q, kf.R = m.F, m.H, m.Q, m.R
        kf.x, kf.P = m.m0[:, None].copy(), m.P0.copy()
        filters.append(kf)
    bank = MMAEFilterBank(filters, np.full(3, 1 / 3), dim_x=models[0].dim_x)
    state = None
    for k, z in enumerate(zs):
        if k:
            bank.predict()
        bank.update(np.array([z]))
        a, state = est.predict(np.array([[z]]), state)
        assert np.min(bank.p) > 1e-200
        assert np.max(np.abs(est.weights(state)[:, 0] - bank.p)) <= 1e-9
        mean, _ = est.belief(state)
        assert np.max(np.abs(mean[0] - bank.x[:, 0])) <= TOL
        assert np.max(np.abs(a[0] - bank.x[:2, 0])) <= 1e-5  # float32 action
    # the mixture covariance, computed correctly (filter by filter)
    w = est.weights(state)[:, 0]
    xs = est.means(state)[:, 0]
    Ps = [f.P for f in filters]
    ref = sum(wi * (Pi + np.outer(xi - mean[0], xi - mean[0])) for wi, xi, Pi in zip(w, xs, Ps))
    _, cov = est.belief(state)
    assert np.max(np.abs(cov[0] - ref)) <= TOL


def test_floor_lets_a_hypothesis_recover():
    """The sea changes at step 100: with the floor the new sea's hypothesis takes over within 30
    steps; in plain log space (no floor) it must first repay the 100 steps of evidence against it."""
    base = ShipModel()
    models = [base.replace(frequencies=np.full(3, w)).discretize() for w in (0.5, 1.1)]
    bank = LinearGaussianModel.stack(models)
    rng = np.random.default_rng(5)
    _, z1 = simulate(models[0], 1, 199, rng)
    _, z2 = simulate(models[1], 1, 199, rng)
    zs = np.concatenate([z1[0, :100], z2[0, 100:]]).astype(np.float32)
    for floor, recovered in ((1e-4, True), (0.0, False)):
        est = KalmanEstimator("bank", bank, weight_floor=floor)
        state = None
        for z in zs[:130]:
            _, state = est.predict(z[None], state)
        w = est.weights(state)[:, 0]
        assert (w[1] > 0.9) if recovered else (w[1] < 0.01)


@pytest.mark.slow
def test_covariance_symmetric_psd_for_a_million_steps():
    """Joseph form, as the shared gains run it: 10^6 Riccati steps of an augmented filter, the hard
    case (a noise-free unknown wave amplitude/phase: P -> 0 there like 1/k, never stationary). The
    matched and bank filters become stationary within a few hundred steps and stay there."""
    m = ShipModel(amplitudes=(1.2,), frequencies=(np.pi / 4,), phases=(0.0,), wave_prior_var=0.7).discretize()
    P = m.P0
    worst_asym = 0.0
    for k in range(1_000_000):
        K, S, P_post, P = riccati_step(P, m.F, m.H, m.Q, m.R)
        if k % 50_000 == 0:
            worst_asym = max(worst_asym, np.abs(P_post - P_post.T).max(), np.abs(P - P.T).max())
            check_psd(P_post)
            check_psd(P)
    assert worst_asym == 0.0
    check_psd(P_post)
    check_psd(P)
    assert np.all(np.isfinite(P)) and S[0, 0] >= m.R[0, 0]
    assert np.trace(P_post[2:, 2:]) < 1e-5  # the wave amplitude and phase were learnt
    for design in (ShipModel().discretize(),):
        g = GainSequence(design.F, design.H, design.Q, design.R, design.P0)
        rows = g.index(np.array([1_000_000]))
        assert g.converged and rows[0] < 1000
        check_psd(g.P_post)


def test_bad_models_and_observations_raise_clearly():
    model = ShipModel().discretize()
    Q_bad = model.Q.copy()
    Q_bad[0, 0] = -1.0
    bad = LinearGaussianModel(model.F, model.H, Q_bad, model.R, model.m0, model.P0)
    with pytest.raises(ValueError, match="Q.*positive semi-definite"):
        validate_model(bad)
    with pytest.raises(ValueError, match="positive semi-definite"):
        KalmanEstimator("bad", LinearGaussianModel.stack([bad]))
    asym = model.P0.copy()
    asym[0, 1] = 0.5
    with pytest.raises(ValueError, match="P0.*not symmetric"):
        validate_model(LinearGaussianModel(model.F, model.H, model.Q, model.R, model.m0, asym))
    with pytest.raises(ValueError, match="R"):
        validate_model(LinearGaussianModel(model.F, model.H, model.Q, np.zeros((1, 1)), model.m0, model.P0))
    est = KalmanEstimator("kalman-matched", LinearGaussianModel.stack([model]))
    for obs in (np.zeros((4, 2)), np.zeros((2,)), np.zeros((4, 1, 1)), np.zeros((0, 1))):
        with pytest.raises(ValueError, match="observation must be"):
            est.predict(obs)
    with pytest.raises(ValueError, match="NaN"):
        est.predict(np.array([[np.nan]]))
    _, state = est.predict(np.zeros((4, 1)))
    with pytest.raises(ValueError, match="4 environments"):
        est.predict(np.zeros((3, 1)), state)
    with pytest.raises(ValueError, match="episode_start"):
        est.predict(np.zeros((4, 1)), state, np.zeros(3, dtype=bool))


def test_mixture_moments_of_one_component_is_that_component():
    rng = np.random.default_rng(6)
    x = rng.standard_normal((1, 5, 3))
    B = rng.standard_normal((1, 5, 3, 3))
    P = B @ np.swapaxes(B, -1, -2)
    mean, cov = mixture_moments(np.ones((1, 5)), x, P)
    assert np.allclose(mean, x[0]) and np.allclose(cov, P[0])


def test_innovation_loglik_is_the_gaussian_log_density():
    from scipy.stats import multivariate_normal

    from baselines.kalman import innovation_loglik

    rng = np.random.default_rng(8)
    for m in (1, 3):
        B = rng.standard_normal((m, m))
        S = B @ B.T + np.eye(m)
        nu = rng.standard_normal(m)
        assert np.isclose(innovation_loglik(nu, S), multivariate_normal(np.zeros(m), S).logpdf(nu), rtol=1e-12)


def test_log_sum_exp_is_scipys_arithmetic_without_its_dispatch():
    """The normaliser of bayes and lainiotis: the same bits as scipy.special.logsumexp (the
    largest term factored out), ties, -inf terms and non-finite axes included."""
    from scipy.special import logsumexp

    from baselines.kalman import log_sum_exp

    rng = np.random.default_rng(3)
    odd = rng.normal(size=(6, 7))
    odd[0, :3] = odd[0].max() + 1.0  # a tie for the largest
    odd[1, 2] = -np.inf
    odd[2] = -np.inf  # an axis of -inf: log 0
    odd[3, 1] = np.inf
    odd[4, 0] = np.nan
    odd[5] = 800.0  # exp overflows: factored out, it does not
    for a in (rng.normal(size=(20, 1024)) * 50, np.round(rng.normal(size=(30, 64)), 1), odd):
        for axis in (0, -1):
            got = log_sum_exp(a, axis=axis)
            assert got.shape == tuple(1 if i == axis % a.ndim else s for i, s in enumerate(a.shape))
            np.testing.assert_array_equal(got, logsumexp(a, axis=axis, keepdims=True))
    assert log_sum_exp(np.log([1.0, 2.0, 3.0]))[0] == pytest.approx(np.log(6.0), rel=1e-15)
    assert log_sum_exp(odd, axis=-1)[5, 0] == pytest.approx(800.0 + np.log(7.0), rel=1e-15)
    assert log_sum_exp(odd, axis=-1)[2, 0] == -np.inf and np.isnan(log_sum_exp(odd, axis=-1)[4, 0])
