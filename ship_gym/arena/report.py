"""The leaderboard as one static HTML page: ``index.html`` beside the tables and the figures.

The page is self-contained (a little inline CSS and JavaScript, no external resource): it opens
offline from disk. One table per id, in the leaderboard's order (:func:`ranked`), each sortable by
a click on a column header; privileged rows (runs that read the true sea) are marked, failed
entrants show their error; then the figures (linked by relative path) and the run's metadata with
the versions of the libraries. Every text from the rows or the metadata is escaped: entrant
labels and error messages come from the user.
"""

from __future__ import annotations

import html
import math
import os
import platform
import re
from importlib import metadata as importlib_metadata
from urllib.parse import quote

from ship_gym.arena.entrants import FAMILIES, ORACLE, default_family
from ship_gym.arena.intervals import number_text
from ship_gym.arena.leaderboard import columns_of, horizon_text, ranked
from ship_gym.arena.metric import metric_of
from ship_gym.arena.seeding import seal_line
from ship_gym.arena.verdict import verdict_sentence
from ship_gym.errors import UserInputError
from ship_gym.io import atomic_write

VERSION_PACKAGES = ("ship-gym", "numpy", "gymnasium", "torch", "stable-baselines3")
"""The distributions whose versions the page shows (after Python's own)."""

FAMILY_LABELS = {**{family: family for family in FAMILIES}, "kalman": "Kalman"}

FIGURE_CAPTIONS = {
    "chart": ("Every entrant on every id (lower is better): the gap to the oracle on the paper and recorded seas, "
              "the gap to bayes on the random and irregular seas (the oracle, which reads the true sea, a dashed line), "
              "the position MSE on the buoy ids."),
    "fig1": "Ship position estimation: neural estimator.",
    "fig2": "Ship position estimation: Kalman filter.",
    "fig3": "Estimation, normalized error: neural estimator vs Kalman filter.",
    "fig4": "Ship position prediction 2 s ahead: neural predictor.",
    "fig5": "Ship position prediction 2 s ahead: matched Kalman filter.",
    "fig6": "Ship position prediction 2 s ahead: mismatched Kalman filter.",
    "fig7": "Prediction, normalized error: comparative evaluation.",
    "fig8": "Prediction, normalized error: neural predictor vs mismatched Kalman filter.",
    "skill": "Forecast skill against lead time on every Forecast id, with 95 % bands (higher is better).",
    "reliability": "Reliability of the forecasts: observed against nominal coverage of the central intervals.",
}


def caption_of(key: str, path: str) -> str:
    """A figure's caption: its own (:data:`FIGURE_CAPTIONS`), a fan chart's from its id, else its file name."""
    if key in FIGURE_CAPTIONS:
        return FIGURE_CAPTIONS[key]
    if key.startswith("fan_"):
        return f"{key[4:]}-v0: one forecast to 20 s of the best learned forecaster beside the oracle's."
    return os.path.basename(path)


# -- helpers shared with the chart ------------------------------------------------------------------

def family_of(row: dict) -> str:
    """The row's family (one of FAMILIES): privileged if the run read the true sea, else its own
    (rows of older tables without one: from the kind and the baseline's name)."""
    family = "privileged" if row.get("privileged") is True else row.get("family")
    return family if family in FAMILIES else default_family(row.get("kind"), row.get("entrant"))


def number(value) -> float | None:
    """``value`` as a finite float, else None (missing, NaN, inf, not a number)."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) and not isinstance(value, bool) else None


def interval(row: dict, key: str) -> tuple[float, float] | None:
    """The row's ``key + "_ci"`` as ``(lo, hi)`` if it holds two finite numbers, else None."""
    ci = row.get(f"{key}_ci")
    if not isinstance(ci, (list, tuple)) or len(ci) != 2:
        return None
    lo, hi = number(ci[0]), number(ci[1])
    return None if lo is None or hi is None else (min(lo, hi), max(lo, hi))


def first_line(text, limit: int = 300) -> str:
    """The first non-empty line of ``text``, at most ``limit`` characters."""
    line = next((line.strip() for line in str(text or "").splitlines() if line.strip()), "")
    return line if len(line) <= limit else line[: limit - 1] + "\u2026"


def ids_in_order(rows: list[dict]) -> list[str]:
    """The ids in the leaderboard's order (that of their first rows)."""
    return list(dict.fromkeys(r["env_id"] for r in rows))


# -- the page ---------------------------------------------------------------------------------------


_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, Helvetica, Arial, sans-serif;
       margin: 0 auto; max-width: 1200px; padding: 1.2em 1.5em 3em; color: #1d1d1f; line-height: 1.45; }
h1 { margin-bottom: .2em; }
h2 { margin-top: 1.8em; border-bottom: 1px solid #ddd; padding-bottom: .2em; }
p.lead { color: #444; margin-top: 0; }
nav a { margin-right: .9em; white-space: nowrap; }
table { border-collapse: collapse; font-size: 13.5px; margin: .4em 0 .6em; }
th, td { padding: .26em .55em; border-bottom: 1px solid #e4e4e4; text-align: left; vertical-align: top; }
td.num, th.num { text-align: right; font-variant-numeric: tabular-nums; }
td.num, thead th:first-child { white-space: nowrap; }
thead th { background: #f3f4f6; cursor: pointer; user-select: none; vertical-align: bottom; max-width: 9em; }
.scroll { overflow-x: auto; }
td.name { white-space: nowrap; }
thead th:hover { background: #e6e8eb; }
th[aria-sort="ascending"]::after { content: " \\25B2"; font-size: 70%; }
th[aria-sort="descending"]::after { content: " \\25BC"; font-size: 70%; }
tbody tr:hover { background: #fafafa; }
tr.privileged td { background: #fff4f2; }
tr.error td { background: #fff8e6; color: #6b5200; }
td.err { font-family: ui-monospace, Menlo, Consolas, monospace; font-size: 12px; color: #a61b1b; max-width: 34em; overflow-wrap: anywhere; }
.badge { display: inline-block; font-size: 11px; padding: 0 .45em; border-radius: .6em; margin-left: .35em; vertical-align: 1px; }
.badge.privileged { background: #f6d5cf; color: #8a1c0c; }
.badge.oracle { background: #dbe7f6; color: #173f73; }
.badge.failed { background: #f7e1a6; color: #6b5200; }
.fam { display: inline-block; width: .75em; height: .75em; border-radius: 2px; margin-right: .35em; vertical-align: -1px; }
.fam.naive { background: #8c8c8c; } .fam.kalman { background: #2f7bbf; } .fam.adaptive { background: #3a9a52; }
.fam.learned { background: #e6801a; } .fam.user { background: #7b5bb0; } .fam.privileged { background: #cf3a2a; }
figure { margin: 1.2em 0; }
.figgrid { display: grid; align-items: start; grid-template-columns: repeat(auto-fit, minmax(460px, 1fr)); gap: 0 1.5em; }
.figgrid figure { margin: .8em 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { color: #555; font-size: 14px; }
table.meta th { background: none; cursor: default; position: static; font-weight: 600; }
code { font-family: ui-monospace, Menlo, Consolas, monospace; font-size: 90%; background: #f3f4f6; padding: .05em .3em; border-radius: 3px; }
.muted { color: #777; }
"""

_JS = """
(function () {
  function key(cell) {
    var v = cell.getAttribute("data-sort");
    if (v === null) v = cell.textContent.trim();
    var x = parseFloat(v);
    return (v !== "" && !isNaN(x) && isFinite(v)) ? {n: x} : {s: v.toLowerCase()};
  }
  function blank(k) { return !("n" in k) && k.s === ""; }
  function compare(a, b) {  /* numbers before text */
    if ("n" in a && "n" in b) return a.n - b.n;
    if ("n" in a) return -1;
    if ("n" in b) return 1;
    return a.s === b.s ? 0 : (a.s < b.s ? -1 : 1);
  }
  document.querySelectorAll("table.sortable").forEach(function (table) {
    var headers = table.tHead.rows[0].cells;
    Array.prototype.forEach.call(headers, function (th, col) {
      th.setAttribute("title", "sort by " + th.textContent.trim());
      th.addEventListener("click", function () {
        var down = th.getAttribute("aria-sort") === "ascending";
        Array.prototype.forEach.call(headers, function (h) { h.removeAttribute("aria-sort"); });
        th.setAttribute("aria-sort", down ? "descending" : "ascending");
        var body = table.tBodies[0];
        var rows = Array.prototype.slice.call(body.rows);
        rows.sort(function (r1, r2) {  /* empty cells last either way, ties in rank order */
          var k1 = key(r1.cells[col]), k2 = key(r2.cells[col]);
          var c = (blank(k1) - blank(k2)) || (down ? -1 : 1) * compare(k1, k2);
          return c || parseFloat(r1.getAttribute("data-rank")) - parseFloat(r2.getAttribute("data-rank"));
        });
        rows.forEach(function (r) { body.appendChild(r); });
      });
    });
  });
})();
"""


def _e(value) -> str:
    return html.escape(str(value), quote=True)


_FAMILY_TITLES = {"privileged": ' title="this run read the true sea"'}
_NUMERIC = ("position_mse_db", "velocity_mse_db", "gap_db", "gap_bayes_db", "mean_reward", "steps_per_second",
            "log_score", "gap_nats", "gap_bayes_nats", "crps", "usable_horizon_s", "calibration_error")


def _cell(key: str, row: dict) -> str:
    if key == "entrant":
        name = str(row.get("entrant", ""))
        badges = ""
        if row.get("entrant") == ORACLE and number(row.get(metric_of(row.get("env_id", "")).gap)) == 0.0:
            badges += '<span class="badge oracle">oracle</span>'
        if row.get("error"):
            badges += '<span class="badge failed">failed</span>'
        return f'<td class="name" data-sort="{_e(name)}">{_e(name)}{badges}</td>'
    if key in _NUMERIC:  # with its interval where the row has one
        value = number(row.get(key))
        if key == "usable_horizon_s":
            text = "" if row.get("error") else horizon_text(row.get(key), row.get(f"{key}_ci"))
        elif value is None:
            text = "" if row.get("error") or (row.get(key) is None and key != "velocity_mse_db") else "n/a"
        else:
            text = number_text(key, value, interval(row, key)).replace("-", "\u2212")
        return f'<td class="num" data-sort="{_e("" if value is None else repr(value))}">{_e(text)}</td>'
    if key == "error":
        message = first_line(row.get("error"))
        full = str(row.get("error") or "")
        title = f' title="{_e(full)}"' if full and full.strip() != message else ""
        return f'<td class="err"{title}>{_e(message)}</td>'
    value = row.get(key)
    return f"<td>{_e('' if value is None else value)}</td>"


def _table(env_id: str, rows: list[dict]) -> str:
    metric = metric_of(env_id)
    optional = (metric.gap, metric.gap_bayes, "velocity_mse_db", "error")  # shown where a row has one
    missing = {k for k in optional if not any(r.get(k) if k == "error" else number(r.get(k)) is not None for r in rows)}
    columns = [(k, h) for k, h in columns_of({"env_id": env_id})  # the rank is the "#" column
               if k not in ("env_id", "rank", "privileged") and k not in missing]
    head = ['<th class="num" aria-sort="ascending">#</th>', "<th>family</th>"]
    head += [(f'<th class="num">{_e(h)}</th>' if k in _NUMERIC else f"<th>{_e(h)}</th>") for k, h in columns]
    body = []
    for rank, row in enumerate(rows, 1):
        family = family_of(row)
        classes = [c for c, on in (("privileged", family == "privileged"), ("error", bool(row.get("error")))) if on]
        shown_rank = "\u2013" if row.get("error") else ("=" if row.get("tie") else "") + str(row.get("rank", rank))
        cells = [f'<td class="num" data-sort="{rank}">{shown_rank}</td>',
                 (f'<td class="name" data-sort="{FAMILIES.index(family)}"{_FAMILY_TITLES.get(family, "")}>'
                  f'<span class="fam {family}"></span>{_e(FAMILY_LABELS[family])}</td>')]
        cells += [_cell(k, row) for k, _ in columns]
        cls = f' class="{" ".join(classes)}"' if classes else ""
        body.append(f'<tr data-rank="{rank}"{cls}>' + "".join(cells) + "</tr>")
    note = ('<p class="muted">This id has no Bayes-optimal oracle: entrants are ranked by position MSE.</p>'
            if metric.gap in missing else "")
    return (f'<section class="id" id="{_anchor(env_id)}"><h2>{_e(env_id)}</h2>{note}'
            f'<div class="scroll"><table class="sortable" data-env-id="{_e(env_id)}"><thead><tr>{"".join(head)}</tr></thead>'
            f'<tbody>{"".join(body)}</tbody></table></div></section>')


def _anchor(env_id: str) -> str:
    return "id-" + "".join(c if c.isalnum() or c in "-_" else "_" for c in str(env_id))


def versions() -> dict[str, str]:
    """Python's version and those of VERSION_PACKAGES (read from the installed metadata; a
    package that is not installed shows as such)."""
    out = {"python": platform.python_version()}
    for name in VERSION_PACKAGES:
        try:
            out[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _meta_table(meta: dict) -> str:
    labels = {"command": "command", "seed": "seed", "episodes": "episodes per run", "seconds": "wall time"}

    def cell_of(key, value) -> str:
        if key == "command":
            return f"<code>{_e(value)}</code>"
        return _e(f"{number(value):.1f} s" if key == "seconds" and number(value) is not None else value)

    shown = [(label, cell_of(key, meta[key])) for key, label in labels.items() if meta.get(key) not in (None, "")]
    shown += [(str(key).replace("_", " "), _e(value)) for key, value in meta.items()
              if key not in labels and key != "versions" and not isinstance(value, (dict, list))]
    given = meta.get("versions") if isinstance(meta.get("versions"), dict) else None
    run = "".join(f"<tr><th>{_e(label)}</th><td>{cell}</td></tr>" for label, cell in shown)
    libs = "".join(f"<tr><th>{_e(name)}</th><td>{_e(version)}</td></tr>" for name, version in (given or versions()).items())
    return (f'<table class="meta">{run}</table>' if run else "") + f'<h3>Versions</h3><table class="meta" id="versions">{libs}</table>'


def _href(path: str, out_dir: str) -> str:
    rel = os.path.relpath(os.path.abspath(path), os.path.abspath(out_dir))
    return quote(rel.replace(os.sep, "/"))


def _figure(key: str, path: str, out_dir: str) -> str:
    caption = caption_of(key, path)
    href = _e(_href(path, out_dir))
    return (f'<figure id="fig-{_e(key)}"><a href="{href}"><img src="{href}" alt="{_e(caption)}"></a>'
            f'<figcaption>{_e(caption)} <a class="muted" href="{href}">{_e(os.path.basename(path))}</a></figcaption></figure>')


def _natural(key: str):
    """``fig2`` before ``fig10``."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", str(key))]


def _figures(figures: dict, out_dir: str) -> str:
    """The chart at full width, then the other figures in a grid."""
    shown = {k: p for k, p in (figures or {}).items() if str(p).lower().endswith((".png", ".svg", ".jpg", ".jpeg"))}
    if not shown:
        return ""
    parts = [_figure("chart", shown.pop("chart"), out_dir)] if "chart" in shown else []
    if shown:
        parts.append('<div class="figgrid">' + "".join(_figure(k, shown[k], out_dir) for k in sorted(shown, key=_natural)) + "</div>")
    return '<section id="figures"><h2>Figures</h2>' + "".join(parts) + "</section>"


def _verdict(lines) -> str:
    """The verdict block (:mod:`ship_gym.arena.verdict`) as HTML ('' without one)."""
    items = ""
    for line in lines if isinstance(lines, list) else ():
        try:
            items += f"<li><b>{_e(line['env_id'])}</b>: {_e(verdict_sentence(line))}</li>"
        except (TypeError, ValueError, KeyError):  # a hand-edited or damaged leaderboard.json: that line left out
            continue
    if not items:
        return ""
    return (f'<section id="verdict"><h2>Verdict</h2><ul>{items}</ul><p>Gaps in dB of position MSE, &plusmn; the '
            f"95 % paired interval; a negative learned-against-classical gap means the learned estimator is "
            f"better.</p></section>")


def run_summary(rows: list[dict], meta: dict) -> str:
    """``"102 runs on 10 ids, 100 episodes each, evaluation seed 10000000"`` of a run (the seed left
    to the seal's sentence, :func:`~ship_gym.arena.seeding.seal_line`, when user code ran)."""
    failed = sum(bool(r.get("error")) for r in rows)
    summary = f"{len(rows)} runs on {len(ids_in_order(rows))} ids" + (f", {failed} failed" if failed else "")
    if number(meta.get("episodes")) is not None:
        summary += f", {meta['episodes']} episodes each"
    if meta.get("seed") not in (None, "") and not seal_line(meta):  # the seal's sentence names the seed
        summary += f", evaluation seed {meta['seed']}"
    return summary


def render_index(rows: list[dict], out_dir: str, meta: dict | None = None, figures: dict | None = None) -> str:
    """The page's HTML (see :func:`write_index`)."""
    rows = ranked(list(rows or []))
    ids = ids_in_order(rows)
    meta = dict(meta or {})
    nav = " ".join(f'<a href="#{_anchor(i)}">{_e(i)}</a>' for i in ids)
    nav += ' <a href="#figures">figures</a>' * bool(figures) + ' <a href="#run">run</a>'
    tables = "".join(_table(i, [r for r in rows if r["env_id"] == i]) for i in ids) or "<p>No rows.</p>"
    links = " ".join(f'<a href="leaderboard.{ext}">leaderboard.{ext}</a>' for ext in ("md", "csv", "json")
                     if os.path.exists(os.path.join(out_dir, f"leaderboard.{ext}")))
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>ship-gym leaderboard</title>
<style>{_CSS}</style>
</head>
<body>
<h1>ship-gym leaderboard</h1>
{_verdict(meta.get("verdict"))}
<p class="lead">{_e(run_summary(rows, meta))}. {_e(seal_line(meta))} Lower is better. The gap is an entrant's position MSE minus the oracle's
(the Bayes-optimal Kalman filter, <code>{_e(ORACLE)}</code>) on the same episodes, in dB.
On the random and irregular seas the gap to <code>bayes</code> is the gap to the best that an estimator
without privileged information can reach; on the measured (recorded) seas <code>bayes</code> assumes the
irregular sea's prior, so there it is a strong baseline, not a bound, and the oracle is the filter given
the measured excitation. Every &plusmn; is a 95 % interval over episodes (paired
for the gaps); an entrant's rank is 1 + the number of entrants better than it beyond their paired
interval, and a rank marked = is shared with an entrant the data cannot tell apart (their paired interval contains 0).
A row better than the oracle beyond its 99.9 % paired interval is impossible for an estimator that
reads only observations: it is left unranked and marked so.
Privileged runs (shaded) read the true sea: they are references, not estimators that could run at sea.
Click a column header to sort.</p>
<nav>{nav}</nav>
{tables}
{_figures(figures or {}, out_dir)}
<section id="run"><h2>Run</h2>
{_meta_table(meta)}
{f'<p>Tables: {links}</p>' if links else ''}
</section>
<script>{_JS}</script>
</body>
</html>
"""


def write_index(rows: list[dict], out_dir: str, meta: dict | None = None, figures: dict | None = None) -> str:
    """Write ``out_dir/index.html`` (atomically): the leaderboard per id, ``figures`` (name -> path,
    as :func:`ship_gym.arena.figures.leaderboard_figures` returns; linked relative to ``out_dir``)
    and the run's ``meta``. Returns the page's path."""
    path = os.path.join(out_dir, "index.html")
    atomic_write(path, render_index(rows, out_dir, meta, figures))
    return path


def read_leaderboard(path: str) -> tuple[list[dict], dict]:
    """``(rows, meta)`` of a ``leaderboard.json`` that :func:`~ship_gym.arena.leaderboard.write_outputs`
    wrote; ValueError naming the file and the first thing that is not its shape (an object with
    ``rows``, a list of objects each with a ship-gym ``env_id`` and an ``entrant`` name, and an
    optional ``meta`` object whose ``episodes`` and ``seed``, where present, are integers)."""
    import json

    from ship_gym.task import suite_ids

    def refuse(problem: str):
        raise UserInputError(f"{path} is not a ship-gym leaderboard: {problem}")

    try:
        with open(path, encoding="utf-8") as f:
            body = json.load(f)
    except OSError as exc:
        refuse(f"it cannot be read ({exc.strerror or exc})")
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        refuse(f"{type(exc).__name__}: {exc}")
    except RecursionError:
        refuse("its JSON is nested too deeply")
    if not isinstance(body, dict) or "rows" not in body:
        refuse("it is not a JSON object with rows")
    rows, meta = body["rows"], body.get("meta", {})
    if not isinstance(rows, list):
        refuse(f"rows is {type(rows).__name__}, not a list")
    for i, row in enumerate(rows):
        if not isinstance(row, dict):
            refuse(f"row {i} is {type(row).__name__}, not an object")
        if not isinstance(row.get("env_id"), str) or row["env_id"] not in suite_ids():
            refuse(f"row {i} has env_id {row.get('env_id')!r}, not a ship-gym id")
        if not isinstance(row.get("entrant"), str):
            refuse(f"row {i} has entrant {row.get('entrant')!r}, not a name")
    if not isinstance(meta, dict):
        refuse(f"meta is {type(meta).__name__}, not an object")
    for key in ("episodes", "seed"):
        value = meta.get(key)
        if key in meta and (not isinstance(value, int) or isinstance(value, bool) or value < (key == "episodes")):
            refuse(f"meta.{key} is {value!r}, not an integer >= {int(key == 'episodes')}")
    return rows, meta
