"""Registration of the buoy environment ids (call :func:`register_buoy_envs` from ``ship_gym``)."""

from __future__ import annotations

import gymnasium as gym

MAX_EPISODE_STEPS = 600
"""Steps per buoy episode (the buoy envs' default ``max_episode_steps``)."""

BUOY_ENV_IDS = ("BuoyEstimate-v0", "BuoyPredict-v0")

_ENTRY = {
    "BuoyEstimate-v0": ("ship_gym.buoy.envs:BuoyEstimateEnv", "ship_gym.buoy.envs:BuoyEstimateVectorEnv"),
    "BuoyPredict-v0": ("ship_gym.buoy.envs:BuoyPredictEnv", "ship_gym.buoy.envs:BuoyPredictVectorEnv"),
}


def register_buoy_envs() -> list[str]:
    """Register the buoy ids that are not yet in ``gymnasium.registry``; returns the ids registered."""
    done = []
    for env_id, (entry, vector_entry) in _ENTRY.items():
        if env_id in gym.registry:
            continue
        gym.register(env_id, entry_point=entry, vector_entry_point=vector_entry, max_episode_steps=MAX_EPISODE_STEPS)
        done.append(env_id)
    return done
