"""The leaderboard chart (one panel per id, families, colours) and the HTML page (escaping, atomic
write, and a real headless Chromium that loads it from disk)."""

from __future__ import annotations

import html
import json
import os
import re
import subprocess
import sys
from html.parser import HTMLParser

import numpy as np
import pytest

from ship_gym.arena import report
from ship_gym.arena.entrants import FAMILIES
from ship_gym.arena import figures
from ship_gym.arena.figures import chart_figure, chart_lines, leaderboard_chart

CHROMIUM = "/usr/bin/chromium"
EVIL = "<script>window.__pwned=1</script>|pipe $x_1$"
EVIL_ERROR = "ValueError: <img src=x onerror=\"window.__pwned=2\"> & more\nTraceback (most recent call last): secret line"


def _row(env_id, entrant, family, mse, gap=None, kind="baseline", privileged=False, error="", **extra):
    row = {"env_id": env_id, "entrant": entrant, "kind": kind, "family": family, "privileged": privileged,
           "position_mse_db": mse, "velocity_mse_db": float("nan") if "Predict" in env_id or mse is None else mse + 5.0,
           "gap_db": gap, "mean_reward": -10.0, "steps_per_second": 12345.6, "error": error,
           "episodes": 4, "seed": 7, "seconds": 0.01}
    row.update(extra)
    if error:
        for key in ("position_mse_db", "velocity_mse_db", "gap_db", "mean_reward", "steps_per_second"):
            row.pop(key)
    return row


def synthetic_rows() -> list[dict]:
    """Two ship ids (every family, a privileged run, a failed one, a hostile label, intervals) and
    one buoy id (no oracle, no gap)."""
    ship, pred, buoy = "ShipEstimate-v0", "ShipPredictIrregular-v0", "BuoyEstimate-v0"
    return [
        _row(ship, "kalman-matched", "kalman", -12.3, 0.0, position_mse_db_ci=[-12.4, -12.2], gap_db_ci=[0.0, 0.0]),
        _row(ship, "kalman-paper", "kalman", -12.28, 0.02, position_mse_db_ci=[-12.37, -12.19], gap_db_ci=[0.01, 0.03], tie=True),
        _row(ship, "kalman-mismatched", "kalman", -7.8, 4.5),
        _row(ship, "measurement", "naive", -10.0, 2.3),
        _row(ship, "lainiotis", "adaptive", -12.1, 0.2),
        _row(ship, "gru-ShipEstimate-v0", "learned", -12.26, 0.04, kind="agent"),
        _row(ship, "paper-rmlp-ShipEstimate-v0", "learned", 8.9, 21.2, kind="agent"),
        _row(ship, EVIL, "user", -11.0, 1.3, kind="user"),
        _row(ship, "mine=broken.py", "user", None, kind="user", error=EVIL_ERROR),
        _row(pred, "kalman-matched", "privileged", -0.56, 0.0, privileged=True),
        _row(pred, "kalman-paper", "privileged", -0.55, 0.011, privileged=True),
        _row(pred, "kalman-augmented", "kalman", 0.45, 1.01),
        _row(pred, "measurement", "naive", 11.6, 12.2),
        _row(pred, "paper-tdl-ShipPredictIrregular-v0", "learned", 5.1, 5.6, kind="agent"),
        _row(buoy, "buoy-kalman", "kalman", -5.8),
        _row(buoy, "buoy-highpass", "naive", 1.8),
    ]


IDS = ["ShipEstimate-v0", "ShipPredictIrregular-v0", "BuoyEstimate-v0"]


# -- the chart --------------------------------------------------------------------------------------

def _rows_of(rows, env_id):
    return [r for r in rows if r["env_id"] == env_id]


@pytest.fixture(scope="module")
def chart():
    """The chart of the synthetic rows, drawn: its panels by id."""
    fig = chart_figure(synthetic_rows())
    fig.canvas.draw()
    yield {ax.get_gid(): ax for ax in fig.axes}
    figures.pyplot().close(fig)


def test_chart_one_panel_per_id_in_order(chart):
    assert chart_lines(IDS, {i: figures._panel_metric(_rows_of(synthetic_rows(), i)) for i in IDS}) == [IDS[:2], IDS[2:]]
    assert list(chart) == IDS
    for env_id, ax in chart.items():
        assert ax.get_title(loc="left").startswith(env_id)


def test_chart_colours_unique_within_each_panel(chart):
    rows = synthetic_rows()
    for env_id, ax in chart.items():
        colours = [tuple(np.round(p.get_facecolor(), 4)) for p in ax.patches]
        valid = [r for r in rows if r["env_id"] == env_id and not r["error"]]
        assert len(colours) == len(valid)  # one bar per successful run (the oracle's is 0 wide)
        assert len(set(colours)) == len(colours), f"repeated colour in {env_id}"


def test_chart_many_entrants_of_one_family_keep_distinct_colours():
    rows = [_row("ShipEstimate-v0", f"user-{i}", "user", -12 + i * 0.1, 0.1 * i + 0.01, kind="user") for i in range(15)]
    fig = chart_figure(rows)
    colours = [tuple(np.round(p.get_facecolor(), 4)) for p in fig.axes[0].patches]
    figures.pyplot().close(fig)
    assert len(colours) == 15 and len(set(colours)) == 15


def test_chart_buoy_ids_in_their_own_panels_and_metric(chart):
    for env_id, ax in chart.items():
        if env_id.startswith("Buoy"):
            assert ax.get_xscale() == "linear" and "position MSE" in ax.get_xlabel()
            assert "no oracle" in ax.get_title(loc="left")
        else:
            assert ax.get_xscale() == "symlog" and "gap to the oracle" in ax.get_xlabel()
    # the buoy ids on lines of their own after the ship ids, whatever the order of the ids
    ids = ["BuoyEstimate-v0", "ShipEstimate-v0", "BuoyPredict-v0", "ShipPredict-v0", "ShipEstimateIrregular-v0"]
    metric = {i: "position_mse_db" if i.startswith("Buoy") else "gap_db" for i in ids}
    assert chart_lines(ids, metric) == [["ShipEstimate-v0", "ShipPredict-v0"], ["ShipEstimateIrregular-v0"],
                                        ["BuoyEstimate-v0", "BuoyPredict-v0"]]
    assert chart_lines(ids[:1], metric) == [["BuoyEstimate-v0"]]  # one id: one panel a line


def test_chart_aligns_each_column_and_each_line():
    rows = synthetic_rows() + [_row("ShipEstimateRandomSea-v0", "an-entrant-name-longer-than-the-rest", "user", -3.0, 1.0, kind="user")]
    fig = chart_figure(rows)
    fig.canvas.draw()
    boxes = {ax.get_gid(): ax.get_position() for ax in fig.axes}
    ids = list(dict.fromkeys(r["env_id"] for r in rows))
    lines = chart_lines(ids, {i: figures._panel_metric(_rows_of(rows, i)) for i in ids})
    assert lines == [["ShipEstimate-v0", "ShipPredictIrregular-v0"], ["ShipEstimateRandomSea-v0"], ["BuoyEstimate-v0"]]
    column = [boxes[line[0]] for line in lines]
    assert max(b.x0 for b in column) - min(b.x0 for b in column) < 1e-9  # the longest name moves the whole column
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:  # every name inside the chart, left of its panel
        left = ax.get_window_extent(renderer).x0
        assert all(0 <= t.get_window_extent(renderer).x0 and t.get_window_extent(renderer).x1 < left
                   for t in ax.get_yticklabels())
    first = [boxes[i] for i in lines[0]]
    assert abs(first[0].height - first[1].height) < 1e-9 and abs(first[0].y0 - first[1].y0) < 1e-9
    figures.pyplot().close(fig)


def test_chart_groups_by_family_labels_values_and_errors(chart):
    ax = chart["ShipEstimate-v0"]
    labels = [t.get_text() for t in ax.get_yticklabels()]  # the names beside the bars
    short = {"gru": "gru-ShipEstimate-v0", "paper-rmlp": "paper-rmlp-ShipEstimate-v0", EVIL.replace("$", r"\$"): EVIL}
    family = {r["entrant"]: r["family"] for r in synthetic_rows() if r["env_id"] == "ShipEstimate-v0"}
    order = [FAMILIES.index(family[short.get(label, label)]) for label in labels]
    assert order == sorted(order)  # naive, Kalman, adaptive, learned, user: in FAMILIES order
    assert labels.index("kalman-matched") < labels.index("kalman-paper") < labels.index("kalman-mismatched")  # best first
    texts = [t.get_text() for t in ax.texts]
    for name in ("naive", "Kalman", "adaptive", "learned", "user"):
        assert name in texts  # family labels
    for value in ("+2.30", "+4.50", "+21.20", "+0.040", "+0.020 \u00b1 0.010"):
        assert any(t.startswith(value.replace("-", "\u2212")) for t in texts), (value, texts)
    assert any(t.startswith("error: ValueError") for t in texts) and "mine=broken.py" in labels
    assert any(getattr(c, "errorbar", None) is not None for c in ax.containers)  # the intervals
    privileged = chart["ShipPredictIrregular-v0"].patches
    assert any(p.get_hatch() for p in privileged)


def _bayes_rows(env_id, with_bayes_gap=True):
    """An id's rows as a run with ``bayes`` writes them: each with its gap to the oracle and to bayes."""
    rows = [  # (entrant, family, position MSE, gap to the oracle, gap to bayes)
        ("kalman-matched", "privileged", -12.14, 0.0, -0.48),
        ("kalman-paper", "privileged", -12.12, 0.02, -0.46),
        ("bayes", "adaptive", -11.66, 0.48, 0.0),
        ("kalmannet", "learned", -11.60, 0.54, 0.06),
        ("kalman-augmented", "kalman", -10.2, 1.94, 1.46),
        ("measurement", "naive", -10.01, 2.13, 1.65),
    ]
    out = []
    for name, family, mse, gap, gap_bayes in rows:
        extra = {"gap_bayes_db": gap_bayes, "gap_bayes_db_ci": [gap_bayes - 0.1, gap_bayes + 0.1]} if with_bayes_gap else {}
        out.append(_row(env_id, name, family, mse, gap, privileged=family == "privileged",
                        kind="agent" if family == "learned" else "baseline", gap_db_ci=[gap - 0.1, gap + 0.1], **extra))
    return out


def test_chart_random_and_irregular_seas_measure_against_bayes_with_the_oracle_as_a_line():
    """On a random or irregular sea the bars are the gap to bayes and the oracle is a line at its
    (negative) gap to bayes; on the paper and the recorded seas the oracle stays the zero, and rows
    written before there was a gap to bayes keep the gap to the oracle."""
    from ship_gym.task import task_of

    bound = {"ShipEstimateRandomSea-v0": "gap_bayes_db", "ShipPredictIrregular-v0": "gap_bayes_db",
             "ShipEstimate-v0": "gap_db", "ShipEstimateRecorded-v0": "gap_db"}
    rows = [r for env_id in bound for r in _bayes_rows(env_id)] + _bayes_rows("ShipPredictRandomSea-v0", with_bayes_gap=False)
    bound["ShipPredictRandomSea-v0"] = "gap_db"
    assert {task_of(i).sea_kind for i in ("ShipEstimateRandomSea-v0", "ShipPredictIrregular-v0")} == {"random", "irregular"}
    fig = chart_figure(rows)
    panels = {ax.get_gid(): ax for ax in fig.axes}
    assert set(panels) == set(bound)
    for env_id, key in bound.items():
        ax = panels[env_id]
        widths = sorted(p.get_width() for p in ax.patches)
        assert widths == pytest.approx(sorted(r[key] for r in _rows_of(rows, env_id)))
        oracle_lines = [line for line in ax.get_lines() if line.get_gid() == "oracle"]
        texts = [t.get_text() for t in ax.texts]
        if key == "gap_bayes_db":
            assert "gap to bayes" in ax.get_xlabel() and "0: bayes" in ax.get_xlabel()
            assert ax.get_title(loc="left").startswith(f"{env_id}: gap to bayes; bayes \u221211.66 dB")
            assert len(oracle_lines) == 1 and oracle_lines[0].get_xdata()[0] == pytest.approx(-0.48)
            assert "oracle \u22120.48" in texts and "0  bayes" in texts
            left, _ = ax.get_xlim()
            assert left < -0.48  # the oracle's line inside the panel
        else:
            assert "gap to the oracle" in ax.get_xlabel() and "0: the oracle" in ax.get_xlabel()
            assert oracle_lines == [] and "0  oracle" in texts
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "the oracle's gap to bayes (the random and irregular seas)" in legend
    figures.pyplot().close(fig)
    fig = chart_figure(_bayes_rows("ShipEstimate-v0"))  # no panel against bayes: no oracle line in the legend
    assert not any("bayes" in t.get_text() for t in fig.legends[0].get_texts())
    figures.pyplot().close(fig)


def test_seed_figures_legends_lie_outside_the_data(monkeypatch):
    """The trace and normalized-error figures put their legend below the axes, off the data."""
    from types import SimpleNamespace

    steps, saved = 40, {}

    def keep(fig, path, dpi=110):
        saved[path] = fig
        return path

    t = np.arange(steps) * 0.5
    trace = {"dt": 0.5, "horizon_steps": 4, "position": np.sin(t)[None], "measurement": np.sin(t)[None] + 0.1,
             "action": np.sin(t[4:] + 0.1)[None]}
    result = SimpleNamespace(trace=trace, entrant="e", env_id="ShipPredict-v0", position_mse_db=-1.0, episodes=1,
                             normalized_error=np.full(steps - 4, 0.1), normalized_rmse=np.full(steps - 4, 0.2))
    monkeypatch.setattr(figures, "_save", keep)
    figures.trace_figure(result, "Fig. 4", "trace")
    figures.normalized_error_figure({"a": result, "b": result}, "Fig. 7", "normalized")
    assert list(saved) == ["trace", "normalized"]
    for fig in saved.values():
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        (legend,) = fig.legends
        box = legend.get_window_extent(renderer)
        assert all(ax.get_legend() is None for ax in fig.axes)
        assert all(box.y1 <= ax.get_window_extent(renderer).y0 for ax in fig.axes)  # under every axes
        figures.pyplot().close(fig)


def test_chart_saves_a_png_even_with_hostile_labels(tmp_path):
    path = leaderboard_chart(synthetic_rows(), str(tmp_path / "chart.png"))
    with open(path, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    assert leaderboard_chart([], str(tmp_path / "empty.png"))


# -- the page ---------------------------------------------------------------------------------------

class _Tables(HTMLParser):
    """Rows per table (data-env-id) and every src/href of a page."""

    def __init__(self):
        super().__init__()
        self.rows, self.links, self._table, self._body = {}, [], None, False

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        for key in ("src", "href"):
            if attrs.get(key) is not None:
                self.links.append((tag, attrs[key]))
        if tag == "table" and "data-env-id" in attrs:
            self._table = attrs["data-env-id"]
            self.rows[self._table] = []
        elif tag == "tbody":
            self._body = True
        elif tag == "tr" and self._table and self._body:
            self.rows[self._table].append(attrs)

    def handle_endtag(self, tag):
        if tag == "tbody":
            self._body = False
        elif tag == "table":
            self._table = None


def _read(path) -> str:
    with open(path, encoding="utf-8") as f:
        return f.read()


META = {"command": "ship-gym leaderboard --quick --entrant '<b>x</b>'", "seed": 7, "episodes": 4, "seconds": 1.5}


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """A page with the chart and a figure in a subdirectory."""
    out = tmp_path_factory.mktemp("site")
    rows = synthetic_rows()
    chart_path = leaderboard_chart(rows, str(out / "leaderboard_mse.png"))
    os.makedirs(out / "more")
    small = leaderboard_chart([r for r in rows if r["env_id"] == "BuoyEstimate-v0"], str(out / "more" / "fig 1.png"))
    figures = {"chart": chart_path, "fig1": small}
    path = report.write_index(rows, str(out), META, figures)
    return out, path


def test_page_one_table_per_id_with_its_rows(site):
    out, path = site
    assert path == str(out / "index.html")
    parser = _Tables()
    parser.feed(_read(path))
    rows = synthetic_rows()
    assert list(parser.rows) == IDS
    for env_id, trs in parser.rows.items():
        assert len(trs) == sum(r["env_id"] == env_id for r in rows)
    classes = [tr.get("class") or "" for tr in parser.rows["ShipPredictIrregular-v0"]]
    assert classes[:2] == ["privileged", "privileged"] and "privileged" not in classes[2]
    assert "error" in (parser.rows["ShipEstimate-v0"][-1].get("class") or "")  # failed runs last


def test_page_escapes_labels_errors_and_meta(site):
    _, path = site
    page = _read(path)
    assert "<script>window.__pwned" not in page and "<img src=x" not in page and "<b>x</b>" not in page
    assert html.escape(EVIL) in page  # the label, "|" and all, in one cell
    assert html.escape("ValueError: <img src=x onerror=\"window.__pwned=2\"> & more") in page
    assert "&lt;b&gt;x&lt;/b&gt;" in page
    cell = re.search(r'<td class="err"[^>]*>(.*?)</td>', page).group(1)
    assert "secret line" not in cell  # one line of the error in the cell (the whole in its tooltip)
    assert page.count("<script>") == 1  # the page's own sorting script only


def test_page_intervals_values_and_links(site):
    _, path = site
    page = _read(path)
    assert "\u221212.30 \u00b1 0.10" in page and "+0.020 \u00b1 0.010" in page  # position MSE and gap with intervals
    assert "+0.011" in page and "\u221212.28" in page
    parser = _Tables()
    parser.feed(page)
    images = [v for tag, v in parser.links if tag == "img"]
    assert images == ["leaderboard_mse.png", "more/fig%201.png"]  # relative to the page
    for _, link in parser.links:
        assert not re.match(r"^(https?:)?//", link), link  # nothing from the network
    for name in ("python", "ship-gym", "numpy", "gymnasium", "torch", "stable-baselines3"):
        assert f"<th>{name}</th>" in page
    assert "1.5 s" in page and "4 episodes each" in page


def test_versions_read_without_importing_torch():
    code = ("import sys; from ship_gym.arena import report; v = report.versions(); "
            "assert set(v) == {'python', 'ship-gym', 'numpy', 'gymnasium', 'torch', 'stable-baselines3'}, v; "
            "assert 'torch' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_page_write_is_atomic(tmp_path, monkeypatch):
    page = tmp_path / "index.html"
    page.write_text("old page")
    import ship_gym.io

    def refuse(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(ship_gym.io.os, "replace", refuse)
    with pytest.raises(OSError, match="disk full"):
        report.write_index(synthetic_rows(), str(tmp_path), META, {})
    assert page.read_text() == "old page" and os.listdir(tmp_path) == ["index.html"]  # no temporary file left
    monkeypatch.undo()
    calls = []
    real = report.atomic_write
    monkeypatch.setattr(report, "atomic_write", lambda p, data: (calls.append(p), real(p, data)))
    assert report.write_index([], str(tmp_path)) == str(page)
    assert calls == [str(page)] and "No rows." in page.read_text()


def test_page_tolerates_extra_and_missing_fields(tmp_path):
    rows = [{"env_id": "ShipEstimate-v0", "entrant": "old", "position_mse_db": -3.0, "whatever": [1, 2], "tie": "yes"},
            {"env_id": "ShipEstimate-v0", "entrant": "ci", "position_mse_db": -4.0, "position_mse_db_ci": [None, 1]},
            {"env_id": "ShipEstimate-v0", "entrant": "null", "position_mse_db": None}]
    page = _read(report.write_index(rows, str(tmp_path), {"versions": {"python": "3.x"}, "extra": {"a": 1}}))
    assert "old" in page and "\u22124.00" in page and "<th>python</th><td>3.x</td>" in page
    assert page.index(">ci<") < page.index(">old<") < page.index(">null<")
    assert leaderboard_chart(rows, str(tmp_path / "chart.png"))


# -- a real browser ---------------------------------------------------------------------------------

PROBE = """<script>
window.__errors = [];
window.addEventListener("error", function (e) {
  window.__errors.push(String(e.message || (e.target && (e.target.currentSrc || e.target.src)) || "error"));
}, true);
window.addEventListener("load", function () { setTimeout(function () {
  var images = Array.prototype.slice.call(document.images);
  var out = {images: images.length, tables: {}, pwned: !!window.__pwned, errors: window.__errors,
             loaded: images.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length};
  document.querySelectorAll("table.sortable").forEach(function (t) { out.tables[t.getAttribute("data-env-id")] = t.tBodies[0].rows.length; });
  var table = document.querySelector("table.sortable");
  var col = Array.prototype.findIndex.call(table.tHead.rows[0].cells, function (th) { return th.textContent.indexOf("position MSE") === 0; });
  function order() { return Array.prototype.map.call(table.tBodies[0].rows, function (r) { return r.cells[col].getAttribute("data-sort"); }); }
  table.tHead.rows[0].cells[col].click(); out.ascending = order();
  table.tHead.rows[0].cells[col].click(); out.descending = order();
  table.tHead.rows[0].cells[0].click();
  var pre = document.createElement("pre"); pre.id = "probe"; pre.style.whiteSpace = "pre-wrap"; pre.textContent = JSON.stringify(out); document.body.appendChild(pre);
}, 0); });
</script>"""


def browse(page: str, work_dir: str, window: str = "1280,2400") -> tuple[dict, str]:
    """Load ``page`` from disk in headless Chromium with the probe above: what the page shows
    (images loaded, rows per table, sorting, script errors) and a screenshot of it."""
    if not os.path.exists(CHROMIUM):
        pytest.fail(f"{CHROMIUM} is missing: the page's browser test needs Debian's Chromium; "
                    "install it with `apt-get install -y chromium`", pytrace=False)
    with open(page, encoding="utf-8") as f:
        text = f.read()
    probed = os.path.join(os.path.dirname(page), "probe.html")  # beside the page: the same relative links
    with open(probed, "w", encoding="utf-8") as f:
        f.write(text.replace("<head>", "<head>" + PROBE, 1))
    shot = os.path.join(work_dir, "page.png")
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--hide-scrollbars",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={os.path.join(work_dir, 'chromium-profile')}"]
    try:
        done = subprocess.run([CHROMIUM, *flags, "--dump-dom", "--virtual-time-budget=5000",
                               f"--screenshot={shot}", f"--window-size={window}", "file://" + os.path.abspath(probed)],
                              check=False, capture_output=True, text=True, timeout=60)
    finally:
        os.unlink(probed)
    found = re.search(r'<pre id="probe"[^>]*>(.*?)</pre>', done.stdout, re.DOTALL)
    assert found, f"chromium (exit {done.returncode}) printed no probe:\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}"
    return json.loads(html.unescape(found.group(1))), shot


def test_page_in_headless_chromium(site, tmp_path):
    _, path = site
    seen, shot = browse(path, str(tmp_path))
    rows = synthetic_rows()
    assert seen["tables"] == {env_id: sum(r["env_id"] == env_id for r in rows) for env_id in IDS}
    assert seen["images"] == 2 and seen["loaded"] == 2, seen
    assert seen["errors"] == [] and seen["pwned"] is False
    ascending = [float(v) for v in seen["ascending"] if v]
    assert ascending == sorted(ascending) and seen["ascending"][-1] == ""  # the failed run (no value) last
    assert [v for v in seen["descending"] if v] == [v for v in reversed(seen["ascending"]) if v]
    assert seen["descending"][-1] == ""
    with open(shot, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
