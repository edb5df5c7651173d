"""Checkpoints: a torch ``state_dict`` (``NAME.pt``) beside a JSON config (``NAME.json``).

The JSON holds everything needed to rebuild the network without training: the architecture,
its constructor arguments (including the normalisation constants ``z_scale``/``y_scale``), the
env id, the training seed and configuration, the measured metrics, and the SHA-256 of the
``.pt`` file so that a weights file from another run is caught. Weights are read with
``torch.load(path, weights_only=True)`` (no pickled code is executed). Both files are written
atomically (temporary file in the same directory, then ``os.replace``).

Every problem with a checkpoint -- missing, truncated or corrupt file, bad JSON, a missing key,
an id that is not a ship-gym ship id, an unknown architecture, sizes out of bounds, an output
size that is not the id's action size, weights that do not fit the architecture, a checkpoint
for another env id -- raises one ``ValueError`` naming the file and the problem. The JSON is
validated before anything is built or imported: its ``env_id`` never reaches ``gym.make``
unchecked (Gymnasium would import the module of a ``module:Id`` string).

Reading a config builds no env that needs an extra: a checkpoint's id comes from its JSON, and
the output size of a recorded id is checked against the task of its simulated twin (the same
ship and env class, :data:`~ship_gym.registration.SIM_TO_REAL`), so that the registry of
entrants reads every shipped checkpoint on a base install without py3wafo's records.
"""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path

import ship_gym
from agents.config import ARCHITECTURES, CHECKPOINT_DIR, RL_ARCHS, SIZE_LIMITS, checkpoint_files, checkpoint_stem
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
        raise ValueError(f"checkpoint config {js} does not exist")
    try:
        meta = json.loads(js.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"checkpoint config {js} is not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise ValueError(f"checkpoint config {js} is not a JSON object")
    missing = [k for k in REQUIRED_KEYS if k not in meta]
    if missing:
        raise ValueError(f"checkpoint config {js} lacks key(s) {', '.join(missing)}")
    if meta["format"] != FORMAT or meta["version"] != FORMAT_VERSION:
        raise ValueError(f"checkpoint config {js} has format {meta['format']!r} v{meta['version']}, "
                         f"expected {FORMAT!r} v{FORMAT_VERSION}")
    problem = config_problem(meta)
    if problem:
        raise ValueError(f"checkpoint config {js}: {problem}")
    return meta


def _size_problem(key: str, value) -> str | None:
    limit = SIZE_LIMITS[key]
    values = value if isinstance(value, list) else [value]
    if isinstance(value, list) and len(value) > 16:
        return f"{key} lists {len(value)} sizes (at most 16)"
    for v in values:
        if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v <= limit:
            return f"{key} must be {'a list of ' if isinstance(value, list) else ''}integers in [0, {limit}], got {value!r}"
    return None


_SIMULATED_TWIN = {recorded: simulated for simulated, recorded in SIM_TO_REAL.items()}


def action_size(env_id: str) -> int:
    """The action size of ship id ``env_id``, without making an env that needs an extra: a recorded
    id answers what its simulated twin answers (the same env class on the same ship)."""
    return task_of(_SIMULATED_TWIN.get(env_id, env_id)).action_shape[0]


def config_problem(meta: dict) -> str | None:
    """What is wrong with a checkpoint config, in a few words (None: nothing)."""
    env_id, arch = meta["env_id"], meta["arch"]
    ship_ids = ship_gym.ENV_IDS + ship_gym.RECORDED_IDS
    if not isinstance(env_id, str) or env_id not in ship_ids:
        return f"env_id {env_id!r} is not a ship-gym ship id ({', '.join(ship_ids)})"
    if arch not in ARCHITECTURES + RL_ARCHS:
        return f"arch {arch!r} is not one of {', '.join(ARCHITECTURES + RL_ARCHS)}"
    out_dim = action_size(env_id)
    if meta["out_dim"] != out_dim or isinstance(meta["out_dim"], bool):
        return f"out_dim {meta['out_dim']!r} is not the action size of {env_id} ({out_dim})"
    if not isinstance(meta["net_kwargs"], dict):
        return "net_kwargs must be a JSON object"
    for key, value in meta["net_kwargs"].items():
        if key in SIZE_LIMITS:
            problem = _size_problem(key, value)
            if problem:
                return problem
    if not isinstance(meta["seed"], int) or isinstance(meta["seed"], bool):
        return f"seed must be an integer, got {meta['seed']!r}"
    return None


def load_checkpoint(path, env_id: str | None = None, builder=None) -> tuple[torch.nn.Module, dict]:
    """Rebuild the network of checkpoint ``path``; returns ``(net in eval mode, config)``.

    ``builder(config) -> nn.Module`` makes the empty module (default: the architecture of
    :mod:`agents.networks` from ``arch``, ``out_dim``, ``net_kwargs``).

    Raises ValueError (naming the file) for a missing/truncated/corrupt file, a weights hash that
    does not match the config, weights that do not fit the architecture, or ``env_id`` given and
    different from the checkpoint's."""
    import torch  # here, not at import: reading a config (the leaderboard's plan) needs no torch

    from agents.networks import build_network

    meta = read_config(path)
    pt, js = checkpoint_files(path)
    if env_id is not None and meta["env_id"] != env_id:
        raise ValueError(f"checkpoint {pt} was trained for {meta['env_id']}, not {env_id}")
    if not pt.is_file():
        raise ValueError(f"checkpoint weights {pt} do not exist")
    data = pt.read_bytes()
    if hashlib.sha256(data).hexdigest() != meta["weights_sha256"]:
        raise ValueError(f"checkpoint weights {pt} do not match their config "
                         f"{js.name} (SHA-256 differs: truncated, corrupt or from another run)")
    try:
        state = torch.load(io.BytesIO(data), weights_only=True, map_location="cpu")
    except Exception as exc:  # torch raises many types for a bad file
        raise ValueError(f"checkpoint weights {pt} cannot be read ({type(exc).__name__}: {exc})") from None
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ValueError(f"checkpoint weights {pt} do not hold a state_dict of tensors")
    try:
        net = builder(meta) if builder else build_network(meta["arch"], int(meta["out_dim"]), **meta["net_kwargs"])
    except (TypeError, ValueError, KeyError) as exc:
        raise ValueError(f"checkpoint config {js} describes no valid network ({exc})") from None
    own = net.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    bad_shape = sorted(k for k in set(own) & set(state) if own[k].shape != state[k].shape)
    if missing or unexpected or bad_shape:
        parts = []
        if missing:
            parts.append(f"missing {', '.join(missing)}")
        if unexpected:
            parts.append(f"unexpected {', '.join(unexpected)}")
        if bad_shape:
            parts.append("wrong shape " + ", ".join(f"{k} {tuple(state[k].shape)} != {tuple(own[k].shape)}" for k in bad_shape))
        raise ValueError(f"checkpoint weights {pt} do not fit architecture {meta['arch']!r}: {'; '.join(parts)}")
    if any(state[k].dtype != own[k].dtype for k in own):
        raise ValueError(f"checkpoint weights {pt} have other dtypes than architecture {meta['arch']!r}")
    if not all(torch.isfinite(v).all() for v in state.values() if v.is_floating_point()):
        raise ValueError(f"checkpoint weights {pt} contain NaN or inf")
    net.load_state_dict(state, strict=True)
    net.eval()
    return net, meta


__all__ = ["CHECKPOINT_DIR", "RL_ARCHS", "action_size", "config_problem", "load_checkpoint", "read_config", "save_checkpoint"]
