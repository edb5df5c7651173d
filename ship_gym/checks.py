"""Input checks shared by every env of the suite: one rule for the single and the vector env of
every id, ship and buoy.

Each check raises a ``ValueError`` naming the argument and what is wrong with it. Numbers are int
or float, numpy ones included, never bool or str. A library module of the lowest layer: numpy and
the standard library only.
"""

from __future__ import annotations

import math

import numpy as np

from ship_gym.errors import UserInputError

_REAL_TYPES = (int, float, np.integer, np.floating)
_REAL_KINDS = "fiu"
"""numpy dtype kinds of real numbers: float, signed and unsigned integer (not bool, complex, str, object)."""


def check_real(name: str, value, *, allow_none: bool = False):
    """``value`` if it is one real number (int, float or a numpy one; not a bool, a string or an array)."""
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, _REAL_TYPES):
        kind = "a real number (int or float)" + (" or None" if allow_none else "")
        raise UserInputError(f"{name} must be {kind}, got {value!r} of type {type(value).__name__}")
    return value


def check_reals(name: str, value):
    """``value`` if it is a real number or a flat list, tuple or array of them (no bools, strings or objects)."""
    if isinstance(value, np.ndarray):
        ok = value.dtype.kind in _REAL_KINDS and value.ndim <= 1
    elif isinstance(value, (list, tuple)):
        ok = all(not isinstance(v, bool) and isinstance(v, _REAL_TYPES) for v in value)
    else:
        ok = not isinstance(value, bool) and isinstance(value, _REAL_TYPES)
    if not ok:
        raise UserInputError(f"{name} must be a real number or a flat sequence of them (int or float, not bool or str), "
                             f"got {value!r}")
    return value


def whole_steps(name: str, label: str, seconds, dt: float, episode_steps: int, unpaid: str) -> int:
    """``seconds`` (the argument ``name``: a prediction horizon, a forecast's longest lead) in whole
    steps of ``dt``: ValueError naming ``label`` unless it is a positive, finite real number, a whole
    number of steps, and shorter than an episode of ``episode_steps`` (``unpaid``: what would never be paid)."""
    check_real(name, seconds)
    if not (math.isfinite(seconds) and seconds > 0):
        raise UserInputError(f"{label} must be positive and finite (seconds), got {seconds!r}")
    if seconds >= episode_steps * dt:
        raise UserInputError(f"{label} {seconds} s is at or beyond the episode ({episode_steps} steps of dt = {dt} s = "
                             f"{episode_steps * dt:g} s): {unpaid}")
    steps = round(seconds / dt)
    if steps < 1 or abs(steps * dt - seconds) > 1e-9 * max(1.0, seconds):
        raise UserInputError(f"{label} {seconds} s is not a whole number of steps of dt = {dt} s")
    return steps


def check_count(name: str, value, *, allow_none: bool = False) -> int | None:
    """``value`` as an int if it is an integer >= 1 (int or numpy integer; not a bool or a float)."""
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        kind = "a positive integer" + (" or None" if allow_none else "")
        raise UserInputError(f"{name} must be {kind}, got {value!r} of type {type(value).__name__}")
    return int(value)


def check_action_dtype(a: np.ndarray) -> None:
    """ValueError unless ``a`` has a float or integer dtype (:func:`check_actions`; a sealed entrant's answer)."""
    if a.dtype.kind not in _REAL_KINDS:
        raise UserInputError(f"action must be real numbers (a float or integer array), got dtype {a.dtype}")


def check_actions(actions, shape: tuple[int, ...], *, as_list: bool = False):
    """The action rule of every env: real numbers (float or integer dtype; bool, complex, string and
    object arrays are refused), exactly ``shape``, all finite. Returns a float64 array, or with
    ``as_list`` (1-D shapes, the single envs) the Python floats. O(1) Python work for any batch size.
    """
    a = actions
    if type(a) is not np.ndarray:
        try:
            a = np.asarray(a)
        except (ValueError, TypeError) as exc:
            raise UserInputError(f"action must be an array of real numbers, got {type(actions).__name__} ({exc})") from None
    check_action_dtype(a)
    kind = a.dtype.kind
    if a.shape != shape:
        raise UserInputError(f"action must have shape {shape}, got {a.shape}")
    if kind != "f":
        a = a.astype(np.float64)
    if as_list:
        values = a.tolist()
        if not all(map(math.isfinite, values)):
            _raise_not_finite(a)
        return values
    if not np.isfinite(a).all():  # checked before the cast: float32 actions are half the memory
        _raise_not_finite(a)
    return a.astype(np.float64, copy=False)


def _raise_not_finite(a: np.ndarray):
    bad = np.argwhere(~np.isfinite(a))
    raise UserInputError(f"action must be finite: it contains NaN or infinite values ({len(bad)} of {a.size}, "
                         f"first at index {tuple(int(i) for i in bad[0])}: {a[tuple(bad[0])]})")


def argument_names(cls, *more: str) -> tuple[str, ...]:
    """The keyword arguments of ``cls.__init__`` (of a function: its own; the named ones, not
    ``**kwargs``), then ``more``."""
    import inspect

    params = inspect.signature(cls.__init__ if isinstance(cls, type) else cls).parameters.values()
    own = [p.name for p in params if p.name != "self" and p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)]
    return tuple(dict.fromkeys(own + list(more)))


def check_argument_names(cls, kwargs: dict, valid: tuple[str, ...]) -> dict:
    """``kwargs`` if every name is in ``valid``; else a ``TypeError`` in Python's own wording
    (``X.__init__() got an unexpected keyword argument 'frameskip'``: TorchRL's GymEnv reads it to drop
    an argument the env does not take), then the valid names. A bad VALUE stays a ValueError."""
    unknown = [k for k in kwargs if k not in valid]
    if unknown:
        more = f" (and {', '.join(repr(k) for k in unknown[1:])})" if len(unknown) > 1 else ""
        raise TypeError(f"{cls.__name__}.__init__() got an unexpected keyword argument {unknown[0]!r}{more}; "
                        f"the valid arguments are: {', '.join(valid)}")
    return kwargs


def check_options(options, allowed: tuple[str, ...]) -> dict:
    """``reset(options=...)``: None or a dict whose keys are among ``allowed``; returns a dict."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise UserInputError(f"options must be a dict or None, got {type(options).__name__}: {options!r}")
    unknown = [k for k in options if k not in allowed]
    if unknown:
        takes = ", ".join(repr(k) for k in allowed) if allowed else "none"
        raise UserInputError(f"unknown reset option(s) {', '.join(repr(k) for k in unknown)}; this env takes: {takes}")
    return options


def check_reset_mask(mask, num_envs: int) -> np.ndarray:
    """``options["reset_mask"]``: booleans, one per sub-environment."""
    m = np.asarray(mask)
    if m.dtype != bool:
        raise UserInputError(f"reset_mask must be booleans, got dtype {m.dtype}")
    if m.shape != (num_envs,):
        raise UserInputError(f"reset_mask must have shape ({num_envs},), got {m.shape}")
    return m
