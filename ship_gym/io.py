"""Files written whole or not at all."""

from __future__ import annotations

import os
import tempfile
from typing import BinaryIO, Callable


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
