"""Filter throughput of the batched Kalman core against filterpy, and every baseline's MSE on every id.

    python benchmarks/filter_throughput.py            # 4096 envs, 1000 evaluation episodes per id
    python benchmarks/filter_throughput.py --quick    # 4096 envs, 100 episodes
    python benchmarks/filter_throughput.py --quick --filters-only --against REV

Part 1 is the filters section of ``ship-gym bench``. kalman-matched, as the arena builds it, runs
over 4096 episodes of each id's native vector env (the evaluation seed, one 200-step episode
each): on ShipEstimate-v0 one shared model (the shared-gain path: one matmul for all means per
step), on ShipEstimateRandomSea-v0 and ShipEstimateIrregular-v0 clairvoyant, with each episode's
own sea (8 and 26 states: the ship filter with the waves' known forcing). Its anchor is a filterpy
``KalmanFilter`` loop (predict + update per environment per step) on the same episodes' models
(the vector env's ``lgm``, dense) and the same measurements, on the first 128 environments (32
with ``--quick``); the estimates of both are compared (max abs difference). Target: >= 1000x the
filterpy loop. The 24-hypothesis Lainiotis bank is compared with kalman-matched on the same
episodes (the cost of adaptivity, no target), and the clairvoyant step on the irregular sea is
broken down by part (ns per filter-step).

``--against REV`` also times the clairvoyant kalman-matched of ``baselines/estimators.py`` at the
git revision REV (read with ``git show``, run as a module of its own: e.g. a revision with the dense
per-episode F) on the same episodes, against today's (target on the irregular sea: >= 5x), and
compares their estimates.

Part 2 is the MSE table (position, and velocity on Estimate ids, in dB) from
``ship_gym.arena.evaluation.evaluate`` on each id's native vector env.
"""

from __future__ import annotations

import argparse
import subprocess
import types
from pathlib import Path

import numpy as np

import ship_gym
from baselines import BASELINE_NAMES, make_baseline
from baselines.filters import matched_design
from ship_gym.arena.bench import Figure, filter_figures, format_table, record_episodes, time_estimator
from ship_gym.arena.evaluation import evaluate
from ship_gym.model import LinearGaussianModel
from ship_gym.threads import as_ship_gym_process

AGAINST_IDS = ("ShipEstimateRandomSea-v0", "ShipEstimateIrregular-v0")


def estimators_at(rev: str) -> types.ModuleType:
    """``baselines/estimators.py`` at the git revision ``rev`` as a module of its own."""
    root = Path(__file__).resolve().parents[1]
    src = subprocess.run(["git", "show", f"{rev}:baselines/estimators.py"], cwd=root, capture_output=True,
                         text=True, check=True).stdout
    module = types.ModuleType(f"estimators_at_{rev}")
    exec(compile(src, f"{rev}:baselines/estimators.py", "exec"), module.__dict__)  # noqa: S102
    return module


def against_figures(rev: str, n_envs: int, repeats: int) -> list[Figure]:
    """Today's clairvoyant kalman-matched against the one of revision ``rev`` on the same episodes
    (timed in turns, best of ``repeats`` each), with the largest difference of their x(k|k)."""
    theirs_module = estimators_at(rev)
    figures = []
    for env_id in AGAINST_IDS:
        ep = record_episodes(env_id, n_envs)
        task = ep.task
        ours = make_baseline("kalman-matched", task)
        theirs = theirs_module.KalmanEstimator(
            "kalman-matched", LinearGaussianModel.stack([matched_design(task)]), horizon_steps=task.horizon_steps,
            env_id=env_id, privileged=True, sea_model=task.model)
        best_ours, best_theirs = np.inf, np.inf
        for _ in range(max(1, repeats)):
            best_ours = min(best_ours, time_estimator(ours, ep, 1, keep_means=False)[0])
            best_theirs = min(best_theirs, time_estimator(theirs, ep, 1, keep_means=False)[0])
        diff = float(np.max(np.abs(time_estimator(ours, ep, 1)[1] - time_estimator(theirs, ep, 1)[1])))
        steps = ep.n * ep.steps
        figures.append(Figure(
            "filters", f"kalman-matched, {env_id}, clairvoyant, {ep.n} envs x {ep.steps} steps", "filter-steps/s",
            steps / best_ours, f"the same filter at revision {rev}, same episodes; max |x - x_{rev}| {diff:.1e}",
            steps / best_theirs, (">=", 5.0) if "Irregular" in env_id else None))
    return figures


def mse_table(episodes: int) -> None:
    ids = ship_gym.ENV_IDS
    print(f"\nposition MSE in dB (velocity MSE in dB on Estimate ids), {episodes} episodes per id, "
          "ship_gym.arena.evaluation.evaluate, default seed")
    rows = {}
    for env_id in ids:
        for name in BASELINE_NAMES:
            res = evaluate(name, env_id, episodes=episodes, oracle=False)
            rows[(name, env_id)] = res
    print("| baseline | " + " | ".join(ids) + " |")
    print("| --- | " + " | ".join("---:" for _ in ids) + " |")
    for name in BASELINE_NAMES:
        cells = []
        for env_id in ids:
            res = rows[(name, env_id)]
            cell = f"{res.position_mse_db:.2f}"
            if np.isfinite(res.velocity_mse_db):
                cell += f" ({res.velocity_mse_db:.2f})"
            if res.privileged:
                cell += " *"
            cells.append(cell)
        print(f"| {name} | " + " | ".join(cells) + " |")
    print("\n* privileged: reads the episode's true sea (clairvoyant)")
    pm = {n: rows[(n, "ShipPredict-v0")].position_mse_db for n in BASELINE_NAMES}
    loss = pm["kalman-mismatched"] - pm["kalman-matched"]
    rec = (pm["kalman-mismatched"] - pm["lainiotis"]) / loss
    print(f"ShipPredict-v0: kalman-mismatched is {loss:.2f} dB worse than kalman-matched; "
          f"lainiotis recovers {100 * rec:.0f} % of it ({pm['lainiotis'] - pm['kalman-matched']:.2f} dB above matched)")


def main() -> None:
    as_ship_gym_process()
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="100 evaluation episodes per id, 32 filterpy envs")
    parser.add_argument("--envs", type=int, default=4096)
    parser.add_argument("--filterpy-envs", type=int, default=None, help="envs of the filterpy anchor (default 128, 32 --quick)")
    parser.add_argument("--against", metavar="REV", default=None,
                        help="also time the clairvoyant filter of baselines/estimators.py at this git revision")
    parser.add_argument("--filters-only", action="store_true", help="skip the MSE table")
    args = parser.parse_args()
    figures = filter_figures(quick=args.quick, n_envs=args.envs, n_filterpy=args.filterpy_envs)
    if args.against:
        figures += against_figures(args.against, args.envs, 3 if args.quick else 5)
    print(format_table(figures, "filter throughput; ratio = value / anchor value"))
    if not args.filters_only:
        mse_table(100 if args.quick else 1000)


if __name__ == "__main__":
    main()
