"""Ship position prediction: ``ShipPredict-v0``, ``ShipPredictRandomSea-v0``, ``ShipPredictIrregular-v0``, ``ShipPredictRecorded-v0``.

## Description
Seed Simulation II: the model of ``ShipEstimate-v0`` (``ship_gym.envs.ship_estimate``), but the
estimator predicts the ship position ``horizon`` seconds ahead (2 s = 4 steps by default) from the
measurements ``z(0..k)``.

## Spaces
Observation: ``Box(-inf, inf, (1,), float32)``, the measurement z(k).
Action: ``Box(-1e4, 1e4, (1,), float32)``, the prediction ``q_hat(k + h | k)``.

## Rewards
``-(q_hat(k + h | k) - q(k + h))^2``, paid when the truth arrives: at the step whose true state it
predicted, exactly h steps after the prediction was made. The first h steps of an episode pay 0
and the last h predictions of an episode are never paid: their truth lies beyond the episode.

## Starting State
As ``ShipEstimate-v0``.

## Episode End
Truncation after 200 steps (100 s) through ``max_episode_steps``.

## Arguments
As ``ShipEstimate-v0``, plus ``horizon`` (s, default 2.0): a real number (not None, a bool or a
string), a whole number of steps of dt and shorter than the episode, else ValueError.

## Version History
* v0: initial version.
"""

from __future__ import annotations

from gymnasium.vector import AutoresetMode

from ship_gym.checks import check_real
from ship_gym.envs.base import ShipEnv, ShipVectorEnv, refuse_argument

PREDICTION_HORIZON = 2.0
"""Seconds ahead, as the seed's Simulation II."""


class ShipPredictEnv(ShipEnv):
    __doc__ = __doc__

    def __init__(self, sea: str = "paper", horizon: float = PREDICTION_HORIZON, render_mode: str | None = None,
                 **model_kwargs):
        super().__init__(sea=sea, horizon=check_real("horizon", horizon), render_mode=render_mode,
                         **refuse_argument(type(self), model_kwargs, "lead_time"))


class ShipPredictVectorEnv(ShipVectorEnv):
    __doc__ = __doc__

    def __init__(self, num_envs: int = 1, sea: str = "paper", horizon: float = PREDICTION_HORIZON,
                 max_episode_steps: int | None = None, render_mode: str | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, **model_kwargs):
        super().__init__(num_envs=num_envs, sea=sea, horizon=check_real("horizon", horizon),
                         max_episode_steps=max_episode_steps, render_mode=render_mode, autoreset_mode=autoreset_mode,
                         **refuse_argument(type(self), model_kwargs, "lead_time"))
