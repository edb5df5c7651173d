"""Adapters of the native vector env to other libraries' conventions.

:class:`SB3VecEnv` is a Stable-Baselines3 ``VecEnv`` over an id's native batched vector env
(:class:`ship_gym.envs.base.ShipVectorEnv`), so that SB3 algorithms step all sub-environments in
one vectorised call instead of a Python loop over single envs (``DummyVecEnv``).

**Autoreset.** The native env autoresets NEXT_STEP: the step that ends an episode returns
``truncated = True`` with its last observation ``z(T)``, and the *next* step ignores its action, pays
0 and returns the next episode's ``z'(0)``. SB3 wants the ending step itself to return ``done =
True`` with ``z'(0)``, ``z(T)`` in ``infos[i]["terminal_observation"]`` and
``infos[i]["TimeLimit.truncated"] = True``, so the adapter takes the reset step inside that ``step``:

* when every sub-environment ended (always here: all reset together and every episode lasts
  ``max_episode_steps``), it steps the native env once more with zero actions: the native
  autoreset step itself (its reward, 0, dropped; the native random stream), so the episodes of an
  ``SB3VecEnv`` seeded ``s`` are those of a plain native rollout reset with ``s`` (and of
  ``ship_gym.arena.evaluate(..., seed=s, num_envs=n)``);
* when only some ended (a native env handed over after a partial reset), it calls the native
  ``reset(options={"reset_mask": done})`` for those only. That reset draws at the current column,
  not after an advance, so the seeded streams differ from a plain native rollout's from there on
  (equally distributed episodes, other draws).

No reward is lost or invented: ``sum`` of an episode's SB3 rewards is its native return
(``VecMonitor``'s), and every SB3 step is one env step (``T`` per episode, not ``T + 1``).

**Seeds.** The native env takes one integer seed for the batch. ``seed(s)`` (SB3's, used by
``BaseAlgorithm(seed=...)``) stores ``[s, s + 1, ...]`` in ``self._seeds`` as SB3 does; the next
``reset()`` seeds the batch with ``s``: sub-environment ``i``'s episodes are the ``i``-th columns
of the batch seeded ``s``, not those of a single env seeded ``s + i``.

**Infos.** ``infos[i]["state"]`` is sub-environment ``i``'s true state at the returned
observation; the seas are read with ``get_attr("sea", indices)`` (row ``i`` of the native ``sea``),
as ``baselines.estimators.env_sea_source`` does on an SB3 ``VecEnv``. Observations are float32
``(n, 1)``, rewards float32 ``(n,)``, dones bool ``(n,)``.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from ship_gym.checks import check_count
from ship_gym.errors import UserInputError

try:
    from stable_baselines3.common.vec_env import VecEnv
except ImportError as exc:  # pragma: no cover - SB3 is an optional dependency of the library
    raise ImportError("ship_gym.wrappers.SB3VecEnv needs stable-baselines3 (pip install stable-baselines3)") from exc

_PER_ENV = {"sea": lambda v: v.sea, "model": lambda v: v.models}
"""Attributes of a sub-environment that the native env holds batched: ``get_attr`` returns row i."""


class SB3VecEnv(VecEnv):
    """An SB3 ``VecEnv`` over a native ship-gym vector env (module docstring for the conventions).

    ``env`` is an env id (then ``num_envs`` sub-environments and ``env_kwargs`` go to
    ``gym.make_vec(env, num_envs, vectorization_mode="vector_entry_point", **env_kwargs)``) or a
    native vector env with NEXT_STEP autoreset (then ``num_envs`` and ``env_kwargs`` must be unset).
    ``seed``, if given, seeds the first ``reset()``.
    """

    def __init__(self, env: str | gym.vector.VectorEnv, num_envs: int | None = None, seed: int | None = None,
                 **env_kwargs):
        if isinstance(env, str):
            if num_envs is None:
                raise UserInputError("SB3VecEnv(env_id, num_envs): num_envs is required with an env id")
            import ship_gym  # noqa: F401  (registers the ids)
            from ship_gym.task import check_env_id

            env = gym.make_vec(check_env_id(env), num_envs=check_count("num_envs", num_envs),
                               vectorization_mode="vector_entry_point", **env_kwargs)
        elif isinstance(env, gym.vector.VectorEnv):
            if num_envs is not None or env_kwargs:
                raise UserInputError("num_envs and env kwargs are for an env id; a vector env is taken as it is")
        else:
            raise UserInputError(f"SB3VecEnv needs an env id or a native vector env, got {type(env).__name__}")
        if env.metadata.get("autoreset_mode") != AutoresetMode.NEXT_STEP:
            raise UserInputError(f"SB3VecEnv needs a vector env with NEXT_STEP autoreset, "
                                 f"{type(env).__name__} has {env.metadata.get('autoreset_mode')!r}")
        self.venv = env
        self._native = env.unwrapped
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self._zeros = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
        self._actions = None
        if seed is not None:
            self.seed(seed)

    def __repr__(self) -> str:
        spec = getattr(self.venv, "spec", None)
        return f"SB3VecEnv({getattr(spec, 'id', type(self.venv).__name__)!r}, num_envs={self.num_envs})"

    # -- stepping --------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        """Reset every sub-environment (one native reset, seeded with ``self._seeds[0]`` if set)."""
        if any(self._options):
            raise UserInputError("the native ship vector env takes no per-environment reset options "
                                 f"(got {self._options!r})")
        seed = self._seeds[0]
        obs, info = self.venv.reset(seed=None if seed is None else int(seed))
        self._reset_seeds()
        self._reset_options()
        obs = np.array(obs, dtype=np.float32)
        self.reset_infos = self._infos(info)
        self._actions = None
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        """One native step; where episodes ended, the reset step too (module docstring)."""
        if self._actions is None:
            raise RuntimeError("step_wait() without a pending step_async(actions)")
        actions = np.asarray(self._actions, dtype=self._zeros.dtype).reshape(self._zeros.shape)
        self._actions = None
        obs, reward, terminated, truncated, info = self.venv.step(actions)
        obs = np.array(obs, dtype=np.float32)
        reward = np.asarray(reward, dtype=np.float32)
        dones = np.logical_or(terminated, truncated)
        if not dones.any():
            return obs, reward, dones, self._infos(info)
        ended = np.flatnonzero(dones)
        if dones.all():
            # The native autoreset step itself: actions ignored, reward 0, the native random stream.
            new_obs, _, _, _, info = self.venv.step(self._zeros)
        else:
            new_obs, info = self.venv.reset(options={"reset_mask": dones})
        infos = self._infos(info)
        for i in ended:
            infos[i]["terminal_observation"] = obs[i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return np.array(new_obs, dtype=np.float32), reward, dones, infos

    def _infos(self, info: dict) -> list[dict]:
        # SB3 wants one dict per sub-environment: the one Python loop of a step.
        states = np.array(info["state"])  # a copy: the dicts outlive the native buffers' next use
        return [{"state": s} for s in states]

    def close(self) -> None:
        self.venv.close()

    def render(self, mode: str | None = None) -> None:
        """The native vector env does not render (render a single env instead): None."""
        return None

    def get_images(self):
        raise NotImplementedError("the native ship vector env does not render; render a single env instead")

    # -- attributes and methods ------------------------------------------------------------
    def _indices(self, indices, every: str | None = None) -> list[int]:
        """``indices`` as a list; with ``every`` (what is done), ValueError unless they are all of them."""
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, (int, np.integer)):
            indices = [indices]
        if not isinstance(indices, Iterable):
            raise UserInputError(f"indices must be None, an int or integers, got {indices!r}")
        out = [int(i) for i in indices]
        bad = [i for i in out if not 0 <= i < self.num_envs]
        if bad:
            raise UserInputError(f"indices {bad} out of range for {self.num_envs} environments")
        if every is not None and sorted(out) != list(range(self.num_envs)):
            raise UserInputError(f"the native vector env holds all sub-environments: {every} all or none")
        return out

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """``attr_name`` of each sub-environment: row i of the batched ones (``sea``: the current
        episode's sea, ``model``: its continuous model), else the native env's one value for all."""
        idx = self._indices(indices)
        if attr_name in _PER_ENV:
            batched = _PER_ENV[attr_name](self._native)
            return [np.array(batched[i]) if isinstance(batched, np.ndarray) else batched[i] for i in idx]
        value = getattr(self._native, attr_name)  # AttributeError, as SB3's has_attr expects
        return [value for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        """Set ``attr_name`` on the native env: it holds every sub-environment, so only all at once."""
        self._indices(indices, "set an attribute of")
        setattr(self._native, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        """Call ``method_name`` once on the native env (it acts on every sub-environment) and hand
        its result to each; ValueError for a subset of the sub-environments."""
        idx = self._indices(indices, "call a method on")
        result = getattr(self._native, method_name)(*method_args, **method_kwargs)
        return [result for _ in idx]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices=None) -> list[bool]:
        """False for each: the sub-environments are columns of one native env, not wrapped envs."""
        return [False for _ in self._indices(indices)]
