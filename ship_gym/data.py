"""Training data for your own estimator: whole simulated episodes of an id, with their truth.

    from ship_gym.data import episodes
    z, states, seas = episodes("ShipEstimate-v0", n=1024, seed=0)
    # z (1024, 201, 1) float32: z(0..200); states (1024, 201, 2): the true [q, q'] of each z(k)

The episodes are played by the id's native vector env exactly as the arena plays them (the same
simulator, the same autoreset), so an estimator fitted on them meets the same process in
evaluation -- but never the same episodes, if the seeds are kept apart:

================================  ====================================================
env seed                          used by
================================  ====================================================
``0 ... 999_999``                 free: your own training and validation
``1_000_000 ... 8_990_000``       the shipped agents' training (``1_000_000 + 10_000 s``)
``9_000_000``                     the shipped agents' validation
``>= EVAL_SEED`` = 10_000_000     evaluation: ``ship-gym leaderboard`` / ``evaluate``
================================  ====================================================

Each seed starts its own random stream (the vector env is reset once with it), so two different
seeds never share an episode; the ranges keep the uses apart by name. :func:`episodes` refuses a
seed at or above ``EVAL_SEED``: training on the evaluation episodes would make a ranking
meaningless (a ranking meant to be adversarial is run with a private ``--seed`` anyway).

Timing: ``z[:, k]`` is the observation that the k-th ``predict`` of an episode receives and
``states[:, k]`` its truth (``info["state"]``), ``k = 0 ... T`` (``T = task.episode_steps``;
the last observation arrives with the truncation and is never acted on). An Estimate id scores
the action after ``z(k)`` against ``states[:, k]``; a Predict id scores it against ``states[:, k +
h]`` (``h = task.horizon_steps``), for ``k + h < T``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import gymnasium as gym
import numpy as np

from ship_gym.checks import check_count
from ship_gym.errors import UserInputError
from ship_gym.play import play
from ship_gym.task import EVAL_SEED, check_env_id


class Episodes(NamedTuple):
    """Whole episodes of one id: ``z (N, T+1, obs)`` float32 measurements ``z(0..T)``, ``states
    (N, T+1, S)`` the true state of each (``info["state"]``), ``seas (N, sea_size)`` the episodes'
    seas (``info["sea"]``: privileged, for analysis only)."""

    z: np.ndarray
    states: np.ndarray
    seas: np.ndarray

    @property
    def n(self) -> int:
        return self.z.shape[0]


def play_episodes(env_id: str, n_episodes: int, seed: int, env_kwargs: dict | None = None, num_envs: int = 256,
            make_estimator: Callable[[gym.vector.VectorEnv], object] | None = None):
    """Play ``n_episodes`` whole episodes of ``env_id``'s native vector env reset once with ``seed``
    on ``min(num_envs, n_episodes)`` sub-environments (:func:`ship_gym.play.play`, the arena's loop).
    Zeros are played (the actions never influence the simulated truth) unless
    ``make_estimator(venv)`` gives an estimator (e.g. a filter bound to this env): then its actions
    are played and ``(episodes, actions (N, T, action_dim))`` float32 is returned."""
    check_env_id(env_id)
    n_episodes = check_count("n", n_episodes)
    num_envs = max(1, min(int(num_envs), n_episodes))
    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **(env_kwargs or {}))
    try:
        est = make_estimator(venv) if make_estimator is not None else None
        batches = list(play(est, venv, venv.task, n_episodes, seed))
    finally:
        venv.close()

    def by_episode(arrays, dtype) -> np.ndarray:
        """Batches ``(T, m, ...)`` as ``(N, T, ...)``: one batch as a view where numpy can, more copied."""
        if len(arrays) > 1:
            return np.ascontiguousarray(np.swapaxes(np.concatenate(arrays, axis=1), 0, 1), dtype=dtype)
        a = arrays[0].astype(dtype, copy=False)
        return np.swapaxes(a[None], 1, 2).reshape((a.shape[1], a.shape[0]) + a.shape[2:])

    ep = Episodes(by_episode([b.obs for b in batches], np.float32), by_episode([b.states for b in batches], float),
                  np.concatenate([b.seas for b in batches]).astype(float))
    return ep if est is None else (ep, by_episode([b.actions for b in batches], np.float32))


def episodes(env_id: str, n: int, seed: int, **env_kwargs) -> Episodes:
    """``n`` whole episodes of ``env_id`` from env seed ``seed`` in ``[0, EVAL_SEED)`` (module
    docstring): ``z, states, seas = episodes("ShipPredictRandomSea-v0", 512, seed=1)``. Keyword
    arguments go to the env (``dt=...``, ``horizon=...``, as in ``gym.make``)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < EVAL_SEED:
        raise UserInputError(f"seed must be an integer in [0, {EVAL_SEED:,}): seeds from {EVAL_SEED:,} on are the "
                             f"evaluation's, got {seed!r}")
    return play_episodes(env_id, n, int(seed), env_kwargs)


__all__ = ["Episodes", "episodes", "play_episodes"]
