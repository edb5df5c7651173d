"""Scaling of the native vector env: ``ship-gym bench --scaling`` with its sizes as options.

    python benchmarks/scaling.py [--quick] [--out results/scaling.png] [--repeats 2]
                                 [--num-envs 1 4 16 ... 65536] [--components 3 6 12 24 48]

Env-steps/s of the native vector env of the paper, random and irregular ids against ``num_envs``,
CartPole-v1's native vector env at the same ``num_envs`` measured alongside as the anchor; and of
a random-sea env (the random sea's draws, with N components instead of three) against the number of
components at 4096 sub-environments, with the dense per-env product ``x <- F x`` alone beside it.
Every timing is steady state: one chunk of warm-up steps, then at least 400 steps (two episode ends
among them), best of ``--repeats``. Memory per sub-environment: the bytes of the simulator's
buffers over ``num_envs``. Prints the table (each figure against its anchor), the log-log slopes
(0 flat, 1 linear, 2 quadratic) and a linear fit of the cost in the components, and writes the
figure of both sweeps.
"""

from __future__ import annotations

import argparse

from ship_gym.arena import scaling
from ship_gym.threads import as_ship_gym_process


def main(argv=None) -> int:
    as_ship_gym_process()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="up to 16,384 sub-environments, one repeat")
    parser.add_argument("--out", default=scaling.SCALING_PNG, help="the PNG (default %(default)s)")
    parser.add_argument("--repeats", type=int, default=None, help="timings per point, the best kept (default 2, quick 1)")
    parser.add_argument("--num-envs", type=int, nargs="+", default=None)
    parser.add_argument("--components", type=int, nargs="+", default=list(scaling.SCALING_COMPONENTS))
    args = parser.parse_args(argv)
    print(scaling.run_scaling(args.quick, args.out, args.repeats, args.num_envs, tuple(args.components)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
