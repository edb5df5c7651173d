"""The ship-wave model: one linear Gauss-Markov system for the simulator and every filter.

Seed eq. (1)-(9). The ship obeys ``a q'' + b q' + c q = xi_e(t) + w(t)`` (eq. 1, 6), measured as
``z(k) = q(k) + v(k)`` (eq. 6), with the wave excitation ``xi_e(t) = sum_i A_i sin(w_ei t + b_i)``
(eq. 3, 5) at the encounter frequencies ``w_ei = |w_i - w_i^2 v cos(chi) / g|`` (eq. 4).

The excitation is the output of a harmonic exosystem: per component the two states
``s_i = A_i sin(w_ei t + b_i)`` and ``c_i = A_i cos(w_ei t + b_i)`` with ``s' = w c``, ``c' = -w s``.
Ship and wave states together form the time-invariant system (state ``x = [q, q', s_1, c_1, ...]``)

    x' = A x + G w(t),   A = [[0, 1, 0, 0, ...], [-c/a, -b/a, 1/a, 0, ...], blocks [[0, w_i], [-w_i, 0]]],
    G = [0, 1/a, 0, ...]^T,   E[w(t) w(s)] = q_c delta(t - s)   (white random force),

discretized exactly with sample period dt:

    F = expm(A dt),   Q = integral_0^dt expm(A s) G q_c G^T expm(A s)^T ds   (Van Loan, 1978),

    x(k+1) = F x(k) + w(k),  w(k) ~ N(0, Q),   z(k) = H x(k) + v(k),  v(k) ~ N(0, R),  H = [1, 0, 0, ...].

The initial state is ``x(0) ~ N(m0, P0)``: ship states ``N(initial_mean, diag(initial_var))``, wave
states at their known values ``[A_i sin b_i, A_i cos b_i]`` with zero variance, or, when
``wave_prior_var > 0``, unknown: ``N(0, wave_prior_var I)`` (an amplitude/phase that a filter must
estimate is nothing more than P0 > 0 on the wave states).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from ship_gym.checks import check_real
from ship_gym.errors import UserInputError
from ship_gym.waves import PAPER_SEA, encounter_frequency

SHIP_STATES = 2
"""The ship states [q, q'] come first in every state vector."""

SEA_FIELDS = ("amplitudes", "frequencies", "phases", "speed", "heading")
"""The fields of a :class:`ShipModel` that describe the sea (drawn per episode on random seas)."""


def _as_tuple(values) -> tuple[float, ...]:
    return tuple(float(v) for v in np.atleast_1d(np.asarray(values, dtype=float)).ravel())


@dataclass(frozen=True)
class LinearGaussianModel:
    """Discrete linear Gauss-Markov model ``x(k+1) = F x(k) + w``, ``z(k) = H x(k) + v``.

    ``F (n, n)``, ``H (m, n)``, ``Q (n, n)``, ``R (m, m)``, prior ``x(0) ~ N(m0 (n,), P0 (n, n))``.
    Each array may carry its own leading batch axis (one per environment) or be shared across the
    batch (numpy broadcasting); :attr:`batched` tells whether F is per environment.
    """

    F: np.ndarray
    H: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    m0: np.ndarray
    P0: np.ndarray

    @property
    def batched(self) -> bool:
        return self.F.ndim == 3

    @property
    def dim_x(self) -> int:
        return self.F.shape[-1]

    @property
    def dim_z(self) -> int:
        return self.H.shape[-2]

    @staticmethod
    def stack(models: "list[LinearGaussianModel]") -> "LinearGaussianModel":
        """One batched model from per-environment models of equal dimensions."""
        return LinearGaussianModel(
            *(np.stack([getattr(m, f.name) for m in models]) for f in dataclasses.fields(LinearGaussianModel))
        )

    def transition_power(self, h: int) -> np.ndarray:
        """``F^h``, the h-step transition of the h-step predictor ``x(k+h|k) = F^h x(k|k)``."""
        return np.linalg.matrix_power(self.F, h)


@dataclass(frozen=True)
class ShipModel:
    """Physical parameters of the continuous ship-wave model (seed eq. 1-9), defaults of Simulation I.

    Wave components are force amplitudes per unit virtual mass ``A_i`` (m/s^2 when a = 1), wave
    frequencies ``w_i`` (rad/s) and phases ``b_i`` (rad); ``speed`` v (m/s) and ``heading`` chi (rad)
    give the encounter frequencies of eq. (4).
    """

    a: float = 1.0
    b: float = 0.06
    c: float = 0.36
    amplitudes: tuple[float, ...] = PAPER_SEA["amplitudes"]
    frequencies: tuple[float, ...] = PAPER_SEA["frequencies"]
    phases: tuple[float, ...] = PAPER_SEA["phases"]
    speed: float = 0.0
    heading: float = 0.0
    process_noise: float = 0.25
    measurement_noise: float = 0.1
    dt: float = 0.5
    initial_mean: tuple[float, float] = (0.0, 0.0)
    initial_var: tuple[float, float] = (1.0, 1.0)
    wave_prior_var: float = 0.0
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False, hash=False)

    def __post_init__(self):
        for name in ("amplitudes", "frequencies", "phases", "initial_mean", "initial_var"):
            object.__setattr__(self, name, _as_tuple(getattr(self, name)))
        for name in ("a", "b", "c", "speed", "heading", "process_noise", "measurement_noise", "dt", "wave_prior_var"):
            object.__setattr__(self, name, float(check_real(name, getattr(self, name))))
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the first non-physical parameter."""
        values = dataclasses.asdict(self)
        values.pop("_cache")
        for name, value in values.items():
            if not np.all(np.isfinite(value)):
                raise UserInputError(f"{name} must be finite, got {value!r}")
        for label, value, positive in (("virtual mass a", self.a, True), ("damping b", self.b, False),
                                       ("restoring stiffness c", self.c, False)):
            if value < 0 or positive and value == 0:
                raise UserInputError(f"{label} must be {'>' if positive else '>='} 0, got {value}")
        if self.b == 0 and self.c == 0:
            raise UserInputError("b = c = 0 leaves the ship without damping or restoring force: the state diverges")
        if not (len(self.amplitudes) == len(self.frequencies) == len(self.phases)):
            raise UserInputError(
                "amplitudes, frequencies and phases need one entry per wave component, got lengths "
                f"{len(self.amplitudes)}, {len(self.frequencies)}, {len(self.phases)}"
            )
        for label, value in (("wave amplitudes", self.amplitudes), ("wave frequencies", self.frequencies),
                             ("ship speed", self.speed), ("process noise intensity", self.process_noise)):
            if np.any(np.less(value, 0)):
                unit = " rad/s" if label == "wave frequencies" else ""
                raise UserInputError(f"{label} must be >= 0{unit}, got {value}")
        for label, value in (("measurement noise variance R", self.measurement_noise), ("sample period dt", self.dt)):
            if value <= 0:
                raise UserInputError(f"{label} must be > 0, got {value}")
        if self.dt >= self.max_dt:
            raise UserInputError(f"sample period dt = {self.dt:g} s is too large: the ship's motion is lost between "
                                 f"samples and its discretization unstable from dt = pi / max(sqrt(c/a), b/a) = "
                                 f"{self.max_dt:.3g} s on (a, b, c = {self.a:g}, {self.b:g}, {self.c:g})")
        if len(self.initial_mean) != SHIP_STATES or len(self.initial_var) != SHIP_STATES:
            raise UserInputError("initial_mean and initial_var need two entries, for q and q'")
        if any(v < 0 for v in self.initial_var):
            raise UserInputError(f"initial_var must be >= 0, got {self.initial_var}")
        if self.wave_prior_var < 0:
            raise UserInputError(f"wave_prior_var must be >= 0, got {self.wave_prior_var}")

    @property
    def max_dt(self) -> float:
        """The bound of the sample period: ``pi / max(sqrt(c/a), b/a)``, the Nyquist limit of the
        ship's natural frequency (or of its damping rate, when that is faster). Beyond it the ship's
        motion aliases, and the exact discretization (:func:`van_loan`) loses its covariance to
        round-off long before it overflows."""
        return math.pi / max(math.sqrt(self.c / self.a), self.b / self.a)

    def ship_parameters(self) -> dict:
        """Every field but the sea's (a, b, c, noises, dt, prior): what stays when the sea changes."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "_cache" and k not in SEA_FIELDS}

    def replace(self, **changes) -> "ShipModel":
        """A copy with some parameters changed (``dataclasses.replace``), validated."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self) if f.init}
        if unknown:
            raise UserInputError(f"unknown ship model parameter(s): {', '.join(sorted(unknown))}")
        return dataclasses.replace(self, **changes)

    @property
    def n_components(self) -> int:
        return len(self.amplitudes)

    @property
    def dim_x(self) -> int:
        return SHIP_STATES + 2 * self.n_components

    @property
    def encounter_frequencies(self) -> np.ndarray:
        """Seed eq. (4), one per wave component (rad/s)."""
        return encounter_frequency(np.asarray(self.frequencies), self.speed, self.heading)

    def continuous(self) -> tuple[np.ndarray, np.ndarray, float]:
        """``(A, G, q_c)`` of ``x' = A x + G w`` with ``E[w w^T] = q_c delta``; ``G = [0, 1/a, 0, ...]^T``:
        the white random force enters the velocity equation."""
        G = np.zeros((self.dim_x, 1))
        G[1, 0] = 1.0 / self.a
        return continuous_matrix(self.a, self.b, self.c, self.encounter_frequencies), G, self.process_noise

    def wave_state(self, t: float = 0.0) -> np.ndarray:
        """The exosystem states ``[A_i sin(w_ei t + b_i), A_i cos(w_ei t + b_i)]`` at time t."""
        arg = self.encounter_frequencies * t + np.asarray(self.phases)
        amp = np.asarray(self.amplitudes)
        return np.stack([amp * np.sin(arg), amp * np.cos(arg)], axis=-1).ravel()

    def discretize(self) -> LinearGaussianModel:
        """The exact discrete model (cached: the dataclass is frozen)."""
        if "lgm" not in self._cache:
            A, G, qc = self.continuous()
            F, Q = van_loan(A, G * np.sqrt(qc), self.dt)
            n = self.dim_x
            H = np.zeros((1, n))
            H[0, 0] = 1.0
            R = np.array([[self.measurement_noise]])
            m0 = np.zeros(n)
            P0 = np.zeros((n, n))
            m0[:SHIP_STATES] = self.initial_mean
            P0[:SHIP_STATES, :SHIP_STATES] = np.diag(self.initial_var)
            if self.wave_prior_var > 0:
                P0[SHIP_STATES:, SHIP_STATES:] = self.wave_prior_var * np.eye(n - SHIP_STATES)
            else:
                m0[SHIP_STATES:] = self.wave_state(0.0)
            lgm = LinearGaussianModel(F, H, Q, R, m0, P0)
            for arr in dataclasses.astuple(lgm):
                arr.setflags(write=False)
            self._cache["lgm"] = lgm
        return self._cache["lgm"]

    def sea_vector(self) -> np.ndarray:
        """The episode's true sea as the flat array of ``info["sea"]`` (see :func:`sea_vectors`)."""
        return sea_vectors(self.amplitudes, self.frequencies, self.phases, self.speed, self.heading)

    @classmethod
    def from_sea_vector(cls, sea: np.ndarray, **params) -> "ShipModel":
        """Inverse of :meth:`sea_vector` (the other parameters from ``params``)."""
        sea = np.asarray(sea, dtype=float)
        if sea.ndim != 1 or (sea.size - 2) % 4 != 0:
            raise UserInputError(f"a sea vector has 2 + 4 n entries, got shape {sea.shape}")
        comps = sea[2:].reshape(-1, 4)
        return cls(
            amplitudes=comps[:, 0], frequencies=comps[:, 1], phases=comps[:, 2],
            speed=sea[0], heading=sea[1], **params,
        )


def sea_vectors(amplitudes, frequencies, phases, speed, heading) -> np.ndarray:
    """Flat sea arrays ``[v, chi, A_1, w_1, b_1, w_e1, A_2, w_2, b_2, w_e2, ...]``, batched over a
    leading axis if the inputs have one (amplitudes ``(n, N)``, speed ``(n,)``)."""
    amplitudes = np.asarray(amplitudes, dtype=float)
    frequencies = np.asarray(frequencies, dtype=float)
    speed = np.asarray(speed, dtype=float)
    heading = np.asarray(heading, dtype=float)
    we = encounter_frequency(frequencies, speed[..., None], heading[..., None])
    comps = np.stack([amplitudes, frequencies, np.broadcast_to(phases, amplitudes.shape), we], axis=-1)
    comps = comps.reshape(amplitudes.shape[:-1] + (-1,))
    return np.concatenate([speed[..., None], heading[..., None], comps], axis=-1)


def continuous_matrix(a: float, b: float, c: float, encounter_frequencies: np.ndarray) -> np.ndarray:
    """The system matrix A of the ship and its harmonic exosystem (module docstring).

    ``encounter_frequencies`` is ``(N,)`` or batched ``(n, N)``; A is ``(d, d)`` or ``(n, d, d)``.
    """
    we = np.asarray(encounter_frequencies, dtype=float)
    n_comp = we.shape[-1]
    d = SHIP_STATES + 2 * n_comp
    A = np.zeros(we.shape[:-1] + (d, d))
    A[..., 0, 1] = 1.0
    A[..., 1, 0] = -c / a
    A[..., 1, 1] = -b / a
    s = SHIP_STATES + 2 * np.arange(n_comp)
    A[..., 1, s] = 1.0 / a
    A[..., s, s + 1] = we
    A[..., s + 1, s] = -we
    return A


def sea_independent_part(base: ShipModel, n_components: int) -> LinearGaussianModel:
    """The discrete model of ``base``'s ship with ``n_components`` silent wave components (cached):
    its H, Q, R and P0 are those of every sea with that many components."""
    key = ("sea-independent", n_components)
    if key not in base._cache:
        base._cache[key] = base.replace(
            amplitudes=np.zeros(n_components), frequencies=np.ones(n_components), phases=np.zeros(n_components), speed=0.0,
        ).discretize()
    return base._cache[key]


def discretize_seas(base: ShipModel, amplitudes, frequencies, phases, speed, heading) -> LinearGaussianModel:
    """One discrete model per sea, batched: F ``(n, d, d)`` and m0 ``(n, d)``; H, Q, R, P0 shared.

    Q is shared because the noise drives only the ship states and A is block upper triangular
    (waves drive the ship, never the reverse), so ``Q = [[Q_ship, 0], [0, 0]]`` with ``Q_ship``
    fixed by a, b, c, q_c and dt alone. Equals ``ShipModel.discretize()`` sea by sea.
    """
    shared = sea_independent_part(base, np.shape(amplitudes)[-1])
    A = continuous_matrix(base.a, base.b, base.c, _encounter_batched(frequencies, speed, heading))
    F = expm_batched(A * base.dt)
    return LinearGaussianModel(F, shared.H, shared.Q, shared.R, seas_initial_mean(base, amplitudes, phases), shared.P0)


def _encounter_batched(frequencies, speed, heading) -> np.ndarray:
    """Seed eq. (4) of a batch of seas: ``frequencies (n, N)``, ``speed`` and ``heading (n,)``."""
    return encounter_frequency(np.asarray(frequencies, dtype=float), np.asarray(speed, dtype=float)[..., None],
                               np.asarray(heading, dtype=float)[..., None])


def discretize_sea_vectors(base: ShipModel, seas: np.ndarray) -> LinearGaussianModel:
    """:func:`discretize_seas` of flat sea vectors ``seas (n, 2 + 4 N)`` (the layout of
    ``info["sea"]``, :func:`sea_vectors`): the discrete model of each episode from its sea alone.

    Bit-identical to the env's own model of those episodes when the batch holds the same episodes
    as the env's reset did (the matrix exponential scales by the largest norm of its batch)."""
    seas = np.asarray(seas, dtype=float)
    if seas.ndim != 2 or seas.shape[1] < 2 or (seas.shape[1] - 2) % 4 != 0:
        raise UserInputError(f"sea vectors must be shaped (n, 2 + 4 N), got {seas.shape}")
    comps = seas[:, 2:].reshape(seas.shape[0], -1, 4)
    return discretize_seas(base, comps[..., 0], comps[..., 1], comps[..., 2], seas[:, 0], seas[:, 1])


def expm_batched(M: np.ndarray) -> np.ndarray:
    """Matrix exponential of a batch ``(n, d, d)`` by scaling and squaring of a Taylor series.

    ``expm(M) = T(M / 2^s)^(2^s)`` with the Taylor polynomial T of degree 18 evaluated by Horner's
    rule on ``||M / 2^s||_inf <= 1/2``: the truncation error is below ``0.5^19 / 19! ~ 1e-23``,
    so the result is exact to round-off (checked against ``scipy.linalg.expm`` in the tests).
    One batched matmul per term, which for thousands of small matrices is far cheaper than a
    per-matrix Pade solve.
    """
    M = np.asarray(M, dtype=float)
    norm = np.abs(M).sum(axis=-1).max(initial=0.0)
    s = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0 else 0
    X = M / 2.0**s
    eye = np.broadcast_to(np.eye(M.shape[-1]), M.shape)
    E = eye + X / 18.0
    for k in range(17, 0, -1):
        E = eye + (X @ E) / k
    for _ in range(s):
        E = E @ E
    return np.ascontiguousarray(E)


def van_loan(A: np.ndarray, L: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretization of ``x' = A x + L w``, ``E[w w^T] = I delta`` (Van Loan, 1978).

    ``expm([[-A, L L^T], [0, A^T]] dt) = [[., M12], [0, M22]]`` gives ``F = M22^T`` and
    ``Q = F M12``; Q is symmetrised against round-off.
    """
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = L @ L.T
    M[n:, n:] = A.T
    E = scipy.linalg.expm(M * dt)
    # C order everywhere: BLAS sums in an order that depends on the memory layout, and an env
    # must continue bit-identically after a pickle round trip (which stores C order).
    F = np.ascontiguousarray(E[n:, n:].T)
    Q = F @ E[:n, n:]
    return F, np.ascontiguousarray(0.5 * (Q + Q.T))


def psd_sqrt(P: np.ndarray) -> np.ndarray:
    """A square root ``S`` with ``S S^T = P`` for symmetric PSD P (batched), robust to singular P.

    Raises ValueError when P is not symmetric positive semi-definite (beyond round-off)."""
    P = np.asarray(P, dtype=float)
    if not np.allclose(P, np.swapaxes(P, -1, -2), rtol=1e-9, atol=1e-12):
        raise UserInputError("covariance matrix is not symmetric")
    vals, vecs = np.linalg.eigh(P)
    scale = np.maximum(np.abs(vals).max(axis=-1, keepdims=True), 1e-300)
    if np.any(vals < -1e-9 * scale):
        raise UserInputError(f"covariance matrix is not positive semi-definite (eigenvalue {vals.min():.3g})")
    return vecs * np.sqrt(np.clip(vals, 0.0, None))[..., None, :]


def simulate(
    model: LinearGaussianModel, n_episodes: int, n_steps: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Batched Monte Carlo draw of ``n_episodes`` trajectories of ``n_steps`` transitions.

    Returns ``states (n_episodes, n_steps + 1, n)`` and ``measurements (n_episodes, n_steps + 1, m)``:
    ``x(0) ~ N(m0, P0)``, ``x(k+1) = F x(k) + w(k)``, ``z(k) = H x(k) + v(k)`` for ``k = 0..n_steps``.
    A batched model must have ``n_episodes`` models.
    """
    if n_episodes < 1 or n_steps < 0:
        raise UserInputError(f"need n_episodes >= 1 and n_steps >= 0, got {n_episodes}, {n_steps}")
    if model.batched and model.F.shape[0] != n_episodes:
        raise UserInputError(f"batched model holds {model.F.shape[0]} models for {n_episodes} episodes")
    x = model.m0 + _mvn(psd_sqrt(model.P0), rng, n_episodes)
    states = np.empty((n_episodes, n_steps + 1, model.dim_x))
    states[:, 0] = x
    sq = psd_sqrt(model.Q)
    noise = _mvn(sq, rng, n_episodes, n_steps)
    for k in range(n_steps):
        x = _apply(model.F, x) + noise[:, k]
        states[:, k + 1] = x
    meas = _apply(model.H, states) + _mvn(psd_sqrt(model.R), rng, n_episodes, n_steps + 1)
    return states, meas


def _mvn(sqrt_cov: np.ndarray, rng: np.random.Generator, n: int, steps: int | None = None) -> np.ndarray:
    """Zero-mean Gaussian draws with covariance ``S S^T`` shaped (n, [steps,] dim)."""
    dim = sqrt_cov.shape[-1]
    e = rng.standard_normal((n, dim) if steps is None else (n, steps, dim))
    if sqrt_cov.ndim == 3:
        return np.einsum("bij,b...j->b...i", sqrt_cov, e)
    return e @ sqrt_cov.T


def _apply(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``M x`` for a batch of vectors x (n, d) or of sequences (n, T, d), M shared (r, d) or per batch (n, r, d)."""
    if M.ndim == 3:
        return np.einsum("bij,b...j->b...i", M, x)
    return x @ M.T


# ---------------------------------------------------------------------------------------------
# The same discretization by blocks: what the simulator propagates.
@dataclass(frozen=True)
class ShipWaveBlocks:
    """The exact discrete transition of the ship-wave model by its blocks, O(N) numbers per sea.

    With ``x = [x_s, x_w]`` (ship ``[q, q']``, waves ``[s_1, c_1, ..., s_N, c_N]``), A is block upper
    triangular (the waves drive the ship, never the reverse) and each wave component is a harmonic
    oscillator of its own, so

        F = expm(A dt) = [[ship, coupling], [0, diag(R_1, ..., R_N)]],   R_i = [[cos, sin], [-sin, cos]](w_ei dt):

    * ``ship`` ``(2, 2)``: ``expm(A_ship dt)``, the ship's own transition, the same for every sea;
    * ``coupling`` ``(..., 2, 2 N)``: the ship rows of F on the wave states, ``F[:2, 2:]``;
    * ``rotation`` ``(..., N)`` complex: ``exp(j w_ei dt)``, the wave blocks as phasors: the
      component ``p_i = c_i + j s_i`` advances as ``p_i(k+1) = rotation_i p_i(k)``.

    A leading batch axis (one sea per environment) is optional. :meth:`transition` assembles the
    dense F; it equals :meth:`ShipModel.discretize`'s (and :func:`discretize_seas`') F to round-off
    (the tests hold it to 1e-13). Built by :func:`discretize_blocks` / :func:`discretize_seas_blocks`.
    """

    ship: np.ndarray
    coupling: np.ndarray
    rotation: np.ndarray

    @property
    def n_components(self) -> int:
        return self.rotation.shape[-1]

    @property
    def dim_x(self) -> int:
        return SHIP_STATES + 2 * self.n_components

    def transition(self) -> np.ndarray:
        """The dense F ``(..., d, d)`` (O(d^2) memory per sea: for analysis and tests)."""
        batch, n, d = self.rotation.shape[:-1], self.n_components, self.dim_x
        F = np.zeros(batch + (d, d))
        F[..., :SHIP_STATES, :SHIP_STATES] = self.ship
        F[..., :SHIP_STATES, SHIP_STATES:] = self.coupling
        s = SHIP_STATES + 2 * np.arange(n)
        cos, sin = self.rotation.real, self.rotation.imag
        F[..., s, s] = cos
        F[..., s, s + 1] = sin
        F[..., s + 1, s] = -sin
        F[..., s + 1, s + 1] = cos
        return F

    def coupling_phasors(self) -> np.ndarray:
        """``gamma (..., 2, N)`` complex with ``coupling @ x_w = Re(gamma @ p)`` for the phasors
        ``p_i = c_i + j s_i``: ``gamma = coupling[:, c_i] - j coupling[:, s_i]``."""
        gamma = np.empty(self.coupling.shape[:-1] + (self.n_components,), dtype=complex)
        gamma.real, gamma.imag = self.coupling[..., 1::2], -self.coupling[..., 0::2]
        return gamma


COUPLING_CANCELLATION_LIMIT = 1.0e3
"""Above this ratio of the particular solution to the coupling block (a component near an
undamped resonance, or near zero frequency on a ship without restoring force), the coupling is
taken from the matrix exponential of the 4x4 ship-component system instead of the closed form."""


@functools.lru_cache(maxsize=64)
def ship_transition(a: float, b: float, c: float, dt: float) -> np.ndarray:
    """``expm(A_ship dt)`` ``(2, 2)`` of ``a q'' + b q' + c q = 0`` (cached, read-only)."""
    A = np.array([[0.0, 1.0], [-c / a, -b / a]])
    F = np.ascontiguousarray(scipy.linalg.expm(A * dt))
    F.setflags(write=False)
    return F


def wave_blocks(a: float, b: float, c: float, encounter_frequencies, dt: float) -> ShipWaveBlocks:
    """:class:`ShipWaveBlocks` of the ship (a, b, c) driven by components at ``encounter_frequencies``
    ``(N,)`` or batched ``(n, N)`` rad/s, in closed form: O(N) work per sea.

    For component i (frequency w, ``theta = w dt``), the ship rows of ``expm(A dt)`` on ``[s_i, c_i]``
    are ``X = P R_i - ship P``, where ``P`` is the ship's steady response to the component
    (``A_ship P - P Omega_i = -B``, B the input of ``s_i`` on ``q''``). In complex form, with the
    ship's frequency response ``g = (1, j w) / (c - a w^2 + j b w)``,

        X[:, s_i] + j X[:, c_i] = (exp(j theta) I - ship) g.

    Where that difference cancels badly (``|g| / |X| > COUPLING_CANCELLATION_LIMIT`` by the
    estimate ``|X| ~ dt / a``: near an undamped resonance or at w ~ 0 with c = 0), the block is taken
    from the exponential of the component's own 4x4 system instead.
    """
    we = np.asarray(encounter_frequencies, dtype=float)
    F_ss = ship_transition(float(a), float(b), float(c), float(dt))
    theta = we * dt
    rotation = np.empty(we.shape, dtype=complex)
    rotation.real, rotation.imag = np.cos(theta), np.sin(theta)
    # g_q = 1 / (c - a w^2 + j b w) = conj(d) / |d|^2, g_v = j w g_q, in real arithmetic
    w2 = we * we
    d_re, d_im = c - a * w2, b * we
    d2 = d_re * d_re + d_im * d_im
    bad = (a * a) * (1.0 + w2) >= (COUPLING_CANCELLATION_LIMIT * dt) ** 2 * d2
    if np.any(bad):
        d_re[bad], d_im[bad], d2[bad] = 1.0, 0.0, 1.0
    gq_re, gq_im = d_re / d2, -d_im / d2
    gv_re, gv_im = -we * gq_im, we * gq_re
    # Z_q = (rho - F00) g_q - F01 g_v,  Z_v = (rho - F11) g_v - F10 g_q
    cos, sin = rotation.real, rotation.imag
    X = np.empty(we.shape[:-1] + (SHIP_STATES, 2 * we.shape[-1]))
    c0, c1 = cos - F_ss[0, 0], cos - F_ss[1, 1]
    X[..., 0, 0::2] = c0 * gq_re - sin * gq_im - F_ss[0, 1] * gv_re
    X[..., 0, 1::2] = c0 * gq_im + sin * gq_re - F_ss[0, 1] * gv_im
    X[..., 1, 0::2] = c1 * gv_re - sin * gv_im - F_ss[1, 0] * gq_re
    X[..., 1, 1::2] = c1 * gv_im + sin * gv_re - F_ss[1, 0] * gq_im
    if np.any(bad):
        X_bad = expm_batched(continuous_matrix(a, b, c, we[bad][:, None]) * dt)[:, :SHIP_STATES, SHIP_STATES:]
        Xv = X.reshape(X.shape[:-1] + (we.shape[-1], 2))  # (..., 2, N, 2): [s_i, c_i] pairs
        Xv = np.moveaxis(Xv, -3, -2)  # (..., N, 2, 2)
        Xv[bad] = X_bad
    return ShipWaveBlocks(F_ss, X, rotation)


def discretize_blocks(model: ShipModel) -> ShipWaveBlocks:
    """The blocks of ``model.discretize().F`` (:class:`ShipWaveBlocks`), in O(N)."""
    return wave_blocks(model.a, model.b, model.c, model.encounter_frequencies, model.dt)


def discretize_seas_blocks(base: ShipModel, frequencies, speed, heading) -> ShipWaveBlocks:
    """The blocks of :func:`discretize_seas`' F for a batch of seas: ``frequencies (n, N)`` wave
    frequencies, ``speed`` and ``heading (n,)``; O(N) per sea where the dense F costs O(N^3)."""
    return wave_blocks(base.a, base.b, base.c, _encounter_batched(frequencies, speed, heading), base.dt)


def seas_initial_mean(base: ShipModel, amplitudes, phases) -> np.ndarray:
    """``m0 (n, d)`` of :func:`discretize_seas` without its F: the ship's prior mean, and the wave
    states ``[A_i sin b_i, A_i cos b_i]`` (zero when ``wave_prior_var > 0``: the sea is unknown)."""
    amplitudes = np.asarray(amplitudes, dtype=float)
    phases = np.asarray(phases, dtype=float)
    shared = sea_independent_part(base, amplitudes.shape[-1])
    m0 = np.broadcast_to(shared.m0, (amplitudes.shape[0], shared.dim_x)).copy()
    if base.wave_prior_var == 0:
        m0[:, SHIP_STATES::2] = amplitudes * np.sin(phases)
        m0[:, SHIP_STATES + 1::2] = amplitudes * np.cos(phases)
    return m0


# ---------------------------------------------------------------------------------------------
# A measured excitation: the ship driven by a known input held first-order between samples.
@functools.lru_cache(maxsize=64)
def first_order_hold(a: float, b: float, c: float, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(F, gamma_0, gamma_1)``: the exact discretization of ``a q'' + b q' + c q = u(t) + w(t)``
    (seed eq. 1, 6 with a known excitation ``u`` per unit virtual mass in place of the harmonic
    exosystem) when ``u`` is linear between its samples (a first-order hold):

        x(k+1) = F x(k) + gamma_0 u(k) + gamma_1 u(k+1) + w(k),   w(k) ~ N(0, Q_ship),

    from ``expm([[A, B, 0], [0, 0, 1], [0, 0, 0]] dt) = [[F, G1, G2], [0, 1, 1], [0, 0, 1]]`` (Franklin,
    Powell & Workman, *Digital Control of Dynamic Systems*, 3rd ed., sec. 6.3.2), ``B = [0, 1/a]``:
    ``x(k+1) = F x(k) + G1 u(k) + G2 (u(k+1) - u(k))``, so ``gamma_0 = G1 - G2``, ``gamma_1 = G2``.
    F is :func:`ship_transition`'s and ``Q_ship`` the ship block of every id's Q: the input is
    deterministic. Cached, read-only; ``gamma_*`` are ``(2,)``."""
    M = np.zeros((4, 4))
    M[0, 1] = 1.0
    M[1, 0], M[1, 1], M[1, 2] = -c / a, -b / a, 1.0 / a
    M[2, 3] = 1.0 / dt
    E = scipy.linalg.expm(M * dt)
    F = ship_transition(float(a), float(b), float(c), float(dt))
    g0 = np.ascontiguousarray(E[:SHIP_STATES, 2] - E[:SHIP_STATES, 3])
    g1 = np.ascontiguousarray(E[:SHIP_STATES, 3])
    for arr in (g0, g1):
        arr.setflags(write=False)
    return F, g0, g1
