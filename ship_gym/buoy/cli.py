"""``ship-gym buoy analyze``: the six-DOF buoy analysis from the command line.

    ship-gym buoy analyze --preset spar-10m --hs 2 --tp 8 --gamma 3.3 --out results/
    python -m ship_gym.buoy.cli analyze --body my_buoy.toml --spectrum-file measured.txt --units hz

prints the table of probable amplitudes and writes ``<out>/<name>_analysis.json``,
``<name>_rao.png`` and ``<name>_response_spectra.png`` (each written to a temporary file, then renamed).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

import numpy as np

from ship_gym.io import atomic_write, json_value


def add_buoy_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``buoy`` command (with its ``analyze`` subcommand) to an argparse subparsers object."""
    buoy = subparsers.add_parser("buoy", help="six-DOF buoy design and analysis")
    sub = buoy.add_subparsers(dest="buoy_command", required=True)
    p = sub.add_parser("analyze", help="RAOs, response spectra and probable amplitudes of a buoy in a sea state")
    body = p.add_mutually_exclusive_group(required=True)
    body.add_argument("--preset", help="spar-10m, spar-27m or toroid-2m")
    body.add_argument("--body", help="body description file (.toml or .json)")
    p.add_argument("--hs", type=float, help="significant wave height, m")
    p.add_argument("--tp", type=float, help="peak period, s")
    p.add_argument("--gamma", type=float, default=None, help="JONSWAP peak enhancement (omit or 1: Pierson-Moskowitz)")
    p.add_argument("--spectrum-file", help="measured spectrum: two columns, frequency and density")
    p.add_argument("--units", choices=("rad", "hz"), default="rad", help="spectrum file columns: omega [rad/s], S [m^2 s/rad] (rad) or f [Hz], S [m^2/Hz] (hz)")
    p.add_argument("--heading", type=float, default=0.0, help="direction the waves travel toward, deg from the buoy x axis")
    p.add_argument("--spread", type=float, default=None, help="cos-2s spreading exponent s (omit: long-crested)")
    p.add_argument("--duration", type=float, default=3.0, help="duration for the most probable maxima, hours")
    p.add_argument("--cutoff", type=float, default=None, help="high-frequency cutoff, rad/s (default 4 w_p)")
    p.add_argument("--frequencies", type=int, default=200, help="number of analysis frequencies")
    p.add_argument("--source", choices=("closed-form", "capytaine"), default="closed-form", help="hydrodynamic coefficients")
    p.add_argument("--out", default=".", help="output directory")
    p.add_argument("--no-plots", action="store_true", help="write the JSON only")
    p.set_defaults(func=run_analyze)
    return buoy


def write_plots(result, out_dir: str, stem: str) -> list[str]:
    """RAO and response-spectrum figures (matplotlib Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .geometry import DOF_NAMES

    def two_panels(values, rotation_scale, ylabels, xlabel, title, path, waves=None):
        """Translations on top, rotations (scaled to degrees) below; DOFs that never move are left out."""
        fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        if waves is not None:
            axes[0].plot(result.omega, waves, "k--", label="waves")
        for j, dof in enumerate(DOF_NAMES):
            v = values[:, j]
            if np.any(v > 0):
                axes[0 if j < 3 else 1].plot(result.omega, v if j < 3 else v * rotation_scale, label=dof)
        for ax, label in zip(axes, ylabels):
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            ax.legend()
        axes[1].set_xlabel(xlabel)
        axes[0].set_title(title)
        fig.tight_layout()
        atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=110))
        plt.close(fig)
        return path

    return [
        two_panels(np.abs(result.rao), math.degrees(1), ("translation RAO (m/m)", "rotation RAO (deg/m)"),
                   "wave frequency (rad/s)",
                   f"{result.body.name}: RAOs at heading {math.degrees(result.heading):.0f} deg ({result.source})",
                   os.path.join(out_dir, f"{stem}_rao.png")),
        two_panels(result.response_spectra, math.degrees(1) ** 2, ("S (m^2 s/rad)", "S (deg^2 s/rad)"), "frequency (rad/s)",
                   f"{result.body.name}: response spectra, {result.sea.get('description', '')}",
                   os.path.join(out_dir, f"{stem}_response_spectra.png"), waves=result.wave_spectrum),
    ]


def run_analyze(args) -> int:
    """Run ``buoy analyze``; bad input raises ``SystemExit`` with a one-line message."""
    from .analysis import analyze, load_spectrum_file
    from .geometry import load_body, preset

    try:
        body = preset(args.preset) if args.preset else load_body(args.body)
        spectrum = None
        if args.spectrum_file:
            if args.hs is not None or args.tp is not None:
                raise ValueError("give either --hs/--tp or --spectrum-file, not both")
            spectrum = load_spectrum_file(args.spectrum_file, args.units)
        elif args.hs is None or args.tp is None:
            raise ValueError("give --hs and --tp, or --spectrum-file")
        result = analyze(
            body,
            hs=args.hs,
            tp=args.tp,
            gamma=args.gamma,
            spectrum=spectrum,
            heading=math.radians(args.heading),
            spread=args.spread,
            duration=args.duration * 3600.0,
            n_frequencies=args.frequencies,
            cutoff=args.cutoff,
            source=args.source,
        )
    except (ValueError, ImportError) as exc:
        raise SystemExit(f"ship-gym buoy analyze: error: {exc}") from None
    print(result.table())
    print("natural periods (s): " + ", ".join(f"{k} {v:.3f}" if v else f"{k} -" for k, v in result.natural_periods.items()))
    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as exc:
        raise SystemExit(f"ship-gym buoy analyze: error: cannot create {args.out!r}: {exc.strerror}") from None
    stem = body.name.replace(os.sep, "_")
    path = os.path.join(args.out, f"{stem}_analysis.json")
    payload = json.dumps(json_value(result.to_dict()), indent=1, allow_nan=False).encode()
    atomic_write(path, payload)
    written = [path]
    if not args.no_plots:
        written += write_plots(result, args.out, stem)
    print("wrote " + ", ".join(written))
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ship_gym.buoy.cli", description="six-DOF buoy design and analysis")
    sub = parser.add_subparsers(dest="command", required=True)
    buoy = add_buoy_parser(sub)
    # allow both "python -m ship_gym.buoy.cli analyze ..." and "... buoy analyze ..."
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] != "buoy":
        argv = ["buoy"] + argv
    args = parser.parse_args(argv)
    del buoy
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
