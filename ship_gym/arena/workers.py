"""The leaderboard's runs in worker processes of this machine: ``ship-gym leaderboard --jobs N``.

Every (id, entrant) run of the plan goes to one of ``N`` worker processes forked from a fork
server (:func:`worker_context`; spawned where the platform has none), each run one call of
:func:`~ship_gym.arena.evaluation.evaluate` in a worker, exactly the task that
:mod:`ship_gym.arena.ray_backend` ships to a Ray worker. Each worker gets its next run when it
has finished one: the first worker takes the shipped agents' runs first and the others the
baselines' (each kind in the plan's order), and a worker whose kind is done takes the other. So one
process imports torch and SB3 while the others already run, where a fork server that imported them
for every worker kept all of them waiting (``leaderboard --quick``, three runs of each alternated:
12.9-13.3 s against 13.5-14.7 s; the full leaderboard 22.4-23.3 s against 23.0-25.3 s).
The leaderboard makes its rows from the results in the plan's order, as it does from its own runs:
the same rows, bit for bit, but for the timing columns (a run's wall time and throughput are
measured in its worker, beside the other workers' runs). A run is never split: each is the
one-process run, whatever its episodes.

User entrants keep their sealing: the worker runs them, as one process does, in the arena's sealed
worker process (:mod:`ship_gym.arena.sealed`), started from the driver's working directory and
``sys.path``; no env reaches their code.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from ship_gym.arena.evaluation import EvaluationResult
from ship_gym.arena.ray_backend import _run_task, _shippable, finish_run


WORKER_MODULES = ("ship_gym.arena.ray_backend", "ship_gym.envs", "ship_gym.buoy.envs", "baselines", "baselines.buoy",
                  "scipy.special")
"""What the runs of the baselines import (the envs, the filters, scipy's special functions of ``bayes``),
loaded once in the fork server: 0.4 s, where torch and SB3 would take 2.5 s more."""


def worker_context():
    """The multiprocessing context of the arena's worker processes: a fork server, where the
    platform has one, that imports :data:`WORKER_MODULES` once and forks every worker from that
    state. The server starts as a fresh interpreter, so nothing forked holds a thread (forking a
    process that runs torch's threads is unsafe); elsewhere a spawned interpreter per worker."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(list(WORKER_MODULES))  # counts when the server starts, once per process
    return ctx


def start_worker_server() -> None:
    """Start the fork server of :func:`worker_context` now, without waiting for it: it imports
    :data:`WORKER_MODULES` while the caller plans its runs, where the first worker forked from it
    would otherwise wait for those imports. Where there is no fork server, nothing."""
    if worker_context().get_start_method() == "forkserver":
        from multiprocessing import forkserver

        forkserver.ensure_running()


class ProcessRuns:
    """The runs of a leaderboard's plan in ``workers`` processes, started when it is made;
    :meth:`evaluate` (called in the plan's order, as the one-process loop calls
    :func:`~ship_gym.arena.evaluation.evaluate`) waits for one run's result, handing each worker
    that finishes a run its next one meanwhile. :meth:`close` drops what has not started and waits
    for the workers to end."""

    def __init__(self, jobs, episodes: int, seed: int, keep_trace: bool, workers: int):
        where = (os.getcwd(), list(sys.path))
        self.queues = (deque(), deque())  # the agents' runs, the others', each in the plan's order
        for env_id, entrant in jobs:
            task = (_shippable(entrant), env_id, episodes, seed, keep_trace, None, False, where)
            self.queues[entrant.kind != "agent"].append(((env_id, id(entrant)), task))
        self.running: dict = {}  # future -> (worker, run key)
        self.answers: dict = {}
        ctx = worker_context()
        self.workers = [ProcessPoolExecutor(1, mp_context=ctx) for _ in range(workers)]
        try:
            for i in range(workers):
                self._next_run(i)
        except BaseException:
            self.close()
            raise

    def _next_run(self, worker: int) -> None:
        """Start the next run on ``worker``: the first worker prefers the agents' runs, the others
        the rest; each takes the other kind when its own is done."""
        mine = 0 if worker == 0 else 1
        for queue in (self.queues[mine], self.queues[1 - mine]):
            if queue:
                key, task = queue.popleft()
                self.running[self.workers[worker].submit(_run_task, *task)] = (worker, key)
                return

    def evaluate(self, entrant, env_id: str, episodes: int, seed: int, oracle: bool = False,
                 keep_trace: bool = False, reference: EvaluationResult | None = None) -> EvaluationResult:
        """The result of the run of ``entrant`` on ``env_id`` (its gap against ``reference``); its
        error raised here, as :func:`~ship_gym.arena.evaluation.evaluate` raises it."""
        key = (env_id, id(entrant))
        while key not in self.answers:
            if not self.running:
                raise KeyError(f"no run of {entrant.name} on {env_id} in this plan")
            finished, _ = wait(self.running, return_when=FIRST_COMPLETED)
            for future in finished:
                worker, done = self.running.pop(future)
                self.answers[done] = future.result()
                self._next_run(worker)
        return finish_run([self.answers.pop(key)], reference)

    def close(self) -> None:
        for queue in self.queues:
            queue.clear()
        self.running.clear()
        for pool in self.workers:
            pool.shutdown(wait=True, cancel_futures=True)


__all__ = ["ProcessRuns", "start_worker_server", "worker_context"]
