"""Classical baselines for ``BuoyEstimate-v0`` / ``BuoyPredict-v0`` as SB3-style predictors.

``make_buoy_baseline(name, env_or_id)`` builds one of :data:`BUOY_BASELINE_NAMES`; each has
``predict(observation, state=None, episode_start=None, deterministic=True) -> (actions, state)``
with ``observation`` batched ``(n_envs, 6)`` (the IMU sample) and the belief carried in ``state``,
reset where ``episode_start`` is True. On Predict ids they return the heave ``h`` steps ahead.

Both are designed from the env's *nominal* sea (mid-range Hs and Tp, uniformly random direction,
so horizontal DOFs get half the variance) through the env's RAOs: per DOF j the response spectrum
``S_j = |xi_j|^2 S`` gives the variance ``m0_j`` (scaled by ``E[Hs^2]``) and the mean frequency
``w0_j = sqrt(m2_j / m0_j)``.

``buoy-kalman``
    A Kalman filter on a second-order wave-response model per DOF: ``y`` is white noise through
    two identical resonators ``1 / (s^2 + 2 zeta0 w0 s + w0^2)^2`` (``zeta0 = 0.5``; the cascade
    makes the acceleration ``y''`` a state, so the accelerometer has no direct feedthrough), state
    ``[y, y', y'', y''', b]`` with a random-walk sensor bias ``b``; the intensity is set so that the
    stationary variance of ``y`` is ``m0_j``. Measurements (to first order in the angles):
    ``f_x = x'' - g theta + b``, ``f_y = y'' + g phi + b``, ``f_z - g = z'' + b``, gyros
    ``(p, q, r) = (phi', theta', psi') + b``; the vertical channel is first levelled with the
    predicted roll and pitch. The accelerometer noise variance is inflated by ``(0.3 m/s^2)^2``
    of model error (the broadband wave acceleration a narrow-band model cannot explain; without
    it the filter chases the high-frequency acceleration and its heave error exceeds the heave
    variance). The model is linear time-invariant and the prior the
    same every episode, so the gain sequence ``K_k`` is precomputed (until it converges) and the
    batched update is ``x <- F x; x <- x + K_k (z - H x)``. Prediction: ``H_z F^h x``.

``buoy-highpass``
    The wave buoy's double integration with high-pass filtering: each angle is its rate through
    the band-pass ``s / (s^2 + 2 zeta w_c s + w_c^2)`` (= 1/s above ``w_c``, zero gain at DC, so gyro
    bias is rejected); the horizontal accelerations are levelled with those angles
    (``a_x = f_x + g theta``, ``a_y = f_y - g phi``), ``a_z = f_z - g``, and each displacement is its
    acceleration through two such sections in series, ``s^2 / (s^2 + 2 zeta w_c s + w_c^2)^2``
    (= 1/s^2 above ``w_c``). ``w_c = 0.15`` rad/s (42 s), ``zeta = 1/sqrt(2)``, discretised exactly
    for piecewise-linear input (first-order hold). Prediction: harmonic extrapolation at the
    nominal heave frequency, ``z(t + tau) = z cos(w0 tau) + (v / w0) sin(w0 tau)``.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from scipy.linalg import expm, solve_continuous_lyapunov

from ship_gym.buoy.envs import BuoyEnvConfig
from ship_gym.waves import GRAVITY, jonswap

BUOY_BASELINE_NAMES = ("buoy-kalman", "buoy-highpass")

ZETA0 = 0.5
MODEL_NOISE = 0.3
HIGHPASS_OMEGA = 0.15
HIGHPASS_ZETA = 1 / math.sqrt(2)


def _resolve(env_or_id) -> tuple[BuoyEnvConfig, bool, str | None]:
    if isinstance(env_or_id, str):
        env = gym.make(env_or_id)
        env_id = env_or_id
    else:
        env = env_or_id
        spec = getattr(env, "spec", None)
        env_id = getattr(spec, "id", None)
    inner = getattr(env, "unwrapped", env)
    cfg = getattr(inner, "config", None)
    if not isinstance(cfg, BuoyEnvConfig):
        raise ValueError("buoy baselines need a BuoyEstimate-v0 / BuoyPredict-v0 env or id")
    return cfg, bool(getattr(inner, "predict", False)), env_id


def nominal_response(cfg: BuoyEnvConfig) -> tuple[np.ndarray, np.ndarray]:
    """Per-DOF ``(m0, w0)`` of the nominal sea (module docstring)."""
    w = cfg.rao_grid
    hs_lo, hs_hi = cfg.hs_range
    tp = 0.5 * sum(cfg.tp_range)
    e_hs2 = (hs_lo**2 + hs_lo * hs_hi + hs_hi**2) / 3
    S = jonswap(w, 1.0, tp, cfg.gamma) * e_hs2
    factor = np.array([0.5, 0.5, 1.0, 0.5, 0.5, 0.0])
    # sway and roll respond like surge and pitch (axial symmetry)
    resp = np.abs(cfg.rao_inline[:, [0, 0, 2, 4, 4, 5]]) ** 2 * S[:, None] * factor
    m0 = np.trapezoid(resp, w, axis=0)
    m2 = np.trapezoid(resp * w[:, None] ** 2, w, axis=0)
    heave_w0 = math.sqrt(m2[2] / m0[2])
    w0 = np.where(m0 > 0, np.sqrt(np.divide(m2, m0, out=np.zeros(6), where=m0 > 0)), heave_w0)
    return np.maximum(m0, 1e-8), w0


def _foh(A: np.ndarray, B: np.ndarray, dt: float):
    """Exact discretisation for piecewise-linear input: ``x+ = Phi x + G1 u_k + G2 (u_{k+1} - u_k)``."""
    n, m = B.shape
    M = np.zeros((n + 2 * m, n + 2 * m))
    M[:n, :n] = A * dt
    M[:n, n : n + m] = B * dt
    M[n : n + m, n + m :] = np.eye(m)
    E = expm(M)
    return E[:n, :n], E[:n, n : n + m], E[:n, n + m :]


def _van_loan(A: np.ndarray, Qc: np.ndarray, dt: float):
    n = len(A)
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A * dt
    M[:n, n:] = Qc * dt
    M[n:, n:] = A.T * dt
    E = expm(M)
    F = E[n:, n:].T
    return F, F @ E[:n, n:]


def level(f, phi, theta):
    """Earth-frame acceleration ``R(phi, theta) f - g e_z`` from body specific forces (yaw ignored)."""
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    ax = ct * f[:, 0] + st * sf * f[:, 1] + st * cf * f[:, 2]
    ay = cf * f[:, 1] - sf * f[:, 2]
    az = -st * f[:, 0] + ct * sf * f[:, 1] + ct * cf * f[:, 2] - GRAVITY
    return np.stack([ax, ay, az], axis=1)


class _Base:
    privileged = False

    def __init__(self, cfg: BuoyEnvConfig, predict: bool, env_id: str | None):
        self.config = cfg
        self.predict_heave = predict
        self.env_id = env_id
        self.h = cfg.horizon_steps

    def _obs(self, observation) -> np.ndarray:
        z = np.asarray(observation, dtype=float)
        if z.ndim == 1:
            z = z[None]
        if z.ndim != 2 or z.shape[1] != 6:
            raise ValueError(f"observation must be (n_envs, 6) IMU samples, got shape {z.shape}")
        return z

    @staticmethod
    def _starts(episode_start, n):
        if episode_start is None:
            return np.zeros(n, dtype=bool)
        return np.broadcast_to(np.asarray(episode_start, dtype=bool), (n,)).copy()


class BuoyKalman(_Base):
    """``buoy-kalman`` (module docstring)."""

    name = "buoy-kalman"

    def __init__(self, cfg, predict, env_id, zeta0: float = ZETA0, model_noise: float = MODEL_NOISE, max_gain_steps: int = 2000):
        super().__init__(cfg, predict, env_id)
        m0, w0 = nominal_response(cfg)
        self.m0, self.w0 = m0, w0
        g = GRAVITY
        ns = 30
        A = np.zeros((ns, ns))
        G = np.zeros((ns, 12))
        P0 = np.zeros((ns, ns))
        for j in range(6):
            o = 5 * j
            w, z = w0[j], zeta0
            a3, a2, a1, a0 = 4 * z * w, 2 * w**2 + 4 * z**2 * w**2, 4 * z * w**3, w**4
            Aj = np.zeros((4, 4))
            Aj[0, 1] = Aj[1, 2] = Aj[2, 3] = 1.0
            Aj[3] = [-a0, -a1, -a2, -a3]
            gj = np.array([0.0, 0.0, 0.0, 1.0])
            Pj = solve_continuous_lyapunov(Aj, -np.outer(gj, gj))
            q = m0[j] / Pj[0, 0]
            A[o : o + 4, o : o + 4] = Aj
            G[o + 3, 2 * j] = math.sqrt(q)
            G[o + 4, 2 * j + 1] = 1.0
            P0[o : o + 4, o : o + 4] = Pj * q
            bias_sd = cfg.imu.bias_std[j]
            P0[o + 4, o + 4] = max(bias_sd, 1e-6) ** 2
        qc = np.eye(12)
        for j in range(6):
            qc[2 * j + 1, 2 * j + 1] = (1e-3 * max(cfg.imu.bias_std[j], 1e-6)) ** 2
        F, Q = _van_loan(A, G @ qc @ G.T, cfg.dt)
        H = np.zeros((6, ns))
        for j in range(3):  # accelerometers: y'' of the translation + bias
            H[j, 5 * j + 2] = 1.0
            H[j, 5 * j + 4] = 1.0
        H[0, 5 * 4] = -g  # f_x = x'' - g theta
        H[1, 5 * 3] = g  # f_y = y'' + g phi
        for j in range(3, 6):  # gyros: angle rate + bias
            H[j, 5 * j + 1] = 1.0
            H[j, 5 * j + 4] = 1.0
        R = np.diag(np.maximum(cfg.imu.noise_std, 1e-6) ** 2 + np.r_[[model_noise] * 3, [0.0] * 3] ** 2)
        gains, P = [], P0.copy()
        for k in range(max_gain_steps):
            if k:
                P = F @ P @ F.T + Q
            S = H @ P @ H.T + R
            K = np.linalg.solve(S, H @ P).T
            P = (np.eye(ns) - K @ H) @ P
            P = 0.5 * (P + P.T)
            gains.append(K)
            if k > 10 and np.max(np.abs(K - gains[-2])) < 1e-10 * max(1.0, np.max(np.abs(K))):
                break
        self.F, self.H, self.Q, self.R, self.P0 = F, H, Q, R, P0
        self.gains = np.array(gains)
        self.out = np.array([5 * j for j in range(6)])
        self.Fh_heave = np.linalg.matrix_power(F, self.h)[5 * 2]

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        z = self._obs(observation).copy()
        n = len(z)
        if state is None:
            x, k = np.zeros((n, 30)), np.zeros(n, dtype=np.int64)
        else:
            x, k = state[0].copy(), state[1].copy()
        starts = self._starts(episode_start, n)
        x[starts] = 0.0
        k[starts] = 0
        moving = k > 0
        x[moving] = x[moving] @ self.F.T
        # vertical channel levelled with the predicted roll and pitch (removes g (1 - cos) terms)
        z[:, 2] = level(z[:, :3], x[:, 15], x[:, 20])[:, 2]
        K = self.gains[np.minimum(k, len(self.gains) - 1)]  # (n, 30, 6)
        innov = z - x @ self.H.T
        x = x + np.einsum("nij,nj->ni", K, innov)
        k = k + 1
        if self.predict_heave:
            act = (x @ self.Fh_heave)[:, None]
        else:
            act = x[:, self.out]
        return act.astype(np.float32), (x, k)


class BuoyHighPass(_Base):
    """``buoy-highpass`` (module docstring)."""

    name = "buoy-highpass"

    def __init__(self, cfg, predict, env_id, omega_c: float = HIGHPASS_OMEGA, zeta: float = HIGHPASS_ZETA):
        super().__init__(cfg, predict, env_id)
        wc = omega_c
        Asec = np.array([[0.0, 1.0], [-(wc**2), -2 * zeta * wc]])
        Bsec = np.array([[0.0], [1.0]])
        # displacement: two sections in series (input acceleration); states [s1 (2), s2 (2)]
        A4 = np.zeros((4, 4))
        A4[:2, :2] = Asec
        A4[2:, 2:] = Asec
        A4[3, 1] = 1.0  # second section driven by the first one's output x2
        B4 = np.zeros((4, 1))
        B4[1, 0] = 1.0
        self.disp = _foh(A4, B4, cfg.dt)
        self.ang = _foh(Asec, Bsec, cfg.dt)
        _, w0 = nominal_response(cfg)
        self.w0 = float(w0[2])
        self.tau = cfg.horizon

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        z = self._obs(observation)
        n = len(z)
        if state is None:
            xa, xd, ua, ud, started = np.zeros((n, 3, 2)), np.zeros((n, 3, 4)), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n, bool)
        else:
            xa, xd, ua, ud, started = (s.copy() for s in state)
        starts = self._starts(episode_start, n) | ~started
        # angles from the gyros (roll, pitch, yaw)
        rate = z[:, 3:]
        P, G1, G2 = self.ang
        xa[starts] = 0.0
        ua[starts] = rate[starts]
        xa = xa @ P.T + ua[..., None] * G1[:, 0] + (rate - ua)[..., None] * G2[:, 0]
        xa[starts] = 0.0
        angles = xa[..., 1]
        acc = level(z[:, :3], angles[:, 0], angles[:, 1])
        P, G1, G2 = self.disp
        xd[starts] = 0.0
        ud[starts] = acc[starts]
        xd = xd @ P.T + ud[..., None] * G1[:, 0] + (acc - ud)[..., None] * G2[:, 0]
        xd[starts] = 0.0
        disp = xd[..., 3]
        state = (xa, xd, rate.copy(), acc.copy(), np.ones(n, bool))
        if self.predict_heave:
            v = xd[:, 2, 1]  # first section's output: the high-passed velocity
            w0 = self.w0
            pred = disp[:, 2] * math.cos(w0 * self.tau) + v / w0 * math.sin(w0 * self.tau)
            return pred[:, None].astype(np.float32), state
        return np.concatenate([disp, angles], axis=1).astype(np.float32), state


def make_buoy_baseline(name: str, env_or_id):
    """Build baseline ``name`` (one of :data:`BUOY_BASELINE_NAMES`) for a buoy env or id."""
    if name not in BUOY_BASELINE_NAMES:
        raise ValueError(f"unknown buoy baseline {name!r}; choose one of {BUOY_BASELINE_NAMES}")
    cfg, predict, env_id = _resolve(env_or_id)
    cls = BuoyKalman if name == "buoy-kalman" else BuoyHighPass
    return cls(cfg, predict, env_id)
