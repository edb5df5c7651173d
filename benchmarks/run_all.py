"""Every throughput row in one run, as one table: environments, random numbers, filters and the leaderboard.

    python benchmarks/run_all.py [--quick] [--page FILE]

Each row is a value against an anchor measured in the same run on this machine (ratio = value /
anchor value) and, where one exists, the target on that ratio:

* environments (``env_throughput.py``): steps/s of one env through ``gym.make`` against
  CartPole-v1's one env (target >= 1.0x), and env-steps/s of the native vector env at 4096
  sub-environments against CartPole-v1's native vector env at 4096, per CPU-second of the process
  (targets by sea: >= 0.9x paper, >= 0.8x random, >= 0.6x irregular); on the paper and the random sea the vector step part by part
  (ns per env-step against the whole step: the random numbers, the propagation, the episode start,
  the rest), and the CPU time of the process per env-step;
* random numbers (``random_numbers.py``): ns per normal of each way to draw the envs' normals
  against their own draws (float64 ziggurat on ``np_random``) timed beside it: the ones that keep
  the stream and the faster generators that would change it;
* filters (``filter_throughput.py``): filter-steps/s of kalman-matched over 4096 envs against a
  filterpy ``KalmanFilter`` loop on the same model and the same measurements (target >= 1000x), on
  the paper sea and, clairvoyant, on the per-episode models of the random and irregular seas; the
  estimates of both are compared (max abs difference). The Lainiotis bank against kalman-matched
  on the same episodes: the price of adaptivity, no target. On the irregular sea the clairvoyant
  step by part;
* evaluation (here): the CPU-seconds of ``ship-gym leaderboard`` run as a user runs it (a fresh
  process, start-up and figures included; the process and every child it waited for, its
  worker processes among them) against its own wall time: the ratio is the cores it kept busy.
  No target: a wall time on a shared machine is no target, and its CPU-seconds are compared
  between versions, run by run.

``--quick``: two ids, one repeat, shorter timings, the quick leaderboard only. ``--page FILE``
also writes the table as a Markdown page, and its rows as JSON beside it (``harness.write_page``):
the command, the machine, the versions of the libraries and a table per section. The scaling benchmark is ``scaling.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import ship_gym
from env_throughput import ENV_BREAKDOWN_IDS, ENV_TIMINGS, env_rows, paired_env_rates, vector_env_breakdown
from filter_throughput import filter_rows
from harness import (VECTOR_ENVS, BenchRow, add_page_option, check_page_option, format_table, markdown_table, page_header,
                     page_meta, rows_data, rows_from_data, write_page)
from random_numbers import random_number_rows
from ship_gym.arena.leaderboard import FULL_EPISODES, QUICK_EPISODES
from ship_gym.threads import as_ship_gym_process

def leaderboard_command(out_dir: str, quick: bool) -> list[str]:
    """``ship-gym leaderboard`` as a user runs it, in a fresh interpreter."""
    return [sys.executable, "-m", "ship_gym.cli", "leaderboard", *(["--quick"] if quick else []), "--no-progress",
            "--out", out_dir]


def time_command(argv: list[str]) -> tuple[float, float, subprocess.CompletedProcess]:
    """``(wall seconds, CPU-seconds, completed process)`` of a whole process, start-up included;
    the CPU-seconds are its own and those of every child it waited for (``RUSAGE_CHILDREN``)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    proc = subprocess.run(argv, check=False, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, proc


def command_row(label: str, wall: float, cpu: float, returncode: int = 0, detail: str = "") -> BenchRow:
    """A whole process's CPU-seconds against its wall time (the ratio: the cores it kept busy); no target."""
    measured = f"{label}, whole process, CPU-seconds" + (f" ({detail})" if detail else "")
    if returncode:
        measured += f", FAILED with exit status {returncode}"
    return BenchRow("evaluation", measured, "CPU-s", cpu, "its wall time (s)", wall, None)


def leaderboard_detail(out_dir: str, episodes: int) -> str:
    """``"65 runs x 20 episodes, 0 errors"`` from the leaderboard.json the run wrote."""
    try:
        with open(os.path.join(out_dir, "leaderboard.json")) as f:
            rows = json.load(f)["rows"]
    except (OSError, ValueError, KeyError):
        return f"{episodes} episodes per run, no leaderboard.json written"
    errors = sum(bool(r.get("error")) for r in rows)
    return f"{len(rows)} runs x {episodes} episodes, {errors} error{'' if errors == 1 else 's'}"


def leaderboard_time_rows(quick: bool = False) -> list[BenchRow]:
    """``ship-gym leaderboard --quick`` and, unless ``quick``, the full one: CPU-seconds and wall time."""
    runs = [("ship-gym leaderboard --quick", True, QUICK_EPISODES)]
    if not quick:
        runs.append(("ship-gym leaderboard", False, FULL_EPISODES))
    rows = []
    for label, q, episodes in runs:
        with tempfile.TemporaryDirectory(prefix="ship-gym-run-all-") as out_dir:
            wall, cpu, proc = time_command(leaderboard_command(out_dir, q))
            detail = leaderboard_detail(out_dir, episodes)
        if proc.returncode:
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or [""]
            detail += f"; {tail[0][:120]}"
        rows.append(command_row(label, wall, cpu, proc.returncode, detail))
    return rows


def table_title(quick: bool) -> str:
    return (f"benchmarks/run_all.py{' --quick' if quick else ''}: each row against an anchor measured in the same run "
            "on this machine; ratio = value / anchor value")


def rows_of_suite(quick: bool = False) -> list[BenchRow]:
    """Every row of the suite, measured in one run."""
    steps, vec_steps, repeats = (20_000, 100, 1) if quick else ENV_TIMINGS
    ids = ["ShipEstimate-v0", "ShipPredict-v0"] if quick else list(ship_gym.ENV_IDS)
    rows = env_rows(paired_env_rates(ids, steps, VECTOR_ENVS, vec_steps, repeats), VECTOR_ENVS)
    for env_id in ENV_BREAKDOWN_IDS[:1] if quick else ENV_BREAKDOWN_IDS:
        rows += vector_env_breakdown(env_id, VECTOR_ENVS, 1 if quick else 3)
    rows += random_number_rows(repeats=3 if quick else 7, rounds=1 if quick else 3)
    rows += filter_rows(quick=quick)
    rows += leaderboard_time_rows(quick=quick)
    return rows


def run_all(quick: bool = False) -> str:
    """Every row of the suite in one run, as one table."""
    return format_table(rows_of_suite(quick), table_title(quick))


def render_page(data: dict) -> str:
    """The page of a run's data (``{"meta": page_meta(...), "rows": rows_data(rows)}``): what wrote
    it, the machine, the versions, a table per section."""
    return page_header("Benchmarks", data["meta"], "Each row against an anchor measured in the same run on this "
                       "machine; ratio = value / anchor value. The machines are shared and noisy: the rows vary "
                       "from run to run.") + markdown_table(rows_from_data(data["rows"]))


def main(argv=None) -> int:
    as_ship_gym_process()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter timings")
    add_page_option(parser)
    args = parser.parse_args(argv)
    check_page_option(parser, args)
    rows = rows_of_suite(quick=args.quick)
    print(format_table(rows, table_title(args.quick)))
    if args.page is not None:
        data = {"meta": page_meta("run_all.py", argv), "rows": rows_data(rows)}
        write_page(args.page, render_page(data), data)
    return 0

if __name__ == "__main__":
    raise SystemExit(main())
