"""Files written whole or not at all."""

from __future__ import annotations

import math
import os
import tempfile
from typing import Any, BinaryIO, Callable

import numpy as np


def atomic_write(path: str | os.PathLike, data: bytes | str | Callable[[BinaryIO], object]) -> None:
    """Write ``data`` to ``path`` so that no reader ever sees it half written.

    ``data`` is bytes, text (UTF-8) or a function that writes to the open binary file (e.g.
    ``lambda f: fig.savefig(f, format="png")``). It goes to a temporary file in the same directory,
    flushed to disk, then ``os.replace`` puts it in place; on any error the temporary file is
    removed and an existing ``path`` is left as it was. The file gets the permissions of the umask
    (``mkstemp``'s own are 0600).
    """
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{os.path.basename(path)}.", suffix=".tmp")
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


def json_value(obj: Any) -> Any:
    """``obj`` made strict-JSON-ready: numpy scalars and arrays to Python numbers and lists, tuples
    to lists, NaN and inf to None (``json.dumps(..., allow_nan=False)`` then never fails on them)."""
    if isinstance(obj, dict):
        return {str(k): json_value(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_value(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_value(obj.tolist())
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return json_value(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
