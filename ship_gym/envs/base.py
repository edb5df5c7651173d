"""The engine shared by every ship id: the batched simulator, the single env and the native vector env.

The trajectory of the ship does not depend on the estimator's actions, so the simulator draws it
ahead in chunks of :data:`CHUNK` steps (time-major buffers, one fresh buffer per chunk, so that an
observation once returned is never overwritten; a ``reset_mask`` reset, which redraws a column
already returned, copies the chunk first). A step of an env is then a lookup and the reward; a
step of the vector env is one vectorised expression over all sub-environments. Arguments, actions
and reset options are checked by :mod:`ship_gym.checks`, the one rule of every env.

Timing. ``reset()`` returns ``z(0) = q(0) + v(0)`` with ``x(0) ~ N(m0, P0)``. The
``t``-th ``step(action)`` receives the action computed after observing ``z(t)``, pays its reward
against ``x(t)``, advances to ``x(t + 1)`` and returns ``z(t + 1)``:

* Estimate ids (horizon h = 0): ``r(t) = -(action(t)[0] - q(t))^2``;
* Predict ids (h steps): ``r(t) = -(action(t - h)[0] - q(t))^2`` for ``t >= h``, 0 before: the
  prediction is paid at the step whose true state it predicted, exactly h steps after it was made.
  The last h predictions of an episode are never paid (their truth lies after the episode).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from threadpoolctl import ThreadpoolController

from ship_gym.checks import check_actions, check_count, check_options, check_real, check_reals, check_reset_mask
from ship_gym.model import (
    SHIP_STATES, LinearGaussianModel, ShipModel, discretize_seas, psd_sqrt, sea_independent_part, sea_vectors,
)
from ship_gym.task import DeclaresTask, TaskSpec
from ship_gym.waves import (
    IRREGULAR_SEA_COMPONENTS, IRREGULAR_SEA_DRAFT, IRREGULAR_SEA_GAMMA, IRREGULAR_SEA_RANGES, PAPER_SEA,
    RANDOM_SEA_COMPONENTS, RANDOM_SEA_RANGES, sample_irregular_sea, sample_random_sea,
)

CHUNK = 64
"""Steps simulated ahead at a time."""

ACTION_BOUND = 1.0e4
"""Finite, physically generous action bounds (SB3 needs finite Box bounds): positions in m,
velocities in m/s. A ship of the suite never moves more than a few tens of metres."""

SEA_KINDS = ("paper", "random", "irregular")


_SEQUENCE_FIELDS = frozenset(f.name for f in ShipModel.__dataclass_fields__.values() if isinstance(f.default, tuple))


def _model_params(kwargs: dict) -> dict:
    """Split ShipModel kwargs off the env kwargs, naming any unknown or non-numeric one."""
    fields = set(ShipModel.__dataclass_fields__) - {"_cache"}
    unknown = set(kwargs) - fields
    if unknown:
        raise ValueError(f"unknown ship-gym env argument(s): {', '.join(sorted(unknown))}")
    for name, value in kwargs.items():
        (check_reals if name in _SEQUENCE_FIELDS else check_real)(name, value)
    return kwargs


def estimate_kwargs(model_kwargs: dict) -> dict:
    """The kwargs of an Estimate id, which has no ``horizon``."""
    if "horizon" in model_kwargs:
        raise ValueError(f"horizon: an Estimate id estimates the state at the last observation and takes no "
                         f"prediction horizon (got horizon={model_kwargs['horizon']!r}); the Predict ids take one")
    return model_kwargs


def predict_horizon(horizon) -> float:
    """The ``horizon`` of a Predict id: a real number of seconds (None is not one)."""
    return check_real("horizon", horizon)


def horizon_steps(horizon: float, dt: float) -> int:
    """The prediction horizon in whole steps; ValueError if ``horizon`` is not a multiple of dt."""
    check_real("horizon", horizon)
    if not (np.isfinite(horizon) and horizon > 0):
        raise ValueError(f"prediction horizon must be positive and finite, got {horizon!r}")
    steps = round(horizon / dt)
    if steps < 1 or abs(steps * dt - horizon) > 1e-9 * max(1.0, horizon):
        raise ValueError(f"prediction horizon {horizon} s is not a whole number of steps of dt = {dt} s")
    return steps


class ShipSimulator:
    """Batched draws of the ship-wave model for ``n`` sub-environments, chunk by chunk.

    ``z[col]`` (n, 1) float32 and ``state[col]`` (n, 2) are the measurement and ship state at the
    current column; :meth:`advance` moves every sub-environment one step, :meth:`reset` starts new
    episodes (new sea, new ``x(0)``) for a mask of sub-environments at the current column.
    Draw order (the contract behind ``make_vec(id, 1) == make(id)``): a chunk refill draws process
    then measurement noise; a reset draws the seas, then ``x(0)``, then the noise of the rest of the
    chunk.
    """

    def __init__(self, base_model: ShipModel, sea_kind: str, n: int):
        if sea_kind not in SEA_KINDS:
            raise ValueError(f"sea must be one of {SEA_KINDS}, got {sea_kind!r}")
        self.base_model = base_model
        self.sea_kind = sea_kind
        self.n = n
        if sea_kind == "paper":
            self.lgm = base_model.discretize()
            self.sea = np.tile(base_model.sea_vector(), (n, 1))
            self.sea.setflags(write=False)
        else:
            # Per-episode seas: F and m0 per sub-environment, filled at every reset; H, Q, R, P0
            # do not depend on the sea (discretize_seas).
            n_comp = sea_components(base_model, sea_kind)
            p = sea_independent_part(base_model, n_comp)
            self.lgm = LinearGaussianModel(np.zeros((n,) + p.F.shape), p.H, p.Q, p.R, np.zeros((n, p.dim_x)), p.P0)
            self.sea = np.zeros((n, 2 + 4 * n_comp))
        self.dim_x = self.lgm.dim_x
        noise_sqrt = _column_space(psd_sqrt(self.lgm.Q))
        rows = np.flatnonzero(np.any(noise_sqrt != 0, axis=1))
        # A contiguous block of noisy states (the ship's) is indexed by a slice: no copies.
        self._noisy = slice(rows[0], rows[-1] + 1) if len(rows) and np.array_equal(rows, np.arange(rows[0], rows[-1] + 1)) else rows
        self._noise_sqrt = noise_sqrt[rows]
        self._prior_sqrt = _column_space(psd_sqrt(self.lgm.P0))
        self._meas_std = math.sqrt(base_model.measurement_noise)
        self.col = 0
        self._x_end = np.zeros((n, self.dim_x))

    # -- seas -----------------------------------------------------------------------------------
    def _draw_seas(self, rng: np.random.Generator, idx) -> None:
        if self.sea_kind == "paper":
            return
        m = self.n if isinstance(idx, slice) else len(idx)
        if self.sea_kind == "random":
            sea = sample_random_sea(rng, m)
        else:
            sea = sample_irregular_sea(rng, m, stiffness=self.base_model.c)
        part = discretize_seas(self.base_model, sea["amplitudes"], sea["frequencies"], sea["phases"], sea["speed"], sea["heading"])
        self.lgm.F[idx] = part.F
        self.lgm.m0[idx] = part.m0
        # Copy on write: infos hand out the sea array itself (read-only), so a reset must not
        # change an array already returned.
        self.sea = self.sea.copy()
        self.sea[idx] = sea_vectors(sea["amplitudes"], sea["frequencies"], sea["phases"], sea["speed"], sea["heading"])
        self.sea.setflags(write=False)

    def model(self, i: int) -> ShipModel:
        """The continuous model of sub-environment i's current episode."""
        if self.sea_kind == "paper":
            return self.base_model
        return ShipModel.from_sea_vector(self.sea[i], **self.base_model.ship_parameters())

    # -- simulation -----------------------------------------------------------------------------
    def _F(self, idx):
        return self.lgm.F[idx] if self.lgm.batched else self.lgm.F

    def _propagate(self, rng, idx, x, start: int) -> None:
        """Fill columns ``start..CHUNK-1`` of the sub-environments ``idx`` from ``x`` at ``start``.

        The recursion runs on the transposed state ``(d, m)``: each step is one BLAS call and the
        noise lands on contiguous rows.
        """
        m = self.n if isinstance(idx, slice) else len(idx)
        if m < 256:  # too small for BLAS to thread: skip the limiter's own cost
            return self._propagate_chunk(rng, idx, x, start)
        with _single_thread_blas():
            self._propagate_chunk(rng, idx, x, start)

    def _propagate_chunk(self, rng, idx, x, start: int) -> None:
        # Single-threaded BLAS (set by _propagate): the products here are small, and on a loaded
        # machine a threaded BLAS waiting for its second core costs more than the product.
        F = self._F(idx)
        full = isinstance(idx, slice)
        m = self.n if full else len(idx)
        cols = CHUNK - start
        # Only the ship states receive noise (Q = [[Q_ship, 0], [0, 0]]): draw for those alone.
        e = rng.standard_normal((self._noise_sqrt.shape[1], (cols - 1) * m))
        w = (self._noise_sqrt @ e).reshape(self._noise_sqrt.shape[0], cols - 1, m)
        v = rng.standard_normal((cols, m))
        ship = np.empty((cols, m, SHIP_STATES)) if not full else self.state[start:]
        xt = np.ascontiguousarray(x.T)
        ship[0] = x[:, :SHIP_STATES]
        noisy = self._noisy
        for k in range(1, cols):
            xt = _apply_t(F, xt)
            xt[noisy] += w[:, k - 1]
            ship[k] = xt[:SHIP_STATES].T
        if not full:
            self.state[start:, idx] = ship
        self.z[start:, idx, 0] = ship[:, :, 0] + self._meas_std * v
        self._x_end[idx] = xt.T

    def _new_chunk(self) -> None:
        self.z = np.empty((CHUNK, self.n, 1), dtype=np.float32)
        self.state = np.empty((CHUNK, self.n, SHIP_STATES))

    def start(self, rng: np.random.Generator) -> None:
        """Fresh buffers and new episodes everywhere, at column 0."""
        self.col = 0
        self._new_chunk()
        self.reset(rng, slice(None))

    def reset(self, rng: np.random.Generator, idx: np.ndarray) -> None:
        """New episodes for the sub-environments ``idx`` (indices or ``slice(None)``) at the current column."""
        self._draw_seas(rng, idx)
        m0 = self.lgm.m0[idx] if self.lgm.m0.ndim == 2 else self.lgm.m0
        m = self.n if isinstance(idx, slice) else len(idx)
        x0 = m0 + rng.standard_normal((m, self._prior_sqrt.shape[1])) @ self._prior_sqrt.T
        self._propagate(rng, idx, x0, self.col)

    def restart(self, rng: np.random.Generator, idx: np.ndarray) -> None:
        """:meth:`reset` at a column already handed out: copy on write first, so that no
        observation or state returned before changes."""
        self.z = self.z.copy()
        self.state = self.state.copy()
        self.reset(rng, idx)

    def advance(self, rng: np.random.Generator) -> None:
        """One step for every sub-environment; a new chunk when the current one is used up."""
        self.col += 1
        if self.col == CHUNK:
            idx = slice(None)
            x = _apply_t(self._F(idx), self._x_end.T).T
            x[:, self._noisy] += (self._noise_sqrt @ rng.standard_normal((self._noise_sqrt.shape[1], self.n))).T
            self.col = 0
            self._new_chunk()
            self._propagate(rng, idx, x, 0)


_THREADPOOLS = None


def _single_thread_blas():
    """A context limiting BLAS to one thread (the controller is built once: it scans the loaded libraries)."""
    global _THREADPOOLS
    if _THREADPOOLS is None:
        _THREADPOOLS = ThreadpoolController()
    return _THREADPOOLS.limit(limits=1, user_api="blas")


def _column_space(S: np.ndarray) -> np.ndarray:
    """Drop the zero columns of a square root (states without noise draw no random numbers)."""
    keep = np.any(S != 0, axis=tuple(range(S.ndim - 1)))
    return np.ascontiguousarray(S[..., keep])


def _apply_t(F: np.ndarray, xt: np.ndarray) -> np.ndarray:
    """``F x`` on transposed states ``xt (d, m)``, F shared ``(d, d)`` or per column ``(m, d, d)``."""
    if F.ndim == 3:
        if F.shape[0] == 1:
            return F[0] @ xt
        return np.einsum("mij,jm->im", F, xt)
    return F @ xt


def sea_components(base_model: ShipModel, sea_kind: str) -> int:
    """Wave components of every episode of a sea kind."""
    if sea_kind == "paper":
        return base_model.n_components
    return RANDOM_SEA_COMPONENTS if sea_kind == "random" else IRREGULAR_SEA_COMPONENTS


def sea_prior(base_model: ShipModel, sea_kind: str) -> dict:
    """The public distribution of a sea kind's episodes (the paper sea is fixed: its components)."""
    if sea_kind == "paper":
        return {name: getattr(base_model, name) for name in PAPER_SEA}
    if sea_kind == "random":
        return dict(RANDOM_SEA_RANGES, components=RANDOM_SEA_COMPONENTS)
    return dict(IRREGULAR_SEA_RANGES, components=IRREGULAR_SEA_COMPONENTS, gamma=IRREGULAR_SEA_GAMMA,
                draft=IRREGULAR_SEA_DRAFT)


def ship_task(env_id: str | None, base_model: ShipModel, sea_kind: str, horizon: int, episode_steps: int | None,
              observation_space: spaces.Box, action_space: spaces.Box) -> TaskSpec:
    """The :class:`~ship_gym.task.TaskSpec` of a ship id: q scored (and q' on Estimate ids), an oracle."""
    n_comp = sea_components(base_model, sea_kind)
    estimate = horizon == 0
    return TaskSpec(
        env_id=env_id, family="ship", dt=base_model.dt, horizon_steps=horizon, episode_steps=episode_steps,
        observation_space=observation_space, action_space=action_space, scored_state=0, scored_action=0,
        velocity_state=1 if estimate else None, velocity_action=1 if estimate else None,
        has_oracle=True, sea_kind=sea_kind, n_components=n_comp, sea_size=2 + 4 * n_comp,
        model=base_model, sea_prior=sea_prior(base_model, sea_kind),
    )


class ShipTaskMixin(DeclaresTask):
    """What the single env and the vector env of an id share: parameters, spaces, validation, task."""

    def _declare_task(self, env_id, episode_steps, observation_space, action_space) -> TaskSpec:
        return ship_task(env_id, self.base_model, self.sea_kind, self.horizon_steps, episode_steps,
                         observation_space, action_space)

    def _setup(self, sea: str, horizon: float | None, model_kwargs: dict):
        if not isinstance(sea, str) or sea not in SEA_KINDS:
            raise ValueError(f"sea must be one of {SEA_KINDS}, got {sea!r}")
        if sea != "paper":
            fixed = set(PAPER_SEA) & set(model_kwargs)
            if fixed:
                raise ValueError(f"the {sea} sea draws {', '.join(sorted(fixed))} per episode: they cannot be set")
        self.base_model = ShipModel(**_model_params(model_kwargs))
        self.sea_kind = sea
        self.horizon_steps = 0 if horizon is None else horizon_steps(horizon, self.base_model.dt)
        self.action_dim = SHIP_STATES if self.horizon_steps == 0 else 1


class ShipEnv(ShipTaskMixin, gym.Env):
    """One sub-environment of an id (see the id's module for the full description)."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 4}

    def __init__(self, sea: str = "paper", horizon: float | None = None, render_mode: str | None = None, **model_kwargs):
        self._setup(sea, horizon, model_kwargs)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32)
        self.action_space = spaces.Box(-ACTION_BOUND, ACTION_BOUND, shape=(self.action_dim,), dtype=np.float32)
        self._sim = ShipSimulator(self.base_model, sea, 1)
        self._act_shape = (self.action_dim,)
        self._ring = [0.0] * max(self.horizon_steps, 1)
        self._started = False

    # The current episode's model and sea.
    @property
    def model(self) -> ShipModel:
        return self._sim.model(0)

    @property
    def sea(self) -> np.ndarray:
        return self._sim.sea[0].copy()

    def _sync(self):
        sim = self._sim
        self._q = sim.state[:, 0, 0].tolist()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        check_options(options, ())
        super().reset(seed=seed)
        if seed is not None or not self._started:
            self._sim.start(self.np_random)
        else:
            # As the vector env's autoreset: the step after the episode's end starts the next one.
            self._sim.advance(self.np_random)
            self._sim.reset(self.np_random, np.array([0]))
        self._started = True
        self._sync()
        self._k = 0
        self._history = {"q": [], "z": [], "action": []} if self.render_mode else None
        return self._observation()

    def _observation(self):
        sim, col = self._sim, self._sim.col
        if self._history is not None:
            self._history["q"].append(self._q[col])
            self._history["z"].append(float(sim.z[col, 0, 0]))
        return sim.z[col, 0], {"state": sim.state[col, 0], "sea": sim.sea[0].copy()}

    def step(self, action):
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before step()")
        values = check_actions(action, self._act_shape, as_list=True)
        q = self._q[self._sim.col]
        h = self.horizon_steps
        if h == 0:
            err = values[0] - q
            reward = -(err * err)
        else:
            slot = self._k % h
            err = self._ring[slot] - q
            reward = -(err * err) if self._k >= h else 0.0
            self._ring[slot] = values[0]
        if self._history is not None:
            self._history["action"].append(values)
        self._k += 1
        col = self._sim.col + 1
        if col == CHUNK:
            self._sim.advance(self.np_random)
            self._sync()
        else:
            self._sim.col = col
        obs, info = self._observation()
        if self.render_mode == "human":
            self.render()
        return obs, reward, False, False, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from ship_gym.envs.render import render_episode

        return render_episode(self, self.render_mode)

    def close(self):
        from ship_gym.envs.render import close_render

        close_render(self)


class ShipVectorEnv(ShipTaskMixin, VectorEnv):
    """Native batched numpy vector env of an id: ``num_envs`` sub-environments stepped at once.

    Autoreset NEXT_STEP: the step after a sub-environment's episode ends ignores its action, pays
    reward 0 and returns the first observation of its next episode. Episodes end by truncation at
    ``max_episode_steps`` (the ship never terminates). ``reset(options={"reset_mask": m})`` (the
    only option; ``m`` booleans, one per sub-environment) starts new episodes for the True ones and
    returns the others' last observation again; their pending autoreset stays due.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, sea: str = "paper", horizon: float | None = None,
                 max_episode_steps: int | None = None, render_mode: str | None = None, **model_kwargs):
        num_envs = check_count("num_envs", num_envs)
        max_episode_steps = check_count("max_episode_steps", max_episode_steps, allow_none=True)
        if render_mode is not None:
            raise ValueError("the native vector env does not render; render a single env instead")
        self._setup(sea, horizon, model_kwargs)
        self.num_envs = num_envs
        self.max_episode_steps = max_episode_steps
        self.render_mode = None
        self.single_observation_space = spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32)
        self.single_action_space = spaces.Box(-ACTION_BOUND, ACTION_BOUND, shape=(self.action_dim,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._sim = ShipSimulator(self.base_model, sea, self.num_envs)
        self._act_shape = (self.num_envs, self.action_dim)
        self._ring = np.zeros((max(self.horizon_steps, 1), self.num_envs))
        self._k = np.zeros(self.num_envs, dtype=np.int64)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._step_count = 0
        self._started = False

    @property
    def models(self) -> tuple[ShipModel, ...]:
        """The continuous model of every sub-environment's current episode."""
        return tuple(self._sim.model(i) for i in range(self.num_envs))

    @property
    def sea(self) -> np.ndarray:
        """``(num_envs, 2 + 4 N)`` read-only: the current seas (``ShipModel.sea_vector`` layout)."""
        return self._sim.sea

    @property
    def lgm(self) -> LinearGaussianModel:
        """The discrete model of every sub-environment's current episode (F, m0 batched on random seas)."""
        return self._sim.lgm

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        if isinstance(seed, (list, tuple)):
            raise ValueError("the native ship vector env takes one integer seed for all sub-environments")
        mask = check_options(options, ("reset_mask",)).get("reset_mask")
        if mask is not None:
            mask = check_reset_mask(mask, self.num_envs)
        super().reset(seed=seed)
        if mask is None or not self._started:
            self._sim.start(self.np_random)
            self._k[:] = 0
            self._autoreset[:] = False
        else:
            # The current column was returned already: new buffers, so that the observations and
            # states handed out stay as they were.
            self._sim.restart(self.np_random, np.flatnonzero(mask))
            self._k[mask] = 0
            self._autoreset[mask] = False  # the others keep a pending NEXT_STEP autoreset
        self._started = True
        return self._observation()

    def _observation(self):
        sim, col = self._sim, self._sim.col
        ones = np.ones(self.num_envs, dtype=bool)
        info = {"state": sim.state[col], "_state": ones, "sea": sim.sea, "_sea": ones.copy()}
        return sim.z[col], info

    def step(self, actions):
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = check_actions(actions, self._act_shape)
        sim = self._sim
        q = sim.state[sim.col, :, 0]
        h = self.horizon_steps
        if h == 0:
            reward = -np.square(a[:, 0] - q)
        else:
            slot = int(self._step_count % h)
            reward = np.where(self._k >= h, -np.square(self._ring[slot] - q), 0.0)
            self._ring[slot] = a[:, 0]
        self._step_count += 1
        self._k += 1
        sim.advance(self.np_random)
        done = self._autoreset
        if done.any():
            idx = np.flatnonzero(done)
            sim.reset(self.np_random, idx)
            self._k[idx] = 0
            reward[idx] = 0.0
        truncated = (self._k >= self.max_episode_steps) if self.max_episode_steps else np.zeros(self.num_envs, dtype=bool)
        self._autoreset = truncated.copy()
        obs, info = self._observation()
        return obs, reward, np.zeros(self.num_envs, dtype=bool), truncated, info
