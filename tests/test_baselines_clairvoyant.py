"""The clairvoyant Kalman filter in O(N) per step: the ship filter with the waves' known forcing.

The reference is the dense filter on each episode's own transition F (``discretize_sea_vectors``)
with the shared gains, written out as a plain loop; filterpy on the episodes' true models anchors
both. Episodes start at different steps, at block boundaries of the wave forcing and inside them.
"""

import gymnasium as gym
import numpy as np
import pytest

from baselines import make_baseline
from baselines.estimators import WAVE_BLOCK, KalmanEstimator
from baselines.filters import augmented_design, matched_design
from ship_gym.model import LinearGaussianModel, ShipModel, discretize_sea_vectors
from test_baselines_kalman import filterpy_run

N_ENVS, STEPS = 6, 125
SCHEDULE = {  # step -> the environments whose episodes start there (None: all of them)
    17: [0], WAVE_BLOCK - 1: [1], WAVE_BLOCK: [2], WAVE_BLOCK + 1: [3, 4], 63: [0, 5], 70: None,
    90: [1, 3], 70 + WAVE_BLOCK - 1: [2], 70 + WAVE_BLOCK: [4],
}
IDS = ("ShipEstimateRandomSea-v0", "ShipPredictRandomSea-v0", "ShipEstimateIrregular-v0", "ShipPredictIrregular-v0")


def record(env_id: str, steps: int = STEPS, schedule=SCHEDULE, seed: int = 5):
    """``(task, zs (T, n), starts (T, n), seas (T, n, sea size))`` of a native vector env whose
    sub-environments restart (``reset_mask``, or a reset of all) at the steps of ``schedule``."""
    venv = gym.make_vec(env_id, num_envs=N_ENVS)
    obs, _ = venv.reset(seed=seed)
    zs, starts, seas = [], [], []
    start = np.ones(N_ENVS, dtype=bool)
    actions = np.zeros(venv.action_space.shape, dtype=venv.action_space.dtype)
    for t in range(steps):
        zs.append(obs[:, 0].astype(np.float64))
        starts.append(start)
        seas.append(np.array(venv.unwrapped.sea))
        who = schedule.get(t + 1, ())
        if who is None:
            obs, _ = venv.reset(seed=seed + t)
            start = np.ones(N_ENVS, dtype=bool)
        elif len(who):
            start = np.zeros(N_ENVS, dtype=bool)
            start[who] = True
            obs, _ = venv.reset(options={"reset_mask": start})
        else:
            obs, _, term, trunc, _ = venv.step(actions)
            start = term | trunc
    task = venv.unwrapped.task
    venv.close()
    return task, np.array(zs), np.array(starts), np.array(seas)


def run(est, zs, starts, seas):
    """The estimator over the recording, seas through the privileged channel: per step the
    actions, the means (n, d), the float64 prediction (Predict ids) and the state."""
    state, out = None, []
    for z, start, sea in zip(zs, starts, seas):
        if start.any():
            idx = np.flatnonzero(start)
            est.observe_seas(idx, sea[idx])
        a, state = est.predict(z[:, None].astype(np.float32), state, start)
        q = None
        if est.horizon_steps:
            xg, _, _, waves = state
            q = est._Fh_s @ xg[:2] + waves.ahead[waves.col].real
        out.append((a, est.means(state)[0].copy(), q, state))
    return out


def dense_reference(est: KalmanEstimator, zs, starts, seas):
    """The dense filter on each episode's own F (n, d, d) with the estimator's shared gains:
    ``x(k|k) = F x + K(k) (z - H F x)`` (m0 at a start: the filter's ship prior, the episode's
    wave states) and ``q(k+h|k) = [F^h x(k|k)]_0``; per step ``(x (n, d), q (n,))``."""
    n, d, h = zs.shape[1], est.dim_x, est.horizon_steps
    F, Fh0 = np.zeros((n, d, d)), np.zeros((n, d))
    x, k = np.zeros((n, d)), np.zeros(n, dtype=np.int64)
    out = []
    for z, start, sea in zip(zs, starts, seas):
        k = np.where(start, 0, k + 1)
        x = np.einsum("nij,nj->ni", F, x)
        if start.any():
            idx = np.flatnonzero(start)
            episode = discretize_sea_vectors(est.sea_model, sea[idx])
            F[idx], Fh0[idx] = episode.F, np.linalg.matrix_power(episode.F, h)[:, 0, :]
            m0 = episode.m0.copy()
            m0[:, :2] = est.bank.m0[0, :2]
            x[idx] = m0
        K = est.gains.K[est.gains.index(k), 0, :, 0]
        x = x + K * (z - x[:, 0])[:, None]
        out.append((x.copy(), np.einsum("nj,nj->n", Fh0, x)))
    return out


@pytest.fixture(scope="module", params=IDS)
def recording(request):
    return record(request.param)


@pytest.mark.parametrize("name", ["kalman-matched", "kalman-paper", "kalman-steady-state"])
def test_structured_filter_equals_the_dense_per_episode_filter(recording, name):
    """To 1e-12 in x(k|k) and q(k+h|k) at every step, with episodes starting at different steps
    (inside a block of the wave forcing, at its last and first columns, all at once, and after)."""
    task, zs, starts, seas = recording
    est = make_baseline(name, task)
    assert est.privileged and est.clairvoyant
    ours, ref = run(est, zs, starts, seas), dense_reference(est, zs, starts, seas)
    for t, ((a, x, q, _), (x_ref, q_ref)) in enumerate(zip(ours, ref)):
        assert a.dtype == np.float32 and a.shape == (N_ENVS, est.action_dim)
        assert np.max(np.abs(x - x_ref)) <= 1e-12, (name, t)
        if est.horizon_steps:
            assert np.max(np.abs(q - q_ref)) <= 1e-12, (name, t)
            expect = q_ref[:, None]
        else:
            expect = x_ref[:, :2]
        # the float32 action is the rounding of the float64 estimate
        assert np.all(np.abs(a - expect) <= 0.5 * np.spacing(np.abs(expect).astype(np.float32)) + 1e-12), (name, t)


def test_structured_filter_equals_filterpy_on_each_episode(recording):
    """Every episode of the recording (restarts included) against filterpy on its own true model."""
    task, zs, starts, seas = recording
    est = make_baseline("kalman-matched", task)
    ours = run(est, zs, starts, seas)
    params = task.model.ship_parameters()
    checked = 0
    for i in range(N_ENVS):
        begins = list(np.flatnonzero(starts[:, i])) + [len(zs)]
        for b, e in zip(begins[:-1], begins[1:]):
            model = ShipModel.from_sea_vector(seas[b, i], **params).discretize()
            ref, _ = filterpy_run(model, zs[b:e, i])
            got = np.array([ours[t][1][i] for t in range(b, e)])
            assert np.max(np.abs(got - ref)) <= 1e-10, (i, b)
            if est.horizon_steps:
                Fh0 = np.linalg.matrix_power(model.F, est.horizon_steps)[0]
                q = np.array([ours[t][2][i] for t in range(b, e)])
                assert np.max(np.abs(q - ref @ Fh0)) <= 1e-10, (i, b)
            checked += 1
    assert checked == N_ENVS + sum(len(v) if v is not None else N_ENVS for v in SCHEDULE.values())


def test_a_returned_state_stays_valid(recording):
    """Stepping on from an old state (before a new block of the forcing, before a restart) gives
    what stepping on from it the first time gave: no array of a returned state changes."""
    task, zs, starts, seas = recording
    est = make_baseline("kalman-matched", task)
    ours = run(est, zs, starts, seas)
    for t0 in (WAVE_BLOCK - 3, 60):
        state = ours[t0][3]
        for t in range(t0 + 1, t0 + 12):
            if starts[t].any():
                idx = np.flatnonzero(starts[t])
                est.observe_seas(idx, seas[t][idx])
            a, state = est.predict(zs[t][:, None].astype(np.float32), state, starts[t])
            assert np.array_equal(a, ours[t][0]), (t0, t)
            assert np.array_equal(est.means(state)[0], ours[t][1]), (t0, t)


def test_belief_and_weights_of_the_clairvoyant_filter(recording):
    task, zs, starts, seas = recording
    est = make_baseline("kalman-matched", task)
    *_, (a, x, _, state) = run(est, zs, starts, seas)
    mean, cov = est.belief(state)
    d = est.dim_x
    assert mean.shape == (N_ENVS, d) and cov.shape == (N_ENVS, d, d)
    assert np.array_equal(mean, x)
    assert np.all(cov[:, 2:, :] == 0) and np.all(cov[:, :, 2:] == 0)  # the waves are known
    rows = est.gains.index(state[1])
    assert np.array_equal(cov[:, :2, :2], est.gains.P_post[rows, 0][:, :2, :2])
    assert np.array_equal(est.weights(state), np.ones((1, N_ENVS)))


def test_a_single_environment_equals_its_column_of_the_batch():
    """n = 1 (SB3's unbatched observation) runs the same arithmetic as one column of a batch."""
    task, zs, starts, seas = record("ShipPredictIrregular-v0", steps=50, schedule={})
    est = make_baseline("kalman-matched", task)
    batch = run(est, zs, starts, seas)
    state = None
    for t in range(len(zs)):
        if t == 0:
            est.observe_seas([0], seas[0][:1])
        a, state = est.predict(zs[t][:1].astype(np.float32), state)
        assert a.shape == (1,)
        assert abs(float(a[0]) - float(batch[t][0][0, 0])) <= np.spacing(abs(a[0]))
        assert np.max(np.abs(est.means(state)[0, 0] - batch[t][1][0])) <= 1e-12


def test_initial_state_then_episode_starts_equals_a_fresh_state(recording):
    """``initial_state(n)`` and a partial then a full start: the started environments get their
    seas, the others filter from zero with no waves (as from a bank's initial state) until they
    start; after the full start the run is the fresh one."""
    task, zs, starts, seas = recording
    est = make_baseline("kalman-matched", task)
    fresh = run(est, zs[:45], starts[:45], seas[:45])
    state = est.initial_state(N_ENVS)
    some = np.arange(N_ENVS) < 2
    est.observe_seas(np.flatnonzero(some), seas[0][some])
    _, state = est.predict(zs[0][:, None].astype(np.float32), state, some)
    assert np.all(est.means(state)[0, ~some, 2:] == 0)
    for t in range(45):
        if starts[t].any():
            idx = np.flatnonzero(starts[t])
            est.observe_seas(idx, seas[t][idx])
        a, state = est.predict(zs[t][:, None].astype(np.float32), state, starts[t])
        assert np.array_equal(a, fresh[t][0]) and np.array_equal(est.means(state)[0], fresh[t][1]), t


def test_bad_input_is_refused():
    task, zs, starts, seas = record("ShipEstimateRandomSea-v0", steps=2, schedule={})
    est = make_baseline("kalman-matched", task)
    with pytest.raises(ValueError, match="sea vectors must be shaped"):
        est.observe_seas(np.arange(N_ENVS), seas[0][:, :-1])
        est.predict(zs[0][:, None], None)
    irregular = record("ShipEstimateIrregular-v0", steps=1, schedule={})[3][0]
    with pytest.raises(ValueError, match="the episode's model has 26 states, the filter 8"):
        est.observe_seas(np.arange(N_ENVS), irregular)
        est.predict(zs[0][:, None], None)
    with pytest.raises(ValueError, match="needs each episode's sea"):
        est.predict(zs[0][:, None], None)
    with pytest.raises(ValueError, match="wave states known"):
        KalmanEstimator("augmented", LinearGaussianModel.stack([augmented_design(task)]), privileged=True,
                        sea_model=task.model)
    with pytest.raises(ValueError, match="ship block differs"):
        KalmanEstimator("other ship", LinearGaussianModel.stack([matched_design(task)]), privileged=True,
                        sea_model=task.model.replace(c=0.5))
