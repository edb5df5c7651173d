"""Sealed entrants: a user's estimator in a worker process that holds no env and no truth.

The arena starts the worker as a fresh interpreter (``python -c`` of :func:`worker_entry`, on a
socket pair: nothing of the arena's process, no env, no state, not even its main module) inside
the operating-system sandbox of :mod:`ship_gym.arena.sandbox`, sends it the entrant spec and
then the :class:`~ship_gym.task.TaskSpec` to build from, the observations and ``episode_start``
of every step; the worker answers actions. Its answers are read as data (a JSON header and raw
array bytes), never unpickled, so nothing the worker sends can run code in the arena. A user
entrant never receives the privileged channel (the episodes' true seas), whatever it declares:
that channel is for the built-in oracles, which run in the arena's own processes.

Limits: a run's wall time (:data:`DEFAULT_TIMEOUT`, the entrant's build and its whole rollout on
one id), the address space a worker may add (:data:`DEFAULT_MEMORY`), its CPU time (twice the
run's time limit: it runs at most one run, and numerical libraries may use two threads) and the
size of any file it writes (:data:`FILE_BYTES`). Each run gets a fresh worker, and the worker's
whole PID namespace (unsandboxed: its process group) ends with it, children included.

Every way a worker can fail becomes an :class:`EntrantFailure` with the reason, and the arena
records it as that entrant's error row: an exception in the entrant's code (``SystemExit``
included), a crash (a signal such as SIGSEGV, ``os._exit``), memory beyond the worker's limit
(an address-space rlimit: the allocation fails inside the worker), a malformed answer, or no
answer before the run's deadline (the worker is killed). A failed worker is replaced by a fresh
one for the entrant's next run.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import struct
import subprocess
import sys
import time
import traceback
from multiprocessing.connection import Connection

import numpy as np

from ship_gym.checks import check_action_dtype
from ship_gym.errors import UserInputError

DEFAULT_TIMEOUT = 300.0
"""Seconds one run of a sealed entrant (its build and its whole rollout on one id) may take."""

DEFAULT_MEMORY = 4 * 2**30
"""Bytes of address space a worker may add to what it holds after start (RLIMIT_AS)."""

FILE_BYTES = 64 * 2**20
"""Largest file a worker may write (RLIMIT_FSIZE; beyond it a write fails with EFBIG)."""

MAX_MESSAGE = 64 * 2**20
"""Largest answer the arena reads from a worker."""

ANSWER_DTYPES = ("float32", "float64")


class EntrantFailure(UserInputError, RuntimeError):
    """A sealed entrant failed; the message says how (the error row's text).

    The entrant is the user's code, so its failure is the user's error (a :class:`UserInputError`);
    it stays a :class:`RuntimeError` for the callers that catch that."""


# -- the worker side ---------------------------------------------------------------------------------

def _answer(conn, status: str, info: dict | None = None, array: np.ndarray | None = None) -> None:
    header = {"status": status, "info": info or {}}
    data = b""
    if array is not None:
        header["array"] = {"dtype": array.dtype.name, "shape": list(array.shape)}
        data = np.ascontiguousarray(array).tobytes()
    raw = json.dumps(header).encode()
    conn.send_bytes(struct.pack("<I", len(raw)) + raw + data)


def error_text(exc: BaseException) -> str:
    """``Type: message`` of an entrant's error row; a bad input is said as the ValueError it is,
    as the entrant's own code would raise it."""
    name = "ValueError" if type(exc) is UserInputError else type(exc).__name__
    return f"{name}: {exc}"


def _failure(exc: BaseException) -> dict:
    return {"error": error_text(exc), "where": "".join(traceback.format_exception(exc)[-3:])[-2000:]}


def _describe(obj) -> dict:
    ids = getattr(obj, "env_ids", None)
    if isinstance(ids, str):  # one id, not its letters
        ids = (ids,)
    if ids is None and getattr(obj, "env_id", None):
        ids = (obj.env_id,)
    return {"name": getattr(obj, "name", None), "env_ids": None if ids is None else [str(i) for i in ids]}


def build_estimator(obj, task):
    """The estimator of ``obj`` for ``task``: an object with ``predict`` as it is, else ``obj(task)``
    (a factory); ValueError when neither gives an object with ``predict``."""
    if hasattr(obj, "predict"):
        return obj
    if not callable(obj):
        raise UserInputError(f"{obj!r} is neither an estimator (no predict) nor a factory make(task)")
    est = obj(task)
    if not hasattr(est, "predict"):
        raise UserInputError(f"the factory returned {type(est).__name__}, which has no predict")
    return est


def checkpoint_stem(target: str) -> str | None:
    """The checkpoint stem that ``target`` names (``NAME.pt``, ``NAME.json`` or ``NAME`` beside its
    ``NAME.json``), or None when it names no checkpoint."""
    from agents.config import checkpoint_files, checkpoint_stem as stem_of

    stem = stem_of(target)
    if target.endswith((".pt", ".json")) or checkpoint_files(stem)[1].is_file():
        return str(stem)
    return None


def load_user_object(target: str):
    """The estimator or factory that ``target`` names: a checkpoint (``agents.load_agent``) or
    ``module:attribute`` (the module imported, the attribute path followed). ValueError if neither."""
    import importlib

    stem = checkpoint_stem(target)
    if stem is not None:
        from agents import load_agent

        return load_agent(stem)
    if ":" not in target:
        raise UserInputError(f"entrant {target!r} is neither module:attribute nor a checkpoint path")
    module_name, attr = target.split(":", 1)
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise UserInputError(f"cannot import {module_name!r} for entrant {target!r}: {exc}") from None
    obj = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise UserInputError(f"{module_name} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


def worker_entry() -> None:
    """``python -c "from ship_gym.arena.sealed import worker_entry; worker_entry()" FD ARGS``: the
    worker on the socket ``FD``, with ``ARGS`` the JSON of :func:`worker_main`'s arguments."""
    fd, args = int(sys.argv[1]), json.loads(sys.argv[2])
    worker_main(Connection(fd), **args)


def _limit(memory: int | None, cpu_seconds: float | None, file_bytes: int | None) -> None:
    """The worker's resource limits, set before any of the entrant's code runs (it cannot raise
    them: it holds no capability)."""
    import resource

    if memory:
        with open("/proc/self/statm") as f:
            held = int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
        resource.setrlimit(resource.RLIMIT_AS, (held + memory, held + memory))
    if cpu_seconds:
        used = resource.getrusage(resource.RUSAGE_SELF)
        soft = int(math.ceil(used.ru_utime + used.ru_stime + cpu_seconds))
        resource.setrlimit(resource.RLIMIT_CPU, (soft, soft + 5))  # SIGXCPU at soft, SIGKILL at hard
    if file_bytes:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write beyond the limit fails (EFBIG) instead of killing
        resource.setrlimit(resource.RLIMIT_FSIZE, (file_bytes, file_bytes))


def worker_main(conn, spec: str, sys_path: list[str], cwd: str, memory: int | None,
                cpu_seconds: float | None = None, file_bytes: int | None = None) -> None:
    """The worker process: load ``spec``, then answer build / predict requests until told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the arena's to handle
    sys.path[:] = [cwd] + [p for p in sys_path if p not in ("", cwd)]  # as `python -m` from the caller's directory
    os.chdir(cwd)
    _limit(memory, cpu_seconds, file_bytes)
    try:
        obj = load_user_object(spec)
    except BaseException as exc:  # noqa: BLE001  (SystemExit included: it is the entrant's error)
        _answer(conn, "error", _failure(exc))
        return
    _answer(conn, "ready", _describe(obj))
    est, state = None, None
    while True:
        try:
            request = conn.recv()
        except (EOFError, OSError):
            return
        kind = request[0]
        if kind == "stop":
            return
        try:
            if kind == "build":
                est, state = build_estimator(obj, request[1]), None
                _answer(conn, "ok", _describe(est))
            elif kind == "predict":
                obs, episode_start = request[1], request[2]
                action, state = est.predict(obs, state=state, episode_start=episode_start, deterministic=True)
                action = np.asarray(action)
                check_action_dtype(action)  # the env's rule: a complex or bool answer is refused, not cast
                if action.dtype.name not in ANSWER_DTYPES:
                    action = action.astype(np.float64)  # raises for a non-numeric answer
                _answer(conn, "ok", array=action)
            else:
                raise ValueError(f"unknown request {kind!r}")
        except BaseException as exc:  # noqa: BLE001
            _answer(conn, "error", _failure(exc))


# -- the arena side --------------------------------------------------------------------------------

WORKER_COMMAND = "from ship_gym.arena.sealed import worker_entry; worker_entry()"


def _died(process, sandboxed: bool = False) -> str:
    code = process.returncode
    if code is None:
        return "the worker stopped answering"
    if sandboxed and code > 128:
        code = 128 - code  # bubblewrap's init exits with 128 + N for a worker killed by signal N
    if code < 0:
        try:
            return f"the worker was killed by signal {signal.Signals(-code).name}"
        except ValueError:
            return f"the worker was killed by signal {-code}"
    return f"the worker exited with status {code}"


class SealedWorker:
    """One user entrant's worker process, started on demand and replaced after a failure.

    ``sandbox`` (a :class:`~ship_gym.arena.sandbox.Sandbox`) starts it under bubblewrap; None
    starts it unsandboxed, as a plain child process in a session of its own."""

    def __init__(self, spec: str, timeout: float = DEFAULT_TIMEOUT, memory: int | None = DEFAULT_MEMORY,
                 sandbox=None):
        if not (timeout > 0):
            raise UserInputError(f"the entrant time limit must be positive, got {timeout!r}")
        self.spec = spec
        self.timeout = float(timeout)
        self.memory = memory
        self.sandbox = sandbox
        self.process = None
        self.conn = None
        self.info: dict = {}
        self.deadline = None
        self.load_error: str | None = None

    # -- process --------------------------------------------------------------------------------
    def _command(self, fd: int) -> list[str]:
        """The worker's command line: the interpreter on socket ``fd``, inside the sandbox if there is one."""
        cwd, path = os.getcwd(), list(sys.path)
        if self.sandbox is not None:
            from ship_gym.arena.sandbox import SandboxUnavailable, check_available

            try:
                check_available()
            except SandboxUnavailable as exc:
                raise EntrantFailure(str(exc)) from None
            path = self.sandbox.worker_path(path)
            cwd = self.sandbox.working_directory(cwd)
        args = json.dumps({"spec": self.spec, "sys_path": path, "cwd": cwd, "memory": self.memory,
                           "cpu_seconds": 2 * self.timeout, "file_bytes": FILE_BYTES})
        argv = [sys.executable, "-c", WORKER_COMMAND, str(fd), args]
        return argv if self.sandbox is None else self.sandbox.command(argv, cwd)

    def start(self) -> dict:
        """Start the worker (if needed) and load the entrant; returns what it declares (name, env_ids)."""
        if self.process is not None and self.process.poll() is None:
            return self.info
        if self.load_error is not None:  # the entrant's own code failed to load: it will again
            raise EntrantFailure(self.load_error)
        parent, child = socket.socketpair()
        try:
            argv = self._command(child.fileno())
            # The worker's prints go to stderr: stdout is the arena's (its tables).
            env = None if self.sandbox is None else self.sandbox.environment()
            self.process = subprocess.Popen(argv, pass_fds=(child.fileno(),), stdin=subprocess.DEVNULL, stdout=2,
                                            start_new_session=True, env=env)
        except BaseException:
            parent.close()
            raise
        finally:
            child.close()
        self.conn = Connection(parent.detach())
        deadline = self.deadline or time.monotonic() + self.timeout
        status, info, _ = self._receive(deadline)
        if status == "error":
            self.kill()
            self.load_error = info.get("error", "the entrant failed to load")
            raise EntrantFailure(self.load_error)
        self.info = info
        return info

    def _wait(self, seconds: float) -> None:
        try:
            self.process.wait(seconds)
        except subprocess.TimeoutExpired:
            pass

    def kill(self) -> None:
        """End the worker and everything it started: its process group (the sandbox's PID
        namespace ends with the sandbox's first process)."""
        if self.process is not None:
            try:
                os.killpg(self.process.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
            self._wait(5)
        if self.conn is not None:
            self.conn.close()
        self.process = self.conn = None

    def close(self) -> None:
        """Stop the worker (politely, then by force)."""
        if self.process is not None and self.process.poll() is None:
            try:
                self.conn.send(("stop",))
                self._wait(2)
            except OSError:
                pass
        self.kill()

    # -- messages -------------------------------------------------------------------------------
    def _receive(self, deadline: float):
        remaining = deadline - time.monotonic()
        if remaining <= 0 or not self.conn.poll(remaining):
            self.kill()
            raise EntrantFailure(f"timeout: no answer within the entrant time limit of {self.timeout:g} s (worker killed)")
        try:
            raw = self.conn.recv_bytes(MAX_MESSAGE)
        except (EOFError, OSError) as exc:
            self._wait(5)
            reason = _died(self.process, self.sandbox is not None) if isinstance(exc, EOFError) else f"unreadable answer ({exc})"
            self.kill()
            raise EntrantFailure(reason) from None
        return _parse(raw)

    def request(self, *message):
        """Send one request and wait for its answer (until the run's deadline)."""
        if self.process is None:
            raise EntrantFailure("the worker is not running")
        try:
            self.conn.send(message)
        except OSError:
            self._wait(5)
            reason = _died(self.process, self.sandbox is not None)
            self.kill()
            raise EntrantFailure(reason) from None
        status, info, array = self._receive(self.deadline)
        if status == "error":
            raise EntrantFailure(info.get("error", "the entrant failed"))
        return info, array

    # -- a run ----------------------------------------------------------------------------------
    def build(self, task, label: str | None = None) -> "SealedEstimator":
        """Begin a run on ``task`` (its deadline starts now) and return the estimator's proxy,
        named ``label`` (default: the spec)."""
        self.deadline = time.monotonic() + self.timeout
        self.start()
        self.request("build", task)
        return SealedEstimator(self, label or self.spec)


def _parse(raw: bytes):
    """``(status, info, array or None)`` of a worker's answer; EntrantFailure if it is malformed."""
    try:
        (size,) = struct.unpack_from("<I", raw)
        header = json.loads(raw[4:4 + size].decode())
        status, info = header["status"], header.get("info", {})
        if status not in ("ok", "ready", "error") or not isinstance(info, dict):
            raise ValueError(f"status {status!r}")
        array = None
        if "array" in header:
            dtype, shape = header["array"]["dtype"], tuple(int(s) for s in header["array"]["shape"])
            if dtype not in ANSWER_DTYPES or any(s < 0 for s in shape):
                raise ValueError(f"array {dtype} {shape}")
            data = raw[4 + size:]
            array = np.frombuffer(data, dtype=dtype).reshape(shape).copy()
        return status, info, array
    except (ValueError, KeyError, TypeError, struct.error, UnicodeDecodeError, RecursionError) as exc:
        raise EntrantFailure(f"malformed answer from the worker ({type(exc).__name__}: {exc})") from None


class SealedEstimator:
    """The arena's side of a sealed entrant on one task: an SB3 ``predict`` that asks the worker.

    The recurrent state lives in the worker; ``state`` here is only a token. It is never
    privileged: a user entrant gets observations and ``episode_start``, nothing else."""

    privileged = False

    def __init__(self, worker: SealedWorker, name: str):
        self.worker = worker
        self.name = name

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation)
        start = None if episode_start is None else np.asarray(episode_start, dtype=bool)
        _, action = self.worker.request("predict", obs, start)
        if action is None:
            raise EntrantFailure("the worker answered predict without an action")
        return action, None


__all__ = ["DEFAULT_MEMORY", "DEFAULT_TIMEOUT", "FILE_BYTES", "EntrantFailure", "SealedEstimator", "SealedWorker", "build_estimator",
           "checkpoint_stem", "load_user_object"]
