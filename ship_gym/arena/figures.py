"""The figures of the leaderboard: the seed's Figs. 1-8 and the chart of every row (matplotlib, Agg)."""

from __future__ import annotations

import os

import numpy as np
from tqdm.auto import tqdm

from ship_gym.arena.entrants import BAYES, FAMILIES, ORACLE, default_entrants, resolve_entrant
from ship_gym.arena.evaluation import evaluate
from ship_gym.arena.report import FAMILY_LABELS, family_of, first_line, ids_in_order, interval, number
from ship_gym.arena.verdict import BAYES_SEAS
from ship_gym.arena.forecast_figures import forecast_figures
from ship_gym.envs.render import pyplot, save_png
from ship_gym.registration import FORECAST_ENV_IDS, SIM_TO_REAL, registered_sea
from ship_gym.task import EVAL_SEED

_save = save_png  # one seam: replaced to keep the figures instead of saving them


def trace_figure(result, title: str, path: str, episode: int = 0) -> str:
    """One Monte Carlo run: true position, measurements and the estimator's output (seed Figs. 1, 2, 4-6)."""
    plt = pyplot()
    tr = result.trace
    dt, h = tr["dt"], tr["horizon_steps"]
    t = np.arange(tr["position"].shape[1]) * dt
    fig, ax = plt.subplots(figsize=(8, 4.1), layout="constrained")
    ax.plot(t, tr["measurement"][episode], ".", color="tab:gray", ms=3, label="measurement z(k)")
    ax.plot(t, tr["position"][episode], color="black", lw=1.6, label="true position q(k)")
    a = tr["action"][episode]
    label = "estimate q(k|k)" if h == 0 else f"prediction q(k+{h}|k), drawn at k+{h}"
    ax.plot((np.arange(len(a)) + h) * dt, a, color="tab:red", lw=1.2, label=label)  # at the step it estimates
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position q (m)")
    ax.set_title(f"{title}\n{result.entrant} on {result.env_id}: position MSE {result.position_mse_db:.2f} dB over {result.episodes} runs",
                 fontsize=10)
    ax.grid(alpha=0.3)
    fig.legend(loc="outside lower center", ncol=3, fontsize=8, frameon=False)  # below the axes: the data stay visible
    return _save(fig, path)


def normalized_error_figure(results: dict, title: str, path: str) -> str:
    """The seed's eq. (10) index per step over the Monte Carlo runs (top) and the robust
    normalized RMSE beside it (bottom), one line per estimator (seed Figs. 3, 7, 8)."""
    plt = pyplot()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6.3), sharex=True, layout="constrained")
    for label, res in results.items():
        dt, h = (res.trace or {}).get("dt", 0.5), (res.trace or {}).get("horizon_steps", 0)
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
    handles, labels = top.get_legend_handles_labels()  # below both axes: the data stay visible
    fig.legend(handles, labels, loc="outside lower center", ncol=min(len(labels), 3), fontsize=8, frameon=False)
    return _save(fig, path)


_FAMILY_CMAPS = {"naive": "Greys", "kalman": "Blues", "adaptive": "Greens", "learned": "Oranges",
                 "user": "Purples", "privileged": "Reds"}
"""The colour map of each family: an entrant gets a shade of its family's, distinct within a panel."""

_GAP_LINTHRESH = 0.01
"""The symlog gap axis is linear within +-0.01 dB and logarithmic beyond (gaps span 0 to ~20 dB)."""


def _short_label(name: str, env_id: str) -> str:
    """The entrant's name without its id suffix (an agent's ``gru-ShipEstimate-v0`` on
    ``ShipEstimate-v0`` is ``gru``; on a recorded id, the irregular sea's ``gru-ShipEstimateIrregular-v0``
    is ``gru (trained on simulation)``), mathtext dollars escaped (labels come from the user)."""
    name = str(name)
    twin = {real: sim for sim, real in SIM_TO_REAL.items()}.get(env_id)
    if twin is not None and name.endswith("-" + twin) and len(name) > len(twin) + 1:
        name = name[: -len(twin) - 1] + " (trained on simulation)"
    elif name.endswith("-" + env_id) and len(name) > len(env_id) + 1:
        name = name[: -len(env_id) - 1]
    return name.replace("$", r"\$")


GAPS = ("gap_db", "gap_bayes_db")
"""The row keys of the gaps a panel may show: to the oracle, to ``bayes``."""

_ZERO = {"gap_db": (ORACLE, "oracle", "gap to the oracle (dB, symlog axis); 0: the oracle"),
         "gap_bayes_db": (BAYES, "bayes",
                          "gap to bayes (dB, symlog axis); 0: bayes, the best from the measurements alone")}
"""The entrant at the zero of each gap, what the chart calls it, and the gap axis's label."""

ORACLE_COLOR = "#8b0000"
"""The colour of the oracle's line on a ``gap_bayes_db`` panel."""


def _has(rows: list, key: str) -> bool:
    return any(number(r.get(key)) is not None for r in rows if not r.get("error"))


def _panel_metric(rows: list) -> str:
    """What an id's panel shows: ``gap_bayes_db`` on a random or irregular sea (:data:`BAYES_SEAS`)
    when its rows have it, else ``gap_db`` if they have a gap to the oracle (the ship ids), else
    ``position_mse_db`` (the buoy ids)."""
    env_id = rows[0].get("env_id") if rows else None
    if registered_sea(env_id) in BAYES_SEAS and _has(rows, "gap_bayes_db"):
        return "gap_bayes_db"
    return "gap_db" if _has(rows, "gap_db") else "position_mse_db"


def _oracle_gap(rows: list, metric: str) -> float | None:
    """The oracle's gap on a ``gap_bayes_db`` panel (its position against ``bayes``: negative), else None."""
    if metric != "gap_bayes_db":
        return None
    return next((number(r.get(metric)) for r in rows if r.get("entrant") == ORACLE and not r.get("error")), None)


def _value_text(value: float, metric: str, ci) -> str:
    """``+0.024``, ``+2.29``, ``-5.78 ± 0.30``: two decimals, three for gaps under 0.1 dB (the table's)."""
    gap = metric in GAPS
    decimals = 3 if gap and 0 < abs(value) < 0.1 else 2
    text = f"{value:+.0e}" if gap and 0 < abs(value) < 0.001 else f"{value:{'+' if gap else ''}.{decimals}f}"
    if ci is not None:
        text += f" \u00b1 {(ci[1] - ci[0]) / 2:.{decimals}f}"
    return text.replace("-", "\u2212")


def _panel_slots(rows: list, metric: str) -> list:
    """The panel's lines top to bottom: ``("family", name)`` headers and ``("row", row)`` entries,
    grouped by family in FAMILIES order, best first within a family, failed runs last."""
    slots = []
    for family in FAMILIES:
        members = [r for r in rows if family_of(r) == family]
        if not members:
            continue
        members.sort(key=lambda r: (bool(r.get("error")), number(r.get(metric)) is None, number(r.get(metric)) or 0.0))
        slots.append(("family", family))
        slots += [("row", r) for r in members]
    return slots


def _draw_panel(ax, env_id: str, rows: list, metric: str) -> None:
    """One id's horizontal bars of ``metric`` (see :func:`leaderboard_chart`)."""
    plt = pyplot()
    slots = _panel_slots(rows, metric)
    # the shades: distinct within the panel, darker for the better entrants of a family
    colors = {}
    for family in FAMILIES:
        members = [item for kind, item in slots if kind == "row" and family_of(item) == family
                   and not item.get("error") and number(item.get(metric)) is not None]
        shades = np.linspace(0.85, 0.4, len(members)) if len(members) > 1 else [0.7]
        colors.update((id(m), plt.get_cmap(_FAMILY_CMAPS[family])(float(shade))) for m, shade in zip(members, shades))
    values = [v for v in (number(item.get(metric)) for kind, item in slots if kind == "row") if v is not None]
    y, ys, labels, label_colors, his = 0.0, [], [], [], []
    bars = ([], [])  # (y, value, colour, hatch, xerr) of the bars without and with an interval
    for kind, item in slots:
        if kind == "family" and y > 0:  # a dashed line between two families
            y += 0.35
            ax.axhline(y - 0.5 - 0.175, color="#999999", lw=0.6, ls=(0, (4, 3)))
        pos, y = y, y + (0.85 if kind == "family" else 1.0)
        if kind == "family":
            ax.text(0.995, pos - 0.05, FAMILY_LABELS[item],
                    transform=ax.get_yaxis_transform(), ha="right", va="center", fontsize=7.5,
                    style="italic", color=plt.get_cmap(_FAMILY_CMAPS[item])(0.75))
            continue
        row = item
        ys.append(pos)
        labels.append(_short_label(row.get("entrant", "?"), env_id))
        value = number(row.get(metric))
        if row.get("error") or value is None:
            text = ("error: " + first_line(row.get("error"), 70)) if row.get("error") else "n/a"
            label_colors.append("#b00000" if row.get("error") else "#666666")
            ax.annotate(text.replace("$", r"\$"), (0.005, pos), xycoords=ax.get_yaxis_transform(),
                        ha="left", va="center", fontsize=7, color=label_colors[-1], style="italic")
            continue
        label_colors.append("black")
        ci = interval(row, metric)
        xerr = None if ci is None else [[max(value - ci[0], 0.0)], [max(ci[1] - value, 0.0)]]
        bars[ci is not None].append((pos, value, colors[id(row)], "///" if family_of(row) == "privileged" else None, xerr))
        his += [value] if ci is None else list(ci)
        text = _value_text(value, metric, ci)
        if metric in GAPS and row.get("entrant") == _ZERO[metric][0] and value == 0:
            text = f"0  {_ZERO[metric][1]}"
        # beyond the bar's (or its interval's) end; a negative gap's on the right of zero, since on a
        # symlog axis the room left of the bar is too narrow and the label would run into the names
        right = value >= 0 or metric in GAPS
        end = max(value if ci is None else ci[1], 0.0) if right else (value if ci is None else ci[0])
        ax.annotate(text, (end, pos), xytext=(3 if right else -3, 0), textcoords="offset points",
                    ha="left" if right else "right", va="center", fontsize=7)
    for with_ci, group in enumerate(bars):  # the bars without intervals, then those with
        if group:
            y_bar, width, color, hatch, xerr = zip(*group)
            ax.barh(y_bar, width, height=0.78, color=color, edgecolor="white", lw=0.5, hatch=hatch,
                    xerr=np.hstack(xerr) if with_ci else None,
                    error_kw={"elinewidth": 0.9, "capsize": 2, "ecolor": "#333333"})
    ax.set_yticks(ys, labels, fontsize=8)
    for tick, color in zip(ax.get_yticklabels(), label_colors):
        tick.set_color(color)
    ax.tick_params(axis="y", length=0)
    ax.set_ylim(y - 0.4, -0.6)
    ax.tick_params(axis="x", labelsize=7.5)
    lo, hi = min([0.0] + values + his), max([0.0] + values + his)
    if metric in GAPS:
        ax.set_xscale("symlog", linthresh=_GAP_LINTHRESH, linscale=0.6)
        top = max(hi, 1.0) * 10.0  # a decade of room for the value labels
        bottom = 0.0 if lo >= 0 else lo * 5.0
        ax.set_xlim(bottom, top)
        ticks = [t for t in (-10, -1, -0.1, -0.01, 0, 0.01, 0.1, 1, 10, 100) if bottom <= t <= top]
        ax.xaxis.set_major_locator(plt.FixedLocator(ticks))
        ax.xaxis.set_minor_locator(plt.NullLocator())
        ax.xaxis.set_major_formatter(plt.FuncFormatter(lambda v, _: f"{v:g}".replace("-", "\u2212")))
        zero, zero_label, axis_label = _ZERO[metric]
        ax.set_xlabel(axis_label, fontsize=8)
        at_zero = [r for r in rows if r.get("entrant") == zero and not r.get("error") and number(r.get("position_mse_db")) is not None]
        where = f"; {zero_label} {number(at_zero[0]['position_mse_db']):.2f} dB".replace("-", "\u2212") if at_zero else ""
        ax.set_title(f"{env_id}: gap to {'the oracle' if metric == 'gap_db' else 'bayes'}{where}", fontsize=9.5, loc="left")
        oracle = _oracle_gap(rows, metric)
        if oracle is not None:
            ax.axvline(oracle, color=ORACLE_COLOR, lw=1.1, ls=(0, (5, 2)), gid="oracle")
            # along the line, on its left, at the top: the top rows' bars start at 0 or beyond
            ax.annotate(f"oracle {oracle:+.2f}".replace("-", "\u2212"), (oracle, 1.0), xycoords=ax.get_xaxis_transform(),
                        xytext=(-2, -3), textcoords="offset points", ha="right", va="top", rotation=90,
                        fontsize=7, color=ORACLE_COLOR)
    else:
        span = max(hi - lo, 1.0)
        ax.set_xlim(lo - (0.3 * span if lo < 0 else 0.02 * span), hi + (0.3 * span if hi > 0 else 0.15 * span))
        ax.set_xlabel("position MSE (dB)", fontsize=8)
        ax.set_title(f"{env_id}: position MSE (no oracle)", fontsize=9.5, loc="left")
    ax.axvline(0, color="black", lw=0.7)
    ax.grid(axis="x", alpha=0.3)
    ax.set_axisbelow(True)
    ax.spines[["top", "right"]].set_visible(False)


CHART_DPI = 110
"""The chart's pixels per inch."""

_LINE = 0.155
"""Inches per line of a panel: a bar is one line, a family's header 1.2."""

_PANEL_WIDTH, _PANEL_MARGINS, _HEADER = 7.6, 0.8, 0.42
"""A panel's width with its entrant names and value labels, the height of its title and x axis,
and the chart's header's height (inches)."""


def panel_lines(rows: list, metric: str) -> float:
    """The height of an id's bars, in lines (:data:`_LINE`); ``metric``: its :func:`_panel_metric`."""
    return sum(1.0 if kind == "row" else 1.2 for kind, _ in _panel_slots(rows, metric))


def chart_lines(ids: list, metric_of: dict) -> list[list[str]]:
    """The chart's grid lines, top to bottom: the ids whose panels show a gap (to the oracle or to
    bayes), two a line in their order, then the others (the buoy ids, position MSE) on lines of their
    own; one panel a line for a single id. ``metric_of`` maps an id to its :func:`_panel_metric`."""
    ncols = 1 if len(ids) == 1 else 2
    lines = []
    for gap in (True, False):
        group = [env_id for env_id in ids if (metric_of[env_id] in GAPS) == gap]
        lines += [group[k: k + ncols] for k in range(0, len(group), ncols)]
    return lines


def chart_figure(rows: list):
    """The figure of :func:`leaderboard_chart`: one axes per id (its gid the id) on the grid of
    :func:`chart_lines`, each line as high as its tallest panel, under a title and above the families'
    legend; a constrained layout aligns the axes of a column."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    plt = pyplot()
    rows = [r for r in rows if r.get("env_id") is not None]
    if not rows:
        fig, ax = plt.subplots(figsize=(6, 2))
        ax.axis("off")
        ax.text(0.5, 0.5, "no leaderboard rows", ha="center", va="center")
        return fig
    ids = ids_in_order(rows)
    by_id = {env_id: [r for r in rows if r["env_id"] == env_id] for env_id in ids}
    metric_of = {i: _panel_metric(by_id[i]) for i in ids}
    layout = chart_lines(ids, metric_of)
    ncols = max(len(line) for line in layout)
    lines = [max(max(panel_lines(by_id[i], metric_of[i]) for i in line), 1.0) for line in layout]
    height = _HEADER + sum(_PANEL_MARGINS + _LINE * n for n in lines)
    fig = plt.figure(figsize=(_PANEL_WIDTH * ncols, height), layout="constrained")
    grid = fig.add_gridspec(len(layout), ncols, height_ratios=lines)
    for r, line in enumerate(layout):
        for c, env_id in enumerate(line):
            ax = fig.add_subplot(grid[r, c], gid=env_id)
            _draw_panel(ax, env_id, by_id[env_id], metric_of[env_id])
    families = [f for f in FAMILIES if any(family_of(r) == f for r in rows)]
    handles = [Patch(facecolor=plt.get_cmap(_FAMILY_CMAPS[f])(0.65), edgecolor="white",
                     hatch="///" if f == "privileged" else None,
                     label=FAMILY_LABELS[f] + (" (reads the true sea)" if f == "privileged" else "")) for f in families]
    if any(_oracle_gap(by_id[i], metric_of[i]) is not None for i in ids):
        handles.append(Line2D([], [], color=ORACLE_COLOR, lw=1.1, ls=(0, (5, 2)),
                              label="the oracle's gap to bayes (the random and irregular seas)"))
    fig.suptitle("ship-gym leaderboard (lower is better)", x=0.01, ha="left", fontsize=12)
    fig.legend(handles=handles, loc="outside lower center", ncol=max(len(handles), 1), fontsize=8, frameon=False)
    return fig


def leaderboard_chart(rows: list, path: str) -> str:
    """The leaderboard chart of ``rows`` (but the Forecast ids) as a PNG at ``path``; returns ``path``.
    One panel per id (:func:`_panel_metric`, :func:`_panel_slots`), each bar labelled with its value,
    the rows' intervals ``<key>_ci`` as error bars. Gaps are on a symlog axis (0.02 dB and 20 dB both
    readable) that names its zero; on the random and irregular seas the oracle, which reads the true
    sea, is a dashed line at its own (negative) gap to ``bayes``. Failed runs are listed as "error";
    privileged runs are hatched."""
    rows = [r for r in rows if r.get("env_id") not in FORECAST_ENV_IDS]  # forecast_figures draws those
    return _save(chart_figure(rows), path, dpi=CHART_DPI)


def _best_agent(rows, env_id):
    """The best shipped agent's name on ``env_id`` in ``rows``, else the first shipped for it."""
    candidates = [r for r in (rows or []) if r["env_id"] == env_id and r.get("kind") == "agent" and not r.get("error")]
    if candidates:
        return min(candidates, key=lambda r: r["position_mse_db"])["entrant"]
    names = [e.name for e in default_entrants() if e.kind == "agent" and env_id in e.env_ids]
    return names[0] if names else None


SEED_FIGURE_IDS = ("ShipEstimate-v0", "ShipPredict-v0")
"""The ids of the seed's Figs. 1-8 (Simulation I and II)."""

_SEED_RUNS = (("ShipEstimate-v0", "neural", None), ("ShipEstimate-v0", "kalman", "kalman-paper"),
              ("ShipPredict-v0", "neural", None), ("ShipPredict-v0", "matched", "kalman-matched"),
              ("ShipPredict-v0", "mismatched", "kalman-mismatched"))
"""The runs the seed's figures show: (id, role, entrant; None: the best shipped agent)."""


def leaderboard_figures(rows, out_dir: str, episodes: int = 100, seed: int | None = None,
                        progress: bool = True, ids=None, results: dict | None = None) -> dict:
    """The seed's Figs. 1-8, the leaderboard chart and the forecast figures
    (:mod:`ship_gym.arena.forecast_figures`). The runs they show come from ``results``
    (``run_leaderboard``'s, keyed by ``(env_id, entrant)``) or, where missing, fresh evaluations."""
    paths = {}
    if any(r.get("env_id") not in FORECAST_ENV_IDS for r in rows or []):
        paths["chart"] = leaderboard_chart(rows, os.path.join(out_dir, "leaderboard_mse.png"))
    paths.update(forecast_figures(rows or [], out_dir, results))
    paths.update(seed_figures(rows, out_dir, episodes, seed, progress, ids, results))
    return paths


def seed_figures(rows, out_dir: str, episodes: int = 100, seed: int | None = None,
                 progress: bool = True, ids=None, results: dict | None = None) -> dict:
    """The seed's Figs. 1-8 of the ``ids`` among :data:`SEED_FIGURE_IDS` (Figs. 1-3:
    ShipEstimate-v0, Figs. 4-8: ShipPredict-v0), from ``results`` or fresh evaluations."""
    seed = EVAL_SEED if seed is None else seed
    plan = [(env_id, name or _best_agent(rows, env_id), role) for env_id, role, name in _SEED_RUNS
            if env_id in (ids or SEED_FIGURE_IDS)]
    paths, shown = {}, {}
    for env_id, name, role in tqdm([p for p in plan if p[1]], desc="figures", disable=not progress):
        res = (results or {}).get((env_id, name))
        if res is None or not res.trace:
            res = evaluate(resolve_entrant(name), env_id, episodes=episodes, seed=seed, oracle=False, keep_trace=True)
        shown[(env_id, role)] = res
    figs = [
        ("fig1", ("ShipEstimate-v0", "neural"), "Fig. 1  Ship position estimation: neural estimator"),
        ("fig2", ("ShipEstimate-v0", "kalman"), "Fig. 2  Ship position estimation: Kalman filter (x(0/0)=0, P(0/0)=100)"),
        ("fig4", ("ShipPredict-v0", "neural"), "Fig. 4  Ship position prediction 2 s ahead: neural predictor"),
        ("fig5", ("ShipPredict-v0", "matched"), "Fig. 5  Ship position prediction 2 s ahead: matched Kalman filter"),
        ("fig6", ("ShipPredict-v0", "mismatched"), "Fig. 6  Ship position prediction 2 s ahead: mismatched Kalman filter"),
    ]
    for key, which, title in figs:
        if which in shown:
            paths[key] = trace_figure(shown[which], title, os.path.join(out_dir, f"{key}_{which[0].replace('-v0', '')}_{which[1]}.png"))
    groups = [
        ("fig3", "Fig. 3  Estimation, normalized error: comparative evaluation", [("ShipEstimate-v0", "neural"), ("ShipEstimate-v0", "kalman")]),
        ("fig7", "Fig. 7  Prediction, normalized error: comparative evaluation",
         [("ShipPredict-v0", "neural"), ("ShipPredict-v0", "matched"), ("ShipPredict-v0", "mismatched")]),
        ("fig8", "Fig. 8  Prediction, normalized error: neural predictor vs mismatched Kalman filter",
         [("ShipPredict-v0", "neural"), ("ShipPredict-v0", "mismatched")]),
    ]
    for key, title, members in groups:
        chosen = {shown[m].entrant: shown[m] for m in members if m in shown}
        if len(chosen) >= 2:
            paths[key] = normalized_error_figure(chosen, title, os.path.join(out_dir, f"{key}_normalized_error.png"))
    return paths
