"""Filter throughput of the batched Kalman core against filterpy, and every baseline's MSE on every id.

    python benchmarks/filter_throughput.py            # 4096 envs, 1000 evaluation episodes per id
    python benchmarks/filter_throughput.py --quick    # 4096 envs, 100 episodes

Part 1 is the filters section of ``ship-gym bench``. kalman-matched, as the arena builds it, runs
over 4096 episodes of each id's native vector env (the evaluation seed, one 200-step episode
each): on ShipEstimate-v0 one shared model (the shared-gain path: one matmul for all means per
step), on ShipEstimateRandomSea-v0 and ShipEstimateIrregular-v0 clairvoyant, with each episode's
own model (8 and 26 states). Its anchor is a filterpy ``KalmanFilter`` loop (predict + update per
environment per step) on the same episodes' models (the vector env's ``lgm``) and the same
measurements, on the first 128 environments (32 with ``--quick``); the estimates of both are
compared (max abs difference). Target: >= 1000x the filterpy loop. The 24-hypothesis Lainiotis
bank is compared with kalman-matched on the same episodes (the cost of adaptivity, no target).

Part 2 is the MSE table (position, and velocity on Estimate ids, in dB) from
``ship_gym.arena.evaluation.evaluate`` on each id's native vector env.
"""

from __future__ import annotations

import argparse

import numpy as np

import ship_gym
from baselines import BASELINE_NAMES
from ship_gym.arena.bench import filter_figures, format_table
from ship_gym.arena.evaluation import evaluate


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
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="100 evaluation episodes per id, 32 filterpy envs")
    parser.add_argument("--envs", type=int, default=4096)
    parser.add_argument("--filterpy-envs", type=int, default=None, help="envs of the filterpy anchor (default 128, 32 --quick)")
    args = parser.parse_args()
    figures = filter_figures(quick=args.quick, n_envs=args.envs, n_filterpy=args.filterpy_envs)
    print(format_table(figures, "filter throughput; ratio = value / anchor value"))
    mse_table(100 if args.quick else 1000)


if __name__ == "__main__":
    main()
