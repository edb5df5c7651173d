"""Classical baselines of ship-gym: the Kalman filters of the seed wrapped as fixed policies.

``make_baseline(name, env_or_id)`` builds one of :data:`BASELINE_NAMES` for an id (DESIGN.md §3).
Every baseline is an SB3 ``PolicyPredictor`` (``predict(observation, state, episode_start,
deterministic) -> (actions, state)``) with attributes ``name``, ``privileged`` and ``env_id``.

* ``measurement`` (:mod:`baselines.naive`), the naive estimate z(k);
* ``kalman-matched``, ``kalman-paper``, ``kalman-mismatched``, ``kalman-steady-state``,
  ``kalman-augmented`` (:mod:`baselines.filters`);
* ``lainiotis``, the adaptive partitioned filter (:mod:`baselines.lainiotis`).

On Predict ids each returns the h-step prediction ``q(k+h|k)``. The batched Kalman core is
:mod:`baselines.kalman`, the estimator machinery :mod:`baselines.estimators`.

Privileged baselines (``kalman-matched``, ``kalman-paper``, ``kalman-steady-state`` on random and
irregular seas) read each episode's true sea from the env they were built with: pass the env you
evaluate on, or ``est.bind(env)``; built from an id string they are bound to their own
``gym.make(id)`` env, ``est.env``.
"""

from __future__ import annotations

from baselines.estimators import KalmanEstimator, env_sea_reader, mixture_moments
from baselines.filters import (
    EnvInfo,
    augmented_design,
    matched_design,
    mismatched_design,
    paper_prior_design,
)
from baselines.lainiotis import lainiotis_bank
from baselines.naive import MeasurementEstimator
from ship_gym.model import LinearGaussianModel

BASELINE_NAMES = (
    "measurement",
    "kalman-matched",
    "kalman-paper",
    "kalman-mismatched",
    "kalman-steady-state",
    "kalman-augmented",
    "lainiotis",
)

PRIVILEGED_ON_RANDOM_SEAS = ("kalman-matched", "kalman-paper", "kalman-steady-state")
"""Baselines that read the episode's true sea on random and irregular seas."""


def _single(name, design, info, env, **kw) -> KalmanEstimator:
    clairvoyant = info.sea_kind != "paper" and name in PRIVILEGED_ON_RANDOM_SEAS
    est = KalmanEstimator(
        name, LinearGaussianModel.stack([design]), horizon_steps=info.horizon_steps, env_id=info.env_id,
        privileged=clairvoyant, sea_reader=env_sea_reader(env) if clairvoyant else None, **kw,
    )
    if clairvoyant:
        est.env = env
    return est


def make_baseline(name: str, env_or_id):
    """The baseline ``name`` for an env instance (single env, native vector env or SB3 VecEnv) or an id."""
    if name not in BASELINE_NAMES:
        raise ValueError(f"unknown baseline {name!r}; choose one of {', '.join(BASELINE_NAMES)}")
    info, env = EnvInfo.resolve(env_or_id)
    if name == "measurement":
        return MeasurementEstimator(info.base_model.dt, info.horizon_steps, info.env_id)
    if name == "kalman-matched":
        return _single(name, matched_design(info), info, env)
    if name == "kalman-paper":
        return _single(name, paper_prior_design(info), info, env)
    if name == "kalman-mismatched":
        return _single(name, mismatched_design(info), info, env)
    if name == "kalman-steady-state":
        return _single(name, matched_design(info), info, env, steady=True)
    if name == "kalman-augmented":
        return _single(name, augmented_design(info), info, env)
    bank, _ = lainiotis_bank(info)
    return KalmanEstimator(name, bank, horizon_steps=info.horizon_steps, env_id=info.env_id)


__all__ = [
    "BASELINE_NAMES", "EnvInfo", "KalmanEstimator", "MeasurementEstimator", "PRIVILEGED_ON_RANDOM_SEAS",
    "make_baseline", "mixture_moments",
]
