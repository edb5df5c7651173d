"""The registered ids and their entry points, read without importing any simulator.

``import ship_gym`` calls :func:`register`; the env classes are imported by Gymnasium only when
an id is made, so that ``import ship_gym`` (and ``ship-gym --help``) stays light.
"""

from __future__ import annotations

import gymnasium as gym

from ship_gym.buoy.registration import BUOY_ENV_IDS, register_buoy_envs

EPISODE_STEPS = 200
"""Steps per ship episode: 100 s at dt = 0.5 s."""

SHIP_ENV_IDS = {
    # id: (module:class of the single env, of the vector env, sea)
    "ShipEstimate-v0": ("ship_estimate:ShipEstimateEnv", "ship_estimate:ShipEstimateVectorEnv", "paper"),
    "ShipPredict-v0": ("ship_predict:ShipPredictEnv", "ship_predict:ShipPredictVectorEnv", "paper"),
    "ShipEstimateRandomSea-v0": ("ship_estimate:ShipEstimateEnv", "ship_estimate:ShipEstimateVectorEnv", "random"),
    "ShipPredictRandomSea-v0": ("ship_predict:ShipPredictEnv", "ship_predict:ShipPredictVectorEnv", "random"),
    "ShipEstimateIrregular-v0": ("ship_estimate:ShipEstimateEnv", "ship_estimate:ShipEstimateVectorEnv", "irregular"),
    "ShipPredictIrregular-v0": ("ship_predict:ShipPredictEnv", "ship_predict:ShipPredictVectorEnv", "irregular"),
}

RECORDED_ENV_IDS = {
    # the ship at rest in measured seas (ship_gym.records; needs the extra "records")
    "ShipEstimateRecorded-v0": ("ship_estimate:ShipEstimateEnv", "ship_estimate:ShipEstimateVectorEnv", "recorded"),
    "ShipPredictRecorded-v0": ("ship_predict:ShipPredictEnv", "ship_predict:ShipPredictVectorEnv", "recorded"),
}

FORECAST_ENV_IDS = {
    # Gaussian forecasts of q(k + l) for every lead l = 0 .. L (ship_gym.forecast); the recorded one needs "records"
    "ShipForecast-v0": ("ship_forecast:ShipForecastEnv", "ship_forecast:ShipForecastVectorEnv", "paper"),
    "ShipForecastRandomSea-v0": ("ship_forecast:ShipForecastEnv", "ship_forecast:ShipForecastVectorEnv", "random"),
    "ShipForecastIrregular-v0": ("ship_forecast:ShipForecastEnv", "ship_forecast:ShipForecastVectorEnv", "irregular"),
    "ShipForecastRecorded-v0": ("ship_forecast:ShipForecastEnv", "ship_forecast:ShipForecastVectorEnv", "recorded"),
}

SIM_TO_REAL = {"ShipEstimateIrregular-v0": "ShipEstimateRecorded-v0", "ShipPredictIrregular-v0": "ShipPredictRecorded-v0",
               "ShipForecastIrregular-v0": "ShipForecastRecorded-v0"}
"""The simulated id whose agents also run on a recorded id: the sea model closest to a measured
sea (the same ship, the same excitation transfer), so that their rows there are the sim-to-real result."""


def registered_sea(env_id: str) -> str | None:
    """The sea of a ship id as registered -- its ``TaskSpec.sea_kind``: ``"paper"``, ``"random"``,
    ``"irregular"`` or ``"recorded"`` -- read from the table above without making the env (a
    recorded id would need its records); None for any other id."""
    entry = SHIP_ENV_IDS.get(env_id) or RECORDED_ENV_IDS.get(env_id) or FORECAST_ENV_IDS.get(env_id)
    return None if entry is None else entry[2]


def register() -> None:
    """Register every ship and buoy id that is not yet in ``gymnasium.registry``."""
    for env_id, (entry, vector_entry, sea) in {**SHIP_ENV_IDS, **RECORDED_ENV_IDS, **FORECAST_ENV_IDS}.items():
        if env_id in gym.registry:
            continue
        gym.register(
            env_id,
            entry_point=f"ship_gym.envs.{entry}",
            vector_entry_point=f"ship_gym.envs.{vector_entry}",
            max_episode_steps=EPISODE_STEPS,
            kwargs={"sea": sea},
        )
    register_buoy_envs()


__all__ = ["BUOY_ENV_IDS", "EPISODE_STEPS", "FORECAST_ENV_IDS", "RECORDED_ENV_IDS", "SHIP_ENV_IDS", "SIM_TO_REAL", "register", "registered_sea"]
