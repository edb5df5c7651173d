"""The per-step random numbers of the ship envs: ns per normal of each way to draw them, against the envs' own.

    python benchmarks/random_numbers.py [--normals 786432] [--repeats 7] [--rounds 3]

The envs draw every normal with ``Generator.standard_normal`` in float64 on their ``np_random``
(PCG64, ziggurat), a chunk's in one call into a kept buffer: ``make_vec(id, 1) == make(id)`` bit for
bit and every published number rest on that stream. Each other way is timed, then the envs' own
right after it, in every round, over ``--normals`` normals (by default one chunk refill of 4096
sub-environments): the same stream into new arrays or in smaller calls, and the faster generators,
which would each change every trajectory (float32 normals, child generators seeded from
``np_random``, Box-Muller on uniforms). The ratio is the option's ns per normal over the envs' own:
below 1 is faster. The random-numbers section of ``run_all.py``.
"""

from __future__ import annotations

import argparse

import numpy as np

from harness import BenchRow, best_seconds, format_table
from ship_gym.threads import as_ship_gym_process

RANDOM_NUMBERS = 786_432
"""Normals per timing of :func:`random_number_rows`: one chunk refill of 4096 sub-environments
(3 normals per column, 64 columns)."""


def _box_muller(rng: np.random.Generator, dtype):
    """Normals from pairs of ``rng``'s uniforms (Box-Muller's basic, trigonometric form), ``dtype`` throughout."""
    def draw(out):
        half = out.size // 2
        u, v = rng.random(half, dtype=dtype), rng.random(half, dtype=dtype)
        r = np.sqrt(dtype(-2.0) * np.log1p(-u))
        t = dtype(2 * np.pi) * v
        np.multiply(r, np.cos(t), out=out[:half])
        np.multiply(r, np.sin(t), out=out[half:])
        return out
    return draw


def random_number_options(rng: np.random.Generator) -> list[tuple[str, type, object]]:
    """``(label, dtype, draw(out) -> normals)`` of the ways to draw a chunk's normals from ``rng``
    (an env's ``np_random``), into ``out`` where the way has one: the envs' own (the first), the
    same stream drawn otherwise, and the other generators, which would each change every trajectory."""
    kinds = (np.random.SFC64, np.random.PCG64DXSM, np.random.MT19937, np.random.Philox)
    # seeded from np_random's seed sequence: spawning draws nothing from its stream
    sfc, dxsm, mt, philox = (np.random.Generator(kind(seq)) for kind, seq in
                             zip(kinds, rng.bit_generator.seed_seq.spawn(len(kinds))))

    def calls_of(size):
        def draw(out):
            for i in range(0, out.size, size):
                rng.standard_normal(out=out[i:i + size])
            return out
        return draw

    return [
        ("float64 ziggurat on np_random into a kept buffer (the envs' draws)", np.float64, lambda out: rng.standard_normal(out=out)),
        ("float64 on np_random, into a new array (the same stream)", np.float64, lambda out: rng.standard_normal(out.size)),
        ("float64 on np_random, in calls of 4 096 (the same stream)", np.float64, calls_of(4096)),
        ("float64 on np_random, in calls of 262 144 (the same stream)", np.float64, calls_of(262_144)),
        ("float32 ziggurat on np_random (another stream)", np.float32, lambda out: rng.standard_normal(out=out, dtype=np.float32)),
        ("SFC64 child generator seeded from np_random (another stream)", np.float64, lambda out: sfc.standard_normal(out=out)),
        ("SFC64 child, float32 (another stream)", np.float32, lambda out: sfc.standard_normal(out=out, dtype=np.float32)),
        ("PCG64DXSM child (another stream)", np.float64, lambda out: dxsm.standard_normal(out=out)),
        ("MT19937 child (another stream)", np.float64, lambda out: mt.standard_normal(out=out)),
        ("Philox child (another stream)", np.float64, lambda out: philox.standard_normal(out=out)),
        ("Box-Muller on np_random's uniform doubles (another stream)", np.float64, _box_muller(rng, np.float64)),
        ("Box-Muller in float32 (another stream, 24-bit normals)", np.float32, _box_muller(rng, np.float32)),
        ("a uniform double on np_random, for scale (not a normal)", np.float64, lambda out: rng.random(out=out)),
    ]


def random_number_rows(n: int = RANDOM_NUMBERS, repeats: int = 7, rounds: int = 3) -> list[BenchRow]:
    """ns per normal of each of :func:`random_number_options`, against the envs' own draws timed
    right after it in every round (the ratio: below 1 is faster); each the best of ``rounds`` x
    ``repeats`` timings of ``n`` normals."""
    options = random_number_options(np.random.default_rng(0))
    buffers = {dtype: np.empty(n, dtype) for dtype in (np.float64, np.float32)}

    def seconds(draw, dtype) -> float:
        return best_seconds(lambda: draw(buffers[dtype]), repeats)

    (_, own_dtype, own), rest = options[0], options[1:]
    best = {}
    for _ in range(max(1, rounds)):
        for label, dtype, draw in rest:
            pair = (seconds(draw, dtype), seconds(own, own_dtype))
            best[label] = tuple(map(min, best.get(label, pair), pair))
    scale = 1e9 / n
    return [BenchRow("random numbers", label, "ns/normal", value * scale, options[0][0] + ", timed beside it",
                     anchor * scale) for label, (value, anchor) in best.items()]


def main(argv=None) -> int:
    as_ship_gym_process()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--normals", type=int, default=RANDOM_NUMBERS, help="normals per timing")
    parser.add_argument("--repeats", type=int, default=7, help="timings per round (the best is kept)")
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args(argv)
    if min(args.normals, args.repeats, args.rounds) < 1:
        parser.error("--normals, --repeats and --rounds must be positive")
    rows = random_number_rows(args.normals, args.repeats, args.rounds)
    print(format_table(rows, "random numbers; ratio = ns per normal / the envs' ns per normal"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
