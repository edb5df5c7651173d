"""Buoy-motion estimation environments: ``BuoyEstimate-v0`` and ``BuoyPredict-v0``.

Description
    A free-floating axisymmetric buoy (default the ``toroid-2m`` preset) moves in a random
    short-crested JONSWAP sea; its six-DOF motion is the random-phase superposition of
    :mod:`ship_gym.buoy.timedomain` through the RAOs of :mod:`ship_gym.buoy.analysis`. A strap-down
    motion package at the CG samples three accelerometers (with the gravity component that roll and
    pitch put on them) and three rate gyros, with per-episode bias and white noise, every ``dt``.
    The estimator recovers the motion from these samples alone, as the seed's buoy users did.

Spaces
    Observation: ``Box((6,), float32)``, the IMU sample
    ``[f_x, f_y, f_z (m/s^2, f_z ~ g), p, q, r (rad/s)]`` in body axes.
    Action, ``BuoyEstimate-v0``: ``Box((6,), float32)``, the estimate of
    ``[surge, sway, heave (m), roll, pitch, yaw (rad)]`` at the time of the last observation,
    bounds +-30 m and +-pi rad. ``BuoyPredict-v0``: ``Box((1,), float32)``, the prediction of the
    heave ``horizon`` seconds (``h = horizon / dt`` steps) after the last observation, +-30 m.

Rewards
    Estimate: ``-sum_j w_j (a_j - x_j)^2`` against the true displacement/angle at the time of the
    observation the action answered (``weights`` default ``(1, 1, 1, 1, 1, 1)`` in m^2 and rad^2).
    Predict: as the ship ids, the prediction made with observation ``k`` is paid exactly h steps
    later, by the step that receives the action answering observation ``k + h`` (the step whose
    true state it predicted): ``r = -(a_k - z(t_{k+h}))^2``; the first ``h`` steps of an episode
    pay 0 and the last h predictions of an episode are never paid.

Starting state
    Per episode: ``Hs ~ U(hs_range)``, ``Tp ~ U(tp_range)``, mean wave direction ``~ U(0, 2 pi)``,
    ``n_components`` components on equal bins of ``[0.5, 4] w_p`` each at a random point of its
    bin with a random phase and a direction drawn from the cos-2s spreading (``spread``; None for
    long-crested); IMU biases ``~ N(0, bias^2)``. All draws use the env's ``np_random`` (the
    vector env's one generator, batched over its sub-envs, so ``make_vec(id, num_envs=1)``
    reproduces ``make(id)``); noise is drawn in blocks of 256 samples.

Info
    ``state``: true ``[x, y, z, phi, theta, psi, and their rates]`` (12,) at the time of the
    returned observation; ``sea``: ``[Hs, Tp, heading, spread or 0, w (K), a (K), phase (K),
    direction (K)]`` (privileged); Predict also ``target``: the heave ``horizon`` s later (what the
    prediction made now will be scored against). Vector infos carry ``"_key"`` masks.

Episode end
    No termination; truncation after ``max_episode_steps`` (600 steps = 300 s at dt = 0.5 s),
    by ``TimeLimit`` for ``gym.make`` and by the vector env itself. The vector env autoresets in
    NEXT_STEP mode by default (the step after a done resets that sub-env, ignores its action, pays
    0), or, with ``autoreset_mode=AutoresetMode.SAME_STEP``, on the step that ends the episode: it
    returns the next episode's first observation and the ended one's last in ``info["final_obs"]``
    (:mod:`ship_gym.autoreset`). When every sub-env ends at once (always, unless masked resets
    have staggered them) the episodes are NEXT_STEP's, without its reset steps.

Arguments
    ``body`` (preset name, :class:`~ship_gym.buoy.geometry.Body` or mapping), ``dt``,
    ``hs_range``, ``tp_range``, ``gamma``, ``spread``, ``n_components``, ``accel_noise``,
    ``accel_bias``, ``gyro_noise``, ``gyro_bias``, ``source`` (hydrodynamics), ``weights``
    (Estimate), ``horizon`` (Predict); the vector env adds ``num_envs``, ``max_episode_steps`` and
    ``autoreset_mode``.

Version history
    v0: initial version.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..autoreset import check_autoreset_mode, same_step_info
from ..checks import (
    argument_names, check_actions, check_argument_names, check_count, check_options, check_real, check_reals,
    check_reset_mask, whole_steps,
)
from ..task import DeclaresTask, TaskSpec
from ..waves import jonswap
from .analysis import motion_coefficients, solve_raos
from .geometry import Body, body_from_dict, preset
from .registration import MAX_EPISODE_STEPS
from .timedomain import IMUModel, bins, component_coefficients, imu_clean, sample_spread_directions

from ship_gym.errors import UserInputError

NOISE_BLOCK = 256
DISPLACEMENT_BOUND = 30.0
OBS_BOUND = np.array([100.0, 100.0, 100.0, 20.0, 20.0, 20.0], dtype=np.float32)
RAO_GRID = np.linspace(0.02, 10.0, 600)
HEAVE = 2
"""Index of the heave in the six DOFs (surge, sway, heave, roll, pitch, yaw) and in ``info["state"]``."""
ORDERS = (0, 1, 2)
"""The time derivatives of the motion the IMU needs: displacement, velocity, acceleration."""
LOOKAHEAD_STEPS = 32
"""Steps simulated at once, ahead, while every sub-env is at the same step: a step's cost is mostly
numpy's fixed cost per operation, which a block of steps pays once."""
LOOKAHEAD_ROWS = 640
"""At most this many (step, sub-env) pairs per block: 32 steps up to 20 sub-envs, one step from 640 on."""


@dataclass(frozen=True)
class BuoyEnvConfig:
    """Physical parameters of a buoy env (shared by the single and the vector env and the baselines)."""

    body: Body
    dt: float = 0.5
    hs_range: tuple = (0.5, 4.0)
    tp_range: tuple = (5.0, 14.0)
    gamma: float = 3.3
    spread: float | None = 10.0
    n_components: int = 48
    imu: IMUModel = field(default_factory=IMUModel)
    source: str = "closed-form"
    weights: tuple = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    horizon: float = 2.0
    rao_grid: np.ndarray = field(default=None, repr=False, compare=False)
    rao_inline: np.ndarray = field(default=None, repr=False, compare=False)

    @property
    def horizon_steps(self) -> int:
        return int(round(self.horizon / self.dt))

    @property
    def sea_size(self) -> int:
        return 4 + 4 * self.n_components


@functools.lru_cache(maxsize=32)
def inline_raos(body: Body, source: str = "closed-form") -> np.ndarray:
    """The body's heading-0 RAOs on :data:`RAO_GRID` ``(n, 6)`` complex, computed once per body and
    source and shared, read-only, by every env of that body."""
    coeffs, bv, _ = motion_coefficients(body, RAO_GRID, source)
    inline = solve_raos(body, coeffs, bv)
    inline.flags.writeable = False
    return inline


def make_config(
    body="toroid-2m",
    dt: float = 0.5,
    hs_range=(0.5, 4.0),
    tp_range=(5.0, 14.0),
    gamma: float = 3.3,
    spread: float | None = 10.0,
    n_components: int = 48,
    accel_noise: float = 0.01,
    accel_bias: float = 0.02,
    gyro_noise: float = 0.002,
    gyro_bias: float = 0.005,
    source: str = "closed-form",
    weights=(1.0, 1.0, 1.0, 1.0, 1.0, 1.0),
    horizon: float = 2.0,
) -> BuoyEnvConfig:
    """Validate the env arguments and compute the RAOs on :data:`RAO_GRID`."""
    if isinstance(body, str):
        body = preset(body)
    elif isinstance(body, dict):
        body = body_from_dict(body)
    elif not isinstance(body, Body):
        raise UserInputError(f"body must be a preset name, a Body or a mapping, got {type(body).__name__}")
    for name, value in (("dt", dt), ("gamma", gamma), ("accel_noise", accel_noise), ("accel_bias", accel_bias),
                        ("gyro_noise", gyro_noise), ("gyro_bias", gyro_bias), ("horizon", horizon)):
        check_real(name, value)
    check_real("spread", spread, allow_none=True)
    n_components = check_count("n_components", n_components)
    for name, value in (("hs_range", hs_range), ("tp_range", tp_range), ("weights", weights)):
        check_reals(name, value)
    if not (math.isfinite(dt) and dt > 0):
        raise UserInputError(f"dt must be positive, got {dt!r}")
    for name, rng in (("hs_range", hs_range), ("tp_range", tp_range)):
        if np.shape(rng) != (2,):
            raise UserInputError(f"{name} must be (low, high), got {rng!r}")
        lo, hi = (float(v) for v in rng)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
            raise UserInputError(f"{name} must be (low, high) with 0 < low <= high, got {rng!r}")
    if spread is not None and not (math.isfinite(spread) and spread > 0):
        raise UserInputError(f"spread must be positive or None, got {spread!r}")
    w = np.asarray(weights, dtype=float)
    if w.shape != (6,) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise UserInputError(f"weights must be 6 non-negative numbers, got {weights!r}")
    whole_steps("horizon", "prediction horizon", horizon, dt, MAX_EPISODE_STEPS, "no prediction would ever be paid")
    jonswap(np.array([1.0]), 1.0, 10.0, gamma)  # validates gamma
    imu = IMUModel(accel_noise, accel_bias, gyro_noise, gyro_bias)
    inline = inline_raos(body, source)
    return BuoyEnvConfig(
        body=body,
        dt=float(dt),
        hs_range=tuple(float(v) for v in hs_range),
        tp_range=tuple(float(v) for v in tp_range),
        gamma=float(gamma),
        spread=None if spread is None else float(spread),
        n_components=int(n_components),
        imu=imu,
        source=source,
        weights=tuple(float(v) for v in w),
        horizon=float(horizon),
        rao_grid=RAO_GRID,
        rao_inline=inline,
    )


class _BuoyCore:
    """Batched simulator of ``n`` buoys, every draw from one generator (the env's ``np_random``).

    The per-episode arrays are stored components first and sub-envs last (``iomega (K, n)``,
    ``coeffs (6, K, n)``): ``einsum`` adds the terms of each sum in the order k = 0, 1, ... in either
    layout (the results are the same to the bit as with sub-envs first), and with the sub-envs last
    its inner loop runs over them rather than over the six DOFs: fewer, longer loops.

    Steps are simulated ahead, :attr:`lookahead` at a time while every sub-env is at the same step
    (:data:`LOOKAHEAD_STEPS`): the motion and the IMU do not depend on the actions, and a block of
    steps never reaches a draw (a reset ends it; it stops before the next block of noise), so each
    step's numbers are those it would have on its own. ``future`` (Predict; Estimate does not
    report it): also compute the heave ``horizon`` seconds ahead."""

    def __init__(self, config: BuoyEnvConfig, n: int, future: bool = True):
        self.cfg = config
        self.n = n
        self.future = future
        K = config.n_components
        self.rng: np.random.Generator | None = None
        self.k = np.zeros(n, dtype=np.int64)
        self.rows = np.arange(n)
        self.iomega = np.ones((K, n), dtype=complex)  # i w, per component and sub-env
        self.powers = np.ones((len(ORDERS), K, n), dtype=complex)  # (i w)^order
        self.coeffs = np.zeros((6, K, n), dtype=complex)
        self.bias = np.zeros((n, 6))
        self.noise = np.zeros((n, NOISE_BLOCK, 6))
        self.sea = np.zeros((n, config.sea_size))
        self.pred = np.zeros((n, max(config.horizon_steps, 1)))
        self.lookahead = max(1, min(LOOKAHEAD_STEPS, LOOKAHEAD_ROWS // n))
        self._ahead = None  # (k at its first step, observations, states, future heaves) of the steps simulated

    def reset(self, idx: np.ndarray) -> None:
        """New episodes (sea, IMU biases, noise block) for the sub-environments ``idx``, batched.

        JONSWAP depends on omega only through omega / wp: ``S(w; Hs, wp) = Hs^2 / wp S(w / wp; 1, 1)``,
        so the bins of all the seas come from one unit spectrum."""
        cfg, rng = self.cfg, self.rng
        m, K = len(idx), cfg.n_components
        hs = rng.uniform(*cfg.hs_range, size=m)
        tp = rng.uniform(*cfg.tp_range, size=m)
        heading = rng.uniform(0.0, 2 * np.pi, size=m)
        wp = (2 * np.pi / tp)[:, None]
        unit_centres, unit_dw = bins(0.5, 4.0, K)
        nu = unit_centres + rng.uniform(-0.5, 0.5, (m, K)) * unit_dw  # omega / wp
        omega = wp * nu
        amp = np.sqrt(2.0 * hs[:, None] ** 2 * jonswap(nu, 1.0, 2 * np.pi, cfg.gamma) * unit_dw)
        phase = rng.uniform(0.0, 2 * np.pi, (m, K))
        direction = sample_spread_directions(rng, (m, K), heading[:, None], cfg.spread)
        self.bias[idx] = rng.normal(0.0, 1.0, (m, 6)) * cfg.imu.bias_std
        self.noise[idx] = rng.normal(0.0, 1.0, (m, NOISE_BLOCK, 6))
        iw = 1j * omega.T
        self.iomega[:, idx] = iw
        # the derivatives' factors depend on the episode only; they are not folded into the
        # coefficients, since (e (i w)^m) c and e ((i w)^m c) round differently
        self.powers[:, :, idx] = np.stack([iw**order for order in ORDERS])
        self.coeffs[:, :, idx] = component_coefficients(omega, amp, phase, direction, cfg.rao_grid, cfg.rao_inline).T
        spread = np.full((m, 1), cfg.spread or 0.0)
        self.sea[idx] = np.concatenate([hs[:, None], tp[:, None], heading[:, None], spread, omega, amp, phase, direction], axis=1)
        self.k[idx] = 0
        self.pred[idx] = 0.0
        self._ahead = None

    def motion(self, e: np.ndarray) -> np.ndarray:
        """Displacement, velocity and acceleration ``(steps, 3, 6, n)`` from ``e = e^{i w t}``
        ``(steps, K, n)``: ``d^m x_j / dt^m = Re sum_k c_kj (i w_k)^m e^{i w_k t}``
        (:mod:`ship_gym.buoy.timedomain`), the three orders in one sum."""
        return np.einsum("smkn,jkn->smjn", e[:, None] * self.powers, self.coeffs).real

    def heave(self, e: np.ndarray) -> np.ndarray:
        """The heave ``(steps, n)`` alone, ``Re sum_k c_kz e^{i w_k t}`` (``(i w)^0 = 1`` leaves ``e`` as it is)."""
        return np.einsum("skn,kn->sn", e, self.coeffs[HEAVE]).real

    def simulate(self, steps: int):
        """IMU samples ``(steps, n, 6)``, true states ``(steps, n, 12)`` and future heave
        ``(steps, n)`` (None without ``future``) at the current step of every sub-env and the
        ``steps - 1`` after it, with the noise drawn so far."""
        cfg = self.cfg
        k = self.k + np.arange(steps)[:, None]
        t = k * cfg.dt
        if self.future:
            ahead, h = t + cfg.horizon, cfg.horizon_steps
            if 0 < h < steps and (ahead[:-h] == t[h:]).all():
                # t + horizon is exactly the time h steps later: one exponential serves both
                e = np.exp(self.iomega * np.concatenate([t, ahead[-h:]])[:, None])
                e, e_ahead = e[:steps], e[h:]
            else:
                e, e_ahead = np.exp(self.iomega * t[:, None]), np.exp(self.iomega * ahead[:, None])
            future = self.heave(e_ahead)
        else:
            e, future = np.exp(self.iomega * t[:, None]), None
        disp, vel, acc = self.motion(e).transpose(1, 0, 3, 2)  # each (steps, n, 6)
        noise = self.noise[self.rows, k % NOISE_BLOCK] * cfg.imu.noise_std
        obs = imu_clean(disp, vel, acc) + self.bias + noise
        state = np.concatenate([disp, vel], axis=-1)
        return obs.astype(np.float32), state, future

    def observe(self, stepped: bool = True):
        """IMU samples, true states and future heave (None without ``future``) at the current step
        of every sub-env, from the steps simulated ahead (simulating the next ones when they are used up).

        ``stepped``: called after a step (which may have reached a new block of noise); a reset
        observes again where the other sub-envs already are and must not draw their noise anew."""
        k = self.k
        block = k % NOISE_BLOCK
        refill = np.nonzero((block == 0) & (k > 0))[0] if stepped else ()
        if len(refill):  # once every NOISE_BLOCK steps of each sub-env
            self.noise[refill] = self.rng.normal(0.0, 1.0, (len(refill), NOISE_BLOCK, 6))
            self._ahead = None
        j = -1
        if self._ahead is not None:
            k0, obs = self._ahead[:2]
            j = k[0] - k0[0]
            if not (0 <= j < len(obs) and (k - k0 == j).all()):  # every sub-env j steps on
                j = -1
        if j < 0:
            lockstep = (k == k[0]).all()
            steps = min(self.lookahead, NOISE_BLOCK - block[0]) if lockstep else 1
            self._ahead = (k.copy(), *self.simulate(steps))
            j = 0
        _, obs, state, future = self._ahead
        return obs[j], state[j], None if future is None else future[j]


class _BuoyTask(DeclaresTask):
    """What the single and the vector buoy env share: the declared task and the construction of the
    config, the simulator and the single spaces."""

    def _declare_task(self, env_id, episode_steps, observation_space, action_space) -> TaskSpec:
        """The heave scored (Predict), or the weighted six-DOF displacement (Estimate, its reward);
        no Bayes-optimal oracle."""
        config, predict = self.config, self.predict
        return TaskSpec(
            env_id=env_id, family="buoy", dt=config.dt, horizon_steps=config.horizon_steps if predict else 0,
            episode_steps=episode_steps, observation_space=observation_space, action_space=action_space,
            scored_state=HEAVE, scored_action=0 if predict else HEAVE, weights=None if predict else config.weights,
            has_oracle=False, sea_kind="jonswap", n_components=config.n_components, sea_size=config.sea_size,
            model=config, sea_prior={"hs": config.hs_range, "tp": config.tp_range, "gamma": config.gamma,
                                     "spread": config.spread, "components": config.n_components},
        )

    def _build(self, n: int, render_mode, kwargs: dict) -> tuple[spaces.Box, spaces.Box]:
        """Config and simulator of ``n`` sub-envs; returns the single observation and action spaces."""
        if render_mode is not None:
            raise UserInputError("buoy envs do not render")
        # an unknown name is a TypeError listing the valid ones
        self.config = make_config(**check_argument_names(type(self), kwargs,
                                                         argument_names(type(self), *argument_names(make_config))))
        self._core = _BuoyCore(self.config, n, future=self.predict)
        self._weights = np.asarray(self.config.weights)
        self._state = None
        if self.predict:
            action = spaces.Box(-DISPLACEMENT_BOUND, DISPLACEMENT_BOUND, (1,), dtype=np.float32)
        else:
            hi = np.array([DISPLACEMENT_BOUND] * 3 + [np.pi] * 3, dtype=np.float32)
            action = spaces.Box(-hi, hi, dtype=np.float32)
        return spaces.Box(-OBS_BOUND, OBS_BOUND, dtype=np.float32), action


class _BuoyEnvBase(_BuoyTask, gym.Env):
    metadata = {"render_modes": []}
    predict = False

    def __init__(self, render_mode=None, **kwargs):
        self.observation_space, self.action_space = self._build(1, render_mode, kwargs)

    def _info(self, state, future):
        info = {"state": state[0].copy(), "sea": self._core.sea[0].copy()}
        if self.predict:
            info["target"] = float(future[0])
        return info

    def reset(self, *, seed=None, options=None):
        check_options(options, ())
        super().reset(seed=seed)
        self._core.rng = self.np_random
        self._core.reset(np.array([0]))
        obs, state, future = self._core.observe()
        self._state = state
        return obs[0], self._info(state, future)

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        core = self._core
        a = check_actions(action, self.action_space.shape)
        if self.predict:
            # As the ship ids: step t pays the prediction made at t - h against the heave at
            # observation t (the state this step's action answers), exactly h steps later.
            k, h = core.k[0], self.config.horizon_steps
            reward = -float((core.pred[0, k % h] - self._state[0, HEAVE]) ** 2) if k >= h else 0.0
            core.pred[0, k % h] = a[0]
        else:
            reward = -float(np.sum(self._weights * (a - self._state[0, :6]) ** 2))
        core.k += 1
        obs, state, future = core.observe()
        self._state = state
        return obs[0], reward, False, False, self._info(state, future)


class BuoyEstimateEnv(_BuoyEnvBase):
    __doc__ = __doc__
    predict = False


class BuoyPredictEnv(_BuoyEnvBase):
    __doc__ = __doc__
    predict = True


class _BuoyVectorEnvBase(_BuoyTask, VectorEnv):
    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}
    autoreset_mode = metadata["autoreset_mode"]  # the default; an instance declares its own (TorchRL reads it)
    predict = False

    def __init__(self, num_envs: int = 1, max_episode_steps: int | None = MAX_EPISODE_STEPS, render_mode=None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, **kwargs):
        self.num_envs = check_count("num_envs", num_envs)
        self.autoreset_mode = check_autoreset_mode(autoreset_mode)
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        self.max_episode_steps = check_count("max_episode_steps", max_episode_steps, allow_none=True)
        self.single_observation_space, self.single_action_space = self._build(self.num_envs, render_mode, kwargs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)

    def _infos(self, state, future):
        n = self.num_envs
        ones = np.ones(n, dtype=bool)
        info = {"state": state.copy(), "_state": ones, "sea": self._core.sea.copy(), "_sea": ones.copy()}
        if self.predict:
            info["target"] = future.copy()
            info["_target"] = ones.copy()
        return info

    def reset(self, *, seed=None, options=None):
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise UserInputError("the native buoy vector env takes one integer seed for all sub-environments")
        mask = check_options(options, ("reset_mask",)).get("reset_mask")
        if mask is not None:
            mask = check_reset_mask(mask, self.num_envs)
        if seed is not None or self._np_random is None:
            self._np_random, self._np_random_seed = seeding.np_random(seed)
        self._core.rng = self._np_random
        # A mask before the first reset starts every sub-env (as the ship vector env): none has an episode yet.
        idx = np.arange(self.num_envs) if mask is None or self._state is None else np.flatnonzero(mask)
        self._core.reset(idx)
        self._autoreset[idx] = False
        obs, state, future = self._core.observe(stepped=False)
        self._state = state
        return obs, self._infos(state, future)

    def step(self, actions):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        core, n = self._core, self.num_envs
        a = check_actions(actions, (n,) + self.single_action_space.shape)
        reset_now = self._autoreset  # (replaced, not written to, below)
        live = ~reset_now
        if self.predict:
            h, rows = self.config.horizon_steps, core.rows
            slot = core.k % h
            paid = live & (core.k >= h)
            rewards = np.where(paid, -((core.pred[rows, slot] - self._state[:, HEAVE]) ** 2), 0.0)
            core.pred[rows[live], slot[live]] = a[live, 0]
        else:
            err = np.sum(self._weights * (a - self._state[:, :6]) ** 2, axis=1)
            rewards = np.where(live, -err, 0.0)
        core.k += live
        if reset_now.any():  # NEXT_STEP autoreset of finished sub-envs
            core.reset(np.flatnonzero(reset_now))
        obs, state, future = core.observe()
        self._state = state
        terminated = np.zeros(n, dtype=bool)  # a buoy episode only ever ends by its time limit
        truncated = terminated.copy() if self.max_episode_steps is None else live & (core.k >= self.max_episode_steps)
        ended = truncated.copy()
        infos = self._infos(state, future)
        if self.autoreset_mode is AutoresetMode.NEXT_STEP:
            self._autoreset = ended
        elif ended.any():  # SAME_STEP: the draws of NEXT_STEP's reset step, on this step
            core.reset(np.flatnonzero(ended))
            last_obs, last_infos = obs, infos
            obs, state, future = core.observe(stepped=False)
            self._state = state
            infos = same_step_info(self._infos(state, future), last_obs, last_infos, ended)
        return obs, rewards, terminated, truncated, infos


class BuoyEstimateVectorEnv(_BuoyVectorEnvBase):
    """Native batched ``BuoyEstimate-v0`` (see :class:`BuoyEstimateEnv`)."""

    predict = False


class BuoyPredictVectorEnv(_BuoyVectorEnvBase):
    """Native batched ``BuoyPredict-v0`` (see :class:`BuoyPredictEnv`)."""

    predict = True
