"""The operating-system sandbox of a user entrant's worker: bubblewrap (``bwrap``).

A user entrant's code runs in a worker process (:mod:`ship_gym.arena.sealed`) that the arena
starts under bubblewrap, the sandbox that Flatpak uses (Debian's package ``bubblewrap``):

* new PID, network, IPC, UTS and cgroup namespaces (``--unshare-all``): its ``/proc`` shows only
  the sandbox's own processes, so neither the arena's command line nor its environment nor its
  memory can be read; it has no network (its loopback reaches nothing outside);
* uid and gid 65534 (nobody) in a user namespace, every capability dropped, a new session (no
  terminal to inject keys into), and ``--die-with-parent``: when the arena kills the worker, or
  the worker's own process ends, the whole PID namespace ends with it, children included;
* a file system of its own, every part read-only: the system (``/usr`` and the few files of
  ``/etc`` that programs need), the Python environment (``sys.prefix``, ``sys.base_prefix``),
  ship-gym's own packages and the entrant's own files (its module's directory, or its
  checkpoint's two files); an empty private ``/tmp`` of :data:`TMP_BYTES`; nothing else of the
  machine. Inside what it sees, the arena hides the output directory, the other user entrants'
  files and the measured records' data files (the recorded seas' truth);
* a clean environment: only ``PATH``, ``HOME=/tmp``, the locale and the numerical libraries'
  thread settings (:data:`KEPT_ENVIRONMENT`).

The worker still talks to the arena through its socket, whose descriptor passes into the sandbox.
The worker itself adds its resource limits before it loads the entrant (address space, CPU time,
file size: :func:`ship_gym.arena.sealed.worker_main`).

Where ``bwrap`` is missing or not permitted (another OS, a container without user namespaces),
:func:`check_available` says so in one line that names the fix; the arena then refuses to rank
user code unless the run is declared unsandboxed.
"""

from __future__ import annotations

import functools
import importlib.util
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass

from ship_gym.errors import UserInputError

BWRAP = "bwrap"

INSTALL_HINT = ("install bubblewrap (Debian/Ubuntu: apt-get install bubblewrap), "
                "or pass --unsandboxed to rank user code without it (the tables then say so)")

NOBODY = 65534
"""The uid and gid of the sandboxed worker."""

TMP_BYTES = 256 * 2**20
"""Size of the worker's private ``/tmp``."""

ETC_FILES = ("ld.so.cache", "ld.so.conf", "ld.so.conf.d", "localtime", "nsswitch.conf", "passwd", "group",
             "alternatives", "ssl", "mime.types")
"""What the worker sees of ``/etc``: the dynamic loader's, the locale's and name lookup's files
(no password hashes, no keys)."""

SYSTEM_LINKS = ("bin", "lib", "lib32", "lib64", "libx32", "sbin")
"""Top-level directories that a merged-/usr system links into ``/usr`` (bound as they are elsewhere)."""

KEPT_ENVIRONMENT = ("LANG", "LC_ALL", "LC_CTYPE", "TZ", "MPLBACKEND")
KEPT_PREFIXES = ("OMP_", "OPENBLAS_", "MKL_", "NUMEXPR_", "VECLIB_", "BLIS_")
"""Environment variables that pass into the sandbox: the locale and the numerical libraries'
threads and kernels (``OPENBLAS_CORETYPE`` keeps some processors' results correct). Nothing else
of the arena's environment does."""

SHIP_GYM_PACKAGES = ("ship_gym", "agents", "baselines")


class SandboxUnavailable(UserInputError):
    """bubblewrap is missing or not permitted here; the message names the fix."""


@functools.lru_cache(maxsize=None)
def _probe() -> str | None:
    """Why bwrap cannot sandbox here (None: it can), from one real start of ``true`` in the namespaces used."""
    path = shutil.which(BWRAP)
    if path is None:
        return "bubblewrap (bwrap) is not installed"
    true = shutil.which("true") or "/bin/true"
    try:
        proc = subprocess.run([path, "--ro-bind", "/", "/", "--unshare-all", "--uid", str(NOBODY), "--gid", str(NOBODY),
                               "--cap-drop", "ALL", "--die-with-parent", true],
                              capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"bubblewrap does not start ({exc})"
    if proc.returncode != 0:
        lines = proc.stderr.strip().splitlines() or [f"exit status {proc.returncode}"]
        return f"bubblewrap may not create namespaces here ({lines[-1]})"
    return None


def check_available() -> None:
    """SandboxUnavailable naming the fix when user code cannot be sandboxed on this machine."""
    reason = _probe()
    if reason is not None:
        raise SandboxUnavailable(f"ranking user code needs the sandbox, but {reason}: {INSTALL_HINT}")


def available() -> bool:
    return _probe() is None


def _inside(path: str, directory: str) -> bool:
    return path == directory or path.startswith(directory.rstrip(os.sep) + os.sep)


def _package_dirs() -> list[str]:
    dirs = []
    for name in SHIP_GYM_PACKAGES:
        module = sys.modules.get(name)
        path = getattr(module, "__file__", None) if module is not None else None
        if path is None:
            spec = importlib.util.find_spec(name)
            path = spec.origin if spec is not None else None
        if path:
            dirs.append(os.path.dirname(os.path.realpath(path)))
    return dirs


def _records_dir() -> str | None:
    """The measured records' data directory (py3wafo's ``wafo/data``), if installed."""
    try:
        from importlib.metadata import PackageNotFoundError, distribution

        path = os.path.realpath(str(distribution("py3wafo").locate_file("wafo/data")))
    except (ImportError, PackageNotFoundError, OSError):
        return None
    return path if os.path.isdir(path) else None


@dataclass(frozen=True)
class Sandbox:
    """How to start one user entrant's worker under bubblewrap.

    ``own``: the entrant's own paths (read-only, visible); ``hidden``: paths that must not be seen
    even where they lie inside a visible directory (the output directory, other entrants' files)."""

    own: tuple[str, ...] = ()
    hidden: tuple[str, ...] = ()

    def python_paths(self) -> list[str]:
        """The Python environment and ship-gym's packages, read-only."""
        paths = {os.path.realpath(p) for p in (sys.prefix, sys.base_prefix, sys.exec_prefix, sys.base_exec_prefix)}
        return sorted(paths | set(_package_dirs()))

    def visible(self) -> list[str]:
        """Every path bound into the sandbox (read-only), outermost first."""
        paths = [p for p in self.python_paths() + [os.path.realpath(p) for p in self.own] if os.path.exists(p)]
        keep = []
        for p in sorted(set(paths), key=len):
            if not any(_inside(p, k) and os.path.isdir(k) for k in keep):
                keep.append(p)
        return keep

    def worker_path(self, search: list[str]) -> list[str]:
        """``sys.path`` for the worker: the entrant's own directories first (a package's parent, so
        that it imports), then the entries of ``search`` that the sandbox shows."""
        visible = self.visible()
        own = []
        for p in self.own:
            if os.path.isdir(p):
                own.append(os.path.dirname(p) if os.path.isfile(os.path.join(p, "__init__.py")) else p)
        seen = [p for p in search if p and any(_inside(os.path.realpath(p), v) for v in visible)]
        return list(dict.fromkeys(own + seen + [os.path.dirname(d) for d in _package_dirs()]))

    def working_directory(self, cwd: str) -> str:
        """``cwd`` where the sandbox shows it, else ``/tmp``."""
        cwd = os.path.realpath(cwd)
        shown = any(_inside(cwd, v) for v in self.visible())
        hidden = any(_inside(cwd, os.path.realpath(h)) for h in self.hidden)
        return cwd if shown and not hidden else "/tmp"

    def command(self, argv: list[str], cwd: str) -> list[str]:
        """``argv`` wrapped in bwrap, started in ``cwd`` (:meth:`working_directory`)."""
        cmd = [shutil.which(BWRAP) or BWRAP, "--unshare-all", "--die-with-parent", "--new-session",
               "--cap-drop", "ALL", "--uid", str(NOBODY), "--gid", str(NOBODY), "--hostname", "sandbox",
               "--ro-bind", "/usr", "/usr"]
        for name in SYSTEM_LINKS:
            path = os.path.join("/", name)
            if os.path.islink(path):
                cmd += ["--symlink", os.readlink(path), path]
            elif os.path.isdir(path):
                cmd += ["--ro-bind", path, path]
        for name in ETC_FILES:
            path = os.path.join("/etc", name)
            if os.path.exists(path):
                cmd += ["--ro-bind", path, path]
        cmd += ["--dev", "/dev", "--proc", "/proc", "--size", str(TMP_BYTES), "--tmpfs", "/tmp",
                "--size", str(TMP_BYTES), "--tmpfs", "/dev/shm"]
        if os.path.isdir("/sys/devices/system/cpu"):  # the processor count, for the numerical libraries
            cmd += ["--ro-bind", "/sys/devices/system/cpu", "/sys/devices/system/cpu"]
        visible = self.visible()
        for path in visible:
            cmd += ["--ro-bind", path, path]
        records = _records_dir()
        own = [os.path.realpath(p) for p in self.own]
        covered = []
        for path in [os.path.realpath(p) for p in self.hidden] + ([records] if records else []):
            if not os.path.exists(path) or not any(_inside(path, v) for v in visible) or path in own:
                continue
            cmd += ["--tmpfs", path] if os.path.isdir(path) else ["--ro-bind", "/dev/null", path]
            covered += [p for p in own if _inside(p, path)]
        for path in dict.fromkeys(covered):  # the entrant's own files inside a hidden directory: shown again
            cmd += ["--ro-bind", path, path]
        cmd += ["--chdir", self.working_directory(cwd), "--clearenv"]
        for key, value in self.environment().items():
            cmd += ["--setenv", key, value]
        return cmd + ["--"] + list(argv)

    @staticmethod
    def environment() -> dict[str, str]:
        """The worker's whole environment, and bwrap's own: bwrap's first process inside the
        sandbox is its PID 1, whose ``/proc/1/environ`` the worker can read, so bwrap is started
        with this environment too, never the arena's."""
        env = {"PATH": "/usr/local/bin:/usr/bin:/bin", "HOME": "/tmp"}
        env.update((k, v) for k, v in os.environ.items() if k in KEPT_ENVIRONMENT or k.startswith(KEPT_PREFIXES))
        # ship-gym's packages where the arena imported them from (a source tree on PYTHONPATH, which an
        # editable install's finder, pointing at another checkout, would not find in the sandbox)
        env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(os.path.dirname(d) for d in _package_dirs()))
        return env


__all__ = ["INSTALL_HINT", "Sandbox", "SandboxUnavailable", "available", "check_available"]
