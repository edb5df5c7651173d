"""Speed of the six-DOF buoy analysis: 200 frequencies with closed-form coefficients (target <= 50 ms),
and the Capytaine time for the same body when the ``bem`` extra is installed.

    python benchmarks/buoy_analysis.py [--preset spar-10m] [--no-bem] [--page FILE]

``--page FILE`` also writes the timings and the three presets' analyses in the docs' sea
(:data:`DOC_SEA`) as a page, and their numbers as JSON beside it.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

from ship_gym.threads import as_ship_gym_process
from harness import add_page_option, check_page_option, page_header, page_meta, write_page
from ship_gym.buoy import analyze, preset
from ship_gym.buoy.geometry import PRESETS
from ship_gym.buoy.analysis import motion_coefficients


def best_of(fn, repeat=20):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times), sorted(times)[len(times) // 2]


DOC_SEA = {"hs": 2.0, "tp": 8.0, "gamma": 3.3, "spread": 10.0, "duration": 3 * 3600.0}
"""The sea of the docs' preset tables: JONSWAP Hs 2 m, Tp 8 s, gamma 3.3, cos-2s spreading s = 10
about heading 0, 3 h (``ship-gym buoy analyze --preset P --hs 2 --tp 8 --gamma 3.3 --spread 10``)."""


def preset_analysis(name: str) -> dict:
    """A preset's analysis in :data:`DOC_SEA` with closed-form coefficients, as ``ship-gym buoy
    analyze`` prints it: its table and its natural periods."""
    result = analyze(preset(name), **DOC_SEA)
    periods = ", ".join(f"{k} {v:.3f}" if v else f"{k} -" for k, v in result.natural_periods.items())
    return {"preset": name, "table": result.table(), "natural_periods": f"natural periods (s): {periods}"}


def timings(name: str, bem: bool) -> dict:
    """Seconds of the closed-form analysis over 200 frequencies (best and median of 20) and, with
    ``bem`` and Capytaine installed, of the Capytaine analysis: solving 40 BEM frequencies in a cold
    cache, reading them from the cache, and solving at all 200 analysis frequencies."""
    body = preset(name)
    run = lambda: analyze(body, hs=2.0, tp=8.0, gamma=3.3, n_frequencies=200)  # noqa: E731
    run()  # warm-up (imports, caches)
    best, median = best_of(run)
    out = {"preset": name, "closed_best": best, "closed_median": median, "bem": None}
    if not bem:
        return out
    try:
        import capytaine  # noqa: F401
    except ImportError:
        print("capytaine not installed (pip install 'ship-gym[bem]'): no BEM timing")
        return out
    with tempfile.TemporaryDirectory() as cache:
        os.environ["SHIP_GYM_CACHE"] = cache  # a cold cache: time the solver, not the disk
        analyze(body, hs=2.0, tp=8.0, gamma=3.3, cutoff=1.0, n_frequencies=10)  # warm-up: Green function tables
        t = time.perf_counter()
        analyze(body, hs=2.0, tp=8.0, gamma=3.3, n_frequencies=200, source="capytaine", bem_frequencies=40)
        cold = time.perf_counter() - t
        t = time.perf_counter()
        analyze(body, hs=2.0, tp=8.0, gamma=3.3, n_frequencies=200, source="capytaine", bem_frequencies=40)
        warm = time.perf_counter() - t
        t = time.perf_counter()
        motion_coefficients(body, run().omega, "capytaine", bem_frequencies=None)
        everywhere = time.perf_counter() - t
    out["bem"] = {"frequencies": 40, "cold": cold, "warm": warm, "all": everywhere}
    return out


def timing_lines(t: dict) -> list[str]:
    name, best = t["preset"], t["closed_best"]
    lines = [f"{name}: closed-form analysis, 200 frequencies: best {best * 1e3:.1f} ms, median "
             f"{t['closed_median'] * 1e3:.1f} ms (target <= 50 ms)"]
    if t["bem"]:
        b = t["bem"]
        lines += [f"{name}: Capytaine analysis, 200 frequencies interpolated from {b['frequencies']} BEM frequencies: "
                  f"{b['cold']:.1f} s solving, {b['warm'] * 1e3:.0f} ms from the cache ({b['cold'] / best:.0f}x the "
                  "closed form)",
                  f"{name}: Capytaine at all 200 analysis frequencies (+20 for the natural periods): {b['all']:.1f} s"]
    return lines


def render_page(data: dict) -> str:
    """The page of a run's data: the timings, then each preset's analysis in the docs' sea."""
    about = ("The time of one buoy's analysis, and the probable amplitudes of the three presets in one sea "
             "(JONSWAP Hs 2 m, Tp 8 s, gamma 3.3, cos-2s spreading s = 10 about heading 0, 3 h, closed-form "
             "coefficients), as `ship-gym buoy analyze --preset P --hs 2 --tp 8 --gamma 3.3 --spread 10` prints "
             "them. The timings vary with the machine's load; the tables do not.")
    parts = [page_header("Buoy analysis", data["meta"], about), "## Timing\n\n```\n",
             "\n".join(timing_lines(data["timing"])), "\n```\n"]
    for p in data["presets"]:
        parts.append(f"\n## {p['preset']}\n\n```\n{p['table']}\n{p['natural_periods']}\n```\n")
    return "".join(parts)


def main(argv=None) -> int:
    as_ship_gym_process()
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--preset", default="spar-10m", help="the preset timed")
    p.add_argument("--no-bem", action="store_true")
    add_page_option(p)
    args = p.parse_args(argv)
    check_page_option(p, args)
    try:
        preset(args.preset)
    except ValueError as exc:
        p.error(str(exc))
    data = {"meta": page_meta("buoy_analysis.py", argv), "timing": timings(args.preset, not args.no_bem),
            "presets": [preset_analysis(name) for name in PRESETS]}
    print("\n".join(timing_lines(data["timing"])))
    if args.page is not None:
        write_page(args.page, render_page(data), data)
    return 0

if __name__ == "__main__":
    raise SystemExit(main())
