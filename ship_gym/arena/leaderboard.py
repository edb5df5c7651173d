"""The leaderboard: every id x every baseline x every shipped agent (+ the user's own), ranked.

Each entrant of the registry (:mod:`ship_gym.arena.entrants`) is scored by
:func:`ship_gym.arena.evaluation.evaluate` on the same evaluation episodes: those of the public
seed :data:`~ship_gym.task.EVAL_SEED` (disjoint from every training seed), or, whenever user code
is scored, of a secret seed drawn for the run, committed to at its start and revealed at its end
(:mod:`ship_gym.arena.seeding`); user entrants run sandboxed (:mod:`ship_gym.arena.sandbox`).
The oracle of a ship id,
kalman-matched (on random and irregular seas the clairvoyant filter, marked privileged), runs
first on every id that has one; the gap of an entrant is its position MSE minus the oracle's, in
dB (on the Forecast ids: the oracle's mean log score minus its own, in nats; every comparison goes
through the id's :class:`~ship_gym.arena.metric.Metric`). The buoy ids have no Bayes-optimal oracle: their gap column is empty. An entrant that fails
(raises, crashes, hangs past its time limit, answers wrongly shaped actions) becomes an error row
and the rest goes on; an entrant that does not run on an id says why. A non-privileged row whose
position MSE is below the oracle's beyond the paired 99.9 % interval cannot be honest: it is
left unranked, its error reads :data:`IMPOSSIBLE`.

Outputs: ``leaderboard.md``, ``leaderboard.csv``, ``leaderboard.json`` (each written atomically,
and again as the rows finish -- every few seconds, at the end and when the run is interrupted: an
interrupted run keeps the rows it finished) and the figures of
:mod:`ship_gym.arena.figures`.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import sys
import time
from typing import Callable, Iterable

import ship_gym
from ship_gym.arena.entrants import BAYES, ORACLE, Entrant, check_unique_names, default_entrants, resolve_entrant
from ship_gym.arena.evaluation import score_gap
from ship_gym.arena.intervals import number_text
from ship_gym.arena.metric import MSE, Metric, metric_of
from ship_gym.arena.runs import InProcess, ProcessPool, Run
from ship_gym.arena.sealed import DEFAULT_TIMEOUT
from ship_gym.arena.seeding import EvaluationSeed, seal_line
from ship_gym.arena.verdict import verdict, verdict_markdown
from ship_gym.errors import UserInputError
from ship_gym.io import atomic_write, json_value
from ship_gym.task import task_of

QUICK_EPISODES = 20
FULL_EPISODES = 100
"""Episodes per run: the seed's protocol of 100 Monte Carlo runs (``--quick``: 20)."""


def _stderr(message: str) -> None:
    print(message, file=sys.stderr)


def references(task) -> tuple[str, ...]:
    """The reference runs of an id, made before every other: the oracle, and on the ids whose sea
    is drawn per episode also ``bayes``."""
    refs = (ORACLE,) if task.has_oracle else ()
    return refs + ((BAYES,) if task.has_oracle and task.sea_kind in ("random", "irregular", "recorded") else ())


def default_ids(log: Callable[[str], None] = _stderr, recorded: bool = True) -> tuple[str, ...]:
    """Every id; without the recorded ones if ``recorded`` is False, or (said in one line) when the
    measured records (the extra ``records``) are not installed."""
    from ship_gym.records import MissingRecordsError, check_available

    simulated = tuple(i for i in ship_gym.ALL_ENV_IDS if i not in ship_gym.RECORDED_IDS)
    if not recorded:
        return simulated
    try:
        check_available()
    except MissingRecordsError as exc:
        log(f"ship-gym: the recorded ids are left out: {exc}")
        return simulated
    return ship_gym.ALL_ENV_IDS


def plan(ids: list[str], entrants: list[Entrant], log: Callable[[str], None] = _stderr) -> list[Run]:
    """The runs, each id resolved to its task once, the references of each id first; every user
    entrant skipped on an id says why."""
    runs = []
    for env_id in ids:
        task = task_of(env_id)
        refs = references(task)
        chosen = [e for name in refs for e in entrants if e.name == name]
        for entrant in entrants:
            if entrant.name in refs:
                continue
            reason = entrant.skip_reason(task)
            if reason is None:
                chosen.append(entrant)
            elif entrant.kind == "user":
                log(f"ship-gym: {entrant.name} does not run on {env_id}: {reason}")
        runs += [Run(task, e) for e in chosen]
    for entrant in entrants:
        if entrant.kind == "user" and not any(run.entrant is entrant for run in runs):
            log(f"ship-gym: {entrant.name} runs on none of the ids {', '.join(ids)}")
    return runs


IMPOSSIBLE = "impossible: better than the oracle"
"""The error of a non-privileged row below the oracle beyond its paired 99.9 % interval (a
stricter level than the tables' 95 %, so that an honest entrant at the bound is flagged by chance
in one id of 2 000 at most)."""


def impossible(x, oracle, metric: Metric = MSE) -> bool:
    """Whether per-episode values ``x`` (MSEs, or log scores on a Forecast id: ``metric``) beat the
    oracle's ``oracle`` (same episodes) beyond the paired 99.9 % interval. Its quantile is Student's t with ``len(x) - 1`` degrees of freedom, not the
    normal's: on a handful of episodes the spread is itself a guess (two episodes of an honest
    filter near the bound may differ by little), and the normal quantile would then flag it."""
    if len(x) < 2:
        return False
    from scipy.special import stdtrit

    lo, hi = metric.worse_interval(x, oracle, z=float(stdtrit(len(x) - 1, 0.9995)))
    # nan (MSEs only): a zero error beats any oracle
    return hi < 0 or (not metric.higher_is_better and hi != hi and float(sum(x)) < float(sum(oracle)))


def seal_entrants(entrants: list[Entrant], out_dir: str | None) -> None:
    """Hide from each sandboxed entrant the output directory and the other user entrants' files."""
    sealed = [e for e in entrants if e.sealed]
    own = {id(e): e.own_paths() for e in sealed}
    out = (os.path.abspath(out_dir),) if out_dir is not None else ()
    for e in sealed:
        e.hide(out + tuple(p for o in sealed if o is not e for p in own[id(o)]))


WRITE_EVERY = 5.0
"""Seconds between two writes of the tables while the runs go on (a write is three atomic, fsynced
files of every row so far), and the last when they end."""


def run_leaderboard(
    ids: Iterable[str] | None = None,
    entrants: list[Entrant] | None = None,
    extra: Iterable[str] = (),
    episodes: int = FULL_EPISODES,
    seed: int | None = None,
    progress: bool = True,
    results: dict | None = None,
    out_dir: str | None = None,
    meta: dict | None = None,
    entrant_timeout: float = DEFAULT_TIMEOUT,
    log: Callable[[str], None] = _stderr,
    backend: str = "local",
    address: str | None = None,
    jobs: int = 1,
    sandboxed: bool = True,
) -> list[dict]:
    """Evaluate every entrant on every id it runs on; returns one row per (id, entrant).

    ``extra`` adds user entrants by spec (sealed, ``entrant_timeout`` seconds per run, under the
    sandbox unless ``sandboxed`` is False). ``seed``: the evaluation seed; None: the public
    :data:`~ship_gym.task.EVAL_SEED` without user entrants, a secret one with them (its SHA-256
    logged at the start and recorded in ``meta``; the seed itself logged and recorded when every
    run has finished). With
    ``out_dir`` the tables are written as rows finish (:data:`WRITE_EVERY`; ``meta`` goes into them). ``results``, if
    given, receives every ``EvaluationResult`` (with the first runs' traces, for the figures)
    keyed by ``(env_id, entrant name)``.
    The runs run in this process, or (``jobs > 1``, local) in that many worker processes of this
    machine, or (``backend="ray"``) as Ray tasks on the cluster at ``address``
    (:mod:`ship_gym.arena.runs`): the same rows, bit for bit, but for the timing columns."""
    from tqdm.auto import tqdm

    if backend not in ("local", "ray"):
        raise UserInputError(f"backend must be 'local' or 'ray', got {backend!r}")

    ids = list(ids or default_ids(log))
    for env_id in ids:
        task_of(env_id)  # an unknown id fails here, before anything runs
    entrants = list(entrants if entrants is not None else default_entrants())
    entrants += [resolve_entrant(spec, timeout=entrant_timeout, sandboxed=sandboxed) for spec in extra]
    if not any(e.name == ORACLE for e in entrants):  # every gap needs the oracle's run on the same episodes
        entrants.insert(0, resolve_entrant(ORACLE))
    check_unique_names(entrants)
    if any(e.sealed and e.sandboxed for e in entrants):
        from ship_gym.arena.sandbox import check_available

        check_available()
    user_code = any(e.kind == "user" for e in entrants)
    chosen = EvaluationSeed.choose(seed, user_code)
    seed = chosen.value
    sandboxed = all(e.sandboxed for e in entrants if e.sealed) and not any(
        e.kind == "user" and not e.sealed for e in entrants)
    meta = meta if meta is not None else {}
    meta.update(chosen.meta(user_code, sandboxed, revealed=False))
    if chosen.secret:
        log(chosen.committed_line())
    if out_dir is not None:
        os.makedirs(out_dir, exist_ok=True)  # before any sandbox starts: each hides it
    seal_entrants(entrants, out_dir)
    rows, oracles, bayes, per_episode = [], {}, {}, {}
    runner = None
    last_write = time.perf_counter()  # when the tables were last written
    try:
        if not (isinstance(jobs, int) and jobs >= 1):
            raise UserInputError(f"jobs must be a positive integer, got {jobs!r}")
        runs = plan(ids, entrants, log)
        for entrant in entrants:
            entrant.close()  # the probes' workers: every run starts its own
        if backend == "ray":
            from ship_gym.arena.ray_backend import RayRuns

            runner = RayRuns(address)
        elif jobs > 1 and len(runs) > 1:
            runner = ProcessPool(jobs)
        else:
            runner = InProcess()
        outcomes = runner.outcomes(runs, episodes, seed, keep_trace=results is not None)
        bar = tqdm(zip(runs, outcomes), total=len(runs), desc="leaderboard", unit="run", disable=not progress)
        for (task, entrant), (result, error, seconds) in bar:
            env_id, metric = task.env_id, metric_of(task.env_id)
            bar.set_postfix_str(f"{env_id} {entrant.name}")
            row = {"env_id": env_id, "entrant": entrant.name, "kind": entrant.kind, "family": entrant.family}
            if error:  # an entrant that fails is an error row; the others go on
                row.update(error=error, privileged=False)
            else:
                if env_id in oracles:
                    score_gap(result, oracles[env_id])
                if entrant.name == ORACLE:
                    oracles[env_id] = score_gap(result, result)
                if entrant.name == BAYES and BAYES in references(task):
                    bayes[env_id] = result
                row.update(result.summary())
                if hasattr(result, "curves"):  # a forecast row carries its curves: the pages draw them
                    row["curves"] = result.curves()
                row["error"] = ""
                if chosen.secret:
                    row["seed"] = None  # until every run has finished
                if row.get("privileged"):
                    row["family"] = "privileged"
                elif (env_id, ORACLE) in per_episode and impossible(metric.per_episode(result),
                                                                     per_episode[(env_id, ORACLE)], metric):
                    row["error"] = IMPOSSIBLE
                per_episode[(env_id, entrant.name)] = metric.per_episode(result)
                if env_id in bayes:  # this row, and the oracle's that ran before bayes
                    for done in (r for r in rows + [row] if r["env_id"] == env_id and metric.gap_bayes not in r
                                 and (env_id, r["entrant"]) in per_episode):
                        x, ref = per_episode[(env_id, done["entrant"])], bayes[env_id]
                        done[metric.gap_bayes] = metric.gap_value(done[metric.key], getattr(ref, metric.key))
                        if episodes >= 2:
                            done[f"{metric.gap_bayes}_ci"] = metric.worse_interval(x, metric.per_episode(ref))
                if results is not None:
                    results[(env_id, entrant.name)] = result
            row["seconds"] = seconds
            rows.append(row)
            rank_with_ties(rows, env_id, per_episode)
            if out_dir is not None and time.perf_counter() - last_write >= WRITE_EVERY:
                write_outputs(rows, out_dir, meta)
                last_write = time.perf_counter()
    finally:
        if runner is not None:
            runner.close()
        for entrant in entrants:
            entrant.close()
        # no user code runs any more: a secret seed can be revealed
        meta.update(chosen.meta(user_code, sandboxed, revealed=True))
        meta["verdict"] = verdict(rows, per_episode)
        if chosen.secret:
            for row in rows:
                row["seed"] = seed
            log(chosen.revealed_line())
        if out_dir is not None:  # at the end (with the verdict and any revealed seed), or interrupted
            write_outputs(rows, out_dir, meta)
    return rows


def rank_with_ties(rows: list[dict], env_id: str, per_episode: dict) -> None:
    """Rank the finished rows of ``env_id`` by what the data can tell (:data:`RANK_RULE`).

    A row's ``rank`` is 1 + the number of entrants better than it beyond their paired interval
    (:func:`~ship_gym.arena.intervals.gap_db_interval` of the two excludes 0). Two rows share a rank
    only if their own paired interval contains 0, since "better beyond the interval" is transitive:
    the gaps in dB add (``d_ca = d_cb + d_ba``) and so do the paired terms ``u`` of their standard
    errors, so the half-widths are subadditive, and A better than B better than C makes A better
    than C (whoever is better than B is better than C: C's count exceeds B's). ``tie`` marks a rank
    that another row shares. With fewer than 2 episodes there is no interval: the rank is the place."""
    metric = metric_of(env_id)
    done = [r for r in ranked([r for r in rows if r["env_id"] == env_id]) if not r.get("error")]
    x = [per_episode[(env_id, r["entrant"])] for r in done]
    if any(len(e) < 2 for e in x):
        for i, r in enumerate(done):
            r["tie"], r["rank"] = False, i + 1
        return
    def beats(j: int, i: int) -> bool:
        """Whether entrant j is better than entrant i beyond their paired interval."""
        lo, _ = metric.worse_interval(x[i], x[j])  # how much worse i is than j
        # no interval (an MSE of 0, inf or NaN): the values alone order them
        return bool(lo > 0.0) if math.isfinite(lo) else metric.loss(done[j]) < metric.loss(done[i])

    rank = [1 + sum(beats(j, i) for j in range(len(done)) if j != i) for i in range(len(done))]
    for r, k in zip(done, rank):
        r["rank"], r["tie"] = k, rank.count(k) > 1


_FIRST = [("env_id", "id"), ("rank", "rank"), ("entrant", "entrant"), ("kind", "kind"), ("privileged", "privileged")]
_LAST = [("steps_per_second", "estimator env-steps/s"), ("error", "error")]

COLUMNS = _FIRST + [
    ("position_mse_db", "position MSE (dB)"), ("velocity_mse_db", "velocity MSE (dB)"),
    ("gap_db", "gap to oracle (dB)"), ("gap_bayes_db", "gap to bayes (dB)"), ("mean_reward", "mean episode reward"),
] + _LAST
"""The table's columns (key, header). An interval ``KEY_ci`` (95 %, over episodes) is shown beside
its value as ``value ± half-width``; ``rank`` is marked ``=`` where another row shares it (:data:`RANK_RULE`)."""

FORECAST_COLUMNS = _FIRST + [
    ("log_score", "log score (nats)"), ("gap_nats", "gap to oracle (nats)"), ("gap_bayes_nats", "gap to bayes (nats)"),
    ("crps", "CRPS (m)"), ("usable_horizon_s", "usable horizon (s)"), ("calibration_error", "calibration error (points)"),
] + _LAST
"""The columns of the Forecast ids' table: the mean log score over leads (higher is better) and its
gaps (positive: worse), the mean CRPS, the usable horizon with its interval, the calibration error."""

RANK_RULE = ("Rank: 1 + the number of entrants better beyond their paired 95 % interval; "
             "=k: a rank shared with an entrant the data cannot tell apart (their paired interval contains 0).")
"""The rule of the rank column, stated under every table."""

INTERVALS = ("position_mse_db", "velocity_mse_db", "gap_db", "gap_bayes_db", "log_score", "gap_nats", "gap_bayes_nats",
             "crps", "usable_horizon_s")


def columns_of(row: dict) -> list[tuple[str, str]]:
    """The table columns of a row's id: :data:`FORECAST_COLUMNS` on a Forecast id, else :data:`COLUMNS`."""
    return FORECAST_COLUMNS if metric_of(row["env_id"]).key == "log_score" else COLUMNS


def horizon_text(value, ci=None) -> str:
    """A usable horizon in seconds with its interval ``[lo, hi]`` (not symmetric; ``inf``: the skill
    never fell below the limit within the leads)."""
    def one(v) -> str:
        try:
            v = float(v)
        except (TypeError, ValueError):
            return "n/a"
        return "beyond" if v == math.inf else "n/a" if math.isnan(v) else f"{v:.1f}"

    text = one(value)
    if ci is not None and len(ci) == 2 and not all(one(v) == "n/a" for v in ci):
        text += f" [{one(ci[0])}, {one(ci[1])}]"
    return text


def cell(row: dict, key: str) -> str:
    """One table cell of ``row``: the value, its interval as ``± half-width``, the tie mark of a rank."""
    value = row.get(key)
    if value is None or value == "":
        return ""
    if key == "usable_horizon_s":
        return horizon_text(value, row.get(f"{key}_ci"))
    if isinstance(value, bool):
        return "yes" if value else ""
    if isinstance(value, float):
        return "n/a" if math.isnan(value) else number_text(key, value, row.get(f"{key}_ci"))
    return ("=" if key == "rank" and row.get("tie") else "") + str(value)


def summary_lines(summary: dict) -> list[str]:
    """One evaluation's summary as ``ship-gym evaluate`` prints it: each column of the tables that
    the run has, with the tables' header and formatting (:func:`cell`), and its episodes and seed."""
    columns = FORECAST_COLUMNS if "log_score" in summary else COLUMNS
    headers = dict(columns)
    keys = [k for k, _ in columns if k in summary and k not in ("rank", "kind", "error")]
    keys[1:1] = [k for k in ("episodes", "seed") if k in summary]
    shown = [(headers.get(k, k), "no" if k == "privileged" and not summary[k] else cell(summary, k)) for k in keys]
    width = max(len(header) for header, _ in shown)
    return [f"{header:{width}s}  {text}" for header, text in shown]


def ranked(rows: list[dict]) -> list[dict]:
    """Rows by id, then by the id's metric, best first (error rows last; missing, null or NaN values
    last: a table read back from JSON holds ``"inf"`` for an infinity)."""
    order = {env_id: i for i, env_id in enumerate(dict.fromkeys(r["env_id"] for r in rows))}
    return sorted(rows, key=lambda r: (order[r["env_id"]], bool(r.get("error")), metric_of(r["env_id"]).loss(r)))


def markdown_cell(text: str) -> str:
    """``text`` as one table cell: one line, ``|`` escaped (entrant labels and errors are the user's)."""
    return " ".join(str(text).split()).replace("\\", "\\\\").replace("|", "\\|")


def markdown_table(header: list[str], lines: list[list[str]], right=frozenset()) -> str:
    """A Markdown table, the columns in ``right`` right-aligned, every cell one escaped line."""
    rule = "|" + "|".join("---:" if i in right else "---" for i in range(len(header))) + "|"
    body = ["| " + " | ".join(markdown_cell(c) for c in line) + " |" for line in lines]
    return "\n".join(["| " + " | ".join(header) + " |", rule, *body])


def to_markdown(rows: list[dict]) -> str:
    """The rows as Markdown tables: one of the estimate, predict and buoy ids, one of the Forecast ids."""
    groups = [(columns, [r for r in ranked(rows) if columns_of(r) is columns]) for columns in (COLUMNS, FORECAST_COLUMNS)]
    return "\n".join(markdown_table([h for _, h in columns], [[cell(r, k) for k, _ in columns] for r in mine]) + "\n"
                     for columns, mine in [g for g in groups if g[1]] or groups[:1])


def to_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    bounds = [f"{k}_ci_{end}" for k in INTERVALS for end in ("lo", "hi")]
    keys = list(dict.fromkeys(k for k, _ in COLUMNS + FORECAST_COLUMNS))
    writer = csv.DictWriter(buf, fieldnames=keys + ["tie"] + bounds + ["episodes", "seed", "seconds"], extrasaction="ignore")
    writer.writeheader()
    for r in ranked(rows):
        lo_hi = {f"{k}_ci_{end}": v for k in INTERVALS if r.get(f"{k}_ci") is not None
                 for end, v in zip(("lo", "hi"), r[f"{k}_ci"])}
        writer.writerow({**r, **lo_hi})
    return buf.getvalue()


def write_outputs(rows: list[dict], out_dir: str, meta: dict) -> dict[str, str]:
    """``leaderboard.md/.csv/.json`` in ``out_dir``; returns their paths."""
    rows = ranked(rows)
    paths = {ext: os.path.join(out_dir, f"leaderboard.{ext}") for ext in ("md", "csv", "json")}
    body = {"meta": json_value(meta), "rows": [json_value(r) for r in rows]}
    seal = seal_line(meta)
    contents = {
        "md": "# ship-gym leaderboard\n\n" + verdict_markdown(meta.get("verdict") or [])
              + ("## Tables\n\n" if meta.get("verdict") else "") + f"{meta.get('command', '')}\n\n"
              + (f"{seal}\n\n" if seal else "") + to_markdown(rows) + f"\n{RANK_RULE}\n",
        "csv": to_csv(rows),
        "json": json.dumps(body, indent=2, allow_nan=False) + "\n",
    }
    for ext, path in paths.items():
        atomic_write(path, contents[ext])
    return paths
