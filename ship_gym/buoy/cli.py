"""``ship-gym buoy analyze``: the six-DOF buoy analysis from the command line.

    ship-gym buoy analyze --preset spar-10m --hs 2 --tp 8 --gamma 3.3 --out results/
    python -m ship_gym.buoy.cli analyze --body my_buoy.toml --spectrum-file measured.txt --units hz

prints the table of probable amplitudes and writes ``<out>/<name>_analysis.json``,
``<name>_rao.png`` and ``<name>_response_spectra.png`` (all rendered in memory first, then each
written to a temporary file and renamed). Bad input — anything outside the validity range of
:mod:`ship_gym.buoy.analysis` — prints one line ``ship-gym buoy analyze: error: ...`` and exits
with status 2 through either entry point, before anything is written.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

import numpy as np

from ship_gym.errors import UserInputError
from ship_gym.io import atomic_write, check_output_dir, json_value

# The validity range of ship_gym.buoy.analysis, written out for --help: importing the analysis (scipy)
# to build the parser would make every ``ship-gym --help`` slow. tests/test_buoy_cli.py checks these
# texts against the analysis's constants.
RANGE_HELP = {
    "hs": "0 < Hs <= 30, sea steepness 2 pi Hs / (g Tp^2) <= 1/15",
    "tp": "1 <= Tp <= 30",
    "gamma": "1 <= gamma <= 10",
    "heading": "|heading| <= 360",
    "spread": "0 < s <= 1000",
    "duration": "from the longest zero-crossing period T_z up to 1000 h",
    "cutoff": "the analysis frequencies 0.2 w_p .. cutoff must lie in [0.01, sqrt(2.5 g / R_eq)] rad/s "
              "(k R_eq <= 2.5, R_eq the radius of the largest immersed section)",
    "frequencies": "10 to 10000",
    "source": "whose domain is vertical cylinders (walls within 1 deg of vertical) and single toroids; "
              "another hull needs --source capytaine, or --source closed-form to accept the closed form with a warning",
}
HEADING_MAX_DEG = 360.0


def add_buoy_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``buoy`` command (with its ``analyze`` subcommand) to an argparse subparsers object."""
    buoy = subparsers.add_parser("buoy", help="six-DOF buoy design and analysis")
    sub = buoy.add_subparsers(dest="buoy_command", required=True)
    p = sub.add_parser(
        "analyze",
        help="RAOs, response spectra and probable amplitudes of a buoy in a sea state",
        description="RAOs, response spectra and probable amplitudes of a buoy in a sea state. Inputs outside "
        "the validity range (given with each option) are refused with a one-line error, exit status 2.",
    )
    body = p.add_mutually_exclusive_group(required=True)
    body.add_argument("--preset", help="spar-10m, spar-27m or toroid-2m")
    body.add_argument("--body", help="body description file (.toml or .json)")
    p.add_argument("--hs", type=float, help=f"significant wave height, m: {RANGE_HELP['hs']}")
    p.add_argument("--tp", type=float, help=f"peak period, s: {RANGE_HELP['tp']}")
    p.add_argument("--gamma", type=float, default=None,
                   help=f"JONSWAP peak enhancement, {RANGE_HELP['gamma']} (omit or 1: Pierson-Moskowitz)")
    p.add_argument("--spectrum-file", help="measured spectrum: two columns, frequency and density")
    p.add_argument("--units", choices=("rad", "hz"), default="rad", help="spectrum file columns: omega [rad/s], S [m^2 s/rad] (rad) or f [Hz], S [m^2/Hz] (hz)")
    p.add_argument("--heading", type=float, default=0.0,
                   help=f"direction the waves travel toward, deg from the buoy x axis, {RANGE_HELP['heading']}")
    p.add_argument("--spread", type=float, default=None, help=f"cos-2s spreading exponent, {RANGE_HELP['spread']} (omit: long-crested)")
    p.add_argument("--duration", type=float, default=3.0,
                   help=f"duration for the most probable maxima, hours: {RANGE_HELP['duration']}")
    p.add_argument("--cutoff", type=float, default=None, help=f"high-frequency cutoff, rad/s (default 4 w_p); {RANGE_HELP['cutoff']}")
    p.add_argument("--frequencies", type=int, default=200, help=f"number of analysis frequencies, {RANGE_HELP['frequencies']}")
    p.add_argument("--source", choices=("closed-form", "capytaine"), default=None,
                   help=f"hydrodynamic coefficients (default: the closed form, {RANGE_HELP['source']})")
    p.add_argument("--out", default=".", help="output directory")
    p.add_argument("--no-plots", action="store_true", help="write the JSON only")
    p.set_defaults(func=run_analyze)
    return buoy


def render_plots(result, stem: str) -> dict:
    """RAO and response-spectrum figures (matplotlib Agg) as ``{file name: PNG bytes}``."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .geometry import DOF_NAMES

    def two_panels(values, rotation_scale, ylabels, xlabel, title, waves=None):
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
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110)
        plt.close(fig)
        return buf.getvalue()

    return {
        f"{stem}_rao.png": two_panels(
            np.abs(result.rao), math.degrees(1), ("translation RAO (m/m)", "rotation RAO (deg/m)"), "wave frequency (rad/s)",
            f"{result.body.name}: RAOs at heading {math.degrees(result.heading):.0f} deg ({result.source})"),
        f"{stem}_response_spectra.png": two_panels(
            result.response_spectra, math.degrees(1) ** 2, ("S (m^2 s/rad)", "S (deg^2 s/rad)"), "frequency (rad/s)",
            f"{result.body.name}: response spectra, {result.sea.get('description', '')}", waves=result.wave_spectrum),
    }


def check_arguments(args) -> None:
    """The CLI's own sizes, named by their flags and in the CLI's units (hours, degrees); the
    analysis checks the sea state, frequencies and duration against the zero-crossing period."""
    from .analysis import DURATION_MAX, N_FREQUENCIES_RANGE

    lo, hi = N_FREQUENCIES_RANGE
    if not lo <= args.frequencies <= hi:
        raise UserInputError(f"--frequencies must lie in [{lo}, {hi}], got {args.frequencies}")
    if not 0 < args.duration <= DURATION_MAX / 3600:  # NaN fails too
        raise UserInputError(f"--duration must lie in (0, {DURATION_MAX / 3600:g}] hours, got {args.duration:g}")
    if not abs(args.heading) <= HEADING_MAX_DEG:
        raise UserInputError(f"--heading must lie in [-{HEADING_MAX_DEG:g}, {HEADING_MAX_DEG:g}] deg, got {args.heading:g}")


def run_analyze(args) -> int:
    """Run ``buoy analyze``; bad input raises ``SystemExit`` with a one-line message (a string code,
    which both :func:`main` and the ``ship-gym`` command turn into that line on stderr and exit 2)."""
    from .analysis import analyze, load_spectrum_file
    from .geometry import load_body, preset

    try:
        check_arguments(args)
        check_output_dir(args.out, "--out")  # before the analysis, not after it
        body = preset(args.preset) if args.preset else load_body(args.body)
        spectrum = None
        if args.spectrum_file:
            if args.hs is not None or args.tp is not None:
                raise UserInputError("give either --hs/--tp or --spectrum-file, not both")
            spectrum = load_spectrum_file(args.spectrum_file, args.units)
        elif args.hs is None or args.tp is None:
            raise UserInputError("give --hs and --tp, or --spectrum-file")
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
    except UserInputError as exc:  # bad input, a missing extra included; a bug stays a traceback
        raise SystemExit(f"ship-gym buoy analyze: error: {exc}") from None
    # everything is rendered before the first file is written: a failure leaves no partial set
    stem = body.name.replace(os.sep, "_")
    files = {f"{stem}_analysis.json": json.dumps(json_value(result.to_dict()), indent=1, allow_nan=False).encode()}
    if not args.no_plots:
        files.update(render_plots(result, stem))
    print(result.table())
    print("natural periods (s): " + ", ".join(f"{k} {v:.3f}" if v else f"{k} -" for k, v in result.natural_periods.items()))
    written = [os.path.join(args.out, name) for name in files]
    try:
        os.makedirs(args.out, exist_ok=True)
        for path, data in zip(written, files.values()):
            atomic_write(path, data)
    except OSError as exc:
        raise SystemExit(f"ship-gym buoy analyze: error: cannot write to {args.out!r}: {exc.strerror or exc}") from None
    print("wrote " + ", ".join(written))
    return 0


class _OneLineParser(argparse.ArgumentParser):
    """argparse whose usage errors are one line, ``prog: error: ...``, exit status 2 (as ``ship-gym``'s)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def main(argv=None) -> int:
    """``python -m ship_gym.buoy.cli``: the same parser and :func:`run_analyze` as ``ship-gym buoy``,
    and the same error handling as :func:`ship_gym.cli.main`: a one-line ``...: error: ...`` on
    stderr and status 2, for argparse's usage errors as for the analysis's."""
    parser = _OneLineParser(prog="python -m ship_gym.buoy.cli", description="six-DOF buoy design and analysis")
    sub = parser.add_subparsers(dest="command", required=True)
    add_buoy_parser(sub)
    # allow both "python -m ship_gym.buoy.cli analyze ..." and "... buoy analyze ..."
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] != "buoy":
        argv = ["buoy"] + argv
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except SystemExit as exc:
        if isinstance(exc.code, str):  # run_analyze's one-line error; without this Python would exit 1
            print(exc.code, file=sys.stderr)
            return 2
        raise


if __name__ == "__main__":
    sys.exit(main())
