"""The declared task of an id: what an estimator is asked, what it may know, how it is scored.

Every env of the suite (single and vector, ship and buoy) exposes one frozen :class:`TaskSpec`
as ``env.unwrapped.task`` / ``vector_env.task``. It is the only thing an estimator is built from
(``make(task) -> estimator``): it holds the id's public information and nothing of an episode —
no state, no sea draw, no random generator. Scoring reads it too, so that no part of the suite
has to guess an env's kind from its attributes.

Fields
    ``env_id``: the registered id (None for an env made outside the registry).
    ``family``: ``"ship"`` or ``"buoy"``.
    ``dt``: sample period (s); ``horizon_steps``: h, the prediction horizon in steps (0 on
    Estimate ids); ``episode_steps``: steps per episode (the id's ``max_episode_steps``).
    ``observation_space`` / ``action_space``: one sub-environment's spaces (float32 Boxes).
    ``scored_state`` / ``scored_action``: index of the scored position in ``info["state"]`` and in
    the action (ship: q; buoy: the heave). ``velocity_state`` / ``velocity_action``: the scored
    velocity (ship Estimate ids) or None. ``weights``: per-DOF weights of a six-DOF displacement
    estimate (BuoyEstimate-v0, its reward) or None.
    ``has_oracle``: whether a Bayes-optimal filter exists for the id (the ship ids; on random and
    irregular seas it is clairvoyant: it reads each episode's sea).
    ``sea_kind``: ``"paper"``, ``"random"``, ``"irregular"``, ``"recorded"`` (ship) or ``"jonswap"`` (buoy);
    ``n_components``: wave components per episode; ``sea_size``: length of ``info["sea"]``.
    ``model``: the public model — the id's :class:`~ship_gym.model.ShipModel` (on random and
    irregular seas its sea fields are placeholders: the sea is drawn per episode) or the buoy's
    :class:`~ship_gym.buoy.envs.BuoyEnvConfig` (body, RAOs, IMU, sea ranges).
    ``sea_prior``: the distribution each episode's sea is drawn from (its ranges), public.
    ``design_sea``: on a recorded sea, ``"irregular"``: the sea model that the filters not told
    the record assume (:attr:`TaskSpec.design_sea_kind`); None elsewhere.
    ``lead_steps``: L on the Forecast ids, whose action is a Gaussian forecast of ``q(k + l)`` for
    every lead ``l = 0 .. L`` (:mod:`ship_gym.forecast`; :attr:`TaskSpec.lead_times`); 0 elsewhere.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gymnasium import spaces

from ship_gym.errors import UserInputError

FAMILIES = ("ship", "buoy")

EVAL_SEED = 10_000_000
"""First env seed of the evaluation episodes; every training seed stays below it."""


@dataclass(frozen=True, eq=False)
class TaskSpec:
    """The declared task of an id (module docstring)."""

    env_id: str | None
    family: str
    dt: float
    horizon_steps: int
    episode_steps: int | None
    observation_space: spaces.Box
    action_space: spaces.Box
    scored_state: int
    scored_action: int
    has_oracle: bool
    sea_kind: str
    n_components: int
    sea_size: int
    model: Any = field(repr=False)
    sea_prior: dict = field(default_factory=dict, repr=False)
    velocity_state: int | None = None
    velocity_action: int | None = None
    weights: tuple[float, ...] | None = None
    design_sea: str | None = None
    lead_steps: int = 0

    @property
    def design_sea_kind(self) -> str:
        """The sea kind whose model an estimator not told the sea assumes: the id's own, or for a
        recorded sea the irregular sea's (its ``design_sea``): a measured sea has no model."""
        return self.design_sea or self.sea_kind

    def __post_init__(self):
        if self.family not in FAMILIES:
            raise UserInputError(f"task family must be one of {FAMILIES}, got {self.family!r}")
        if self.horizon_steps < 0 or self.lead_steps < 0:
            raise UserInputError(f"horizon_steps and lead_steps must be >= 0, got {self.horizon_steps}, {self.lead_steps}")
        if self.horizon_steps and self.lead_steps:
            raise UserInputError("a task predicts at one horizon or forecasts at every lead, not both")

    @property
    def predicts(self) -> bool:
        """True on Predict ids (the action is the position h steps ahead)."""
        return self.horizon_steps > 0

    @property
    def forecasts(self) -> bool:
        """True on Forecast ids (the action is a Gaussian forecast per lead, ``(2, L + 1)``)."""
        return self.lead_steps > 0

    @property
    def lead_times(self) -> np.ndarray:
        """The forecast leads in seconds, ``dt * [0, 1, .., L]`` (empty on other ids)."""
        return self.dt * np.arange(self.lead_steps + 1) if self.lead_steps else np.zeros(0)

    @property
    def action_shape(self) -> tuple[int, ...]:
        return tuple(self.action_space.shape)

    @property
    def observation_shape(self) -> tuple[int, ...]:
        return tuple(self.observation_space.shape)

    def replace(self, **changes) -> "TaskSpec":
        """A copy with some fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)


def env_task(env) -> TaskSpec:
    """The :class:`TaskSpec` of a ship-gym env: a single env (wrapped or not), a native vector env,
    or an SB3 VecEnv / Gymnasium vector env of ship-gym single envs (their first one's); ValueError
    naming the type of anything else."""
    inner = getattr(env, "unwrapped", env)
    if not isinstance(getattr(inner, "task", None), TaskSpec) and hasattr(env, "get_attr"):
        try:  # SB3's VecEnv takes indices, Gymnasium's vector env does not
            return env.get_attr("task", indices=[0])[0] if hasattr(env, "env_method") else env.get_attr("task")[0]
        except AttributeError:
            pass
    task = getattr(inner, "task", None)
    if not isinstance(task, TaskSpec):
        raise UserInputError(f"{type(env).__name__} is not a ship-gym environment: it declares no TaskSpec (.task)")
    spec = getattr(env, "spec", None)
    if spec is None or inner is env:
        return task
    # A wrapper knows what the bare env does not: the TimeLimit that gym.make put around it.
    return task.replace(env_id=spec.id, episode_steps=spec.max_episode_steps)


class DeclaresTask:
    """The ``task`` property of an env (single or native vector): built by the env's
    ``_declare_task(env_id, episode_steps, observation_space, action_space)`` and kept until the
    id or the episode length it was made for changes."""

    @property
    def task(self) -> TaskSpec:
        """The declared task of this env: what estimators are built from."""
        from gymnasium.vector import VectorEnv

        vector = isinstance(self, VectorEnv)
        spec = self.spec
        steps = self.max_episode_steps if vector else _registered_episode_steps(spec)
        key = (spec.id if spec else None, steps)
        if self.__dict__.get("_task_key") != key:
            spaces_ = ((self.single_observation_space, self.single_action_space) if vector
                       else (self.observation_space, self.action_space))
            self._task = self._declare_task(key[0], steps, *spaces_)
            self._task_key = key
        return self._task


def batch_observations(observation, shape: tuple[int, ...], dtype=np.float64) -> tuple[np.ndarray, bool]:
    """``(observations (n_envs, *shape), single)`` from a batch, or from one unbatched observation of
    ``shape`` (``single`` True: the estimator answers unbatched, as SB3 does). ValueError naming the
    shapes for anything else, and for NaN or inf: every estimator of the suite checks its input here."""
    obs = np.asarray(observation, dtype=dtype)
    shape = tuple(shape)
    single = obs.shape == shape
    if single:
        obs = obs[None]
    elif obs.ndim != len(shape) + 1 or obs.shape[1:] != shape or obs.shape[0] < 1:
        raise UserInputError(f"observation must be shaped (n_envs, {', '.join(map(str, shape))}), or {shape} for a "
                             f"single env; got shape {obs.shape}")
    if not np.isfinite(obs).all():
        raise UserInputError("observation contains NaN or inf")
    return obs, single


def suite_ids() -> tuple[str, ...]:
    """The registered ids whose envs are ship-gym's (registered by ``import ship_gym``)."""
    import gymnasium as gym

    return tuple(i for i, spec in gym.registry.items() if str(spec.entry_point).startswith("ship_gym."))


def check_env_id(env_id: str) -> str:
    """``env_id`` if it is a ship-gym id, else a ``ValueError`` listing the known ones."""
    if env_id not in suite_ids():
        raise UserInputError(f"unknown env id {env_id!r}; known: {', '.join(suite_ids())}")
    return env_id


@functools.lru_cache(maxsize=None)
def task_of(env_id: str) -> TaskSpec:
    """The :class:`TaskSpec` of a registered id with its default arguments (read off its vector env)."""
    import gymnasium as gym

    venv = gym.make_vec(check_env_id(env_id), num_envs=1, vectorization_mode="vector_entry_point")
    try:
        return venv.task
    finally:
        venv.close()


def _registered_episode_steps(spec) -> int | None:
    """Steps per episode of a single env made from ``spec``: gym.make puts the limit in a TimeLimit
    wrapper and leaves the bare env's spec without it, so the registry's value stands in."""
    if spec is None:
        return None
    if spec.max_episode_steps is not None:
        return spec.max_episode_steps
    import gymnasium as gym

    registered = gym.registry.get(spec.id)
    return None if registered is None else registered.max_episode_steps

__all__ = ["EVAL_SEED", "DeclaresTask", "TaskSpec", "batch_observations", "check_env_id", "env_task", "suite_ids", "task_of"]
