"""The one loop that plays whole episodes of an id's native vector env, and the unit of their scores.

``play(estimator, venv, task, episodes, seed)`` resets ``venv`` once with ``seed`` and plays
``episodes`` episodes, ``n = venv.num_envs`` at a time: batch ``r`` starts with the NEXT_STEP
autoreset step after batch ``r - 1`` (zero actions; the simulated truth never depends on the
actions), so the episodes are fixed by ``(seed, n)``. Each batch is yielded as it ends
(:class:`Played`), so a caller keeps what it needs of it and nothing more: the arena scores it,
:mod:`ship_gym.data` keeps it as training data, the benchmarks time filters on it.

The estimator's SB3 ``predict(obs, state, episode_start, deterministic=True)`` is called once
per step for all sub-environments; its state runs on across batches (``episode_start`` resets
it). With ``privileged`` it also receives each batch's seas, ``observe_seas(indices, seas)``,
right before the ``predict`` in which the batch's episodes start (the clairvoyant oracles'
channel; whoever calls decides who gets it). Without an estimator zeros are played.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from ship_gym.checks import check_action_dtype
from ship_gym.errors import UserInputError
from ship_gym.task import TaskSpec


class Played(NamedTuple):
    """One batch of ``m`` whole episodes of ``T = task.episode_steps`` steps."""

    obs: np.ndarray  # (T+1, m, obs_dim), the env's dtype
    states: np.ndarray  # (T+1, m, S): info["state"] of each observation
    actions: np.ndarray | None  # (T, m, *action_shape) float64; None when zeros were played
    rewards: np.ndarray  # (m,): each episode's total reward
    seas: np.ndarray  # (m, sea_size): info["sea"] at the episodes' start
    env_steps: int  # n * T: all sub-environments, also those beyond the episodes asked for
    seconds: float  # spent in the estimator


def entrant_name(estimator) -> str:
    return str(getattr(estimator, "name", None) or type(estimator).__name__)


def play(estimator, venv, task: TaskSpec, episodes: int, seed: int, privileged: bool = False):
    """Yield the :class:`Played` batches (module docstring); the last holds only the episodes asked
    for. ValueError for an action not real numbers of shape ``(n,) + task.action_shape``;
    RuntimeError if the episodes do not all end (truncated) after exactly ``task.episode_steps``."""
    n, T = venv.num_envs, task.episode_steps
    if T is None:
        raise UserInputError(f"{task.env_id} has no max_episode_steps: playing whole episodes needs a fixed length")
    act_shape = (n,) + task.action_shape
    zeros = np.zeros(act_shape, dtype=np.float32)
    everyone = np.arange(n)
    state = None
    for r in range(math.ceil(episodes / n)):
        if r == 0:
            obs, info = venv.reset(seed=seed)
        else:  # the NEXT_STEP autoreset step starts every sub-environment's next episode
            obs, _, _, _, info = venv.step(zeros)
        observations = np.empty((T + 1,) + obs.shape, dtype=obs.dtype)
        states = np.empty((T + 1,) + info["state"].shape)
        actions = np.empty((T,) + act_shape) if estimator is not None else None
        rewards = np.zeros(n)
        seas = np.array(info["sea"])
        seconds = 0.0
        for t in range(T):
            observations[t], states[t] = obs, info["state"]
            action = zeros
            if estimator is not None:
                start = time.perf_counter()
                if privileged and t == 0:  # the privileged channel: the new episodes' seas, nothing else
                    estimator.observe_seas(everyone, seas)
                action, state = estimator.predict(obs, state=state, episode_start=np.full(n, t == 0), deterministic=True)
                seconds += time.perf_counter() - start
                action = np.asarray(action)
                check_action_dtype(action)  # before the float64 copy below, which would cast a bool or complex answer
                if action.shape != act_shape:
                    raise UserInputError(f"{entrant_name(estimator)} returned actions of shape {action.shape}, "
                                         f"{task.env_id} needs {act_shape}")
                actions[t] = action
            obs, reward, terminated, truncated, info = venv.step(action)
            rewards += reward
            if (terminated.any() or truncated.any()) if t < T - 1 else not truncated.all():
                raise RuntimeError(f"{task.env_id}: episodes must all end after {T} steps (step {t + 1})")
        observations[T], states[T] = obs, info["state"]
        m = min(n, episodes - r * n)
        yield Played(observations[:, :m], states[:, :m], None if actions is None else actions[:, :m],
                     rewards[:m], seas[:m], n * T, seconds)


def db(mse: float) -> float:
    """``10 log10(mse)``, the decibels every MSE is given in (-inf for a zero error, NaN for NaN)."""
    return 10.0 * math.log10(mse) if mse > 0 else -math.inf if mse == 0 else math.nan


__all__ = ["Played", "db", "entrant_name", "play"]
