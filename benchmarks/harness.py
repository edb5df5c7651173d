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
import time
from dataclasses import dataclass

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
