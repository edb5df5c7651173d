"""The ship ids: one module per task, the single env and its native vector env side by side."""

from ship_gym.envs.base import ACTION_BOUND, ShipEnv, ShipSimulator, ShipVectorEnv
from ship_gym.envs.ship_estimate import ShipEstimateEnv, ShipEstimateVectorEnv
from ship_gym.envs.ship_predict import ShipPredictEnv, ShipPredictVectorEnv

EPISODE_STEPS = 200
"""100 s at dt = 0.5 s (DESIGN.md §1)."""

SHIP_ENV_IDS = {
    # id: (module:class of the single env, of the vector env, sea)
    "ShipEstimate-v0": ("ship_estimate:ShipEstimateEnv", "ship_estimate:ShipEstimateVectorEnv", "paper"),
    "ShipPredict-v0": ("ship_predict:ShipPredictEnv", "ship_predict:ShipPredictVectorEnv", "paper"),
    "ShipEstimateRandomSea-v0": ("ship_estimate:ShipEstimateEnv", "ship_estimate:ShipEstimateVectorEnv", "random"),
    "ShipPredictRandomSea-v0": ("ship_predict:ShipPredictEnv", "ship_predict:ShipPredictVectorEnv", "random"),
    "ShipEstimateIrregular-v0": ("ship_estimate:ShipEstimateEnv", "ship_estimate:ShipEstimateVectorEnv", "irregular"),
    "ShipPredictIrregular-v0": ("ship_predict:ShipPredictEnv", "ship_predict:ShipPredictVectorEnv", "irregular"),
}

__all__ = [
    "ACTION_BOUND", "EPISODE_STEPS", "SHIP_ENV_IDS", "ShipEnv", "ShipSimulator", "ShipVectorEnv",
    "ShipEstimateEnv", "ShipEstimateVectorEnv", "ShipPredictEnv", "ShipPredictVectorEnv",
]
