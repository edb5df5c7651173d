"""The single env and the native vector env shared by every ship id, on :mod:`ship_gym.envs.simulator`.

A step of an env is a lookup in the simulator's chunk and the reward; a step of the vector env is
one vectorised expression over all sub-environments. Arguments, actions and reset options are
checked by :mod:`ship_gym.checks`, the one rule of every env.

Timing. ``reset()`` returns ``z(0) = q(0) + v(0)`` with ``x(0) ~ N(m0, P0)``. The
``t``-th ``step(action)`` receives the action computed after observing ``z(t)``, pays its reward
against ``x(t)``, advances to ``x(t + 1)`` and returns ``z(t + 1)``:

* Estimate ids (horizon h = 0): ``r(t) = -(action(t)[0] - q(t))^2``;
* Predict ids (h steps): ``r(t) = -(action(t - h)[0] - q(t))^2`` for ``t >= h``, 0 before: the
  prediction is paid at the step whose true state it predicted, exactly h steps after it was made.
  The last h predictions of an episode are never paid (their truth lies after the episode).
* Forecast ids (leads 0 .. L): ``r(t)`` is the mean log score of the leads ``l <= min(t, L)`` of
  the forecasts made at ``t - l``, against ``q(t)`` (:class:`ship_gym.forecast.ForecastBook`).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ship_gym.autoreset import check_autoreset_mode, same_step_info
from ship_gym.checks import (
    argument_names, check_actions, check_argument_names, check_count, check_options, check_real, check_reals,
    check_reset_mask, whole_steps,
)
from ship_gym.envs.recorded import RecordedSeaSimulator
from ship_gym.envs.simulator import SEA_KINDS, ShipSimulator, sea_components
from ship_gym.errors import UserInputError
from ship_gym.forecast import LOG_STD_BOUNDS, ForecastBook
from ship_gym.model import SHIP_STATES, LinearGaussianModel, ShipModel
from ship_gym.registration import EPISODE_STEPS
from ship_gym.task import DeclaresTask, TaskSpec, _registered_episode_steps
from ship_gym.waves import (
    IRREGULAR_SEA_COMPONENTS, IRREGULAR_SEA_DRAFT, IRREGULAR_SEA_GAMMA, IRREGULAR_SEA_RANGES, PAPER_SEA,
    RANDOM_SEA_COMPONENTS, RANDOM_SEA_RANGES,
)

ACTION_BOUND = 1.0e4
"""Finite, physically generous action bounds (SB3 needs finite Box bounds): positions in m,
velocities in m/s. A ship of the suite never moves more than a few tens of metres."""

_MODEL_FIELDS = tuple(f for f in ShipModel.__dataclass_fields__ if f != "_cache")
"""The keyword arguments of every ship id that set its model (the fields of ShipModel)."""

_SEQUENCE_FIELDS = frozenset(f.name for f in ShipModel.__dataclass_fields__.values() if isinstance(f.default, tuple))


def _model_params(kwargs: dict, env_cls) -> dict:
    """The ShipModel kwargs among the env kwargs: an unknown name is a TypeError listing the valid
    ones (:func:`~ship_gym.checks.check_argument_names`), a non-numeric value a ValueError."""
    check_argument_names(env_cls, kwargs, argument_names(env_cls, *_MODEL_FIELDS))
    for name, value in kwargs.items():
        (check_reals if name in _SEQUENCE_FIELDS else check_real)(name, value)
    return kwargs


def refuse_argument(cls, model_kwargs: dict, name: str) -> dict:
    """``model_kwargs`` of ``cls`` without ``name``, the other task family's argument that the shared
    base env takes (``lead_time`` on an Estimate or Predict id, ``horizon`` on a Forecast id): an
    unknown name there, a TypeError listing the valid ones."""
    if name in model_kwargs:
        check_argument_names(cls, model_kwargs, argument_names(cls, *_MODEL_FIELDS))
    return model_kwargs


def estimate_kwargs(model_kwargs: dict) -> dict:
    """The kwargs of an Estimate id, which has no ``horizon``."""
    if "horizon" in model_kwargs:
        raise UserInputError(f"horizon: an Estimate id estimates the state at the last observation and takes no "
                             f"prediction horizon (got horizon={model_kwargs['horizon']!r}); the Predict ids take one")
    return model_kwargs


def make_simulator(base_model: ShipModel, sea_kind: str, n: int, window: int) -> ShipSimulator:
    """The simulator of a sea kind for ``n`` sub-environments (``window``: the steps of a recorded
    episode; the other seas run for as long as they are stepped)."""
    if sea_kind == "recorded":
        return RecordedSeaSimulator(base_model, n, window)
    return ShipSimulator(base_model, sea_kind, n)


def sea_prior(base_model: ShipModel, sea_kind: str) -> dict:
    """The public distribution of a sea kind's episodes (the paper sea is fixed: its components)."""
    if sea_kind == "paper":
        return {name: getattr(base_model, name) for name in PAPER_SEA}
    if sea_kind == "random":
        return dict(RANDOM_SEA_RANGES, components=RANDOM_SEA_COMPONENTS)
    irregular = dict(IRREGULAR_SEA_RANGES, components=IRREGULAR_SEA_COMPONENTS, gamma=IRREGULAR_SEA_GAMMA,
                     draft=IRREGULAR_SEA_DRAFT)
    if sea_kind == "recorded":  # what an estimator not told the record may assume: the irregular sea
        from ship_gym.records import RECORDS, TRAIN_FRACTION

        return dict(irregular, records=tuple(r.name for r in RECORDS), train_fraction=TRAIN_FRACTION)
    return irregular


def ship_task(env_id: str | None, base_model: ShipModel, sea_kind: str, horizon: int, episode_steps: int | None,
              observation_space: spaces.Box, action_space: spaces.Box, leads: int = 0) -> TaskSpec:
    """The :class:`~ship_gym.task.TaskSpec` of a ship id: q scored (and q' on Estimate ids), an oracle."""
    n_comp = sea_components(base_model, sea_kind)
    estimate = horizon == 0 and leads == 0
    recorded = sea_kind == "recorded"
    sea_size = 2 + (episode_steps or EPISODE_STEPS) + 1 if recorded else 2 + 4 * n_comp
    return TaskSpec(
        env_id=env_id, family="ship", dt=base_model.dt, horizon_steps=horizon, episode_steps=episode_steps,
        observation_space=observation_space, action_space=action_space, scored_state=0, scored_action=0,
        velocity_state=1 if estimate else None, velocity_action=1 if estimate else None,
        has_oracle=True, sea_kind=sea_kind, n_components=n_comp, sea_size=sea_size,
        model=base_model, sea_prior=sea_prior(base_model, sea_kind), design_sea="irregular" if recorded else None,
        lead_steps=leads,
    )


def ship_action_space(action_dim: int, leads: int) -> spaces.Box:
    """One sub-environment's action space: ``(action_dim,)`` within :data:`ACTION_BOUND`, or on a
    Forecast id ``(2, L + 1)``: means within it, log standard deviations within
    :data:`~ship_gym.forecast.LOG_STD_BOUNDS` (the env clips them there)."""
    if not leads:
        return spaces.Box(-ACTION_BOUND, ACTION_BOUND, shape=(action_dim,), dtype=np.float32)
    low = np.array([[-ACTION_BOUND], [LOG_STD_BOUNDS[0]]], dtype=np.float32).repeat(leads + 1, axis=1)
    high = np.array([[ACTION_BOUND], [LOG_STD_BOUNDS[1]]], dtype=np.float32).repeat(leads + 1, axis=1)
    return spaces.Box(low, high, dtype=np.float32)


class ShipTaskMixin(DeclaresTask):
    """What the single env and the vector env of an id share: parameters, spaces, validation, task."""

    def _declare_task(self, env_id, episode_steps, observation_space, action_space) -> TaskSpec:
        return ship_task(env_id, self.base_model, self.sea_kind, self.horizon_steps, episode_steps,
                         observation_space, action_space, self.lead_steps)

    def _setup(self, sea: str, horizon: float | None, model_kwargs: dict, n: int, episode_steps: int | None = None,
               lead_time: float | None = None) -> tuple[spaces.Box, spaces.Box]:
        """The model, the task's steps and the forecast book of ``n`` sub-environments; returns the
        spaces of one."""
        if not isinstance(sea, str) or sea not in SEA_KINDS:
            raise UserInputError(f"sea must be one of {SEA_KINDS}, got {sea!r}")
        if sea != "paper":
            fixed = set(PAPER_SEA) & set(model_kwargs)
            if fixed:
                raise UserInputError(f"the {sea} sea draws {', '.join(sorted(fixed))} per episode: they cannot be set")
        self.base_model = ShipModel(**_model_params(model_kwargs, type(self)))
        self.sea_kind = sea
        dt, steps = self.base_model.dt, episode_steps or EPISODE_STEPS
        self.horizon_steps = 0 if horizon is None else whole_steps("horizon", "prediction horizon", horizon, dt, steps,
                                                                   "no prediction would ever be paid")
        self.lead_steps = 0 if lead_time is None else whole_steps("lead_time", "lead_time", lead_time, dt, steps,
                                                                  "its longest lead would never be paid")
        self.action_dim = SHIP_STATES if self.horizon_steps == 0 else 1
        self.single_action_shape = (2, self.lead_steps + 1) if self.lead_steps else (self.action_dim,)
        self._book = ForecastBook(n, self.lead_steps) if self.lead_steps else None
        return (spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32),
                ship_action_space(self.action_dim, self.lead_steps))


class ShipEnv(ShipTaskMixin, gym.Env):
    """One sub-environment of an id (see the id's module for the full description)."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 4}

    def __init__(self, sea: str = "paper", horizon: float | None = None, render_mode: str | None = None,
                 lead_time: float | None = None, **model_kwargs):
        self.observation_space, self.action_space = self._setup(sea, horizon, model_kwargs, 1, lead_time=lead_time)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise UserInputError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self._sim = make_simulator(self.base_model, sea, 1, EPISODE_STEPS)
        self._act_shape = self.single_action_shape
        self._ring = [0.0] * max(self.horizon_steps, 1)
        self._started = False

    # The current episode's model and sea.
    @property
    def model(self) -> ShipModel:
        return self._sim.model(0)

    @property
    def sea(self) -> np.ndarray:
        return self._sim.sea[0].copy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        check_options(options, ())
        super().reset(seed=seed)
        window = _registered_episode_steps(self.spec) or EPISODE_STEPS
        if self.sea_kind == "recorded" and window != self._sim.window:  # a window per episode length
            self._sim = make_simulator(self.base_model, self.sea_kind, 1, window)
            self._started = False
        if seed is not None:
            self._sim.seeded(seed)
        if seed is not None or not self._started:
            self._sim.start(self.np_random)
        else:
            # As the vector env's autoreset: the step after the episode's end starts the next one.
            self._sim.advance(self.np_random)
            self._sim.reset(self.np_random, np.array([0]))
        self._started = True
        self._k = 0
        self._history = {"q": [], "z": [], "action": []} if self.render_mode else None
        return self._observation()

    def _observation(self):
        sim, col = self._sim, self._sim.col
        if self._history is not None:
            self._history["q"].append(float(sim.state[col, 0, 0]))
            self._history["z"].append(float(sim.z[col, 0, 0]))
        return sim.z[col, 0].copy(), {"state": sim.state[col, 0].copy(), "sea": sim.sea[0].copy()}

    def step(self, action):
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before step()")
        q = float(self._sim.state[self._sim.col, 0, 0])
        h = self.horizon_steps
        if self._book is not None:
            a = check_actions(action, self._act_shape)
            reward = float(self._book.pay(a[None], np.array([q]), np.array([self._k]), self._k)[0])
            values = [float(a[0, 0])]  # the history keeps the lead-0 mean
        else:
            values = check_actions(action, self._act_shape, as_list=True)
            slot = self._k % h if h else 0
            err = (self._ring[slot] if h else values[0]) - q  # a Predict id pays the prediction of h steps ago
            reward = -(err * err) if self._k >= h else 0.0
            self._ring[slot] = values[0]
        if self._history is not None:
            self._history["action"].append(values)
        self._k += 1
        self._sim.advance(self.np_random)
        obs, info = self._observation()
        if self.render_mode == "human":
            self.render()
        # a recorded episode is its window: it ends there, with or without a TimeLimit around it
        truncated = self.sea_kind == "recorded" and self._k >= self._sim.window
        return obs, reward, False, truncated, info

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

    Episodes end by truncation at ``max_episode_steps`` (the ship never terminates), then autoreset
    NEXT_STEP (the default) or SAME_STEP (:mod:`ship_gym.autoreset`). On SAME_STEP, when every
    sub-environment ends at once (always, unless masked resets have staggered them) the next
    episodes start where NEXT_STEP's reset step starts them, one column later, as the single env's
    ``reset()`` does: the episodes are NEXT_STEP's, without its reset steps. A sub-environment that
    ends alone starts its next episode at the current column, as a masked reset does.

    ``reset(options={"reset_mask": m})`` (the only option; ``m`` booleans, one per
    sub-environment) starts new episodes for the True ones and returns the others' last
    observation again; their pending NEXT_STEP autoreset stays due.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}
    autoreset_mode = metadata["autoreset_mode"]  # the default; an instance declares its own (TorchRL reads it)

    def __init__(self, num_envs: int = 1, sea: str = "paper", horizon: float | None = None,
                 max_episode_steps: int | None = None, render_mode: str | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, lead_time: float | None = None,
                 **model_kwargs):
        num_envs = check_count("num_envs", num_envs)
        self.autoreset_mode = check_autoreset_mode(autoreset_mode)
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        max_episode_steps = check_count("max_episode_steps", max_episode_steps, allow_none=True)
        if render_mode is not None:
            raise UserInputError("the native vector env does not render; render a single env instead")
        self.single_observation_space, self.single_action_space = self._setup(sea, horizon, model_kwargs, num_envs,
                                                                              max_episode_steps, lead_time)
        if sea == "recorded" and max_episode_steps is None:  # a recorded episode is a window: it ends
            max_episode_steps = EPISODE_STEPS
        self.num_envs = num_envs
        self.max_episode_steps = max_episode_steps
        self.render_mode = None
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._sim = make_simulator(self.base_model, sea, self.num_envs, max_episode_steps or EPISODE_STEPS)
        self._act_shape = (self.num_envs,) + self.single_action_shape
        self._ring = np.zeros((max(self.horizon_steps, 1), self.num_envs))
        self._k = np.zeros(self.num_envs, dtype=np.int64)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._every = np.ones(self.num_envs, dtype=bool)  # the info masks' template: a copy is cheaper than np.ones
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
            raise UserInputError("the native ship vector env takes one integer seed for all sub-environments")
        mask = check_options(options, ("reset_mask",)).get("reset_mask")
        if mask is not None:
            mask = check_reset_mask(mask, self.num_envs)
        super().reset(seed=seed)
        if seed is not None:
            self._sim.seeded(seed)
        if mask is None or not self._started:
            self._sim.start(self.np_random)
            self._k[:] = 0
            self._autoreset[:] = False
        else:  # the current column again (the observations handed out are copies: they stay as they were)
            self._sim.reset(self.np_random, np.flatnonzero(mask))
            self._k[mask] = 0
            self._autoreset[mask] = False  # the others keep a pending NEXT_STEP autoreset
        self._started = True
        return self._observation()

    def _observation(self):
        sim, col = self._sim, self._sim.col
        info = {"state": sim.state[col].copy(order="K"), "_state": self._every.copy(), "sea": sim.sea, "_sea": self._every.copy()}
        return sim.z[col].copy(), info

    def step(self, actions):
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = check_actions(actions, self._act_shape)
        sim = self._sim
        q = sim.state[sim.col, :, 0]
        h = self.horizon_steps
        if self._book is not None:
            reward = self._book.pay(a, q, self._k, self._step_count)
        else:
            slot = int(self._step_count % h) if h else 0
            reward = np.subtract(self._ring[slot] if h else a[:, 0], q)  # -(a(k - h) - q)^2 in place
            np.multiply(reward, reward, out=reward)
            np.negative(reward, out=reward)
            if h:
                reward[self._k < h] = 0.0  # the unpaid first h steps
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
        obs, info = self._observation()
        if self.autoreset_mode is AutoresetMode.NEXT_STEP:
            self._autoreset = truncated.copy()
        elif truncated.any():
            obs, info = self._same_step_reset(truncated, obs, info)
        return obs, reward, np.zeros(self.num_envs, dtype=bool), truncated, info

    def _same_step_reset(self, ended: np.ndarray, last_obs: np.ndarray, last_info: dict):
        """SAME_STEP: new episodes for the sub-environments that ``ended`` (see the class doc)."""
        sim = self._sim
        if ended.all():
            sim.advance(self.np_random)  # NEXT_STEP's reset step: its draws, its column
        idx = np.flatnonzero(ended)
        sim.reset(self.np_random, idx)
        self._k[idx] = 0
        obs, info = self._observation()
        return obs, same_step_info(info, last_obs, last_info, ended)
