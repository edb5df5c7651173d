"""ship-gym: Gymnasium environments for learned estimators of wave-driven ship and buoy motion.

``import ship_gym`` registers every id (Gymnasium 1.x has no plugin loading);
``gym.make("ship_gym:ShipEstimate-v0")`` imports and registers in one go.
"""

import gymnasium as gym

from ship_gym.buoy.registration import BUOY_ENV_IDS as BUOY_IDS
from ship_gym.buoy.registration import register_buoy_envs
from ship_gym.envs import EPISODE_STEPS, SHIP_ENV_IDS
from ship_gym.model import LinearGaussianModel, ShipModel
from ship_gym.task import TaskSpec

__version__ = "0.1.0"


def _register() -> None:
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


_register()

ENV_IDS = tuple(SHIP_ENV_IDS)
"""The six ship ids."""
BUOY_ENV_IDS = BUOY_IDS
"""The buoy ids of ``ship_gym.buoy``."""
ALL_ENV_IDS = ENV_IDS + BUOY_ENV_IDS

__all__ = ["ALL_ENV_IDS", "BUOY_ENV_IDS", "ENV_IDS", "LinearGaussianModel", "ShipModel", "TaskSpec", "__version__"]
