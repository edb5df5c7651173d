"""The naive baseline: the measurement itself.

``measurement``: ``q_hat(k) = z(k)``, ``q'_hat(k) = (z(k) - z(k-1)) / dt`` (backward difference; 0 at
the first step of an episode, where there is no previous measurement). On a Predict id it predicts
``q(k+h|k) = z(k)`` (persistence). Its position error variance is R (the measurement noise), the
level every filter must beat; the difference's velocity error variance is about ``2 R / dt^2``.
"""

from __future__ import annotations

import numpy as np

from baselines.estimators import batch_observation, check_state, episode_starts, output
from ship_gym.errors import UserInputError


class MeasurementEstimator:
    """``PolicyPredictor`` returning the measurement (and its backward difference). State: ``(z(k-1) (n,), k (n,))``."""

    privileged = False

    def __init__(self, dt: float, horizon_steps: int = 0, env_id: str | None = None, name: str = "measurement"):
        if not (np.isfinite(dt) and dt > 0):
            raise UserInputError(f"sample period dt must be > 0, got {dt!r}")
        self.name = name
        self.dt = float(dt)
        self.horizon_steps = int(horizon_steps)
        self.env_id = env_id
        self.action_dim = 2 if self.horizon_steps == 0 else 1
        self.description = "q = z(k), q' = (z(k) - z(k-1)) / dt (0 at the first step); prediction z(k)"

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        z, single = batch_observation(observation)
        n = z.shape[0]
        start = episode_starts(episode_start, state, n)
        if state is None:
            state = (z.copy(), np.zeros(n, dtype=np.int64))
        check_state(state, n, 2, self.name)
        z_prev, k = state
        z_prev = np.where(start, z, z_prev)
        k = np.where(start, 0, k + 1)
        if self.horizon_steps == 0:
            action = np.stack([z, (z - z_prev) / self.dt], axis=-1)
        else:
            action = z[:, None]
        return output(action, single), (z.copy(), k)
