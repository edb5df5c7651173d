"""The naive baselines: the measurement itself, and on the Forecast ids the climatology.

``measurement``: ``q_hat(k) = z(k)``, ``q'_hat(k) = (z(k) - z(k-1)) / dt`` (backward difference; 0 at
the first step of an episode, where there is no previous measurement). On a Predict id it predicts
``q(k+h|k) = z(k)`` (persistence). Its position error variance is R (the measurement noise), the
level every filter must beat; the difference's velocity error variance is about ``2 R / dt^2``.
On a Forecast id it is persistence with the climatological spread: ``N(z(k), E[(q(k+l) - z(k))^2])``
for every lead l, the variance persistence's own mean squared error at that lead
(``ship_gym.forecast.climatology``).

``climatology`` (Forecast ids only): ``N(0, Var(q))`` at every lead, the stationary distribution of
the position (the seas are zero-mean), what a forecast knows with no measurement at all; its
skill is 0 by definition.
"""

from __future__ import annotations

import numpy as np

from baselines.estimators import batch_observation, check_state, episode_starts, output
from ship_gym.errors import UserInputError
from ship_gym.forecast import gaussian_forecast


def check_lead_variances(var, lead_steps: int, name: str) -> np.ndarray:
    """``var`` as ``(L + 1,)`` positive finite variances, else one line naming the problem."""
    var = np.asarray(var, dtype=float)
    if var.shape != (lead_steps + 1,) or not np.all(np.isfinite(var) & (var > 0)):
        raise UserInputError(f"{name}: a forecast needs {lead_steps + 1} positive finite variances, one per lead; "
                             f"got shape {var.shape}")
    return var


class MeasurementEstimator:
    """``PolicyPredictor`` returning the measurement (and its backward difference); with ``lead_steps``
    the persistence forecast ``N(z(k), lead_variance_l)``. State: ``(z(k-1) (n,), k (n,))``."""

    privileged = False

    def __init__(self, dt: float, horizon_steps: int = 0, env_id: str | None = None, name: str = "measurement",
                 lead_steps: int = 0, lead_variance=None):
        if not (np.isfinite(dt) and dt > 0):
            raise UserInputError(f"sample period dt must be > 0, got {dt!r}")
        self.name = name
        self.dt = float(dt)
        self.horizon_steps = int(horizon_steps)
        self.lead_steps = int(lead_steps)
        self.env_id = env_id
        self.action_dim = 2 if self.horizon_steps == 0 else 1
        self.description = "q = z(k), q' = (z(k) - z(k-1)) / dt (0 at the first step); prediction z(k)"
        if self.lead_steps:
            self.lead_variance = check_lead_variances(lead_variance, self.lead_steps, name)
            self.description = "forecast N(z(k), E[(q(k+l) - z(k))^2]) at every lead l (persistence)"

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
        if self.lead_steps:
            mean = np.broadcast_to(z[:, None], (n, self.lead_steps + 1))
            action = gaussian_forecast(mean, self.lead_variance[None])
            return (action[0] if single else action), (z.copy(), k)
        if self.horizon_steps == 0:
            action = np.stack([z, (z - z_prev) / self.dt], axis=-1)
        else:
            action = z[:, None]
        return output(action, single), (z.copy(), k)


class ClimatologyEstimator:
    """``PolicyPredictor`` forecasting ``N(0, variance_l)`` at each lead ``l = 0 .. lead_steps``,
    whatever it observes (``variance``: one per lead, or one for all: the id's climatology,
    :func:`ship_gym.forecast.climatology`). State: ``(k (n,),)``, each environment's step."""

    privileged = False

    def __init__(self, variance: float, lead_steps: int, env_id: str | None = None, name: str = "climatology"):
        if not isinstance(lead_steps, (int, np.integer)) or lead_steps < 1:
            raise UserInputError(f"{name} is a forecast baseline: it needs lead_steps >= 1, got {lead_steps!r}")
        self.name = name
        self.lead_steps = int(lead_steps)
        self.horizon_steps = 0
        self.env_id = env_id
        variance = np.broadcast_to(np.asarray(variance, dtype=float), (self.lead_steps + 1,))
        self.variance = check_lead_variances(np.array(variance), self.lead_steps, name)
        self.description = "forecast N(0, E[q^2]) at every lead: the climatology of the scored positions"
        self._action = gaussian_forecast(np.zeros((1, self.lead_steps + 1)), self.variance[None])

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        z, single = batch_observation(observation)
        n = z.shape[0]
        start = episode_starts(episode_start, state, n)
        if state is None:
            state = (np.zeros(n, dtype=np.int64),)
        check_state(state, n, 1, self.name)
        k = np.where(start, 0, state[0] + 1)
        action = np.repeat(self._action, n, axis=0)
        return (action[0] if single else action), (k,)
