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
from typing import NamedTuple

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

CLIMATOLOGY_EPISODES = 1024

CLIMATOLOGY_BURN = 200
"""Steps (100 s) after which an episode counts as stationary: the ship's transient from its
initial state decays like ``exp(-b t / 2a)``, to ``e^-3`` of its amplitude at 100 s with the
suite's b = 0.06, a = 1 (its variance to ``e^-6``). The climatology is taken over the next
:data:`CLIMATOLOGY_STEPS` steps."""

CLIMATOLOGY_STEPS = 400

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


class ForecastBook:
    """The forecasts of ``n`` sub-environments waiting for their truth, and the reward they earn.

    At step ``s``, with the episode at its step ``k`` (per sub-environment) and the truth
    ``q = q(k)``, lead ``l`` of the forecast of step ``s - l`` is paid for every ``l <= min(k, L)``;
    the reward is the mean log score of those leads:

        r = (1 / (min(k, L) + 1)) sum_{l <= min(k, L)} LS(q(k); m_l(k - l), s_l(k - l)).

    ``book[s mod (L + 1), l]`` holds lead ``l`` of the forecast of step ``s``, means and log
    standard deviations of every sub-environment side by side ``(2, n)``, so that the leads due at a
    step are ``L + 1`` contiguous rows. The sum over the leads runs along the last axis of an
    ``(n, L + 1)`` array, the same summation for one sub-environment as for many: a single env and
    the vector env of one pay the same bits.
    """

    def __init__(self, n: int, leads: int):
        self.leads = int(leads)
        self.book = np.zeros((leads + 1, leads + 1, 2, n))
        self._lead = np.arange(leads + 1)

    def pay(self, actions: np.ndarray, q: np.ndarray, k: np.ndarray, step: int) -> np.ndarray:
        """File ``actions (n, 2, L + 1)`` of global step ``step`` and return the reward ``(n,)``
        of the leads paid against ``q (n,)`` at episode steps ``k (n,)`` (class docstring)."""
        L1 = self.leads + 1
        self.book[step % L1] = actions.transpose(2, 1, 0)
        due = self.book[(step - self._lead) % L1, self._lead]  # (L + 1, 2, n): lead l of the forecast of step - l
        score = log_score(q, due[:, 0], due[:, 1]).T.copy()  # (n, L + 1), C order
        k = np.asarray(k)
        if k.min() >= self.leads:  # every lead is paid (all but the first L steps of an episode)
            return score.sum(axis=-1) / L1
        paid = self._lead[None, :] <= k[:, None]
        return np.where(paid, score, 0.0).sum(axis=-1) / paid.sum(axis=-1)


class Climatology(NamedTuple):
    """What is known of a forecast id before any measurement (:func:`climatology`).

    ``stationary_variance``: ``E[q^2]`` once the ship's transient from its initial state has
    decayed (the reference of the skill, ``1 - MSE / Var(q)``). ``lead_variance (L + 1,)``: the
    mean of ``q^2`` over the truths the id scores at each lead, ``q(k + l)`` for ``k = 0 .. T - 1 - l``
    of its own episodes, which start from ``x(0) ~ N(0, I)`` and move less than the stationary sea
    in their first tens of seconds: the climatological forecast's variance. ``persistence (L + 1,)``:
    the mean squared error ``E[(q(k + l) - z(k))^2]`` of persistence over the same scored pairs."""

    stationary_variance: float
    lead_variance: np.ndarray
    persistence: np.ndarray


@functools.lru_cache(maxsize=None)
def _climatology(env_id: str, lead_time: float, episodes: int, seed: int) -> tuple:
    import gymnasium as gym

    from ship_gym.play import play
    from ship_gym.task import check_env_id

    T = gym.registry[check_env_id(env_id)].max_episode_steps
    burn = CLIMATOLOGY_BURN
    venv = gym.make_vec(env_id, num_envs=episodes, vectorization_mode="vector_entry_point",
                        lead_time=lead_time, max_episode_steps=max(burn + CLIMATOLOGY_STEPS, T))
    try:
        task = venv.task
        played = next(iter(play(None, venv, task, episodes, seed)))
    finally:
        venv.close()
    L = task.lead_steps
    q, z = played.states[:, :, task.scored_state], played.obs[:, :, 0].astype(float)
    stationary = float(np.mean(q[burn:burn + CLIMATOLOGY_STEPS] ** 2))
    lead_variance = tuple(float(np.mean(q[l:T] ** 2)) for l in range(L + 1))
    persistence = tuple(float(np.mean((q[l:T] - z[:T - l]) ** 2)) for l in range(L + 1))
    return stationary, lead_variance, persistence


def climatology(task, episodes: int = CLIMATOLOGY_EPISODES, seed: int = CLIMATOLOGY_SEED) -> Climatology:
    """The :class:`Climatology` of a forecast id, from ``episodes`` episodes drawn with the training
    seed ``seed``, long enough for their stationary part (:data:`CLIMATOLOGY_BURN`); the episodes'
    first ``T`` steps are the id's own. They are the id's with its registered model and the
    task's leads; computed once per process (about a second)."""
    if not getattr(task, "lead_steps", 0) or task.env_id is None:
        raise UserInputError(f"{task.env_id} is not a registered forecast id: it declares no lead times")
    stationary, lead_variance, persistence = _climatology(task.env_id, task.lead_steps * task.dt, int(episodes), int(seed))
    return Climatology(stationary, np.array(lead_variance), np.array(persistence))


__all__ = [
    "CLIMATOLOGY_SEED", "LEAD_TIME", "Climatology", "LOG_STD_BOUNDS", "NOMINAL_COVERAGE", "ForecastBook", "climatology", "clip_log_std",
    "crps", "gaussian_forecast", "interval_half_widths", "log_score",
]
