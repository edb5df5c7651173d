"""Checkpoints: a torch ``state_dict`` (``NAME.pt``) beside a JSON config (``NAME.json``).

The JSON holds everything needed to rebuild the network without training: the architecture,
its constructor arguments (including the normalisation constants ``z_scale``/``y_scale``), the
env id, the training seed and configuration, the measured metrics, and the SHA-256 of the
``.pt`` file so that a weights file from another run is caught. Weights are read with
``torch.load(path, weights_only=True)`` (no pickled code is executed). Both files are written
atomically (temporary file in the same directory, then ``os.replace``).

Every problem with a checkpoint -- a missing, truncated or corrupt file, bad JSON (also nested too
deeply to parse), a missing key, a field of the wrong type or range (:func:`config_problem`: an id
that is not a ship id, a constructor argument or output size that does not fit the architecture
and the id), weights that do not fit the architecture, a checkpoint for another env id -- raises
one ``ValueError`` naming the file and the problem. The JSON is validated before anything is built
or imported: its ``env_id`` never reaches ``gym.make`` unchecked (Gymnasium would import the
module of a ``module:Id`` string).

Reading a config builds no env that needs an extra: a checkpoint's id comes from its JSON, and
the output size of a recorded id is checked against the task of its simulated twin (the same
ship and env class, :data:`~ship_gym.registration.SIM_TO_REAL`), so that the registry of
entrants reads every shipped checkpoint on a base install without py3wafo's records.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
from pathlib import Path

from ship_gym.errors import UserInputError
from agents.config import (
    ARCHITECTURES, CHECKPOINT_DIR, FORECAST_ARCHS, MAX_TRAIN_SEED, RL_ARCHS, SHIP_IDS, SIZE_LIMITS, checkpoint_files,
    checkpoint_stem,
)
from ship_gym.io import atomic_write
from ship_gym.registration import SIM_TO_REAL
from ship_gym.task import task_of

FORMAT = "ship-gym-agent"
FORMAT_VERSION = 1
REQUIRED_KEYS = ("format", "version", "arch", "env_id", "out_dim", "net_kwargs", "seed", "weights_sha256")


def save_checkpoint(path, net: torch.nn.Module, config: dict) -> tuple[Path, Path]:
    """Write ``path.pt`` (state_dict) and ``path.json`` (config + weights hash); returns both paths.

    ``config`` must hold ``arch, env_id, out_dim, net_kwargs, seed`` (and may hold metrics,
    training configuration, ...); it must be JSON-serialisable."""
    import torch

    base = checkpoint_stem(path)
    pt, js = checkpoint_files(base)
    buf = io.BytesIO()
    torch.save({k: v.detach().cpu().clone() for k, v in net.state_dict().items()}, buf)
    data = buf.getvalue()
    meta = {"format": FORMAT, "version": FORMAT_VERSION, "name": base.name, **config,
            "weights_sha256": hashlib.sha256(data).hexdigest()}
    text = json.dumps(meta, indent=2, sort_keys=True) + "\n"
    atomic_write(pt, data)
    atomic_write(js, text)
    return pt, js


def read_config(path) -> dict:
    """The validated JSON config of checkpoint ``path`` (``.pt``, ``.json`` or the bare stem)."""
    js = checkpoint_files(path)[1]
    if not js.is_file():
        raise UserInputError(f"checkpoint config {js} does not exist")
    try:
        meta = json.loads(js.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UserInputError(f"checkpoint config {js} is not valid JSON ({exc})") from None
    except RecursionError:
        raise UserInputError(f"checkpoint config {js} is not a checkpoint config: its JSON is nested too deeply") from None
    if not isinstance(meta, dict):
        raise UserInputError(f"checkpoint config {js} is not a JSON object")
    missing = [k for k in REQUIRED_KEYS if k not in meta]
    if missing:
        raise UserInputError(f"checkpoint config {js} lacks key(s) {', '.join(missing)}")
    if meta["format"] != FORMAT or meta["version"] != FORMAT_VERSION or type(meta["version"]) is not int:
        raise UserInputError(f"checkpoint config {js} has format {meta['format']!r} v{meta['version']}, "
                             f"expected {FORMAT!r} v{FORMAT_VERSION}")
    problem = config_problem(meta)
    if problem:
        raise UserInputError(f"checkpoint config {js}: {problem}")
    return meta


_SIMULATED_TWIN = {recorded: simulated for simulated, recorded in SIM_TO_REAL.items()}


def action_size(env_id: str) -> int:
    """The outputs of a network for ship id ``env_id`` -- the size of its action, ``2 (L + 1)`` on a
    Forecast id -- without making an env that needs an extra: a recorded id answers what its
    simulated twin answers (the same env class on the same ship, the same leads)."""
    return math.prod(task_of(_SIMULATED_TWIN.get(env_id, env_id)).action_shape)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_real(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _size(kind: str):
    """A size argument of :data:`SIZE_LIMITS`: ``"int"`` one integer, ``"list"`` a list of at most 16."""
    def check(key, value, task, kwargs):
        listed = kind == "list"
        what = "a list of integers" if listed else "an integer"
        if listed != isinstance(value, list):
            return f"{key} must be {what}, got {value!r}"
        if listed and len(value) > 16:
            return f"{key} lists {len(value)} sizes (at most 16)"
        low, limit = (0 if key == "n_time" else 1), SIZE_LIMITS[key]  # n_time 0: a GRU without time features
        if not all(_is_int(v) and low <= v <= limit for v in (value if listed else [value])):
            return f"{key} must be {what} in [{low}, {limit}], got {value!r}"
        return None
    return check


def _real(low: float, low_open: bool = True):
    """A finite real number above ``low`` (or at least it, ``low_open`` False)."""
    def check(key, value, task, kwargs):
        if not _is_real(value) or (value <= low if low_open else value < low):
            return f"{key} must be a finite number {'>' if low_open else '>='} {low:g}, got {value!r}"
        return None
    return check


def _reals(size, low: float = 0.0, optional: bool = True):
    """A list of ``size(task, kwargs)`` finite numbers > ``low`` (or None, ``optional``)."""
    def check(key, value, task, kwargs):
        if value is None and optional:
            return None
        n = size(task, kwargs)
        if not (isinstance(value, list) and len(value) == n and all(_is_real(v) and v > low for v in value)):
            return f"{key} must be a list of {n} finite numbers > {low:g}, got {value!r}"
        return None
    return check


def _fixed(attr: str, what: str):
    """The value the id fixes, ``task.<attr>``: the sample period ``dt`` (a number) or a number of steps."""
    def check(key, value, task, kwargs):
        want = getattr(task, attr)
        if not (_is_real(value) if attr == "dt" else _is_int(value)) or value != want:
            unit = f"({want:g} s)" if attr == "dt" else f"in steps ({want})"
            return f"{key} must be {what} of {task.env_id} {unit}, got {value!r}"
        return None
    return check


def _ship(key, value, task, kwargs):
    if not (isinstance(value, list) and len(value) == 3 and all(_is_real(v) for v in value)
            and value[0] > 0 and value[1] >= 0 and value[2] >= 0):
        return f"{key} must be the ship's [a, b, c] (a > 0, b >= 0, c >= 0), got {value!r}"
    return None


_OUT = _reals(lambda task, kw: 1 if task.forecasts else task.action_shape[0])  # a forecast head: the position's one scale
_STATES = _reals(lambda task, kw: 2 + 2 * (kw.get("n_waves", 8) if isinstance(kw.get("n_waves", 8), int) else 0))
_SCALED = {"z_scale": _real(0.0), "y_scale": _OUT}
_DT = _fixed("dt", "the sample period")
_SHIP_WAVES = {**_SCALED, "ship": _ship, "dt": _DT, "horizon": _fixed("horizon_steps", "the prediction horizon"),
               "n_waves": _size("int"), "w_min": _real(0.0), "w_max": _real(0.0), "x_scale": _STATES,
               "gain_bound": _real(0.0)}
NET_KWARGS = {
    "paper-rmlp": {**_SCALED, "hidden": _size("list")},
    "paper-tdl": {**_SCALED, "taps": _size("int"), "hidden": _size("list")},
    "gru": {**_SCALED, "hidden": _size("int"), "layers": _size("int"), "n_time": _size("int"), "w_max": _real(0.0),
            "dt": _DT, "lead_steps": _fixed("lead_steps", "the longest lead")},
    "kalmannet": {**_SHIP_WAVES, "hidden": _size("int"), "feature_clip": _real(0.0, False),
                  "output_adapt": _real(0.0, False)},
    "linear-filter": {**_SHIP_WAVES, "n_gains": _size("int")},
    "ppo": {"net_arch": _size("list"), "log_std_init": _real(-math.inf)},
    "recurrent-ppo": {"net_arch": _size("list"), "lstm_hidden_size": _size("int"), "log_std_init": _real(-math.inf)},
}
"""The constructor arguments a checkpoint's ``net_kwargs`` may hold, per architecture, each with its
check ``(key, value, task, net_kwargs) -> problem or None``: its type and range, and where the id
fixes it (``dt``, ``horizon``, the output size of ``y_scale``) the id's value."""

_OPTIONAL_KEYS = {"name": str, "torch": str, "command": str, "metrics": dict, "train_config": dict, "seeds": dict,
                  "history": list}
"""The informational keys of a checkpoint config and their JSON types (not read to build the network)."""


def config_problem(meta: dict) -> str | None:
    """What is wrong with a checkpoint config, in a few words (None: nothing): every field is
    checked by type and range (:data:`NET_KWARGS`, :data:`_OPTIONAL_KEYS`)."""
    env_id, arch = meta["env_id"], meta["arch"]
    if not isinstance(env_id, str) or env_id not in SHIP_IDS:
        return f"env_id {env_id!r} is not a ship-gym ship id ({', '.join(SHIP_IDS)})"
    if not isinstance(arch, str) or arch not in ARCHITECTURES + RL_ARCHS:
        return f"arch {arch!r} is not one of {', '.join(ARCHITECTURES + RL_ARCHS)}"
    task = task_of(_SIMULATED_TWIN.get(env_id, env_id))  # a recorded id's twin: no env that needs an extra
    out_dim = math.prod(task.action_shape)
    if task.forecasts and arch not in FORECAST_ARCHS:
        return f"arch {arch!r} has no forecast head: on {env_id} use {', '.join(FORECAST_ARCHS)}"
    if meta["out_dim"] != out_dim or not _is_int(meta["out_dim"]):
        return f"out_dim {meta['out_dim']!r} is not the action size of {env_id} ({out_dim})"
    if not isinstance(meta["net_kwargs"], dict):
        return "net_kwargs must be a JSON object"
    allowed = NET_KWARGS[arch]
    if task.forecasts and meta["net_kwargs"].get("lead_steps") is None:
        return f"net_kwargs.lead_steps must be the longest lead of {env_id} in steps ({task.lead_steps}), got none"
    for key, value in meta["net_kwargs"].items():
        if key not in allowed:
            return f"net_kwargs.{key} is not an argument of {arch} (it takes {', '.join(allowed)})"
        problem = allowed[key](key, value, task, meta["net_kwargs"])
        if problem:
            return f"net_kwargs.{problem}"
    if not _is_int(meta["seed"]) or not 0 <= meta["seed"] < MAX_TRAIN_SEED:
        return f"seed must be a training seed, an integer in [0, {MAX_TRAIN_SEED}), got {meta['seed']!r}"
    sha = meta["weights_sha256"]
    if not (isinstance(sha, str) and len(sha) == 64 and all(c in "0123456789abcdef" for c in sha)):
        return f"weights_sha256 must be 64 lowercase hexadecimal digits, got {sha!r}"
    for key, kind in _OPTIONAL_KEYS.items():
        if key in meta and not isinstance(meta[key], kind):
            return f"{key} must be a JSON {'string' if kind is str else 'object' if kind is dict else 'array'}, got {meta[key]!r}"
    return None


def read_weights(path, meta: dict | None = None) -> bytes:
    """The bytes of checkpoint ``path``'s ``.pt`` if they are the ones its config names (SHA-256);
    ValueError naming the file otherwise. No torch: a command checks a checkpoint with it before
    anything runs."""
    meta = read_config(path) if meta is None else meta
    pt, js = checkpoint_files(path)
    if not pt.is_file():
        raise UserInputError(f"checkpoint weights {pt} do not exist")
    data = pt.read_bytes()
    if hashlib.sha256(data).hexdigest() != meta["weights_sha256"]:
        raise UserInputError(f"checkpoint weights {pt} do not match their config "
                             f"{js.name} (SHA-256 differs: truncated, corrupt or from another run)")
    return data


def load_checkpoint(path, env_id: str | None = None, builder=None) -> tuple[torch.nn.Module, dict]:
    """Rebuild the network of checkpoint ``path``; returns ``(net in eval mode, config)``.

    ``builder(config) -> nn.Module`` makes the empty module (default: the architecture of
    :mod:`agents.networks` from ``arch``, ``out_dim``, ``net_kwargs``).

    Every problem (module docstring) raises one ValueError naming the file, also ``env_id`` given
    and not the checkpoint's."""
    import torch  # here, not at import: reading a config (the leaderboard's plan) needs no torch

    from agents.networks import build_network

    meta = read_config(path)
    pt, js = checkpoint_files(path)
    if env_id is not None and meta["env_id"] != env_id:
        raise UserInputError(f"checkpoint {pt} was trained for {meta['env_id']}, not {env_id}")
    data = read_weights(path, meta)
    try:
        state = torch.load(io.BytesIO(data), weights_only=True, map_location="cpu")
    except Exception as exc:  # torch raises many types for a bad file
        raise UserInputError(f"checkpoint weights {pt} cannot be read ({type(exc).__name__}: {exc})") from None
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise UserInputError(f"checkpoint weights {pt} do not hold a state_dict of tensors")
    try:
        net = builder(meta) if builder else build_network(meta["arch"], int(meta["out_dim"]), **meta["net_kwargs"])
    except (TypeError, ValueError, KeyError) as exc:
        raise UserInputError(f"checkpoint config {js} describes no valid network ({exc})") from None
    own = net.state_dict()
    bad_shape = sorted(k for k in own.keys() & state.keys() if own[k].shape != state[k].shape)
    parts = [f"{what} {', '.join(sorted(keys))}" for what, keys in
             (("missing", own.keys() - state.keys()), ("unexpected", state.keys() - own.keys())) if keys]
    if bad_shape:
        parts.append("wrong shape " + ", ".join(f"{k} {tuple(state[k].shape)} != {tuple(own[k].shape)}" for k in bad_shape))
    if parts:
        raise UserInputError(f"checkpoint weights {pt} do not fit architecture {meta['arch']!r}: {'; '.join(parts)}")
    if any(state[k].dtype != own[k].dtype for k in own):
        raise UserInputError(f"checkpoint weights {pt} have other dtypes than architecture {meta['arch']!r}")
    if not all(torch.isfinite(v).all() for v in state.values() if v.is_floating_point()):
        raise UserInputError(f"checkpoint weights {pt} contain NaN or inf")
    net.load_state_dict(state, strict=True)
    net.eval()
    return net, meta


__all__ = ["CHECKPOINT_DIR", "RL_ARCHS", "action_size", "config_problem", "load_checkpoint", "read_config",
           "read_weights", "save_checkpoint"]
