"""The leaderboard's runs: one run of one entrant on one id, wherever it runs, and its failure carried back.

A :class:`Run` is an entrant on an id's :class:`~ship_gym.task.TaskSpec`. :func:`run_one` runs it
-- one call of :func:`~ship_gym.arena.evaluation.evaluate` -- and answers an :class:`Outcome`: the
result, or the failure as the row's error text (an :class:`~ship_gym.arena.sealed.EntrantFailure`'s
own message, else ``Type: message``), and the run's wall seconds where it ran. Whatever a run
raises ends that run only: the others go on.

A :class:`Runner` runs a plan's runs and hands back their outcomes in the plan's order:

* :class:`InProcess` -- one after another in this process (``ship-gym leaderboard --jobs 1``);
* :class:`ProcessPool` -- in a standard pool of ``N`` worker processes of this machine (``--jobs N``),
  each taking the plan's next run when it has finished one;
* :class:`~ship_gym.arena.ray_backend.RayRuns` -- as Ray tasks on a cluster (``--backend ray``).

Each run is the one-process run, whatever runs it: every runner gives the same results, bit for
bit, but for the timing columns (a run's wall time and throughput are measured beside the other
runs of its machine).

Sealed user entrants keep their sealing wherever the run goes: the arena process that runs the run
starts the entrant's own sandboxed worker (:mod:`ship_gym.arena.sealed`) from the driver's working
directory and ``sys.path`` (:func:`from_driver`), and that worker receives
observations only. The evaluation seed stays in the arena's processes (the driver and its run
workers); no user worker ever receives it.
"""

from __future__ import annotations

import abc
import contextlib
import math
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Callable, Iterator, NamedTuple

from ship_gym.arena.entrants import Entrant
from ship_gym.arena.evaluation import evaluate
from ship_gym.arena.sealed import EntrantFailure, error_text
from ship_gym.task import TaskSpec
from ship_gym.threads import as_ship_gym_process

DriverPlace = tuple[str, list[str]]
"""The driver's working directory and ``sys.path``: where a sealed entrant's spec is resolved."""


class Run(NamedTuple):
    """One run of the plan: ``entrant`` on the id of ``task``."""

    task: TaskSpec
    entrant: Entrant


class Outcome(NamedTuple):
    """What a run answers: its ``result`` (None when it failed), its ``error`` (the row's error
    text; empty when it ran) and the wall ``seconds`` it took where it ran."""

    result: Any
    error: str
    seconds: float


def failure_text(exc: Exception) -> str:
    """The error row's text of a run that raised ``exc`` (module docstring): a bad input reads as the
    ``ValueError`` it is, as a sealed worker says it."""
    return str(exc) if isinstance(exc, EntrantFailure) else error_text(exc)


@contextlib.contextmanager
def from_driver(driver: DriverPlace | None):
    """Run in the driver's working directory with its ``sys.path`` first (``driver``; None: as it
    is), so that a sealed entrant's worker resolves its spec as it would beside the driver."""
    if driver is None:
        yield
        return
    cwd, path = driver
    old_cwd, old_path = os.getcwd(), list(sys.path)
    if os.path.isdir(cwd):
        os.chdir(cwd)
    sys.path[:] = list(dict.fromkeys(path + old_path))
    try:
        yield
    finally:
        os.chdir(old_cwd)
        sys.path[:] = old_path


def attempt(entrant: Entrant, driver: DriverPlace | None, call: Callable[[], Any]) -> Outcome:
    """``call()``, a run (or a part of one) of ``entrant``, as an :class:`Outcome`: its value,
    or what it raised as the row's error text. A sealed entrant runs from ``driver`` and its worker
    ends with the call."""
    start = time.perf_counter()
    try:
        with from_driver(driver if entrant.sealed else None):
            value = call()
    except Exception as exc:  # noqa: BLE001  (an entrant that fails is an error row; the others go on)
        return Outcome(None, failure_text(exc), time.perf_counter() - start)
    finally:
        entrant.close()
    return Outcome(value, "", time.perf_counter() - start)


def run_one(run: Run, episodes: int, seed: int, keep_trace: bool, driver: DriverPlace | None = None) -> Outcome:
    """The run of ``run.entrant`` on ``run.task``'s id: :func:`~ship_gym.arena.evaluation.evaluate`
    without a gap (the leaderboard scores it against the oracle's run), as an :class:`Outcome`."""
    return attempt(run.entrant, driver, lambda: evaluate(run.entrant, run.task.env_id, episodes=episodes, seed=seed,
                                                        oracle=False, keep_trace=keep_trace))


def driver_place() -> DriverPlace:
    """This process's working directory and ``sys.path``, for the runs it sends elsewhere."""
    return os.getcwd(), list(sys.path)


class Runner(abc.ABC):
    """Runs a plan's runs; :meth:`outcomes` yields their outcomes in the plan's order, and
    :meth:`close` stops what has not run and ends the processes it started."""

    @abc.abstractmethod
    def outcomes(self, runs: list[Run], episodes: int, seed: int, keep_trace: bool) -> Iterator[Outcome]:
        """The outcome of each of ``runs``, in their order, each run of ``episodes`` episodes of ``seed``."""

    def close(self) -> None:
        """Nothing to stop where every run has run in this process."""


class InProcess(Runner):
    def outcomes(self, runs, episodes, seed, keep_trace):
        return (run_one(run, episodes, seed, keep_trace) for run in runs)


def pool_context(runs: list[Run]):
    """The multiprocessing context of a pool for ``runs``: a fork server that imports this module
    (the envs, the filters, the scoring) once, and torch and the agents' loader too when ``runs``
    has a shipped agent's, so that each worker forked from it starts with them instead of
    importing them itself. The server starts as a fresh interpreter: nothing forked holds a
    thread. Where the platform has no fork server, a spawned interpreter per worker."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    agents = any(run.entrant.kind == "agent" for run in runs)
    context = multiprocessing.get_context("forkserver")
    # read when the server starts: the first pool of a process decides what its server imports
    context.set_forkserver_preload([__name__] + (["agents.checkpoints", "agents.estimator"] if agents else []))
    return context


class ProcessPool(Runner):
    """The runs in a pool of ``workers`` processes (:func:`pool_context`), their numerical libraries
    on one thread each (:mod:`ship_gym.threads`)."""

    def __init__(self, workers: int):
        self.workers = workers
        self.pool: ProcessPoolExecutor | None = None

    def outcomes(self, runs, episodes, seed, keep_trace):
        self.pool = ProcessPoolExecutor(min(self.workers, max(1, len(runs))), mp_context=pool_context(runs),
                                        initializer=as_ship_gym_process)
        driver = driver_place()
        futures = [self.pool.submit(run_one, run, episodes, seed, keep_trace, driver) for run in runs]
        for future in futures:
            try:
                yield future.result()
            except Exception as exc:  # noqa: BLE001  (a worker that died: this run's error row)
                yield Outcome(None, failure_text(exc), math.nan)

    def close(self):
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool = None


__all__ = ["InProcess", "Outcome", "ProcessPool", "Run", "Runner", "attempt", "driver_place", "failure_text",
           "from_driver", "pool_context", "run_one"]
