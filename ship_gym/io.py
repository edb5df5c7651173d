"""Files written whole or not at all."""

from __future__ import annotations

import math
import os
import re
import tempfile
from typing import Any, BinaryIO, Callable

import numpy as np

from ship_gym.errors import UserInputError


_TEMP_SUFFIX = ".tmp"


def _temp_prefix(path: str) -> str:
    return f".{os.path.basename(path)}."


def atomic_write(path: str | os.PathLike, data: bytes | str | Callable[[BinaryIO], object]) -> None:
    """Write ``data`` to ``path`` so that no reader ever sees it half written.

    ``data`` is bytes, text (UTF-8) or a function that writes to the open binary file (e.g.
    ``lambda f: fig.savefig(f, format="png")``). It goes to a temporary ``.NAME.PID-XXXXXXXX.tmp`` in
    the same directory (PID the writer's, X ``mkstemp``'s letters), flushed to disk, then
    ``os.replace`` puts it in place with the umask's permissions (``mkstemp``'s are 0600); on any
    error the temporary is removed and an existing ``path`` left as it was. A writer killed before
    it could clean up leaves its temporary to the next write (:func:`remove_stale_temporaries`).
    """
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    remove_stale_temporaries(path)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=f"{_temp_prefix(path)}{os.getpid()}-", suffix=_TEMP_SUFFIX)
    try:
        with os.fdopen(fd, "wb") as fh:
            if callable(data):
                data(fh)
            else:
                fh.write(data.encode() if isinstance(data, str) else data)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def remove_stale_temporaries(path: str | os.PathLike) -> list[str]:
    """Remove the temporaries of :func:`atomic_write` to ``path`` whose writer is dead; returns their paths.

    A file is removed when, and only when, its name is exactly ``.NAME.PID-XXXXXXXX.tmp`` for this
    target's NAME (X among ``mkstemp``'s ``[a-z0-9_]``: no dot, so no other target's temporary
    matches, and no ``-``, so neither does an older ``.NAME.XXXXXXXX.tmp``) and no process PID exists
    (a zombie counts as alive; a reused PID keeps the file until its process ends). PIDs are per
    machine and namespace: one directory written from several machines (NFS) or containers is not
    supported. POSIX only; failures to list or remove are ignored (the write goes on).
    """
    if os.name != "posix":
        return []
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    pattern = re.compile(re.escape(_temp_prefix(path)) + r"([0-9]+)-[a-z0-9_]+" + re.escape(_TEMP_SUFFIX))
    removed = []
    try:
        names = os.listdir(directory)
    except OSError:
        return removed
    for name in names:
        match = pattern.fullmatch(name)
        if match is None or _pid_alive(int(match.group(1))):
            continue
        stale = os.path.join(directory, name)
        try:
            os.unlink(stale)
        except OSError:  # gone already (another writer cleaned it) or not ours to remove
            continue
        removed.append(stale)
    return removed


def _pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (a zombie counts: its parent has not reaped it yet)."""
    if pid <= 0:
        return True  # 0 or negative would signal process groups: never treat as dead
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):  # another user's process, or no pid of this system: keep
        return True
    return True


def check_output_dir(path: str | os.PathLike, label: str) -> str:
    """``path`` if files can be written there (an existing writable directory, or one that can be
    created), else ValueError naming ``label`` (e.g. ``--out``) and the problem: a command refuses
    before it runs rather than after."""
    path = os.fspath(path)
    if not path.strip():
        raise UserInputError(f"{label} {path!r} is empty: name a directory (e.g. {label} results)")
    if os.path.exists(path) and not os.path.isdir(path):
        raise UserInputError(f"{label} {path} is a file, not a directory")
    ancestor = os.path.abspath(path)
    while not os.path.exists(ancestor):
        if os.path.islink(ancestor):  # a dangling link: os.makedirs would fail on it after the run
            raise UserInputError(f"{label} {path}: {ancestor} is a symbolic link to {os.readlink(ancestor)}, "
                                 "which does not exist")
        ancestor = os.path.dirname(ancestor)
    if not os.path.isdir(ancestor):
        raise UserInputError(f"{label} {path}: {ancestor} is a file, not a directory")
    try:  # a real write: permissions, read-only mounts and root's exemptions all answer the same way
        with tempfile.TemporaryFile(dir=ancestor):
            pass
    except OSError as exc:
        raise UserInputError(f"{label} {path}: cannot write in {ancestor} ({exc.strerror})") from None
    return path


def json_value(obj: Any) -> Any:
    """``obj`` made strict-JSON-ready: numpy scalars and arrays to Python numbers and lists, tuples
    to lists, NaN to None (undefined) and the infinities to the strings ``"inf"`` and ``"-inf"`` (kept
    apart; ``float()`` reads them back), so ``json.dumps(..., allow_nan=False)`` never fails on them."""
    if isinstance(obj, dict):
        return {str(k): json_value(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_value(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_value(obj.tolist())
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return json_value(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    return obj
