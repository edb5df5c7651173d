"""The per-step random numbers of the ship envs: ns per normal of each way to draw them, against the envs' own.

    python benchmarks/random_numbers.py [--normals 786432] [--repeats 7] [--rounds 3]

The envs draw every normal with ``Generator.standard_normal`` in float64 on their ``np_random``
(PCG64, ziggurat), a chunk's in one call into a kept buffer: ``make_vec(id, 1) == make(id)`` bit for
bit and every published number rest on that stream. Each other way is timed, then the envs' own
right after it, in every round, over ``--normals`` normals (by default one chunk refill of 4096
sub-environments): the same stream into new arrays or in smaller calls, and the faster generators,
which would each change every trajectory (float32 normals, child generators seeded from
``np_random``, Box-Muller on uniforms). The ratio is the option's ns per normal over the envs' own:
below 1 is faster. The random-numbers section of ``ship-gym bench``.
"""

from __future__ import annotations

import argparse

from ship_gym.arena.bench import RANDOM_NUMBERS, format_table, random_number_figures
from ship_gym.threads import as_ship_gym_process


def main(argv=None) -> int:
    as_ship_gym_process()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--normals", type=int, default=RANDOM_NUMBERS, help="normals per timing")
    parser.add_argument("--repeats", type=int, default=7, help="timings per round (the best is kept)")
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args(argv)
    if min(args.normals, args.repeats, args.rounds) < 1:
        parser.error("--normals, --repeats and --rounds must be positive")
    figures = random_number_figures(args.normals, args.repeats, args.rounds)
    print(format_table(figures, "random numbers; ratio = ns per normal / the envs' ns per normal"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
