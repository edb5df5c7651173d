"""bayes, the Rao-Blackwellized particle filter not told the sea: exactness, rows, resets, seeds, priors."""

from concurrent.futures import ThreadPoolExecutor

import gymnasium as gym
import numpy as np
import pytest

import ship_gym
from baselines import BASELINE_NAMES, make_baseline
from baselines.bayes import BayesEstimator, IrregularSea, RandomSea, harmonic_blocks
from baselines.kalman import innovation_loglik, kf_predict, kf_update
from ship_gym.arena import evaluate
from ship_gym.model import ShipModel, discretize_seas
from ship_gym.task import task_of
from ship_gym.waves import encounter_frequency, irregular_sea_components


def _observations(env_id, n, T, seed=0):
    """Real measurements of ``n`` episodes (``z (T, n, 1)`` float32) from the id's vector env."""
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=seed)
    act = np.zeros((n,) + venv.single_action_space.shape, dtype=np.float32)
    z = [obs]
    for _ in range(T - 1):
        obs, *_ = venv.step(act)
        z.append(obs)
    venv.close()
    return np.stack(z)


def _run(est, z, starts=None):
    state, out = None, []
    for t in range(len(z)):
        a, state = est.predict(z[t], state, None if starts is None else starts[t])
        out.append(a)
    return np.stack(out), state


@pytest.mark.parametrize("env_id", ["ShipEstimate-v0", "ShipPredict-v0"])
def test_paper_sea_is_kalman_matched(env_id):
    """The paper sea is known: bayes is one particle on the exact prior, the matched filter to round-off,
    with staggered episode starts."""
    task = task_of(env_id)
    est, ref = make_baseline("bayes", task, particles=64), make_baseline("kalman-matched", task)
    assert est.n_particles == 1 and not est.privileged
    n, T = 3, 120
    z = _observations(env_id, n, T, seed=4)
    starts = np.zeros((T, n), dtype=bool)
    starts[0] = True
    starts[40, 1] = starts[77, 2] = True
    s1 = s2 = None
    for t in range(T):
        a1, s1 = est.predict(z[t], s1, starts[t])
        a2, s2 = ref.predict(z[t], s2, starts[t])
        mine = est.particle_means(s1)[:, :, 0].T
        assert np.max(np.abs(mine - ref.means(s2)[0, :, :2])) <= 1e-9, t
        assert np.allclose(a1, a2, rtol=0, atol=1e-6), t


def test_factorised_filter_is_the_full_state_kalman_filter():
    """Each particle's filter is the Kalman filter of the whole state [q, q', s_i, c_i] on its own
    F(theta) (kf_predict / kf_update of the core), also across a move that changes theta mid-episode:
    means, log-weight differences and the mixture prediction."""
    task = task_of("ShipPredictRandomSea-v0")
    est = BayesEstimator(task, 3, ess_threshold=0.0, seed=5, dtype="float64")
    n, P, T, t_move = 2, 3, 50, 25
    z = np.random.default_rng(3).normal(0.0, 1.0, (T, n, 1))
    state, acts, means, log_w, phis = None, [], [], [], []
    for t in range(T):
        if t == t_move:  # a move: new theta for every particle, the filter's statistics kept
            new = est.sea.draw(np.random.default_rng(9), (n, P))
            state.phi[...] = new
            est._set_blocks(state, np.arange(n), new)
        a, state = est.predict(z[t], state, np.ones(n, dtype=bool) if t == 0 else None)
        acts.append(a[:, 0])
        means.append(est.particle_means(state).copy())
        log_w.append(state.log_w.copy())
        if t in (0, t_move):
            phis.append(state.phi.copy())

    def models(phi):
        p = est.sea.natural(phi)
        f = np.moveaxis(p["frequencies"], 0, -1).reshape(-1, 3)
        u = p["u"].reshape(-1)
        return discretize_seas(task.model, np.ones_like(f), f, np.zeros_like(f), np.abs(u), np.where(u < 0, np.pi, 0.0))

    before, after = models(phis[0]), models(phis[1])
    m0 = np.zeros(8)
    P0 = np.diag([1.0, 1.0] + [est.sea._var[0]] * 6)
    for e in range(n):
        total, pred = np.zeros(P), np.zeros((T, P))
        for j in range(P):
            x, C = m0.copy(), P0.copy()
            for t in range(T):
                if t:
                    x, C = kf_predict(x, C, (before if t < t_move else after).F[e * P + j], before.Q)
                x, C, nu, S = kf_update(x, C, z[t, e], before.H, before.R)
                total[j] += innovation_loglik(nu, S)
                assert np.max(np.abs(x[:2] - means[t][:, e, j])) <= 1e-9
                Fh = np.linalg.matrix_power((before if t < t_move else after).F[e * P + j], 4)
                pred[t, j] = (Fh @ x)[0]
        lw = log_w[-1][e]
        assert np.max(np.abs((lw - lw[0]) - (total - total[0]))) <= 1e-8
        for t in range(T):
            assert abs(np.exp(log_w[t][e]) @ pred[t] - acts[t][e]) <= 1e-5


def test_closed_form_blocks_are_the_discretization():
    rng = np.random.default_rng(1)
    base = ShipModel()
    w = rng.uniform(0.02, 2.5, (6, 3))
    lgm = discretize_seas(base, np.ones((6, 3)), w, np.zeros((6, 3)), np.zeros(6), np.zeros(6))
    for steps in (1, 4):
        cs, sn, F = harmonic_blocks(base, w, steps)
        for e in range(6):
            Fh = np.linalg.matrix_power(lgm.F[e], steps)
            for i in range(3):
                blk = slice(2 + 2 * i, 4 + 2 * i)
                assert np.allclose(Fh[0:2, blk], F[:, :, e, i], rtol=0, atol=1e-13)
                assert np.allclose(Fh[blk, blk], [[cs[e, i], sn[e, i]], [-sn[e, i], cs[e, i]]], rtol=0, atol=1e-13)
    # an undamped ship at resonance: the matrix exponential takes over
    undamped = ShipModel(b=0.0)
    w = np.array([0.6, 0.3])
    _, _, F = harmonic_blocks(undamped, w)
    ref = undamped.replace(amplitudes=(1, 1), frequencies=tuple(w), phases=(0, 0)).discretize().F
    assert np.allclose(F[:, :, 0], ref[0:2, 2:4], atol=1e-12) and np.allclose(F[:, :, 1], ref[0:2, 4:6], atol=1e-12)


def test_rows_never_mix():
    """Changing one episode's measurements changes nothing in the others, bit for bit, resampling
    and moves included."""
    env_id = "ShipPredictRandomSea-v0"
    z = _observations(env_id, 3, 80, seed=2)
    other = z.copy()
    other[:, 1] = np.random.default_rng(0).normal(0.0, 1.0, other[:, 1].shape)
    a, sa = _run(make_baseline("bayes", task_of(env_id), particles=64), z)
    b, sb = _run(make_baseline("bayes", task_of(env_id), particles=64), other)
    assert np.array_equal(a[:, [0, 2]], b[:, [0, 2]])
    assert not np.array_equal(a[:, 1], b[:, 1])
    assert np.array_equal(sa.log_w[[0, 2]], sb.log_w[[0, 2]])


def test_one_estimator_serves_beliefs_in_turn_and_threads_at_once():
    """predict's scratch arrays carry nothing from one call to the next: one estimator stepping two
    beliefs in turn, or running them from two threads at once, gives each what an estimator of its
    own gives, bit for bit."""
    env_id = "ShipPredictRandomSea-v0"
    task = task_of(env_id)
    zs = [_observations(env_id, 4, 60, seed=s) for s in (1, 2)]
    want = [_run(make_baseline("bayes", task, particles=256), z)[0] for z in zs]
    est = make_baseline("bayes", task, particles=256)
    states, got = [None, None], [[], []]
    for t in range(60):
        for i, z in enumerate(zs):
            a, states[i] = est.predict(z[t], states[i])
            got[i].append(a)
    assert all(np.array_equal(np.stack(g), w) for g, w in zip(got, want))
    with ThreadPoolExecutor(2) as pool:
        runs = [pool.submit(_run, est, z) for z in zs]
        assert all(np.array_equal(run.result()[0], w) for run, w in zip(runs, want))


def test_episode_start_resets_a_row():
    """After an episode_start, a row's output no longer depends on its measurements before it; the
    other rows run on undisturbed."""
    env_id = "ShipEstimateIrregular-v0"
    T, t0 = 60, 25
    z = _observations(env_id, 2, T, seed=5)
    starts = np.zeros((T, 2), dtype=bool)
    starts[t0, 1] = True
    history = z.copy()
    history[:t0, 1] += np.float32(0.7)
    task = task_of(env_id)
    a, sa = _run(make_baseline("bayes", task, particles=32), z, starts)
    b, sb = _run(make_baseline("bayes", task, particles=32), history, starts)
    c, _ = _run(make_baseline("bayes", task, particles=32), z)  # no restart
    assert not np.array_equal(a[:t0, 1], b[:t0, 1])
    assert np.array_equal(a[t0:, 1], b[t0:, 1]) and np.array_equal(sa.phi, sb.phi)
    assert np.array_equal(a[:, 0], c[:, 0])
    assert sa.k.tolist() == [T - 1, T - 1 - t0]


def test_deterministic_for_a_seed_and_state_none_restarts():
    env_id = "ShipEstimateRandomSea-v0"
    z = _observations(env_id, 2, 50, seed=1)
    task = task_of(env_id)
    a, _ = _run(BayesEstimator(task, 48, seed=3), z)
    b, _ = _run(BayesEstimator(task, 48, seed=3), z)
    c, _ = _run(BayesEstimator(task, 48, seed=4), z)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    est = BayesEstimator(task, 48, seed=3)
    _run(est, z[:10])
    d, _ = _run(est, z)  # a fresh state restarts the random stream
    assert np.array_equal(a, d)


def test_particles_are_drawn_from_the_public_prior_and_stay_in_it():
    task = task_of("ShipPredictRandomSea-v0")
    sea = RandomSea(task)
    p = sea.natural(sea.draw(np.random.default_rng(0), (40, 1000)))
    r = task.sea_prior
    w, u = p["frequencies"], p["u"]
    assert np.all((w >= r["frequency"][0]) & (w <= r["frequency"][1])) and np.all(np.diff(w, axis=0) >= 0)
    assert np.all(np.abs(u) <= r["speed"][1])
    # the env's distribution: iid uniform frequencies (here sorted), u = v cos(chi) with E[u^2] = E[v^2] / 2
    assert abs(w.mean() - np.mean(r["frequency"])) < 0.01
    assert abs(np.mean(u**2) - r["speed"][1] ** 2 / 6) < 0.2 and abs(u.mean()) < 0.05
    irr_task = task_of("ShipPredictIrregular-v0")
    irr = IrregularSea(irr_task)
    q = irr.natural(irr.draw(np.random.default_rng(0), (40, 1000)))
    ir = irr_task.sea_prior
    for key in ("hs", "tp"):
        assert np.all((q[key] >= ir[key][0]) & (q[key] <= ir[key][1]))
    # after moves (a run with resampling), every particle is still inside the prior's support
    for env_id in ("ShipPredictRandomSea-v0", "ShipPredictIrregular-v0"):
        est = make_baseline("bayes", task_of(env_id), particles=64)
        _, state = _run(est, _observations(env_id, 4, 120, seed=8))
        p = est.parameters(state)
        prior = task_of(env_id).sea_prior
        assert np.all(np.abs(p["u"]) <= prior["speed"][1])
        if "frequencies" in p:
            f = p["frequencies"]
            assert np.all((f >= prior["frequency"][0]) & (f <= prior["frequency"][1]))
        else:
            assert np.all((p["hs"] >= prior["hs"][0]) & (p["hs"] <= prior["hs"][1]))
            assert np.all((p["tp"] >= prior["tp"][0]) & (p["tp"] <= prior["tp"][1]))


def test_irregular_components_are_the_envs_band_construction():
    task = task_of("ShipEstimateIrregular-v0")
    sea = IrregularSea(task)
    hs, tp, u = np.array([[1.5, 3.9]]), np.array([[7.5, 13.0]]), np.array([[-6.0, 2.0]])
    phi = np.stack([sea.hs.to_phi(hs), sea.tp.to_phi(tp), sea.u.to_phi(u)])
    we, var, _ = sea.components(phi)
    freqs, _, amps = irregular_sea_components(sea.natural(phi)["hs"], sea.natural(phi)["tp"], 12,
                                              stiffness=task.model.c)
    assert np.allclose(np.moveaxis(amps, -1, 0) ** 2 / 2, var)
    assert np.allclose(encounter_frequency(np.moveaxis(freqs, -1, 0), sea.natural(phi)["u"], 0.0), we)
    assert np.allclose(sea.natural(phi)["hs"], hs) and np.allclose(sea.natural(phi)["u"], u)


def test_beats_the_mismatched_filter_on_random_seas():
    db = {name: evaluate(lambda task, name=name: make_baseline(name, task, **({"particles": 128} if name == "bayes" else {})),
                         "ShipEstimateRandomSea-v0", episodes=10, oracle=False).position_mse_db
          for name in ("bayes", "kalman-mismatched")}
    assert db["bayes"] < db["kalman-mismatched"] - 2.0, db


@pytest.mark.parametrize("env_id", ship_gym.ENV_IDS)
def test_shapes_dtypes_and_registration(env_id):
    assert "bayes" in BASELINE_NAMES
    task = task_of(env_id)
    est = make_baseline("bayes", task, particles=8)
    assert est.name == "bayes" and est.env_id == env_id and est.privileged is False and est.task is task
    d = 2 if task.horizon_steps == 0 else 1
    a, state = est.predict(np.zeros((4, 1), dtype=np.float32))
    assert a.shape == (4, d) and a.dtype == np.float32
    a, state = est.predict(np.ones((4, 1), dtype=np.float32), state, np.zeros(4, dtype=bool))
    assert a.shape == (4, d) and np.all(np.isfinite(a))
    single, _ = est.predict(np.zeros(1, dtype=np.float32))
    assert single.shape == (d,) and single.dtype == np.float32
    with pytest.raises(ValueError, match="BayesBelief"):
        est.predict(np.zeros((3, 1), dtype=np.float32), state)
    with pytest.raises(ValueError, match="particles"):
        make_baseline("bayes", task, particles=0)
    with pytest.raises(ValueError, match="particles is an argument of bayes"):
        make_baseline("lainiotis", task, particles=8)
    if task.sea_kind != "paper":
        assert make_baseline("bayes", env_id).n_particles > 8
