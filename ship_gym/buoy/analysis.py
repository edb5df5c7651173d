"""Frequency-domain analysis: RAOs, response spectra, spectral moments and probable amplitudes.

Equations of motion about the CG, per frequency (``x = Re{xi e^{i w t}}``, per metre of wave
amplitude, waves travelling toward +x):

    [-w^2 (M + A(w)) + i w (B(w) + B_v) + C] xi(w) = X(w) + B_v U(w)

solved as one 6x6 system (surge-pitch coupled, heave alone, yaw unforced). ``B_v U`` is the fluid
part of the surge/sway viscous damping, which acts on the velocity relative to the water
(``U = (U_1, 0, ..., 0)``, the mean particle velocity over the immersed volume:
:func:`ship_gym.buoy.hydrodynamics.viscous_excitation`). Long-wave limits (``w -> 0``, with
``k = w^2 / g``): surge ``-> -i`` (the particle displacement), heave ``-> 1``, pitch ``-> i k``
(the surface normal: pitch ``= -d eta / dx``). For waves travelling
toward heading ``beta`` (from +x toward +y), axial symmetry turns the in-line response
``(xi_1, xi_3, xi_5)`` into

    surge = xi_1 cos(beta), sway = xi_1 sin(beta), heave = xi_3,
    roll = -xi_5 sin(beta), pitch = xi_5 cos(beta), yaw = 0

(a body of revolution feels no first-order yaw moment). A short-crested sea
``S(w, theta) = S(w) D(theta - beta)`` with the cos-2s spreading
``D(theta) = Gamma(s+1) / (2 sqrt(pi) Gamma(s+1/2)) cos^{2s}(theta/2)`` gives the response spectra::

    S_j(w) = |xi_j^inline(w)|^2 S(w) E_j,  E = (<cos^2>, <sin^2>, 1, <sin^2>, <cos^2>, 0)

with ``<.>`` the average over D. Moments ``m_n = int w^n S_j dw`` (trapezoidal rule on the grid).
For a Rayleigh-distributed amplitude of a quantity whose spectrum has moment ``m`` (``m_0`` for
the displacement/angle, ``m_2`` for velocity/rate, ``m_4`` acceleration, ``m_6`` jerk):

    RMS = sqrt(m),  significant = 2 sqrt(m),  mean of highest tenth = 2.55 sqrt(m),
    most probable maximum in a duration D = sqrt(2 m ln N),  N = D / T_z,  T_z = 2 pi sqrt(m / m')

where ``m'`` is the next even moment (``m_2`` for displacement, ... ``m_8`` for jerk).

**High-frequency cutoff.** The grid runs from ``0.2 w_p`` to the cutoff ``w_c``, by default
``w_c = 4 w_p`` (``w_p`` the spectral peak; for a spectrum file ``min(4 w_p, largest file
frequency)``). Beyond ``4 w_p`` a Pierson-Moskowitz tail holds 0.5 % of ``m_0``, but a wave
follower's ``m_4`` grows with ``ln w_c`` and its ``m_6`` with ``w_c^2``, so the jerk (and
acceleration) figures are only meaningful with the cutoff they were computed at, which every
result states. Give ``cutoff`` to match the bandwidth of the sensor or the requirement.

**Validity range** (:func:`analyze` refuses anything outside it with a ``ValueError`` naming the
input and the range, before any coefficient is computed):

* ``0 < Hs <= 30 m`` and the sea steepness ``2 pi Hs / (g Tp^2) <= 1/15`` (steeper seas break:
  DNV-RP-C205 3.5.5.4); ``1 s <= Tp <= 30 s``; JONSWAP ``1 <= gamma <= 10``;
* analysis frequencies ``0.01 rad/s <= w <= w_max = sqrt(2.5 g / R_eq)``, i.e. ``k R_eq <= 2.5``,
  the range the closed form's heave added mass was fitted over (``R_eq`` the radius of the largest
  immersed section); the Capytaine source is held to the same range, over which its default panel
  size (``<= R/5``) puts at least 12 panels in a wavelength ``2 pi / k >= 2.5 R_eq``;
* ``10 <= n_frequencies <= 10 000``; cos-2s exponent ``0 < s <= 1000`` (the 721-point direction
  grid resolves the spreading's width ``~ 2 / sqrt(s)`` up to there); ``|heading| <= 2 pi``;
* ``T_z <= duration <= 1000 h``: the most probable maximum ``sqrt(2 m ln N)`` needs ``N >= 1``
  zero crossings, so the duration may not be shorter than the longest zero-crossing period ``T_z``
  of the analysed quantities (a stationary sea state lasts hours, hence the upper bound);
* the hull inside the closed form's domain (:func:`ship_gym.buoy.hydrodynamics.closed_form_domain`:
  vertical cylinders, walls within 1 deg of vertical, and single toroids) when no ``source`` is
  given. Outside it the default is refused, naming the Capytaine source; an explicit
  ``source="closed-form"`` runs and carries the reason in ``warnings`` (the table's first line,
  the JSON's ``"warnings"``).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np
from scipy.special import gammaln

from ..waves import GRAVITY, jonswap
from .geometry import DOF_NAMES, Body
from .hydrodynamics import (
    FIT_KR_MAX,
    HydroCoefficients,
    closed_form,
    closed_form_domain,
    closed_form_max_frequency,
    coefficients,
    natural_frequencies,
    viscous_damping_matrix,
    viscous_excitation,
)
from .hydrostatics import hydrostatics

from ship_gym.errors import UserInputError

N_FREQUENCIES = 200
CUTOFF_FACTOR = 4.0
LOW_FACTOR = 0.2
DEFAULT_DURATION = 3 * 3600.0
HIGHEST_TENTH = 2.55
BROAD_GRID = np.linspace(0.05, 8.0, 400)
"""Frequencies (rad/s) on which natural frequencies and viscous damping are found, whatever the analysis grid."""

# validity range of an analysis (module docstring)
HS_MAX = 30.0  # m
STEEPNESS_MAX = 1 / 15  # 2 pi Hs / (g Tp^2)
TP_RANGE = (1.0, 30.0)  # s
OMEGA_MIN = 0.01  # rad/s; the upper end is the body's closed_form_max_frequency
N_FREQUENCIES_RANGE = (10, 10_000)
SPREAD_MAX = 1000.0
DURATION_MAX = 1000 * 3600.0  # s
HEADING_MAX = 2 * math.pi  # rad

QUANTITIES = {
    "translation": (("displacement", "m"), ("velocity", "m/s"), ("acceleration", "m/s^2"), ("jerk", "m/s^3")),
    "rotation": (("angle", "deg"), ("rate", "deg/s"), ("acceleration", "deg/s^2")),
}
"""The quantities of a translation and of a rotation, each with the unit of its amplitudes."""


def spreading_norm(s: float) -> float:
    """``Gamma(s+1) / (2 sqrt(pi) Gamma(s+1/2))``: the factor that makes the cos-2s spreading a
    density on ``(-pi, pi]``."""
    return math.exp(gammaln(s + 1) - gammaln(s + 0.5)) / (2 * math.sqrt(math.pi))


def spreading_function(theta, s: float, normalised: bool = True):
    """The cos-2s spreading ``D(theta) = spreading_norm(s) cos^{2s}(theta / 2)`` (module docstring);
    ``normalised=False`` leaves out the constant (for samplers that normalise their own CDF)."""
    shape = np.cos(np.asarray(theta) / 2) ** (2 * s)
    return spreading_norm(s) * shape if normalised else shape


def spreading_factors(heading: float, spread: float | None, n: int = 721) -> tuple[float, float]:
    """``(<cos^2 theta>, <sin^2 theta>)`` over the cos-2s spreading about ``heading`` (rad).

    ``spread=None`` is a long-crested sea: ``(cos^2 beta, sin^2 beta)``.
    """
    if spread is None:
        return math.cos(heading) ** 2, math.sin(heading) ** 2
    s = float(spread)
    if not (math.isfinite(s) and 0 < s <= SPREAD_MAX):
        raise UserInputError(f"cos-2s spreading exponent s must lie in (0, {SPREAD_MAX:g}], got {spread!r}")
    theta = np.linspace(-np.pi, np.pi, n)
    d = spreading_function(theta, s)
    c2 = float(np.trapezoid(d * np.cos(theta + heading) ** 2, theta))
    s2 = float(np.trapezoid(d * np.sin(theta + heading) ** 2, theta))
    tot = c2 + s2
    return c2 / tot, s2 / tot


def load_spectrum_file(path: str, units: str = "rad") -> tuple[np.ndarray, np.ndarray]:
    """Read a measured spectrum: two columns, frequency and spectral density (``#`` comments, commas ok).

    ``units="rad"``: omega (rad/s) and S(omega) (m^2 s/rad); ``units="hz"``: f (Hz) and S(f) (m^2/Hz),
    converted by ``omega = 2 pi f``, ``S(omega) = S(f) / (2 pi)``. Frequencies must be strictly
    increasing and positive, densities finite and non-negative, with some energy.
    """
    if units not in ("rad", "hz"):
        raise UserInputError(f"spectrum units must be 'rad' or 'hz', got {units!r}")
    try:
        with open(path, encoding="utf-8") as fh:
            lines = fh.read().splitlines()
    except OSError as exc:
        raise UserInputError(f"cannot read spectrum file {path!r}: {exc.strerror}") from None
    rows = []
    for i, line in enumerate(lines, 1):
        line = line.split("#", 1)[0].replace(",", " ").strip()
        if not line:
            continue
        fields = line.split()
        if len(fields) < 2:
            raise UserInputError(f"spectrum file {path!r} line {i}: expected two columns (frequency, density)")
        try:
            rows.append((float(fields[0]), float(fields[1])))
        except ValueError:
            raise UserInputError(f"spectrum file {path!r} line {i}: not a number: {line!r}") from None
    if not rows:
        raise UserInputError(f"spectrum file {path!r} is empty")
    data = np.array(rows)
    f, s = data[:, 0], data[:, 1]
    return check_spectrum(f * 2 * np.pi if units == "hz" else f, s / (2 * np.pi) if units == "hz" else s, str(path))


def check_spectrum(omega, spectrum, what: str = "spectrum") -> tuple[np.ndarray, np.ndarray]:
    """Validate a tabulated spectrum (see :func:`load_spectrum_file`)."""
    w = np.asarray(omega, dtype=float)
    s = np.asarray(spectrum, dtype=float)
    if w.ndim != 1 or w.shape != s.shape:
        raise UserInputError(f"{what}: frequency and density must be 1-D arrays of the same length")
    if len(w) < 3:
        raise UserInputError(f"{what}: needs at least 3 frequencies, got {len(w)}")
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(s))):
        raise UserInputError(f"{what}: contains NaN or infinite values")
    if np.any(np.diff(w) <= 0):
        i = int(np.nonzero(np.diff(w) <= 0)[0][0])
        raise UserInputError(f"{what}: frequencies are not strictly increasing (row {i + 2}: {w[i + 1]} after {w[i]})")
    if w[0] <= 0:
        raise UserInputError(f"{what}: frequencies must be positive")
    if np.any(s < 0):
        raise UserInputError(f"{what}: negative spectral density")
    if not np.any(s > 0):
        raise UserInputError(f"{what}: all densities are zero")
    return w, s


def zero_crossing_period(m, m_next):
    """``T_z = 2 pi sqrt(m / m_next)`` (batched), nan where either moment is not positive (a DOF that never moves)."""
    m, m_next = np.asarray(m, dtype=float), np.asarray(m_next, dtype=float)
    moving = (m > 0) & (m_next > 0)
    return np.where(moving, 2 * np.pi * np.sqrt(np.where(moving, m, 1.0) / np.where(moving, m_next, 1.0)), np.nan)


def probable_amplitudes(m: float, m_next: float, duration: float = DEFAULT_DURATION) -> dict:
    """Rayleigh amplitude statistics of a process with moment ``m`` and next even moment ``m_next``.

    Raises ``ValueError`` when ``duration < T_z``: fewer than one zero crossing has no most
    probable maximum (``ln N < 0``), and clamping it to 0 would report a maximum below the RMS.
    """
    rms = math.sqrt(max(m, 0.0))
    tz = float(zero_crossing_period(m, m_next))
    if math.isfinite(tz):
        if not duration >= tz:
            raise UserInputError(f"duration {duration:.4g} s is shorter than the zero-crossing period T_z = {tz:.4g} s")
        mpm = math.sqrt(2 * m * math.log(duration / tz))
    else:
        mpm = 0.0
    return {"rms": rms, "significant": 2 * rms, "highest_tenth": HIGHEST_TENTH * rms, "most_probable_max": mpm, "tz": tz}


def solve_raos(body: Body, coeffs: HydroCoefficients, bv: np.ndarray, g: float = GRAVITY) -> np.ndarray:
    """In-line 6-DOF RAOs ``(n, 6)`` complex (heading 0): the 6x6 solve of the module docstring,
    with the relative-velocity viscous damping's fluid part ``B_v U`` on the right-hand side."""
    w = coeffs.omega[:, None, None]
    hs = hydrostatics(body, g)
    Z = -(w**2) * (body.mass_matrix() + coeffs.added_mass) + 1j * w * (coeffs.radiation_damping + bv) + hs.stiffness
    X = coeffs.excitation + viscous_excitation(body, coeffs.omega, bv, g)
    return np.linalg.solve(Z, X[:, :, None])[:, :, 0]


def directional_raos(inline: np.ndarray, heading) -> np.ndarray:
    """6-DOF complex responses for waves toward ``heading`` (rad) from the in-line ones (module
    docstring): ``inline (..., 6)`` with ``heading`` a number or an array broadcasting against
    ``inline[..., 0]`` (one direction per frequency or wave component)."""
    inline = np.asarray(inline)
    c, s = np.cos(heading), np.sin(heading)
    out = np.zeros(np.broadcast_shapes(inline.shape[:-1], np.shape(heading)) + (6,), dtype=complex)
    out[..., 0] = inline[..., 0] * c
    out[..., 1] = inline[..., 0] * s
    out[..., 2] = inline[..., 2]
    out[..., 3] = -inline[..., 4] * s
    out[..., 4] = inline[..., 4] * c
    return out


INLINE_SOURCE = np.array([0, 0, 2, 4, 4, 5])
"""The in-line RAO each DOF's response spectrum comes from: sway and roll respond like surge and
pitch turned by the wave direction (axial symmetry)."""


def response_spectra(inline: np.ndarray, wave_spectrum: np.ndarray, c2: float, s2: float) -> np.ndarray:
    """``S_j(w) = |xi_j^inline(w)|^2 S(w) E_j`` ``(n, 6)`` from the in-line RAOs ``(n, 6)``, the wave
    spectrum ``(n,)`` and the direction averages ``c2 = <cos^2>``, ``s2 = <sin^2>`` (module docstring)."""
    factors = np.array([c2, s2, 1.0, s2, c2, 0.0])  # E
    return np.abs(inline[:, INLINE_SOURCE]) ** 2 * wave_spectrum[:, None] * factors[None, :]


def spectral_moments(omega: np.ndarray, spectra: np.ndarray, powers=(0, 2, 4, 6, 8)) -> np.ndarray:
    """``m_n = int w^n S_j dw`` (trapezoidal rule) of spectra ``(n_omega, n_dof)``, ``(n_dof, len(powers))``."""
    powers = np.asarray(powers)
    return np.trapezoid(omega[None, :, None] ** powers[:, None, None] * spectra[None], omega, axis=1).T


@dataclass
class BuoyAnalysis:
    """Result of :func:`analyze` (SI units, angles in rad; the table converts to degrees)."""

    body: Body
    omega: np.ndarray
    wave_spectrum: np.ndarray
    rao: np.ndarray  # (n, 6) complex at the mean heading
    rao_inline: np.ndarray  # (n, 6) complex at heading 0
    response_spectra: np.ndarray  # (n, 6) displacement/angle spectra
    moments: np.ndarray  # (6, 5): m0, m2, m4, m6, m8 per DOF
    amplitudes: dict
    hydrostatics: dict
    natural_periods: dict
    cutoff: float
    heading: float
    spread: float | None
    duration: float
    source: str
    sea: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)

    @property
    def hs(self) -> float:
        """Significant wave height of the analysed spectrum, ``4 sqrt(m0)``."""
        return 4 * math.sqrt(float(np.trapezoid(self.wave_spectrum, self.omega)))

    def table(self) -> str:
        """The seed's table of probable amplitudes."""
        head = f"{'motion':<8}{'quantity':<14}{'unit':<9}{'RMS':>10}{'signif.':>10}{'1/10 mean':>11}{'MPM':>10}"
        lines = [f"warning: {w}" for w in self.warnings] + [
            f"buoy {self.body.name}: {self.sea.get('description', '')}, heading {math.degrees(self.heading):.0f} deg, "
            + ("long-crested" if self.spread is None else f"cos-2s spread s={self.spread:g}")
            + f", source {self.source}",
            f"cutoff {self.cutoff:.3f} rad/s; most probable maximum (MPM) in {self.duration / 3600:g} h; "
            f"Hs of the analysed spectrum {self.hs:.3f} m",
            head,
            "-" * len(head),
        ]
        for dof in DOF_NAMES:
            for q, vals in self.amplitudes[dof].items():
                unit = vals["unit"]
                lines.append(
                    f"{dof:<8}{q:<14}{unit:<9}{vals['rms']:>10.4g}{vals['significant']:>10.4g}"
                    f"{vals['highest_tenth']:>11.4g}{vals['most_probable_max']:>10.4g}"
                )
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """JSON-serialisable summary (RAOs as amplitude and phase)."""
        return {
            "body": self.body.to_dict(),
            "sea": self.sea,
            "heading_deg": math.degrees(self.heading),
            "spread_s": self.spread,
            "duration_s": self.duration,
            "source": self.source,
            "warnings": list(self.warnings),
            "cutoff_rad_s": self.cutoff,
            "hs_analysed_m": self.hs,
            "hydrostatics": self.hydrostatics,
            "natural_periods_s": self.natural_periods,
            "amplitudes": self.amplitudes,
            "omega": self.omega.tolist(),
            "wave_spectrum": self.wave_spectrum.tolist(),
            "rao_amplitude": {d: np.abs(self.rao[:, j]).tolist() for j, d in enumerate(DOF_NAMES)},
            "rao_phase_deg": {d: np.degrees(np.angle(self.rao[:, j])).tolist() for j, d in enumerate(DOF_NAMES)},
            "response_spectra": {d: self.response_spectra[:, j].tolist() for j, d in enumerate(DOF_NAMES)},
            "moments": {d: dict(zip(("m0", "m2", "m4", "m6", "m8"), self.moments[j].tolist())) for j, d in enumerate(DOF_NAMES)},
        }


def analysis_grid(wp: float, cutoff: float | None = None, n: int = N_FREQUENCIES, w_max: float | None = None):
    """The analysis grid ``linspace(0.2 w_p, w_c, n)`` and the cutoff ``w_c`` (module docstring)."""
    if cutoff is None:
        cutoff = CUTOFF_FACTOR * wp if w_max is None else min(CUTOFF_FACTOR * wp, w_max)
    cutoff = float(cutoff)
    lo = LOW_FACTOR * wp
    if not (math.isfinite(cutoff) and cutoff > lo):
        raise UserInputError(f"cutoff {cutoff!r} rad/s must exceed the lowest analysed frequency {lo:.4g} rad/s")
    n_lo, n_hi = N_FREQUENCIES_RANGE
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or not n_lo <= n <= n_hi:
        raise UserInputError(f"number of frequencies must be an integer in [{n_lo}, {n_hi}], got {n!r}")
    return np.linspace(lo, cutoff, n), cutoff


def check_frequency_range(body: Body, omega, g: float = GRAVITY) -> None:
    """Refuse an analysis grid outside ``[OMEGA_MIN, closed_form_max_frequency(body)]`` (module docstring)."""
    w_max = closed_form_max_frequency(body, g)
    if omega[0] < OMEGA_MIN:
        raise UserInputError(
            f"lowest analysed frequency {omega[0]:.4g} rad/s (0.2 w_p) is below {OMEGA_MIN:g} rad/s: the spectrum peaks too low"
        )
    if omega[-1] > w_max:
        raise UserInputError(
            f"cutoff {omega[-1]:.4g} rad/s exceeds {w_max:.4g} rad/s, the top of the validity range "
            f"k R_eq <= {FIT_KR_MAX:g} of body {body.name!r}: give a lower cutoff or a longer peak period"
        )


def check_sea_state(hs, tp, g: float = GRAVITY) -> None:
    """Refuse ``hs``, ``tp`` outside the validity range (module docstring)."""
    if isinstance(hs, bool) or not isinstance(hs, numbers.Real) or not 0 < hs <= HS_MAX:  # NaN fails too
        raise UserInputError(f"significant wave height hs must lie in (0, {HS_MAX:g}] m, got {hs!r}")
    if isinstance(tp, bool) or not isinstance(tp, numbers.Real) or not TP_RANGE[0] <= tp <= TP_RANGE[1]:
        raise UserInputError(f"peak period tp must lie in [{TP_RANGE[0]:g}, {TP_RANGE[1]:g}] s, got {tp!r}")
    steepness = 2 * math.pi * hs / (g * tp**2)
    if steepness > STEEPNESS_MAX:
        raise UserInputError(
            f"sea steepness 2 pi hs / (g tp^2) = {steepness:.3g} (hs {hs:g} m, tp {tp:g} s) exceeds 1/15: such a sea breaks"
        )


def motion_coefficients(body: Body, omega, source: str = "closed-form", g: float = GRAVITY, bem_frequencies: int | None = 40, **bem):
    """``(coeffs on omega, viscous damping matrix, natural frequencies)`` for an analysis.

    The natural frequencies (and so the viscous damping) come from a broad grid; with Capytaine the
    BEM runs on ``bem_frequencies`` points spanning the analysis grid and the natural frequencies
    and is interpolated (``None``: solve at every analysis frequency).
    """
    omega = np.asarray(omega, dtype=float)
    broad = closed_form(body, BROAD_GRID, g)
    if source == "closed-form":
        coeffs = closed_form(body, omega, g)
        wide = broad
    else:
        wn = natural_frequencies(body, broad, g)
        hi = max([omega[-1]] + [1.3 * v for v in wn.values() if np.isfinite(v)])
        lo = min([omega[0]] + [0.7 * v for v in wn.values() if np.isfinite(v)])
        if bem_frequencies is None:
            grid = np.unique(np.r_[omega, np.linspace(lo, hi, 20)])
        else:
            grid = np.linspace(lo, hi, int(bem_frequencies))
        wide = coefficients(body, grid, source, g, **bem)
        coeffs = wide.interpolate(omega)
    bv = viscous_damping_matrix(body, wide, g)
    return coeffs, bv, natural_frequencies(body, wide, g)


def analyze(
    body: Body,
    hs: float | None = None,
    tp: float | None = None,
    gamma: float | None = None,
    spectrum: tuple | None = None,
    heading: float = 0.0,
    spread: float | None = None,
    duration: float = DEFAULT_DURATION,
    n_frequencies: int = N_FREQUENCIES,
    cutoff: float | None = None,
    source: str | None = None,
    g: float = GRAVITY,
    **bem,
) -> BuoyAnalysis:
    """Six-DOF analysis of ``body`` in a sea given either by ``hs, tp`` (Pierson-Moskowitz, or
    JONSWAP with ``gamma``) or by a tabulated ``spectrum = (omega, S)``; ``heading`` in rad (waves
    travelling toward it), ``spread`` the cos-2s exponent (None: long-crested), ``duration`` (s)
    for the most probable maxima. ``source`` ``"closed-form"`` or ``"capytaine"``; ``None`` is the
    closed form inside its domain and refused outside it (module docstring)."""
    if not 0 < duration <= DURATION_MAX:  # also refuses NaN
        raise UserInputError(f"duration must lie in (0, {DURATION_MAX:g}] s, got {duration!r}")
    if not abs(heading) <= HEADING_MAX:
        raise UserInputError(f"heading must lie in [-2 pi, 2 pi] rad, got {heading!r}")
    c2, s2 = spreading_factors(heading, spread)  # validates s before any work
    if spectrum is not None:
        if hs is not None or tp is not None:
            raise UserInputError("give either hs/tp or a spectrum, not both")
        ws, ss = check_spectrum(*spectrum)
        wp = float(ws[np.argmax(ss)])
        omega, cutoff = analysis_grid(wp, cutoff, n_frequencies, w_max=float(ws[-1]))
        S = np.interp(omega, ws, ss, left=0.0, right=0.0)
        sea = {"kind": "tabulated", "peak_omega": wp, "description": f"tabulated spectrum (peak {2 * math.pi / wp:.2f} s)"}
    else:
        if hs is None or tp is None:
            raise UserInputError("give hs and tp (or a spectrum)")
        check_sea_state(hs, tp, g)
        gam = 1.0 if gamma is None else float(gamma)
        jonswap(np.array([1.0]), hs, tp, gam)  # validates gamma before any work
        wp = 2 * math.pi / tp
        omega, cutoff = analysis_grid(wp, cutoff, n_frequencies)
        S = jonswap(omega, hs, tp, gam)
        kind = "Pierson-Moskowitz" if gam == 1.0 else f"JONSWAP gamma={gam:g}"
        sea = {"kind": kind, "hs": hs, "tp": tp, "gamma": gam, "description": f"{kind} Hs={hs:g} m Tp={tp:g} s"}

    check_frequency_range(body, omega, g)
    hs_dict = hydrostatics(body, g).to_dict()
    warnings = []
    outside = closed_form_domain(body) if source in (None, "closed-form") else None
    if outside and source is None:
        raise UserInputError(
            f"body {body.name!r} lies outside the closed form's domain ({outside}); use the BEM solver, "
            "--source capytaine, or accept the closed form's error with --source closed-form"
        )
    if outside:
        warnings.append(f"body {body.name!r} lies outside the closed form's domain ({outside}); "
                        "its coefficients may be far off: --source capytaine solves them")
    source = source or "closed-form"
    coeffs, bv, wn = motion_coefficients(body, omega, source, g, **bem)
    inline = solve_raos(body, coeffs, bv, g)
    rao = directional_raos(inline, heading)
    resp = response_spectra(inline, S, c2, s2)
    moments = spectral_moments(omega, resp)  # (6, 5)
    # every quantity's maximum needs duration >= T_z; name the longest T_z (displacement/angle, usually)
    tz = zero_crossing_period(moments[:, :-1], moments[:, 1:])  # (6, 4): per DOF, per quantity
    if np.any(tz > duration):
        j, q = np.unravel_index(np.nanargmax(tz), tz.shape)
        quantity = QUANTITIES["rotation" if j >= 3 else "translation"][q][0]
        raise UserInputError(
            f"duration {duration:.4g} s is shorter than the zero-crossing period T_z = {tz[j, q]:.4g} s of the "
            f"{DOF_NAMES[j]} {quantity}: the most probable maximum needs at least one zero crossing"
        )

    amplitudes = {dof: {} for dof in DOF_NAMES}
    for j, dof in enumerate(DOF_NAMES):
        scale = math.degrees(1.0) if j >= 3 else 1.0
        for q, (name, unit) in enumerate(QUANTITIES["rotation" if j >= 3 else "translation"]):
            a = probable_amplitudes(moments[j, q], moments[j, q + 1], duration)
            amplitudes[dof][name] = {k: (v * scale if k != "tz" else v) for k, v in a.items()} | {"unit": unit}
    periods = {k: (2 * math.pi / v if np.isfinite(v) else None) for k, v in wn.items()}
    return BuoyAnalysis(
        body=body,
        omega=omega,
        wave_spectrum=S,
        rao=rao,
        rao_inline=inline,
        response_spectra=resp,
        moments=moments,
        amplitudes=amplitudes,
        hydrostatics=hs_dict,
        natural_periods=periods,
        cutoff=cutoff,
        heading=float(heading),
        spread=spread,
        duration=float(duration),
        source=source,
        sea=sea,
        warnings=warnings,
    )
