"""Sea states: wave spectra, their discretization into components, and the seas of the ids.

All frequencies are circular (rad/s), spectra are one-sided S(omega) in m^2 s / rad, so that the
spectral moments are ``m_n = integral omega^n S(omega) d omega`` and ``Hs = 4 sqrt(m0)``.

Three seas drive the ship model (seed eq. 2-5 and 9):

* the **paper sea** of Simulation I/II (eq. 9): three components, A = 0.5, omega = pi/4 rad/s,
  phases 2 pi/3, pi/3, pi/6, ship at rest;
* a **random sea**: three components with frequency, amplitude and phase, ship speed and heading
  drawn per episode from :data:`RANDOM_SEA_RANGES`;
* an **irregular sea**: a JONSWAP spectrum (random Hs, Tp) split into components of equal energy,
  each at the energy-weighted mean frequency of its band, with a random phase. The excitation is
  the Froude-Krylov heave force per unit mass, ``xi_i = c * zeta_i * exp(-k_i * draft)`` with
  ``zeta_i = sqrt(2 * m0_band)`` and the deep-water wave number ``k_i = omega_i^2 / g``.
"""

from __future__ import annotations

import functools

import numpy as np

from ship_gym.errors import UserInputError

GRAVITY = 9.80665
"""Standard gravitational acceleration g of seed eq. (4), m/s^2."""

PAPER_SEA = {
    "amplitudes": (0.5, 0.5, 0.5),
    "frequencies": (np.pi / 4, np.pi / 4, np.pi / 4),
    "phases": (2 * np.pi / 3, np.pi / 3, np.pi / 6),
    "speed": 0.0,
    "heading": 0.0,
}
"""Seed eq. (9): the wave excitation of Simulations I and II."""

RANDOM_SEA_RANGES = {
    "amplitude": (0.2, 0.8),  # force per unit mass, m/s^2 (the paper sea has 0.5)
    "frequency": (0.35, 1.2),  # wave frequency omega_i, rad/s (periods 5-18 s)
    "phase": (0.0, 2 * np.pi),
    "speed": (0.0, 8.0),  # ship speed v, m/s (0-15.5 knots)
    "heading": (0.0, 2 * np.pi),  # angle chi between ship heading and wave direction
}
"""Uniform ranges of the random 3-component sea, drawn independently per episode."""

RANDOM_SEA_COMPONENTS = 3
"""Wave components of the random sea."""

IRREGULAR_SEA_RANGES = {
    "hs": (1.0, 4.0),  # significant wave height, m
    "tp": (7.0, 14.0),  # peak period, s
    "speed": (0.0, 8.0),
    "heading": (0.0, 2 * np.pi),
}
"""Uniform ranges of the irregular (JONSWAP) sea, drawn per episode."""

IRREGULAR_SEA_GAMMA = 3.3
IRREGULAR_SEA_COMPONENTS = 12
IRREGULAR_SEA_DRAFT = 2.0
"""JONSWAP peak enhancement, number of equal-energy components and the ship draft (m) of the
irregular-sea ids."""


def _check_sea_state(hs, tp) -> None:
    """ValueError unless every ``hs`` and ``tp`` (numbers or arrays) is positive and finite."""
    for label, value in (("significant wave height hs", hs), ("peak period tp", tp)):
        if not np.all(np.isfinite(value) & (np.asarray(value) > 0)):
            raise UserInputError(f"{label} must be positive and finite, got {value!r}")


def pierson_moskowitz(omega: np.ndarray, hs: float, tp: float) -> np.ndarray:
    """Pierson-Moskowitz (ITTC/Bretschneider) spectrum in terms of Hs and Tp.

    ``S(w) = 5/16 Hs^2 wp^4 w^-5 exp(-5/4 (wp/w)^4)``, ``wp = 2 pi / Tp``; integrates exactly
    to ``Hs^2 / 16`` over ``(0, inf)``.
    """
    _check_sea_state(hs, tp)
    w = np.asarray(omega, dtype=float)
    wp = 2 * np.pi / tp
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        s = 5.0 / 16.0 * hs**2 * wp**4 * w**-5.0 * np.exp(-1.25 * (wp / w) ** 4)
    return np.where(w > 0, s, 0.0)


def jonswap(omega: np.ndarray, hs: float, tp: float, gamma: float = IRREGULAR_SEA_GAMMA) -> np.ndarray:
    """JONSWAP spectrum (DNV-RP-C205 form).

    ``S_J(w) = A_g S_PM(w) gamma^r``, ``r = exp(-(w - wp)^2 / (2 sigma^2 wp^2))``, sigma = 0.07 for
    w <= wp and 0.09 above, with the normalising factor ``A_g = 1 - 0.287 ln(gamma)`` that keeps
    ``4 sqrt(m0)`` within about 1% of Hs for 1 <= gamma <= 7.
    """
    _check_sea_state(hs, tp)
    if not (np.isfinite(gamma) and 1.0 <= gamma <= 10.0):
        raise UserInputError(f"JONSWAP peak enhancement gamma must lie in [1, 10], got {gamma!r}")
    w = np.asarray(omega, dtype=float)
    wp = 2 * np.pi / tp
    sigma = np.where(w <= wp, 0.07, 0.09)
    r = np.exp(-((w - wp) ** 2) / (2 * sigma**2 * wp**2))
    return (1.0 - 0.287 * np.log(gamma)) * pierson_moskowitz(w, hs, tp) * gamma**r


def spectral_moment(omega: np.ndarray, spectrum: np.ndarray, n: int) -> float:
    """``m_n = integral omega^n S(omega) d omega`` by the trapezoidal rule on the given grid."""
    w = np.asarray(omega, dtype=float)
    return float(np.trapezoid(w**n * np.asarray(spectrum, dtype=float), w))


def significant_height(omega: np.ndarray, spectrum: np.ndarray) -> float:
    """``Hs = 4 sqrt(m0)``."""
    return 4.0 * np.sqrt(spectral_moment(omega, spectrum, 0))


def encounter_frequency(omega, speed, heading):
    """Seed eq. (4): ``w_e = |w - w^2 v cos(chi) / g|``.

    The absolute value folds the frequencies of following seas that the ship overtakes back onto
    positive frequencies, as the harmonic exosystem needs.
    """
    w = np.asarray(omega, dtype=float)
    return np.abs(w - w**2 * speed * np.cos(heading) / GRAVITY)


def equal_energy_components(spectrum_fn, n_components: int, omega_min: float, omega_max: float,
                            grid: int = 4000) -> tuple[np.ndarray, np.ndarray]:
    """Split a spectrum on ``[omega_min, omega_max]`` into bands of equal energy.

    Returns ``(frequencies, amplitudes)``: each component sits at the energy-weighted mean frequency
    of its band and has amplitude ``sqrt(2 m0 / n)``, so that ``sum a_i^2 / 2`` equals the band
    energy exactly and the sea keeps the spectrum's Hs up to the truncated tails.
    """
    if n_components < 1:
        raise UserInputError(f"n_components must be >= 1, got {n_components}")
    w = np.linspace(omega_min, omega_max, grid)
    s = spectrum_fn(w)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (s[1:] + s[:-1]) * np.diff(w))])
    cum_w = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] * s[1:] + w[:-1] * s[:-1]) * np.diff(w))])
    m0 = cum[-1]
    edges = np.interp(np.linspace(0.0, m0, n_components + 1), cum, w)
    band_energy = np.diff(np.interp(edges, w, cum))
    band_first = np.diff(np.interp(edges, w, cum_w))
    frequencies = band_first / band_energy
    amplitudes = np.sqrt(2.0 * band_energy)
    return frequencies, amplitudes


def sample_random_sea(rng: np.random.Generator, n: int | None = None,
                      n_components: int = RANDOM_SEA_COMPONENTS) -> dict:
    """Draw the random sea (:data:`RANDOM_SEA_RANGES`, 3 components unless told); ``n`` seas at once if given."""
    shape1 = () if n is None else (n,)
    shape = shape1 + (n_components,)
    r = RANDOM_SEA_RANGES
    return {
        "amplitudes": rng.uniform(*r["amplitude"], size=shape),
        "frequencies": rng.uniform(*r["frequency"], size=shape),
        "phases": rng.uniform(*r["phase"], size=shape),
        "speed": rng.uniform(*r["speed"], size=shape1),
        "heading": rng.uniform(*r["heading"], size=shape1),
    }


@functools.lru_cache(maxsize=16)
def _unit_jonswap_components(n_components: int, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """Equal-energy components of the JONSWAP sea with Hs = 1 m and wp = 1 rad/s.

    The JONSWAP shape depends on omega only through omega / wp, and ``S(omega; Hs, wp) =
    Hs^2 / wp * S(omega / wp; 1, 1)``: every sea's components are these, frequencies times wp and
    amplitudes times Hs. That makes drawing thousands of seas one multiplication.
    """
    freqs, zeta = equal_energy_components(lambda w: jonswap(w, 1.0, 2 * np.pi, gamma), n_components, 0.5, 4.0,
                                          grid=20000)
    freqs.setflags(write=False)
    zeta.setflags(write=False)
    return freqs, zeta


def irregular_sea_components(hs, tp, n_components: int = IRREGULAR_SEA_COMPONENTS, stiffness: float = 1.0,
                             gamma: float = IRREGULAR_SEA_GAMMA,
                             draft: float = IRREGULAR_SEA_DRAFT) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A JONSWAP sea as components: ``(frequencies, elevation amplitudes, force amplitudes)``.

    Elevation components come from :func:`equal_energy_components` over ``[0.5 wp, 4 wp]``
    (holding all but about 0.3% of m0); the Froude-Krylov heave force per unit mass is
    ``xi_i = c zeta_i exp(-k_i draft)`` with ``k_i = omega_i^2 / g``. ``hs`` and ``tp`` may be
    arrays of n seas: the outputs are then ``(n, n_components)``.
    """
    hs = np.asarray(hs, dtype=float)
    tp = np.asarray(tp, dtype=float)
    _check_sea_state(hs, tp)
    if draft < 0:
        raise UserInputError(f"draft must be >= 0, got {draft}")
    unit_w, unit_zeta = _unit_jonswap_components(int(n_components), float(gamma))
    freqs = (2 * np.pi / tp)[..., None] * unit_w
    zeta = hs[..., None] * unit_zeta
    return freqs, zeta, stiffness * zeta * np.exp(-(freqs**2) / GRAVITY * draft)


def sample_irregular_sea(rng: np.random.Generator, n: int | None = None, stiffness: float = 1.0,
                         n_components: int = IRREGULAR_SEA_COMPONENTS) -> dict:
    """Draw irregular seas (:data:`IRREGULAR_SEA_RANGES`): Hs, Tp, phases, speed, heading.

    ``amplitudes`` are the Froude-Krylov force amplitudes of :func:`irregular_sea_components`.
    """
    r = IRREGULAR_SEA_RANGES
    shape1 = () if n is None else (n,)
    hs = rng.uniform(*r["hs"], size=shape1)
    tp = rng.uniform(*r["tp"], size=shape1)
    phases = rng.uniform(0.0, 2 * np.pi, size=shape1 + (n_components,))
    speed = rng.uniform(*r["speed"], size=shape1)
    heading = rng.uniform(*r["heading"], size=shape1)
    freqs, _, amps = irregular_sea_components(hs, tp, n_components, stiffness)
    return {"amplitudes": amps, "frequencies": freqs, "phases": phases, "speed": speed, "heading": heading,
            "hs": hs, "tp": tp}
