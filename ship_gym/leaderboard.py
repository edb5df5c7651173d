"""The leaderboard: every id x every baseline x every shipped agent (+ the user's own), ranked.

Each entrant is scored by :func:`ship_gym.evaluation.evaluate` on the same fixed evaluation
episodes (seed :data:`~ship_gym.evaluation.EVAL_SEED`, disjoint from every training seed). The
oracle of a ship id is kalman-matched (on random and irregular seas the clairvoyant filter, marked
privileged); the gap of an entrant is its position MSE minus the oracle's, in dB. An entrant that
raises becomes an error row and the rest goes on. Outputs (each written atomically). The buoy ids have no
Bayes-optimal oracle: their gap column is empty.
``leaderboard.md``, ``leaderboard.csv``, ``leaderboard.json`` and the figures of :mod:`ship_gym.plots`.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import time
from dataclasses import dataclass
from typing import Callable, Iterable

import numpy as np

import ship_gym
from ship_gym.evaluation import EVAL_SEED, evaluate, resolve_entrant
from ship_gym.io import atomic_write

QUICK_EPISODES = 20
ORACLE = "kalman-matched"


@dataclass
class Entrant:
    """A named estimator factory: ``make(vector_env) -> estimator``; ``ids`` it may run on (None: all)."""

    name: str
    kind: str  # "baseline", "agent" or "user"
    make: Callable
    ids: tuple[str, ...] | None = None


def default_entrants(ids: Iterable[str]) -> list[Entrant]:
    """Every baseline on every id and every shipped agent on the id it was trained for."""
    import agents
    import baselines

    from baselines.buoy import BUOY_BASELINE_NAMES, make_buoy_baseline

    out = [Entrant(name, "baseline", (lambda env, name=name: baselines.make_baseline(name, env)), ship_gym.ENV_IDS)
           for name in baselines.BASELINE_NAMES]
    out += [Entrant(name, "baseline", (lambda env, name=name: make_buoy_baseline(name, env)), ship_gym.BUOY_ENV_IDS)
            for name in BUOY_BASELINE_NAMES]
    for name in agents.AGENT_NAMES:
        agent = agents.load_agent(name)
        out.append(Entrant(name, "agent", (lambda env, agent=agent: agent), (agent.env_id,)))
    return out


def user_entrant(spec: str) -> Entrant:
    """An entrant from ``module:attribute`` or a checkpoint path (see ``resolve_entrant``)."""
    obj = resolve_entrant(spec)
    ids = (obj.env_id,) if getattr(obj, "env_id", None) else None
    make = obj if (callable(obj) and not hasattr(obj, "predict")) else (lambda env, obj=obj: obj)
    return Entrant(spec, "user", make, ids)


def run_leaderboard(
    ids: Iterable[str] | None = None,
    entrants: list[Entrant] | None = None,
    extra: Iterable[str] = (),
    episodes: int = 100,
    seed: int = EVAL_SEED,
    progress: bool = True,
    results: dict | None = None,
) -> list[dict]:
    """Evaluate every entrant on every id it applies to; returns one row per (id, entrant).

    ``results``, if given, receives every ``EvaluationResult`` (with the first runs' traces, for
    the figures) keyed by ``(env_id, entrant name)``."""
    from tqdm.auto import tqdm

    ids = list(ids or ship_gym.ALL_ENV_IDS)
    entrants = list(entrants if entrants is not None else default_entrants(ids))
    entrants += [user_entrant(spec) for spec in extra]
    if not any(e.name == ORACLE for e in entrants):  # every gap needs the oracle's run on the same episodes
        import baselines

        entrants.insert(0, Entrant(ORACLE, "baseline", lambda env: baselines.make_baseline(ORACLE, env), ship_gym.ENV_IDS))
    jobs = [(env_id, e) for env_id in ids for e in entrants if e.ids is None or env_id in e.ids]
    rows, oracle_db = [], {}
    # The oracle of each id first, so that every row can carry its gap.
    jobs.sort(key=lambda job: (ids.index(job[0]), job[1].name != ORACLE))
    bar = tqdm(jobs, desc="leaderboard", unit="run", disable=not progress)
    for env_id, entrant in bar:
        bar.set_postfix_str(f"{env_id} {entrant.name}")
        row = {"env_id": env_id, "entrant": entrant.name, "kind": entrant.kind}
        start = time.perf_counter()
        try:
            result = evaluate(entrant.make, env_id, episodes=episodes, seed=seed, oracle=False,
                              keep_trace=results is not None)
        except Exception as exc:  # an entrant that raises is an error row; the others go on
            row.update(error=f"{type(exc).__name__}: {exc}", privileged=False)
        else:
            row.update(result.summary())
            row["entrant"] = entrant.name
            if entrant.name == ORACLE:
                oracle_db[env_id] = result.position_mse_db
            row["gap_db"] = result.position_mse_db - oracle_db.get(env_id, math.nan)
            row["error"] = ""
            if results is not None:
                results[(env_id, entrant.name)] = result
        row["seconds"] = time.perf_counter() - start
        rows.append(row)
    return rows


COLUMNS = [
    ("env_id", "id"), ("entrant", "entrant"), ("kind", "kind"), ("privileged", "privileged"),
    ("position_mse_db", "position MSE (dB)"), ("velocity_mse_db", "velocity MSE (dB)"),
    ("gap_db", "gap to oracle (dB)"), ("mean_reward", "mean episode reward"),
    ("steps_per_second", "estimator env-steps/s"), ("error", "error"),
]


def _fmt(key, value) -> str:
    if value is None or value == "":
        return ""
    if isinstance(value, bool):
        return "yes" if value else ""
    if isinstance(value, float):
        if math.isnan(value):
            return "n/a"
        if key == "steps_per_second":
            return f"{value:,.0f}"
        if key == "mean_reward":
            return f"{value:.1f}"
        return f"{value:+.2f}" if key == "gap_db" else f"{value:.2f}"
    return str(value)


def ranked(rows: list[dict]) -> list[dict]:
    """Rows by id, then by position MSE (error rows last)."""
    order = {env_id: i for i, env_id in enumerate(dict.fromkeys(r["env_id"] for r in rows))}
    return sorted(rows, key=lambda r: (order[r["env_id"]], bool(r.get("error")), r.get("position_mse_db", math.inf)))


def to_markdown(rows: list[dict]) -> str:
    lines = ["| " + " | ".join(h for _, h in COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for r in ranked(rows):
        lines.append("| " + " | ".join(_fmt(k, r.get(k)) for k, _ in COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def to_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=[k for k, _ in COLUMNS] + ["episodes", "seed", "seconds"], extrasaction="ignore")
    writer.writeheader()
    for r in ranked(rows):
        writer.writerow(r)
    return buf.getvalue()


def _jsonable(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (np.floating, np.integer)):
        return _jsonable(value.item())
    return value


def write_outputs(rows: list[dict], out_dir: str, meta: dict) -> dict[str, str]:
    """``leaderboard.md/.csv/.json`` in ``out_dir``; returns their paths."""
    rows = ranked(rows)
    paths = {ext: os.path.join(out_dir, f"leaderboard.{ext}") for ext in ("md", "csv", "json")}
    body = {"meta": meta, "rows": [{k: _jsonable(v) for k, v in r.items()} for r in rows]}
    contents = {
        "md": f"# ship-gym leaderboard\n\n{meta.get('command', '')}\n\n" + to_markdown(rows),
        "csv": to_csv(rows),
        "json": json.dumps(body, indent=2, allow_nan=False) + "\n",
    }
    for ext, path in paths.items():
        atomic_write(path, contents[ext])
    return paths
