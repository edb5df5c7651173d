"""Gaussian forecasts of the position: their scoring rules, the paid leads, the climatology.

A forecast made after observing ``z(k)`` is, for every lead ``l = 0, 1, ..., L`` steps, a Gaussian
``N(m_l, s_l^2)`` for ``q(k + l)``, given as the action ``[[m_0 .. m_L], [log s_0 .. log s_L]]``
of shape ``(2, L + 1)``. Lead ``l`` of it is paid at step ``k + l``, when its truth arrives, as the
Predict ids pay their one prediction; the forecasts whose truth lies beyond the episode are never
paid. The log standard deviation is clipped to :data:`LOG_STD_BOUNDS` first, so that one
overconfident step costs a large but finite score.

Scoring rules (Gneiting & Raftery 2007, "Strictly proper scoring rules, prediction, and
estimation", JASA 102). For a truth ``y`` and a forecast ``N(m, s^2)``, ``u = (y - m) / s``:

* the **log score** (positively oriented, nats) ``LS = log N(y; m, s^2) = -log(2 pi)/2 - log s - u^2 / 2``;
* the **CRPS** (negatively oriented, metres) ``CRPS = s [u (2 Phi(u) - 1) + 2 phi(u) - 1/sqrt(pi)]``.

Both are strictly proper: the expected score is best only for the true predictive distribution.
The reward is the log score. It is the likelihood the Kalman filters already compute, the loss a
probabilistic network trains on (Gaussian NLL), and its expected difference between two
forecasts is the Kullback-Leibler divergence between them: a gap in nats means the same on
every id and lead. It punishes overconfidence without bound, which a forecast used to decide a
helicopter landing should be punished for (the bounds keep it finite). The CRPS, in metres,
reduces to the absolute error for a sharp forecast and is reported beside it.

Coverage: the central ``p`` interval ``m +- z_p s`` (``z_p = Phi^-1((1 + p) / 2)``) holds the truth
with probability ``p`` for a calibrated forecast; :data:`NOMINAL_COVERAGE` are the levels scored.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ship_gym.errors import UserInputError

LOG_STD_BOUNDS = (-7.0, 4.0)
"""Bounds of a forecast's log standard deviation, applied before scoring: s from 0.9 mm to 55 m.
The smallest true predictive standard deviation on the suite's ids is about 0.2 m (lead 0),
the largest the climatological spread of a few metres."""

NOMINAL_COVERAGE = (0.5, 0.9)
"""The central intervals whose coverage is scored."""

LEAD_TIME = 20.0
"""Seconds ahead of the longest lead by default: 40 steps of dt = 0.5 s."""

CLIMATOLOGY_SEED = 9_500_000
"""The env seed of the episodes the climatology is estimated from (a training seed: below
``EVAL_SEED``, apart from the agents' training and validation seeds)."""

CLIMATOLOGY_EPISODES = 2048

CLIMATOLOGY_BURN = 600
"""Steps (300 s) after which an episode counts as stationary: the ship's transient from its
initial state decays like ``exp(-b t / 2a)``, by ``e^-9`` at 300 s with the suite's b = 0.06, a = 1.
The climatology is taken over the next 600 steps of 1 200-step episodes."""

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)
_INV_SQRT_PI = 1.0 / math.sqrt(math.pi)


def clip_log_std(log_std: np.ndarray) -> np.ndarray:
    """``log s`` clipped to :data:`LOG_STD_BOUNDS`."""
    return np.clip(log_std, *LOG_STD_BOUNDS)


def log_score(y, mean, log_std) -> np.ndarray:
    """``log N(y; m, s^2) = -log(2 pi)/2 - log s - ((y - m)/s)^2 / 2`` (nats, higher is better),
    with ``log s`` clipped (:func:`clip_log_std`); broadcasts."""
    log_std = clip_log_std(log_std)
    u = (np.asarray(y) - mean) * np.exp(-log_std)
    return -_LOG_SQRT_2PI - log_std - 0.5 * u * u


def crps(y, mean, log_std) -> np.ndarray:
    """``s [u (2 Phi(u) - 1) + 2 phi(u) - 1/sqrt(pi)]``, ``u = (y - m)/s`` (metres, lower is better),
    with ``log s`` clipped; broadcasts."""
    from scipy.special import ndtr  # scipy on first use: ``ship-gym --help`` stays light

    log_std = clip_log_std(log_std)
    s = np.exp(log_std)
    u = (np.asarray(y) - mean) / s
    pdf = np.exp(-0.5 * u * u - _LOG_SQRT_2PI)
    return s * (u * (2.0 * ndtr(u) - 1.0) + 2.0 * pdf - _INV_SQRT_PI)


def interval_half_widths(levels=NOMINAL_COVERAGE) -> np.ndarray:
    """``z_p = Phi^-1((1 + p) / 2)`` of the central intervals of probability ``p``."""
    from scipy.special import ndtri

    return ndtri((1.0 + np.asarray(levels, dtype=float)) / 2.0)


def gaussian_forecast(mean: np.ndarray, var: np.ndarray) -> np.ndarray:
    """The action ``(n, 2, L + 1)`` float32 of forecasts with means ``(n, L + 1)`` and variances
    ``(n, L + 1)``: the means, and ``log s = log(var) / 2`` clipped to :data:`LOG_STD_BOUNDS`."""
    out = np.empty(mean.shape[:-1] + (2, mean.shape[-1]), dtype=np.float32)
    out[..., 0, :] = mean
    with np.errstate(divide="ignore"):
        out[..., 1, :] = clip_log_std(0.5 * np.log(var))
    return out


def lead_steps(lead_time, dt: float, episode_steps: int) -> int:
    """The longest lead L in whole steps of ``dt``: ValueError unless ``lead_time`` is a positive
    real number of seconds, a whole number of steps, shorter than the episode."""
    from ship_gym.checks import check_real

    check_real("lead_time", lead_time)
    if not (math.isfinite(lead_time) and lead_time > 0):
        raise UserInputError(f"lead_time must be positive and finite (seconds), got {lead_time!r}")
    if lead_time >= episode_steps * dt:
        raise UserInputError(f"lead_time {lead_time} s is at or beyond the episode ({episode_steps} steps of dt = {dt} s "
                             f"= {episode_steps * dt:g} s): its longest lead would never be paid")
    steps = round(lead_time / dt)
    if steps < 1 or abs(steps * dt - lead_time) > 1e-9 * max(1.0, lead_time):
        raise UserInputError(f"lead_time {lead_time} s is not a whole number of steps of dt = {dt} s")
    return steps


class ForecastBook:
    """The forecasts of ``n`` sub-environments waiting for their truth, and the reward they earn.

    ``book`` holds the last ``L + 1`` actions ``(L + 1, n, 2, L + 1)``, slot ``s mod (L + 1)`` for
    the action of global step ``s``. At step ``s``, with the episode at its step ``k`` (per
    sub-environment) and the truth ``q = q(k)``, lead ``l`` of the forecast of step ``s - l`` is
    paid for every ``l <= min(k, L)``; the reward is the mean log score over those leads:

        r = (1 / (min(k, L) + 1)) sum_{l <= min(k, L)} LS(q(k); m_l(k - l), s_l(k - l)).
    """

    def __init__(self, n: int, leads: int):
        self.leads = int(leads)
        self.book = np.zeros((leads + 1, n, 2, leads + 1))
        self._lead = np.arange(leads + 1)

    def pay(self, actions: np.ndarray, q: np.ndarray, k: np.ndarray, step: int) -> np.ndarray:
        """File ``actions (n, 2, L + 1)`` of global step ``step`` and return the reward ``(n,)``
        of the leads paid against ``q (n,)`` at episode steps ``k (n,)`` (class docstring)."""
        L1 = self.leads + 1
        self.book[step % L1] = actions
        slots = (step - self._lead) % L1
        due = self.book[slots, :, :, self._lead]  # (L + 1, n, 2): lead l of the forecast of step - l
        mean, log_std = due[:, :, 0].T, due[:, :, 1].T  # (n, L + 1): reduced along the last axis, as for n = 1
        paid = self._lead[None, :] <= np.asarray(k)[:, None]
        score = np.where(paid, log_score(q[:, None], mean, log_std), 0.0)
        return score.sum(axis=-1) / paid.sum(axis=-1)


@functools.lru_cache(maxsize=None)
def _climatology(env_id: str, lead_time: float, episodes: int, seed: int) -> tuple[float, tuple[float, ...]]:
    import gymnasium as gym

    from ship_gym.play import play
    from ship_gym.task import check_env_id

    burn = CLIMATOLOGY_BURN
    venv = gym.make_vec(check_env_id(env_id), num_envs=episodes, vectorization_mode="vector_entry_point",
                        lead_time=lead_time, max_episode_steps=2 * burn)
    try:
        task = venv.task
        played = next(iter(play(None, venv, task, episodes, seed)))
    finally:
        venv.close()
    L = task.lead_steps
    q, z = played.states[burn:2 * burn, :, task.scored_state], played.obs[burn:2 * burn, :, 0].astype(float)
    persistence = tuple(float(np.mean((q[l:] - z[:burn - l]) ** 2)) for l in range(L + 1))
    return float(np.mean(q * q)), persistence


def climatology(task, episodes: int = CLIMATOLOGY_EPISODES, seed: int = CLIMATOLOGY_SEED) -> tuple[float, np.ndarray]:
    """``(Var(q), persistence (L + 1,))`` of a forecast id: the stationary variance ``E[q(k)^2]``
    of the position (the seas are zero-mean), and the mean squared error ``E[(q(k + l) - z(k))^2]``
    of persistence at every lead, both over the stationary part (:data:`CLIMATOLOGY_BURN`) of
    ``episodes`` long episodes drawn with the training seed ``seed``. They are the id's with its
    registered model and the task's leads; computed once per process (about a second)."""
    if not getattr(task, "lead_steps", 0) or task.env_id is None:
        raise UserInputError(f"{task.env_id} is not a registered forecast id: it declares no lead times")
    var, persistence = _climatology(task.env_id, task.lead_steps * task.dt, int(episodes), int(seed))
    return var, np.array(persistence)


__all__ = [
    "CLIMATOLOGY_SEED", "LEAD_TIME", "LOG_STD_BOUNDS", "NOMINAL_COVERAGE", "ForecastBook", "climatology", "clip_log_std",
    "crps", "gaussian_forecast", "interval_half_widths", "lead_steps", "log_score",
]
