"""The batched simulator of the ship ids (:class:`ShipSimulator`), for the envs of :mod:`ship_gym.envs.base`.

The trajectory of the ship does not depend on the estimator's actions, so the simulator draws it
ahead in chunks of :data:`CHUNK` steps into one time-major buffer, rewritten chunk after chunk (the
envs hand out copies of its columns). A step of an env is then a lookup and the reward.
The measured seas subclass it in :mod:`ship_gym.envs.recorded`.
"""

from __future__ import annotations

import math

import numpy as np

from ship_gym.errors import UserInputError
from ship_gym.model import (
    SHIP_STATES, LinearGaussianModel, ShipModel, discretize_blocks, discretize_sea_vectors, discretize_seas_blocks,
    psd_sqrt, sea_independent_part, sea_vectors, seas_initial_mean, ship_transition,
)
from ship_gym.waves import IRREGULAR_SEA_COMPONENTS, RANDOM_SEA_COMPONENTS, sample_irregular_sea, sample_random_sea

CHUNK = 64
"""Steps simulated ahead at a time."""
SEA_KINDS = ("paper", "random", "irregular", "recorded")
"""The seas of the ship ids: the paper's, drawn per episode (random, irregular), or measured
(:mod:`ship_gym.envs.recorded`)."""


class ShipSimulator:
    """Batched draws of the ship-wave model for ``n`` sub-environments, chunk by chunk.

    ``z[col]`` (n, 1) float32 and ``state[col]`` (n, 2) are the measurement and ship state at the
    current column; :meth:`advance` moves every sub-environment one step, :meth:`reset` starts new
    episodes (new sea, new ``x(0)``) for a mask of sub-environments at the current column.
    Draw order (the contract behind ``make_vec(id, 1) == make(id)``), all on ``np_random`` with
    ``Generator.standard_normal`` in float64 (PCG64, ziggurat): a chunk refill draws process then
    measurement noise in one call; a reset draws the seas, then ``x(0)``, then the noise of the rest
    of the chunk (process, then measurement). Another generator or way of drawing normals
    (``benchmarks/random_numbers.py`` compares them) would change every published number.

    The propagation follows the structure of the model (:class:`~ship_gym.model.ShipWaveBlocks`):
    O(N) work per step for N wave components, where the dense ``F x`` is O(N^2).

    * Waves: N independent rotations. The ship sees them through its two rows of F on the wave
      states, ``u_r = sum_i Re(gamma[r, i] p_i)`` with the phasors ``p_i = c_i + j s_i``; both rows
      ride on 2N phasors, ``a_i = (gamma_0i + j gamma_1i) p_i / 2`` turning by
      ``rho_i = exp(j w_ei dt)`` and ``b_i = conj((gamma_0i - j gamma_1i) p_i) / 2`` by
      ``conj(rho_i)``, so that ``u_0 + j u_1 = sum_i (a_i + b_i)``: per step one complex
      multiplication per phasor and one sum (:func:`_wave_forcing`).
    * Ship: the 2x2 ``F_ss``, the same for every sea: ``x_s <- F_ss x_s + (S e + u)``, with the
      process noise ``S e`` (``S S^T = Q``) on the ship states alone: Q is nonzero in the ship
      block only.

    The random numbers of a chunk are drawn at its refill (the contract); the columns are
    propagated :data:`BLOCK` at a time, when first needed. An episode that ends mid-chunk (every
    sub-environment of a vector env at once, at step 200 = 3 x 64 + 8) thus costs the draws of the
    rest of its chunk but not their propagation.

    Equal to the dense product with the model's F to 1e-12 (tests: 1e-13 in practice). The noise
    is the BLAS product ``S e``; the waves are elementwise multiplications and row-by-row
    ``np.add.reduce`` sums, so that for a given ``n`` a sub-environment's arithmetic does not depend
    on where a block starts (up to :data:`SMALL` sub-environments a block is instead a few
    whole-block products), and a seed replays bit for bit (``make_vec(id, 1) == make(id)``, a
    pickled env continues the same).

    Memory: the chunk's arrays are time-major and planar, ``(columns, 2, n)`` (``state`` is the
    ``(columns, n, 2)`` view of the chunk's buffer), allocated once and rewritten by every chunk
    and reset: whoever hands a column out copies it.
    """

    def __init__(self, base_model: ShipModel, sea_kind: str, n: int, *, n_components: int | None = None):
        if sea_kind not in SEA_KINDS or sea_kind == "recorded":
            raise UserInputError(f"sea must be one of {SEA_KINDS[:-1]} (a recorded sea: make_simulator), got {sea_kind!r}")
        n_comp = sea_components(base_model, sea_kind) if n_components is None else int(n_components)
        if sea_kind == "paper" and n_comp != base_model.n_components:
            raise UserInputError(f"the paper sea has the model's {base_model.n_components} components, "
                                 f"got n_components={n_comp}")
        if n_comp < 0:
            raise UserInputError(f"n_components must be >= 0, got {n_comp}")
        self.base_model = base_model
        self.sea_kind = sea_kind
        self.n = n
        self.n_components = n_comp
        if sea_kind == "paper":
            self._shared = base_model.discretize()
            blocks = discretize_blocks(base_model)
            self._gamma = blocks.coupling_phasors()  # (2, N): one sea for every sub-environment
            self._ship_F = blocks.ship
            self._R = np.ascontiguousarray(np.broadcast_to(_rotations(blocks.rotation[:, None]), (2 * n_comp, n)))
            self.sea = np.tile(base_model.sea_vector(), (n, 1))
            self.sea.setflags(write=False)
        else:
            # Per-episode seas: rotations per sub-environment, set at every reset; H, Q, R, P0
            # and the ship block do not depend on the sea.
            self._shared = sea_independent_part(base_model, n_comp)
            self._gamma = None
            self._ship_F = ship_transition(base_model.a, base_model.b, base_model.c, base_model.dt)
            self._R = np.ones((2 * n_comp, n), dtype=complex)
            self.sea = np.zeros((n, 2 + 4 * n_comp))
        self._phi = np.zeros((2 * n_comp, n), dtype=complex)  # the phasors at column _done
        self._lgm = None
        self.dim_x = self._shared.dim_x
        noise_sqrt = _column_space(psd_sqrt(self._shared.Q))
        rows = np.flatnonzero(np.any(noise_sqrt != 0, axis=1))
        if np.any(rows >= SHIP_STATES):
            raise ValueError("the process noise must drive the ship states only")
        self._noise_rows = [int(r) for r in rows]
        self._noise_sqrt = np.ascontiguousarray(noise_sqrt[rows])
        self._prior_sqrt = _column_space(psd_sqrt(self._shared.P0))
        self._meas_std = math.sqrt(base_model.measurement_noise)
        self.col = 0
        self._done = 0  # columns of the chunk propagated for every sub-environment
        self._x_front = np.zeros((SHIP_STATES, n))  # the ship state at column _done - 1
        self._u_front = np.zeros(n, dtype=complex)  # the waves' forcing there, u_0 + j u_1
        k = self._noise_sqrt.shape[1]
        self._normals = np.empty((k + k * (CHUNK - 1) + CHUNK) * n)  # the chunk's random numbers
        self._wb = np.zeros((len(rows), n))  # the process noise into column 0 ...
        self._we = np.zeros((len(rows), CHUNK - 1, n))  # ... and into columns 1..CHUNK-1
        self.z = self._planar = self.state = None
        self._powers = None

    def __getstate__(self):
        state = self.__dict__.copy()
        state["state"] = None  # a view of _planar: rebuilt
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        if self._planar is not None:
            self.state = self._planar.transpose(0, 2, 1)

    # -- the model ----------------------------------------------------------------------------------
    @property
    def lgm(self) -> LinearGaussianModel:
        """The discrete model of every sub-environment's current episode (F and m0 batched on random
        seas), built when asked: the dense F is O(n N^3) work that the simulation never needs."""
        if self.sea_kind == "paper":
            return self._shared
        if self._lgm is None or self._lgm[0] is not self.sea:
            self._lgm = (self.sea, discretize_sea_vectors(self.base_model, self.sea))
        return self._lgm[1]

    def nbytes(self) -> int:
        """Bytes held by the simulator's arrays (not the dense :attr:`lgm`, built on demand)."""
        arrays = [self.z, self._planar, self._normals, self._wb, self._we, self._x_front, self._u_front, self._phi, self._R,
                  self.sea]
        return sum(a.nbytes for a in arrays if isinstance(a, np.ndarray))

    # -- seas -----------------------------------------------------------------------------------
    def _draw_seas(self, rng: np.random.Generator, idx):
        """New seas for ``idx``: their rotations set, their ``(m0, gamma)`` returned."""
        if self.sea_kind == "paper":
            return self._shared.m0, self._gamma
        m = self.n if isinstance(idx, slice) else len(idx)
        if self.sea_kind == "random":
            sea = sample_random_sea(rng, m, self.n_components)
        else:
            sea = sample_irregular_sea(rng, m, stiffness=self.base_model.c, n_components=self.n_components)
        blocks = discretize_seas_blocks(self.base_model, sea["frequencies"], sea["speed"], sea["heading"])
        self._R[: self.n_components, idx] = blocks.rotation.T
        self._R[self.n_components:, idx] = blocks.rotation.T.conj()
        # Copy on write: infos hand out the sea array itself (read-only), so a reset must not
        # change an array already returned.
        self.sea = self.sea.copy()
        self.sea[idx] = sea_vectors(sea["amplitudes"], sea["frequencies"], sea["phases"], sea["speed"], sea["heading"])
        self.sea.setflags(write=False)
        return seas_initial_mean(self.base_model, sea["amplitudes"], sea["phases"]), blocks.coupling_phasors()

    def _phasors(self, gamma: np.ndarray, x0: np.ndarray, idx) -> np.ndarray:
        """The wave phasors of the new episodes of ``idx`` (:func:`_wave_phasors`)."""
        return _wave_phasors(gamma, x0)

    def seeded(self, seed: int) -> None:
        """An env was reset with ``seed`` (a recorded sea picks its split from it)."""

    def model(self, i: int) -> ShipModel:
        """The continuous model of sub-environment i's current episode."""
        if self.sea_kind == "paper":
            return self.base_model
        return ShipModel.from_sea_vector(self.sea[i], **self.base_model.ship_parameters())

    # -- simulation -----------------------------------------------------------------------------
    def _chunk_noise(self):
        """Views of the chunk's standard normals as drawn: ``b (k, n)`` of the process noise into
        column 0, ``e (k, (CHUNK - 1) n)`` into columns 1.., ``v (CHUNK, n)`` of the measurement noise."""
        k, n = self._noise_sqrt.shape[1], self.n
        b, e = k * n, k * n + k * (CHUNK - 1) * n
        return (self._normals[:b].reshape(k, n), self._normals[b:e].reshape(k, (CHUNK - 1) * n),
                self._normals[e:].reshape(CHUNK, n))

    def _process_noise(self, b=None, e=None) -> None:
        """The chunk's process noise ``S b`` into column 0 (``_wb``) and ``S e`` into the others (``_we``)."""
        if b is not None:
            np.matmul(self._noise_sqrt, b, out=self._wb)
        if e is not None:
            np.matmul(self._noise_sqrt, e, out=self._we.reshape(len(self._noise_rows), (CHUNK - 1) * self.n))

    def _block(self) -> int:
        """Columns propagated at a time."""
        return CHUNK if self.n <= SMALL else BLOCK

    def _run(self, idx, c0: int, c1: int, x, u_prev, phi, R) -> None:
        """Columns ``c0..c1-1`` of the sub-environments ``idx`` (a slice: all of them) from the ship
        state ``x (2, m)``: the state at column ``c0`` itself when ``u_prev`` is None, else at
        ``c0 - 1`` with ``u_prev (m,)`` its forcing. ``phi (2N, m)``: the phasors at ``c0``
        (advanced in place to ``c1``), ``R`` their turns."""
        full = isinstance(idx, slice)
        m = x.shape[1]
        L = c1 - c0
        v = self._chunk_noise()[2][c0:c1]
        we = self._we[:, c0:c1 - 1]
        if not full:
            v, we = v[:, idx], we[:, :, idx]
        small = self.n <= SMALL  # a few sub-environments: a block in a few whole-block products
        u = self._waves(phi, R, L, small)  # the forcing at columns c0..c1-1
        X = self._planar[c0:c1] if full else np.empty((L, SHIP_STATES, m))
        F = self._ship_F
        if u_prev is None:
            X[0] = x
        else:  # the transition into c0 (into column 0: the noise drawn first with the chunk)
            into = self._wb if c0 == 0 else self._we[:, c0 - 1]
            g = self._force(into if full else into[:, idx], u_prev)
            np.matmul(F, x, out=X[0])
            X[0] += g
        if L > 1:
            G = self._force(we, u[: L - 1])
            if small:  # x(k) = F^k x(0) + sum_j F^(k-1-j) g(j): two products for the block
                powers, toeplitz = self._ship_powers()
                n2 = SHIP_STATES * (L - 1)
                forcing = np.ascontiguousarray(G.transpose(1, 0, 2)).reshape(n2, m)
                rest = powers[:n2] @ X[0]
                rest += toeplitz[:n2, :n2] @ forcing
                X[1:] = rest.reshape(L - 1, SHIP_STATES, m)
            else:
                for k in range(1, L):
                    np.matmul(F, X[k - 1], out=X[k])
                    X[k] += G[:, k - 1]
        z = v * self._meas_std
        z += X[:, 0]
        if full:
            self.z[c0:c1, :, 0] = z
            self._x_front[:] = X[-1]
            self._u_front[:] = u[-1]
        else:
            self.z[c0:c1, idx, 0] = z
            self.state[c0:c1, idx] = X.transpose(0, 2, 1)
            self._x_front[:, idx] = X[-1]
            self._u_front[idx] = u[-1]

    def _force(self, w: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``(2, ..., m)``: the process noise ``w (noisy rows, ..., m)`` plus the waves' forcing
        ``u (..., m)`` complex (``u_0 + j u_1``)."""
        out = np.empty((SHIP_STATES, *u.shape))
        parts = (u.real, u.imag)
        for r in range(SHIP_STATES):
            if r in self._noise_rows:
                np.add(w[self._noise_rows.index(r)], parts[r], out=out[r])
            else:
                out[r] = parts[r]
        return out

    def _ship_powers(self):
        """``(P, T)``: ``P`` stacks ``F^1 .. F^(CHUNK-1)`` ``(2 (CHUNK-1), 2)``, ``T`` the block
        lower-triangular Toeplitz matrix of ``F^(k-1-j)`` ``(2 (CHUNK-1), 2 (CHUNK-1))``: the ship
        recursion of a block of columns as two products (built once)."""
        if self._powers is None:
            s, n = SHIP_STATES, CHUNK - 1
            Fp = [np.eye(s)]
            for _ in range(n):
                Fp.append(self._ship_F @ Fp[-1])
            k, j = np.tril_indices(n)
            T = np.zeros((n, n, s, s))
            T[k, j] = np.stack(Fp)[k - j]
            self._powers = (np.ascontiguousarray(np.concatenate(Fp[1:])), T.swapaxes(1, 2).reshape(s * n, s * n))
        return self._powers

    def _waves(self, phi: np.ndarray, R: np.ndarray, cols: int, small: bool = False) -> np.ndarray:
        """The forcing ``u (cols, m)`` of the phasors ``phi (2N, m)``, advanced in place by ``cols``
        columns; ``small``: all columns at once (a cumulative product), for a few sub-environments."""
        return (_wave_forcing_at_once if small else _wave_forcing)(phi, R, cols)

    def _extend(self) -> None:
        """Propagate the next block of columns of every sub-environment."""
        c0 = self._done
        c1 = min(CHUNK, c0 + self._block())
        self._run(slice(None), c0, c1, self._x_front, self._u_front, self._phi, self._R)
        self._done = c1

    def start(self, rng: np.random.Generator) -> None:
        """New episodes everywhere, at column 0."""
        if self.z is None:
            self.z = np.empty((CHUNK, self.n, 1), dtype=np.float32)
            self._planar = np.empty((CHUNK, SHIP_STATES, self.n))
            self.state = self._planar.transpose(0, 2, 1)
        self.col = 0
        self._done = 0
        self.reset(rng, slice(None))

    def reset(self, rng: np.random.Generator, idx: np.ndarray) -> None:
        """New episodes for the sub-environments ``idx`` (indices or ``slice(None)``) at the current column."""
        if not isinstance(idx, slice) and len(idx) == self.n and np.array_equal(idx, np.arange(self.n)):
            idx = slice(None)  # everyone (a synchronous autoreset): no gathers, the same numbers
        m0, gamma = self._draw_seas(rng, idx)
        full = isinstance(idx, slice)
        m = self.n if full else len(idx)
        c = self.col
        x0 = m0 + rng.standard_normal((m, self._prior_sqrt.shape[1])) @ self._prior_sqrt.T
        k = self._noise_sqrt.shape[1]
        _, e, v = self._chunk_noise()
        # The rest of the chunk's normals: the process noise's into the chunk's raw ones (turned
        # into the process noise at the refill, free since), the measurement noise's into place.
        ke = k * (CHUNK - 1 - c) * m
        raw = rng.standard_normal(out=e.reshape(-1)[:ke]).reshape(k, (CHUNK - 1 - c) * m)
        if full:
            rng.standard_normal(out=v[c:])
        else:
            v[c:, idx] = rng.standard_normal((CHUNK - c, m))
        end = self._done if self._done > c else min(CHUNK, c + self._block())  # propagated so far, or a first block
        x = np.ascontiguousarray(x0[:, :SHIP_STATES].T)
        if full and c == 0:
            self._process_noise(e=raw)
        else:
            w = self._noise_sqrt @ raw
            self._we[:, c:, idx] = w.reshape(len(self._noise_rows), CHUNK - 1 - c, m)
        phi = self._phasors(gamma, x0, idx)
        self._run(idx, c, end, x, None, phi, self._R if full else self._R[:, idx])
        if full:
            self._phi = phi
            self._done = end
        else:
            self._phi[:, idx] = phi

    def advance(self, rng: np.random.Generator) -> None:
        """One step for every sub-environment: a new block of columns when needed, a new chunk
        when the current one is used up."""
        self.col += 1
        if self.col == CHUNK:
            rng.standard_normal(out=self._normals)  # the chunk's: into column 0, the others, the measurements
            b, e, _ = self._chunk_noise()
            self._process_noise(b, e)
            self.col = self._done = 0
            self._extend()
        elif self.col >= self._done:
            self._extend()


BLOCK = 16
"""Columns propagated at a time (a chunk's random numbers are drawn at once, its columns
propagated a block at a time, when first needed)."""

SMALL = 16
"""Up to this many sub-environments (a single env: one) a block is a few whole-block products
(a cumulative product of the phasors, the ship recursion by its block Toeplitz matrix) and a
block is the whole chunk."""


def _rotations(rho: np.ndarray) -> np.ndarray:
    """``[rho; conj(rho)]`` ``(2N, ...)``: the turn per step of the phasors ``a`` and ``b``."""
    return np.ascontiguousarray(np.concatenate([rho, rho.conj()]))


def _wave_phasors(gamma: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """The phasors ``phi (2N, m)`` of :class:`ShipSimulator` from the coupling phasors ``gamma``
    ``(2, N)`` or ``(m, 2, N)`` and the states ``x0 (m, d)``."""
    m = x0.shape[0]
    p = np.empty((m, (x0.shape[1] - SHIP_STATES) // 2), dtype=complex)  # c + j s
    p.real = x0[:, SHIP_STATES + 1::2]
    p.imag = x0[:, SHIP_STATES::2]
    h = (gamma if gamma.ndim == 3 else gamma[None]) * p[:, None, :]  # (m, 2, N): gamma_ri p_i
    h0, h1 = h[:, 0].T, h[:, 1].T
    return np.ascontiguousarray(np.concatenate([0.5 * (h0 + 1j * h1), 0.5 * np.conj(h0 - 1j * h1)]))


def _wave_forcing(phi: np.ndarray, R: np.ndarray, cols: int) -> np.ndarray:
    """``u (cols, m)`` complex, ``u_0 + j u_1``: the sum of the phasors ``phi (2N, m)`` at ``cols``
    columns, turning them in place by ``R`` once per column. The sums run row by row (a
    reduction over the first axis), so a column's sum does not depend on the other columns."""
    n_rows, m = phi.shape
    u = np.zeros((cols, m), dtype=complex)
    if n_rows == 0:
        return u
    P = phi if phi.flags.c_contiguous else np.ascontiguousarray(phi)
    Pv, uv = P.view(np.float64), u.view(np.float64)  # [real, imag] of each column
    for k in range(cols):
        np.add.reduce(Pv, axis=0, out=uv[k])
        np.multiply(P, R, out=P)
    if P is not phi:
        phi[...] = P
    return u


def _wave_forcing_at_once(phi: np.ndarray, R: np.ndarray, cols: int) -> np.ndarray:
    """:func:`_wave_forcing` in two calls: the phasors of all ``cols`` columns by one cumulative
    product, their sums by one reduction (for a few columns of phasors)."""
    n_rows, m = phi.shape
    if n_rows == 0:
        return np.zeros((cols, m), dtype=complex)
    A = np.empty((cols + 1, n_rows, m), dtype=complex)
    A[0] = phi
    A[1:] = R
    np.multiply.accumulate(A, axis=0, out=A)
    phi[...] = A[cols]
    return np.add.reduce(A[:cols].view(np.float64), axis=1).view(complex)


def _column_space(S: np.ndarray) -> np.ndarray:
    """Drop the zero columns of a square root (states without noise draw no random numbers)."""
    keep = np.any(S != 0, axis=tuple(range(S.ndim - 1)))
    return np.ascontiguousarray(S[..., keep])


def sea_components(base_model: ShipModel, sea_kind: str) -> int:
    """Wave components of every episode of a sea kind."""
    if sea_kind == "paper":
        return base_model.n_components
    return RANDOM_SEA_COMPONENTS if sea_kind == "random" else IRREGULAR_SEA_COMPONENTS


