"""The threads of the numerical libraries in ship-gym's work: one each.

ship-gym's batches are small for a thread pool (an 8x8 product per env, a 64-unit GRU), and its
parallelism is processes: the arena's run workers and the figure process. The libraries' own
pools -- numpy's and scipy's OpenBLAS, torch's OpenMP -- start a thread per core, and a thread
waiting for its next job spins on a core for a while before it sleeps, so with a process per core
the idle threads take cores from the work. :func:`one_thread` runs a block on one thread of each
(every rollout of :func:`ship_gym.arena.evaluation.evaluate`), :func:`one_blas_thread` the BLAS
alone (the simulator's products over many sub-environments); :func:`one_thread_per_process`
makes it the rule of a whole process and of the processes it starts (the ``ship-gym`` command,
the arena's run workers, the figure process). Alternated runs on 2 cores, the libraries' defaults
(two threads each here) against one: ``ship-gym leaderboard --quick`` 28.0-31.8 s wall and 48-54 s
of CPU against 24.4-27.2 s and 40-44 s; the full leaderboard 52.5-54.0 s and 92-94 s against
45.8-50.1 s and 78-86 s; in one process (``--jobs 1 --no-figures``) 28.2-28.4 s and 35 s against
27.0-27.7 s and 27 s. The leaderboard's rows are the same, bit for bit.

A thread count set in the environment (:data:`THREAD_VARIABLES`) is the user's choice and is kept.
Training sets torch's own count (``threads`` of an agent's config). The one thread ship-gym starts
itself draws a large vector env's random numbers ahead (:mod:`ship_gym.envs.draw_ahead`), from
1 024 sub-environments on: it runs only while it has a chunk to draw, and the arena's batches
(at most 1 000 episodes) are too small to start it.
"""

from __future__ import annotations

import os

THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
"""The variables the libraries read their thread counts from when they load (OpenBLAS reads
``OMP_NUM_THREADS`` when its own is not set)."""


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity where the platform tells it): the arena's
    default ``--jobs``, and whether a large vector env draws its random numbers on a second core."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def one_thread():
    """A context running BLAS, OpenMP and torch on one thread each (the libraries loaded when it
    starts)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1)


_CONTROLLER = None


def one_blas_thread():
    """A context limiting BLAS to one thread, for a block run often (the controller, which scans
    the loaded libraries, is built once)."""
    global _CONTROLLER
    if _CONTROLLER is None:
        from threadpoolctl import ThreadpoolController

        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER.limit(limits=1, user_api="blas")


def one_thread_per_process() -> bool:
    """Run this process's numerical libraries on one thread each from now on, and those of the
    processes it starts (through :data:`THREAD_VARIABLES`, which the libraries of a new process read
    when they load; torch's, loaded later here, too). Does nothing where one of the variables is
    set; True where it set them."""
    if any(name in os.environ for name in THREAD_VARIABLES):
        return False
    os.environ.update({name: "1" for name in THREAD_VARIABLES})
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)  # the libraries already loaded read no variable again
    return True


def as_ship_gym_process() -> None:
    """The rules of ship-gym's own processes (the ``ship-gym`` command, the arena's run workers,
    the benchmark scripts): freed memory kept for the next array (:mod:`ship_gym.allocator`) and
    one thread per numerical library (:func:`one_thread_per_process`)."""
    from ship_gym.allocator import retain_freed_memory

    retain_freed_memory()
    one_thread_per_process()


__all__ = ["THREAD_VARIABLES", "as_ship_gym_process", "one_blas_thread", "one_thread", "one_thread_per_process",
           "usable_cpus"]
