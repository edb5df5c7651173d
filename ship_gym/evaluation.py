"""One evaluation function for tests, benchmarks and the leaderboard (DESIGN.md §3).

``evaluate(estimator, env_id, episodes=100, seed=EVAL_SEED)`` runs the seed's Monte Carlo protocol
(100 runs of one 200-step episode each) on the id's native vector env, with the estimator's SB3
``predict`` called once per step for all episodes at once, and scores:

* position and velocity MSE, ``10 log10(mean_{episodes, k} (x_hat - x)^2)`` in dB (buoy ids: the
  heave, and on BuoyEstimate-v0 the weighted six-DOF displacement error of its reward); on Predict ids
  the position error is that of ``q_hat(k + h | k)`` against ``q(k + h)``, over the predictions the
  env pays for (k + h within the episode) — so ``mean_reward = -sum_k error^2`` per episode exactly;
* the gap to the oracle (kalman-matched; the clairvoyant filter on random and irregular seas) in dB,
  measured on the same episodes;
* per step ``k``: the MSE across episodes, the seed's normalized error index of eq. (10),
  ``(1/mc) sum_i (x_i(k) - x_hat_i(k)) / x_i(k)``, and, since eq. (10) divides by x(k) and explodes
  at its zero crossings, the robust normalized RMSE ``sqrt(mean_i e_i(k)^2 / mean_i x_i(k)^2)``;
* the estimator's throughput: env-steps per second spent inside ``predict``.

Episodes are fixed by ``(seed, num_envs)``: the vector env is reset once with ``seed`` and, when
there are more episodes than sub-environments, continues through its NEXT_STEP autoreset, so that
``num_envs=1`` reproduces ``evaluate_policy`` on ``gym.make(env_id)`` seeded alike.
Training must use seeds below :data:`EVAL_SEED` (the agents use 0 .. 9 999 999).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import gymnasium as gym
import numpy as np

import ship_gym  # noqa: F401  (registers the ids)

EVAL_SEED = 10_000_000
"""First seed of the evaluation episodes; training seeds stay below it."""


@dataclass
class EvaluationResult:
    """What :func:`evaluate` measures for one estimator on one id."""

    entrant: str
    env_id: str
    episodes: int
    seed: int
    num_envs: int
    privileged: bool
    position_mse_db: float
    velocity_mse_db: float
    mean_reward: float
    std_reward: float
    steps_per_second: float
    gap_db: float = math.nan
    per_step_mse: np.ndarray = field(default_factory=lambda: np.zeros(0))
    normalized_error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    normalized_rmse: np.ndarray = field(default_factory=lambda: np.zeros(0))
    trace: dict = field(default_factory=dict, repr=False)

    def summary(self) -> dict[str, Any]:
        """The scalar fields (for tables and JSON)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.name not in {"per_step_mse", "normalized_error", "normalized_rmse", "trace"}}

    def to_dict(self) -> dict[str, Any]:
        d = self.summary()
        for name in ("per_step_mse", "normalized_error", "normalized_rmse"):
            d[name] = [float(v) for v in getattr(self, name)]
        return d


def _db(mse: float) -> float:
    return 10.0 * math.log10(mse) if mse > 0 else -math.inf


def _entrant_name(estimator) -> str:
    return str(getattr(estimator, "name", None) or type(estimator).__name__)


def evaluate(
    estimator,
    env_id: str,
    episodes: int = 100,
    seed: int = EVAL_SEED,
    num_envs: int | None = None,
    oracle: bool = True,
    keep_trace: bool = False,
    env_kwargs: dict | None = None,
) -> EvaluationResult:
    """Evaluate an SB3-style estimator on ``env_id`` (see the module docstring).

    ``estimator`` is an object with ``predict(observation, state, episode_start, deterministic)``
    or a factory ``estimator(vector_env) -> object with predict`` — the form a privileged estimator
    needs, as it reads the true sea of the very env it is evaluated on. ``oracle=True`` also runs
    kalman-matched on the same episodes for ``gap_db``; ``keep_trace`` keeps the first episodes'
    measurements, true positions and actions in ``result.trace`` (for the figures).
    """
    if env_id not in gym.registry:
        raise ValueError(f"unknown env id {env_id!r}; known: {', '.join(ship_gym.ALL_ENV_IDS)}")
    if not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    num_envs = int(num_envs or episodes)
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **(env_kwargs or {}))
    if not hasattr(estimator, "predict") and callable(estimator):
        estimator = estimator(venv)
    if not hasattr(estimator, "predict"):
        raise ValueError(f"{estimator!r} has no predict(observation, state, episode_start, deterministic)")
    result = _run(estimator, venv, env_id, episodes, seed, keep_trace)
    if oracle and hasattr(venv, "sea_kind"):  # the ship ids have a Bayes-optimal oracle; the buoy ids none
        from baselines import make_baseline

        ref = _run(make_baseline("kalman-matched", venv), venv, env_id, episodes, seed, False)
        result.gap_db = result.position_mse_db - ref.position_mse_db
    venv.close()
    return result


def _scoring(venv) -> tuple[int, int, int, np.ndarray | None]:
    """How an id is scored: ``(horizon h, state index of the scored position, action index of it,
    per-DOF weights of a six-DOF estimate or None)``. Ship ids score q; buoy ids the heave, and
    BuoyEstimate-v0 its weighted six-DOF displacement error (the env's reward)."""
    if hasattr(venv, "sea_kind"):
        return venv.horizon_steps, 0, 0, None
    config = venv.config
    if getattr(venv, "predict", False):
        return config.horizon_steps, 2, 0, None
    return 0, 2, 2, np.asarray(config.weights, dtype=float)


def _run(estimator, venv, env_id: str, episodes: int, seed: int, keep_trace: bool) -> EvaluationResult:
    n = venv.num_envs
    T = venv.max_episode_steps
    if T is None:
        raise ValueError(f"{env_id} has no max_episode_steps: evaluation needs finite episodes")
    h, qi, ai, weights = _scoring(venv)
    rounds = math.ceil(episodes / n)
    act_shape = venv.action_space.shape
    # Per episode and step: actions (T, E, a) and true states at each observation (T + 1, E, d).
    actions = np.empty((T, rounds * n) + act_shape[1:])
    states = None
    obs_trace = np.empty((T + 1, rounds * n)) if keep_trace else None
    rewards = np.zeros(rounds * n)
    predict_time = 0.0
    state = None
    zeros = np.zeros(act_shape, dtype=np.float32)
    for r in range(rounds):
        cols = slice(r * n, (r + 1) * n)
        if r == 0:
            obs, info = venv.reset(seed=seed)
            states = np.empty((T + 1, rounds * n, info["state"].shape[1]))
        else:  # the NEXT_STEP autoreset step starts every sub-environment's next episode
            obs, _, _, _, info = venv.step(zeros)
        episode_start = np.ones(n, dtype=bool)
        for t in range(T):
            states[t, cols] = info["state"]
            if keep_trace:
                obs_trace[t, cols] = obs[:, 0]
            start = time.perf_counter()
            action, state = estimator.predict(obs, state=state, episode_start=episode_start, deterministic=True)
            predict_time += time.perf_counter() - start
            action = np.asarray(action)
            if action.shape != act_shape:
                raise ValueError(f"{_entrant_name(estimator)} returned actions of shape {action.shape}, {env_id} needs {act_shape}")
            actions[t, cols] = action
            obs, reward, terminated, truncated, info = venv.step(action)
            rewards[cols] += reward
            episode_start = np.zeros(n, dtype=bool)
        if not truncated.all():
            raise RuntimeError(f"{env_id}: episodes did not end after {T} steps")
        states[T, cols] = info["state"]
        if keep_trace:
            obs_trace[T, cols] = obs[:, 0]
    E = episodes
    actions, states, rewards = actions[:, :E], states[:, :E], rewards[:E]
    vel_mse = math.nan
    if h == 0:
        truth = states[:T, :, qi]
        pos_err = actions[:, :, ai] - truth
        if weights is not None:  # six-DOF estimate: the weighted squared error of all displacements
            sq_err = np.sum(weights * (actions - states[:T, :, :6]) ** 2, axis=-1)
        else:
            sq_err = pos_err**2
            vel_mse = float(np.mean((actions[:, :, 1] - states[:T, :, 1]) ** 2))
    else:  # prediction made at k scored against the truth at k + h: the ones the env pays (k + h <= T - 1)
        truth = states[h:T, :, qi]
        pos_err = actions[: T - h, :, ai] - truth
        sq_err = pos_err**2
    per_step = np.mean(sq_err, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        eq10 = np.mean(-pos_err / truth, axis=1)  # (x - x_hat) / x, seed eq. (10)
        nrmse = np.sqrt(np.mean(pos_err**2, axis=1) / np.mean(truth**2, axis=1))
    result = EvaluationResult(
        entrant=_entrant_name(estimator),
        env_id=env_id,
        episodes=E,
        seed=seed,
        num_envs=n,
        privileged=bool(getattr(estimator, "privileged", False)),
        position_mse_db=_db(float(np.mean(sq_err))),
        velocity_mse_db=_db(vel_mse) if not math.isnan(vel_mse) else math.nan,
        mean_reward=float(np.mean(rewards)),
        std_reward=float(np.std(rewards)),
        steps_per_second=rounds * n * T / predict_time if predict_time > 0 else math.inf,
        per_step_mse=per_step,
        normalized_error=eq10,
        normalized_rmse=nrmse,
    )
    if keep_trace:
        k = min(E, 4)
        result.trace = {
            "dt": venv.base_model.dt if hasattr(venv, "base_model") else venv.config.dt, "horizon_steps": h,
            "measurement": obs_trace[:, :k].T.copy(), "position": states[:, :k, qi].T.copy(),
            "action": actions[:, :k, ai].T.copy(),
        }
    return result


def resolve_entrant(spec: str) -> Callable:
    """An entrant from ``module:attribute`` (an estimator, or a factory taking the vector env), or a
    checkpoint path (``NAME.pt`` beside its ``NAME.json``, loaded with ``agents.load_agent``)."""
    import importlib
    import os

    if spec.endswith(".pt") or (os.path.sep in spec and ":" not in spec):
        if not os.path.exists(spec):
            raise ValueError(f"no checkpoint at {spec}")
        from agents import load_agent

        return load_agent(spec[: -len(".pt")] if spec.endswith(".pt") else spec)
    if ":" not in spec:
        raise ValueError(f"entrant {spec!r} is neither module:attribute nor a checkpoint path")
    module_name, attr = spec.split(":", 1)
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"cannot import {module_name!r} for entrant {spec!r}: {exc}") from None
    obj = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"{module_name} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj
