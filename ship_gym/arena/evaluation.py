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

On a Forecast id the scores are those of :mod:`ship_gym.arena.forecast_score` (per lead: RMSE,
skill, log score, CRPS, coverage; per row: the mean log score and its gap in nats, the usable
horizon, the calibration error) in a :class:`~ship_gym.arena.forecast_score.ForecastResult`.

Sealing. The entrant is built from the task (``make(task)``), never from the env, and sees only
the observations and ``episode_start``. A privileged built-in entrant (``privileged = True``: the
clairvoyant oracles) also gets each new episode's sea through the one privileged channel of
:func:`ship_gym.play.play`; a user entrant never does, whatever it declares. The truth
(``info["state"]``) stays here.

Episodes are fixed by ``(seed, num_envs)`` (:func:`ship_gym.play.play`), so that ``num_envs=1``
reproduces ``evaluate_policy`` on ``gym.make(env_id)`` seeded alike.
Training must use seeds below :data:`~ship_gym.task.EVAL_SEED` (the agents use 0 .. 9 999 999).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from ship_gym.arena.entrants import ORACLE, Entrant, resolve_entrant
from ship_gym.arena.forecast_score import ForecastResult, ForecastScore, forecast_gap, forecast_trace
from ship_gym.arena.intervals import gap_db_interval, mse_db_interval
from ship_gym.arena.sealed import build_estimator
from ship_gym.errors import UserInputError
from ship_gym.play import Played, db, entrant_name, play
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
    score: "Score | None" = field(default=None, repr=False, compare=False)
    """the sums the numbers were read from (:class:`Score`): results of batches of one run merge through them"""

    def summary(self) -> dict[str, Any]:
        """The scalar fields (for tables and JSON)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.name not in _SERIES | {"score"}}

    def to_dict(self) -> dict[str, Any]:
        """The scalar fields and the per-step and per-episode series."""
        d = self.summary()
        for name in _SERIES - {"trace"}:
            value = getattr(self, name)
            d[name] = None if value is None else [float(v) for v in value]
        return d


_SERIES = {"per_step_mse", "normalized_error", "normalized_rmse", "episode_position_mse", "episode_velocity_mse", "trace"}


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
        raise UserInputError(f"episodes must be a positive integer, got {episodes!r}")
    num_envs = int(num_envs or min(episodes, EVAL_BATCH))
    if num_envs < 1:
        raise UserInputError(f"num_envs must be >= 1, got {num_envs}")
    if isinstance(entrant, str):
        entrant = resolve_entrant(entrant)
    venv = make_vector_env(env_id, num_envs, env_kwargs)
    try:
        task = venv.task
        if task.sea_kind == "recorded" and seed < EVAL_SEED:
            raise UserInputError(f"{env_id} scores on its evaluation windows, which seeds from {EVAL_SEED:,} on draw; "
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


def score_gap(result, reference):
    """``result.gap_db``: its position MSE minus the reference's, in dB, on the same episodes (on a
    Forecast id ``result.gap_nats``: the reference's mean log score minus its own)."""
    same = lambda r: (r.env_id, r.episodes, r.seed, r.num_envs)  # noqa: E731
    if same(reference) != same(result):
        raise ValueError(f"the reference run of {reference.entrant} is not on the episodes of {result.entrant}")
    if isinstance(result, ForecastResult):
        result.gap_nats, result.gap_nats_ci = forecast_gap(result, reference)
        return result
    result.gap_db = result.position_mse_db - reference.position_mse_db
    if result.episodes >= 2:
        result.gap_db_ci = gap_db_interval(result.episode_position_mse, reference.episode_position_mse)
    return result


def rollout(estimator, venv, task: TaskSpec, episodes: int, seed: int, keep_trace: bool = False,
            privileged: bool | None = None) -> EvaluationResult:
    """Play ``estimator`` over ``episodes`` episodes of ``venv`` reset with ``seed``
    (:func:`ship_gym.play.play`) and score them as ``task`` declares (:class:`Score`): the run
    behind :func:`evaluate`, which builds the sealed estimator first. Called directly, the
    estimator is whatever the caller trusts it to be. ``privileged``: whether it gets the
    privileged channel (None: as the estimator declares). Each batch is scored as it ends, so
    10 000 episodes cost no more memory than one batch."""
    if privileged is None:
        privileged = bool(getattr(estimator, "privileged", False))
    score, trace = (ForecastScore(task) if task.forecasts else Score(task)), {}
    for played in play(estimator, venv, task, episodes, seed, privileged=privileged):
        if keep_trace and not trace:
            trace = forecast_trace(task, played) if task.forecasts else _trace(task, played)
        score.add(played)
    result = score.result(entrant_name(estimator), seed, venv.num_envs, privileged)
    result.trace = trace
    return result


def _trace(task: TaskSpec, played: Played) -> dict:
    """The first (up to 4) episodes' measurements, true positions and actions, for the figures."""
    k = min(played.obs.shape[1], 4)
    return {"dt": task.dt, "horizon_steps": task.horizon_steps,
            "measurement": np.ascontiguousarray(played.obs[:, :k, 0].T, dtype=float),
            "position": played.states[:, :k, task.scored_state].T.copy(),
            "action": played.actions[:, :k, task.scored_action].T.copy()}


class Score:
    """The scores of a run as its batches end (:meth:`add`), mergeable across batches played
    apart (:meth:`merge`), read out by :meth:`result`. Kept: per scored step ``k`` (``T - h`` of
    them) the sums over episodes of ``e(k)^2``, of ``-e(k) / x(k)`` and of ``x(k)^2``; per episode
    its position MSE (and velocity MSE on Estimate ids with a velocity) and its total reward.
    ``e = x_hat - x`` is the error of the scored action: at ``k`` on Estimate ids, of the
    prediction made at ``k`` against ``x(k + h)`` on Predict ids; on a six-DOF task ``e(k)^2`` is
    the weighted squared error of all displacements, and eq. (10)'s ratio that of the scored one.
    """

    def __init__(self, task: TaskSpec):
        self.task = task
        scored = task.episode_steps - task.horizon_steps
        self.sum_sq, self.sum_ratio, self.sum_truth_sq = np.zeros(scored), np.zeros(scored), np.zeros(scored)
        self.has_velocity = task.horizon_steps == 0 and task.weights is None and task.velocity_action is not None
        self.episode_position, self.episode_velocity, self.rewards = [], [], []
        self.env_steps, self.seconds = 0, 0.0

    def add(self, played: Played) -> None:
        """Score one batch of whole episodes (its actions and true states)."""
        task, T, h = self.task, self.task.episode_steps, self.task.horizon_steps
        qi, ai, weights, actions, states = task.scored_state, task.scored_action, task.weights, played.actions, played.states
        # on Predict ids the prediction made at k against the truth at k + h: the ones the env pays (k + h <= T - 1)
        truth = states[h:T, :, qi]
        pos_err = actions[:T - h, :, ai] - truth
        sq_err = pos_err**2
        if h == 0 and weights is not None:  # six-DOF estimate: the weighted squared error of all displacements
            sq_err = np.sum(np.asarray(weights) * (actions - states[:T, :, :len(weights)]) ** 2, axis=-1)
        if self.has_velocity:
            vel_err = actions[:, :, task.velocity_action] - states[:T, :, task.velocity_state]
            self.episode_velocity.append(np.mean(vel_err**2, axis=0))
        self.episode_position.append(np.mean(sq_err, axis=0))
        self.sum_sq += np.sum(sq_err, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            self.sum_ratio += np.sum(-pos_err / truth, axis=1)  # (x - x_hat) / x, seed eq. (10)
        self.sum_truth_sq += np.sum(truth**2, axis=1)
        self.rewards.append(played.rewards)
        self.env_steps += played.env_steps
        self.seconds += played.seconds

    def merge(self, other: "Score") -> "Score":
        """This run's score followed by ``other``'s (the next batches of the same run, played
        apart): the sums added in batch order, as one process adds them, the episodes joined."""
        for name in ("sum_sq", "sum_ratio", "sum_truth_sq", "episode_position", "episode_velocity", "rewards",
                     "env_steps", "seconds"):
            setattr(self, name, getattr(self, name) + getattr(other, name))
        return self

    def result(self, entrant: str, seed: int, num_envs: int, privileged: bool) -> EvaluationResult:
        """The run's :class:`EvaluationResult` (module docstring) over the ``E`` episodes added:
        MSE ``10 log10 mean_i mse_i``, the per-step MSE ``sum_sq / E``, eq. (10) ``sum_ratio / E``,
        the normalized RMSE ``sqrt(sum_sq / sum_truth_sq)``, 95 % intervals over episodes."""
        episode_pos, rewards = np.concatenate(self.episode_position), np.concatenate(self.rewards)
        episode_vel = np.concatenate(self.episode_velocity) if self.has_velocity else None
        E = len(episode_pos)
        with np.errstate(divide="ignore", invalid="ignore"):
            per_step, eq10 = self.sum_sq / E, self.sum_ratio / E
            nrmse = np.sqrt(self.sum_sq / self.sum_truth_sq)
        result = EvaluationResult(
            entrant=entrant,
            env_id=self.task.env_id,
            episodes=E,
            seed=seed,
            num_envs=num_envs,
            privileged=privileged,
            position_mse_db=db(float(np.mean(episode_pos))),
            velocity_mse_db=db(float(np.mean(episode_vel))) if episode_vel is not None else math.nan,
            mean_reward=float(np.mean(rewards)),
            std_reward=float(np.std(rewards)),
            steps_per_second=self.env_steps / self.seconds if self.seconds > 0 else math.inf,
            per_step_mse=per_step,
            normalized_error=eq10,
            normalized_rmse=nrmse,
            episode_position_mse=episode_pos,
            episode_velocity_mse=episode_vel,
            score=self,
        )
        if E >= 2:
            result.position_mse_db_ci = mse_db_interval(episode_pos)
            if episode_vel is not None:
                result.velocity_mse_db_ci = mse_db_interval(episode_vel)
        return result
