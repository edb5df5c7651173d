"""The leaderboard's runs in worker processes of this machine: ``ship-gym leaderboard --jobs N``.

Every (id, entrant) run of the plan is submitted at once to a pool of ``N`` processes forked from
a fork server (:func:`worker_context`; spawned where the platform has none), each run one call
of :func:`~ship_gym.arena.evaluation.evaluate` in a worker, exactly the task that
:mod:`ship_gym.arena.ray_backend` ships to a Ray worker. The leaderboard makes its rows from the
results in the plan's order, as it does from its own runs: the same rows, bit for bit, but for the
timing columns (a run's wall time and throughput are measured in its worker, beside the other
worker's run). A run is never split: each is the one-process run, whatever its episodes.

User entrants keep their sealing: the worker runs them, as one process does, in the arena's sealed
worker process (:mod:`ship_gym.arena.sealed`), started from the driver's working directory and
``sys.path``; no env reaches their code.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from concurrent.futures import ProcessPoolExecutor

from ship_gym.arena.evaluation import EvaluationResult
from ship_gym.arena.ray_backend import _run_task, _shippable, finish_run


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity where the platform tells it)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


WORKER_MODULES = ("ship_gym.arena.ray_backend", "ship_gym.envs", "ship_gym.buoy.envs", "baselines", "baselines.buoy",
                  "scipy.special")
"""What the runs of the baselines import (the envs, the filters, scipy's ``logsumexp`` of ``bayes``),
loaded once in the fork server."""

AGENT_MODULES = ("agents.networks", "agents.rl", "stable_baselines3", "sb3_contrib")
"""What a worker imports to load a shipped agent (torch, SB3), loaded in the fork server when the
plan has one: two spawned workers importing torch took 4.3-5.1 s to run their first network,
workers forked from a server that had imported it once 2.7 s (measured beside two trainings)."""


def worker_context(preload=()):
    """The multiprocessing context of the arena's worker processes: a fork server, where the
    platform has one, that imports ``preload`` (with :data:`WORKER_MODULES`) once and forks every
    worker from that state. The server starts as a fresh interpreter, so nothing forked holds a
    thread (forking a process that runs torch's threads is unsafe); elsewhere a spawned interpreter
    per worker. The server is started once per process: ``preload`` counts at its first use."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(list(WORKER_MODULES) + list(preload))  # a module not installed is skipped
    return ctx


class ProcessRuns:
    """The runs of a leaderboard's plan in ``workers`` processes, all submitted when it is made;
    :meth:`evaluate` (called in the plan's order, as the one-process loop calls
    :func:`~ship_gym.arena.evaluation.evaluate`) waits for one run's result. :meth:`close` cancels
    what has not started and waits for the workers to end."""

    def __init__(self, jobs, episodes: int, seed: int, keep_trace: bool, workers: int):
        agents = any(entrant.kind == "agent" for _, entrant in jobs)
        self.pool = ProcessPoolExecutor(workers, mp_context=worker_context(AGENT_MODULES if agents else ()))
        self.pending: dict = {}
        try:
            where = (os.getcwd(), list(sys.path))
            for env_id, entrant in jobs:
                self.pending[(env_id, id(entrant))] = self.pool.submit(
                    _run_task, _shippable(entrant), env_id, episodes, seed, keep_trace, None, False, where)
        except BaseException:
            self.close()
            raise

    def evaluate(self, entrant, env_id: str, episodes: int, seed: int, oracle: bool = False,
                 keep_trace: bool = False, reference: EvaluationResult | None = None) -> EvaluationResult:
        """The result of the run of ``entrant`` on ``env_id`` (its gap against ``reference``); its
        error raised here, as :func:`~ship_gym.arena.evaluation.evaluate` raises it."""
        return finish_run([self.pending.pop((env_id, id(entrant))).result()], reference)

    def close(self) -> None:
        self.pending.clear()  # the pool cancels the runs that have not started
        self.pool.shutdown(wait=True, cancel_futures=True)


__all__ = ["ProcessRuns", "usable_cpus", "worker_context"]
