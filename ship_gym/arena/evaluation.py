"""Rollout and scoring: one evaluation function for tests, benchmarks and the leaderboard.

``evaluate(entrant, env_id, episodes=100, seed=EVAL_SEED)`` runs the seed's Monte Carlo protocol
(100 runs of one 200-step episode each) on the id's native vector env, with the estimator's SB3
``predict`` called once per step for all episodes at once, and scores what the id's
:class:`~ship_gym.task.TaskSpec` declares:

* position and velocity MSE, ``10 log10(mean_{episodes, k} (x_hat - x)^2)`` in dB (buoy ids: the
  heave, and on BuoyEstimate-v0 the weighted six-DOF displacement error of its reward); on Predict ids
  the position error is that of ``q_hat(k + h | k)`` against ``q(k + h)``, over the predictions the
  env pays for (k + h within the episode) — so ``mean_reward = -sum_k error^2`` per episode exactly;
* the gap to a reference run on the same episodes (the oracle kalman-matched, the clairvoyant
  filter on random and irregular seas) in dB;
* per step ``k``: the MSE across episodes, the seed's normalized error index of eq. (10),
  ``(1/mc) sum_i (x_i(k) - x_hat_i(k)) / x_i(k)``, and, since eq. (10) divides by x(k) and explodes
  at its zero crossings, the robust normalized RMSE ``sqrt(mean_i e_i(k)^2 / mean_i x_i(k)^2)``;
* the estimator's throughput: env-steps per second spent inside ``predict``.

Sealing. The entrant is built from the task (``make(task)``), never from the env, and sees only
the observations and ``episode_start``. A privileged built-in entrant (``privileged = True``: the
clairvoyant oracles) also gets each new episode's sea through the one privileged channel:
``observe_seas(indices, seas)`` right before the ``predict`` in which those episodes start,
``seas`` being their rows of ``info["sea"]``. A user entrant never does, whatever it declares.
The truth (``info["state"]``) stays here.

Episodes are fixed by ``(seed, num_envs)``: the vector env is reset once with ``seed`` and, when
there are more episodes than sub-environments, continues through its NEXT_STEP autoreset, so that
``num_envs=1`` reproduces ``evaluate_policy`` on ``gym.make(env_id)`` seeded alike.
Training must use seeds below :data:`~ship_gym.task.EVAL_SEED` (the agents use 0 .. 9 999 999).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from ship_gym.arena.entrants import ORACLE, Entrant, resolve_entrant
from ship_gym.arena.intervals import gap_db_interval, mse_db_interval
from ship_gym.arena.sealed import build_estimator
from ship_gym.task import EVAL_SEED, TaskSpec, check_env_id
from ship_gym.threads import one_thread


EVAL_BATCH = 1000
"""Episodes run at once by default (more run batch after batch: the episodes of a run are fixed
by ``(seed, num_envs)``, so up to 1 000 episodes the batch is the whole run)."""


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
    position_mse_db_ci: tuple[float, float] = (math.nan, math.nan)
    """95 % interval over episodes (:func:`ship_gym.arena.intervals.mse_db_interval`)"""
    velocity_mse_db_ci: tuple[float, float] = (math.nan, math.nan)
    gap_db_ci: tuple[float, float] = (math.nan, math.nan)
    """paired 95 % interval of ``gap_db`` (:func:`ship_gym.arena.intervals.gap_db_interval`)"""
    per_step_mse: np.ndarray = field(default_factory=lambda: np.zeros(0))
    normalized_error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    normalized_rmse: np.ndarray = field(default_factory=lambda: np.zeros(0))
    episode_position_mse: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    """the position MSE of each episode (its scored steps): the unit of the intervals"""
    episode_velocity_mse: np.ndarray | None = field(default=None, repr=False)
    trace: dict = field(default_factory=dict, repr=False)

    def summary(self) -> dict[str, Any]:
        """The scalar fields (for tables and JSON)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.name not in _SERIES}

    def to_dict(self) -> dict[str, Any]:
        """The scalar fields and the per-step and per-episode series."""
        d = self.summary()
        for name in _SERIES - {"trace"}:
            value = getattr(self, name)
            d[name] = None if value is None else [float(v) for v in value]
        return d


_SERIES = {"per_step_mse", "normalized_error", "normalized_rmse", "episode_position_mse", "episode_velocity_mse", "trace"}


def db(mse: float) -> float:
    """``10 log10(mse)`` (-inf for a zero error)."""
    return 10.0 * math.log10(mse) if mse > 0 else -math.inf


def entrant_name(estimator) -> str:
    return str(getattr(estimator, "name", None) or type(estimator).__name__)


def make_vector_env(env_id: str, num_envs: int, env_kwargs: dict | None = None):
    """The id's native vector env; ValueError for an id that is not ship-gym's."""
    return gym.make_vec(check_env_id(env_id), num_envs=num_envs, vectorization_mode="vector_entry_point", **(env_kwargs or {}))


def evaluate(
    entrant,
    env_id: str,
    episodes: int = 100,
    seed: int = EVAL_SEED,
    num_envs: int | None = None,
    oracle: bool = True,
    keep_trace: bool = False,
    env_kwargs: dict | None = None,
    reference: "EvaluationResult | None" = None,
) -> EvaluationResult:
    """Evaluate an entrant on ``env_id`` (see the module docstring).

    ``entrant`` is a name of the entrant registry (a baseline, a shipped agent, ``module:attribute``
    or a checkpoint path: :func:`ship_gym.arena.entrants.resolve_entrant`), an
    :class:`~ship_gym.arena.entrants.Entrant`, a factory ``make(task) -> estimator`` or an object
    with ``predict(observation, state, episode_start, deterministic)``. ``gap_db`` is measured
    against ``reference`` (a result on the same episodes) or, with ``oracle=True`` on an id that
    has one, against the oracle run here; ``keep_trace`` keeps the first episodes' measurements,
    true positions and actions in ``result.trace`` (for the figures).
    """
    if not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    num_envs = int(num_envs or min(episodes, EVAL_BATCH))
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    if isinstance(entrant, str):
        entrant = resolve_entrant(entrant)
    venv = make_vector_env(env_id, num_envs, env_kwargs)
    try:
        task = venv.task
        if task.sea_kind == "recorded" and seed < EVAL_SEED:
            raise ValueError(f"{env_id} scores on its evaluation windows, which seeds from {EVAL_SEED:,} on draw; "
                             f"seed {seed:,} would draw training windows")
        if isinstance(entrant, Entrant):
            name, estimator = entrant.name, entrant.build(task)
        else:
            name, estimator = None, build_estimator(entrant, task)
        privileged = None if name is None or entrant.kind != "user" else False  # the channel is the built-ins' only
        with one_thread():
            result = rollout(estimator, venv, task, episodes, seed, keep_trace, privileged=privileged)
        if name is not None:
            result.entrant = name
        if reference is None and oracle and task.has_oracle:
            oracle_estimator = resolve_entrant(ORACLE).build(task)
            with one_thread():
                reference = rollout(oracle_estimator, venv, task, episodes, seed, False)
        if reference is not None:
            score_gap(result, reference)
    finally:
        venv.close()
        if isinstance(entrant, Entrant):
            entrant.close()  # a sealed entrant's worker ends with its run, and all it started
    return result


def score_gap(result: EvaluationResult, reference: EvaluationResult) -> EvaluationResult:
    """``result.gap_db``: its position MSE minus the reference's, in dB, on the same episodes."""
    same = lambda r: (r.env_id, r.episodes, r.seed, r.num_envs)  # noqa: E731
    if same(reference) != same(result):
        raise ValueError(f"the reference run of {reference.entrant} is not on the episodes of {result.entrant}")
    result.gap_db = result.position_mse_db - reference.position_mse_db
    if result.episodes >= 2:
        result.gap_db_ci = gap_db_interval(result.episode_position_mse, reference.episode_position_mse)
    return result


def rollout(estimator, venv, task: TaskSpec, episodes: int, seed: int, keep_trace: bool = False,
            privileged: bool | None = None) -> EvaluationResult:
    """Roll ``estimator`` over ``episodes`` episodes of ``venv`` (reset with ``seed``) and score
    them as ``task`` declares: the scoring behind :func:`evaluate`, which builds the sealed
    estimator first. Called directly, the estimator is whatever the caller trusts it to be.
    ``privileged``: whether it gets the privileged channel (None: as the estimator declares).

    The episodes run ``venv.num_envs`` at a time; each batch is scored as it ends and only running
    sums and one number per episode are kept (so 10 000 episodes cost no more memory than one batch)."""
    n = venv.num_envs
    T = task.episode_steps
    if T is None:
        raise ValueError(f"{task.env_id} has no max_episode_steps: evaluation needs finite episodes")
    h, qi, ai, weights = task.horizon_steps, task.scored_state, task.scored_action, task.weights
    if privileged is None:
        privileged = bool(getattr(estimator, "privileged", False))
    rounds = math.ceil(episodes / n)
    act_shape = (n,) + task.action_shape
    scored = T - h  # steps scored per episode: all on Estimate ids, the paid predictions on Predict ids
    episode_pos = np.empty(rounds * n)
    episode_vel = np.empty(rounds * n) if (h == 0 and weights is None and task.velocity_action is not None) else None
    sum_sq, sum_ratio, sum_truth_sq = np.zeros(scored), np.zeros(scored), np.zeros(scored)
    rewards = np.zeros(rounds * n)
    actions = np.empty((T, n) + task.action_shape)  # one batch: (step, sub-env, action)
    states = obs_trace = None
    trace = {}
    predict_time = 0.0
    state = None
    zeros = np.zeros(act_shape, dtype=np.float32)
    everyone = np.arange(n)
    for r in range(rounds):
        cols = slice(r * n, (r + 1) * n)
        if r == 0:
            obs, info = venv.reset(seed=seed)
            states = np.empty((T + 1, n, info["state"].shape[1]))
            obs_trace = np.empty((T + 1, n)) if keep_trace else None
        else:  # the NEXT_STEP autoreset step starts every sub-environment's next episode
            obs, _, _, _, info = venv.step(zeros)
        episode_start = np.ones(n, dtype=bool)
        for t in range(T):
            states[t] = info["state"]
            if keep_trace and r == 0:
                obs_trace[t] = obs[:, 0]
            start = time.perf_counter()
            if privileged and t == 0:  # the privileged channel: the new episodes' seas, nothing else
                estimator.observe_seas(everyone, np.array(info["sea"]))
            action, state = estimator.predict(obs, state=state, episode_start=episode_start, deterministic=True)
            predict_time += time.perf_counter() - start
            action = np.asarray(action)
            if action.shape != act_shape:
                raise ValueError(f"{entrant_name(estimator)} returned actions of shape {action.shape}, {task.env_id} needs {act_shape}")
            actions[t] = action
            obs, reward, terminated, truncated, info = venv.step(action)
            rewards[cols] += reward
            episode_start = np.zeros(n, dtype=bool)
        if not truncated.all():
            raise RuntimeError(f"{task.env_id}: episodes did not end after {T} steps")
        states[T] = info["state"]
        if keep_trace and r == 0:
            obs_trace[T] = obs[:, 0]
            k = min(episodes, n, 4)
            trace = {"dt": task.dt, "horizon_steps": h, "measurement": obs_trace[:, :k].T.copy(),
                     "position": states[:, :k, qi].T.copy(), "action": actions[:, :k, ai].T.copy()}
        # this batch's scores; the last batch may hold sub-episodes beyond the ones asked for
        m = min(n, episodes - r * n)
        if h == 0:
            truth = states[:T, :m, qi]
            pos_err = actions[:, :m, ai] - truth
            if weights is not None:  # six-DOF estimate: the weighted squared error of all displacements
                sq_err = np.sum(np.asarray(weights) * (actions[:, :m] - states[:T, :m, :len(weights)]) ** 2, axis=-1)
            else:
                sq_err = pos_err**2
                if episode_vel is not None:
                    vel_err = actions[:, :m, task.velocity_action] - states[:T, :m, task.velocity_state]
                    episode_vel[r * n:r * n + m] = np.mean(vel_err**2, axis=0)
        else:  # prediction made at k scored against the truth at k + h: the ones the env pays (k + h <= T - 1)
            truth = states[h:T, :m, qi]
            pos_err = actions[: T - h, :m, ai] - truth
            sq_err = pos_err**2
        episode_pos[r * n:r * n + m] = np.mean(sq_err, axis=0)
        sum_sq += np.sum(sq_err, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            sum_ratio += np.sum(-pos_err / truth, axis=1)  # (x - x_hat) / x, seed eq. (10)
        sum_truth_sq += np.sum(truth**2, axis=1)
    E = episodes
    episode_pos, rewards = episode_pos[:E], rewards[:E]
    if episode_vel is not None:
        episode_vel = episode_vel[:E]
    with np.errstate(divide="ignore", invalid="ignore"):
        per_step, eq10 = sum_sq / E, sum_ratio / E
        nrmse = np.sqrt(sum_sq / sum_truth_sq)
    pos_mse = float(np.mean(episode_pos))
    vel_mse = float(np.mean(episode_vel)) if episode_vel is not None else math.nan
    result = EvaluationResult(
        entrant=entrant_name(estimator),
        env_id=task.env_id,
        episodes=E,
        seed=seed,
        num_envs=n,
        privileged=privileged,
        position_mse_db=db(pos_mse),
        velocity_mse_db=db(vel_mse) if not math.isnan(vel_mse) else math.nan,
        mean_reward=float(np.mean(rewards)),
        std_reward=float(np.std(rewards)),
        steps_per_second=rounds * n * T / predict_time if predict_time > 0 else math.inf,
        per_step_mse=per_step,
        normalized_error=eq10,
        normalized_rmse=nrmse,
        episode_position_mse=episode_pos,
        episode_velocity_mse=episode_vel,
    )
    if E >= 2:
        result.position_mse_db_ci = mse_db_interval(episode_pos)
        if episode_vel is not None:
            result.velocity_mse_db_ci = mse_db_interval(episode_vel)
    result.trace = trace
    return result
