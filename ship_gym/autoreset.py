"""The autoreset modes of the native vector envs (ship and buoy): NEXT_STEP (the default) and SAME_STEP.

As Gymnasium's :class:`~gymnasium.vector.SyncVectorEnv`, a native vector env takes
``autoreset_mode`` (an :class:`~gymnasium.vector.AutoresetMode` or its value, ``"NextStep"`` /
``"SameStep"``), passed by ``gym.make_vec(id, n, vectorization_mode="vector_entry_point",
autoreset_mode=...)``, and declares it as ``env.autoreset_mode`` and ``env.metadata["autoreset_mode"]``.

* NEXT_STEP: the step that ends a sub-environment's episode returns its last observation; the
  step after it ignores its action, pays 0 and returns the first observation of the next episode.
* SAME_STEP: the step that ends an episode starts the next one at once. It returns the next
  episode's first observation and info, and the step's own reward, ``terminated`` and
  ``truncated``. The ended episode's last observation is in ``info["final_obs"]``, as Gymnasium
  lays it out: an object array with one entry per sub-environment, None where no episode ended.
  Its last info is in ``info["final_info"]``, masks ``_final_obs`` and ``_final_info``.

DISABLED, where the caller resets the ended sub-environments itself, is refused: a
``ValueError``, as is any other value.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from ship_gym.errors import UserInputError

AUTORESET_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
"""The modes a native vector env takes, its default first."""


def check_autoreset_mode(mode) -> AutoresetMode:
    """``mode`` as an :class:`AutoresetMode` if it is one of :data:`AUTORESET_MODES` (the member or its value)."""
    try:
        member = mode if isinstance(mode, AutoresetMode) else AutoresetMode(mode)
    except (ValueError, TypeError):
        member = None
    if member not in AUTORESET_MODES:
        names = " or ".join(f"AutoresetMode.{m.name} ({m.value!r})" for m in AUTORESET_MODES)
        raise UserInputError(f"autoreset_mode must be {names}, got {mode!r}")
    return member


def same_step_info(info: dict[str, Any], final_obs: np.ndarray, final_info: dict[str, Any],
                   ended: np.ndarray) -> dict[str, Any]:
    """``info`` (of the next episodes' first observations) with the SAME_STEP entries (module
    docstring) of the sub-environments that ``ended``; ``final_info``'s ``_key`` masks are restricted
    to them (its other rows hold the other sub-environments' current values, masked out)."""
    ended = ended.copy()
    rows = np.flatnonzero(ended)
    last = np.full(ended.size, None, dtype=object)
    last[rows] = list(final_obs[rows])
    masked = {key: (ended.copy() if key.startswith("_") else value) for key, value in final_info.items()}
    return {**info, "final_obs": last, "_final_obs": ended, "final_info": masked, "_final_info": ended.copy()}


__all__ = ["AUTORESET_MODES", "check_autoreset_mode", "same_step_info"]
