"""Measured seas: the records, their excitation, the split, the recorded ids and their oracle."""

import importlib.metadata
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import scipy.integrate
from scipy import stats

import ship_gym
from baselines import make_baseline
from ship_gym import records
from ship_gym.data import play_episodes
from ship_gym.envs.recorded import SEA_HEADER
from ship_gym.model import ShipModel, first_order_hold
from ship_gym.task import EVAL_SEED, task_of
from ship_gym.waves import GRAVITY, IRREGULAR_SEA_DRAFT

C, DT, W = 0.36, 0.5, 200


def _raw(rec: records.Record) -> np.ndarray:
    """The record's elevation column straight from its file in the installed distribution."""
    path = importlib.metadata.distribution("py3wafo").locate_file(f"wafo/data/{rec.file}")
    return np.loadtxt(path)[:, rec.column]


def test_the_records_are_read_as_they_are_in_the_files():
    for rec in records.RECORDS:
        zeta, raw = records.load_elevation(rec.name), _raw(rec)
        assert zeta.shape == raw.shape
        finite = np.isfinite(zeta)
        np.testing.assert_array_equal(zeta[finite], raw[finite])
    gap = ~np.isfinite(records.load_elevation("gullfaks"))
    # the 20 minutes that gfaks89 lacks (20:00-20:20, 2.5 Hz), filled in by gfaksr89, are a gap here
    assert gap.sum() == 3000 and np.array_equal(np.flatnonzero(gap), np.arange(27000, 30000))
    assert all(np.isfinite(records.load_elevation(n)).all() for n in ("yura", "sea"))


def test_a_window_equals_the_transfer_of_a_direct_slice_of_the_file():
    """At the record's own rate (Yura, 1 Hz) the excitation of a window is the Froude-Krylov
    transfer of the file's piece, computed here directly, sliced at the window's start time."""
    rec = records.record("yura")
    venv = gym.make_vec("ShipEstimateRecorded-v0", num_envs=64, vectorization_mode="vector_entry_point", dt=rec.dt)
    _, info = venv.reset(seed=EVAL_SEED)
    raw = _raw(rec)
    yura = list(records.RECORDS).index(rec)
    checked = 0
    for sea in info["sea"]:
        if int(sea[0]) != yura:
            continue
        (first, stop), = records.pieces("yura", "eval")
        piece = raw[first:stop] - raw[first:stop].mean()
        n_pad = 2 * piece.size
        w = 2 * np.pi * np.fft.rfftfreq(n_pad, rec.dt)
        u = np.fft.irfft(np.fft.rfft(piece, n_pad) * C * np.exp(-w**2 * IRREGULAR_SEA_DRAFT / GRAVITY), n_pad)
        i0 = round(sea[1] / rec.dt) - first
        np.testing.assert_allclose(sea[SEA_HEADER:], u[i0:i0 + W + 1], rtol=0, atol=1e-12)
        checked += 1
    assert checked > 20


@pytest.mark.parametrize("dt_record", [0.4, 1.0, 0.25])
def test_the_transfer_of_a_pure_sinusoid_has_its_analytic_amplitude_and_phase(dt_record):
    """A synthetic record ``sin(w t + b)`` at each record's rate, brought to dt = 0.5 s: inside the
    piece the excitation is ``c exp(-w^2 T / g) sin(w t + b)`` (fitted amplitude and phase)."""
    w, b, n = 0.7, 0.3, 6000
    t = np.arange(n) * dt_record
    u = records.froude_krylov(np.sin(w * t + b), dt_record, DT, C)
    tt = np.arange(u.size) * DT
    inside = slice(int(60 / DT), u.size - int(60 / DT))
    design = np.stack([np.sin(w * tt), np.cos(w * tt)], axis=1)[inside]
    (s, c), *_ = np.linalg.lstsq(design, u[inside], rcond=None)
    amplitude, phase = np.hypot(s, c), np.arctan2(c, s)
    expected = C * np.exp(-w**2 * IRREGULAR_SEA_DRAFT / GRAVITY)
    assert amplitude == pytest.approx(expected, rel=2e-5)
    assert phase == pytest.approx(b, abs=2e-5)
    assert u.size == int((n - 1) * dt_record / DT) + 1


def test_a_component_above_the_env_nyquist_frequency_is_removed_not_aliased():
    """A 1.5 Hz wave in a 4 Hz record, brought to 2 Hz (Nyquist 1 Hz) with no transfer (T = 0):
    its alias at 0.5 Hz, full amplitude in a plain decimation, is absent (what remains is the
    leakage of a record cut off mid-wave, 2e-4)."""
    t = np.arange(8000) * 0.25
    zeta = np.sin(2 * np.pi * 1.5 * t + 0.4)
    u = records.froude_krylov(zeta, 0.25, DT, 1.0, draft=0.0)
    assert np.abs(zeta[::2][200:-200]).max() > 0.9  # what aliasing would leave
    assert np.abs(u[200:-200]).max() < 1e-3


def test_no_window_crosses_a_gap_or_the_split():
    edge = int(np.ceil(records.EDGE_SECONDS / DT))
    ends = {}
    for split in records.SPLITS:
        e = records.split_excitation(split, C, DT, W)
        for index, rec in enumerate(records.RECORDS):
            zeta = records.load_elevation(rec.name)
            cut = int(np.floor(records.TRAIN_FRACTION * zeta.size)) * rec.dt
            t0 = e.time[e.record == index]
            t1 = t0 + W * DT
            assert t0.size > 0
            # every sample the window's excitation was computed from (the window +- the edge) is measured
            first = np.floor((t0 - edge * DT) / rec.dt).astype(int)
            last = np.ceil((t1 + edge * DT) / rec.dt).astype(int)
            nan_before = np.concatenate([[0], np.cumsum(~np.isfinite(zeta))])
            assert np.all(first >= 0) and np.all(last < zeta.size)
            assert np.all(nan_before[last + 1] - nan_before[first] == 0), rec.name
            ends[split, rec.name] = (t0.min(), t1.max())
            assert np.all(t1 <= cut) if split == "train" else np.all(t0 >= cut)
    for rec in records.RECORDS:  # the training windows end before the evaluation windows begin
        assert ends["train", rec.name][1] < ends["eval", rec.name][0]


def test_training_seeds_draw_training_windows_and_evaluation_seeds_evaluation_windows():
    train = play_episodes("ShipEstimateRecorded-v0", 512, seed=1_000_000).seas
    evaluation = play_episodes("ShipEstimateRecorded-v0", 512, seed=EVAL_SEED).seas
    for index, rec in enumerate(records.RECORDS):
        cut = int(np.floor(records.TRAIN_FRACTION * records.load_elevation(rec.name).size)) * rec.dt
        t_train, t_eval = train[train[:, 0] == index, 1], evaluation[evaluation[:, 0] == index, 1]
        assert np.all(t_train + W * DT <= cut) and np.all(t_eval >= cut)
    assert {int(r) for r in evaluation[:, 0]} == set(range(len(records.RECORDS)))
    # a single env follows the seed of its reset too, and keeps its split through later resets
    env = gym.make("ShipPredictRecorded-v0")
    for seed in (EVAL_SEED + 5, 7):
        _, info = env.reset(seed=seed)
        times = [info["sea"][1]]
        for _ in range(3):
            _, info = env.reset()
            times.append(info["sea"][1])
        e = records.split_excitation("eval" if seed >= EVAL_SEED else "train", C, DT, W)
        assert set(np.round(times, 6)) <= set(np.round(e.time, 6))


def test_first_order_hold_is_the_exact_solution_for_a_linear_input():
    a, b, c, dt = 1.3, 0.06, 0.36, 0.5
    F, g0, g1 = first_order_hold(a, b, c, dt)
    x0, u0, u1 = np.array([0.4, -0.2]), 0.7, -0.25

    def rhs(t, x):
        return [x[1], (-c * x[0] - b * x[1] + u0 + (u1 - u0) * t / dt) / a]

    exact = scipy.integrate.solve_ivp(rhs, (0, dt), x0, rtol=1e-12, atol=1e-14).y[:, -1]
    np.testing.assert_allclose(F @ x0 + g0 * u0 + g1 * u1, exact, rtol=0, atol=1e-10)


def test_the_simulated_ship_follows_the_recorded_forcing():
    """Without noise the env's trajectory is the first-order-hold recursion of its window."""
    venv = gym.make_vec("ShipEstimateRecorded-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        process_noise=0.0, initial_var=(0.0, 0.0))
    _, info = venv.reset(seed=3)
    sea, states = info["sea"].copy(), [info["state"].copy()]
    for _ in range(W):
        _, _, _, _, info = venv.step(np.zeros((3, 2), np.float32))
        states.append(info["state"].copy())
    F, g0, g1 = first_order_hold(1.0, 0.06, 0.36, DT)
    u = sea[:, SEA_HEADER:]
    x = np.zeros((3, 2))
    for k in range(W):
        x = x @ F.T + u[:, k, None] * g0 + u[:, k + 1, None] * g1
        np.testing.assert_allclose(states[k + 1], x, rtol=1e-12, atol=1e-12)


def test_the_oracle_shares_the_riccati_floor_of_the_clairvoyant_filter():
    recorded = make_baseline("kalman-matched", task_of("ShipEstimateRecorded-v0"))
    clairvoyant = make_baseline("kalman-matched", task_of("ShipEstimateIrregular-v0"))
    k = np.arange(W + 1)
    rows_rec, rows_irr = recorded.gains.index(k), clairvoyant.gains.index(k)  # (extends the tables)
    P_rec = recorded.gains.P_post[rows_rec, 0]
    P_irr = clairvoyant.gains.P_post[rows_irr, 0][:, :2, :2]
    np.testing.assert_allclose(P_rec, P_irr, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("env_id", ship_gym.RECORDED_IDS)
def test_the_oracle_reaches_its_floor_on_1000_evaluation_episodes(env_id):
    """The errors of the known-input filter: at every step k their mean square over 1 000
    independent episodes lies in the chi-square interval of the filter's own P(k|k) (or, on
    Predict ids, of the h-step prediction covariance), at a level that Bonferroni-corrects the
    201 steps."""
    task = task_of(env_id)
    (ep, actions) = play_episodes(env_id, 1000, seed=EVAL_SEED, num_envs=1000,
                            make_estimator=lambda venv: make_baseline("kalman-matched", venv))
    est = make_baseline("kalman-matched", task)
    h, T = task.horizon_steps, task.episode_steps
    k = np.arange(T - h)
    rows = est.gains.index(k)  # (extends the table)
    P = est.gains.P_post[rows, 0]
    if h == 0:
        var = P[:, 0, 0]
    else:
        Fh = np.linalg.matrix_power(est.bank.F[0], h)
        Q = est.bank.Q[0]
        prior = sum(np.linalg.matrix_power(est.bank.F[0], j) @ Q @ np.linalg.matrix_power(est.bank.F[0], j).T
                    for j in range(h))
        var = (Fh @ P @ Fh.T + prior)[:, 0, 0]
    mean = actions[:, :T - h, 0, 0] if task.forecasts else actions[:, :T - h, 0]  # a forecast's lead 0: q(k|k)
    err = mean - ep.states[:, h:T, 0]
    n = err.shape[0]
    ratio = np.sum(err**2, axis=0) / var  # chi-square with n degrees of freedom at every step
    alpha = 1e-3 / len(k)
    lo, hi = stats.chi2.ppf([alpha / 2, 1 - alpha / 2], n)
    assert np.all((ratio > lo) & (ratio < hi)), (ratio.min() / n, ratio.max() / n)
    # and overall: the mean square error of the run over its floor, within 2 %
    assert np.mean(err**2) / np.mean(var) == pytest.approx(1.0, abs=0.02)


def test_every_baseline_runs_on_the_recorded_ids_with_the_irregular_prior():
    from baselines import baseline_names

    task = task_of("ShipPredictRecorded-v0")
    assert task.sea_kind == "recorded" and task.design_sea_kind == "irregular"
    venv = gym.make_vec("ShipPredictRecorded-v0", num_envs=8, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=EVAL_SEED)
    for name in baseline_names(task):
        est = make_baseline(name, venv)
        action, state = est.predict(obs, None, np.ones(8, dtype=bool))
        assert action.shape == (8, 1) and action.dtype == np.float32 and np.all(np.isfinite(action))


def test_a_missing_extra_is_one_line_naming_it():
    code = (
        "import importlib.metadata as md\n"
        "real = md.distribution\n"
        "def hidden(name):\n"
        "    if name == 'py3wafo': raise md.PackageNotFoundError(name)\n"
        "    return real(name)\n"
        "md.distribution = hidden\n"
        "import sys\n"
        "from ship_gym.cli import main\n"
        "sys.exit(main(['evaluate', 'kalman-matched', '--env', 'ShipEstimateRecorded-v0', '--episodes', '5']))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines == ["ship-gym: error: the recorded seas need py3wafo's measured records: "
                     "pip install 'ship-gym[records]'"]


def test_a_window_longer_than_every_piece_is_refused():
    with pytest.raises(ValueError, match="no record piece"):
        records.split_excitation("eval", C, DT, 10**6)


def test_the_recorded_model_is_the_ship_alone():
    venv = gym.make_vec("ShipEstimateRecorded-v0", num_envs=2, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    assert venv.models[0] == ShipModel().replace(amplitudes=(), frequencies=(), phases=())
    assert venv.lgm.dim_x == 2
    with pytest.raises(ValueError, match="recorded sea draws"):
        gym.make("ShipEstimateRecorded-v0", amplitudes=(1.0,))


def test_a_recorded_id_is_never_scored_on_training_windows():
    from ship_gym.arena.evaluation import evaluate

    with pytest.raises(ValueError, match="evaluation windows"):
        evaluate("measurement", "ShipEstimateRecorded-v0", episodes=4, seed=EVAL_SEED - 1)
    proc = subprocess.run([sys.executable, "-m", "ship_gym.cli", "evaluate", "measurement", "--env",
                           "ShipEstimateRecorded-v0", "--episodes", "4", "--seed", "5"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "evaluation windows" in proc.stderr
