"""Classical baselines of ship-gym: the Kalman filters of the seed wrapped as fixed policies.

``make_baseline(name, task_or_env)`` builds one of :data:`BASELINE_NAMES` for a ship id. Every
baseline is an SB3 ``PolicyPredictor`` (``predict(observation, state, episode_start,
deterministic) -> (actions, state)``) with attributes ``name``, ``privileged``, ``env_id`` and
``task``.

* ``measurement`` (:mod:`baselines.naive`), the naive estimate z(k) (persistence with the
  climatological spread on a Forecast id);
* ``climatology`` (:mod:`baselines.naive`, Forecast ids only): ``N(0, Var(q))`` at every lead;
* ``kalman-matched``, ``kalman-paper``, ``kalman-mismatched``, ``kalman-steady-state``,
  ``kalman-augmented`` (:mod:`baselines.filters`);
* ``lainiotis``, the adaptive partitioned filter (:mod:`baselines.lainiotis`);
* ``bayes``, the Bayes-optimal estimator not told the sea: a Rao-Blackwellized particle filter
  (:mod:`baselines.bayes`; ``make_baseline("bayes", task, particles=P)``).

On Predict ids each returns the h-step prediction ``q(k+h|k)``; on Forecast ids the Gaussian
forecast ``(2, L + 1)`` of ``q(k+l)`` for every lead (``ship_gym.forecast.gaussian_forecast``: the
Kalman family's exact predictive moments, :mod:`baselines.estimators`). The batched Kalman core is
:mod:`baselines.kalman`, the estimator machinery :mod:`baselines.estimators`; the buoy ids have
theirs in :mod:`baselines.buoy`.

Privileged baselines (``kalman-matched``, ``kalman-paper``, ``kalman-steady-state`` on random and
irregular seas) need each episode's true sea. Built from a :class:`~ship_gym.task.TaskSpec` (the
sealed form, what the arena uses) they receive it through ``observe_seas`` before the ``predict``
in which the episodes start; built from an env (single env, native vector env or SB3 VecEnv, for
scripts and SB3's ``evaluate_policy``) they read it from that env, or from ``est.bind(env)``;
built from an id string they are bound to their own ``gym.make(id)`` env, ``est.env``.
"""

from __future__ import annotations

from baselines.bayes import BayesEstimator
from baselines.estimators import KalmanEstimator, mixture_moments, resolve_task
from baselines.filters import (
    augmented_design,
    matched_design,
    mismatched_design,
    paper_prior_design,
)
from baselines.known_input import KnownInputKalmanEstimator
from baselines.lainiotis import lainiotis_bank
from baselines.naive import ClimatologyEstimator, MeasurementEstimator
from ship_gym.errors import UserInputError
from ship_gym.forecast import climatology
from ship_gym.model import LinearGaussianModel
from ship_gym.task import TaskSpec

BASELINE_NAMES = (
    "measurement",
    "kalman-matched",
    "kalman-paper",
    "kalman-mismatched",
    "kalman-steady-state",
    "kalman-augmented",
    "lainiotis",
    "bayes",
    "climatology",
)

FORECAST_BASELINE_NAMES = ("climatology",)
"""Baselines that only forecast: built for a Forecast id alone."""

PRIVILEGED_ON_RANDOM_SEAS = ("kalman-matched", "kalman-paper", "kalman-steady-state")
"""Baselines that read the episode's true sea on random, irregular and recorded seas (on a
recorded sea: its measured excitation, as a known input)."""


_DESIGNS = {  # the model each single Kalman filter assumes (kalman-steady-state: matched, with the DARE gain)
    "kalman-matched": matched_design, "kalman-paper": paper_prior_design, "kalman-mismatched": mismatched_design,
    "kalman-steady-state": matched_design, "kalman-augmented": augmented_design,
}


def _single(name: str, task: TaskSpec, env) -> KalmanEstimator:
    clairvoyant = task.sea_kind != "paper" and name in PRIVILEGED_ON_RANDOM_SEAS
    design, kw = _DESIGNS[name](task), dict(horizon_steps=task.horizon_steps, lead_steps=task.lead_steps,
                                                 env_id=task.env_id, steady=name == "kalman-steady-state")
    if clairvoyant and task.sea_kind == "recorded":  # the measured excitation as a known input
        est = KnownInputKalmanEstimator(name, design, task.model, **kw)
    else:
        est = KalmanEstimator(name, LinearGaussianModel.stack([design]), privileged=clairvoyant,
                              sea_model=task.model if clairvoyant else None, **kw)
    return est.bind(env) if clairvoyant and env is not None else est


def baseline_names(task: TaskSpec) -> tuple[str, ...]:
    """The names of :data:`BASELINE_NAMES` that build for ``task`` (the forecast-only ones on a
    Forecast id alone)."""
    return tuple(n for n in BASELINE_NAMES if task.forecasts or n not in FORECAST_BASELINE_NAMES)


def make_baseline(name: str, task_or_env, *, particles: int | None = None):
    """The baseline ``name`` for a ship task (:class:`TaskSpec`), an env instance or an id.
    ``particles``: the particles per episode of ``bayes`` (default: its own, per sea kind)."""
    if name not in BASELINE_NAMES:
        raise UserInputError(f"unknown baseline {name!r}; choose one of {', '.join(BASELINE_NAMES)}")
    if particles is not None and name != "bayes":
        raise UserInputError(f"particles is an argument of bayes, not of {name}")
    task, env = resolve_task(task_or_env)
    if task.family != "ship":
        raise UserInputError(f"{name} is a ship baseline; {task.env_id} is a {task.family} id")
    if name in FORECAST_BASELINE_NAMES and not task.forecasts:
        raise UserInputError(f"{name} is a forecast baseline; {task.env_id} is not a forecast id (it declares no lead times)")
    if name == "measurement":
        persistence = climatology(task).persistence if task.forecasts else None
        est = MeasurementEstimator(task.dt, task.horizon_steps, task.env_id, lead_steps=task.lead_steps,
                                   lead_variance=persistence)
    elif name == "climatology":
        est = ClimatologyEstimator(climatology(task).lead_variance, task.lead_steps, task.env_id)
    elif name in _DESIGNS:
        est = _single(name, task, env)
    elif name == "lainiotis":
        bank, _ = lainiotis_bank(task)
        est = KalmanEstimator(name, bank, horizon_steps=task.horizon_steps, lead_steps=task.lead_steps,
                              env_id=task.env_id)
    else:
        est = BayesEstimator(task, particles)
    est.task = task
    return est


__all__ = [
    "BASELINE_NAMES", "BayesEstimator", "ClimatologyEstimator", "FORECAST_BASELINE_NAMES", "KalmanEstimator",
    "KnownInputKalmanEstimator", "MeasurementEstimator", "PRIVILEGED_ON_RANDOM_SEAS", "baseline_names", "make_baseline",
    "mixture_moments", "resolve_task",
]
