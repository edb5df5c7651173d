"""``bayes``: the Bayes-optimal estimator that is not told the sea, as a Rao-Blackwellized particle filter.

Conditioned on a few scalars theta (the sea's frequencies, and the ship's speed and heading through
``u = v cos(chi)``, which only enter the encounter frequencies of eq. 4), the ship-wave model is
linear-Gaussian in the ship state and the wave states ``x = [q, q', s_1, c_1, ..., s_N, c_N]``:

    x(k+1) = F(theta) x(k) + w(k),  w ~ N(0, Q),     z(k) = H x(k) + v(k),  v ~ N(0, R),
    x(0) ~ N([m_ship; m_wave], blockdiag(P_ship, Sigma_wave(theta)))

(Q does not depend on the sea: the noise drives only the ship). The posterior is then a mixture of
Kalman filters over the posterior of theta, ``p(x(k) | z(0..k)) = sum_j w_j N(x_j(k|k), P_j(k|k))``:
each particle j carries theta_j and the Kalman filter of its model, and its weight follows the
innovation likelihood in log space,

    log w_j <- log w_j + log N(nu_j(k); 0, S_j(k)),   then normalised (log-sum-exp).

When the effective sample size ``1 / sum_j w_j^2`` falls below ``ess_threshold * P`` the particles of
that episode are resampled (systematic) and moved by the Liu-West kernel (Liu & West 2001) in an
unbounded transform phi of theta that keeps every parameter inside its prior support,

    phi_j <- a phi_{anc(j)} + (1 - a) phi_bar + sqrt(1 - a^2) L eps_j,   L L^T = Cov_w(phi),  eps ~ N(0, I),

which keeps the cloud's mean and covariance and stops it from collapsing onto a few values; a moved
particle keeps its Kalman filter's mean and covariance and continues with the F of its new theta.
The estimate is the mixture mean ``sum_j w_j x_j(k|k)``; on Predict ids the mixture of the h-step
predictions ``sum_j w_j e_0^T F_j^h x_j(k|k)``. On Forecast ids the action is, for every lead
l = 0..L, the Gaussian with the moments of the mixture of the particles' Kalman forecasts of q(k+l),

    m_jl = e_0^T F_j^l x_j(k|k),   v_jl = [F_j^l P_j(k|k) F_j^lT + sum_{i<l} F_j^i Q F_j^iT]_00,
    mean_l = sum_j w_j m_jl,       var_l = sum_j w_j (v_jl + (m_jl - mean_l)^2)

(``ship_gym.forecast.gaussian_forecast``), made, like the estimate, from the belief before it
resamples; on the paper sea (one particle) it is the matched Kalman filter's exact forecast.

Priors (the env's public ``task.sea_prior``; the particles are drawn from exactly the distributions
the env samples from, and the filter never reads an episode's sea):

* random sea: theta = (w_1 <= w_2 <= w_3, u), the frequencies sorted (the components are
  exchangeable, so the sorted triple loses nothing and the posterior has one mode instead of 3!);
  the wave states ``s_i = A sin(.)``, ``c_i = A cos(.)`` get the Gaussian prior of their second
  moments, ``N(0, E[A^2]/2 I)``;
* irregular sea: theta = (Hs, Tp, u); the 12 components follow from the env's own band
  construction (``ship_gym.waves.irregular_sea_components``), wave states ``N(0, A_i^2/2 I)``;
* paper sea: the sea is known, one particle, the exact prior: the filter is kalman-matched.

Computation. Every particle's filter is the full Kalman filter of its model, organised so that the
part that does not depend on theta is computed once. Write the ship state as ``x_s(k) = y(k) +
Psi(k) alpha``, with ``alpha`` the wave states in a frame that turns with the waves (``w(k) = C(k)
alpha``, C(k) a rotation per component) and y the ship driven by the noise alone, a 2-state model
that is the same for every theta: one shared gain sequence ``K_y(k), S_y(k)`` whitens the
measurements, ``eps(k) = z(k) - H y(k|k-1)``, per episode. The same filter applied to the wave
regressors gives ``g_j(k) = H D_j^-(k)``, ``D_j^-(k) = F_ss D_j(k-1) + F_sw,j C_j(k-1)``,
``D_j(k) = D_j^-(k) - K_y(k) g_j(k)^T``, and the measurement becomes a Bayesian linear regression
``eps(k) = g_j(k)^T alpha + eta(k)``, ``eta ~ N(0, S_y(k))`` white. Per particle and step:

    nu_j = eps - g_j^T alpha_j,   S_j = S_y + g_j^T P_j g_j,   alpha_j += P_j g_j nu_j / S_j,
    P_j -= (P_j g_j)(P_j g_j)^T / S_j,                 x_s,j(k|k) = y(k|k) + D_j(k) alpha_j,

which is algebraically the full-state Kalman filter (``kf_predict`` / ``kf_update`` of
:mod:`baselines.kalman` on ``F(theta)``: equal to round-off, tested), at the cost of one rank-one
update of the wave-state covariance instead of an ``F P F^T`` of the whole state. The forecast uses
the same split: particle j's covariance is ``blockdiag(P_y(k|k), 0) + [D_j; C] P_j [D_j; C]^T``, so
its lead-l moments are a shared ship part plus ``G_l alpha_j`` and ``G_l P_j G_l^T``, with the row
``G_l`` of ``e_0^T F_j^l [D_j; C]`` from a recursion over the leads (:meth:`BayesEstimator._lead_moments`);
the lead loop runs over blocks of environments small enough to stay in cache. The per-particle
blocks of F come in closed form (the particular solution of the ship driven by one harmonic:
``F_sw = Y Rot(w dt) - F_ss Y`` with ``Y`` from ``1 / (c - a w^2 + i b w)``), equal to the batched
matrix exponential of ``ship_gym.model`` to round-off, with that exponential as the fallback at an
undamped resonance. A move changes F_sw and the rotation of a particle, nothing else.

Shapes: state-major, the last two axes ``(n_envs, P)``: a step is a few dozen numpy expressions
over all episodes and particles at once (no Python loop over either). Randomness: one
``numpy.random.Generator`` per call, seeded from ``(seed, call number)``; every call draws the same
block for every episode whether or not it resamples, so an episode's output never depends on the
other rows' observations, and a run is bit-identical for the same inputs and seed (a call where no
episode resamples draws nothing: its generator is its own).
"""

from __future__ import annotations

import threading
from typing import NamedTuple

import numpy as np
from scipy.special import expit, ndtri

from baselines.estimators import batch_observation, episode_starts, output_columns
from baselines.kalman import GainSequence, innovation_loglik, log_sum_exp
from ship_gym.checks import check_count
from ship_gym.errors import UserInputError
from ship_gym.forecast import gaussian_forecast
from ship_gym.model import SHIP_STATES, ShipModel, continuous_matrix, expm_batched, sea_independent_part
from ship_gym.task import TaskSpec
from ship_gym.waves import encounter_frequency, irregular_sea_components

DEFAULT_PARTICLES = {"paper": 1, "random": 1024, "irregular": 64}
"""Particles per episode, from the convergence study (docs/baselines.md, benchmarks/bayes_convergence.py):
doubling them changes the MSE by less than 0.01 dB on these ids. The paper sea is known: one."""

SHRINKAGE = 0.998
"""Liu-West kernel shrinkage a (the kernel variance is (1 - a^2) times the cloud's); a and the ESS
threshold were picked from a grid on episodes of env seed 1, not the evaluation's."""

ESS_THRESHOLD = 0.5
"""Resample an episode's particles when their effective sample size drops below this fraction of P."""

DEFAULT_SEED = 0

FORECAST_BLOCK_BYTES = 8 << 20
"""The forecast runs over blocks of environments whose arrays take about this many bytes, so that
its passes over them, one a lead, hit the cache instead of memory."""

_TINY = 1e-12


def _split(a: np.ndarray, lead: tuple) -> np.ndarray:
    """A view of ``a`` with its leading axes reshaped to ``lead`` (the last two, ``(n, P)``, kept):
    never a copy (setting ``shape`` raises where a reshape would copy), so writes reach ``a``."""
    view = a.view()
    view.shape = tuple(lead) + a.shape[-2:]
    return view


def _couple(Fsw: np.ndarray, C: np.ndarray, out: np.ndarray, half: np.ndarray) -> np.ndarray:
    """``F_sw C`` of each component into ``out (2, N, 2, ...)``, ``[Fs cc - Fc ss, Fs ss + Fc cc]``
    (``Fsw (2, N, 2, ...)``, ``C = [cc, ss]``; ``half``: scratch)."""
    Fs, Fc = Fsw[:, :, 0], Fsw[:, :, 1]
    np.multiply(Fs, C[0], out=out[:, :, 0])
    out[:, :, 0] -= np.multiply(Fc, C[1], out=half)
    np.multiply(Fs, C[1], out=out[:, :, 1])
    out[:, :, 1] += np.multiply(Fc, C[0], out=half)
    return out


def _turn(a: np.ndarray, b: np.ndarray, rc: np.ndarray, rs: np.ndarray, t: np.ndarray, t2: np.ndarray) -> None:
    """``[a, b] <- [a rc - b rs, b rc + a rs]`` in place, each pair turned (``t``, ``t2``: scratch)."""
    np.multiply(a, rs, out=t)
    a *= rc
    a -= np.multiply(b, rs, out=t2)
    b *= rc
    b += t


# ---------------------------------------------------------------------------------------------
# theta: prior draws and the bounded transforms the moves live in
class _Interval:
    """A parameter on ``[lo, hi]`` moved as ``phi = logit((x - lo) / (hi - lo))``."""

    def __init__(self, lo: float, hi: float):
        if not hi > lo:
            raise UserInputError(f"a random parameter needs a range lo < hi, got [{lo}, {hi}]")
        self.lo, self.hi = float(lo), float(hi)

    def to_phi(self, x):
        p = np.clip((np.asarray(x, dtype=float) - self.lo) / (self.hi - self.lo), _TINY, 1 - _TINY)
        return np.log(p) - np.log1p(-p)

    def from_phi(self, phi):
        return self.lo + (self.hi - self.lo) * expit(phi)


def _cos_range(lo: float, hi: float) -> tuple[float, float]:
    """Range of cos over the heading interval [lo, hi]."""
    if hi - lo >= 2 * np.pi:
        return -1.0, 1.0
    ks = np.arange(np.ceil(lo / np.pi), np.floor(hi / np.pi) + 1)
    vals = np.cos(np.concatenate([[lo, hi], ks * np.pi]))
    return float(vals.min()), float(vals.max())


def _u_interval(speed: tuple, heading: tuple) -> _Interval:
    """The support of ``u = v cos(chi)`` for v and chi uniform on their ranges."""
    clo, chi = _cos_range(*heading)
    corners = [v * c for v in speed for c in (clo, chi)]
    return _Interval(min(corners), max(corners))


def _draw_u(rng: np.random.Generator, prior: dict, shape) -> np.ndarray:
    v = rng.uniform(*prior["speed"], size=shape)
    chi = rng.uniform(*prior["heading"], size=shape)
    return v * np.cos(chi)


class PaperSea:
    """The known sea of the paper ids: no unknown parameter, the model's own wave prior."""

    dim = 0

    def __init__(self, task: TaskSpec):
        model = task.model
        lgm = model.discretize()
        self.n_components = model.n_components
        self._we = np.asarray(model.encounter_frequencies, dtype=float)
        self._mean = np.asarray(lgm.m0[SHIP_STATES:], dtype=float)
        self._var = np.diag(lgm.P0)[SHIP_STATES::2].copy()

    def draw(self, rng, shape) -> np.ndarray:
        return np.zeros((0,) + tuple(shape))

    def components(self, phi: np.ndarray):
        shape = phi.shape[1:]
        we = np.broadcast_to(self._we.reshape((-1,) + (1,) * len(shape)), (self.n_components,) + shape)
        return we, self._var, self._mean

    def natural(self, phi: np.ndarray) -> dict:
        return {}


class RandomSea:
    """theta = (w_1 <= ... <= w_N, u): sorted wave frequencies (their gaps on the range moved as
    additive log-ratios, which keeps the order and the range) and ``u = v cos(chi)`` (a logit)."""

    def __init__(self, task: TaskSpec, wave_var: float | None = None):
        prior = task.sea_prior
        self.prior = prior
        self.n_components = int(prior["components"])
        self.lo, self.hi = (float(x) for x in prior["frequency"])
        if not self.hi > self.lo:
            raise UserInputError(f"the frequency range must have lo < hi, got {prior['frequency']}")
        self.u = _u_interval(prior["speed"], prior["heading"])
        self.dim = self.n_components + 1
        a0, a1 = (float(x) for x in prior["amplitude"])
        power = (a1**3 - a0**3) / (3 * (a1 - a0)) if a1 > a0 else a0**2  # E[A^2], A ~ U(a0, a1)
        self._var = np.full(self.n_components, power / 2 if wave_var is None else wave_var)

    def draw(self, rng: np.random.Generator, shape) -> np.ndarray:
        shape = tuple(shape)
        w = np.sort(rng.uniform(self.lo, self.hi, size=(self.n_components,) + shape), axis=0)
        return self.to_phi(w, _draw_u(rng, self.prior, shape))

    def to_phi(self, w, u) -> np.ndarray:
        t = (np.asarray(w, dtype=float) - self.lo) / (self.hi - self.lo)
        edges = np.concatenate([np.zeros((1,) + t.shape[1:]), t, np.ones((1,) + t.shape[1:])])
        gaps = np.maximum(np.diff(edges, axis=0), _TINY)
        return np.concatenate([np.log(gaps[:-1]) - np.log(gaps[-1:]), self.u.to_phi(u)[None]])

    def natural(self, phi: np.ndarray) -> dict:
        N = self.n_components
        logits = np.concatenate([phi[:N], np.zeros((1,) + phi.shape[1:])])
        gaps = np.exp(logits - logits.max(axis=0))
        gaps /= gaps.sum(axis=0)
        t = np.minimum(np.cumsum(gaps[:N], axis=0), 1.0)
        return {"frequencies": self.lo + (self.hi - self.lo) * t, "u": self.u.from_phi(phi[N])}

    def components(self, phi: np.ndarray):
        p = self.natural(phi)
        return encounter_frequency(p["frequencies"], p["u"], 0.0), self._var, None


class IrregularSea:
    """theta = (Hs, Tp, u), each moved as a logit on its range; the components (frequencies and
    Froude-Krylov force amplitudes) are the env's own, :func:`ship_gym.waves.irregular_sea_components`."""

    dim = 3

    def __init__(self, task: TaskSpec, wave_var: float | None = None):
        prior = task.sea_prior
        self.prior = prior
        self.n_components = int(prior["components"])
        self.hs = _Interval(*prior["hs"])
        self.tp = _Interval(*prior["tp"])
        self.u = _u_interval(prior["speed"], prior["heading"])
        self.stiffness = task.model.c
        self.gamma = float(prior["gamma"])
        self.draft = float(prior["draft"])
        self._fixed_var = wave_var

    def draw(self, rng: np.random.Generator, shape) -> np.ndarray:
        shape = tuple(shape)
        hs = rng.uniform(*self.prior["hs"], size=shape)
        tp = rng.uniform(*self.prior["tp"], size=shape)
        u = _draw_u(rng, self.prior, shape)
        return np.stack([self.hs.to_phi(hs), self.tp.to_phi(tp), self.u.to_phi(u)])

    def natural(self, phi: np.ndarray) -> dict:
        return {"hs": self.hs.from_phi(phi[0]), "tp": self.tp.from_phi(phi[1]), "u": self.u.from_phi(phi[2])}

    def components(self, phi: np.ndarray):
        p = self.natural(phi)
        freqs, _, amps = irregular_sea_components(p["hs"], p["tp"], self.n_components, stiffness=self.stiffness,
                                                  gamma=self.gamma, draft=self.draft)
        freqs, amps = np.moveaxis(freqs, -1, 0), np.moveaxis(amps, -1, 0)
        var = np.full_like(amps, self._fixed_var) if self._fixed_var is not None else amps**2 / 2
        return encounter_frequency(freqs, p["u"], 0.0), var, None


def sea_parameters(task: TaskSpec):
    """The unknowns of the id's sea kind (:class:`PaperSea`, :class:`RandomSea`, :class:`IrregularSea`).

    With ``wave_prior_var > 0`` in the model the env draws the wave states from ``N(0, var I)``
    (not from the amplitudes and phases): that Gaussian is then the exact prior."""
    var = task.model.wave_prior_var or None
    if task.design_sea_kind == "paper":
        return PaperSea(task)
    if task.design_sea_kind == "random":
        return RandomSea(task, var)
    if task.design_sea_kind == "irregular":
        return IrregularSea(task, var)
    raise UserInputError(f"bayes knows the paper, random and irregular seas, not {task.design_sea_kind!r}")


# ---------------------------------------------------------------------------------------------
# the per-particle blocks of F in closed form
def ship_block(model: ShipModel, steps: int = 1) -> np.ndarray:
    """``F_ss^steps``: the ship's own 2 x 2 transition (the same for every sea)."""
    return np.linalg.matrix_power(sea_independent_part(model, 1).F[:SHIP_STATES, :SHIP_STATES], steps)


def harmonic_blocks(model: ShipModel, we: np.ndarray, steps: int = 1,
                    rows: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(cos, sin, F_sw)`` of one harmonic component at encounter frequency ``we`` (any shape) over
    ``steps`` sample periods: the rotation ``[s, c](t + T) = [[cos, sin], [-sin, cos]] [s, c](t)``,
    ``cos = cos(we T)``, and the ship's response ``F_sw (rows, 2, *we.shape)`` (rows q, q' -- the
    first ``rows`` of them; columns s, c), the block ``expm(A T)[0:2, 2:4]`` of the discrete model.

    The ship ``a q'' + b q' + c q = s`` has the particular solution ``[q, q'] = Y [s, c]`` with
    ``Y = [[Re G, Im G], [-we Im G, we Re G]]``, ``G = 1 / (c - a we^2 + i b we)``, so ``x_s(T) =
    F_ss^steps (x_s(0) - Y w(0)) + Y w(T)`` and ``F_sw = Y Rot(we T) - F_ss^steps Y``. Where the ship
    is undamped and resonant (G undefined) the batched matrix exponential of the 4 x 4 block is used.
    Computed in the dtype of ``we`` (float32 or float64)."""
    return _harmonic(model, we, ((steps, rows, ship_block(model, steps)),))[0]


def _harmonic(model: ShipModel, we: np.ndarray, plan) -> list:
    """:func:`harmonic_blocks` for several ``(steps, rows, Fss)`` at once (one particular solution;
    ``Fss = ship_block(model, steps)``, which the estimator computes once rather than per move)."""
    we = np.asarray(we)
    if we.dtype not in (np.float32, np.float64):
        we = we.astype(float)
    a, b, c = model.a, model.b, model.c
    aw2, im = a * (we * we), b * we
    re = c - aw2
    mod2 = re * re + im * im
    tol = 1e-3 if we.dtype == np.float32 else 1e-9
    singular = mod2 <= (tol * (c + aw2 + im + 1.0)) ** 2  # c + a w^2 + b w + 1
    idx = np.nonzero(singular) if singular.any() else None
    Y = np.empty((2, 2) + we.shape, dtype=we.dtype)  # Y[r, col]
    with np.errstate(divide="ignore", invalid="ignore"):
        Gr, Gi = np.divide(re, mod2, out=Y[0, 0]), np.divide(-im, mod2, out=Y[0, 1])
    np.multiply(-we, Gi, out=Y[1, 0])
    np.multiply(we, Gr, out=Y[1, 1])
    out = []
    for steps, rows, Fss in plan:
        T = steps * model.dt
        arg = we * T
        cs, sn = np.cos(arg), np.sin(arg)
        # F[r] = [Y[r, 0] cs - Y[r, 1] sn, Y[r, 0] sn + Y[r, 1] cs] - Fss[r, 0] Y[0] - Fss[r, 1] Y[1],
        # evaluated left to right as written, every row and column at once
        Yc, Ys = Y[:rows] * cs, Y[:rows] * sn
        F = np.empty((rows, 2) + we.shape, dtype=we.dtype)
        np.subtract(Yc[:, 0], Ys[:, 1], out=F[:, 0])
        np.add(Ys[:, 0], Yc[:, 1], out=F[:, 1])
        FY = np.asarray(Fss, dtype=we.dtype)[:rows].reshape((rows, 2, 1) + (1,) * we.ndim) * Y  # Fss[r, s] Y[s, col]
        F -= FY[:, 0]
        F -= FY[:, 1]
        if idx is not None:
            E = expm_batched(continuous_matrix(a, b, c, we[idx].astype(float)[:, None]) * T)
            for r in range(rows):
                for col in range(2):
                    F[(r, col) + idx] = E[:, r, 2 + col]
        out.append((cs, sn, F))
    return out


# ---------------------------------------------------------------------------------------------
class BayesBelief(NamedTuple):
    """The state of :class:`BayesEstimator`, state-major with the last axes ``(n_envs, P)``
    (m = 2 N wave states, packed = m (m + 1) / 2, d = the number of unknowns):

    ``k (n,)`` step in the episode; ``calls`` predict calls so far (the random stream's position);
    ``yhat (2, n)`` the shared ship filter y(k|k); ``D (2, m, n, P)``; ``alpha (m, n, P)`` and
    ``Pa (packed, n, P)`` (upper triangle by rows) the wave-state posterior in the turning frame;
    ``C (2, N, n, P)`` cos and sin of that frame's angle; ``rot (2, N, n, P)`` cos and sin of one
    step's rotation; ``Fsw (2, N, 2, n, P)``; ``fh (N, 2, n, P)`` the first row of the h-step block
    (empty on Estimate ids); ``phi (d, n, P)`` the transformed unknowns; ``log_w (n, P)``.

    The arrays are updated in place by the next ``predict`` (copy a belief to keep it)."""

    k: np.ndarray
    calls: int
    yhat: np.ndarray
    D: np.ndarray
    alpha: np.ndarray
    Pa: np.ndarray
    C: np.ndarray
    rot: np.ndarray
    Fsw: np.ndarray
    fh: np.ndarray
    phi: np.ndarray
    log_w: np.ndarray


class BayesEstimator:
    """The Rao-Blackwellized particle filter of the module docstring as an SB3 ``PolicyPredictor``.

    ``particles`` per episode (default :data:`DEFAULT_PARTICLES` of the sea kind; the paper sea,
    whose sea is known, always runs one), ``shrinkage`` a and ``ess_threshold`` of the move, and the
    ``seed`` of its random stream. ``dtype`` of the particles' arrays: float32 by default when there
    is more than one particle (the ship filter, the weights and the unknowns stay float64), float64
    for one. ``sea``: the unknowns' parametrization (default :func:`sea_parameters` of the task; an
    object with ``dim``, ``n_components``, ``draw``, ``components`` and ``natural``). Not privileged:
    it is built from the task alone. On a Forecast id (``task.lead_steps > 0``) its action is the
    ``(n, 2, L + 1)`` Gaussian forecast of the module docstring (:meth:`forecast_moments`)."""

    privileged = False

    def __init__(self, task: TaskSpec, particles: int | None = None, *, seed: int = DEFAULT_SEED,
                 shrinkage: float = SHRINKAGE, ess_threshold: float = ESS_THRESHOLD, dtype=None, sea=None,
                 name: str = "bayes"):
        if task.family != "ship":
            raise UserInputError(f"{name} is a ship baseline; {task.env_id} is a {task.family} id")
        particles = check_count("particles", particles, allow_none=True)
        if not 0.0 < shrinkage <= 1.0:
            raise UserInputError(f"shrinkage must lie in (0, 1], got {shrinkage!r}")
        if not 0.0 <= ess_threshold <= 1.0:
            raise UserInputError(f"ess_threshold must lie in [0, 1], got {ess_threshold!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise UserInputError(f"seed must be a non-negative integer, got {seed!r}")
        self.name = name
        self.task = task
        self.env_id = task.env_id
        self.description = "Rao-Blackwellized particle filter over the unknown sea (not told the sea)"
        self.horizon_steps = int(task.horizon_steps)
        self.action_dim = 2 if self.horizon_steps == 0 else 1
        self.sea = sea_parameters(task) if sea is None else sea
        self.n_particles = 1 if self.sea.dim == 0 else int(particles or DEFAULT_PARTICLES[task.design_sea_kind])
        self.shrinkage = float(shrinkage)
        self.ess_threshold = float(ess_threshold)
        self.seed = int(seed)
        self.dtype = np.dtype(dtype or (np.float64 if self.n_particles == 1 else np.float32))
        if self.dtype not in (np.float32, np.float64):
            raise UserInputError(f"dtype must be float32 or float64, got {dtype!r}")
        model = task.model
        self.model = model
        N = self.sea.n_components
        self.n_components, self.m = N, 2 * N
        ship = sea_independent_part(model, N)
        s = slice(0, SHIP_STATES)
        self.Fss = np.ascontiguousarray(ship.F[s, s])
        self._Fss_list = [[float(v) for v in row] for row in self.Fss]
        self.m0_ship = ship.m0[s].copy()
        self.gains = GainSequence(self.Fss, ship.H[:, s], ship.Q[s, s], ship.R, ship.P0[s, s])
        self.h0 = ship_block(model, self.horizon_steps)[0] if self.horizon_steps else None
        m = self.m
        self._offsets = [i * m - i * (i - 1) // 2 for i in range(m)]
        self._packed = m * (m + 1) // 2
        h = self.horizon_steps
        self._plan = ((1, 2, ship_block(model, 1)),) + (((h, 1, ship_block(model, h)),) if h else ())
        self._h0_list = [float(v) for v in self.h0] if h else None
        self.lead_steps = int(task.lead_steps)
        if self.lead_steps:
            # e_0^T F_ss^l of every lead, and the ship's noise pushed through: sum_{i<l} e_0^T F_ss^i Q F_ss^iT e_0
            lead_rows = np.empty((self.lead_steps + 1, SHIP_STATES))
            lead_rows[0] = (1.0, 0.0)
            for lead in range(self.lead_steps):
                lead_rows[lead + 1] = lead_rows[lead] @ self.Fss
            noise = np.einsum("la,ab,lb->l", lead_rows, ship.Q[s, s], lead_rows)
            self._lead_rows = lead_rows
            self._lead_rows_list = [[float(v) for v in row] for row in lead_rows]
            self._lead_noise = np.concatenate([[0.0], np.cumsum(noise)[:-1]])
            # environments per block of the forecast: its arrays (the doubled packed covariance, V,
            # D, G, ... about packed + 9 m numbers a particle) within FORECAST_BLOCK_BYTES
            per_env = (self._packed + 9 * m) * self.n_particles * self.dtype.itemsize
            self.forecast_block = max(1, FORECAST_BLOCK_BYTES // per_env)
        self._scratch = (None, None)  # (n, thread) and its arrays: _work

    # -- belief ---------------------------------------------------------------------------------
    def initial_state(self, n: int) -> BayesBelief:
        N, m, P, d = self.n_components, self.m, self.n_particles, self.sea.dim
        f = self.dtype
        return BayesBelief(
            k=np.zeros(n, dtype=np.int64), calls=0, yhat=np.zeros((2, n)), D=np.zeros((2, m, n, P), f),
            alpha=np.zeros((m, n, P), f), Pa=np.zeros((self._packed, n, P), f), C=np.zeros((2, N, n, P), f),
            rot=np.zeros((2, N, n, P), f), Fsw=np.zeros((2, N, 2, n, P), f),
            fh=np.zeros((N, 2, n, P), f) if self.horizon_steps else np.zeros((0,), f),
            phi=np.zeros((d, n, P)), log_w=np.zeros((n, P)),
        )

    def _generator(self, calls: int, purpose: int) -> np.random.Generator:
        return np.random.default_rng([self.seed, calls, purpose])

    def _work(self, n: int) -> dict:
        """The scratch arrays of one ``predict`` for ``n`` environments, allocated once per n and
        thread (a call from another thread makes its own): the steps write their intermediates into
        them (``out=``) instead of allocating a few MB of temporaries a step. Few and reused, so that
        they stay in cache; nothing returned to the caller points into them."""
        owner = (n, threading.get_ident())
        key, work = self._scratch
        if key != owner:
            N, m, P, f = self.n_components, self.m, self.n_particles, self.dtype
            work = {"W": np.empty((2, N, 2, n, P), f), "tmp": np.empty((m, n, P), f), "buf": np.empty((m, n, P), f),
                    "s": np.empty((n, P), f), "nu": np.empty((n, P), f), "est": np.empty((2, n, P), f)}
            if self.lead_steps:
                r = min(n, self.forecast_block)
                work["blocks"] = {"Pa2": np.empty((self._packed, r, P), f), "V": np.empty((2, m, r, P), f),
                                  "tmp": np.empty((2, m, r, P), f), "G": np.empty((m, r, P), f),
                                  "rt": np.empty((m, r, P), f), "c": np.empty((r, P), f),
                                  "v": np.empty((r, P), f), "row": np.empty((r, P), f), "prod": np.empty((r, P), f)}
            self._scratch = (owner, work)
        return work

    def _set_blocks(self, b: BayesBelief, rows: np.ndarray, phi: np.ndarray):
        """rot, Fsw (and fh) of the particles of ``rows`` for their unknowns ``phi (d, r, P)``."""
        we, var, mean = self.sea.components(phi)
        blocks = _harmonic(self.model, np.asarray(we, dtype=self.dtype), self._plan)
        cs, sn, F = blocks[0]
        b.rot[0][:, rows] = cs
        b.rot[1][:, rows] = sn
        b.Fsw[..., rows, :] = F.swapaxes(1, 2)  # F (row, col, N, r, P) into Fsw (row, N, col, n, P)
        if self.horizon_steps:
            b.fh[..., rows, :] = blocks[1][2][0].swapaxes(0, 1)  # (col, N, r, P) into fh (N, col, n, P)
        return var, mean

    def _restart(self, b: BayesBelief, rows: np.ndarray, rng) -> None:
        """New episodes in ``rows``: particles from the prior, the wave states' prior, equal weights."""
        r, P = len(rows), self.n_particles
        phi = self.sea.draw(rng, (r, P))
        b.phi[:, rows] = phi
        var, mean = self._set_blocks(b, rows, phi)
        var_m = np.repeat(np.broadcast_to(var.reshape(var.shape + (1, 1)[: 3 - var.ndim]),
                                          (self.n_components, r, P)), 2, axis=0)
        b.alpha[:, rows] = 0.0 if mean is None else mean[:, None, None]
        b.Pa[:, rows] = 0.0
        for i, off in enumerate(self._offsets):
            b.Pa[off, rows] = var_m[i]
        b.D[:, :, rows] = 0.0
        b.C[0][:, rows] = 1.0
        b.C[1][:, rows] = 0.0
        b.log_w[rows] = -np.log(P)

    # -- the policy -----------------------------------------------------------------------------
    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        z, single = batch_observation(observation)
        n = z.shape[0]
        start = episode_starts(episode_start, state, n)
        if state is None:
            state = self.initial_state(n)
        if not isinstance(state, BayesBelief) or state.k.shape != (n,) or state.log_w.shape != (n, self.n_particles):
            raise UserInputError(f"{self.name}: state must be the BayesBelief this estimator returned for {n} "
                                 f"environments (or None)")
        b = state
        k = np.where(start, 0, b.k + 1)
        idx = np.flatnonzero(start)
        dim = self.sea.dim
        if idx.size:
            self._restart(b, idx, self._generator(b.calls, 0) if dim else None)
        rows = self.gains.index(k)
        f = self.dtype
        K = self.gains.K[rows, :, 0].T  # (2, n)
        S = self.gains.S[rows, 0, 0]  # (n,)
        F = self.Fss
        # the shared ship filter: y(k|k-1) and the whitened measurement eps(k)
        y = F @ b.yhat
        y[:, idx] = self.m0_ship[:, None]
        eps = z - y[0]
        # the regressors: D^-(k) = F_ss D(k-1) + F_sw C(k-1), zero at k = 0 (products through tmp)
        N, m, P = self.n_components, self.m, self.n_particles
        ws = self._work(n)
        tmp = ws["tmp"]
        half = tmp.reshape(2, N, n, P)
        W = _couple(b.Fsw, b.C, ws["W"], half).reshape(2, m, n, P)
        D0, D1 = b.D[0], b.D[1]
        (f00, f01), (f10, f11) = self._Fss_list
        g = W[0]  # H D^-(k), (m, n, P)
        g += np.multiply(D0, f00, out=tmp)
        g += np.multiply(D1, f01, out=tmp)
        D1 *= f11  # D1 becomes row 1 of D^-(k)
        D1 += np.multiply(D0, f10, out=tmp)
        D1 += W[1]
        if idx.size:
            g[:, idx] = 0.0
            D1[:, idx] = 0.0
        # the frame turns: C(k) = Rot C(k-1), C(0) = I
        _turn(b.C[0], b.C[1], b.rot[0], b.rot[1], half[0], half[1])
        if idx.size:
            b.C[0][:, idx] = 1.0
            b.C[1][:, idx] = 0.0
        # the regression update of each particle's wave states
        u = self._pa_times(b.Pa, g, W[1], ws["buf"])  # W[1] is spent
        s = np.einsum("mnp,mnp->np", g, u, out=ws["s"])
        s += S.astype(f)[:, None]
        nu = np.einsum("mnp,mnp->np", g, b.alpha, out=ws["nu"])
        np.subtract(eps.astype(f)[:, None], nu, out=nu)
        log_w = b.log_w
        log_w += innovation_loglik(nu[..., None].astype(float), s[..., None, None].astype(float))
        log_w -= log_sum_exp(log_w, axis=-1)
        u /= s
        alpha = b.alpha
        alpha += np.multiply(u, nu, out=tmp)
        self._pa_downdate(b.Pa, u, s, tmp, ws["buf"])
        np.multiply(g, (1.0 - K[0]).astype(f)[:, None], out=D0)
        D1 -= np.multiply(K[1].astype(f)[:, None], g, out=tmp)
        yhat = y + K * eps
        # the mixture estimate
        w = np.exp(log_w)
        if self.lead_steps:
            forecast = gaussian_forecast(*self._forecast(yhat, k, b, w, ws))
        elif self.horizon_steps == 0:
            est = yhat + (w * np.einsum("rmnp,mnp->rnp", b.D, alpha, out=ws["est"])).sum(axis=-1)
        else:
            h00, h01 = self._h0_list
            G = np.multiply(D0, h00, out=u)  # u is spent
            G += np.multiply(D1, h01, out=tmp)
            G2 = G.reshape(N, 2, n, P)
            frame = b.C.swapaxes(0, 1)  # (N, 2, n, P): [cc, ss] of each component
            pair = tmp.reshape(N, 2, n, P)
            G2 += np.multiply(b.fh[:, 0, None], frame, out=pair)  # + [fs cc, fs ss]
            np.multiply(b.fh[:, 1, None], frame, out=pair)  # [fc cc, fc ss]
            G2[:, 0] -= pair[:, 1]  # - fc ss
            G2[:, 1] += pair[:, 0]  # + fc cc
            est = (self.h0 @ yhat + (w * np.einsum("mnp,mnp->np", G, alpha, out=ws["est"][0])).sum(axis=-1))[None]
        if dim and P > 1:
            self._resample(b, w, b.calls)
        new = b._replace(k=k, calls=b.calls + 1, yhat=yhat, log_w=log_w)
        if self.lead_steps:
            return (forecast[0] if single else forecast), new
        return output_columns(est, single), new

    def _pa_times(self, Pa: np.ndarray, g: np.ndarray, u: np.ndarray, buf: np.ndarray) -> np.ndarray:
        """``P g`` of the packed symmetric wave covariances: ``(m, n, P)`` (into ``u``; ``buf`` scratch)."""
        m = self.m
        for i, off in enumerate(self._offsets):
            row = Pa[off:off + m - i]  # P[i, i:]
            np.einsum("jnp,jnp->np", row, g[i:], out=u[i])
        for i, off in enumerate(self._offsets[:-1]):
            below, into = buf[i + 1:], u[i + 1:]
            np.multiply(Pa[off + 1:off + m - i], g[i], out=below)  # P[i, j] g_i into u_j, j > i
            np.add(into, below, out=into)  # (u[i + 1:] += below, without the slice's write-back)
        return u

    def _pa_downdate(self, Pa: np.ndarray, k: np.ndarray, s: np.ndarray, ks: np.ndarray, buf: np.ndarray) -> None:
        """``P -= (P g)(P g)^T / S`` in place, with ``k = P g / S``: ``P_ij -= k_i k_j S`` (``ks``, ``buf``:
        scratch)."""
        m = self.m
        ks = np.multiply(k, s, out=ks)
        for i, off in enumerate(self._offsets):
            row = Pa[off:off + m - i]
            np.subtract(row, np.multiply(k[i:], ks[i], out=buf[i:]), out=row)

    # -- the forecast ----------------------------------------------------------------------------
    def _ship_forecast(self, yhat: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The parts of the forecast every particle shares, ``(L + 1, n)`` each: ``h_l y(k|k)`` and
        ``h_l P_y(k|k) h_l^T + sum_{i<l} h_i Q_ss h_i^T`` (:meth:`_lead_moments`)."""
        H = self._lead_rows
        Py = self.gains.P_post[self.gains.index(k)]  # (n, 2, 2)
        return H @ yhat, np.einsum("la,nab,lb->ln", H, Py, H) + self._lead_noise[:, None]

    def _lead_moments(self, ship: tuple, b: BayesBelief, cols: slice, ws: dict):
        """Each particle's Gaussian forecast of ``q(k + l)`` for the environments ``cols``, lead by
        lead, given the shared parts ``ship`` (:meth:`_ship_forecast`): yields ``(l, ship_mean,
        ship_var, c, v)`` with the shared parts of the block (``(r,)``) and the particles' own
        ``c, v (r, P)`` (scratch, overwritten at the next lead), so that particle j forecasts
        ``N(ship_mean + c_j, ship_var + v_j)``.

        Row 0 of ``F_j^l`` is ``[h_l, f_l]``: ``h_l = e_0^T F_ss^l``, the same for every theta, and
        ``f_{l+1} = h_l F_sw + f_l Rot`` on the wave states (the blocks of ``F^{l+1} = F^l F``).
        Particle j's whole state is ``x_j = [y(k|k); 0] + T alpha_j``, ``T = [D_j; C]``, with
        covariance ``blockdiag(P_y(k|k), 0) + T Pa_j T^T`` (the shared ship filter's error is
        uncorrelated with the wave states', constant in the turning frame), so with the coefficient
        of alpha_j in ``e_0^T F_j^l x_j``, ``G_l = h_l D_j + f_l C``,

            m_jl = h_l y(k|k) + G_l alpha_j,
            v_jl = h_l P_y(k|k) h_l^T + sum_{i<l} h_i Q_ss h_i^T + G_l Pa_j G_l^T,

        which are ``e_0^T F_j^l x_j`` and ``[F_j^l P_j F_j^lT + sum_{i<l} F^i Q F^iT]_00`` (Q drives the
        ship only). C and Rot are rotations of each component's pair and commute, which gives

            G_0 = D_j[0],   G_{l+1} = G_l Rot + h_l V_j,   V_j = F_ss D_j + F_sw C - D_j Rot,

        V_j once per step; per lead a rotation, two scaled adds and one packed quadratic form."""
        N = self.n_components
        D, alpha, Pa, C, rot, Fsw = (a[..., cols, :] for a in (b.D, b.alpha, b.Pa, b.C, b.rot, b.Fsw))
        r = D.shape[-2]
        blk = {key: a[..., :r, :] for key, a in ws["blocks"].items()}  # scratch of this block's size
        ship_mean, ship_var = ship[0][:, cols], ship[1][:, cols]
        # V = F_ss D + F_sw C - D Rot (as predict's W = F_sw C(k-1), one frame later)
        V, tmp = blk["V"], blk["tmp"]
        half = _split(tmp[0], (2, N))
        V4 = _couple(Fsw, C, _split(V, (2, N, 2)), half)
        rc, rs = rot[0], rot[1]
        for row, (f0, f1) in zip(V, self._Fss_list):
            row += np.multiply(D[0], f0, out=tmp[0])
            row += np.multiply(D[1], f1, out=tmp[0])
        D4 = _split(D, (2, N, 2))
        V4[:, :, 0] -= np.multiply(D4[:, :, 0], rc, out=half)  # D Rot: [a, b] -> [a cos - b sin, a sin + b cos]
        V4[:, :, 0] += np.multiply(D4[:, :, 1], rs, out=half)
        V4[:, :, 1] -= np.multiply(D4[:, :, 0], rs, out=half)
        V4[:, :, 1] -= np.multiply(D4[:, :, 1], rc, out=half)
        # Pa with its off-diagonal entries doubled: G Pa G^T = sum_i G_i sum_{j >= i} Pa2_ij G_j
        Pa2 = np.multiply(Pa, 2.0, out=blk["Pa2"])
        for off in self._offsets:
            Pa2[off] = Pa[off]
        G, rt = blk["G"], blk["rt"]
        G[...] = D[0]
        G2, rt2 = _split(G, (N, 2)), _split(rt, (N, 2))
        last = self.lead_steps
        for lead, (h0, h1) in enumerate(self._lead_rows_list):
            c = np.einsum("mnp,mnp->np", G, alpha, out=blk["c"])
            v = self._quadratic(Pa2, G, blk["v"], blk["row"])
            yield lead, ship_mean[lead], ship_var[lead], c, v
            if lead < last:  # G <- G Rot + h_l V
                _turn(G2[:, 0], G2[:, 1], rc, rs, rt2[:, 1], rt2[:, 0])
                G += np.multiply(V[0], h0, out=rt)
                G += np.multiply(V[1], h1, out=rt)

    def _quadratic(self, Pa2: np.ndarray, G: np.ndarray, out: np.ndarray, row: np.ndarray) -> np.ndarray:
        """``G Pa G^T (r, P)`` from the doubled packed covariance ``Pa2`` (into ``out``; ``row`` scratch)."""
        m = self.m
        for i, off in enumerate(self._offsets):
            t = np.einsum("jnp,jnp->np", Pa2[off:off + m - i], G[i:], out=row)
            if i == 0:
                np.multiply(G[0], t, out=out)
            else:
                t *= G[i]
                out += t
        return out

    def _blocks(self, n: int):
        """The environments in blocks of :attr:`forecast_block` (the forecast's working set then
        stays in cache across its leads)."""
        return [slice(i, min(i + self.forecast_block, n)) for i in range(0, n, self.forecast_block)]

    def _forecast(self, yhat: np.ndarray, k: np.ndarray, b: BayesBelief, w: np.ndarray,
                  ws: dict) -> tuple[np.ndarray, np.ndarray]:
        """The moment-matched mixture ``(mean, var)``, each ``(n, L + 1)``, of the particles' forecasts
        (weights ``w (n, P)``): ``mean_l = sum_j w_j m_jl``, ``var_l = sum_j w_j (v_jl + (m_jl - mean_l)^2)``;
        the shared parts are added outside the sums (they move every particle alike)."""
        n = yhat.shape[1]
        mean, var = np.empty((n, self.lead_steps + 1)), np.empty((n, self.lead_steps + 1))
        wf = w.astype(self.dtype)
        ship = self._ship_forecast(yhat, k)
        for cols in self._blocks(n):
            wc = wf[cols]
            prod = ws["blocks"]["prod"][:wc.shape[0]]
            for lead, ship_mean, ship_var, c, v in self._lead_moments(ship, b, cols, ws):
                cbar = np.multiply(wc, c, out=prod).sum(axis=-1)
                dev = np.subtract(c, cbar[:, None], out=c)
                dev *= dev
                dev += v
                mean[cols, lead] = ship_mean + cbar
                var[cols, lead] = ship_var + np.multiply(wc, dev, out=prod).sum(axis=-1)
        return mean, var

    def _check_forecasting(self, state) -> None:
        if not self.lead_steps:
            raise UserInputError(f"{self.name}: {self.env_id} is not a forecast id: it declares no lead times")
        if not isinstance(state, BayesBelief) or state.log_w.shape[-1] != self.n_particles:
            raise UserInputError(f"{self.name}: state must be a BayesBelief this estimator returned")

    def forecast_moments(self, state: BayesBelief) -> tuple[np.ndarray, np.ndarray]:
        """``(mean, var)`` of the mixture forecast of ``q(k + l)``, each ``(n, L + 1)``, for the belief
        ``state`` as it stands. ``predict`` returns the forecast of the belief before it resamples
        (as the estimate): the two agree wherever no episode resampled at that call."""
        self._check_forecasting(state)
        return self._forecast(state.yhat, state.k, state, np.exp(state.log_w), self._work(state.k.shape[0]))

    def particle_forecasts(self, state: BayesBelief) -> tuple[np.ndarray, np.ndarray]:
        """Each particle's forecast ``(m_jl, v_jl)``, each ``(n, P, L + 1)`` float64 (for analysis)."""
        self._check_forecasting(state)
        n, P = state.log_w.shape
        mean, var = np.empty((n, P, self.lead_steps + 1)), np.empty((n, P, self.lead_steps + 1))
        ws, ship = self._work(n), self._ship_forecast(state.yhat, state.k)
        for cols in self._blocks(n):
            for lead, ship_mean, ship_var, c, v in self._lead_moments(ship, state, cols, ws):
                mean[cols, :, lead] = ship_mean[:, None] + c
                var[cols, :, lead] = ship_var[:, None] + v
        return mean, var

    def _resample(self, b: BayesBelief, w: np.ndarray, calls: int) -> None:
        """Systematic resampling and the Liu-West move for the episodes whose ESS is low. The draws
        are the same block for every call (uniforms for the systematic offsets and the kernel), so
        that one episode's randomness never depends on another's weights: the call's generator
        (``_generator(calls, 1)``) is its own, so a call where no episode resamples draws nothing."""
        n, P = w.shape
        d = self.sea.dim
        ess = 1.0 / (w * w).sum(axis=-1)
        rows = np.flatnonzero(ess < self.ess_threshold * P)
        if rows.size == 0:
            return
        rng = self._generator(calls, 1)
        uniforms = rng.random((d, n, P), dtype=np.float32)[:, rows]
        offsets = rng.random(n)
        r = rows.size
        wr = w[rows]
        phi = b.phi[:, rows]  # (d, r, P)
        mean = np.sum(phi * wr, axis=-1)  # (d, r)
        dev = phi - mean[..., None]
        V = np.einsum("arp,brp->rab", dev * wr, dev)
        V += (1e-12 * np.trace(V, axis1=1, axis2=2) / d + 1e-300)[:, None, None] * np.eye(d)
        L = np.linalg.cholesky(V)
        # systematic resampling, one offset per episode, vectorised by shifting each row by its index
        cum = np.cumsum(wr, axis=-1)
        cum[:, -1] = 1.0
        pos = (offsets[rows, None] + np.arange(P)) / P
        shift = np.arange(r)[:, None]
        anc = np.searchsorted((cum + shift).ravel(), (pos + shift).ravel(), side="right").reshape(r, P)
        anc = np.minimum(anc - shift * P, P - 1)
        flat = (rows[:, None] * P + anc).ravel()  # the ancestors in the flattened (n P) axis
        for arr in (b.D, b.alpha, b.Pa, b.C):  # the filters follow their ancestors (clip: flat is in range)
            lead = arr.shape[:-2]
            heirs = np.take(arr.reshape(lead + (n * P,)), flat, axis=-1, mode="clip")
            arr[..., rows, :] = heirs.reshape(lead + (r, P))
        eps = ndtri(np.clip(uniforms.astype(float), 1e-9, 1 - 1e-9))
        a = self.shrinkage
        moved = (a * phi[:, shift, anc] + (1 - a) * mean[..., None]
                 + np.sqrt(1 - a * a) * np.einsum("rab,brp->arp", L, eps))
        b.phi[:, rows] = moved
        self._set_blocks(b, rows, moved)
        b.log_w[rows] = -np.log(P)

    # -- analysis -------------------------------------------------------------------------------
    def weights(self, state: BayesBelief) -> np.ndarray:
        """The particles' normalised weights ``(n, P)``."""
        return np.exp(state.log_w)

    def parameters(self, state: BayesBelief) -> dict:
        """The particles' unknowns in their natural units, each ``(..., n, P)``."""
        return self.sea.natural(state.phi)

    def particle_means(self, state: BayesBelief) -> np.ndarray:
        """Each particle's ship mean x_s,j(k|k) = y(k|k) + D_j alpha_j, ``(2, n, P)``."""
        return state.yhat[:, :, None] + np.einsum("rmnp,mnp->rnp", state.D, state.alpha)

    def particle_gaussians(self, state: BayesBelief) -> tuple[np.ndarray, np.ndarray]:
        """Each particle's Gaussian over the whole state ``[q, q', s_1, c_1, ..., s_N, c_N]`` (the
        order of ``ship_gym.model``): ``x_j = [y(k|k); 0] + T_j alpha_j`` and ``P_j = blockdiag(P_y(k|k), 0)
        + T_j Pa_j T_j^T`` with ``T_j = [D_j; C]``, C the frame's rotation per component; ``(n, P, d)``
        and ``(n, P, d, d)`` float64 (dense, for analysis and tests)."""
        N, m = self.n_components, self.m
        n, P = state.log_w.shape
        Pa = np.zeros((m, m, n, P))
        rows, cols = np.triu_indices(m)
        Pa[rows, cols] = state.Pa
        Pa[cols, rows] = state.Pa
        T = np.zeros((SHIP_STATES + m, m, n, P))
        T[:SHIP_STATES] = state.D
        cc, ss = state.C[0], state.C[1]
        i = np.arange(N)
        T[SHIP_STATES + 2 * i, 2 * i], T[SHIP_STATES + 2 * i, 2 * i + 1] = cc, ss  # w_s = cos a_s + sin a_c
        T[SHIP_STATES + 2 * i + 1, 2 * i], T[SHIP_STATES + 2 * i + 1, 2 * i + 1] = -ss, cc  # w_c = -sin a_s + cos a_c
        x = np.einsum("dmnp,mnp->npd", T, state.alpha)
        x[..., :SHIP_STATES] += state.yhat.T[:, None]
        cov = np.einsum("amnp,mlnp,blnp->npab", T, Pa, T)
        cov[..., :SHIP_STATES, :SHIP_STATES] += self.gains.P_post[self.gains.index(state.k)][:, None]
        return x, cov


__all__ = ["DEFAULT_PARTICLES", "ESS_THRESHOLD", "SHRINKAGE", "BayesBelief", "BayesEstimator", "harmonic_blocks",
           "sea_parameters"]
