"""The measured-results pages of the documentation, written from one leaderboard run.

``ship-gym report RESULTS_DIR --docs DIR`` reads ``RESULTS_DIR/leaderboard.json`` (what
``ship-gym leaderboard --out RESULTS_DIR`` wrote) and writes into ``DIR``:

* ``index.md``: the verdict (the run's own, from its ``meta``), the chart, the command, seed,
  episodes and the versions of the libraries the run used;
* ``tables.md``: one table per id, the leaderboard's columns, every number as the tables print it
  (:func:`~ship_gym.arena.intervals.number_text`);
* ``bayes-bound.md``: on the ids whose sea is drawn per episode, every learned agent against
  ``bayes``, the best estimator that sees only the measurements: the paired gap in dB;
* ``sim-to-real.md``: the recorded ids' rows, each agent with the sea it was trained on (on the
  recorded forecast id also the usable horizon and calibration per measured record);
* ``forecasts.md``: the Forecast ids: skill and 90 % coverage at a few leads, the climatological
  variance each skill is measured against, the skill, reliability and fan-chart figures;
* ``leaderboard.json`` (the source, copied unchanged) and the figures the run drew
  (``leaderboard_mse.png``, ``forecast_*.png``).

The pages are a function of ``leaderboard.json`` alone, so regenerating them from the copied
source gives the same bytes (the test of the checked-in pages). With ``--readme FILE`` the block
of ``FILE`` between :data:`BEGIN` and :data:`END` is rewritten with the verdict table.
"""

from __future__ import annotations

import os

from ship_gym.arena.entrants import BAYES, ORACLE
from ship_gym.arena.intervals import number_text
from ship_gym.arena.leaderboard import RANK_RULE, cell, columns_of, horizon_text, markdown_table, ranked
from ship_gym.arena.metric import metric_of
from ship_gym.arena.report import family_of, ids_in_order, number, read_leaderboard, run_summary
from ship_gym.arena.seeding import seal_line
from ship_gym.arena.verdict import BAYES_SEAS, CLOSE_DB, CLOSE_NATS, gap_text, verdict_sentence
from ship_gym.errors import UserInputError
from ship_gym.io import atomic_write
from ship_gym.registration import FORECAST_ENV_IDS, registered_sea
from ship_gym.task import suite_ids

SOURCE = "leaderboard.json"
CHART = "leaderboard_mse.png"
PAGES = ("index.md", "tables.md", "bayes-bound.md", "sim-to-real.md", "forecasts.md")
FORECAST_FIGURES = ("forecast_skill.png", "forecast_reliability.png")
"""The forecast figures the pages show (and the fan charts, ``forecast_fan_*.png``)."""
BEGIN = "<!-- begin: the verdict, written by ship-gym report; do not edit -->"
END = "<!-- end: the verdict -->"
CHART_ALT = ("every entrant on every id: the gap to the oracle, to bayes on the random and irregular seas, "
             "the position MSE on the buoy ids")
WRITTEN = ("*Written by `ship-gym report` from the run's `leaderboard.json`, which lies beside this page in the "
           "repository; do not edit: run the command again.*")

_OPTIONAL = ("velocity_mse_db", "gap_db", "gap_bayes_db", "gap_nats", "gap_bayes_nats", "error")  # shown where a row has one
FORECAST_LEADS = (2.0, 5.0, 10.0, 20.0)
"""The lead times (s) of the forecasts page's skill and coverage columns."""


def _gap(row: dict, key: str) -> str:
    value = number(row.get(key))
    return "" if value is None else number_text(key, value, row.get(f"{key}_ci"))


def _verdict_lines(meta: dict) -> list[dict]:
    lines = meta.get("verdict")
    if not isinstance(lines, list) or not lines:
        raise UserInputError("its meta has no verdict (a run of an older ship-gym): run ship-gym leaderboard again")
    for i, line in enumerate(lines):
        try:
            line["env_id"], verdict_sentence(line)
        except (TypeError, ValueError, KeyError) as exc:
            raise UserInputError(f"meta.verdict[{i}] is not a verdict line ({type(exc).__name__}: {exc})") from None
    return lines


def index_page(rows: list[dict], meta: dict, chart: bool) -> str:
    """The verdict, the chart, the run and its versions."""
    verdict = "\n".join(f"- **{line['env_id']}**: {verdict_sentence(line)}" for line in _verdict_lines(meta))
    run = [(label, f"`{meta[key]}`" if key == "command" else str(meta[key])) for key, label in
           (("command", "command"), ("seed", "evaluation seed"), ("episodes", "episodes per run")) if key in meta]
    if number(meta.get("seconds")) is not None:
        run.append(("wall time", f"{number(meta['seconds']):.1f} s"))
    versions = meta.get("versions") if isinstance(meta.get("versions"), dict) else {}
    seal = seal_line(meta)
    parts = [
        "# Measured results", WRITTEN,
        f"One run of `ship-gym leaderboard`: {run_summary(rows, meta)}." + (f" {seal}" if seal else ""),
        "## Verdict", verdict,
        "Gaps in dB of position MSE (in nats of mean log score on the Forecast ids), ± the 95 % paired interval "
        "over episodes; a negative learned-against-classical gap means the learned estimator is better. The bound is `bayes` on the "
        "random and irregular seas (the best an estimator that sees only the measurements can reach), the "
        f"oracle `{ORACLE}` on the paper sea (the true model) and on the measured seas (the filter given the "
        "measured excitation, a reference rather than a reachable bound). The cheapest is the estimator "
        f"with the most env-steps per second within {CLOSE_DB:g} dB of the best position MSE ({CLOSE_NATS:g} nats of "
        "the best log score); that column "
        "varies from machine to machine and from run to run.",
    ]
    if chart:
        parts += [f"![{CHART_ALT}]({CHART})"]
    parts += ["## The run", markdown_table(["", ""], run),
              "### Versions", markdown_table(["package", "version"], [[k, str(v)] for k, v in versions.items()]),
              "```{toctree}\n:maxdepth: 1\n\n" + "\n".join(p[:-3] for p in PAGES[1:]) + "\n```"]
    return "\n\n".join(parts) + "\n"


def tables_page(rows: list[dict], meta: dict) -> str:
    """One table per id of the ranked ``rows``, in the leaderboard's order."""
    parts = ["# Tables", WRITTEN, f"{run_summary(rows, meta)}. Lower is better; every ± is a 95 % interval over "
             "episodes (paired for the gaps). Privileged rows read the true sea: they are references, not "
             f"estimators that could run at sea. {RANK_RULE}"]
    for env_id in ids_in_order(rows):
        mine = [r for r in rows if r["env_id"] == env_id]
        columns = [("rank", "rank"), ("entrant", "entrant"), ("family", "family")] + [
            (k, h) for k, h in columns_of({"env_id": env_id})
            if k not in ("env_id", "rank", "entrant", "kind", "privileged")
            and (k not in _OPTIONAL or any(r.get(k) not in (None, "") for r in mine))]
        lines = [[family_of(r) if k == "family" else cell(r, k) for k, _ in columns] for r in mine]
        right = {i for i, (k, _) in enumerate(columns) if k not in ("entrant", "family", "error")}
        parts += [f"## {env_id}", markdown_table([h for _, h in columns], lines, right)]
    return "\n\n".join(parts) + "\n"


def _bound_ids(rows: list[dict]) -> list[str]:
    """The ids where ``bayes`` is the bound: a sea drawn per episode from the id's prior, and gaps to bayes measured."""
    return [env_id for env_id in ids_in_order(rows) if registered_sea(env_id) in BAYES_SEAS
            and any(number(r.get(metric_of(env_id).gap_bayes)) is not None for r in rows if r["env_id"] == env_id)]


def bayes_page(rows: list[dict], meta: dict) -> str:
    """Every learned agent against ``bayes`` on the ids where it is the bound."""
    parts = ["# The Bayes bound", WRITTEN,
             "On the random and irregular seas `bayes` (a Rao-Blackwellized particle filter over the unknown sea) "
             "is the best an estimator that sees only the measurements can reach. Each learned agent's gap to "
             "it is paired: both ran on the same episodes, and ± is the 95 % interval of the difference. "
             "A gap within its interval of 0 is a tie with the bound."]
    ids = _bound_ids(rows)
    if not ids:
        parts.append("This run has no id where `bayes` is the bound.")
    for env_id in ids:
        m = metric_of(env_id)
        what = "log score (nats)" if m.higher_is_better else "position MSE (dB)"
        mine = [r for r in rows if r["env_id"] == env_id]
        bayes = next((r for r in mine if r["entrant"] == BAYES), {})
        agents = sorted((r for r in mine if r.get("kind") == "agent" and not r.get("error")
                         and number(r.get(m.gap_bayes)) is not None), key=lambda r: float(r[m.gap_bayes]))
        lines = [[r["entrant"], cell(r, m.key), _gap(r, m.gap_bayes), _gap(r, m.gap)] for r in agents]
        parts += [f"## {env_id}",
                  f"`bayes`: {what.split(' (')[0]} {cell(bayes, m.key)} {m.unit}, {_gap(bayes, m.gap)} {m.unit} from "
                  f"the oracle `{ORACLE}` (privileged: it reads the episode's sea).",
                  markdown_table(["learned agent", what, f"gap to bayes ({m.unit})", f"gap to oracle ({m.unit})"],
                                 lines, {1, 2, 3}) if lines else "No learned agent ran on this id."]
    return "\n\n".join(parts) + "\n"


def trained_on(entrant: str) -> str:
    """The id a shipped agent was trained for (its name ends with it), '' for another entrant."""
    return next((env_id for env_id in suite_ids() if entrant.endswith("-" + env_id)), "")


def short_name(entrant: str, env_id: str) -> str:
    """``entrant`` without the suffix ``-ENV_ID`` of an agent trained for ``env_id`` (its architecture)."""
    return entrant[: -len(env_id) - 1] if entrant.endswith("-" + env_id) else entrant


def sim_to_real_page(rows: list[dict], meta: dict) -> str:
    """The recorded ids' rows: each agent with the sea it was trained on."""
    parts = ["# Sim to real", WRITTEN,
             "The recorded ids put the ship in seas measured at sea. Agents trained on a simulated sea run here "
             "unchanged; those trained on the records' training windows are named by the recorded id. The "
             f"oracle `{ORACLE}` is the filter given the measured excitation; `bayes` assumes the irregular "
             "sea's prior, so here it is a strong baseline, not a bound, and a negative gap to it is possible. "
             "Gaps are paired, ± the 95 % interval over episodes. The per-record breakdown is "
             "`python benchmarks/sim_to_real.py`'s ([the measured seas](../records.md))."]
    ids = [env_id for env_id in ids_in_order(rows) if registered_sea(env_id) == "recorded"]
    if not ids:
        parts.append("This run has no recorded id (they need `pip install 'ship-gym[records]'`).")
    for env_id in ids:
        if env_id in FORECAST_ENV_IDS:
            parts += forecast_sim_to_real(env_id, rows)
            continue
        lines = [[r["entrant"], family_of(r), _origin(r), cell(r, "position_mse_db"), _gap(r, "gap_db"),
                  _gap(r, "gap_bayes_db")] for r in rows if r["env_id"] == env_id and not r.get("error")]
        parts += [f"## {env_id}", markdown_table(["entrant", "family", "trained on", "position MSE (dB)",
                                                  "gap to oracle (dB)", "gap to bayes (dB)"], lines, {3, 4, 5})]
    return "\n\n".join(parts) + "\n"


def _origin(row: dict) -> str:
    """The sea an agent's row was trained on ('' for another entrant)."""
    origin = trained_on(row["entrant"]) if row.get("kind") == "agent" else ""
    return "" if not origin else "records" if registered_sea(origin) == "recorded" else f"simulation ({origin})"


STORM = "gullfaks"
"""The record of the North Sea storm (Gullfaks C, 24 Dec 1989, Hm0 6.6 m): the hardest measured sea."""


def forecast_sim_to_real(env_id: str, rows: list[dict]) -> list[str]:
    """The recorded forecast id's table: every family's usable horizon and calibration error, over
    every record and on the storm alone, then what the agents' rows say about training on records."""
    mine = [r for r in rows if r["env_id"] == env_id and not r.get("error")]
    lines = []
    for r in mine:
        storm = (r.get("curves") or {}).get("per_record", {}).get(STORM, {})
        lines.append([r["entrant"], family_of(r), _origin(r), cell(r, "log_score"), _gap(r, "gap_nats"),
                      cell(r, "usable_horizon_s"), cell(r, "calibration_error"),
                      horizon_text(storm["usable_horizon_s"]) if storm else "",
                      number_text("calibration_error", storm["calibration_error"]) if storm else ""])
    table = markdown_table(["entrant", "family", "trained on", "log score (nats)", "gap to oracle (nats)",
                            "usable horizon (s)", "calibration error (points)", f"{STORM}: usable horizon (s)",
                            f"{STORM}: calibration error (points)"], lines, {3, 4, 5, 6, 7, 8})
    said = [f"`{r['entrant']}` (trained on {_origin(r)}): usable horizon {cell(r, 'usable_horizon_s')} s, "
            f"calibration error {cell(r, 'calibration_error')} points" for r in mine if r.get("kind") == "agent"]
    note = ("The learned forecasters here: " + "; ".join(said) + ". Intervals are 95 % over episodes "
            "(the horizon's: pointwise, from the skill's).") if said else "No learned forecaster ran on this id."
    return [f"## {env_id}", table, note]


def _at(curves: dict, key: str, seconds: float, scale: float) -> str:
    """``scale`` times the per-lead ``key`` of ``curves`` at the lead time ``seconds``, with its interval, as
    the tables print it ('' beyond the leads)."""
    times = curves.get("lead_times") or []
    i = next((i for i, t in enumerate(times) if abs(float(t) - seconds) < 1e-9), None)
    value, ci = (None, None) if i is None else (curves[key][i], curves.get(f"{key}_ci", [None] * len(times))[i])
    return "" if value is None else number_text(key.split("_")[0], scale * float(value),
                                                None if ci is None else [scale * float(c) for c in ci])


def forecasts_page(rows: list[dict], meta: dict, figures: tuple[str, ...]) -> str:
    """The Forecast ids: skill and 90 % coverage at :data:`FORECAST_LEADS`, and the figures."""
    ids = [i for i in ids_in_order(rows) if i in FORECAST_ENV_IDS]
    parts = ["# Forecasts", WRITTEN,
             "On the Forecast ids every estimator issues, after each measurement, a Gaussian forecast of the position "
             "for every lead to 20 s, scored by the log score when each truth arrives. Skill is 1 − MSE / Var(q) with "
             "Var(q) the id's stationary variance: the stationary distribution has skill 0, but the episodes start "
             "from x(0) ~ N(0, I), not from the stationary sea, so the `climatology` of their own positions "
             "scores a little off 0. The usable horizon is the first lead "
             "whose skill falls below 0.5; the calibration error the mean absolute error of the 50 % and 90 % "
             "intervals' coverage, in points. ± is the 95 % interval over episodes."]
    if not ids:
        parts.append("This run has no Forecast id.")
    for env_id in ids:
        mine = [r for r in rows if r["env_id"] == env_id and not r.get("error") and isinstance(r.get("curves"), dict)]
        var = next((number(r.get("climatological_variance")) for r in mine), None)
        parts += [f"## {env_id}",
                  (f"Var(q) = {var:.3f} m² (the stationary variance of the position)." if var is not None else "")]
        if not mine:
            parts.append("No finished run.")
        for key, scale, what in (("skill", 1.0, "skill"), ("coverage_90", 100.0, "90 % coverage (%)")):
            lines = [[r["entrant"]] + [_at(r["curves"], key, t, scale) for t in FORECAST_LEADS] for r in mine]
            if lines:
                header = ["entrant"] + [f"{what} at {t:g} s" for t in FORECAST_LEADS]
                parts.append(markdown_table(header, lines, set(range(1, len(header)))))
        slug = env_id.replace("-v0", "")
        if f"forecast_fan_{slug}.png" in figures:
            parts.append(f"![{env_id}: one forecast of the best learned entrant beside the oracle's](forecast_fan_{slug}.png)")
    for name, alt in (("forecast_skill.png", "skill against lead time, every Forecast id"),
                      ("forecast_reliability.png", "observed against nominal coverage, every Forecast id")):
        if name in figures:
            parts.append(f"![{alt}]({name})")
    return "\n\n".join(p for p in parts if p) + "\n"


def render_pages(rows: list[dict], meta: dict, chart: bool, figures: tuple[str, ...] = ()) -> dict[str, str]:
    """Every page's Markdown by file name (:data:`PAGES`); ``figures``: the forecast figures'
    file names present. ValueError for a run without a verdict."""
    rows = ranked(rows)
    return {"index.md": index_page(rows, meta, chart), "tables.md": tables_page(rows, meta),
            "bayes-bound.md": bayes_page(rows, meta), "sim-to-real.md": sim_to_real_page(rows, meta),
            "forecasts.md": forecasts_page(rows, meta, figures)}


def readme_block(rows: list[dict], meta: dict, docs_link: str, chart: bool) -> str:
    """The README's verdict between :data:`BEGIN` and :data:`END` (both included): the chart and
    a table of one line per id; ``docs_link`` is the pages' directory relative to the README."""
    lines = []
    for line in _verdict_lines(meta):
        env_id = line["env_id"]
        gap = f"{gap_text(line, 'best_gap')} from {line['bound']}" if "best_gap" in line else ""
        learned = (f"{short_name(line['learned'], env_id)} − {line['classical']}: {gap_text(line, 'learned_minus_classical')}"
                   if "learned" in line else "")
        lines.append([env_id, short_name(line.get("best", ""), env_id), gap, learned])
    link = docs_link.rstrip("/")
    parts = [BEGIN]
    if chart:
        parts.append(f"![{CHART_ALT}]({link}/{CHART})")
    parts += [f"From one run of `ship-gym leaderboard`: {run_summary(rows, meta)}. Gaps in dB of position MSE (nats of "
              "mean log score on the Forecast ids), lower is better; ± the 95 % paired interval over episodes. The bound is `bayes` on the random and irregular seas, "
              f"the oracle `{ORACLE}` elsewhere; a negative learned − classical gap means learning wins. An agent "
              "trained for the row's id is named by its architecture. Every "
              f"table, the Bayes bound and sim to real: [the measured results]({link}/index.md).",
              markdown_table(["id", "best estimator", "its gap to the bound", "best learned − best classical"],
                             lines), END]
    return "\n\n".join(parts)


def replace_block(text: str, block: str, path: str) -> str:
    """``text`` with its block between :data:`BEGIN` and :data:`END` replaced by ``block``;
    ValueError naming ``path`` if the markers are not there once each, in order."""
    start, end = text.find(BEGIN), text.find(END)
    if text.count(BEGIN) != 1 or text.count(END) != 1 or end < start:
        raise UserInputError(f"{path} has no block to rewrite: it needs the lines {BEGIN} and {END}, once each, in order")
    return text[:start] + block + text[end + len(END):]


def forecast_figures_in(results_dir: str) -> tuple[str, ...]:
    """The forecast figures a run drew into ``results_dir`` (their file names, sorted)."""
    return tuple(sorted(name for name in os.listdir(results_dir)
                        if name in FORECAST_FIGURES or (name.startswith("forecast_fan_") and name.endswith(".png"))))


def write_pages(results_dir: str, docs_dir: str, readme: str | None = None) -> list[str]:
    """Write the pages of ``results_dir``'s run into ``docs_dir`` (each file atomically, all of them
    rendered before the first is written, so bad input writes nothing) and, with ``readme``, its
    verdict block. Returns the paths written."""
    source = os.path.join(results_dir, SOURCE)
    if not os.path.isfile(source):
        raise UserInputError(f"no leaderboard at {source}: run ship-gym leaderboard --out {results_dir} first")
    rows, meta = read_leaderboard(source)
    figures = forecast_figures_in(results_dir)
    chart = os.path.isfile(os.path.join(results_dir, CHART))
    try:
        pages = render_pages(rows, meta, chart=chart, figures=figures)
    except UserInputError as exc:
        raise UserInputError(f"{source}: {exc}") from None
    files = {name: text.encode() for name, text in pages.items()}
    for name in (SOURCE,) + (CHART,) * chart + figures:
        with open(os.path.join(results_dir, name), "rb") as f:
            files[name] = f.read()
    if readme is not None:
        try:
            with open(readme, encoding="utf-8") as f:
                text = f.read()
        except OSError as exc:
            raise UserInputError(f"--readme {readme} cannot be read ({exc.strerror or exc})") from None
        link = os.path.relpath(os.path.abspath(docs_dir), os.path.dirname(os.path.abspath(readme))).replace(os.sep, "/")
        new_readme = replace_block(text, readme_block(rows, meta, link, chart), readme)
    written = [os.path.join(docs_dir, name) for name in files]
    for path, data in zip(written, files.values()):
        atomic_write(path, data)
    if readme is not None:
        atomic_write(readme, new_readme)
        written.append(readme)
    return written


__all__ = ["BEGIN", "END", "PAGES", "forecast_figures_in", "readme_block", "render_pages", "replace_block", "write_pages"]
