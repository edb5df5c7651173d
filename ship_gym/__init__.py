"""ship-gym: Gymnasium environments for learned estimators of wave-driven ship and buoy motion.

``import ship_gym`` registers every id (Gymnasium 1.x has no plugin loading);
``gym.make("ship_gym:ShipEstimate-v0")`` imports and registers in one go. The simulators are
imported when an id is made, the model classes when first used.
"""

from ship_gym.registration import BUOY_ENV_IDS, FORECAST_ENV_IDS, RECORDED_ENV_IDS, SHIP_ENV_IDS, register

__version__ = "0.1.0"
"""The version of ship-gym, its one source (pyproject.toml reads it; ``ship-gym --version`` prints it)."""

register()

ENV_IDS = tuple(SHIP_ENV_IDS)
"""The six ship ids of simulated seas."""
FORECAST_IDS = tuple(FORECAST_ENV_IDS)
"""The four forecast ids: Gaussian forecasts at every lead to 20 s (``ship_gym.forecast``)."""
RECORDED_IDS = tuple(RECORDED_ENV_IDS) + tuple(i for i, entry in FORECAST_ENV_IDS.items() if entry[2] == "recorded")
"""The ship ids of measured seas (``ship_gym.records``: the extra ``records``): estimate, predict, forecast."""
ALL_ENV_IDS = ENV_IDS + tuple(RECORDED_ENV_IDS) + FORECAST_IDS + BUOY_ENV_IDS
"""Every id: the ship ids, the recorded ones, the forecast ones, then the buoy ids of ``ship_gym.buoy``."""


def __getattr__(name: str):
    # the model pulls in scipy: imported when first used
    if name in ("LinearGaussianModel", "ShipModel"):
        from ship_gym import model

        return getattr(model, name)
    if name == "TaskSpec":
        from ship_gym.task import TaskSpec

        return TaskSpec
    raise AttributeError(f"module 'ship_gym' has no attribute {name!r}")


__all__ = ["ALL_ENV_IDS", "BUOY_ENV_IDS", "ENV_IDS", "FORECAST_IDS", "RECORDED_IDS", "LinearGaussianModel", "ShipModel", "TaskSpec", "__version__"]
