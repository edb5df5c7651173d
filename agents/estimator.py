"""The SB3 ``PolicyPredictor`` wrapper that serves a trained network like any baseline filter.

    action, state = est.predict(observation, state=None, episode_start=None, deterministic=True)

``observation`` is the measurement batch ``(n_envs, 1)`` (or one unbatched ``(1,)``, answered
unbatched as SB3 does); ``state`` is the recurrent state ``(n_envs, state_dim)`` float32 returned
by the previous call (``None`` = every env at its episode start); rows where ``episode_start`` is
True are reset to zeros -- the network's start state -- before the step. The action is
``[q_hat, q'_hat](k|k)`` ``(n_envs, 2)`` on Estimate ids and the h-step prediction
``q_hat(k+h|k)`` ``(n_envs, 1)`` on Predict ids, float32; on Forecast ids (a network with
``lead_steps = L``) the Gaussian forecasts ``(n_envs, 2, L + 1)``, row 0 the means of ``q(k + l)``,
row 1 their log standard deviations clipped by :func:`ship_gym.forecast.clip_log_std` (one
unbatched observation: ``(2, L + 1)``). Every row is computed independently, so a batch gives
what one-env-at-a-time rollouts give.
"""

from __future__ import annotations

import numpy as np
import torch

from ship_gym.errors import UserInputError
from ship_gym.forecast import clip_log_std
from ship_gym.task import batch_observations


class LearnedEstimator:
    """A trained network behind SB3's ``predict``; ``env_id`` names the id it was trained for."""

    privileged = False

    def __init__(self, net: torch.nn.Module, env_id: str, name: str | None = None, config: dict | None = None):
        self.net = net.eval()
        self.env_id = env_id
        self.name = name or f"{net.arch}-{env_id}"
        self.config = dict(config or {})
        self.action_dim = int(net.out_dim)
        self.lead_steps = int(getattr(net, "lead_steps", 0))
        self.state_dim = int(net.state_dim)
        # the constants of a network's inference step, read from the trained network again only
        # when one of its tensors changed in place (an optimizer step, load_state_dict)
        self._arrays, self._arrays_key = None, None
        self._tensors = [*net.parameters(), *net.buffers()]

    def __repr__(self) -> str:
        return f"LearnedEstimator({self.name!r}, arch={self.net.arch!r}, env_id={self.env_id!r})"

    def initial_state(self, n_envs: int) -> np.ndarray:
        return np.zeros((n_envs, self.state_dim), dtype=np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs, single = batch_observations(observation, (1,), np.float32)
        n = obs.shape[0]
        if state is None:
            state = self.initial_state(n)
        else:
            state = np.asarray(state, dtype=np.float32)  # read only: the caller's array is never changed
            if state.shape != (n, self.state_dim):
                raise UserInputError(f"state must have shape ({n}, {self.state_dim}), got {state.shape}")
        if episode_start is not None:
            start = np.asarray(episode_start, dtype=bool).reshape(-1)
            if start.shape != (n,):
                raise UserInputError(f"episode_start must have {n} entries, got shape {np.shape(episode_start)}")
            if start.any():
                state = state.copy(order="K")  # keeps a network's own layout (see inference_step)
                state[start] = 0.0
        if hasattr(self.net, "inference_step"):  # the step with the trained constants folded in
            key = tuple(t._version for t in self._tensors)
            if key != self._arrays_key:
                self._arrays, self._arrays_key = self.net.inference_arrays(), key
            action, new_state = self.net.inference_step(obs, state, self._arrays)
        else:
            with torch.no_grad():
                y, new_state = self.net.step(torch.from_numpy(obs), torch.from_numpy(state))
            action, new_state = y.numpy(), new_state.numpy()
        action = action.astype(np.float32, copy=False)
        if self.lead_steps:  # (n, 2 (L + 1)) -> (n, 2, L + 1): means, clipped log standard deviations
            action = action.reshape(n, 2, self.lead_steps + 1)
            action[:, 1] = clip_log_std(action[:, 1])
        new_state = new_state.astype(np.float32, copy=False)
        return (action[0] if single else action), new_state


__all__ = ["LearnedEstimator"]
