"""The threads of the numerical libraries in ship-gym's work: one each.

ship-gym's batches are small for a thread pool (an 8x8 product per env, a 64-unit GRU), and its
parallelism is processes: the arena's run workers. The libraries' own pools (OpenBLAS, torch's
OpenMP) start a thread per core whose idle threads spin, taking cores from the work of a process per
core. :func:`as_ship_gym_process` makes one thread each the rule of a process and of those it starts;
:func:`one_thread` runs a block on one thread each (every rollout of
:func:`ship_gym.arena.evaluation.evaluate`).

A thread count set in the environment (:data:`THREAD_VARIABLES`) is the user's choice and is kept.
Training sets torch's own count (``threads`` of an agent's config).
"""

from __future__ import annotations

import os

THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
"""The variables the libraries read their thread counts from when they load (OpenBLAS reads
``OMP_NUM_THREADS`` when its own is not set)."""


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity where the platform tells it): the arena's
    default ``--jobs``."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def one_thread():
    """A context running BLAS, OpenMP and torch on one thread each (the libraries loaded when it
    starts)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1)


def as_ship_gym_process() -> bool:
    """The rule of ship-gym's own processes (the ``ship-gym`` command, the run workers, the
    benchmarks), called once where one starts: its numerical libraries on one thread each, and
    those of the processes it starts (through :data:`THREAD_VARIABLES`, read when a library loads).
    Does nothing where one of the variables is set; True where it set them."""
    if any(name in os.environ for name in THREAD_VARIABLES):
        return False
    os.environ.update({name: "1" for name in THREAD_VARIABLES})
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)  # the libraries already loaded read no variable again
    return True


__all__ = ["THREAD_VARIABLES", "as_ship_gym_process", "one_thread", "usable_cpus"]
