"""What a leaderboard ranks on an id: the position MSE in dB, or on a Forecast id the mean log score.

Every comparison of two rows of an id -- its rank, its gap to the oracle and to ``bayes``, the
impossibility guard, the verdict -- goes through the id's :class:`Metric`: which row key holds
the ranked value, whether higher is better, where its gaps go, and the paired interval of how much
worse one entrant's per-episode values are than another's on the same episodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ship_gym.arena.intervals import Z95, difference_interval, gap_db_interval
from ship_gym.registration import FORECAST_ENV_IDS


@dataclass(frozen=True)
class Metric:
    """The ranked quantity of an id (module docstring)."""

    key: str
    """the row's ranked value"""
    higher_is_better: bool
    gap: str
    """row key of the gap to the oracle (positive: worse than the oracle)"""
    gap_bayes: str
    unit: str
    close: float
    """how close to the best value an entrant must be to count among the best (the verdict's cheapest)"""

    def value(self, row: dict) -> float:
        """The row's ranked value as a float (NaN if it has none)."""
        try:
            return float(row.get(self.key))
        except (TypeError, ValueError):
            return math.nan

    def loss(self, row: dict) -> float:
        """The row's value oriented so that lower is better, missing or NaN last: the sort key."""
        v = self.value(row)
        return math.inf if math.isnan(v) else -v if self.higher_is_better else v

    def gap_value(self, value: float, reference: float) -> float:
        """How much worse ``value`` is than ``reference``, in the metric's unit."""
        return reference - value if self.higher_is_better else value - reference

    def worse_interval(self, x, y, z: float = Z95) -> tuple[float, float]:
        """Paired interval of how much worse the per-episode values ``x`` are than ``y`` (same
        episodes): the gap in dB of their MSEs, or the difference of their mean log scores."""
        return difference_interval(y, x, z) if self.higher_is_better else gap_db_interval(x, y, z)

    @staticmethod
    def per_episode(result):
        """The per-episode values of a result that the intervals compare."""
        return result.episode_log_score if hasattr(result, "episode_log_score") else result.episode_position_mse


MSE = Metric("position_mse_db", False, "gap_db", "gap_bayes_db", "dB", 0.1)
LOG_SCORE = Metric("log_score", True, "gap_nats", "gap_bayes_nats", "nats", 0.01)


def metric_of(env_id: str) -> Metric:
    """The metric of an id: the log score on the Forecast ids, the position MSE elsewhere."""
    return LOG_SCORE if env_id in FORECAST_ENV_IDS else MSE


__all__ = ["LOG_SCORE", "MSE", "Metric", "metric_of"]
