"""The documentation site: built with warnings as errors, its Python blocks run as doctests, and
every page opened in headless Chromium: internal links resolve (to a page and an anchor on it),
images load, and the environment pages list every registered id in Gymnasium's sections.

The build is one test, so that pytest-xdist never builds the site twice (on two workers) at once.
Slow: it imports and reads every module of the package for the API reference (about a minute).
The env pages' text, made without a build, is checked by a quick test beside it."""

from __future__ import annotations

import html
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from ship_gym.task import suite_ids

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
CHROMIUM = "/usr/bin/chromium"
SECTIONS = ("Description", "Action Space", "Observation Space", "Rewards", "Starting State", "Episode End",
            "Arguments", "Version History")



def generated_pages():
    """The site's extension that writes the env pages (docs/_ext/generated_pages.py)."""
    try:
        import sphinx  # noqa: F401
    except ImportError:
        pytest.fail("Sphinx is missing: the site's tests need the extra docs, pip install -e '.[docs]'", pytrace=False)
    sys.path.insert(0, str(DOCS / "_ext"))
    try:
        import generated_pages as module
    finally:
        sys.path.remove(str(DOCS / "_ext"))
    return module


def test_every_registered_id_has_its_page_in_gymnasiums_sections():
    from ship_gym.task import task_of

    pages = generated_pages()
    ids = list(suite_ids())
    for env_id in ids:
        text = pages.env_page(env_id, ids)
        assert re.findall(r"^# (.+)$", text, re.M) == [env_id]
        assert re.findall(r"^## (.+)$", text, re.M) == list(SECTIONS), env_id
        task = task_of(env_id)
        assert f"| Action space | {pages.space_text(task.action_space)} |" in text and f"| dt | {task.dt:g} s |" in text
        assert "\n " not in text.split("## Description")[0], f"{env_id}: its table is one line a row"
    forecast = pages.env_page("ShipForecast-v0", ids)
    assert "| Action space | `Box((2, 41), float32)`: row 0 in [-10000, 10000], row 1 in [-7, 4] |" in forecast
    assert "| Horizon | leads 0 .. 40 steps (0 .. 20 s) |" in forecast
    assert "| Action space | `Box(-10000.0, 10000.0, (2,), float32)` |" in pages.env_page("ShipEstimate-v0", ids)
    index = pages.index_page(ids)
    assert re.findall(r"^\| \[([^\]]+)\]\(\1\.md\)", index, re.M) == ids


def test_an_env_docstring_without_a_section_or_with_an_unknown_one_stops_the_build():
    from sphinx.errors import ExtensionError

    pages = generated_pages()
    good = "Summary.\n\n" + "\n\n".join(f"## {name}\ntext of {name}" for name in ("Description", "Spaces", "Rewards"))
    assert pages.docstring_sections(good, "x")["rewards"] == "text of Rewards"
    with pytest.raises(ExtensionError, match="'rules' is not one of"):
        pages.docstring_sections(good + "\n\n## Rules\nmore", "x")
    assert pages.split_spaces("Observation: a Box.\nAction: another.", "x") == ("Observation: a Box.", "Action: another.")
    with pytest.raises(ExtensionError, match="must have a line starting 'Observation'"):
        pages.split_spaces("Action: another.", "x")


def sphinx_build(builder: str, out: Path, doctrees: Path) -> subprocess.CompletedProcess:
    """``sphinx-build -W -b BUILDER docs OUT`` in a child process (the build imports every module)."""
    try:
        import sphinx  # noqa: F401
    except ImportError:
        pytest.fail("Sphinx is missing: the site's test needs the extra docs, pip install -e '.[docs]'", pytrace=False)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    return subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", builder, "-d",
                           str(doctrees), str(DOCS), str(out)], capture_output=True, text=True, env=env, timeout=900)


def build_site(work: Path) -> None:
    built = sphinx_build("html", work / "html", work / "doctrees")
    assert built.returncode == 0, f"sphinx-build -W -b html failed:\n{built.stdout[-3000:]}\n{built.stderr[-5000:]}"


def check_doctests(site: Path) -> None:
    done = sphinx_build("doctest", site / "doctest", site / "doctrees")  # the html build's doctrees: no reading
    report = (site / "doctest" / "output.txt").read_text() if (site / "doctest" / "output.txt").exists() else ""
    assert done.returncode == 0, f"sphinx-build -b doctest failed:\n{report[-5000:]}\n{done.stderr[-3000:]}"
    tests = re.search(r"^\s*(\d+) tests\s*$", report, re.M)
    assert tests and int(tests.group(1)) >= 20, report[-2000:]  # the pages' sessions ran, not none of them
    assert "0 failures in tests" in report


PROBE = """<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>probe</title></head><body>
<iframe id="frame" style="width:1200px;height:800px"></iframe>
<script>
var pages = %(pages)s, results = {}, i = 0, frame = document.getElementById("frame");
function base(url) { return url.split("#")[0].split("?")[0]; }
function collect() {
  var doc = frame.contentDocument, page = pages[i];
  var images = Array.prototype.slice.call(doc.images);
  results[page] = {
    url: base(frame.contentWindow.location.href),
    ids: Array.prototype.map.call(doc.querySelectorAll("[id]"), function (e) { return e.id; }),
    links: Array.prototype.map.call(doc.querySelectorAll("a[href]"), function (a) { return a.href; })
             .filter(function (h) { return h.indexOf("file:") === 0; }),
    images: images.map(function (im) { return im.currentSrc || im.src; }),
    broken: images.filter(function (im) { return !(im.complete && im.naturalWidth > 0); })
                  .map(function (im) { return im.currentSrc || im.src; }),
    h1: Array.prototype.map.call(doc.querySelectorAll("article h1"), function (h) { return h.textContent; }),
    h2: Array.prototype.map.call(doc.querySelectorAll("article h2"), function (h) { return h.textContent; }),
    text: doc.querySelector("article") ? doc.querySelector("article").textContent : ""
  };
  i += 1;
  if (i < pages.length) { frame.src = pages[i]; } else { finish(); }
}
function finish() {
  var byUrl = {}, missing = [], others = {};
  Object.keys(results).forEach(function (p) { byUrl[results[p].url] = results[p]; });
  var checked = 0, anchors = 0;
  Object.keys(results).forEach(function (p) {
    results[p].links.forEach(function (href) {
      checked += 1;
      var target = byUrl[base(href)], anchor = href.indexOf("#") >= 0 ? decodeURIComponent(href.split("#")[1]) : "";
      if (target) {
        if (anchor) { anchors += 1; }
        if (anchor && target.ids.indexOf(anchor) < 0) { missing.push(p + " -> " + href + " (no such anchor)"); }
      } else { others[base(href)] = p; }
    });
  });
  Object.keys(others).forEach(function (url) {  // a link to a file that is not a page: it must load
    var xhr = new XMLHttpRequest();
    try { xhr.open("GET", url, false); xhr.send(); if (!xhr.responseText) { missing.push(others[url] + " -> " + url + " (empty)"); } }
    catch (e) { missing.push(others[url] + " -> " + url + " (" + e + ")"); }
  });
  Object.keys(results).forEach(function (p) { delete results[p].ids; delete results[p].links; });
  var pre = document.createElement("pre"); pre.id = "probe";
  pre.textContent = JSON.stringify({pages: results, missing: missing, links: checked, anchors: anchors,
                                    files: Object.keys(others).length});
  document.body.appendChild(pre);
}
frame.addEventListener("load", function () { setTimeout(collect, 0); });
frame.src = pages[0];
</script></body></html>
"""


def browse(site: Path) -> dict:
    """Every page of the built site, loaded one after the other in an iframe of headless Chromium."""
    if not os.path.exists(CHROMIUM):
        pytest.fail(f"{CHROMIUM} is missing: the site's browser test needs Debian's Chromium; "
                    "install it with `apt-get install -y chromium`", pytrace=False)
    root = site / "html"
    pages = sorted(p.relative_to(root).as_posix() for p in root.rglob("*.html") if not p.name.startswith("_probe"))
    probe = root / "_probe.html"
    probe.write_text(PROBE % {"pages": json.dumps(pages)}, encoding="utf-8")
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--allow-file-access-from-files", "--disable-background-networking", "--disable-component-update",
             "--disable-sync", f"--user-data-dir={site / 'chromium-profile'}"]
    done = subprocess.run([CHROMIUM, *flags, "--dump-dom", "--virtual-time-budget=120000", probe.as_uri()],
                          check=False, capture_output=True, text=True, timeout=300)
    found = re.search(r'<pre id="probe"[^>]*>(.*?)</pre>', done.stdout, re.DOTALL)
    assert found, f"chromium (exit {done.returncode}) printed no probe:\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}"
    seen = json.loads(html.unescape(found.group(1)))
    assert sorted(seen["pages"]) == pages  # every page was loaded
    return seen


def check_links(browsed: dict) -> None:
    assert browsed["missing"] == []
    assert browsed["links"] > 1000 and browsed["anchors"] > 500, browsed  # the toctrees, the API's anchors
    titled = [p for p, page in browsed["pages"].items() if page["h1"]]
    assert len(titled) >= 20  # the pages have content (a title each), not blank frames


def check_images(browsed: dict) -> None:
    images = [src for page in browsed["pages"].values() for src in page["images"]]
    assert any("recurrent_ppo_curve" in src for src in images), "the agents page's figure is not on the site"
    assert {p: page["broken"] for p, page in browsed["pages"].items() if page["broken"]} == {}


def check_env_pages(browsed: dict) -> None:
    pages = browsed["pages"]
    ids = suite_ids()
    assert len(ids) >= 10
    listed = set(re.findall(r"\b[A-Z][A-Za-z]+-v\d+\b", pages["envs/index.html"]["text"]))
    assert listed == set(ids)
    for env_id in ids:
        page = pages[f"envs/{env_id}.html"]
        assert [h.rstrip("#¶ ") for h in page["h1"]] == [env_id]
        assert [h.rstrip("#¶ ") for h in page["h2"]] == list(SECTIONS), env_id


@pytest.mark.slow
def test_site_builds_runs_its_code_and_every_link_and_image_resolves_in_chromium(tmp_path):
    build_site(tmp_path)
    check_doctests(tmp_path)
    browsed = browse(tmp_path)
    check_links(browsed)
    check_images(browsed)
    check_env_pages(browsed)
