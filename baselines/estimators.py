"""Estimators as SB3 ``PolicyPredictor`` objects: a Kalman filter bank and the helpers they share.

Every baseline answers ``predict(observation, state=None, episode_start=None, deterministic=True)``
with ``(actions, state)``: ``observation`` is ``(n_envs, 1)`` (or a single ``(1,)`` measurement, answered
unbatched as SB3 does), ``actions`` float32 ``(n_envs, 2)`` = ``[q, q']`` on Estimate ids and
``(n_envs, 1)`` = ``q(k+h|k)`` on Predict ids; the belief travels in ``state`` (a tuple of arrays) and
restarts where ``episode_start`` is True (and everywhere when ``state`` is None).

:class:`KalmanEstimator` is a bank of M >= 1 Kalman filters run on the same measurements. M = 1 is
the plain Kalman filter; M > 1 is the adaptive Lainiotis partitioned filter (Lainiotis 1976,
"Partitioning: a unifying framework for adaptive systems", Proc. IEEE 64(8)): for hypotheses
theta_i with prior weights p_i(-1), the posterior weights follow from the innovation likelihoods

    log p_i(k) = log p_i(k-1) + log N(nu_i(k); 0, S_i(k)) - log sum_j exp(...)     (log-sum-exp)

and the MMSE estimate and its covariance are the mixture moments

    x(k|k) = sum_i p_i x_i(k|k),    P(k|k) = sum_i p_i (P_i(k|k) + (x_i - x)(x_i - x)^T).

After normalisation each weight is raised to a floor and renormalised, so that a hypothesis that
lost all weight (a sea that changed, or early bad luck) can recover. The h-step prediction of the
bank is ``sum_i p_i F_i^h x_i(k|k)``.

Hot path. The covariance of each hypothesis is the data-independent :class:`~baselines.kalman.GainSequence`,
shared by every environment and indexed by each environment's own step count (episodes may start
at different steps); the means are one matmul ``F x`` per hypothesis per step for all environments.
A clairvoyant (privileged) filter reads each episode's true sea from the environment it is bound
to at ``episode_start``, and uses that environment's own F for the mean while keeping the shared
gains: valid because its covariance lives on the ship block (see ``baselines.kalman``), checked at
every read.
"""

from __future__ import annotations

from typing import Callable

import gymnasium as gym
import numpy as np
from scipy.special import logsumexp

from baselines.kalman import GainSequence, covariance_support, innovation_loglik, shares_covariance, validate_model
from ship_gym.model import SHIP_STATES, LinearGaussianModel, ShipModel, discretize_sea_vectors
from ship_gym.task import TaskSpec, batch_observations, check_env_id, env_task

SeaSource = Callable[[np.ndarray, int], np.ndarray]
"""``source(indices, n_envs) -> seas (len(indices), sea_size)``: the sea vectors (the layout of
``info["sea"]``) of the current episodes of the given sub-environments."""


# ---------------------------------------------------------------------------------------------
# input handling shared by every estimator
def batch_observation(observation) -> tuple[np.ndarray, bool]:
    """``(z (n_envs,) float64, single)`` from a ``(n_envs, 1)`` batch or one ``(1,)`` observation."""
    obs, single = batch_observations(observation, (1,))
    return obs[:, 0], single


def episode_starts(episode_start, state, n: int) -> np.ndarray:
    """Boolean ``(n,)`` mask of the environments whose belief restarts (all when ``state`` is None)."""
    if state is None:
        return np.ones(n, dtype=bool)
    if episode_start is None:
        return np.zeros(n, dtype=bool)
    start = np.asarray(episode_start, dtype=bool).reshape(-1)
    if start.shape != (n,):
        raise ValueError(f"episode_start must have one flag per environment, shape ({n},); got {np.shape(episode_start)}")
    return start


def check_state(state, n: int, expected: int, name: str) -> None:
    if not isinstance(state, tuple) or len(state) != expected:
        raise ValueError(f"{name}: state must be the tuple this estimator returned (or None), got {type(state).__name__}")
    k = state[1] if expected > 1 else state[0]
    if k.shape[0] != n:
        raise ValueError(f"{name}: state holds {k.shape[0]} environments but the observation has {n}")


def output(actions: np.ndarray, single: bool) -> np.ndarray:
    """float32 actions ``(n, a)``, or ``(a,)`` for a single observation."""
    a = np.ascontiguousarray(actions, dtype=np.float32)
    return a[0] if single else a


def output_columns(actions: np.ndarray, single: bool) -> np.ndarray:
    """:func:`output` from state-major ``(a, n)`` actions (filled column by column: a is 1 or 2)."""
    a = np.empty(actions.shape[::-1], dtype=np.float32)
    for j in range(actions.shape[0]):
        a[:, j] = actions[j]
    return a[0] if single else a


def resolve_task(task_or_env) -> tuple[TaskSpec, object | None]:
    """``(task, env)`` of a :class:`TaskSpec` (env None), an env instance (``ship_gym.task.env_task``)
    or an id string (made with ``gym.make``: the env is then the baseline's own)."""
    if isinstance(task_or_env, TaskSpec):
        return task_or_env, None
    env = gym.make(check_env_id(task_or_env)) if isinstance(task_or_env, str) else task_or_env
    return env_task(env), env


# ---------------------------------------------------------------------------------------------
# reading the true sea of an environment (privileged, outside the arena)
def env_sea_source(env) -> SeaSource:
    """A :data:`SeaSource` reading the env a caller holds: a ship-gym single env (wrapped or not) or
    native vector env (``.sea``), an SB3 VecEnv (``get_attr("sea", indices)``) or a Gymnasium
    vector env of single envs (``get_attr("sea")``). The arena never uses it: there, seas come
    through its privileged channel (:meth:`KalmanEstimator.observe_seas`)."""
    u = getattr(env, "unwrapped", env)

    def read(idx: np.ndarray, n: int) -> np.ndarray:
        if hasattr(env, "env_method") and hasattr(env, "get_attr"):  # SB3 VecEnv
            if env.num_envs != n:
                raise ValueError(f"the bound VecEnv has {env.num_envs} environments, the observation {n}")
            return np.stack(env.get_attr("sea", indices=[int(i) for i in idx]))
        sea = getattr(u, "sea", None)
        if sea is None and hasattr(env, "get_attr"):  # Gymnasium vector env of single envs
            sea = np.stack(env.get_attr("sea"))
        if sea is None:
            raise ValueError(f"cannot read the episode's sea from {type(env).__name__}: it has no .sea")
        sea = np.asarray(sea)
        sea = sea[None] if sea.ndim == 1 else sea
        if sea.shape[0] != n:
            raise ValueError(f"the bound env holds {sea.shape[0]} sub-environments, the observation {n}")
        return sea[idx]

    return read


# ---------------------------------------------------------------------------------------------
class KalmanEstimator:
    """A bank of M >= 1 Kalman filters as a ``PolicyPredictor`` (module docstring for the maths).

    ``bank`` holds the hypotheses' models stacked on a leading axis (``LinearGaussianModel.stack``):
    F, Q, P0 ``(M, d, d)``, H ``(M, 1, d)``, R ``(M, 1, 1)``, m0 ``(M, d)``. ``steady=True`` uses the
    constant DARE gain. With ``sea_model`` (M = 1 only; the ship model whose seas the episodes
    draw) the filter is clairvoyant: at each episode_start it takes F and the wave states of m0
    from the episode's sea, keeping the bank's ship prior (m0 and P0 of the ship states) and the
    shared gains. The sea arrives through :meth:`observe_seas` (the arena's privileged channel,
    called before the ``predict`` in which the episodes start) or is read from an env the filter
    is bound to (:meth:`bind`, what ``make_baseline(name, env)`` does).

    State: ``(xz (M, d + 1, n), k (n,), log_w (M, n), F_env (n, d, d), Fh_env (n, d))``, state-major
    (environments along the last axis, so that a step is a wide matmul): the means x_i(k|k) are
    ``xz[:, :d, :]`` (:meth:`means` gives them as (M, n, d)), the last row is scratch for the fused step; k is
    each environment's step in its episode; F_env and Fh_env (the episode's F and the first row of
    F^h) are empty ``(0,)`` arrays unless the filter is clairvoyant.

    Lockstep (every environment at the same gain row, none or all starting: the common case, and
    always once the gains are stationary) runs the whole predict + update as one matmul,
    ``[[(I - K H) F, K], [H F, 0]] @ [x(k-1|k-1); z(k)]``; otherwise the two-step form with
    each environment's gain gathered from the table.
    """

    def __init__(
        self,
        name: str,
        bank: LinearGaussianModel,
        *,
        horizon_steps: int = 0,
        env_id: str | None = None,
        privileged: bool = False,
        sea_model: ShipModel | None = None,
        steady: bool = False,
        weight_floor: float = 1e-4,
        log_prior: np.ndarray | None = None,
        description: str = "",
    ):
        if bank.F.ndim != 3:
            raise ValueError(f"bank must stack M models on a leading axis (F of shape (M, d, d)), got F {bank.F.shape}")
        M = bank.F.shape[0]
        for i in range(M):
            validate_model(LinearGaussianModel(*(getattr(bank, f)[i] for f in ("F", "H", "Q", "R", "m0", "P0"))),
                           f"{name} hypothesis {i}")
        if bank.H.shape[-2] != 1:
            raise ValueError(f"{name}: the estimators take a scalar measurement z(k); H has {bank.H.shape[-2]} rows")
        if not isinstance(horizon_steps, (int, np.integer)) or horizon_steps < 0:
            raise ValueError(f"horizon_steps must be an integer >= 0, got {horizon_steps!r}")
        if sea_model is not None and M != 1:
            raise ValueError("a clairvoyant filter (sea_model) is a single filter, M = 1")
        if not 0 <= weight_floor < 1.0 / M:
            raise ValueError(f"weight_floor must lie in [0, 1/M) = [0, {1.0 / M:.3g}), got {weight_floor}")
        self.name = name
        self.env_id = env_id
        self.privileged = bool(privileged)
        self.horizon_steps = int(horizon_steps)
        self.description = description
        self.bank = bank
        self.n_hypotheses = M
        self.dim_x = bank.F.shape[-1]
        self.weight_floor = float(weight_floor)
        if log_prior is None:
            log_prior = np.full(M, -np.log(M))
        log_prior = np.asarray(log_prior, dtype=float)
        if log_prior.shape != (M,) or not np.all(np.isfinite(log_prior)):
            raise ValueError(f"log_prior must be {M} finite log-weights, got {log_prior!r}")
        self.log_prior = log_prior - logsumexp(log_prior)
        self.gains = GainSequence(bank.F, bank.H, bank.Q, bank.R, bank.P0, steady=steady)
        self.Fh = np.linalg.matrix_power(bank.F, self.horizon_steps)  # (M, d, d)
        self.sea_model = sea_model
        self._sea_source: SeaSource | None = None
        self._delivered: tuple[np.ndarray, np.ndarray] | None = None
        self.support = covariance_support(bank.F, bank.Q, bank.P0)
        self.action_dim = 2 if self.horizon_steps == 0 else 1
        self.env = None
        self._fused_cache: dict = {}

    # -- privileged ---------------------------------------------------------------------------
    @property
    def clairvoyant(self) -> bool:
        return self.sea_model is not None

    def observe_seas(self, indices, seas) -> None:
        """The privileged channel: the sea vectors ``seas (len(indices), sea_size)`` of the episodes
        that start at the next ``predict`` in the sub-environments ``indices``."""
        if not self.clairvoyant:
            raise ValueError(f"{self.name} does not read the sea")
        self._delivered = (np.asarray(indices, dtype=np.int64), np.asarray(seas, dtype=float))

    def bind(self, env) -> "KalmanEstimator":
        """Read the true sea of ``env`` from now on (outside the arena: a clairvoyant filter must be
        bound to the env it is evaluated on; a fresh ``predict(state=None)`` or ``episode_start``
        then reads it)."""
        if not self.clairvoyant:
            raise ValueError(f"{self.name} does not read the sea: nothing to bind")
        theirs, ours = resolve_task(env)[0].model.ship_parameters(), self.sea_model.ship_parameters()
        differ = [k for k in ours if not np.array_equal(ours[k], theirs[k])]
        if differ:
            raise ValueError(f"{self.name}: the env's ship differs from the filter's ({', '.join(differ)}): "
                             "build the filter from that env's task")
        self._sea_source = env_sea_source(env)
        self.env = env
        return self

    def _seas(self, idx: np.ndarray, n: int) -> np.ndarray:
        if self._delivered is not None:
            delivered, seas = self._delivered
            self._delivered = None
            if not np.array_equal(delivered, idx):
                raise ValueError(f"{self.name}: seas were delivered for sub-environments {delivered.tolist()}, "
                                 f"but episodes start in {idx.tolist()}")
            return seas
        if self._sea_source is None:
            raise ValueError(f"{self.name} is privileged: it needs each episode's sea at its start, through "
                             "observe_seas (the arena's channel) or an env it is bound to (make_baseline(name, env))")
        return self._sea_source(idx, n)

    def _read_seas(self, idx: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        episode = discretize_sea_vectors(self.sea_model, self._seas(idx, n))
        F, d = episode.F, self.dim_x
        if F.shape[1:] != (d, d):
            raise ValueError(f"{self.name}: the episode's model has {F.shape[-1]} states, the filter {d}")
        if not shares_covariance(F, self.bank.F[0], self.support):
            raise ValueError(
                f"{self.name}: the episode's model changes the covariance recursion (its ship block differs "
                "from the filter's), so the shared gains do not apply"
            )
        m0 = episode.m0.copy()
        m0[:, self.support] = self.bank.m0[0, self.support]  # the filter's own prior on the uncertain states
        return F, m0

    # -- the policy -----------------------------------------------------------------------------
    def initial_state(self, n: int) -> tuple:
        M, d = self.n_hypotheses, self.dim_x
        empty = np.zeros((0,))
        return (np.zeros((M, d + 1, n)), np.zeros(n, dtype=np.int64), np.tile(self.log_prior[:, None], (1, n)),
                np.zeros((n, d, d)) if self.clairvoyant else empty, np.zeros((n, d)) if self.clairvoyant else empty)

    @staticmethod
    def means(state) -> np.ndarray:
        """The hypotheses' means x_i(k|k), ``(M, n, d)`` (a view into the state)."""
        return np.swapaxes(state[0][:, :-1, :], -1, -2)

    def _fused(self, row: int, first: bool) -> np.ndarray:
        """``(M, d+1, d+1)`` matrices of one whole filter step on state-major columns:
        ``W [x(k-1|k-1); z(k)] = [x(k|k); H x(k|k-1)]`` with ``W = [[(I - K H) F, K], [H F, 0]]``
        (``first``: F = I, applied to ``[m0; z(0)]``)."""
        key = (row, first)
        W = self._fused_cache.get(key)
        if W is None:
            M, d = self.n_hypotheses, self.dim_x
            K = self.gains.K[row]  # (M, d, 1)
            H = self.bank.H  # (M, 1, d)
            F = np.broadcast_to(np.eye(d), (M, d, d)) if first else self.bank.F
            W = np.zeros((M, d + 1, d + 1))
            W[:, :d, :d] = (np.eye(d) - K @ H) @ F
            W[:, :d, d] = K[..., 0]
            W[:, d, :d] = (H @ F)[:, 0, :]
            self._fused_cache[key] = W
        return W

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        z, single = batch_observation(observation)
        n = z.shape[0]
        start = episode_starts(episode_start, state, n)
        if state is None:
            state = self.initial_state(n)
        check_state(state, n, 5, self.name)
        xz, k, log_w, F_env, Fh_env = state
        M, d = self.n_hypotheses, self.dim_x
        k = np.where(start, 0, k + 1)
        rows = self.gains.index(k)
        any_start = bool(start.any())
        all_start = any_start and bool(start.all())
        if not self.clairvoyant and (all_start or not any_start) and bool(np.all(rows == rows[0])):
            # lockstep on one shared gain: the whole step is one matmul per hypothesis
            W = self._fused(int(rows[0]), all_start)
            if all_start:
                xin = np.empty((M, d + 1, n))
                xin[:, :d, :] = self.bank.m0[:, :, None]
            else:
                xin = xz
            xin[:, d, :] = z  # the scratch row (never part of the belief)
            out = (W[0] @ xin[0])[None] if M == 1 else np.matmul(W, xin)
            nu = z[None, :] - out[:, d, :] if M > 1 else None
        else:
            out, nu, F_env, Fh_env = self._general_step(xz[:, :d, :], z, start, rows, F_env, Fh_env)
        if any_start:
            log_w = log_w.copy()
            log_w[:, start] = self.log_prior[:, None]
        if M > 1:
            S = self.gains.S[rows].transpose(1, 0, 2, 3)  # (M, n, 1, 1)
            log_w = log_w + innovation_loglik(nu[..., None], S)
            log_w = log_w - logsumexp(log_w, axis=0)
            if self.weight_floor > 0:
                w = np.maximum(np.exp(log_w), self.weight_floor)
                log_w = np.log(w / w.sum(axis=0))
            w = np.exp(log_w)
        x = out[:, :d, :]  # (M, d, n)
        if self.horizon_steps == 0:
            est = x[:, :SHIP_STATES, :]
        elif self.clairvoyant:
            est = np.sum(Fh_env.T * x[0], axis=0)[None, None, :]
        elif M == 1:
            est = (self.Fh[0, 0, :] @ x[0])[None, None, :]
        else:
            est = np.matmul(self.Fh[:, :1, :], x)  # (M, 1, n) = q(k+h|k) per hypothesis
        action = est[0] if M == 1 else np.einsum("mn,man->an", w, est)
        return output_columns(action, single), (out, k, log_w, F_env, Fh_env)

    def _general_step(self, x, z, start, rows, F_env, Fh_env):
        """Predict + update when the environments are at different steps (gathered gains) or have
        their own F (clairvoyant). ``x (M, d, n)``; returns the new ``[x(k|k); H x(k|k-1)]`` buffer,
        the innovations ``(M, n)`` and the per-env transitions."""
        M, d = self.n_hypotheses, self.dim_x
        n = len(z)
        if self.clairvoyant:
            x = np.matmul(F_env, x[0].T[..., None])[..., 0].T[None]
        else:
            x = np.matmul(self.bank.F, x)
        if start.any():
            idx = np.flatnonzero(start)
            if self.clairvoyant:
                F_new, m0_new = self._read_seas(idx, n)
                F_env, Fh_env = F_env.copy(), Fh_env.copy()
                F_env[idx] = F_new
                Fh_env[idx] = np.linalg.matrix_power(F_new, self.horizon_steps)[:, 0, :]
                x[0][:, idx] = m0_new.T
            else:
                x[:, :, idx] = self.bank.m0[:, :, None]
        out = np.empty((M, d + 1, n))
        out[:, d, :] = np.matmul(self.bank.H, x)[:, 0, :]
        nu = z[None, :] - out[:, d, :]
        K = self.gains.K[rows, ..., 0].transpose(1, 2, 0)  # (M, d, n)
        out[:, :d, :] = x + K * nu[:, None, :]
        return out, nu, F_env, Fh_env

    # -- beliefs for analysis -------------------------------------------------------------------
    def weights(self, state) -> np.ndarray:
        """Posterior hypothesis weights ``(M, n)``."""
        return np.exp(state[2])

    def belief(self, state) -> tuple[np.ndarray, np.ndarray]:
        """The bank's mixture mean ``(n, d)`` and covariance ``(n, d, d)`` of x(k|k)."""
        k, log_w = state[1], state[2]
        P = self.gains.P_post[self.gains.index(k)].transpose(1, 0, 2, 3)  # (M, n, d, d)
        return mixture_moments(np.exp(log_w), self.means(state), P)


def mixture_moments(w: np.ndarray, x: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of the Gaussian mixture ``sum_i w_i N(x_i, P_i)``:
    ``x = sum_i w_i x_i``, ``P = sum_i w_i (P_i + (x_i - x)(x_i - x)^T)``; ``w (M, n)``, ``x (M, n, d)``,
    ``P (M, n, d, d)``."""
    mean = np.einsum("mn,mnd->nd", w, x)
    dev = x - mean[None]
    cov = np.einsum("mn,mnij->nij", w, P + dev[..., :, None] * dev[..., None, :])
    return mean, cov
