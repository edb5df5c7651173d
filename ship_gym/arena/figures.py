"""The figures of the leaderboard: the seed's Figs. 1-8 and the chart of every row (matplotlib, Agg)."""

from __future__ import annotations

import os

import numpy as np
from tqdm.auto import tqdm

from ship_gym.arena.entrants import default_entrants, resolve_entrant
from ship_gym.arena.evaluation import evaluate
from ship_gym.envs.render import pyplot
from ship_gym.io import atomic_write
from ship_gym.task import EVAL_SEED


# -- the seed's figures and the leaderboard chart ---------------------------------------------------

def _save(fig, path: str) -> str:
    """Save a PNG atomically and close the figure."""
    try:
        atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110))
    finally:
        pyplot().close(fig)
    return path


def trace_figure(result, title: str, path: str, episode: int = 0) -> str:
    """One Monte Carlo run: true position, measurements and the estimator's output (seed Figs. 1, 2, 4-6)."""
    plt = pyplot()
    tr = result.trace
    dt, h = tr["dt"], tr["horizon_steps"]
    t = np.arange(tr["position"].shape[1]) * dt
    fig, ax = plt.subplots(figsize=(8, 3.8))
    ax.plot(t, tr["measurement"][episode], ".", color="tab:gray", ms=3, label="measurement z(k)")
    ax.plot(t, tr["position"][episode], color="black", lw=1.6, label="true position q(k)")
    a = tr["action"][episode]
    if h == 0:
        ax.plot(t[: len(a)], a, color="tab:red", lw=1.2, label="estimate q(k|k)")
    else:
        ax.plot((np.arange(len(a)) + h) * dt, a, color="tab:red", lw=1.2,
                label=f"prediction q(k+{h}|k), drawn at k+{h}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position q (m)")
    ax.set_title(f"{title}\n{result.entrant} on {result.env_id}: position MSE {result.position_mse_db:.2f} dB over {result.episodes} runs",
                 fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    return _save(fig, path)


def normalized_error_figure(results: dict, title: str, path: str) -> str:
    """The seed's eq. (10) index per step over the Monte Carlo runs (top) and the robust
    normalized RMSE beside it (bottom), one line per estimator (seed Figs. 3, 7, 8)."""
    plt = pyplot()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for label, res in results.items():
        dt = res.trace.get("dt", 0.5) if res.trace else 0.5
        h = res.trace.get("horizon_steps", 0) if res.trace else 0
        t = (np.arange(len(res.normalized_error)) + h) * dt
        top.plot(t, res.normalized_error, lw=1.0, label=f"{label} ({res.position_mse_db:.2f} dB)")
        bottom.plot(t, res.normalized_rmse, lw=1.2, label=label)
    top.axhline(0, color="black", lw=0.5)
    top.set_ylabel("eq. (10): mean (x - x_hat) / x")
    lim = max(np.nanpercentile(np.abs(np.concatenate([r.normalized_error for r in results.values()])), 95) * 1.5, 0.1)
    top.set_ylim(-lim, lim)
    bottom.set_ylabel("normalized RMSE\nsqrt(mean e^2 / mean x^2)")
    bottom.set_xlabel("time (s)")
    bottom.set_yscale("log")
    first = next(iter(results.values()))
    top.set_title(f"{title}\n{first.env_id}, {first.episodes} Monte Carlo runs", fontsize=10)
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    top.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def leaderboard_chart(rows: list, path: str) -> str:
    """Position MSE in dB per id and entrant (lower is better); privileged entrants hatched."""
    plt = pyplot()
    rows = [r for r in rows if not r.get("error") and r.get("position_mse_db") is not None]
    ids = list(dict.fromkeys(r["env_id"] for r in rows))
    names = list(dict.fromkeys(r["entrant"] for r in rows))
    fig, ax = plt.subplots(figsize=(max(9, 1.9 * len(ids)), 5.2))
    width = 0.8 / max(len(names), 1)
    cmap = plt.get_cmap("tab20")
    for j, name in enumerate(names):
        for i, env_id in enumerate(ids):
            match = [r for r in rows if r["env_id"] == env_id and r["entrant"] == name]
            if not match:
                continue
            r = match[0]
            ax.bar(i + (j - len(names) / 2 + 0.5) * width, r["position_mse_db"], width, color=cmap(j % 20),
                   hatch="//" if r.get("privileged") else None, edgecolor="white",
                   label=name if i == next(k for k, e in enumerate(ids) if any(
                       q["env_id"] == e and q["entrant"] == name for q in rows)) else None)
    ax.set_xticks(range(len(ids)))
    ax.set_xticklabels([e.replace("-v0", "").replace("Ship", "").replace("RandomSea", "\nRandomSea").replace("Irregular", "\nIrregular")
                        for e in ids], fontsize=9)
    ax.axhline(0, color="black", lw=0.6)
    ax.set_ylabel("position MSE (dB, lower is better)")
    ax.set_title("ship-gym leaderboard (hatched: privileged, reads the true sea)")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=7, ncol=2, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    return _save(fig, path)


def _best_agent(rows, env_id):
    """The best shipped agent's name on ``env_id`` in ``rows``, else the first shipped for it."""
    candidates = [r for r in (rows or []) if r["env_id"] == env_id and r.get("kind") == "agent" and not r.get("error")]
    if candidates:
        return min(candidates, key=lambda r: r["position_mse_db"])["entrant"]
    names = [e.name for e in default_entrants() if e.kind == "agent" and env_id in e.env_ids]
    return names[0] if names else None


def leaderboard_figures(rows, out_dir: str, episodes: int = 100, seed: int | None = None,
                        progress: bool = True, ids=None, results: dict | None = None) -> dict:
    """The seed's Figs. 1-8 and the leaderboard chart. The runs they show come from ``results``
    (``run_leaderboard``'s, keyed by ``(env_id, entrant)``) or, where missing, fresh evaluations."""
    seed = EVAL_SEED if seed is None else seed
    paths = {}
    if rows:
        paths["chart"] = leaderboard_chart(rows, os.path.join(out_dir, "leaderboard_mse.png"))
    ids = ids or ("ShipEstimate-v0", "ShipPredict-v0")
    plan = []
    if "ShipEstimate-v0" in ids:
        plan += [("ShipEstimate-v0", _best_agent(rows, "ShipEstimate-v0"), "neural"), ("ShipEstimate-v0", "kalman-paper", "kalman")]
    if "ShipPredict-v0" in ids:
        plan += [("ShipPredict-v0", _best_agent(rows, "ShipPredict-v0"), "neural"),
                 ("ShipPredict-v0", "kalman-matched", "matched"), ("ShipPredict-v0", "kalman-mismatched", "mismatched")]
    known = results or {}
    results = {}
    for env_id, name, role in tqdm([p for p in plan if p[1]], desc="figures", disable=not progress):
        res = known.get((env_id, name))
        if res is None or not res.trace:
            res = evaluate(resolve_entrant(name), env_id, episodes=episodes, seed=seed, oracle=False, keep_trace=True)
        results[(env_id, role)] = res
    figs = [
        ("fig1", ("ShipEstimate-v0", "neural"), "Fig. 1  Ship position estimation: neural estimator"),
        ("fig2", ("ShipEstimate-v0", "kalman"), "Fig. 2  Ship position estimation: Kalman filter (x(0/0)=0, P(0/0)=100)"),
        ("fig4", ("ShipPredict-v0", "neural"), "Fig. 4  Ship position prediction 2 s ahead: neural predictor"),
        ("fig5", ("ShipPredict-v0", "matched"), "Fig. 5  Ship position prediction 2 s ahead: matched Kalman filter"),
        ("fig6", ("ShipPredict-v0", "mismatched"), "Fig. 6  Ship position prediction 2 s ahead: mismatched Kalman filter"),
    ]
    for key, which, title in figs:
        if which in results:
            paths[key] = trace_figure(results[which], title, os.path.join(out_dir, f"{key}_{which[0].replace('-v0', '')}_{which[1]}.png"))
    groups = [
        ("fig3", "Fig. 3  Estimation, normalized error: comparative evaluation", [("ShipEstimate-v0", "neural"), ("ShipEstimate-v0", "kalman")]),
        ("fig7", "Fig. 7  Prediction, normalized error: comparative evaluation",
         [("ShipPredict-v0", "neural"), ("ShipPredict-v0", "matched"), ("ShipPredict-v0", "mismatched")]),
        ("fig8", "Fig. 8  Prediction, normalized error: neural predictor vs mismatched Kalman filter",
         [("ShipPredict-v0", "neural"), ("ShipPredict-v0", "mismatched")]),
    ]
    for key, title, members in groups:
        chosen = {results[m].entrant: results[m] for m in members if m in results}
        if len(chosen) >= 2:
            paths[key] = normalized_error_figure(chosen, title, os.path.join(out_dir, f"{key}_normalized_error.png"))
    return paths
