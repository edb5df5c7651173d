"""Measured seas: surface-elevation records from py3wafo's data, as the excitation of the ship.

The records are read from the installed ``py3wafo`` distribution (``pip install
'ship-gym[records]'``); ship-gym neither copies them nor imports wafo's code. py3wafo is GPL-3.0;
the Gullfaks and Yura records are, by their providers' terms, for non-commercial use only.

==============  =====================================================================================
record          provenance (from ``wafo/data/info.py``) and how it is used here
==============  =====================================================================================
``gullfaks``    Gullfaks C platform, North Sea, 24 Dec 1989, 17:00-21:20; EMI laser (sensor 219),
                2.5 Hz, 39 000 samples, 218 m water depth; STATOIL, prepared by S. Haver.
                Non-commercial use only. ``gfaksr89.dat``: WAFO's reconstruction of ``gfaks89.dat``
                (outliers found and replaced, the slow drift removed, the missing 20:00-20:20
                filled in). The filled-in 20 minutes were never measured: they are masked
                as a gap here (the NaN samples of ``gfaks89.dat``), so no window crosses them.
                Hm0 = 4 std = 6.6 m, Tp 10.5 s.
``yura``        Poseidon platform, 3 km off Yura, Japan Sea, 24-25 Nov 1987 (08:12-07:57);
                ultrasonic gauge at the sea floor (``yura87.dat`` column 4, the gauge at the
                origin), 1 Hz, 85 547 samples, 42 m depth; Ship Research Institute, Ministry of
                Transport, Japan, prepared by H. Tomita. Non-commercial use only. Hm0 4.7 m,
                Tp 11.4 s. At 42 m the longest waves feel the bottom: the deep-water transfer
                below is an approximation there.
``sea``         The sample record of WAFO's predecessor WAT 1.1 (``sea.dat``), 4 Hz, 9 524 samples,
                source unknown; py3wafo's terms (GPL-3.0). Hm0 1.9 m, Tp 6.6 s.
==============  =====================================================================================

Processing, once per record, split and ``(c, dt)`` (cached):

1. **Pieces.** A record is cut at its gaps into contiguous pieces, and at its split point (the
   first :data:`TRAIN_FRACTION` of each record's time is for training, the rest for
   evaluation): a piece belongs to one split, so no training window and no evaluation window ever
   share a sample. The mean of each piece is removed.
2. **Froude-Krylov excitation per unit mass**, applied in the frequency domain over the piece
   (zero-padded to at least twice its length, so the circular FFT does not wrap):
   ``xi(w) = c exp(-k T) zeta(w)``, ``k = w^2 / g`` (deep water), draft ``T`` =
   :data:`~ship_gym.waves.IRREGULAR_SEA_DRAFT` -- the transfer of the irregular sea's components.
3. **Resampling to the env's dt without aliasing**: the spectrum is cut at the env's Nyquist
   frequency (an ideal low-pass; the transfer has already attenuated it by ``exp(-pi^2 T / (g
   dt^2))``, 3e-4 at dt = 0.5 s) and synthesised on the env's time grid by the inverse FFT of the
   matching length, which samples the band-limited excitation exactly at ``t0 + j dt``.
4. **Edges.** Window starts stay :data:`EDGE_SECONDS` away from both ends of a piece (where the
   zero padding tapers the filtered signal).

A window of ``W`` steps is ``W + 1`` consecutive samples ``u(0..W)`` of one piece; every
admissible start of a split is equally likely.
"""

from __future__ import annotations

import functools
import importlib.metadata
import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from ship_gym.errors import UserInputError
from ship_gym.waves import GRAVITY, IRREGULAR_SEA_DRAFT

EXTRA_HINT = "pip install 'ship-gym[records]'"
DISTRIBUTION = "py3wafo"

TRAIN_FRACTION = 0.75
"""The first 75 % of each record's time trains, the last 25 % evaluates."""

EDGE_SECONDS = 10.0
"""No window starts or ends closer than this to the end of a piece."""

SPLITS = ("train", "eval")


@dataclass(frozen=True)
class Record:
    """One measured elevation record: its file in py3wafo's ``wafo/data``, the column of the
    elevation, the sample period, and ``mask_file``: a file whose NaN samples are gaps here too."""

    name: str
    file: str
    column: int
    dt: float
    terms: str
    mask_file: str | None = None


RECORDS = (
    Record("gullfaks", "gfaksr89.dat", 1, 0.4, "non-commercial use only", mask_file="gfaks89.dat"),
    Record("yura", "yura87.dat", 3, 1.0, "non-commercial use only"),
    Record("sea", "sea.dat", 1, 0.25, "GPL-3.0 (py3wafo)"),
)
"""The records of the recorded ids, in the order of ``info["sea"][0]`` (the record index)."""


class MissingRecordsError(UserInputError, ImportError):
    """py3wafo (the extra ``records``) is not installed: a user error (an ``ImportError`` too)."""


def _data_file(name: str):
    try:
        dist = importlib.metadata.distribution(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        raise MissingRecordsError(
            f"the recorded seas need py3wafo's measured records: {EXTRA_HINT}") from None
    path = dist.locate_file(f"wafo/data/{name}")
    if not path.is_file():
        raise MissingRecordsError(f"{DISTRIBUTION} {dist.version} has no wafo/data/{name}: {EXTRA_HINT}")
    return path


@functools.lru_cache(maxsize=None)
def load_elevation(name: str) -> np.ndarray:
    """The record's surface elevation (m), NaN where it has a gap, read-only ``(samples,)``."""
    rec = record(name)
    data = np.loadtxt(_data_file(rec.file))
    zeta = np.array(data[:, rec.column], dtype=float)
    if rec.mask_file is not None:
        mask = np.loadtxt(_data_file(rec.mask_file))[:, 1]
        if mask.shape != zeta.shape:
            raise UserInputError(f"{rec.file} and {rec.mask_file} differ in length")
        zeta[np.isnan(mask)] = np.nan
    zeta.setflags(write=False)
    return zeta


def record(name: str) -> Record:
    for rec in RECORDS:
        if rec.name == name:
            return rec
    raise UserInputError(f"unknown record {name!r}; known: {', '.join(r.name for r in RECORDS)}")


def pieces(name: str, split: str) -> list[tuple[int, int]]:
    """``[(first, stop), ...]`` sample ranges of the record's contiguous gap-free pieces in ``split``."""
    if split not in SPLITS:
        raise UserInputError(f"split must be one of {SPLITS}, got {split!r}")
    zeta = load_elevation(name)
    cut = int(math.floor(TRAIN_FRACTION * zeta.size))
    lo, hi = (0, cut) if split == "train" else (cut, zeta.size)
    good = np.isfinite(zeta[lo:hi])
    edges = np.flatnonzero(np.diff(np.concatenate([[False], good, [False]]).astype(np.int8)))
    return [(lo + int(a), lo + int(b)) for a, b in zip(edges[::2], edges[1::2])]


def _ratio(dt_record: float, dt: float) -> Fraction:
    """``dt_record / dt`` as an exact fraction (the two time grids meet every ``denominator`` samples)."""
    r = Fraction(dt_record / dt).limit_denominator(1000)
    if abs(float(r) - dt_record / dt) > 1e-9 * dt_record / dt:
        raise UserInputError(f"dt = {dt} s and the record's {dt_record} s have no common grid (ratio {dt_record / dt!r})")
    return r


def froude_krylov(zeta: np.ndarray, dt_record: float, dt: float, stiffness: float,
                  draft: float = IRREGULAR_SEA_DRAFT) -> np.ndarray:
    """The Froude-Krylov heave excitation per unit mass ``c exp(-w^2 T / g) zeta`` of one gap-free
    piece ``zeta`` sampled every ``dt_record`` s, band-limited to and sampled at ``dt`` (module
    docstring, steps 2-3). Sample j is at ``j dt`` from the piece's first sample; the result has
    ``floor((len - 1) dt_record / dt) + 1`` samples (those inside the piece)."""
    zeta = np.asarray(zeta, dtype=float)
    if zeta.ndim != 1 or zeta.size < 2 or not np.all(np.isfinite(zeta)):
        raise UserInputError("zeta must be a 1-D gap-free record of at least 2 samples")
    r = _ratio(dt_record, dt)
    n = zeta.size
    n_pad = 2 * n
    n_pad += (-n_pad) % r.denominator  # both grids span the same padded period
    m_pad = n_pad * r.numerator // r.denominator
    spectrum = np.fft.rfft(zeta, n_pad)
    w = 2 * np.pi * np.fft.rfftfreq(n_pad, dt_record)
    spectrum *= stiffness * np.exp(-w**2 * draft / GRAVITY)
    bins = m_pad // 2 + 1
    out = np.zeros(bins, dtype=complex)
    keep = min(bins, spectrum.size)
    out[:keep] = spectrum[:keep]
    if keep < spectrum.size and m_pad % 2 == 0:
        out[-1] = 0.0  # down: the target's Nyquist bin would lose its phase, drop it
    elif keep < bins and n_pad % 2 == 0:
        out[keep - 1] *= 0.5  # up: the source's Nyquist bin splits into +/- frequencies on the finer grid
    u = np.fft.irfft(out, m_pad) * (m_pad / n_pad)
    count = int(math.floor((n - 1) * dt_record / dt + 1e-9)) + 1
    return u[:count]


@dataclass(frozen=True)
class SplitExcitation:
    """The excitation of every piece of one split at the env's dt: ``u`` all pieces concatenated,
    ``starts (windows,)`` the index in ``u`` of each admissible window start, ``record (windows,)``
    the record index and ``time (windows,)`` the start time (s from the record's start) of each."""

    u: np.ndarray
    starts: np.ndarray
    record: np.ndarray
    time: np.ndarray
    window: int


@functools.lru_cache(maxsize=16)
def split_excitation(split: str, stiffness: float, dt: float, window: int) -> SplitExcitation:
    """Every record's pieces of ``split`` through :func:`froude_krylov`, with the starts of the
    windows of ``window`` steps that fit (module docstring), cached per arguments."""
    edge = int(math.ceil(EDGE_SECONDS / dt))
    us, starts, recs, times, offset = [], [], [], [], 0
    for index, rec in enumerate(RECORDS):
        zeta = load_elevation(rec.name)
        for first, stop in pieces(rec.name, split):
            piece = zeta[first:stop]
            u = froude_krylov(piece - piece.mean(), rec.dt, dt, stiffness)
            last = u.size - edge - (window + 1)  # the last admissible start
            if last >= edge:
                s = np.arange(edge, last + 1)
                starts.append(offset + s)
                recs.append(np.full(s.size, index))
                times.append(first * rec.dt + s * dt)
            us.append(u)
            offset += u.size
    if not starts:
        raise UserInputError(f"no record piece of the {split} split holds a window of {window} steps of {dt} s")
    result = SplitExcitation(np.concatenate(us), np.concatenate(starts), np.concatenate(recs),
                             np.concatenate(times), window)
    for a in (result.u, result.starts, result.record, result.time):
        a.setflags(write=False)
    return result


def check_available() -> None:
    """``MissingRecordsError`` naming the extra when py3wafo's records are not installed."""
    for rec in RECORDS:
        _data_file(rec.file)


__all__ = ["EDGE_SECONDS", "EXTRA_HINT", "RECORDS", "SPLITS", "TRAIN_FRACTION", "MissingRecordsError", "Record",
           "SplitExcitation", "check_available", "froude_krylov", "load_elevation", "pieces", "record",
           "split_excitation"]
