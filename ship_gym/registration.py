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


def register() -> None:
    """Register every ship and buoy id that is not yet in ``gymnasium.registry``."""
    for env_id, (entry, vector_entry, sea) in SHIP_ENV_IDS.items():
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


__all__ = ["BUOY_ENV_IDS", "EPISODE_STEPS", "SHIP_ENV_IDS", "register"]
