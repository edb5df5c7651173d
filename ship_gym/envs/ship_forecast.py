"""Ship motion forecasting: ``ShipForecast-v0``, ``ShipForecastRandomSea-v0``, ``ShipForecastIrregular-v0``, ``ShipForecastRecorded-v0``.

## Description
The model of ``ShipEstimate-v0`` (``ship_gym.envs.ship_estimate``; seed eq. 1-9, discretized
exactly), but after each measurement ``z(k)`` the estimator forecasts the ship position for every
lead ``l = 0, 1, ..., L`` steps (L = 40: 20 s by default) as a Gaussian ``N(m_l, s_l^2)`` of
``q(k + l)``: how far ahead the motion can be predicted, and how sure the prediction is. The
Kalman filter's forecast is exact on its own model: mean ``H F^l x(k|k)``, variance
``H (F^l P(k|k) F^lT + sum_{j<l} F^j Q F^jT) H^T``.

## Spaces
Observation: ``Box(-inf, inf, (1,), float32)``, the measurement z(k).
Action: ``Box((2, L + 1), float32)``: row 0 the predictive means ``m_l`` of ``q(k + l)`` within
``+-1e4`` m, row 1 their log standard deviations ``log s_l`` within ``[-7, 4]``
(``ship_gym.forecast.LOG_STD_BOUNDS``; the env clips them there before scoring).

## Rewards
The log score ``log N(q; m, s^2)`` (nats, a strictly proper scoring rule: its expectation is best
for the true predictive distribution; ``ship_gym.forecast``). Lead ``l`` of the forecast made at
step ``k`` is paid at step ``k + l``, when its truth arrives; the reward of a step is the mean log
score of the leads paid at it (``min(k, L) + 1`` of them). The forecasts whose truth lies beyond
the episode are never paid. The evaluation also reports the CRPS, the RMSE, the skill and the
coverage of the central 50 % and 90 % intervals per lead.

## Starting State
As ``ShipEstimate-v0``: ``x(0) ~ N(0, I)`` for the ship, the sea of the id (paper, random,
irregular or recorded) drawn per episode.

## Episode End
Truncation after 200 steps (100 s) through ``max_episode_steps``.

## Arguments
As ``ShipEstimate-v0``, plus ``lead_time`` (s, default 20.0): the longest lead, a real number,
a whole number of steps of dt and shorter than the episode, else ValueError.

## Version History
* v0: initial version.
"""

from __future__ import annotations

from gymnasium.vector import AutoresetMode

from ship_gym.checks import check_real
from ship_gym.envs.base import ShipEnv, ShipVectorEnv, refuse_argument
from ship_gym.forecast import LEAD_TIME


class ShipForecastEnv(ShipEnv):
    __doc__ = __doc__

    def __init__(self, sea: str = "paper", lead_time: float = LEAD_TIME, render_mode: str | None = None,
                 **model_kwargs):
        super().__init__(sea=sea, horizon=None, render_mode=render_mode, lead_time=check_real("lead_time", lead_time),
                         **refuse_argument(type(self), model_kwargs, "horizon"))


class ShipForecastVectorEnv(ShipVectorEnv):
    __doc__ = __doc__

    def __init__(self, num_envs: int = 1, sea: str = "paper", lead_time: float = LEAD_TIME,
                 max_episode_steps: int | None = None, render_mode: str | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, **model_kwargs):
        super().__init__(num_envs=num_envs, sea=sea, horizon=None, max_episode_steps=max_episode_steps,
                         render_mode=render_mode, autoreset_mode=autoreset_mode,
                         lead_time=check_real("lead_time", lead_time),
                         **refuse_argument(type(self), model_kwargs, "horizon"))
