"""Confidence intervals over episodes: how sure each number of the leaderboard is.

Episodes are the independent unit (each has its own sea, initial state and noise; the steps
within an episode are not independent). With ``x_i`` an entrant's mean squared error over the
scored steps of episode ``i`` (every episode of an id scores the same number of steps, so the
run's MSE is ``m = mean_i x_i``):

* **MSE in dB** (delta method): ``10 log10 m`` with the standard error
  ``se = (10 / ln 10) * s_x / (m sqrt(n))``, ``s_x`` the sample standard deviation of the ``x_i``;
  the 95 % interval is ``10 log10 m +- 1.96 se``.
* **Paired gap in dB** between entrants ``a`` and ``b`` scored on the *same* episodes:
  ``d = 10 log10(m_a / m_b)``; linearised, ``d - d_true ~ (10 / ln 10) mean_i u_i`` with
  ``u_i = x_ai / m_a - x_bi / m_b``, so ``se = (10 / ln 10) s_u / sqrt(n)``. Because ``x_ai`` and
  ``x_bi`` share the episode's sea and noise, ``s_u`` is much smaller than the unpaired spread
  (the interval of a difference is far tighter than the difference of intervals).
* **Paired bootstrap** (the check of the delta method): ``B`` resamples of the episode indices
  with replacement, from a generator with a fixed seed, the same indices for both entrants;
  the 2.5 and 97.5 percentiles of the resampled ``d``. :func:`bootstrap_gap_interval`; the tests
  show that the two methods agree.

Two entrants are **tied** when the paired interval of their gap contains 0: the data cannot tell
which is better. The leaderboard ranks tied entrants alike.
"""

from __future__ import annotations

import math

import numpy as np

from ship_gym.errors import UserInputError

Z95 = 1.959963984540054
"""The two-sided 95 % quantile of the standard normal."""

DB = 10.0 / math.log(10.0)
"""d(10 log10 m) / d(ln m)."""

BOOTSTRAP_SEED = 0
BOOTSTRAP_RESAMPLES = 2000


def _per_episode(x, name: str) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 2:
        raise UserInputError(f"{name}: an interval needs the errors of at least 2 episodes, got shape {x.shape}")
    return x


def mse_db_interval(x) -> tuple[float, float]:
    """95 % interval of ``10 log10 mean(x)`` from per-episode MSEs ``x`` (delta method); (nan, nan)
    when the MSE is not positive and finite."""
    x = _per_episode(x, "mse_db_interval")
    m = float(np.mean(x))
    if not (m > 0 and math.isfinite(m)):
        return (math.nan, math.nan)
    half = Z95 * DB * float(np.std(x, ddof=1)) / (m * math.sqrt(x.size))
    centre = 10.0 * math.log10(m)
    return (centre - half, centre + half)


def gap_db_interval(x, y, z: float = Z95) -> tuple[float, float]:
    """95 % interval of the paired gap ``10 log10(mean x / mean y)``, ``x`` and ``y`` the
    per-episode MSEs of two entrants on the same episodes (delta method); ``z`` the normal
    quantile of another level (or a Student-t quantile for few episodes)."""
    x, y = _per_episode(x, "gap_db_interval"), _per_episode(y, "gap_db_interval")
    if x.shape != y.shape:
        raise ValueError(f"gap_db_interval: the two runs are not on the same episodes ({x.size} vs {y.size})")
    mx, my = float(np.mean(x)), float(np.mean(y))
    if not (mx > 0 and my > 0 and math.isfinite(mx) and math.isfinite(my)):
        return (math.nan, math.nan)
    u = x / mx - y / my
    half = z * DB * float(np.std(u, ddof=1)) / math.sqrt(x.size)
    centre = 10.0 * math.log10(mx / my)
    return (centre - half, centre + half)


def bootstrap_gap_interval(x, y, resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
    """95 % paired-bootstrap percentile interval of ``10 log10(mean x / mean y)`` (``y = None``:
    of ``10 log10 mean x``), episodes resampled with replacement by ``default_rng(seed)``."""
    x = _per_episode(x, "bootstrap_gap_interval")
    idx = np.random.default_rng(seed).integers(0, x.size, size=(resamples, x.size))
    num = x[idx].mean(axis=1)
    if y is None:
        d = 10.0 * np.log10(num)
    else:
        y = _per_episode(y, "bootstrap_gap_interval")
        d = 10.0 * np.log10(num / y[idx].mean(axis=1))
    lo, hi = np.percentile(d, [2.5, 97.5])
    return (float(lo), float(hi))


def mean_interval(x, z: float = Z95) -> tuple[float, float]:
    """Interval ``mean(x) +- z s_x / sqrt(n)`` of a per-episode score (normal approximation; 95 %
    by default): the interval of every forecast score, which is a mean and not a ratio."""
    x = _per_episode(x, "mean_interval")
    m = float(np.mean(x))
    half = z * float(np.std(x, ddof=1)) / math.sqrt(x.size)
    return (m - half, m + half)


def difference_interval(x, y, z: float = Z95) -> tuple[float, float]:
    """Paired interval of ``mean(x) - mean(y)`` for scores of the same episodes: :func:`mean_interval`
    of ``x_i - y_i`` (the gap in nats of two forecasters' log scores)."""
    x, y = _per_episode(x, "difference_interval"), _per_episode(y, "difference_interval")
    if x.shape != y.shape:
        raise UserInputError(f"difference_interval: both need the same episodes, got {x.size} and {y.size}")
    return mean_interval(x - y, z)


def tied(interval) -> bool:
    """Whether a paired interval of a gap contains 0 (the two entrants are not distinguishable)."""
    lo, hi = interval
    return bool(lo <= 0.0 <= hi)


ONE_DECIMAL = ("mean_reward", "coverage", "calibration_error")
"""Keys printed to one decimal: the reward, and coverages and their errors in percentage points."""
THREE_DECIMALS = ("log_score", "crps", "gap_nats", "gap_bayes_nats")
"""Keys printed to three decimals: nats and metres of the forecast scores, whose gaps of interest
are hundredths."""


def number_text(key: str, value: float, ci=None) -> str:
    """A number of the tables, as the Markdown and the page both print it: env-steps/s as an
    integer with thousands separators, the reward to one decimal, dB to two -- a gap below 0.1 dB
    to three and one below 0.001 dB as ``+2e-04``, so that a small gap never reads as zero --
    and beside it ``± half-width`` of the interval ``ci`` to the same decimals. A magnitude of
    1e6 or more (an entrant's absurd answers) is printed in exponent form."""
    if abs(value) >= 1e6 and key != "steps_per_second":  # an absurd number stays one short cell
        return f"{value:+.2e}" if key.startswith("gap") else f"{value:.2e}"
    if key == "steps_per_second":
        return f"{value:,.0f}"
    decimals = 1 if key in ONE_DECIMAL else 3 if key in THREE_DECIMALS else 2
    if not key.startswith("gap"):
        text = f"{value:.{decimals}f}"
    else:
        if abs(value) < 1e-12:  # round-off of two equal filters (bayes on the paper sea is the oracle)
            value = 0.0
        decimals = 3 if 0 < abs(value) < 0.1 else decimals
        text = f"{value:+.0e}" if 0 < abs(value) < 0.001 else f"{value:+.{decimals}f}"
    if ci is not None:
        try:
            half = (float(ci[1]) - float(ci[0])) / 2
        except (TypeError, ValueError, IndexError):
            return text
        if math.isfinite(half):
            text += f" ± {half:.{decimals}f}"
    return text


__all__ = ["BOOTSTRAP_RESAMPLES", "BOOTSTRAP_SEED", "Z95", "bootstrap_gap_interval", "difference_interval",
           "gap_db_interval", "mean_interval", "mse_db_interval", "number_text", "tied"]
