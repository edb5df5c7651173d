"""The Bayes-optimal filter of a recorded sea: the ship's Kalman filter with the excitation known.

On ``ShipEstimateRecorded-v0`` / ``ShipPredictRecorded-v0`` the ship is driven by a measured
excitation held first-order between samples (:func:`~ship_gym.model.first_order_hold`):

    x(k+1) = F x(k) + g(k) + w(k),   g(k) = gamma_0 u(k) + gamma_1 u(k+1),   z(k) = H x(k) + v(k).

Given the excitation sequence ``u`` (privileged: the window of ``info["sea"]``), the ship is
a linear Gaussian system with a known input, so the Kalman filter with that input is
Bayes-optimal:

    x(k|k-1) = F x(k-1|k-1) + g(k-1),   x(k|k) = x(k|k-1) + K(k) (z(k) - H x(k|k-1)),

    q(k+h|k) = [F^h x(k|k)]_0 + sum_{j<h} [F^(h-1-j) g(k+j)]_0.

On the Forecast id the forecast of lead l = 0..L is Gaussian with the mean

    m_l(k) = [F^l x(k|k)]_0 + f_l(k),   f_l(k) = [y_l(k)]_0,   y_0 = 0,   y_{l+1}(k) = F y_l(k) + g(k+l),

the known forcing's part (zero past the window), and the variance of the ship filter
(``KalmanEstimator._lead_variance``: the input moves the means only). ``f(0)`` comes from the
recursion at a window's start; after it the forecast of q(k+l) made at k + 1 has one forcing
term fewer than the one of lead l + 1 made at k, so the table shifts one lead a step, O(L):

    f_l(k+1) = f_(l+1)(k) - [F^l g(k)]_0   (l < L),    f_L(k+1) = sum_{j<L} [F^(L-1-j) g(k+1+j)]_0,

the newest lead tabulated for every step of the window at its start (as the Predict ids' part).

The input changes the means only: the covariance recursion, hence the gains ``K(k)`` and the
MSE floor, is the one of the ship block of the clairvoyant filter on every other sea (whose
wave states are known exactly): the same :class:`~baselines.kalman.GainSequence`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from baselines.estimators import KalmanEstimator, batch_observation, check_state, episode_starts
from ship_gym.envs.recorded import recorded_forcing
from ship_gym.errors import UserInputError
from ship_gym.forecast import gaussian_forecast
from ship_gym.model import SHIP_STATES, LinearGaussianModel, ShipModel


class KnownLeads(NamedTuple):
    """The forcing's part of the forecasts (module docstring), environments first: ``newest (n, W +
    1)``, ``f_L(k)`` of each window at every step (zero from W on), and ``wave (n, L + 1)``,
    ``f_l(k)`` at the current step. Never changed once returned."""

    newest: np.ndarray
    wave: np.ndarray


def _put(old, idx: np.ndarray, new):
    """A copy of ``old`` (an array, environments first, or :class:`KnownLeads`) with ``new`` in the
    environments ``idx``."""
    if isinstance(old, KnownLeads):
        return KnownLeads(*(_put(o, idx, m) for o, m in zip(old, new)))
    out = old.copy()
    out[idx] = new
    return out


class KnownInputKalmanEstimator(KalmanEstimator):
    """The known-input Kalman filter (module docstring) as a ``PolicyPredictor``.

    ``design``: the ship's 2-state model (F, H, Q, R and the prior m0, P0), ``sea_model``: the
    ship whose recorded windows are read (privileged, as the clairvoyant filters: through
    ``observe_seas`` or a bound env). State: ``(xg (5, n), k (n,), forcing (n, W + h, 2), ahead (n,
    W))``: the means x(k|k) in ``xg[:2]`` (the other rows scratch of the shared ship step,
    :meth:`KalmanEstimator._ship_step`), each environment's step, its window's forcing (zero past
    the window) and, on Predict ids, the forcing's part of ``q(k+h|k)`` at every step; on the
    Forecast id ``forcing (n, W + L, 2)`` and ``ahead`` the :class:`KnownLeads`."""

    def __init__(self, name: str, design: LinearGaussianModel, sea_model: ShipModel, *, horizon_steps: int = 0,
                 lead_steps: int = 0, env_id: str | None = None, steady: bool = False):
        if design.dim_x != SHIP_STATES:
            raise UserInputError(f"{name}: a known-input design is the ship's {SHIP_STATES}-state model, got {design.dim_x}")
        super().__init__(name, LinearGaussianModel.stack([design]), horizon_steps=horizon_steps, lead_steps=lead_steps,
                         env_id=env_id, privileged=True, sea_model=sea_model, steady=steady)

    def initial_state(self, n: int) -> tuple:
        ahead = KnownLeads(np.zeros((n, 1)), np.zeros((n, self.lead_steps + 1))) if self.lead_steps else np.zeros((n, 1))
        return np.zeros((2 * SHIP_STATES + 1, n)), np.zeros(n, dtype=np.int64), np.zeros((n, 1, SHIP_STATES)), ahead

    def _read_seas(self, idx: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``(forcing (m, W + h, 2), ahead (m, W))`` of the windows starting in ``idx`` (on the
        Forecast id ``(forcing (m, W + L, 2), KnownLeads)`` at step 0, module docstring)."""
        g = recorded_forcing(self._seas(idx, n), self.sea_model)
        m, W, _ = g.shape
        h = self.horizon_steps + self.lead_steps  # one of them is 0
        forcing = np.zeros((m, W + h, SHIP_STATES))
        forcing[:, :W] = g
        if self.lead_steps:
            reach = self._lead_rows[0]  # (L + 1, 2): row 0 of F^l
            newest = np.zeros((m, W + 1))  # f_L(k); zero from k = W on (the last column, where k is clipped)
            for j in range(h):
                newest[:, :W] += forcing[:, j:j + W] @ reach[h - 1 - j]
            wave, y = np.zeros((m, h + 1)), np.zeros((m, SHIP_STATES))
            for l in range(h):  # y_{l+1}(0) = F y_l(0) + g(l)
                y = y @ self._F_ss.T + forcing[:, l]
                wave[:, l + 1] = y[:, 0]
            return forcing, KnownLeads(newest, wave)
        ahead = np.zeros((m, W))
        for j in range(h):  # self._reach[j]: row 0 of F^(h-1-j), how the forcing of step k + j reaches q(k+h)
            ahead += forcing[:, j:j + W] @ self._reach[j]
        return forcing, ahead

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        z, single = batch_observation(observation)
        n = z.shape[0]
        start = episode_starts(episode_start, state, n)
        if state is None:
            state = self.initial_state(n)
        check_state(state, n, 4, self.name)
        xg, k, forcing, ahead = state
        k = np.where(start, 0, k + 1)
        all_start = bool(start.all())
        mask = True if all_start else (start if start.any() else None)
        if self.lead_steps and not all_start:
            ahead = self._next_leads(ahead, forcing, k)
        if all_start:
            forcing, ahead = self._read_seas(np.arange(n), n)
        elif mask is not None:
            idx = np.flatnonzero(start)
            f_new, a_new = self._read_seas(idx, n)
            if f_new.shape[1:] != forcing.shape[1:]:
                raise ValueError(f"{self.name}: windows of {f_new.shape[1] - self.horizon_steps} steps start "
                                 f"beside ones of {forcing.shape[1] - self.horizon_steps}")
            forcing, ahead = _put(forcing, idx, f_new), _put(ahead, idx, a_new)
        rows = np.arange(n)
        g = forcing[rows, np.clip(k - 1, 0, forcing.shape[1] - 1)].T  # g(k-1), (2, n)
        gain_rows = self._gain_rows(k, int(k.min()), int(k.max()))
        xg = self._ship_step(xg, z, g, mask, gain_rows)
        if self.lead_steps:
            action = gaussian_forecast(*self._ship_moments(xg[:SHIP_STATES], ahead, gain_rows))
            return (action[0] if single else action), (xg, k, forcing, ahead)
        a = ahead[rows, np.clip(k, 0, ahead.shape[1] - 1)] if self.horizon_steps else None
        return self._ship_actions(xg[:SHIP_STATES], a, single), (xg, k, forcing, ahead)

    def _next_leads(self, leads: "KnownLeads", forcing: np.ndarray, k: np.ndarray) -> "KnownLeads":
        """The forcing's part one step on, to step ``k`` (module docstring):
        ``f_l(k) = f_(l+1)(k-1) - [F^l g(k-1)]_0`` for l < L, ``f_L(k)`` from the window's table."""
        L, rows = self.lead_steps, np.arange(len(k))
        g = forcing[rows, np.clip(k - 1, 0, forcing.shape[1] - 1)]  # g(k-1) (n, 2)
        wave = np.empty_like(leads.wave)
        np.subtract(leads.wave[:, 1:], g @ self._ship_reach_short, out=wave[:, :L])
        wave[:, L] = leads.newest[rows, np.clip(k, 0, leads.newest.shape[1] - 1)]
        return leads._replace(wave=wave)

    def belief(self, state) -> tuple[np.ndarray, np.ndarray]:
        """The mean ``(n, 2)`` and covariance ``(n, 2, 2)`` of x(k|k)."""
        x, gain_rows = state[0][:SHIP_STATES].T, self.gains.index(state[1])
        return x, self.gains.P_post[gain_rows, 0]

    def weights(self, state) -> np.ndarray:
        return np.ones((1, state[1].shape[0]))  # one filter: weight 1 in every environment

    @staticmethod
    def means(state) -> np.ndarray:
        return state[0][:SHIP_STATES].T[None]


__all__ = ["KnownInputKalmanEstimator", "KnownLeads"]
