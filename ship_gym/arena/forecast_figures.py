"""The figures of the Forecast ids (matplotlib, Agg): skill against lead, reliability, fan charts.

* :func:`skill_figure`: per id, the skill ``1 - MSE / Var(q)`` of every entrant against the lead
  time with its 95 % band, the usable-skill line at 0.5;
* :func:`reliability_figure`: per id, observed against nominal coverage of the central intervals
  (every lead together), the diagonal a calibrated forecaster lies on;
* :func:`fan_figure`: one episode of an id, the forecast issued at one step by the best learned
  entrant beside the oracle's: the mean and the central 50 % and 90 % bands over the leads, the
  measurements before and the true position after.

The first two read the rows' ``curves`` (so that ``ship-gym report`` redraws them from a results
directory); the fan chart reads a run's trace (:func:`ship_gym.arena.forecast_score.forecast_trace`).
"""

from __future__ import annotations

import os

import numpy as np

from ship_gym.arena.entrants import BAYES, ORACLE
from ship_gym.arena.forecast_score import USABLE_SKILL
from ship_gym.envs.render import pyplot, save_png
from ship_gym.forecast import interval_half_widths
from ship_gym.registration import FORECAST_ENV_IDS

FAN_STEP = 100
"""The step of the episode (50 s) at which the fan charts' forecasts are issued."""

MAX_CURVES = 7
"""Entrants drawn per panel: the best by mean log score (the oracle and bayes always among them)."""


def forecast_rows(rows: list[dict]) -> dict[str, list[dict]]:
    """The finished rows of the Forecast ids that carry curves, by id (the leaderboard's order),
    each id's best first by mean log score."""
    by_id: dict[str, list[dict]] = {}
    for r in rows:
        if r.get("env_id") in FORECAST_ENV_IDS and not r.get("error") and isinstance(r.get("curves"), dict):
            by_id.setdefault(r["env_id"], []).append(r)
    return {i: sorted(rs, key=lambda r: -float(r["log_score"])) for i, rs in by_id.items()}


PALETTE = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")
"""The colours of the entrants other than the oracle (black, dashed) and bayes (purple)."""


def _chosen(rows: list[dict]) -> list[tuple[dict, dict]]:
    """``(row, line style)`` of what a panel draws: the oracle, bayes, then the best estimators
    that see the measurements alone (the other privileged rows are the oracle's kin), at most
    :data:`MAX_CURVES` in all."""
    fixed = [r for r in rows if r["entrant"] in (ORACLE, BAYES)]
    rest = [r for r in rows if r not in fixed and not r.get("privileged")]
    styles = [(r, {"color": "black", "ls": (0, (5, 2)), "lw": 1.3} if r["entrant"] == ORACLE
               else {"color": "tab:purple", "lw": 1.6}) for r in fixed]
    return styles + [(r, {"color": color, "lw": 1.2})
                     for r, color in zip(rest[:max(MAX_CURVES - len(fixed), 0)], PALETTE)]


def _per_id(rows: list[dict], path: str, title: str, draw) -> str | None:
    """One panel per Forecast id of ``rows`` (two a line), drawn by ``draw(ax, its rows)``; None without curves."""
    by_id = forecast_rows(rows)
    if not by_id:
        return None
    n = len(by_id)
    cols = min(n, 2)
    lines = -(-n // cols)
    fig, axes = pyplot().subplots(lines, cols, figsize=(max(6.2 * cols, 7.6), 3.9 * lines), layout="constrained",
                                  squeeze=False)
    fig.suptitle(title, x=0.01, ha="left", fontsize=12)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    for ax, (env_id, id_rows) in zip(axes.flat, by_id.items()):
        draw(ax, id_rows)
        ax.set_title(env_id, fontsize=10)
        ax.grid(alpha=0.3)
    return save_png(fig, path)


def skill_figure(rows: list[dict], path: str) -> str | None:
    """Skill against lead time, one panel per Forecast id of ``rows`` (module docstring); None without curves."""
    def draw(ax, id_rows):
        for r, style in _chosen(id_rows):
            c = r["curves"]
            t, skill, ci = np.array(c["lead_times"]), np.array(c["skill"]), np.array(c["skill_ci"])
            ax.plot(t, skill, label=r["entrant"], **style)
            ax.fill_between(t, ci[:, 0], ci[:, 1], color=style["color"], alpha=0.15, lw=0)
        ax.axhline(USABLE_SKILL, color="tab:gray", lw=0.8, ls=":")
        ax.set_xlabel("lead time (s)")
        ax.set_ylabel("skill 1 − MSE / Var(q)")
        ax.set_ylim(max(-0.5, ax.get_ylim()[0]), 1.02)
        ax.legend(fontsize=7, loc="lower left", frameon=False)

    return _per_id(rows, path, "Forecast skill against lead time (higher is better, 95 % bands)", draw)


def reliability_figure(rows: list[dict], path: str) -> str | None:
    """Observed against nominal coverage, one panel per Forecast id of ``rows``; None without curves."""
    def draw(ax, id_rows):
        ax.plot([0, 1], [0, 1], color="tab:gray", lw=0.8)
        for r, style in _chosen(id_rows):
            ax.plot(r["curves"]["reliability_levels"], r["curves"]["reliability"], marker="o", ms=3, label=r["entrant"],
                    **style)
        ax.set_xlabel("nominal coverage")
        ax.set_ylabel("observed coverage")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_aspect("equal")
        ax.legend(fontsize=7, loc="upper left", frameon=False)

    return _per_id(rows, path, "Reliability: observed coverage of the central intervals, all leads (calibrated: on "
                   "the diagonal)", draw)


def fan_figure(results: list, env_id: str, path: str, episode: int = 0, step: int = FAN_STEP) -> str:
    """Fan charts of one episode of ``env_id``, one panel per result (each with a trace): the
    forecast issued after ``z(step)``, mean and central 50 % / 90 % bands over the leads."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(results), figsize=(6.2 * len(results), 3.9), layout="constrained", squeeze=False,
                             sharey=True)
    half = interval_half_widths()
    for ax, res in zip(axes[0], results):
        tr = res.trace
        dt, L = tr["dt"], tr["lead_steps"]
        k = min(step, tr["forecast"].shape[1] - 1 - L)
        t = np.arange(tr["position"].shape[1]) * dt
        before = slice(max(k - 40, 0), k + 1)
        ax.plot(t[before], tr["measurement"][episode][before], ".", color="tab:gray", ms=3, label="measurement z(k)")
        ax.plot(t[max(k - 40, 0):k + L + 1], tr["position"][episode][max(k - 40, 0):k + L + 1], color="black", lw=1.4,
                label="true position q")
        mean, s = tr["forecast"][episode, k, 0], np.exp(tr["forecast"][episode, k, 1])
        lead_t = t[k] + dt * np.arange(L + 1)
        ax.fill_between(lead_t, mean - half[1] * s, mean + half[1] * s, color="tab:red", alpha=0.15, lw=0, label="90 %")
        ax.fill_between(lead_t, mean - half[0] * s, mean + half[0] * s, color="tab:red", alpha=0.3, lw=0, label="50 %")
        ax.plot(lead_t, mean, color="tab:red", lw=1.3, label=f"forecast issued at {t[k]:g} s")
        ax.axvline(t[k], color="tab:gray", lw=0.8, ls=":")
        ax.set_title(f"{res.entrant}: mean log score {res.log_score:.3f} nats", fontsize=10)
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("position q (m)")
    axes[0][0].legend(fontsize=7, loc="lower left", frameon=False)
    fig.suptitle(f"{env_id}: a forecast to {L * dt:g} s, one episode", x=0.01, ha="left", fontsize=12)
    return save_png(fig, path)


def best_learned(rows: list[dict], env_id: str) -> str | None:
    """The shipped agent of best mean log score on ``env_id``, if any finished."""
    return next((r["entrant"] for r in forecast_rows(rows).get(env_id, []) if r.get("kind") == "agent"), None)


def forecast_figures(rows: list[dict], out_dir: str, results: dict | None = None) -> dict[str, str]:
    """The skill and reliability figures of ``rows``, and with ``results`` (the runs with traces,
    keyed by ``(env_id, entrant)``) the fan chart of each Forecast id: best learned beside the oracle."""
    drawn = {key: draw(rows, os.path.join(out_dir, f"forecast_{key}.png"))
             for key, draw in (("skill", skill_figure), ("reliability", reliability_figure))}
    paths = {key: path for key, path in drawn.items() if path}
    for env_id in forecast_rows(rows):
        chosen = [results.get((env_id, name)) for name in (best_learned(rows, env_id), ORACLE)] if results else []
        chosen = [r for r in chosen if r is not None and r.trace]
        if chosen:
            slug = env_id.replace("-v0", "")
            paths[f"fan_{slug}"] = fan_figure(chosen, env_id, os.path.join(out_dir, f"forecast_fan_{slug}.png"))
    return paths


__all__ = ["FAN_STEP", "best_learned", "fan_figure", "forecast_figures", "forecast_rows", "reliability_figure", "skill_figure"]
