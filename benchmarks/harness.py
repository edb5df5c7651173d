"""What the benchmark scripts share: the table of rows, each against an anchor measured in the same run.

Every row of a table is one :class:`BenchRow`: what is measured (with its unit), its value, the
anchor it is compared with, the anchor's value measured in the same run, the ratio
value / anchor and, where one exists, the target on that ratio with whether it is met. The
machines are shared and noisy, so the rows are printed, never asserted in tests.

Imported by the scripts beside it (``python benchmarks/<script>.py`` puts this directory on the
path); not a part of the ``ship_gym`` package.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import ship_gym

ANCHOR_ID = "CartPole-v1"
"""The anchor of the environments' rows: Gymnasium's CartPole-v1, one env and its native vector env."""

VECTOR_ENVS = 4096
"""Sub-environments of the vector-env and filter rows."""

VECTOR_TARGETS = {"paper": 0.9, "random": 0.8, "irregular": 0.6}
"""Targets of the native vector env at :data:`VECTOR_ENVS` against CartPole-v1's, in env-steps
per CPU-second of the process, by sea kind: the more components a sea has, the more work an
env-step is."""


def vector_target(env_id: str) -> tuple[str, float] | None:
    """The target of ``env_id``'s native vector env at :data:`VECTOR_ENVS` (None: none)."""
    sea = ship_gym.registration.registered_sea(env_id)
    return None if sea not in VECTOR_TARGETS else (">=", VECTOR_TARGETS[sea])


@dataclass(frozen=True)
class BenchRow:
    """One row of a benchmark table. ``target`` is ``(">=" or "<=", bound)`` on the ratio, or None."""

    section: str
    measured: str
    unit: str
    value: float
    anchor: str
    anchor_value: float
    target: tuple[str, float] | None = None

    @property
    def ratio(self) -> float:
        return self.value / self.anchor_value if self.anchor_value > 0 else math.inf

    @property
    def met(self) -> bool | None:
        if self.target is None:
            return None
        op, bound = self.target
        return self.ratio >= bound if op == ">=" else self.ratio <= bound


def format_value(value: float, unit: str) -> str:
    if not math.isfinite(value):
        return str(value)
    if unit == "s" or abs(value) < 100:
        return f"{value:,.1f}"
    return f"{value:,.0f}"


def format_ratio(ratio: float) -> str:
    if not math.isfinite(ratio):
        return str(ratio)
    if ratio >= 100:
        return f"{ratio:,.0f}x"
    if ratio >= 10:
        return f"{ratio:.1f}x"
    return f"{ratio:.2f}x"


def format_target(row: BenchRow) -> tuple[str, str]:
    """``(target, result)`` cells: ``(">= 1.5x", "met")`` or ``"not met"``, ``("-", "-")`` without a target."""
    if row.target is None:
        return "-", "-"
    op, bound = row.target
    bound_text = f"{bound:.1f}x" if bound < 10 else f"{bound:.0f}x"
    return f"{op} {bound_text}", "met" if row.met else "not met"


COLUMNS = ("measured [unit]", "value", "anchor (measured in the same run)", "anchor value", "ratio", "target", "result")


def row_cells(row: BenchRow) -> tuple[str, ...]:
    target, result = format_target(row)
    return (f"{row.measured} [{row.unit}]", format_value(row.value, row.unit), row.anchor,
            format_value(row.anchor_value, row.unit), format_ratio(row.ratio), target, result)


def format_table(rows: list[BenchRow], title: str | None = None) -> str:
    """The rows as one aligned table, a section line wherever the section changes; ratio =
    value / anchor value."""
    cells = [row_cells(r) for r in rows]
    widths = [max([len(c)] + [len(r[i]) for r in cells]) for i, c in enumerate(COLUMNS)]
    right = {1, 3, 4}  # numbers

    def line(texts) -> str:
        return "  ".join(c.rjust(w) if i in right else c.ljust(w) for i, (c, w) in enumerate(zip(texts, widths))).rstrip()

    out = [title] if title else []
    out += [line(COLUMNS), line("-" * w for w in widths)]
    section = None
    for row, texts in zip(rows, cells):
        if row.section != section:
            section = row.section
            out.append(f"-- {section}")
        out.append(line(texts))
    return "\n".join(out)


def markdown_table(rows: list[BenchRow]) -> str:
    """The rows as Markdown: a ``## section`` heading and a table of :data:`COLUMNS` per section,
    the cells of :func:`format_table`."""
    right = {1, 3, 4}  # numbers
    rule = "|" + "|".join("---:" if i in right else "---" for i in range(len(COLUMNS))) + "|"
    out, section = [], None
    for row in rows:
        if row.section != section:
            section = row.section
            out += ["", f"## {section}", "", "| " + " | ".join(COLUMNS) + " |", rule]
        out.append("| " + " | ".join(c.replace("|", "\\|") for c in row_cells(row)) + " |")
    return "\n".join(out[1:]) + "\n"


def best_seconds(f, repeats: int) -> float:
    """The least wall time of ``repeats`` calls of ``f()`` (at least one)."""
    seconds = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        f()
        seconds.append(time.perf_counter() - t0)
    return min(seconds)


def timed_steps(venv, steps: int, warmup: int = 1) -> float:
    """CPU-seconds of the process (every thread) for ``steps`` zero-action steps of a reset vector
    env after ``warmup`` untimed ones: a rate per CPU-second, which another process's load on a
    shared machine does not change the way it changes wall time."""
    actions = np.zeros(venv.action_space.shape, dtype=venv.action_space.dtype)
    for _ in range(warmup):
        venv.step(actions)
    start = time.process_time()
    for _ in range(steps):
        venv.step(actions)
    return time.process_time() - start


PAGE_DIR = "docs/benchmarks"
"""Where the pages of the benchmark scripts go in the repository (the site's ``benchmarks`` section)."""


def add_page_option(parser) -> None:
    """``--page FILE``: also write the script's result as a Markdown page and its data beside it."""
    parser.add_argument("--page", metavar="FILE", default=None,
                        help=f"also write the result as a Markdown page (e.g. {PAGE_DIR}/NAME.md) and its "
                             "data as NAME.json beside it; atomically")


def page_data_path(page: str | os.PathLike) -> Path:
    """The JSON file beside a page: the page's path with the suffix ``.json``."""
    return Path(page).with_suffix(".json")


def page_problem(page: str) -> str | None:
    """Why ``page`` cannot be written (a directory, an empty name, a place that cannot be written),
    or None. Asked before the run, so that a long run never ends in an unwritable path."""
    from ship_gym.io import check_output_dir

    if not str(page).strip():
        return "--page '' names no file"
    if os.path.isdir(page) or str(page).endswith(("/", os.sep)):
        return f"--page {page} is a directory, not a file"
    for path in (Path(page), page_data_path(page)):
        if path.exists() and not path.is_file():
            return f"--page {page}: {path} is not a regular file"
    try:
        check_output_dir(os.path.dirname(os.path.abspath(page)), "--page")
    except ValueError as exc:
        return str(exc)
    return None


def check_page_option(parser, args) -> None:
    """``parser.error`` (one line, exit status 2) if ``args.page`` cannot be written; nothing is written."""
    if getattr(args, "page", None) is not None:
        problem = page_problem(args.page)
        if problem:
            parser.error(problem)


def page_meta(script: str, argv: list[str] | None = None) -> dict:
    """What a page's header says about its run: the command line as typed (``python
    benchmarks/SCRIPT`` and its arguments), the machine and the versions of the libraries."""
    import platform
    import shlex
    import sys

    from ship_gym.arena.report import versions
    from ship_gym.threads import usable_cpus

    words = list(sys.argv[1:] if argv is None else argv)
    return {"command": " ".join(["python", f"benchmarks/{script}", *map(shlex.quote, words)]),
            "machine": f"{platform.machine()}, {platform.system()}, {usable_cpus()} usable CPUs",
            "versions": versions()}


def page_header(title: str, meta: dict, about: str = "") -> str:
    """The top of a benchmark page: its title, the command that wrote it, the machine and the
    versions, from ``meta`` (:func:`page_meta`, as recorded in the page's data)."""
    libs = ", ".join(f"{name} {version}" for name, version in meta["versions"].items())
    intro = f"*Written by `{meta['command']}`; do not edit: run it again.*"
    if about:
        intro += " " + about
    return f"# {title}\n\n{intro}\n\nMachine: {meta['machine']}. Versions: {libs}.\n\n"


def write_page(page: str | os.PathLike, text: str, data: dict | None = None) -> None:
    """``text`` to ``page`` and, given ``data``, ``data`` as JSON beside it (:func:`page_data_path`),
    each atomically: the data first, so that a page is never newer than what it was rendered from;
    then says so on standard output."""
    import json

    from ship_gym.io import atomic_write

    if data is not None:
        atomic_write(page_data_path(page), json.dumps(data, indent=1, sort_keys=False) + "\n")
    atomic_write(page, text)
    print(f"wrote {page}")


def rows_data(rows: list[BenchRow]) -> list[dict]:
    """The rows as JSON-ready dicts (a page's data), read back by :func:`rows_from_data`."""
    import dataclasses

    return [dataclasses.asdict(row) for row in rows]


def rows_from_data(data: list[dict]) -> list[BenchRow]:
    """The :class:`BenchRow` of :func:`rows_data`'s dicts."""
    return [BenchRow(**{**d, "target": None if d.get("target") is None else tuple(d["target"])}) for d in data]
