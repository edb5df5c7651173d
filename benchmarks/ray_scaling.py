"""Ray against one process on this machine: a 10 000-episode leaderboard row and an 8-trial sweep.

    python benchmarks/ray_scaling.py [--episodes 10000] [--id ShipEstimateRandomSea-v0] [--entrant lainiotis]
                                     [--trials 8] [--iters 60] [--repeats 3] [--page FILE]

Needs the Ray extra (``pip install 'ship-gym[ray]'``). Every figure is a wall time against an anchor
measured in the same run, ratio = value / anchor (below 1: Ray is faster):

* leaderboard row: ``run_leaderboard`` of one entrant on one id (and the oracle run its gap needs)
  over ``--episodes`` episodes, ``backend="ray"`` against the local backend (the best of its
  timings); once with the local Ray started (and stopped) by the call, as ``ship-gym leaderboard
  --backend ray`` does, and on a Ray already running (best of ``--repeats``, interleaved with the
  local timings). Each run of more than 1 000 episodes is split into its batches of 1 000 (one
  task each); the tables are checked to be the local ones, timing columns aside.
* sweep: ``run_sweep`` of ``--trials`` trials (gru and kalmannet, two hidden sizes, training seeds:
  a grid, FIFO) on the local Ray, held-out scoring of every checkpoint included, against the same
  trainings (``agents.train``) and scorings (the sweep's ``evaluate_checkpoint``) one after another in
  this process. Each trial trains a fixed ``--iters`` batches (not a wall-time budget), so both do
  the same work.

``--page FILE`` also writes the table as a page, and its rows as JSON beside it.
"""

from __future__ import annotations

import argparse
import itertools
import logging
import math
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from harness import (BenchRow, add_page_option, check_page_option, format_table, markdown_table, page_header,  # noqa: E402
                     page_meta, rows_data, rows_from_data, write_page)
from ship_gym.arena.entrants import resolve_entrant  # noqa: E402
from ship_gym.arena.leaderboard import run_leaderboard  # noqa: E402
from ship_gym.arena.ray_backend import require_ray  # noqa: E402
from ship_gym.io import json_value  # noqa: E402
from ship_gym.task import EVAL_SEED  # noqa: E402
from ship_gym.threads import as_ship_gym_process  # noqa: E402

TIMING = ("seconds", "steps_per_second")
SWEEP_TRAIN = {"env_id": "ShipEstimate-v0", "train_episodes": 1024, "val_episodes": 128, "batch_size": 64,
               "eval_every": 10, "patience": 1000, "max_seconds": 3600.0}
SWEEP_EVAL_EPISODES = 100


def leaderboard_row(env_id: str, entrant: str, episodes: int, backend: str) -> tuple[float, list]:
    start = time.perf_counter()
    rows = run_leaderboard(ids=[env_id], entrants=[resolve_entrant(entrant)], episodes=episodes, seed=EVAL_SEED,
                           progress=False, log=lambda message: None, backend=backend)
    return time.perf_counter() - start, [json_value({k: v for k, v in r.items() if k not in TIMING}) for r in rows]


def sweep_grid(trials: int) -> dict:
    """A grid of ``trials`` points: arch x hidden x seed (the seeds as many as needed)."""
    seeds = max(1, -(-trials // 4))
    return {"arch": ["gru", "kalmannet"], "hidden": [16, 32], "seed": list(range(seeds))}


def sweep_toml(grid: dict, iters: int) -> str:
    fixed = {**SWEEP_TRAIN, "max_iters": iters}
    lines = ["[evaluation]", f"episodes = {SWEEP_EVAL_EPISODES}", "[train]"]
    lines += [f"{k} = {v!r}".replace("'", '"') for k, v in fixed.items()]
    lines += ["[grid]"] + [f"{k} = {v!r}".replace("'", '"') for k, v in grid.items()]
    return "\n".join(lines) + "\n"


def sweep_on_ray(grid: dict, iters: int) -> tuple[float, int]:
    from ship_gym.arena.sweep import run_sweep

    with tempfile.TemporaryDirectory(prefix="ship-gym-bench-sweep-") as tmp:
        config = os.path.join(tmp, "sweep.toml")
        Path(config).write_text(sweep_toml(grid, iters))
        start = time.perf_counter()
        outcome = run_sweep(config, os.path.join(tmp, "out"), progress=False)
        seconds = time.perf_counter() - start
    errors = sum(bool(r.get("error")) for r in outcome.rows)
    return seconds, errors


def sweep_in_one_process(grid: dict, iters: int) -> float:
    """The sweep's trainings and scorings, one after another here."""
    import agents
    from agents.config import TrainConfig
    from ship_gym.arena.sweep import evaluate_checkpoint

    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="ship-gym-bench-serial-") as tmp:
        for i, values in enumerate(itertools.product(*grid.values())):
            point = dict(zip(grid, values))
            stem = os.path.join(tmp, str(i), f"{point['arch']}-{SWEEP_TRAIN['env_id']}")
            agents.train(TrainConfig(**SWEEP_TRAIN, **point, max_iters=iters, progress=False, save=stem),
                         log=lambda *_: None)
            evaluate_checkpoint(os.path.basename(stem), Path(stem + ".pt").read_bytes(),
                                Path(stem + ".json").read_bytes(), SWEEP_EVAL_EPISODES, EVAL_SEED)
    return time.perf_counter() - start


def main(argv=None) -> int:
    as_ship_gym_process()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10_000)
    parser.add_argument("--id", default="ShipEstimateRandomSea-v0")
    parser.add_argument("--entrant", default="lainiotis")
    parser.add_argument("--trials", type=int, default=8, help="grid points of the sweep (rounded up to a multiple of 4)")
    parser.add_argument("--iters", type=int, default=60, help="training batches of each trial")
    parser.add_argument("--repeats", type=int, default=3, help="leaderboard-row timings, the best kept")
    add_page_option(parser)
    args = parser.parse_args(argv)
    check_page_option(parser, args)
    try:
        ray = require_ray("benchmarks/ray_scaling.py")
    except ImportError as exc:
        print(exc, file=sys.stderr)
        return 2
    cores = os.cpu_count()
    row = f"{args.id} {args.entrant}, {args.episodes:,} episodes"
    local_s, local_rows = leaderboard_row(args.id, args.entrant, args.episodes, "local")
    cold_s, cold_rows = leaderboard_row(args.id, args.entrant, args.episodes, "ray")  # starts and stops its Ray
    ray.init(num_cpus=cores, include_dashboard=False, logging_level=logging.WARNING)
    try:
        leaderboard_row(args.id, args.entrant, args.episodes, "ray")  # the workers' imports, once
        warm_s = math.inf
        for _ in range(args.repeats):  # interleaved, the best of each: a load on the machine hits both
            local_s = min(local_s, leaderboard_row(args.id, args.entrant, args.episodes, "local")[0])
            seconds, warm_rows = leaderboard_row(args.id, args.entrant, args.episodes, "ray")
            warm_s = min(warm_s, seconds)
        grid = sweep_grid(args.trials)
        trials = len(list(itertools.product(*grid.values())))
        sweep_s, sweep_errors = sweep_on_ray(grid, args.iters)
    finally:
        ray.shutdown()
    serial_s = sweep_in_one_process(grid, args.iters)
    same = local_rows == cold_rows == warm_rows and not any(r["error"] for r in local_rows)
    anchor = "local backend, same call"
    timings = [
        BenchRow("leaderboard row", f"{row}, ray backend, its local Ray started in the call", "s", cold_s, anchor, local_s),
        BenchRow("leaderboard row", f"{row}, ray backend on a running Ray", "s", warm_s, anchor, local_s),
        BenchRow("sweep", f"{trials} trials x {args.iters} batches on Ray Tune, held-out scoring included"
                 + (f", {sweep_errors} errors" if sweep_errors else ""), "s", sweep_s,
                 "the same trainings and scorings one after another in one process", serial_s),
    ]
    print(format_table(timings, f"Ray against one process on this machine ({cores} cores): wall times, "
                                "ratio = value / anchor (below 1: Ray is faster)"))
    print(same_line(same))
    if args.page is not None:
        data = {"meta": page_meta("ray_scaling.py", argv), "cores": cores, "rows": rows_data(timings), "same": same}
        write_page(args.page, render_page(data), data)
    return 0 if same and not sweep_errors else 1


def same_line(same: bool) -> str:
    return ("The leaderboard rows of the ray backend are identical to the local ones (timing aside), with no errors: "
            f"{'yes' if same else 'NO'}.")


def render_page(data: dict) -> str:
    """The page of a run's data: the wall times against their anchors, and whether the rows agree."""
    about = (f"Wall times on this machine ({data['cores']} cores), each against its anchor measured in the same "
             "run; ratio = value / anchor (below 1: Ray is faster). Wall times on a shared machine vary from run "
             "to run.")
    return (page_header("Ray against one process", data["meta"], about) + markdown_table(rows_from_data(data["rows"]))
            + "\n" + same_line(data["same"]) + "\n")


if __name__ == "__main__":
    raise SystemExit(main())
