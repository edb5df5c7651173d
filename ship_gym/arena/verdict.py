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

Gaps are printed as the tables print them (:func:`~ship_gym.arena.intervals.number_text`).
"""

from __future__ import annotations

import math

from ship_gym.arena.entrants import BAYES, ORACLE
from ship_gym.arena.intervals import gap_db_interval, number_text
from ship_gym.registration import registered_sea

CLOSE_DB = 0.1
"""How close to the best position MSE (dB) an entrant must be to count as the cheapest of the best."""

BAYES_SEAS = ("random", "irregular")
"""The seas on which ``bayes`` is the bound (and the chart's zero): there the oracle reads each
episode's sea, so no estimator of the measurements alone can reach it, and ``bayes`` is the
achievable bound (on a recorded sea ``bayes`` assumes a sea model and bounds nothing: the oracle
stays the zero)."""


def _usable(row: dict) -> bool:
    try:
        value = float(row.get("position_mse_db"))
    except (TypeError, ValueError):
        return False
    return not row.get("error") and not row.get("privileged") and math.isfinite(value)


def _bound(env_id: str, names: set[str]) -> tuple[str | None, str | None]:
    """The bound's entrant of ``env_id`` and the row key of the gap to it."""
    kind = registered_sea(env_id)
    if kind in BAYES_SEAS and BAYES in names:
        return BAYES, "gap_bayes_db"
    if kind in ("paper", "recorded"):
        return ORACLE, "gap_db"
    return None, None


def _best(rows: list[dict]) -> dict | None:
    return min(rows, key=lambda r: float(r["position_mse_db"])) if rows else None


def verdict(rows: list[dict], per_episode: dict) -> list[dict]:
    """One verdict per id of ``rows``; ``per_episode[(env_id, entrant)]``: the runs' per-episode
    position MSEs (for the paired learned-against-classical interval)."""
    out = []
    for env_id in dict.fromkeys(r["env_id"] for r in rows):
        every = [r for r in rows if r["env_id"] == env_id]
        pool = [r for r in every if _usable(r)]
        bound, key = _bound(env_id, {r["entrant"] for r in every if not r.get("error")})
        line = {"env_id": env_id, "bound": bound}
        best = _best([r for r in pool if r["entrant"] != bound])
        if best is not None:
            line["best"] = best["entrant"]
            if key is not None and best.get(key) is not None:
                line["best_gap_db"], line["best_gap_db_ci"] = best[key], best.get(f"{key}_ci")
        learned = _best([r for r in pool if r.get("kind") == "agent"])
        classical = _best([r for r in pool if r.get("kind") == "baseline" and r["entrant"] != bound])
        if learned is not None and classical is not None:
            x, y = per_episode.get((env_id, learned["entrant"])), per_episode.get((env_id, classical["entrant"]))
            line["learned"], line["classical"] = learned["entrant"], classical["entrant"]
            line["learned_minus_classical_db"] = float(learned["position_mse_db"]) - float(classical["position_mse_db"])
            if x is not None and y is not None and len(x) >= 2:
                line["learned_minus_classical_db_ci"] = gap_db_interval(x, y)
        top = _best(pool)
        if top is not None:
            close = [r for r in pool if float(r["position_mse_db"]) <= float(top["position_mse_db"]) + CLOSE_DB]
            cheapest = max(close, key=lambda r: float(r.get("steps_per_second") or 0.0))
            line["cheapest"], line["cheapest_steps_per_second"] = cheapest["entrant"], cheapest.get("steps_per_second")
        out.append(line)
    return out


def _gap(value, ci) -> str:
    return number_text("gap_db", float(value), ci)


def verdict_sentence(line: dict) -> str:
    """One verdict as the sentence the tables and the page print (without the id)."""
    parts = []
    if "best" in line:
        best = f"best {line['best']}"
        if "best_gap_db" in line:
            best += f", {_gap(line['best_gap_db'], line.get('best_gap_db_ci'))} dB from {line['bound']}"
        parts.append(best)
    if "learned" in line:
        parts.append(f"best learned {line['learned']} against best classical {line['classical']}: "
                     f"{_gap(line['learned_minus_classical_db'], line.get('learned_minus_classical_db_ci'))} dB")
    if "cheapest" in line:
        speed = line.get("cheapest_steps_per_second")
        speed = f" ({float(speed):,.0f} env-steps/s)" if isinstance(speed, (int, float)) and math.isfinite(speed) else ""
        parts.append(f"cheapest within {CLOSE_DB:g} dB of the best: {line['cheapest']}{speed}")
    return "; ".join(parts) + "." if parts else "no finished run."


def verdict_markdown(lines: list[dict]) -> str:
    """The verdict block of ``leaderboard.md`` ('' without verdict)."""
    if not lines:
        return ""
    items = "\n".join(f"- **{line['env_id']}**: {verdict_sentence(line)}" for line in lines)
    return ("## Verdict\n\n" + items + "\n\nGaps in dB of position MSE, ± the 95 % paired interval; "
            "a negative learned-against-classical gap means the learned estimator is better.\n\n")


__all__ = ["BAYES_SEAS", "CLOSE_DB", "verdict", "verdict_markdown", "verdict_sentence"]
