"""Environment throughput against CartPole-v1 in the same run: the environments section of ``ship-gym bench``.

    python benchmarks/env_throughput.py [--steps 20000] [--num-envs 4096] [--vec-steps 200] [--repeats 7]
                                        [--ids ...] [--breakdown-ids ...]

Single env: steps/s through ``gym.make`` (all default wrappers), zero actions, reset on
truncation. Vector env: env-steps/s of the native vector env (``gym.make_vec``, the id's
``vector_entry_point``) at ``--num-envs`` sub-environments. Each figure is the best of
``--repeats`` timings, and so is its anchor, CartPole-v1 timed just before each of the id's timings
so that a load on the machine hits both alike. Each line of the table: the figure, its anchor
(CartPole-v1's one env, or its native vector env at the same size), the anchor's value, the ratio
and the target with whether it is met: one env >= 1.0x CartPole-v1's one env; vector env against
CartPole-v1's native vector env >= 1.5x on the paper sea, >= 1.0x on random seas, >= 0.5x on
irregular seas. Then the vector env's step on ``--breakdown-ids`` part by part (random numbers,
propagation, episode start, the rest; ns per env-step against the whole step, over a cycle of
whole episodes): where the time of a missed target goes.
"""

from __future__ import annotations

import argparse

import ship_gym
from ship_gym.arena.bench import (
    ENV_BREAKDOWN_IDS, ENV_TIMINGS, VECTOR_ENVS, env_figures, format_table, measure, vector_env_breakdown,
)
from ship_gym.threads import as_ship_gym_process


def main(argv=None) -> int:
    as_ship_gym_process()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    steps, vec_steps, repeats = ENV_TIMINGS
    parser.add_argument("--steps", type=int, default=steps, help="single-env steps per timing")
    parser.add_argument("--num-envs", type=int, default=VECTOR_ENVS)
    parser.add_argument("--vec-steps", type=int, default=vec_steps, help="vector steps per timing")
    parser.add_argument("--repeats", type=int, default=repeats)
    parser.add_argument("--ids", nargs="*", default=list(ship_gym.ENV_IDS))
    parser.add_argument("--breakdown-ids", nargs="*", default=list(ENV_BREAKDOWN_IDS),
                        help="ids whose vector env step is broken down by part (none: --breakdown-ids)")
    args = parser.parse_args(argv)
    best = measure(args.ids, args.steps, args.num_envs, args.vec_steps, args.repeats)
    figures = env_figures(best, args.num_envs)
    for env_id in args.breakdown_ids:
        figures += vector_env_breakdown(env_id, args.num_envs)
    print(format_table(figures, "environment throughput; ratio = value / anchor value"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
