"""The verdict of a leaderboard run: the suite's question answered per id, from the run's rows.

For every id, one line:

* the **best** estimator (the non-privileged row of least position MSE, the bound itself left
  out) and its gap to the **bound**: ``bayes`` on the random and irregular seas (the best that an
  estimator without privileged information can reach), the oracle ``kalman-matched`` on the
  paper sea (there the true model) and on the measured seas (the filter given the measured
  excitation, so a reference rather than a reachable bound); the buoy ids have none;
* the best **learned** estimator (a shipped agent) against the best **classical** one (a
  non-privileged baseline other than the bound): the paired gap, learned minus classical, with
  its 95 % interval (:func:`~ship_gym.arena.intervals.gap_db_interval`; negative: learning wins);
* the **cheapest** estimator within :data:`CLOSE_DB` of the best non-privileged position MSE
  (the bound included): the most estimator env-steps per second.

Gaps are printed as the tables print them (:func:`~ship_gym.arena.intervals.number_text`). On
the Forecast ids everything above is said of the mean log score instead, in nats (the id's
:class:`~ship_gym.arena.metric.Metric`; a positive gap is worse; "within" means
``Metric.close`` of the best); each line says its ``unit``.
"""

from __future__ import annotations

import math

from ship_gym.arena.entrants import BAYES, ORACLE
from ship_gym.arena.intervals import number_text
from ship_gym.arena.metric import LOG_SCORE, MSE, Metric, metric_of
from ship_gym.registration import registered_sea

CLOSE_DB = MSE.close
"""How close to the best position MSE (dB) an entrant must be to count as the cheapest of the best."""
CLOSE_NATS = LOG_SCORE.close
"""Likewise of the best mean log score (nats) on the Forecast ids."""

BAYES_SEAS = ("random", "irregular")
"""The seas on which ``bayes`` is the bound (and the chart's zero): there the oracle reads each
episode's sea, so no estimator of the measurements alone can reach it, and ``bayes`` is the
achievable bound (on a recorded sea ``bayes`` assumes a sea model and bounds nothing: the oracle
stays the zero)."""


def _usable(row: dict, metric: Metric) -> bool:
    return not row.get("error") and not row.get("privileged") and math.isfinite(metric.loss(row))


def _bound(env_id: str, names: set[str], metric: Metric) -> tuple[str | None, str | None]:
    """The bound's entrant of ``env_id`` and the row key of the gap to it."""
    kind = registered_sea(env_id)
    if kind in BAYES_SEAS and BAYES in names:
        return BAYES, metric.gap_bayes
    if kind in ("paper", "recorded"):
        return ORACLE, metric.gap
    return None, None


def _best(rows: list[dict], metric: Metric) -> dict | None:
    return min(rows, key=metric.loss) if rows else None


def verdict(rows: list[dict], per_episode: dict) -> list[dict]:
    """One verdict per id of ``rows``; ``per_episode[(env_id, entrant)]``: the runs' per-episode
    values of the id's metric (for the paired learned-against-classical interval)."""
    out = []
    for env_id in dict.fromkeys(r["env_id"] for r in rows):
        metric = metric_of(env_id)
        every = [r for r in rows if r["env_id"] == env_id]
        pool = [r for r in every if _usable(r, metric)]
        bound, key = _bound(env_id, {r["entrant"] for r in every if not r.get("error")}, metric)
        line = {"env_id": env_id, "bound": bound, "unit": metric.unit}
        best = _best([r for r in pool if r["entrant"] != bound], metric)
        if best is not None:
            line["best"] = best["entrant"]
            gap = best.get(key)
            if isinstance(gap, (int, float)) and math.isfinite(gap):  # no gap where the bound's run failed
                line["best_gap"], line["best_gap_ci"] = best[key], best.get(f"{key}_ci")
        learned = _best([r for r in pool if r.get("kind") == "agent"], metric)
        classical = _best([r for r in pool if r.get("kind") == "baseline" and r["entrant"] != bound], metric)
        if learned is not None and classical is not None:
            x, y = per_episode.get((env_id, learned["entrant"])), per_episode.get((env_id, classical["entrant"]))
            line["learned"], line["classical"] = learned["entrant"], classical["entrant"]
            line["learned_minus_classical"] = metric.gap_value(metric.value(learned), metric.value(classical))
            if x is not None and y is not None and len(x) >= 2:
                line["learned_minus_classical_ci"] = metric.worse_interval(x, y)
        top = _best(pool, metric)
        if top is not None:
            close = [r for r in pool if metric.loss(r) <= metric.loss(top) + metric.close]
            cheapest = max(close, key=lambda r: float(r.get("steps_per_second") or 0.0))
            line["cheapest"], line["cheapest_steps_per_second"] = cheapest["entrant"], cheapest.get("steps_per_second")
        out.append(line)
    return out


def gap_text(line: dict, key: str) -> str:
    """A verdict's gap ``key`` with its interval and unit, as the tables print gaps."""
    unit = line.get("unit", "dB")
    return f"{number_text('gap_nats' if unit == 'nats' else 'gap_db', float(line[key]), line.get(f'{key}_ci'))} {unit}"


def verdict_sentence(line: dict) -> str:
    """One verdict as the sentence the tables and the page print (without the id)."""
    parts = []
    if "best" in line:
        parts.append(f"best {line['best']}" + (f", {gap_text(line, 'best_gap')} from {line['bound']}"
                                                if "best_gap" in line else ""))
    if "learned" in line:
        parts.append(f"best learned {line['learned']} against best classical {line['classical']}: "
                     f"{gap_text(line, 'learned_minus_classical')}")
    if "cheapest" in line:
        speed = line.get("cheapest_steps_per_second")
        speed = f" ({float(speed):,.0f} env-steps/s)" if isinstance(speed, (int, float)) and math.isfinite(speed) else ""
        close = f"{CLOSE_NATS:g} nats" if line.get("unit") == "nats" else f"{CLOSE_DB:g} dB"
        parts.append(f"cheapest within {close} of the best: {line['cheapest']}{speed}")
    return "; ".join(parts) + "." if parts else "no finished run."


def verdict_markdown(lines: list[dict]) -> str:
    """The verdict block of ``leaderboard.md`` ('' without verdict)."""
    if not lines:
        return ""
    items = "\n".join(f"- **{line['env_id']}**: {verdict_sentence(line)}" for line in lines)
    return ("## Verdict\n\n" + items + "\n\nGaps in dB of position MSE (in nats of mean log score on the forecast "
            "ids), ± the 95 % paired interval; a negative learned-against-classical gap means the learned estimator "
            "is better.\n\n")


__all__ = ["BAYES_SEAS", "CLOSE_DB", "CLOSE_NATS", "gap_text", "verdict", "verdict_markdown", "verdict_sentence"]
