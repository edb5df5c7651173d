"""Classical baselines for ``BuoyEstimate-v0`` / ``BuoyPredict-v0`` as SB3-style predictors.

``make_buoy_baseline(name, task)`` builds one of :data:`BUOY_BASELINE_NAMES` from the id's
:class:`~ship_gym.task.TaskSpec` (a buoy env or id is resolved to it by
:func:`baselines.estimators.resolve_task`): the model is ``task.model`` (the env's ``BuoyEnvConfig``: body,
RAOs, IMU, sea ranges), the horizon ``task.horizon_steps``. Each has
``predict(observation, state=None, episode_start=None, deterministic=True) -> (actions, state)``
with ``observation`` batched ``(n_envs, 6)`` (the IMU sample; one unbatched ``(6,)`` sample is
answered unbatched, as SB3 does) and the belief carried in ``state``, reset where
``episode_start`` is True. On Predict ids they return the heave ``h`` steps ahead.

Both are designed from the env's *nominal* sea (mid-range Hs and Tp, uniformly random direction,
so horizontal DOFs get half the variance) through the env's RAOs: per DOF j the response spectrum
``S_j = |xi_j|^2 S`` gives the variance ``m0_j`` (scaled by ``E[Hs^2]``) and the mean frequency
``w0_j = sqrt(m2_j / m0_j)``.

``buoy-kalman``
    A Kalman filter on a second-order wave-response model per DOF: ``y`` is white noise through
    two identical resonators ``1 / (s^2 + 2 zeta0 w0 s + w0^2)^2`` (``zeta0 = 0.5``; the cascade
    makes the acceleration ``y''`` a state, so the accelerometer has no direct feedthrough), state
    ``[y, y', y'', y''', b]`` per DOF (:data:`STATES_PER_DOF`, 30 states in all) with a
    random-walk sensor bias ``b``; the intensity is set so that the stationary variance of ``y``
    is ``m0_j``. Continuous model ``x' = A x + G w``, ``E[w w^T] = q_c delta`` (``q_c`` diagonal:
    unit intensity for the resonators, ``(1e-3 sd(b))^2`` per second for the bias walks),
    discretised exactly by :func:`ship_gym.model.van_loan` with the noise input
    ``L = G q_c^{1/2}``: ``x(k+1) = F x(k) + w(k)``, ``w ~ N(0, Q)``. Measurements (to first
    order in the angles): ``f_x = x'' - g theta + b``, ``f_y = y'' + g phi + b``,
    ``f_z - g = z'' + b``, gyros ``(p, q, r) = (phi', theta', psi') + b``; the vertical channel is
    first levelled with the predicted roll and pitch. The accelerometer noise variance is
    inflated by ``(0.3 m/s^2)^2`` of model error (the broadband wave acceleration a narrow-band
    model cannot explain; without it the filter chases the high-frequency acceleration and its
    heave error exceeds the heave variance). The model is linear time-invariant and the prior the
    same every episode, so the gain sequence ``K_k`` is data-independent: it is the shared
    :class:`baselines.kalman.GainSequence` (Joseph-form Riccati recursion
    ``P(k|k) = (I - K H) P (I - K H)^T + K R K^T``), precomputed for the episode length, extended
    on demand and clamped once stationary, and the batched update is
    ``x <- F x; x <- x + K_k (z - H x)``. Prediction: ``H_z F^h x``.

``buoy-highpass``
    The wave buoy's double integration with high-pass filtering: each angle is its rate through
    the band-pass ``s / (s^2 + 2 zeta w_c s + w_c^2)`` (= 1/s above ``w_c``, zero gain at DC, so gyro
    bias is rejected); the horizontal accelerations are levelled with those angles
    (``a_x = f_x + g theta``, ``a_y = f_y - g phi``), ``a_z = f_z - g``, and each displacement is its
    acceleration through two such sections in series, ``s^2 / (s^2 + 2 zeta w_c s + w_c^2)^2``
    (= 1/s^2 above ``w_c``). ``w_c = 0.15`` rad/s (42 s), ``zeta = 1/sqrt(2)``, discretised exactly
    for piecewise-linear input (first-order hold). Prediction: harmonic extrapolation at the
    nominal heave frequency, ``z(t + tau) = z cos(w0 tau) + (v / w0) sin(w0 tau)``, ``tau = h dt``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import block_diag, expm, solve_continuous_lyapunov

from baselines.estimators import output, resolve_task
from baselines.kalman import GainSequence
from ship_gym.buoy.analysis import response_spectra, spectral_moments
from ship_gym.buoy.envs import HEAVE, BuoyEnvConfig
from ship_gym.errors import UserInputError
from ship_gym.model import van_loan
from ship_gym.task import TaskSpec, batch_observations
from ship_gym.waves import GRAVITY, jonswap

BUOY_BASELINE_NAMES = ("buoy-kalman", "buoy-highpass")

ZETA0 = 0.5
MODEL_NOISE = 0.3
HIGHPASS_OMEGA = 0.15
HIGHPASS_ZETA = 1 / math.sqrt(2)

# The six DOFs (surge, sway, heave, roll, pitch, yaw). IMU channel j measures DOF j: the
# accelerometers the translations, the gyros the rotations.
N_DOF = 6
SURGE, SWAY, ROLL, PITCH, YAW = 0, 1, 3, 4, 5
TRANSLATIONS = (SURGE, SWAY, HEAVE)
ACCELEROMETERS = slice(SURGE, HEAVE + 1)  # the IMU channels f_x, f_y, f_z
GYROS = slice(ROLL, YAW + 1)  # the IMU channels p, q, r
IMU_SHAPE = (N_DOF,)

# The Kalman state: per DOF a block [y, y', y'', y''', b].
STATES_PER_DOF = 5
DISPLACEMENT, RATE, ACCELERATION, JERK, BIAS = range(STATES_PER_DOF)
N_STATES = N_DOF * STATES_PER_DOF
RESONATOR_ORDER = JERK + 1  # the states y, y', y'', y''' of the two cascaded resonators
NOISES_PER_DOF = 2  # the white noise through the resonators, the bias random walk


def state_index(dof, offset: int):
    """Index in the Kalman state of the state ``offset`` (:data:`DISPLACEMENT` ... :data:`BIAS`) of ``dof``."""
    return STATES_PER_DOF * dof + offset


DISPLACEMENTS = state_index(np.arange(N_DOF), DISPLACEMENT)

MIN_STD = 1e-6
"""Floor on the IMU noise and bias standard deviations, so that R and P0 stay positive definite
for an ideal IMU."""
BIAS_DRIFT = 1e-3
"""Random-walk intensity of each sensor bias, in its own standard deviation per sqrt(second)."""
MIN_VARIANCE = 1e-8
"""Floor on a DOF's nominal variance m0 (yaw has none: a body of revolution feels no yaw moment)."""


def nominal_response(cfg: BuoyEnvConfig) -> tuple[np.ndarray, np.ndarray]:
    """Per-DOF ``(m0, w0)`` of the nominal sea (module docstring)."""
    w = cfg.rao_grid
    hs_lo, hs_hi = cfg.hs_range
    tp = 0.5 * sum(cfg.tp_range)
    e_hs2 = (hs_lo**2 + hs_lo * hs_hi + hs_hi**2) / 3  # E[Hs^2], Hs ~ U(hs_range)
    S = jonswap(w, 1.0, tp, cfg.gamma) * e_hs2
    # a uniformly random direction: <cos^2> = <sin^2> = 1/2
    m0, m2 = spectral_moments(w, response_spectra(cfg.rao_inline, S, 0.5, 0.5), (0, 2)).T
    heave_w0 = math.sqrt(m2[HEAVE] / m0[HEAVE])
    w0 = np.where(m0 > 0, np.sqrt(np.divide(m2, m0, out=np.zeros(N_DOF), where=m0 > 0)), heave_w0)
    return np.maximum(m0, MIN_VARIANCE), w0


def _foh(A: np.ndarray, B: np.ndarray, dt: float):
    """Exact discretisation for piecewise-linear input: ``x+ = Phi x + G1 u_k + G2 (u_{k+1} - u_k)``."""
    n, m = B.shape
    M = np.zeros((n + 2 * m, n + 2 * m))
    M[:n, :n] = A * dt
    M[:n, n : n + m] = B * dt
    M[n : n + m, n + m :] = np.eye(m)
    E = expm(M)
    return E[:n, :n], E[:n, n : n + m], E[:n, n + m :]


def level(f, phi, theta, vertical_only: bool = False):
    """Earth-frame acceleration ``R(phi, theta) f - g e_z`` from body specific forces (yaw ignored);
    ``vertical_only``: its vertical component alone, ``a_z = -sin(theta) f_x + cos(theta) sin(phi) f_y
    + cos(theta) cos(phi) f_z - g``."""
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    a_z = -st * f[:, 0] + ct * sf * f[:, 1] + ct * cf * f[:, 2] - GRAVITY
    if vertical_only:
        return a_z
    a = np.empty(f.shape)  # filled column by column (np.stack costs more than the arithmetic)
    a[:, 0] = ct * f[:, 0] + st * sf * f[:, 1] + st * cf * f[:, 2]
    a[:, 1] = cf * f[:, 1] - sf * f[:, 2]
    a[:, 2] = a_z
    return a


def _advance(section, x, u_prev, u, starts, restart: bool):
    """One step of a filter discretised by :func:`_foh`, per channel, restarted (state 0, previous
    input the current one) where ``starts``; ``restart``: any of them."""
    P, G1, G2 = section
    if restart:
        x, u_prev = np.where(starts[:, None, None], 0.0, x), np.where(starts[:, None], u, u_prev)
    x = x @ P.T + u_prev[..., None] * G1[:, 0] + (u - u_prev)[..., None] * G2[:, 0]
    if restart:
        x[starts] = 0.0
    return x


class _Base:
    privileged = False

    def __init__(self, task: TaskSpec):
        self.task = task
        self.config: BuoyEnvConfig = task.model
        self.predict_heave = task.predicts
        self.env_id = task.env_id
        self.h = task.horizon_steps

    @staticmethod
    def _starts(episode_start, n):
        if episode_start is None:
            return np.zeros(n, dtype=bool)
        starts = np.asarray(episode_start, dtype=bool)
        if starts.shape != (n,):  # a scalar or (1,) for every env (np.broadcast_to is slow for the usual (n,))
            starts = np.broadcast_to(starts, (n,))
        return starts.copy()


class BuoyKalman(_Base):
    """``buoy-kalman`` (module docstring)."""

    name = "buoy-kalman"

    def __init__(self, task: TaskSpec, zeta0: float = ZETA0, model_noise: float = MODEL_NOISE):
        super().__init__(task)
        cfg = self.config
        m0, w0 = nominal_response(cfg)
        self.m0, self.w0 = m0, w0
        bias_sd = np.maximum(cfg.imu.bias_std, MIN_STD)
        A = np.zeros((N_STATES, N_STATES))
        G = np.zeros((N_STATES, N_DOF * NOISES_PER_DOF))
        qc = np.ones(N_DOF * NOISES_PER_DOF)
        P0 = np.zeros((N_STATES, N_STATES))
        for j in range(N_DOF):
            res = slice(state_index(j, DISPLACEMENT), state_index(j, JERK) + 1)  # the resonator states y .. y'''
            b = state_index(j, BIAS)
            w, z = w0[j], zeta0
            # (s^2 + 2 z w s + w^2)^2 = s^4 + a3 s^3 + a2 s^2 + a1 s + a0, in companion form
            a3, a2, a1, a0 = 4 * z * w, 2 * w**2 + 4 * z**2 * w**2, 4 * z * w**3, w**4
            Aj = np.eye(RESONATOR_ORDER, k=1)  # each state the derivative of the previous one
            Aj[JERK] = [-a0, -a1, -a2, -a3]
            gj = np.eye(RESONATOR_ORDER)[JERK]  # the white noise drives the fourth derivative
            Pj = solve_continuous_lyapunov(Aj, -np.outer(gj, gj))  # stationary covariance per unit intensity
            q = m0[j] / Pj[DISPLACEMENT, DISPLACEMENT]
            A[res, res] = Aj
            G[state_index(j, JERK), NOISES_PER_DOF * j] = math.sqrt(q)
            G[b, NOISES_PER_DOF * j + 1] = 1.0
            qc[NOISES_PER_DOF * j + 1] = (BIAS_DRIFT * bias_sd[j]) ** 2
            P0[res, res] = Pj * q
            P0[b, b] = bias_sd[j] ** 2
        F, Q = van_loan(A, G @ np.diag(np.sqrt(qc)), task.dt)
        H = np.zeros((N_DOF, N_STATES))
        for j in range(N_DOF):  # accelerometers: the translation's y'' + bias; gyros: the angle's rate + bias
            H[j, state_index(j, ACCELERATION if j in TRANSLATIONS else RATE)] = 1.0
            H[j, state_index(j, BIAS)] = 1.0
        H[SURGE, state_index(PITCH, DISPLACEMENT)] = -GRAVITY  # f_x = x'' - g theta
        H[SWAY, state_index(ROLL, DISPLACEMENT)] = GRAVITY  # f_y = y'' + g phi
        accel = np.isin(np.arange(N_DOF), TRANSLATIONS)
        R = np.diag(np.maximum(cfg.imu.noise_std, MIN_STD) ** 2 + np.where(accel, model_noise, 0.0) ** 2)
        self.F, self.H, self.Q, self.R, self.P0 = F, H, Q, R, P0
        self.gains = GainSequence(F, H, Q, R, P0)
        if task.episode_steps:
            self.gains.extend(task.episode_steps)
        if self.predict_heave:
            self.heave_ahead = np.linalg.matrix_power(F, self.h)[state_index(HEAVE, DISPLACEMENT)]

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        z, single = batch_observations(observation, IMU_SHAPE)
        z = z.copy()  # its vertical channel is levelled in place below
        n = len(z)
        if state is None:
            x, k = np.zeros((n, N_STATES)), np.zeros(n, dtype=np.int64)
        else:
            x, k = state[0], state[1]  # not written to: each array below is a new one
        starts = self._starts(episode_start, n)
        if starts.any():
            x, k = np.where(starts[:, None], 0.0, x), np.where(starts, 0, k)
        moving = k > 0
        if moving.all():  # the usual step
            x = x @ self.F.T
        else:
            x = x.copy()
            x[moving] = x[moving] @ self.F.T
        # vertical channel levelled with the predicted roll and pitch (removes g (1 - cos) terms)
        roll, pitch = x[:, state_index(ROLL, DISPLACEMENT)], x[:, state_index(PITCH, DISPLACEMENT)]
        z[:, HEAVE] = level(z[:, ACCELEROMETERS], roll, pitch, vertical_only=True)
        innov = z - x @ self.H.T
        rows = self.gains.index(k)  # (extends the table first)
        if (rows == rows[0]).all():  # every env at the same step: one gain (the same sums as gathering it n times)
            x = x + np.einsum("ij,nj->ni", self.gains.K[rows[0]], innov)
        else:
            x = x + np.einsum("nij,nj->ni", self.gains.K[rows], innov)  # K (n, 30, 6)
        k = k + 1
        act = (x @ self.heave_ahead)[:, None] if self.predict_heave else x[:, DISPLACEMENTS]
        return output(act, single), (x, k)


class BuoyHighPass(_Base):
    """``buoy-highpass`` (module docstring)."""

    name = "buoy-highpass"

    def __init__(self, task: TaskSpec, omega_c: float = HIGHPASS_OMEGA, zeta: float = HIGHPASS_ZETA):
        super().__init__(task)
        wc = omega_c
        Asec = np.array([[0.0, 1.0], [-(wc**2), -2 * zeta * wc]])
        Bsec = np.array([[0.0], [1.0]])
        # displacement: two sections in series (input acceleration); states [s1 (2), s2 (2)]
        A4 = block_diag(Asec, Asec)
        A4[3, 1] = 1.0  # second section driven by the first one's output x2
        B4 = np.r_[Bsec, np.zeros((2, 1))]
        self.disp = _foh(A4, B4, task.dt)
        self.ang = _foh(Asec, Bsec, task.dt)
        _, w0 = nominal_response(self.config)
        self.w0 = float(w0[HEAVE])
        self.tau = self.h * task.dt
        self.cos_w0tau, self.sin_w0tau = math.cos(self.w0 * self.tau), math.sin(self.w0 * self.tau)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        z, single = batch_observations(observation, IMU_SHAPE)
        n = len(z)
        if state is None:
            xa, xd, ua, ud, started = np.zeros((n, 3, 2)), np.zeros((n, 3, 4)), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n, bool)
        else:
            xa, xd, ua, ud, started = state  # not written to: each array below is a new one
        starts = self._starts(episode_start, n) | ~started
        restart = starts.any()  # (else the masked writes below have nothing to do)
        # angles from the gyros (roll, pitch, yaw)
        rate = z[:, GYROS]
        xa = _advance(self.ang, xa, ua, rate, starts, restart)
        angles = xa[..., 1]
        acc = level(z[:, ACCELEROMETERS], angles[:, 0], angles[:, 1])  # roll, pitch
        xd = _advance(self.disp, xd, ud, acc, starts, restart)
        disp = xd[..., 3]
        state = (xa, xd, rate.copy(), acc, np.ones(n, bool))  # rate: a view of the caller's observation
        if self.predict_heave:
            v = xd[:, HEAVE, 1]  # first section's output: the high-passed velocity
            pred = disp[:, HEAVE] * self.cos_w0tau + v / self.w0 * self.sin_w0tau
            return output(pred[:, None], single), state
        return output(np.concatenate([disp, angles], axis=1), single), state


def make_buoy_baseline(name: str, task_or_env):
    """Build baseline ``name`` (one of :data:`BUOY_BASELINE_NAMES`) for a buoy task, a buoy env
    (single, wrapped or vector) or a registered buoy id (made with ``gym.make``)."""
    if name not in BUOY_BASELINE_NAMES:
        raise UserInputError(f"unknown buoy baseline {name!r}; choose one of {BUOY_BASELINE_NAMES}")
    task, _ = resolve_task(task_or_env)
    if task.family != "buoy":
        raise UserInputError(f"buoy baselines need a buoy task (BuoyEstimate-v0 / BuoyPredict-v0), "
                             f"got a {task.family!r} task ({task.env_id})")
    return (BuoyKalman if name == "buoy-kalman" else BuoyHighPass)(task)
