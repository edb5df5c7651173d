"""The ship in a measured sea: the simulator of ``ShipEstimateRecorded-v0`` and ``ShipPredictRecorded-v0``.

The ship of every id (seed eq. 1, 6: ``a q'' + b q' + c q = xi(t) + w(t)``, ``z = q + v``) at rest
in a recorded sea: ``xi`` is the Froude-Krylov heave excitation per unit mass of a measured
surface elevation (:mod:`ship_gym.records`: Gullfaks C, Yura, WAT's sample sea), sampled at the
env's dt. Between its samples the excitation is held first-order (linear), and the ship is
integrated exactly (:func:`~ship_gym.model.first_order_hold`):

    x(k+1) = F x(k) + gamma_0 u(k) + gamma_1 u(k+1) + w(k),   w(k) ~ N(0, Q_ship),

with the process noise, measurement noise and prior ``x(0) ~ N(m0, P0)`` of every id. An
episode is a window of ``W`` steps (the id's ``max_episode_steps``, 200) at a random start in one
record: ``W + 1`` samples ``u(0..W)``. The split (:mod:`ship_gym.records`) follows the seed of the
last ``reset(seed=...)``: seeds from ``EVAL_SEED`` on draw evaluation windows, every other seed
(and no seed) training windows, so no training seed ever sees an evaluation sample.

``info["sea"]`` (privileged) is ``[record, t0, u(0), ..., u(W)]``: the record's index in
:data:`~ship_gym.records.RECORDS`, the window's start time in seconds from the record's start,
and the excitation samples: the known input of the Bayes-optimal filter.
"""

from __future__ import annotations

import numpy as np

from ship_gym.envs.simulator import CHUNK, ShipSimulator
from ship_gym.errors import UserInputError
from ship_gym.model import LinearGaussianModel, ShipModel, first_order_hold
from ship_gym.records import check_available, split_excitation
from ship_gym.task import EVAL_SEED

SEA_HEADER = 2
"""Entries of ``info["sea"]`` before the excitation samples: the record index and the start time."""


class RecordedSeaSimulator(ShipSimulator):
    """:class:`~ship_gym.envs.base.ShipSimulator` with the waves' forcing replaced by a measured one.

    The ship block, the noise, the chunks and the draw order are the simulator's own (a reset draws
    the windows, then ``x(0)``, then the chunk's noise); where the harmonic seas turn phasors, this
    one reads the forcing ``gamma_0 u(k) + gamma_1 u(k+1)`` of each sub-environment's window from a
    table, ``(n, W + CHUNK + 1)`` complex (``u_0 + j u_1``: into q and q'). Past the window the
    forcing is zero: the columns that the chunked propagation draws beyond an episode's end are
    never returned. Its "phasors" are ``(2, m)`` integers: the sub-environment and its step."""

    def __init__(self, base_model: ShipModel, n: int, window: int):
        check_available()
        super().__init__(base_model, "irregular", n, n_components=0)
        self.sea_kind = "recorded"
        self.window = int(window)
        self.split = "train"
        self._table = np.zeros((n, self.window + CHUNK + 1), dtype=complex)
        self._phi = np.zeros((2, n), dtype=np.int64)
        self._phi[0] = np.arange(n)
        self.sea = np.zeros((n, SEA_HEADER + self.window + 1))
        self.sea.setflags(write=False)

    def seeded(self, seed: int) -> None:
        self.split = "eval" if seed >= EVAL_SEED else "train"  # the evaluation seeds draw evaluation windows

    @property
    def lgm(self) -> LinearGaussianModel:
        """The ship alone (2 states): the measured forcing is an input, not a state."""
        return self._shared

    def model(self, i: int) -> ShipModel:
        """The ship alone (no wave components): its sea is the measured forcing of ``sea[i]``."""
        return self.base_model.replace(amplitudes=(), frequencies=(), phases=())

    def nbytes(self) -> int:
        return super().nbytes() + self._table.nbytes

    def excitation(self):
        """The :class:`~ship_gym.records.SplitExcitation` of the current split at this ship's c and dt."""
        return split_excitation(self.split, self.base_model.c, self.base_model.dt, self.window)

    def _draw_seas(self, rng: np.random.Generator, idx):
        e = self.excitation()
        m = self.n if isinstance(idx, slice) else len(idx)
        pick = rng.integers(e.starts.size, size=m)
        W = self.window
        seas = np.empty((m, SEA_HEADER + W + 1))
        seas[:, 0], seas[:, 1] = e.record[pick], e.time[pick]
        seas[:, SEA_HEADER:] = e.u[e.starts[pick, None] + np.arange(W + 1)]
        forcing = recorded_forcing(seas, self.base_model)
        table = np.zeros((m, self._table.shape[1]), dtype=complex)
        table.real[:, :W], table.imag[:, :W] = forcing[..., 0], forcing[..., 1]
        self._table[idx] = table
        self.sea = self.sea.copy()  # copy on write: infos hand out the array itself
        self.sea[idx] = seas
        self.sea.setflags(write=False)
        return self._shared.m0, None

    def _phasors(self, gamma, x0: np.ndarray, idx) -> np.ndarray:
        rows = np.arange(self.n)[idx]
        return np.stack([rows, np.zeros_like(rows)])

    def _waves(self, phi: np.ndarray, R, cols: int, small: bool = False) -> np.ndarray:
        rows, steps = phi
        u = self._table[rows[None, :], steps[None, :] + np.arange(cols)[:, None]]
        phi[1] += cols
        return u


def recorded_forcing(seas: np.ndarray, base_model: ShipModel) -> np.ndarray:
    """The forcing ``gamma_0 u(k) + gamma_1 u(k+1)`` ``(n, W, 2)`` of the windows ``seas (n, 2 + W + 1)``
    (the layout of ``info["sea"]``): what drives ``x(k) -> x(k+1)`` besides the noise."""
    seas = np.asarray(seas, dtype=float)
    if seas.ndim != 2 or seas.shape[1] < SEA_HEADER + 2:
        raise UserInputError(f"recorded seas must be shaped (n, {SEA_HEADER} + W + 1), got {seas.shape}")
    u = seas[:, SEA_HEADER:]
    _, g0, g1 = first_order_hold(base_model.a, base_model.b, base_model.c, base_model.dt)
    return u[:, :-1, None] * g0 + u[:, 1:, None] * g1


__all__ = ["SEA_HEADER", "RecordedSeaSimulator", "recorded_forcing"]
