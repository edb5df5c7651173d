"""The registered ids and their entry points, read without importing any simulator.

``import ship_gym`` calls :func:`register`; the env classes are imported by Gymnasium only when
an id is made, so that ``import ship_gym`` (and ``ship-gym --help``) stays light.
"""

from __future__ import annotations

import gymnasium as gym

from ship_gym.buoy.registration import BUOY_ENV_IDS, register_buoy_envs

EPISODE_STEPS = 200
"""Steps per ship episode: 100 s at dt = 0.5 s."""

SEA_SUFFIXES = {"paper": "", "random": "RandomSea", "irregular": "Irregular", "recorded": "Recorded"}
"""The ending of an id's name per sea: ``ShipEstimate-v0`` on the paper sea, ``ShipEstimateRandomSea-v0``..."""


def _ids(tasks: tuple[str, ...], seas: tuple[str, ...]) -> dict[str, tuple[str, str, str]]:
    """id: (module:class of the single env, of the vector env, sea), per sea then per task."""
    return {f"Ship{task}{SEA_SUFFIXES[sea]}-v0": (f"ship_{task.lower()}:Ship{task}Env",
                                                  f"ship_{task.lower()}:Ship{task}VectorEnv", sea)
            for sea in seas for task in tasks}


SHIP_ENV_IDS = _ids(("Estimate", "Predict"), ("paper", "random", "irregular"))
RECORDED_ENV_IDS = _ids(("Estimate", "Predict"), ("recorded",))
"""The ship at rest in measured seas (ship_gym.records; needs the extra "records")."""
FORECAST_ENV_IDS = _ids(("Forecast",), ("paper", "random", "irregular", "recorded"))
"""Gaussian forecasts of q(k + l) for every lead l = 0 .. L (ship_gym.forecast); the recorded one needs "records"."""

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
