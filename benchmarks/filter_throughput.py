"""Filter throughput of the batched Kalman core against filterpy, and every baseline's MSE on every id.

    python benchmarks/filter_throughput.py            # 4096 envs, 1000 evaluation episodes per id
    python benchmarks/filter_throughput.py --quick    # 4096 envs, 100 episodes

Part 1 runs kalman-matched (the shared-gain path: one matmul for all means per step) over 4096
environments of the paper-sea model for one 200-step episode, and a filterpy ``KalmanFilter`` loop
(predict + update per environment per step) on the same model and measurements for the first few
environments; filterpy's cost per env-step is extrapolated to the batch. Both runs see the same
measurements; the estimates are compared (max abs difference). Also timed: the clairvoyant path
(per-env F on a random sea) and the 24-hypothesis Lainiotis bank.

Part 2 is the MSE table (position, and velocity on Estimate ids, in dB) from
``ship_gym.arena.evaluation.evaluate`` on each id's native vector env.
"""

from __future__ import annotations

import argparse

import numpy as np

import ship_gym
from baselines import BASELINE_NAMES
from ship_gym.arena.bench import filter_throughput_report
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
    args = parser.parse_args()
    print(filter_throughput_report(quick=args.quick, n_envs=args.envs))
    mse_table(100 if args.quick else 1000)


if __name__ == "__main__":
    main()
