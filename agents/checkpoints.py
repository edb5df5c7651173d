"""Checkpoints: a torch ``state_dict`` (``NAME.pt``) beside a JSON config (``NAME.json``).

The JSON holds everything needed to rebuild the network without training: the architecture,
its constructor arguments (including the normalisation constants ``z_scale``/``y_scale``), the
env id, the training seed and configuration, the measured metrics, and the SHA-256 of the
``.pt`` file so that a weights file from another run is caught. Weights are read with
``torch.load(path, weights_only=True)`` (no pickled code is executed). Both files are written
atomically (temporary file in the same directory, then ``os.replace``).

Every problem with a checkpoint -- missing, truncated or corrupt file, bad JSON, a missing key,
weights that do not fit the architecture, a checkpoint for another env id -- raises one
``ValueError`` naming the file and the problem.
"""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path

import torch

from agents.networks import build_network
from ship_gym.io import atomic_write

FORMAT = "ship-gym-agent"
FORMAT_VERSION = 1
CHECKPOINT_DIR = Path(__file__).resolve().parent / "checkpoints"
REQUIRED_KEYS = ("format", "version", "arch", "env_id", "out_dim", "net_kwargs", "seed", "weights_sha256")


def save_checkpoint(path, net: torch.nn.Module, config: dict) -> tuple[Path, Path]:
    """Write ``path.pt`` (state_dict) and ``path.json`` (config + weights hash); returns both paths.

    ``config`` must hold ``arch, env_id, out_dim, net_kwargs, seed`` (and may hold metrics,
    training configuration, ...); it must be JSON-serialisable."""
    base = Path(path).with_suffix("")
    pt, js = base.with_suffix(".pt"), base.with_suffix(".json")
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
    js = Path(path).with_suffix(".json")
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
    return meta


def load_checkpoint(path, env_id: str | None = None, builder=None) -> tuple[torch.nn.Module, dict]:
    """Rebuild the network of checkpoint ``path``; returns ``(net in eval mode, config)``.

    ``builder(config) -> nn.Module`` makes the empty module (default: the architecture of
    :mod:`agents.networks` from ``arch``, ``out_dim``, ``net_kwargs``).

    Raises ValueError (naming the file) for a missing/truncated/corrupt file, a weights hash that
    does not match the config, weights that do not fit the architecture, or ``env_id`` given and
    different from the checkpoint's."""
    meta = read_config(path)
    pt = Path(path).with_suffix(".pt")
    if env_id is not None and meta["env_id"] != env_id:
        raise ValueError(f"checkpoint {pt} was trained for {meta['env_id']}, not {env_id}")
    if not pt.is_file():
        raise ValueError(f"checkpoint weights {pt} do not exist")
    data = pt.read_bytes()
    if hashlib.sha256(data).hexdigest() != meta["weights_sha256"]:
        raise ValueError(f"checkpoint weights {pt} do not match their config "
                         f"{pt.with_suffix('.json').name} (SHA-256 differs: truncated, corrupt or from another run)")
    try:
        state = torch.load(io.BytesIO(data), weights_only=True, map_location="cpu")
    except Exception as exc:  # torch raises many types for a bad file
        raise ValueError(f"checkpoint weights {pt} cannot be read ({type(exc).__name__}: {exc})") from None
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ValueError(f"checkpoint weights {pt} do not hold a state_dict of tensors")
    try:
        net = builder(meta) if builder else build_network(meta["arch"], int(meta["out_dim"]), **meta["net_kwargs"])
    except (TypeError, ValueError, KeyError) as exc:
        raise ValueError(f"checkpoint config {pt.with_suffix('.json')} describes no valid network ({exc})") from None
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


__all__ = ["CHECKPOINT_DIR", "save_checkpoint", "load_checkpoint", "read_config"]
