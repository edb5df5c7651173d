"""The ship ids: one module per task, the single env and its native vector env side by side."""

from ship_gym.envs.base import ACTION_BOUND, ShipEnv, ShipVectorEnv
from ship_gym.envs.simulator import ShipSimulator
from ship_gym.envs.ship_estimate import ShipEstimateEnv, ShipEstimateVectorEnv
from ship_gym.envs.ship_predict import ShipPredictEnv, ShipPredictVectorEnv
from ship_gym.registration import EPISODE_STEPS, SHIP_ENV_IDS

__all__ = [
    "ACTION_BOUND", "EPISODE_STEPS", "SHIP_ENV_IDS", "ShipEnv", "ShipSimulator", "ShipVectorEnv",
    "ShipEstimateEnv", "ShipEstimateVectorEnv", "ShipPredictEnv", "ShipPredictVectorEnv",
]
