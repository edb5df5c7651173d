"""Batched numpy Kalman core: pure predict/update functions, the h-step predictor and shared gains.

The model is the discrete Gauss-Markov system of ``ship_gym.model`` (seed eq. 6/8 with the wave
excitation of eq. 3-5/9 as a harmonic exosystem, discretized exactly):

    x(k+1) = F x(k) + w(k),   w ~ N(0, Q),        z(k) = H x(k) + v(k),   v ~ N(0, R),
    x(0) ~ N(m0, P0).

The Kalman filter (Kalman 1960) computes the conditional mean x(k|k) = E[x(k) | z(0..k)] and its
covariance P(k|k), the minimum mean-square-error estimate the seed calls x_hat(k/k) (Section II)::

    predict   x(k|k-1) = F x(k-1|k-1),            P(k|k-1) = F P(k-1|k-1) F^T + Q
    update    nu(k) = z(k) - H x(k|k-1),          S(k) = H P(k|k-1) H^T + R
              K(k)  = P(k|k-1) H^T S(k)^-1,       x(k|k) = x(k|k-1) + K(k) nu(k)
              P(k|k) = (I - K H) P(k|k-1) (I - K H)^T + K R K^T              (Joseph form)

The Joseph form is algebraically equal to ``(I - K H) P`` but is a sum of two PSD terms, so P stays
symmetric positive semi-definite under round-off (each function also symmetrises its result).
The innovation is white Gaussian, ``nu(k) ~ N(0, S(k))`` under the model: its log-density is the
likelihood the adaptive (Lainiotis) bank weights hypotheses with.

h-step prediction (seed Simulation II): ``x(k+h|k) = F^h x(k|k)``,
``P(k+h|k) = F^h P(k|k) (F^h)^T + sum_{j=0}^{h-1} F^j Q (F^j)^T``.

Shapes. Every function broadcasts over leading batch axes: ``x (..., d)``, ``P (..., d, d)``,
``F (..., d, d)``, ``z (..., m)``. One shared model with many environments is ``F (d, d)`` with
``x (n_envs, d)``; per-environment models are ``F (n_envs, d, d)``; a bank of hypotheses adds its
axis in front.

Shared gains. P(k|k-1), S(k), K(k) do not depend on the data (the Riccati recursion above uses
F, H, Q, R, P0 only), so environments that share those share one gain sequence:
:class:`GainSequence` computes it once, and a step of the whole batch is one matmul for the means
``F x`` plus an elementwise ``x + K(k) nu``. This still holds when the environments' F differ,
provided the covariance lives on a subspace where their F agree: on a ship sea the wave states of
the matched (clairvoyant) filter are known exactly (P0 = 0 there) and receive no process noise
(A is block upper triangular: waves drive the ship, never the reverse), so ``P = [[P_ship, 0],
[0, 0]]`` for every k and ``F P F^T`` involves only the ship columns of F, which are the same
for every sea. :func:`covariance_support` finds that subspace and :func:`shares_covariance`
checks a batch of models against it; the means then use each environment's own F (the clairvoyant
filter of ``baselines.estimators`` runs them as the ship filter with the waves' known forcing,
O(N) per step, which is the same recursion).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from ship_gym.errors import UserInputError
from ship_gym.model import LinearGaussianModel, psd_sqrt

CONVERGENCE_RTOL = 1e-14
"""A gain sequence is declared stationary once P(k+1|k) differs from P(k|k-1) by less than this
(relative, max-abs): beyond it the gains agree to round-off and the last one is reused."""


# ---------------------------------------------------------------------------------------------
# helpers
def apply(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``M x`` over broadcast batch axes: ``M (..., r, d)``, ``x (..., d)`` -> ``(..., r)``.

    A single shared matrix is one BLAS matmul ``x @ M^T`` over the whole batch."""
    if M.ndim == 2:
        return x @ M.T
    return np.matmul(M, x[..., None])[..., 0]


def _t(M: np.ndarray) -> np.ndarray:
    return np.swapaxes(M, -1, -2)


def symmetrize(P: np.ndarray) -> np.ndarray:
    """``(P + P^T) / 2``: exactly symmetric in floating point."""
    return 0.5 * (P + _t(P))


def check_psd(P: np.ndarray, what: str = "covariance") -> None:
    """ValueError naming ``what`` unless P is finite, symmetric and positive semi-definite (to round-off)."""
    P = np.asarray(P, dtype=float)
    if P.ndim < 2 or P.shape[-1] != P.shape[-2]:
        raise UserInputError(f"{what} must be a square matrix, got shape {P.shape}")
    if not np.all(np.isfinite(P)):
        raise UserInputError(f"{what} must be finite")
    try:
        psd_sqrt(P)
    except UserInputError as err:
        raise UserInputError(f"{what}: {err}") from None


def validate_model(model: LinearGaussianModel, what: str = "model") -> None:
    """ValueError naming the problem unless shapes agree and Q, R, P0 are symmetric PSD (R > 0)."""
    d = model.F.shape[-1]
    if model.F.shape[-2] != d:
        raise UserInputError(f"{what}: F must be square, got shape {model.F.shape}")
    m = model.H.shape[-2]
    for name, shape in (("H", (m, d)), ("Q", (d, d)), ("R", (m, m)), ("P0", (d, d)), ("m0", (d,)), ("F", (d, d))):
        arr = getattr(model, name)
        if arr.shape[-len(shape):] != shape:
            raise UserInputError(f"{what}: {name} must end in shape {shape}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise UserInputError(f"{what}: {name} must be finite")
    check_psd(model.Q, f"{what}: process noise covariance Q")
    check_psd(model.P0, f"{what}: prior covariance P0")
    check_psd(model.R, f"{what}: measurement noise covariance R")
    if np.any(np.linalg.eigvalsh(model.R) <= 0):
        raise UserInputError(f"{what}: measurement noise covariance R must be positive definite")


# ---------------------------------------------------------------------------------------------
# the filter: pure functions
def kf_predict(x: np.ndarray, P: np.ndarray, F: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Time update: ``x(k|k-1) = F x(k-1|k-1)``, ``P(k|k-1) = F P F^T + Q``."""
    return apply(F, x), symmetrize(F @ P @ _t(F) + Q)


def measurement_update(P: np.ndarray, H: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``P(k|k-1) -> K(k), S(k), P(k|k)``: ``S = H P H^T + R``, ``K = P H^T S^-1`` (S solved, not
    inverted; a scalar z divides) and the Joseph form ``(I - K H) P (I - K H)^T + K R K^T``, symmetrised."""
    PHt = P @ _t(H)
    S = H @ PHt + R
    K = PHt / S if S.shape[-1] == 1 else _t(np.linalg.solve(S, _t(PHt)))
    I_KH = np.eye(P.shape[-1]) - K @ H
    return K, S, symmetrize(I_KH @ P @ _t(I_KH) + K @ R @ _t(K))


def kf_update(
    x: np.ndarray, P: np.ndarray, z: np.ndarray, H: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Measurement update. Returns ``x(k|k), P(k|k), nu(k), S(k)``: ``nu = z - H x``, ``x + K nu``
    and :func:`measurement_update`'s ``K``, ``S`` and Joseph-form P."""
    K, S, P_post = measurement_update(P, H, R)
    nu = z - apply(H, x)
    return x + apply(K, nu), P_post, nu, S


def log_sum_exp(a: np.ndarray, axis: int = -1) -> np.ndarray:
    """``log sum_i exp(a_i)`` along ``axis``, kept as an axis of length 1: the normaliser of the
    log-weights of a filter bank or a particle cloud. The largest term is factored out,

        a_max + log m + log1p( sum_{a_i < a_max} exp(a_i - a_max) / m ),   m = #{i : a_i = a_max},

    and where that is not finite (an axis of -inf, an inf or a NaN) the direct ``log sum exp``.
    This is the arithmetic of ``scipy.special.logsumexp`` for real input (that of SciPy 1.17, bit
    for bit: the tests compare it with the installed one) without its array-API dispatch, which
    costs a few hundred microseconds a call, and it does not change with the installed SciPy."""
    a = np.asarray(a, dtype=float)
    a_max = np.max(a, axis=axis, keepdims=True)
    top = a == a_max
    m = np.sum(top, axis=axis, keepdims=True, dtype=a.dtype)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        x = a - a_max  # where(top, -inf, a) - a_max, without where's copy: equal wherever out is finite
        x[top] = -np.inf
        s = np.sum(np.exp(x, out=x), axis=axis, keepdims=True)
        s = np.where(s == 0, s, s / m)
        out = np.log1p(s) + np.log(m) + a_max
        finite = np.isfinite(out)
        if not finite.all():
            out = np.where(finite, out, np.log(np.sum(np.exp(a), axis=axis, keepdims=True)))
    return out


def innovation_loglik(nu: np.ndarray, S: np.ndarray) -> np.ndarray:
    """``log N(nu; 0, S) = -(m log 2 pi + log det S + nu^T S^-1 nu) / 2`` over batch axes."""
    m = nu.shape[-1]
    if m == 1:
        s = S[..., 0, 0]
        return -0.5 * (np.log(2 * np.pi * s) + nu[..., 0] ** 2 / s)
    _, logdet = np.linalg.slogdet(S)
    maha = np.sum(nu * np.linalg.solve(S, nu[..., None])[..., 0], axis=-1)
    return -0.5 * (m * np.log(2 * np.pi) + logdet + maha)


def predict_ahead(
    x: np.ndarray, P: np.ndarray, F: np.ndarray, Q: np.ndarray, h: int
) -> tuple[np.ndarray, np.ndarray]:
    """h-step prediction ``x(k+h|k) = F^h x(k|k)``, ``P(k+h|k) = F^h P (F^h)^T + sum_j F^j Q F^jT``
    (h time updates without measurements; h = 0 returns the inputs)."""
    if h < 0:
        raise UserInputError(f"prediction horizon must be >= 0 steps, got {h}")
    for _ in range(h):
        x, P = kf_predict(x, P, F, Q)
    return x, P


def riccati_step(
    P_prior: np.ndarray, F: np.ndarray, H: np.ndarray, Q: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One step of the covariance recursion: ``P(k|k-1) -> K(k), S(k), P(k|k), P(k+1|k)``
    (:func:`measurement_update`, then ``F P(k|k) F^T + Q``)."""
    K, S, P_post = measurement_update(P_prior, H, R)
    return K, S, P_post, symmetrize(F @ P_post @ _t(F) + Q)


def steady_state_covariance(F: np.ndarray, H: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Stationary prediction covariance ``P = F (P - P H^T S^-1 H P) F^T + Q`` (the DARE), solved
    by ``scipy.linalg.solve_discrete_are`` on the filtering dual ``(F^T, H^T)``.

    Needs (F, H) detectable and (F, Q^1/2) stabilisable on the given states: pass only the
    covariance support (:func:`covariance_support`), where the noise reaches."""
    try:
        P = scipy.linalg.solve_discrete_are(F.T, H.T, Q, R)
    except (np.linalg.LinAlgError, ValueError) as err:
        raise UserInputError(f"no stabilising solution of the filter Riccati equation (DARE): {err}") from None
    return symmetrize(P)


# ---------------------------------------------------------------------------------------------
# covariance support and sharing
def covariance_support(F: np.ndarray, Q: np.ndarray, P0: np.ndarray) -> np.ndarray:
    """Indices S of the states that can ever be uncertain: those with prior or process noise, closed
    under the dynamics (state j joins when ``F[j, S] != 0``). Outside S, P(k|k-1) and P(k|k) are
    exactly zero for every k, so only ``F[:, S]`` enters the covariance recursion.

    F, Q, P0 may be batched (leading axes); a state is in S if it is for any batch member."""
    lead = tuple(range(F.ndim - 2))
    nz = lambda M: np.any(M != 0, axis=lead) if lead else (M != 0)  # noqa: E731
    Fnz = nz(F)
    inside = np.any(nz(Q), axis=-1) | np.any(nz(P0), axis=-1)
    while True:
        grown = inside | np.any(Fnz[:, inside], axis=1)
        if np.array_equal(grown, inside):
            return np.flatnonzero(inside)
        inside = grown


def shares_covariance(
    F: np.ndarray, reference_F: np.ndarray, support: np.ndarray, rtol: float = 1e-10, atol: float = 1e-12
) -> bool:
    """True when the batch of transitions ``F (n, d, d)`` give the reference's covariance recursion:
    equal columns on the support S (to round-off of the matrix exponential), which also means
    ``F[j, S] = 0`` outside S as in the reference."""
    return bool(np.allclose(F[..., :, support], reference_F[..., :, support], rtol=rtol, atol=atol))


# ---------------------------------------------------------------------------------------------
# the shared gain sequence
@dataclass
class GainSequence:
    """The data-independent part of the filter, computed once for every environment that shares
    ``F, H, Q, R, P0`` (leading axes, e.g. a bank of hypotheses, are carried along).

    Entry k holds ``K(k)``, ``S(k)``, ``P(k|k)``: step 0 is the update of the prior (``P(0|-1) = P0``),
    step k >= 1 follows one prediction. The table grows on demand; once the recursion is stationary
    (:data:`CONVERGENCE_RTOL`) the last entry serves every later k. ``steady=True`` instead uses the
    DARE solution at every k, including k = 0 (the steady-state filter).

    Memory: a recursion that never becomes stationary (unknown wave states without process noise,
    where P -> 0 like 1/k) keeps one entry per step of the longest episode seen (two d x d
    covariances each): fine for 200-step episodes, not for 10^6-step ones.
    """

    F: np.ndarray
    H: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    P0: np.ndarray
    steady: bool = False
    K: np.ndarray = field(init=False, repr=False)
    S: np.ndarray = field(init=False, repr=False)
    P_post: np.ndarray = field(init=False, repr=False)
    P_prior: np.ndarray = field(init=False, repr=False)
    converged: bool = field(init=False, default=False)

    def __post_init__(self):
        P = self._steady_prior() if self.steady else np.array(self.P0, dtype=float)
        K, S, P_post, self._next_prior = riccati_step(P, self.F, self.H, self.Q, self.R)
        self.K, self.S, self.P_post, self.P_prior = K[None], S[None], P_post[None], P[None]
        self.converged = self.steady

    def _steady_prior(self) -> np.ndarray:
        F, H, Q, R = (np.asarray(a, dtype=float) for a in (self.F, self.H, self.Q, self.R))
        lead = F.shape[:-2]
        P = np.zeros(lead + F.shape[-2:])
        for idx in np.ndindex(*lead) if lead else [()]:
            S = covariance_support(F[idx], Q[idx], np.zeros_like(Q[idx]))
            sub = np.ix_(S, S)
            P[idx][sub] = steady_state_covariance(F[idx][sub], H[idx][:, S], Q[idx][sub], R[idx])
        return P

    def __len__(self) -> int:
        return self.K.shape[0]

    def extend(self, length: int) -> None:
        """Compute entries up to ``length`` (no-op once stationary)."""
        if self.converged or length <= len(self):
            return
        rows, P = [], self._next_prior
        for _ in range(max(length, 2 * len(self)) - len(self)):
            K, S, P_post, P_next = riccati_step(P, self.F, self.H, self.Q, self.R)
            rows.append((K, S, P_post, P))
            self.converged = bool(np.abs(P_next - P).max() <= CONVERGENCE_RTOL * np.abs(P).max())
            P = P_next
            if self.converged:
                break
        self._next_prior = P
        old = (self.K, self.S, self.P_post, self.P_prior)
        self.K, self.S, self.P_post, self.P_prior = (np.concatenate([t, np.stack(r)]) for t, r in zip(old, zip(*rows)))

    def index(self, k: np.ndarray) -> np.ndarray:
        """Table rows for the step counts k (extending the table, clamping once stationary)."""
        k = np.asarray(k)
        if k.size:
            self.extend(int(k.max()) + 1)
        return np.minimum(k, len(self) - 1)
