"""The scores of a forecast id: per lead, per row, with their intervals over episodes.

A forecaster on a Forecast id answers after each ``z(k)`` a Gaussian ``N(m_l(k), s_l(k)^2)`` of
``q(k + l)`` for every lead ``l = 0 .. L`` (:mod:`ship_gym.forecast`). Scored are exactly the
forecasts the env pays: at lead ``l`` those made at ``k = 0 .. T - 1 - l``, against ``q(k + l)``.
Per episode ``i`` and lead ``l`` the means over those ``T - l`` forecasts of

* the squared error ``(m - q)^2``, the log score ``LS`` (nats), the CRPS (m), and whether the
  central 50 % and 90 % intervals ``m +- z_p s`` hold ``q`` (:data:`~ship_gym.forecast.NOMINAL_COVERAGE`),

are the unit of every interval (95 %, normal approximation over the ``E`` episodes:
:func:`~ship_gym.arena.intervals.mean_interval`). Per lead the run reports

* RMSE ``sqrt(mean_i mse_il)``; skill ``1 - mean_i mse_il / Var(q)``, with ``Var(q)`` the id's
  stationary variance (:func:`ship_gym.forecast.climatology`, stated in the result): a perfect
  forecast has skill 1, the stationary distribution 0. (The episodes start from ``x(0) ~ N(0, I)``
  and move less than the stationary sea in their first tens of seconds, so the climatology of
  their scored positions, the ``climatology`` baseline, scores a little above 0.)
* the mean log score and CRPS; the coverage of both intervals.

and per row

* ``log_score``: the mean log score over leads (each lead weighted alike), per episode
  ``LS_i = mean_l LS_il``; its paired gap to a reference run on the same episodes, ``gap_nats =
  mean_i (LS_ref,i - LS_i)`` (positive: worse than the reference) with the paired interval;
* ``crps``: the mean CRPS over leads;
* ``usable_horizon_s``: the first lead (s) whose skill falls below :data:`USABLE_SKILL`; its
  interval runs from the first lead whose skill interval reaches below it to the first whose
  interval lies wholly below it (pointwise intervals); ``inf`` when the skill never falls below;
* ``calibration_error``: ``100 mean_{l, p} |coverage_l(p) - p|``, in percentage points.

On a recorded sea the curves also hold, per measured record (``info["sea"][0]``), its episodes'
mean log score, usable horizon and calibration error: whether a forecaster stays calibrated in
the Gullfaks storm is a question of that record alone.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ship_gym.arena.intervals import Z95, difference_interval, mean_interval
from ship_gym.forecast import NOMINAL_COVERAGE, climatology, clip_log_std, crps, interval_half_widths, log_score
from ship_gym.play import Played
from ship_gym.task import TaskSpec

USABLE_SKILL = 0.5
"""The skill below which a forecast is no longer usable: its error variance is half the climatological one."""

PER_LEAD = ("rmse", "skill", "log_score", "crps", "coverage_50", "coverage_90")
"""The per-lead series of a result, each with an interval ``KEY_ci`` of shape ``(L + 1, 2)``."""

RELIABILITY_LEVELS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95)
"""The nominal probabilities of the central intervals of the reliability diagram: observed
coverage, over every lead, against each."""


@dataclass
class ForecastResult:
    """What :func:`ship_gym.arena.evaluation.evaluate` measures for one forecaster on one Forecast id."""

    entrant: str
    env_id: str
    episodes: int
    seed: int
    num_envs: int
    privileged: bool
    log_score: float
    crps: float
    usable_horizon_s: float
    calibration_error: float
    mean_reward: float
    std_reward: float
    steps_per_second: float
    climatological_variance: float
    lead_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    log_score_ci: tuple[float, float] = (math.nan, math.nan)
    crps_ci: tuple[float, float] = (math.nan, math.nan)
    usable_horizon_s_ci: tuple[float, float] = (math.nan, math.nan)
    gap_nats: float = math.nan
    gap_nats_ci: tuple[float, float] = (math.nan, math.nan)
    per_lead: dict = field(default_factory=dict, repr=False)
    """``PER_LEAD`` series ``(L + 1,)`` and their ``_ci`` ``(L + 1, 2)``"""
    episode_log_score: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    """each episode's mean log score over leads: the unit of the row's intervals and of its rank"""
    per_record: dict = field(default_factory=dict, repr=False)
    """on a recorded sea, per record: episodes, log_score, usable_horizon_s, calibration_error"""
    reliability: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    """observed coverage of the central intervals of :data:`RELIABILITY_LEVELS`, over every lead"""
    trace: dict = field(default_factory=dict, repr=False)
    score: "ForecastScore | None" = field(default=None, repr=False, compare=False)

    def summary(self) -> dict[str, Any]:
        """The scalar fields (for tables and JSON)."""
        skip = {"per_lead", "episode_log_score", "trace", "score", "lead_times", "reliability", "per_record"}
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in skip}

    def curves(self) -> dict[str, Any]:
        """What the figures and pages draw, as lists: the lead times, every per-lead series with its
        interval, and the reliability diagram's levels and observed coverage."""
        d = {"lead_times": [float(v) for v in self.lead_times]}
        for key, value in self.per_lead.items():
            d[key] = np.asarray(value, dtype=float).tolist()
        d["reliability_levels"] = list(RELIABILITY_LEVELS)
        d["reliability"] = [float(v) for v in self.reliability]
        if self.per_record:
            d["per_record"] = self.per_record
        return d

    def to_dict(self) -> dict[str, Any]:
        """The scalar fields, the curves (under ``curves``, as in a leaderboard row) and the
        per-episode log scores."""
        d = {**self.summary(), "curves": self.curves()}
        d["episode_log_score"] = [float(v) for v in self.episode_log_score]
        return d


class ForecastScore:
    """The scores of a forecast run as its batches end (:meth:`add`), mergeable across batches
    played apart (:meth:`merge`), read out by :meth:`result` (module docstring)."""

    def __init__(self, task: TaskSpec):
        self.task = task
        self.sums: dict[str, list[np.ndarray]] = {k: [] for k in ("sq", "ls", "crps", "cover_50", "cover_90", "reliability")}
        self.rewards: list[np.ndarray] = []
        self.records: list[np.ndarray] = []
        self.env_steps, self.seconds = 0, 0.0

    def add(self, played: Played) -> None:
        """Score one batch of whole episodes: its forecasts ``(T, m, 2, L + 1)`` and true states."""
        task, T, L = self.task, self.task.episode_steps, self.task.lead_steps
        q = played.states[:T, :, task.scored_state]
        m = q.shape[1]
        per = {k: np.empty((m, L + 1)) for k in self.sums}
        per["reliability"] = np.zeros((m, len(RELIABILITY_LEVELS)))
        half, widths = interval_half_widths(), interval_half_widths(RELIABILITY_LEVELS)
        for lead in range(L + 1):
            truth = q[lead:T]
            mean = played.actions[:T - lead, :, 0, lead]
            log_std = clip_log_std(played.actions[:T - lead, :, 1, lead])
            err = mean - truth
            per["sq"][:, lead] = np.mean(err * err, axis=0)
            per["ls"][:, lead] = np.mean(log_score(truth, mean, log_std), axis=0)
            per["crps"][:, lead] = np.mean(crps(truth, mean, log_std), axis=0)
            u = np.abs(err) * np.exp(-log_std)
            per["cover_50"][:, lead] = np.mean(u <= half[0], axis=0)
            per["cover_90"][:, lead] = np.mean(u <= half[1], axis=0)
            per["reliability"] += np.mean(u[..., None] <= widths, axis=0) / (L + 1)
        for k, v in per.items():
            self.sums[k].append(v)
        if task.sea_kind == "recorded":
            self.records.append(played.seas[:, 0].astype(int))
        self.rewards.append(played.rewards)
        self.env_steps += played.env_steps
        self.seconds += played.seconds

    def merge(self, other: "ForecastScore") -> "ForecastScore":
        """This run's score followed by ``other``'s (the next batches of the same run)."""
        for k in self.sums:
            self.sums[k] += other.sums[k]
        for name in ("records", "rewards", "env_steps", "seconds"):
            setattr(self, name, getattr(self, name) + getattr(other, name))
        return self

    def result(self, entrant: str, seed: int, num_envs: int, privileged: bool) -> ForecastResult:
        """The run's :class:`ForecastResult` over the ``E`` episodes added (module docstring)."""
        task = self.task
        per = {k: np.concatenate(v) for k, v in self.sums.items()}  # (E, L + 1) each
        E = per["sq"].shape[0]
        var_q = climatology(task).stationary_variance
        lead_times = task.lead_times
        series, intervals = {}, {}

        def put(key, values, transform=lambda a: a):
            series[key] = transform(np.mean(values, axis=0))
            intervals[key] = (transform(np.array([mean_interval(lead) for lead in values.T])) if E >= 2
                              else np.full((values.shape[1], 2), math.nan))

        put("rmse", per["sq"], lambda a: np.sqrt(np.maximum(a, 0.0)))
        put("skill", per["sq"], lambda a: 1.0 - a / var_q)
        intervals["skill"] = intervals["skill"][:, ::-1]  # 1 - mse: the MSE's upper end is the skill's lower
        for key, sums in zip(PER_LEAD[2:], ("ls", "crps", "cover_50", "cover_90")):
            put(key, per[sums])
        episode_ls = per["ls"].mean(axis=1)
        rewards = np.concatenate(self.rewards)
        result = ForecastResult(
            entrant=entrant, env_id=task.env_id, episodes=E, seed=seed, num_envs=num_envs, privileged=privileged,
            log_score=float(np.mean(episode_ls)),
            crps=float(np.mean(per["crps"])),
            usable_horizon_s=_first_below(series["skill"], lead_times),
            calibration_error=_calibration_error(series["coverage_50"], series["coverage_90"]),
            mean_reward=float(np.mean(rewards)), std_reward=float(np.std(rewards)),
            steps_per_second=self.env_steps / self.seconds if self.seconds > 0 else math.inf,
            climatological_variance=var_q, lead_times=lead_times,
            per_lead={**series, **{f"{k}_ci": v for k, v in intervals.items()}},
            episode_log_score=episode_ls, reliability=per["reliability"].mean(axis=0), score=self,
        )
        if self.records:
            result.per_record = _per_record(per, np.concatenate(self.records), var_q, lead_times)
        if E >= 2:
            result.log_score_ci = mean_interval(episode_ls)
            result.crps_ci = mean_interval(per["crps"].mean(axis=1))
            skill_lo, skill_hi = intervals["skill"][:, 0], intervals["skill"][:, 1]
            result.usable_horizon_s_ci = (_first_below(skill_lo, lead_times), _first_below(skill_hi, lead_times))
        return result


def _calibration_error(cover_50: np.ndarray, cover_90: np.ndarray) -> float:
    coverage = np.stack([cover_50, cover_90])
    return float(100.0 * np.mean(np.abs(coverage - np.array(NOMINAL_COVERAGE)[:, None])))


def _per_record(per: dict, records: np.ndarray, var_q: float, lead_times: np.ndarray) -> dict:
    """Per measured record: its episodes, mean log score, usable horizon and calibration error."""
    from ship_gym.records import RECORDS

    out = {}
    for index, rec in enumerate(RECORDS):
        mine = records == index
        if not mine.any():
            continue
        mean = {k: per[k][mine].mean(axis=0) for k in ("sq", "ls", "cover_50", "cover_90")}
        out[rec.name] = {"episodes": int(mine.sum()), "log_score": float(mean["ls"].mean()),
                         "usable_horizon_s": _first_below(1.0 - mean["sq"] / var_q, lead_times),
                         "calibration_error": _calibration_error(mean["cover_50"], mean["cover_90"])}
    return out


def _first_below(skill: np.ndarray, lead_times: np.ndarray) -> float:
    """The first lead time whose skill is below :data:`USABLE_SKILL` (inf if none is)."""
    below = np.flatnonzero(skill < USABLE_SKILL)
    return float(lead_times[below[0]]) if below.size else math.inf


def forecast_gap(result: ForecastResult, reference: ForecastResult) -> tuple[float, tuple[float, float]]:
    """``(gap, interval)``: the reference's mean log score minus ``result``'s, in nats, on the same
    episodes, with its paired 95 % interval (positive: ``result`` forecasts worse)."""
    gap = reference.log_score - result.log_score
    if result.episodes < 2:
        return gap, (math.nan, math.nan)
    return gap, difference_interval(reference.episode_log_score, result.episode_log_score, Z95)


def forecast_trace(task: TaskSpec, played: Played, episodes: int = 4) -> dict:
    """The first episodes' measurements, true positions and forecasts ``(k, T, 2, L + 1)``, for the fan charts."""
    k = min(played.obs.shape[1], episodes)
    return {"dt": task.dt, "lead_steps": task.lead_steps,
            "measurement": np.ascontiguousarray(played.obs[:, :k, 0].T, dtype=float),
            "position": played.states[:, :k, task.scored_state].T.copy(),
            "forecast": np.ascontiguousarray(np.moveaxis(played.actions[:, :k], 1, 0))}


__all__ = ["PER_LEAD", "RELIABILITY_LEVELS", "USABLE_SKILL", "ForecastResult", "ForecastScore", "forecast_gap", "forecast_trace"]
