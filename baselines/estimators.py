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

Forecasts (``lead_steps = L > 0``, the Forecast ids). After the update at step k each filter's
predictive distribution of ``q(k+l)``, l = 0..L, is Gaussian with

    m_l = H F^l x(k|k),    v_l = H (F^l P(k|k) F^lT + sum_{j<l} F^j Q F^jT) H^T,

from ``Sigma_0 = P(k|k)``, ``Sigma_{l+1} = F Sigma_l F^T + Q``. The rows ``H F^l`` are a constant
``(M, L + 1, d)`` table, so the means are one matmul per step; the variances are data-independent,
a table per row of the shared gain table (grown with it; the steady-state filter has one row).
A bank forecasts the moment-matched mixture of its hypotheses' forecasts under the posterior
weights, ``m_l = sum_i p_i m_il``, ``v_l = sum_i p_i (v_il + (m_il - m_l)^2)``. The action is
``ship_gym.forecast.gaussian_forecast(m, v)``, ``(n, 2, L + 1)``.

Hot path. The covariance of each hypothesis is the data-independent :class:`~baselines.kalman.GainSequence`,
shared by every environment and indexed by each environment's own step count (episodes may start
at different steps); the means are one matmul ``F x`` per hypothesis per step for all environments.

Clairvoyant filter. A privileged filter reads each episode's true sea from the environment it is
bound to at ``episode_start``. Its wave states are known exactly (P0 and Q vanish on them, so the
covariance lives on the ship block and the gains are shared: ``baselines.kalman``), hence the gain
is zero on them and they evolve deterministically, N independent rotations. With the blocks of F
(:class:`~ship_gym.model.ShipWaveBlocks`: ``F_ss`` the ship's own 2x2 transition, ``C`` its rows
on the waves, ``rho_i = exp(j w_ei dt)`` the turns of the phasors ``p_i = c_i + j s_i``) the filter
is the 2-state ship filter with a known forcing ``g(k) = C x_w(k)``:

    x_s(k|k-1) = F_ss x_s(k-1|k-1) + g(k-1),    x_s(k|k) = x_s(k|k-1) + K_s(k) (z(k) - [x_s(k|k-1)]_0),

    q(k+h|k) = [F_ss^h x_s(k|k)]_0 + Re(sum_i eta_i p_i(k)),   eta_i = sum_{j<h} ([F_ss^(h-1-j)]_0 gamma_i) rho_i^j,

where ``C x_w = Re(gamma p)`` (``ShipWaveBlocks.coupling_phasors``) and ``K_s`` is the ship part
of the shared gain. The forcing is the simulator's (``ship_gym.envs.simulator``): ``g_0 + j g_1 =
sum_i (a_i + b_i)`` over 2N phasors turning by ``rho_i`` and ``conj(rho_i)``, and the prediction's
part rides on N more, ``e_i = eta_i p_i``: O(N) per step where the dense ``F x`` is O(N^2).
:class:`~baselines.known_input.KnownInputKalmanEstimator` is the same ship filter with a
tabulated forcing (:meth:`KalmanEstimator._ship_step`).

The clairvoyant forecast of lead l is, with the same phasors,

    m_l = [F_ss^l x_s(k|k)]_0 + Re(sum_i eta_i^(l) p_i(k)),
    eta_i^(0) = 0,   eta_i^(l+1) = rho_i eta_i^(l) + c_il,   c_il = [F_ss^l]_00 gamma_0i + [F_ss^l]_01 gamma_1i,

(``x_s(k+l) = F_ss^l x_s(k) + sum_{j<l} F_ss^(l-1-j) g(k+j)`` with ``g(k+j) = Re(gamma rho^j p(k))``).
The waves' part ``W_l(k) = Re(sum_i eta_i^(l) p_i(k))`` is computed for every lead at an episode's
start only; after it the forecast of q(k+l) made at k + 1 has one forcing term fewer than the one
of lead l + 1 made at k, ``W_l(k+1) = W_(l+1)(k) - [F_ss^l]_0 g(k)``, so a step shifts the leads
and computes the newest one, ``W_L = Re(sum_i eta_i^(L) p_i)``: O(L + N) per environment where
the dense ``F^l x`` is O(L N). P and Q vanish on the wave states, so ``v_l`` is the ship block's
``[F_ss^l P_ss F_ss^lT + sum_{j<l} F_ss^j Q_ss F_ss^jT]_00``, the table of the general filter.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import gymnasium as gym
import numpy as np

from baselines.kalman import GainSequence, covariance_support, innovation_loglik, log_sum_exp, shares_covariance, validate_model
from ship_gym.envs.simulator import _rotations, _wave_forcing, _wave_phasors
from ship_gym.errors import UserInputError
from ship_gym.forecast import gaussian_forecast
from ship_gym.model import (
    SHIP_STATES, LinearGaussianModel, ShipModel, discretize_seas_blocks, seas_initial_mean, ship_transition,
)
from ship_gym.task import TaskSpec, batch_observations, check_env_id, env_task

SeaSource = Callable[[np.ndarray, int], np.ndarray]
"""``source(indices, n_envs) -> seas (len(indices), sea_size)``: the sea vectors (the layout of
``info["sea"]``) of the current episodes of the given sub-environments."""

WAVE_BLOCK = 40
"""Steps of wave forcing a clairvoyant filter computes at a time (one call of the simulator's wave
recursion per block, not per step); 40 divides the suite's 200-step episodes, so no block runs
past an episode's end."""


class HarmonicWaves(NamedTuple):
    """The waves of a clairvoyant filter's episodes, the last entry of its state (module docstring).

    Environments along the last axis. Per episode (set at its start): ``rotation (2N, n)``, the
    turns ``[rho; conj(rho)]`` of the forcing phasors (the first N rows are ``rho``), and ``p0 (N,
    n)``, the phasors ``c_i + j s_i`` of x_w(0). Per block of :data:`WAVE_BLOCK` steps: ``forcing
    (B, n)`` complex, ``g_0 + j g_1`` at each step of the block, and ``phasors (2N, n)``, the forcing
    phasors at the first step of the next block; on Predict ids likewise ``ahead (B, n)`` (its real
    part ``[F^h]_{0,w} x_w(k)``) and ``ahead_phasors (N, n)``. On Forecast ids ``now (N, n)``, the
    phasors ``p_i(k)`` at the current step, ``last (N, n)``, each episode's ``eta_i^(L)``, and
    ``wave (n, L + 1)``, the waves' part ``W_l(k) = Re(sum_i eta_i^(l) p_i(k))`` of the forecast
    of every lead (module docstring). ``col`` is the current step's column
    of the block, ``lo``/``hi`` the least and greatest step count k of the environments. Never
    changed once returned: a step that changes an entry makes a new array."""

    col: int
    lo: int
    hi: int
    rotation: np.ndarray
    p0: np.ndarray
    phasors: np.ndarray
    forcing: np.ndarray
    ahead_phasors: np.ndarray | None
    ahead: np.ndarray | None
    now: np.ndarray | None = None
    last: np.ndarray | None = None
    wave: np.ndarray | None = None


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
        raise UserInputError(f"episode_start must have one flag per environment, shape ({n},); "
                             f"got {np.shape(episode_start)}")
    return start


def check_state(state, n: int, expected: int, name: str) -> None:
    if not isinstance(state, tuple) or len(state) != expected:
        raise UserInputError(f"{name}: state must be the tuple this estimator returned (or None), "
                             f"got {type(state).__name__}")
    k = state[1] if expected > 1 else state[0]
    if k.shape[0] != n:
        raise UserInputError(f"{name}: state holds {k.shape[0]} environments but the observation has {n}")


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
                raise UserInputError(f"the bound VecEnv has {env.num_envs} environments, the observation {n}")
            return np.stack(env.get_attr("sea", indices=[int(i) for i in idx]))
        sea = getattr(u, "sea", None)
        if sea is None and hasattr(env, "get_attr"):  # Gymnasium vector env of single envs
            sea = np.stack(env.get_attr("sea"))
        if sea is None:
            raise UserInputError(f"cannot read the episode's sea from {type(env).__name__}: it has no .sea")
        sea = np.atleast_2d(sea)
        if sea.shape[0] != n:
            raise UserInputError(f"the bound env holds {sea.shape[0]} sub-environments, the observation {n}")
        return sea[idx]

    return read


# ---------------------------------------------------------------------------------------------
class KalmanEstimator:
    """A bank of M >= 1 Kalman filters as a ``PolicyPredictor`` (module docstring for the maths).

    ``bank`` holds the hypotheses' models stacked on a leading axis (``LinearGaussianModel.stack``):
    F, Q, P0 ``(M, d, d)``, H ``(M, 1, d)``, R ``(M, 1, 1)``, m0 ``(M, d)``. ``steady=True`` uses the
    constant DARE gain. With ``sea_model`` (M = 1 only; the ship model whose seas the episodes
    draw) the filter is clairvoyant: at each episode_start it takes the waves (their turns, their
    coupling to the ship, their initial states) from the episode's sea, keeping the bank's ship
    prior (m0 and P0 of the ship states) and the shared gains, and runs the ship filter with the
    waves' known forcing (module docstring). The sea arrives through :meth:`observe_seas` (the
    arena's privileged channel, called before the ``predict`` in which the episodes start) or is
    read from an env the filter is bound to (:meth:`bind`, what ``make_baseline(name, env)`` does).

    State, environments along the last axis (so that a step is a wide matmul or elementwise
    operation): ``(xz (M, d + 1, n), k (n,), log_w (M, n))`` for the bank, where the means x_i(k|k)
    are ``xz[:, :d, :]`` (:meth:`means` gives them as (M, n, d)) and the last row is scratch for the
    fused step; k is each environment's step in its episode. A clairvoyant filter's state is
    ``(xg (5, n), k (n,), log_w (1, n), waves)``: the ship means x_s(k|k) are ``xg[:2]``, the other
    rows scratch for the fused step (:meth:`_ship_step`), and ``waves`` the :class:`HarmonicWaves`
    (:meth:`means` rebuilds the whole x(k|k) from them, the wave states being ``Rot^k x_w(0)``).

    Lockstep (every environment at the same gain row, none or all starting: the common case, and
    always once the gains are stationary) runs the whole step as one matmul (:meth:`_fused`,
    :meth:`_ship_fused`); otherwise each environment's gain is gathered from the table.
    """

    def __init__(
        self,
        name: str,
        bank: LinearGaussianModel,
        *,
        horizon_steps: int = 0,
        lead_steps: int = 0,
        env_id: str | None = None,
        privileged: bool = False,
        sea_model: ShipModel | None = None,
        steady: bool = False,
        weight_floor: float = 1e-4,
        log_prior: np.ndarray | None = None,
        description: str = "",
    ):
        if bank.F.ndim != 3:
            raise UserInputError(f"bank must stack M models on a leading axis (F of shape (M, d, d)), got F {bank.F.shape}")
        M = bank.F.shape[0]
        for i in range(M):
            validate_model(LinearGaussianModel(*(getattr(bank, f)[i] for f in ("F", "H", "Q", "R", "m0", "P0"))),
                           f"{name} hypothesis {i}")
        if bank.H.shape[-2] != 1:
            raise UserInputError(f"{name}: the estimators take a scalar measurement z(k); H has {bank.H.shape[-2]} rows")
        for what, steps in (("horizon_steps", horizon_steps), ("lead_steps", lead_steps)):
            if not isinstance(steps, (int, np.integer)) or steps < 0:
                raise UserInputError(f"{what} must be an integer >= 0, got {steps!r}")
        if horizon_steps and lead_steps:
            raise UserInputError("an estimator predicts at one horizon or forecasts at every lead, not both")
        if sea_model is not None and M != 1:
            raise UserInputError("a clairvoyant filter (sea_model) is a single filter, M = 1")
        if not 0 <= weight_floor < 1.0 / M:
            raise UserInputError(f"weight_floor must lie in [0, 1/M) = [0, {1.0 / M:.3g}), got {weight_floor}")
        self.name = name
        self.env_id = env_id
        self.privileged = bool(privileged)
        self.horizon_steps = int(horizon_steps)
        self.lead_steps = int(lead_steps)
        self.description = description
        self.bank = bank
        self.n_hypotheses = M
        self.dim_x = bank.F.shape[-1]
        self.weight_floor = float(weight_floor)
        log_prior = np.full(M, -np.log(M)) if log_prior is None else np.asarray(log_prior, dtype=float)
        if log_prior.shape != (M,) or not np.all(np.isfinite(log_prior)):
            raise UserInputError(f"log_prior must be {M} finite log-weights, got {log_prior!r}")
        self.log_prior = log_prior - log_sum_exp(log_prior)
        self.gains = GainSequence(bank.F, bank.H, bank.Q, bank.R, bank.P0, steady=steady)
        self.Fh = np.linalg.matrix_power(bank.F, self.horizon_steps)  # (M, d, d)
        self.sea_model = sea_model
        self._sea_source: SeaSource | None = None
        self._delivered: tuple[np.ndarray, np.ndarray] | None = None
        self.support = covariance_support(bank.F, bank.Q, bank.P0)
        self.action_dim = 2 if self.horizon_steps == 0 else 1
        self.env = None
        self._fused_cache: dict = {}
        if self.lead_steps:
            self._init_leads()
        if sea_model is not None:
            self._init_ship_filter()

    def _init_leads(self) -> None:
        """The data-independent parts of the forecasts (module docstring): the rows ``H F^l``
        ``(M, L + 1, d)`` and the process noise's variance ``sum_{j<l} H F^j Q F^jT H^T`` ``(M, L + 1)``
        (the variance table of the gain rows, :meth:`_lead_variance`, grows with the gains)."""
        M, d, L = self.n_hypotheses, self.dim_x, self.lead_steps
        rows = np.empty((M, L + 1, d))
        rows[:, 0] = self.bank.H[:, 0, :]
        for l in range(L):
            rows[:, l + 1] = np.matmul(rows[:, l:l + 1], self.bank.F)[:, 0]
        noise = np.zeros((M, L + 1))
        noise[:, 1:] = np.cumsum(np.einsum("mld,mde,mle->ml", rows[:, :L], self.bank.Q, rows[:, :L]), axis=1)
        self._lead_rows = rows
        self._lead_rows_T = np.ascontiguousarray(rows[0].T)  # (d, L + 1): one filter's means x^T E^T, (n, L + 1)
        # row 0 of F^l on the ship states, (2, L + 1) and (2, L) contiguous (for matmuls from (n, 2))
        self._ship_reach = np.ascontiguousarray(rows[0, :, :SHIP_STATES].T)
        self._ship_reach_short = np.ascontiguousarray(rows[0, :L, :SHIP_STATES].T)
        self._lead_noise = noise
        self._lead_var_table = np.zeros((0, M, L + 1))

    def _init_ship_filter(self) -> None:
        """Check that the filter is the ship filter with a known forcing and keep its constants:
        ``F_ss``, the ship prior, row 0 of ``F_ss^h`` and the rows 0 of ``F_ss^(h-1-j)``, j < h,
        through which the forcing of step k + j reaches ``q(k+h)``."""
        F, d, h, ship = self.bank.F[0], self.dim_x, self.horizon_steps, np.arange(SHIP_STATES)
        if d < SHIP_STATES or (d - SHIP_STATES) % 2:
            raise UserInputError(f"{self.name}: a clairvoyant filter's states are the ship's 2 and 2 per wave "
                                 f"component, got {d}")
        if np.any(self.support >= SHIP_STATES):
            raise UserInputError(f"{self.name}: a clairvoyant filter needs the wave states known (no prior variance and no "
                                 f"process noise on them); its covariance reaches states {self.support.tolist()}")
        if not np.array_equal(self.bank.H[0], np.eye(1, d)):
            raise UserInputError(f"{self.name}: a clairvoyant filter measures the position q alone (H = [1, 0, 0, ...]), "
                                 f"got H = {self.bank.H[0].tolist()}")
        m = self.sea_model
        reference = np.zeros((d, d))
        reference[:SHIP_STATES, :SHIP_STATES] = ship_transition(m.a, m.b, m.c, m.dt)
        if not shares_covariance(F, reference, ship):
            raise UserInputError(
                f"{self.name}: the episodes' model changes the covariance recursion (its ship block differs "
                "from the filter's), so the shared gains do not apply"
            )
        self.n_components = (d - SHIP_STATES) // 2
        self._F_ss = np.ascontiguousarray(F[:SHIP_STATES, :SHIP_STATES])
        self._m0_s = np.array(self.bank.m0[0, :SHIP_STATES])
        self._Fh_s = np.ascontiguousarray(self.Fh[0, 0, :SHIP_STATES])
        self._reach = (np.stack([np.linalg.matrix_power(self._F_ss, h - 1 - j)[0] for j in range(h)])
                       if h else np.zeros((0, SHIP_STATES)))
        self._ship_gain_table = np.zeros((SHIP_STATES, 0))
        self._ship_fused_cache: dict = {}

    # -- privileged ---------------------------------------------------------------------------
    @property
    def clairvoyant(self) -> bool:
        return self.sea_model is not None

    def observe_seas(self, indices, seas) -> None:
        """The privileged channel: the sea vectors ``seas (len(indices), sea_size)`` of the episodes
        that start at the next ``predict`` in the sub-environments ``indices``."""
        if not self.clairvoyant:
            raise UserInputError(f"{self.name} does not read the sea")
        self._delivered = (np.asarray(indices, dtype=np.int64), np.asarray(seas, dtype=float))

    def bind(self, env) -> "KalmanEstimator":
        """Read the true sea of ``env`` from now on (outside the arena: a clairvoyant filter must be
        bound to the env it is evaluated on; a fresh ``predict(state=None)`` or ``episode_start``
        then reads it)."""
        if not self.clairvoyant:
            raise UserInputError(f"{self.name} does not read the sea: nothing to bind")
        theirs, ours = resolve_task(env)[0].model.ship_parameters(), self.sea_model.ship_parameters()
        differ = [k for k in ours if not np.array_equal(ours[k], theirs[k])]
        if differ:
            raise UserInputError(f"{self.name}: the env's ship differs from the filter's ({', '.join(differ)}): "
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
            raise UserInputError(f"{self.name} is privileged: it needs each episode's sea at its start, through "
                                 "observe_seas (the arena's channel) or an env it is bound to (make_baseline(name, env))")
        return self._sea_source(idx, n)

    # -- the policy -----------------------------------------------------------------------------
    def initial_state(self, n: int) -> tuple:
        """The state before any step: zero means (for a clairvoyant filter also no waves, and a
        block of forcing that ends here); the episodes start at the first ``predict``."""
        M, d = self.n_hypotheses, self.dim_x
        if not self.clairvoyant:
            return np.zeros((M, d + 1, n)), np.zeros(n, dtype=np.int64), np.tile(self.log_prior[:, None], (1, n))
        N, h = self.n_components, self.horizon_steps
        zeros = lambda *shape: np.zeros(shape, dtype=complex)  # noqa: E731
        L = self.lead_steps
        waves = HarmonicWaves(WAVE_BLOCK - 1, 0, 0, np.ones((2 * N, n), dtype=complex), zeros(N, n), zeros(2 * N, n),
                              zeros(WAVE_BLOCK, n), zeros(N, n) if h else None, zeros(WAVE_BLOCK, n) if h else None,
                              zeros(N, n) if L else None, zeros(N, n) if L else None, np.zeros((n, L + 1)) if L else None)
        return np.zeros((2 * SHIP_STATES + 1, n)), np.zeros(n, dtype=np.int64), np.zeros((1, n)), waves

    def means(self, state) -> np.ndarray:
        """The hypotheses' means x_i(k|k), ``(M, n, d)`` (a view into the bank's state; rebuilt from
        the ship means and ``x_w(k) = Rot^k x_w(0)``, i.e. ``p_i(k) = rho_i^k p_i(0)``, for a
        clairvoyant filter)."""
        if not self.clairvoyant:
            return np.swapaxes(state[0][:, :-1, :], -1, -2)
        xg, k, _, waves = state
        N = self.n_components
        p = waves.p0 * waves.rotation[:N] ** k
        out = np.empty((1, xg.shape[1], self.dim_x))
        out[0, :, :SHIP_STATES] = xg[:SHIP_STATES].T
        out[0, :, SHIP_STATES::2] = p.imag.T
        out[0, :, SHIP_STATES + 1::2] = p.real.T
        return out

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
        if self.clairvoyant:
            return self._predict_clairvoyant(observation, state, episode_start)
        z, single = batch_observation(observation)
        n = z.shape[0]
        start = episode_starts(episode_start, state, n)
        if state is None:
            state = self.initial_state(n)
        check_state(state, n, 3, self.name)
        xz, k, log_w = state
        M, d = self.n_hypotheses, self.dim_x
        k = np.where(start, 0, k + 1)
        rows = self.gains.index(k)
        any_start = bool(start.any())
        all_start = any_start and bool(start.all())
        one_row = bool(np.all(rows == rows[0]))
        if (all_start or not any_start) and one_row:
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
            out, nu = self._general_step(xz[:, :d, :], z, start, rows)
        if any_start:
            log_w = log_w.copy()
            log_w[:, start] = self.log_prior[:, None]
        if M > 1:
            S = self.gains.S[rows].transpose(1, 0, 2, 3)  # (M, n, 1, 1)
            log_w = log_w + innovation_loglik(nu[..., None], S)
            log_w = log_w - log_sum_exp(log_w, axis=0)
            if self.weight_floor > 0:
                w = np.maximum(np.exp(log_w), self.weight_floor)
                log_w = np.log(w / w.sum(axis=0))
            w = np.exp(log_w)
        x = out[:, :d, :]  # (M, d, n)
        if self.lead_steps:
            action = gaussian_forecast(*self._bank_moments(x, w if M > 1 else None, int(rows[0]) if one_row else rows))
            return (action[0] if single else action), (out, k, log_w)
        if self.horizon_steps == 0:
            est = x[:, :SHIP_STATES, :]
        elif M == 1:
            est = (self.Fh[0, 0, :] @ x[0])[None, None, :]
        else:
            est = np.matmul(self.Fh[:, :1, :], x)  # (M, 1, n) = q(k+h|k) per hypothesis
        action = est[0] if M == 1 else np.einsum("mn,man->an", w, est)
        return output_columns(action, single), (out, k, log_w)

    # -- forecasts ------------------------------------------------------------------------------
    def _lead_variance(self, rows) -> np.ndarray:
        """The forecast variances ``H (F^l P(k|k) F^lT + sum_{j<l} F^j Q F^jT) H^T`` of each hypothesis
        at the gain rows ``rows``: ``(1, M, L + 1)`` for one row (an int), else ``(n, M, L + 1)``.
        Data-independent, so a table of every row of the gain table, extended as that grows."""
        table = self._lead_var_table
        if table.shape[0] != len(self.gains):
            E, P = self._lead_rows, self.gains.P_post[table.shape[0]:]  # (M, L + 1, d), (rows, M, d, d)
            new = np.einsum("mld,rmde,mle->rml", E, P, E, optimize=True) + self._lead_noise
            table = self._lead_var_table = np.concatenate([table, new])
        if isinstance(rows, (int, np.integer)):
            return table[rows:rows + 1]
        return table[rows]

    def _bank_moments(self, x: np.ndarray, w: np.ndarray | None, rows) -> tuple[np.ndarray, np.ndarray]:
        """The forecasts' means and variances ``(n, L + 1)`` of the bank's means ``x (M, d, n)`` at
        gain ``rows``: per hypothesis ``m_il = H F_i^l x_i(k|k)`` and ``v_il``
        (:meth:`_lead_variance`); a bank (``w (M, n)`` its posterior weights, None for M = 1) gives
        the moment-matched mixture

            m_l = sum_i w_i m_il,    v_l = sum_i w_i v_il + sum_i w_i (m_il - m_l)^2

        (the deviations squared in place: one (M, L + 1, n) array per step)."""
        var = self._lead_variance(rows)
        if w is None:
            return x[0].T @ self._lead_rows_T, var[:, 0]
        m = np.matmul(self._lead_rows, x)  # (M, L + 1, n)
        mean = np.einsum("mn,mln->ln", w, m)
        m -= mean
        m *= m
        v = w.T @ var[0] if var.shape[0] == 1 else np.einsum("nml,mn->nl", var, w)  # sum_i w_i v_il (n, L + 1)
        v += np.einsum("mn,mln->nl", w, m)
        return mean.T, v

    def forecast_moments(self, state) -> tuple[np.ndarray, np.ndarray]:
        """The float64 means and variances ``(n, L + 1)`` of the forecasts that ``predict`` returned
        with ``state`` (its action is ``gaussian_forecast`` of them; module docstring)."""
        if not self.lead_steps:
            raise UserInputError(f"{self.name} was built for a task without lead times: it does not forecast")
        k = state[1]
        if self.clairvoyant:
            return self._ship_moments(state[0][:SHIP_STATES], state[3], self._gain_rows(k, int(k.min()), int(k.max())))
        w = np.exp(state[2]) if self.n_hypotheses > 1 else None
        return self._bank_moments(state[0][:, :self.dim_x, :], w, self.gains.index(k))

    def _general_step(self, x, z, start, rows):
        """Predict + update when the environments are at different steps (gathered gains).
        ``x (M, d, n)``; returns the new ``[x(k|k); H x(k|k-1)]`` buffer and the innovations ``(M, n)``."""
        M, d = self.n_hypotheses, self.dim_x
        n = len(z)
        x = np.matmul(self.bank.F, x)
        if start.any():
            x[:, :, np.flatnonzero(start)] = self.bank.m0[:, :, None]
        out = np.empty((M, d + 1, n))
        out[:, d, :] = np.matmul(self.bank.H, x)[:, 0, :]
        nu = z[None, :] - out[:, d, :]
        K = self.gains.K[rows, ..., 0].transpose(1, 2, 0)  # (M, d, n)
        out[:, :d, :] = x + K * nu[:, None, :]
        return out, nu

    # -- the ship filter with a known forcing (clairvoyant; known-input in baselines.known_input) --
    def _gain_rows(self, k: np.ndarray, lo: int, hi: int):
        """Gain-table rows of the step counts ``k`` (``lo``, ``hi``: their least and greatest): one
        int when every environment is on the same row (lockstep, or past the stationary point),
        else ``(n,)``; the table is extended first."""
        self.gains.extend(hi + 1)
        last = len(self.gains) - 1
        if lo >= last or lo == hi:
            return min(lo, last)
        return np.minimum(k, last)

    def _ship_gains(self, rows) -> np.ndarray:
        """The ship part ``K_s`` of the shared gains at ``rows``: ``(2, 1)`` for one row, else ``(2, n)``."""
        table = self._ship_gain_table
        if table.shape[1] != len(self.gains):  # the gain table grew
            table = self._ship_gain_table = np.ascontiguousarray(self.gains.K[:, 0, :SHIP_STATES, 0].T)
        if isinstance(rows, (int, np.integer)):
            return table[:, rows:rows + 1]
        return table[:, rows]

    def _ship_fused(self, row: int) -> np.ndarray:
        """``W (2, 5)`` of one whole ship step on one gain row, ``x_s(k|k) = W [x_s(k-1|k-1); g(k-1);
        z(k)]``: ``W = [(I - K_s H_s) F_ss, I - K_s H_s, K_s]``, ``H_s = [1, 0]``."""
        W = self._ship_fused_cache.get(row)
        if W is None:
            K = self._ship_gains(row)  # (2, 1)
            I_KH = np.eye(SHIP_STATES)
            I_KH[:, 0] -= K[:, 0]
            W = self._ship_fused_cache[row] = np.concatenate([I_KH @ self._F_ss, I_KH, K], axis=1)
        return W

    def _ship_step(self, xg, z, g, start, rows) -> np.ndarray:
        """One step of the ship filter with a known forcing (module docstring), state-major.
        ``xg (5, n)``: x_s(k-1|k-1) in rows 0-1, the other rows scratch; ``g (2, n)`` the forcing of
        the previous step. Where an episode starts (``start``: a mask, None for none, True for every
        environment, xg and g then unused) the prior is the ship's m0. ``rows``: the gain rows
        (:meth:`_gain_rows`). On one row without starts the step is one matmul, ``W [x; g; z]``
        (:meth:`_ship_fused`; the input's scratch rows take g and z). Returns the new ``(5, n)``."""
        s = SHIP_STATES
        out = np.empty((2 * s + 1, z.shape[0]))
        x = out[:s]
        if start is None and isinstance(rows, int):
            xg[s:2 * s] = g
            xg[2 * s] = z
            np.matmul(self._ship_fused(rows), xg, out=x)
            return out
        if start is True:
            x[...] = self._m0_s[:, None]
        else:
            np.matmul(self._F_ss, xg[:s], out=x)
            x += g
            if start is not None:
                x[:, start] = self._m0_s[:, None]
        nu = z - x[0]
        x += self._ship_gains(rows) * nu
        return out

    def _ship_actions(self, x: np.ndarray, ahead, single: bool) -> np.ndarray:
        """The actions of the ship means ``x (2, n)``: ``[q, q']`` on Estimate ids, else
        ``q(k+h|k) = [F_ss^h x_s(k|k)]_0 + ahead`` with ``ahead (n,)`` the forcing's part."""
        if self.horizon_steps == 0:
            return output_columns(x, single)
        q = self._Fh_s @ x
        q += ahead
        return output_columns(q[None], single)

    # -- the clairvoyant filter: the waves as phasors -----------------------------------------
    def _predict_clairvoyant(self, observation, state, episode_start):
        z, single = batch_observation(observation)
        n = z.shape[0]
        start = episode_starts(episode_start, state, n)
        if state is not None:
            check_state(state, n, 4, self.name)
        if start.all():  # new episodes everywhere, a block of forcing starting now
            k, xg, g, log_w, mask = np.zeros(n, dtype=np.int64), None, None, np.zeros((1, n)), True
            waves = self._restart_waves(self.initial_state(n)[3]._replace(col=0), np.arange(n), n, k)
        else:
            xg, k, log_w, waves = state
            g = self._forcing_of(waves)  # g(k-1): the forcing of the previous step
            waves = self._next_column(waves)
            if start.any():
                k, mask = np.where(start, 0, k + 1), start
                waves = self._restart_waves(waves, np.flatnonzero(start), n, k)
            else:
                k, mask = k + 1, None
        rows = self._gain_rows(k, waves.lo, waves.hi)
        xg = self._ship_step(xg, z, g, mask, rows)
        if self.lead_steps:
            action = gaussian_forecast(*self._ship_moments(xg[:SHIP_STATES], waves, rows))
            return (action[0] if single else action), (xg, k, log_w, waves)
        ahead = waves.ahead[waves.col].real if self.horizon_steps else None
        return self._ship_actions(xg[:SHIP_STATES], ahead, single), (xg, k, log_w, waves)

    def _ship_moments(self, x: np.ndarray, forcing, rows) -> tuple[np.ndarray, np.ndarray]:
        """The forecasts' means and variances ``(n, L + 1)`` of the ship filter with a known forcing,
        with ship means ``x (2, n)`` at gain ``rows``: ``m_l = [F_ss^l x_s(k|k)]_0 + W_l(k)``, W_l the
        forcing's part ``forcing.wave`` (:class:`HarmonicWaves`, ``KnownLeads``), and the ship block's
        variance (module docstring)."""
        mean = np.ascontiguousarray(x.T) @ self._ship_reach
        mean += forcing.wave
        return mean, self._lead_variance(rows)[:, 0]

    @staticmethod
    def _forcing_of(waves: HarmonicWaves) -> np.ndarray:
        """``[g_0; g_1] (2, n)`` at the current column (a view of the complex forcing)."""
        return waves.forcing[waves.col].view(np.float64).reshape(-1, SHIP_STATES).T

    def _next_column(self, waves: HarmonicWaves) -> HarmonicWaves:
        """The waves one step on: the next column of the block, or a new block."""
        col, lo, hi = waves.col + 1, waves.lo + 1, waves.hi + 1
        if self.lead_steps:
            waves = self._next_wave(waves)
        if col < WAVE_BLOCK:
            return waves._replace(col=col, lo=lo, hi=hi)
        phasors, forcing = self._run_waves(waves.phasors, waves.rotation, WAVE_BLOCK)
        ahead_phasors, ahead = waves.ahead_phasors, waves.ahead
        if self.horizon_steps:
            ahead_phasors, ahead = self._run_waves(ahead_phasors, waves.rotation[:self.n_components], WAVE_BLOCK)
        return waves._replace(col=0, lo=lo, hi=hi, phasors=phasors, forcing=forcing, ahead_phasors=ahead_phasors,
                              ahead=ahead)

    def _next_wave(self, waves: HarmonicWaves) -> HarmonicWaves:
        """The waves' part of the forecasts one step on, O(L + N) per environment (module docstring),
        ``W_L(k+1) = Re(sum_i eta_i^(L) p_i(k+1))`` with ``p_i(k+1) = rho_i p_i(k)`` (each entry lives
        L steps, so the rounding stays that of L subtractions)."""
        L = self.lead_steps
        g = np.ascontiguousarray(self._forcing_of(waves).T)  # g(k) (n, 2)
        now = waves.now * waves.rotation[:self.n_components]
        wave = np.empty_like(waves.wave)
        np.subtract(waves.wave[:, 1:], g @ self._ship_reach_short, out=wave[:, :L])
        newest = waves.last * now
        wave[:, L] = newest.real.sum(axis=0)
        return waves._replace(now=now, wave=wave)

    def _run_waves(self, phasors: np.ndarray, rotation: np.ndarray, cols: int, copy: bool = True):
        """``(phasors cols steps on, sums (cols, m))``: the sums of the phasors at ``cols`` steps,
        turning them by ``rotation`` once per step (the simulator's ``_wave_forcing``);
        ``copy=False`` turns ``phasors`` itself."""
        if copy:
            phasors = np.array(phasors, order="C")  # the state's stay as they were
        return phasors, _wave_forcing(phasors, rotation, cols)

    def _episode_waves(self, seas: np.ndarray):
        """``(rotation (2N, m), p0 (N, m), phasors (2N, m), ahead_phasors (N, m) or None, leads (m, L + 1,
        N) or None)`` of new episodes from their sea vectors ``seas (m, 2 + 4 N)``, at their step 0:
        the blocks of F (``discretize_seas_blocks``), the wave states of m0 (``seas_initial_mean``),
        the forcing phasors (the simulator's), ``e_i = eta_i p_i`` (module docstring) on Predict ids
        and the ``eta_i^(l)`` of every lead on Forecast ids."""
        seas = np.asarray(seas, dtype=float)
        N, d = self.n_components, self.dim_x
        if seas.ndim != 2 or seas.shape[1] < 2 or (seas.shape[1] - 2) % 4 != 0:
            raise UserInputError(f"{self.name}: sea vectors must be shaped (n, 2 + 4 N), got {seas.shape}")
        if seas.shape[1] != 2 + 4 * N:
            raise UserInputError(f"{self.name}: the episode's model has {2 + (seas.shape[1] - 2) // 2} states, "
                                 f"the filter {d}")
        if not np.all(np.isfinite(seas)):
            raise UserInputError(f"{self.name}: the episodes' sea vectors must be finite")
        m = seas.shape[0]
        comps = seas[:, 2:].reshape(m, N, 4)  # [A_i, w_i, b_i, w_ei] per component
        blocks = discretize_seas_blocks(self.sea_model, comps[..., 1], seas[:, 0], seas[:, 1])
        gamma = blocks.coupling_phasors()  # (m, 2, N)
        x0 = seas_initial_mean(self.sea_model, comps[..., 0], comps[..., 2])
        phasors = _wave_phasors(gamma, x0)
        rotation = _rotations(blocks.rotation.T)
        p0 = np.empty((N, m), dtype=complex)
        p0.real, p0.imag = x0[:, SHIP_STATES + 1::2].T, x0[:, SHIP_STATES::2].T
        ahead_phasors = None
        if self.horizon_steps:
            # eta_i = gamma_0i P_0(rho_i) + gamma_1i P_1(rho_i), P_r(rho) = sum_j [F_ss^(h-1-j)]_0r rho^j
            # (Horner's rule)
            rho, reach, eta = blocks.rotation, self._reach, []
            for r in range(SHIP_STATES):
                P = np.full(rho.shape, reach[-1, r], dtype=complex)
                for j in range(self.horizon_steps - 2, -1, -1):
                    P *= rho
                    P += reach[j, r]
                eta.append(P * gamma[:, r])
            ahead_phasors = np.ascontiguousarray((eta[0] + eta[1]).T * p0)
        leads = None
        if self.lead_steps:
            # eta^(0) = 0, eta^(l+1) = rho eta^(l) + c_l,  c_l = [F_ss^l]_00 gamma_0 + [F_ss^l]_01 gamma_1
            reach, rho = self._ship_reach.T, blocks.rotation
            leads = np.zeros((m, self.lead_steps + 1, N), dtype=complex)
            for l in range(self.lead_steps):
                leads[:, l + 1] = rho * leads[:, l] + reach[l, 0] * gamma[:, 0] + reach[l, 1] * gamma[:, 1]
        return rotation, p0, phasors, ahead_phasors, leads

    def _restart_waves(self, waves: HarmonicWaves, idx: np.ndarray, n: int, k: np.ndarray) -> HarmonicWaves:
        """``waves`` with new episodes in the environments ``idx`` from the current column on (new
        arrays: the old state stays valid)."""
        rotation, p0, phasors, ahead_phasors, leads = self._episode_waves(self._seas(idx, n))
        c, cols = waves.col, WAVE_BLOCK - waves.col
        phasors, forcing = self._run_waves(phasors, rotation, cols, copy=False)

        def put(old, new, rows=slice(None)):
            out = old.copy()
            out[rows, idx] = new
            return out

        new = {"lo": 0, "hi": int(k.max()), "rotation": put(waves.rotation, rotation), "p0": put(waves.p0, p0),
               "phasors": put(waves.phasors, phasors), "forcing": put(waves.forcing, forcing, slice(c, None))}
        if self.horizon_steps:
            ahead_phasors, ahead = self._run_waves(ahead_phasors, rotation[:self.n_components], cols, copy=False)
            new.update(ahead_phasors=put(waves.ahead_phasors, ahead_phasors),
                       ahead=put(waves.ahead, ahead, slice(c, None)))
        if self.lead_steps:
            table = waves.wave.copy()
            table[idx] = np.einsum("mli,im->ml", leads, p0).real  # W_l(0) = Re(sum_i eta_i^(l) p_i(0))
            new.update(now=put(waves.now, p0), last=put(waves.last, leads[:, -1].T), wave=table)
        return waves._replace(**new)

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
