"""Speed of the six-DOF buoy analysis: 200 frequencies with closed-form coefficients (target <= 50 ms),
and the Capytaine time for the same body when the ``bem`` extra is installed.

    python benchmarks/buoy_analysis.py [--preset spar-10m] [--no-bem]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

from ship_gym.threads import as_ship_gym_process
from ship_gym.buoy import analyze, preset
from ship_gym.buoy.analysis import motion_coefficients


def best_of(fn, repeat=20):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times), sorted(times)[len(times) // 2]


def main() -> None:
    as_ship_gym_process()
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--preset", default="spar-10m")
    p.add_argument("--no-bem", action="store_true")
    args = p.parse_args()
    body = preset(args.preset)
    run = lambda: analyze(body, hs=2.0, tp=8.0, gamma=3.3, n_frequencies=200)  # noqa: E731
    run()  # warm-up (imports, caches)
    best, median = best_of(run)
    print(f"{args.preset}: closed-form analysis, 200 frequencies: best {best * 1e3:.1f} ms, median {median * 1e3:.1f} ms (target <= 50 ms)")
    if args.no_bem:
        return
    try:
        import capytaine  # noqa: F401
    except ImportError:
        print("capytaine not installed (pip install 'ship-gym[bem]'): no BEM timing")
        return
    with tempfile.TemporaryDirectory() as cache:
        os.environ["SHIP_GYM_CACHE"] = cache  # a cold cache: time the solver, not the disk
        r = analyze(body, hs=2.0, tp=8.0, gamma=3.3, cutoff=1.0, n_frequencies=10)  # warm-up: Green function tables
        del r
        for n_bem in (40,):
            t = time.perf_counter()
            analyze(body, hs=2.0, tp=8.0, gamma=3.3, n_frequencies=200, source="capytaine", bem_frequencies=n_bem)
            cold = time.perf_counter() - t
            t = time.perf_counter()
            analyze(body, hs=2.0, tp=8.0, gamma=3.3, n_frequencies=200, source="capytaine", bem_frequencies=n_bem)
            warm = time.perf_counter() - t
            print(
                f"{args.preset}: Capytaine analysis, 200 frequencies interpolated from {n_bem} BEM frequencies: "
                f"{cold:.1f} s solving, {warm * 1e3:.0f} ms from the cache ({cold / best:.0f}x the closed form)"
            )
        t = time.perf_counter()
        motion_coefficients(body, run().omega, "capytaine", bem_frequencies=None)
        print(f"{args.preset}: Capytaine at all 200 analysis frequencies (+20 for the natural periods): {time.perf_counter() - t:.1f} s")


if __name__ == "__main__":
    main()
