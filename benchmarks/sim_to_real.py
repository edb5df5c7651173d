"""Sim-to-real: every entrant of the recorded ids, record by record, on the arena's evaluation episodes.

    python benchmarks/sim_to_real.py                 # 1 000 evaluation episodes per id
    python benchmarks/sim_to_real.py --episodes 200

The position MSE (dB, 95 % interval over episodes) of each entrant on all of an id's evaluation
episodes and on those of each record (Gullfaks C, Yura, WAT's sample sea), scored by
``ship_gym.arena.evaluate`` (the leaderboard's episodes: seed 10 000 000); each episode's record
is read from the same episodes' ``info["sea"]`` (``ship_gym.data.rollout``, the same seed and
batch). Entrants: the oracle (the known-input Kalman filter), ``bayes`` and the classical filters
(their sea model: the irregular sea's), the agents trained on the irregular sea (simulation)
and those trained on the recorded training windows.
"""

from __future__ import annotations

import argparse

import numpy as np

from ship_gym.threads import as_ship_gym_process
from ship_gym.arena.evaluation import EVAL_BATCH, evaluate
from ship_gym.arena.intervals import mse_db_interval
from ship_gym.data import rollout
from ship_gym.records import RECORDS
from ship_gym.registration import SIM_TO_REAL
from ship_gym.task import EVAL_SEED

CLASSICAL = ("kalman-matched", "bayes", "kalman-augmented", "lainiotis", "measurement")


def cell(x: np.ndarray) -> str:
    lo, hi = mse_db_interval(x)
    return f"{10 * np.log10(np.mean(x)):.2f} ± {(hi - lo) / 2:.2f}"


def table(env_id: str, episodes: int) -> str:
    sim = next(s for s, real in SIM_TO_REAL.items() if real == env_id)
    entrants = list(CLASSICAL) + [f"{arch}-{sim}" for arch in ("kalmannet", "gru")] + \
        [f"{arch}-{env_id}" for arch in ("kalmannet", "gru")]
    record = rollout(env_id, episodes, seed=EVAL_SEED, num_envs=min(episodes, EVAL_BATCH)).seas[:, 0].astype(int)
    counts = np.bincount(record, minlength=len(RECORDS))
    head = ["entrant", "trained on", f"all ({episodes})"] + [f"{r.name} ({c})" for r, c in zip(RECORDS, counts)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in entrants:
        x = np.asarray(evaluate(name, env_id, episodes=episodes, oracle=False).episode_position_mse)
        trained = "simulation" if name.endswith(sim) else "records" if name.endswith(env_id) else "-"
        cells = [cell(x)] + [cell(x[record == r]) if counts[r] > 1 else "-" for r in range(len(RECORDS))]
        lines.append(f"| {name} | {trained} | " + " | ".join(cells) + " |")
    return f"{env_id}: position MSE (dB)\n" + "\n".join(lines)


def main(argv=None) -> None:
    as_ship_gym_process()
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=1000, help="evaluation episodes per id (default 1000)")
    args = parser.parse_args(argv)
    if args.episodes < 2:
        parser.error("--episodes must be at least 2 (an interval needs two episodes)")
    for env_id in SIM_TO_REAL.values():
        print(table(env_id, args.episodes), end="\n\n")


if __name__ == "__main__":
    main()
