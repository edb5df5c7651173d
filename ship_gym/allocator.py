"""The C allocator of ship-gym's own processes (the ``ship-gym`` command, the arena's run workers,
local or Ray): freed memory kept for the next array instead of handed back to the system.

numpy takes every array's memory from the C allocator. glibc's serves the large ones (128 KiB and
up) from fresh mappings and hands freed memory at the top of its heap straight back to the system,
so the next temporary of the same size is fresh memory again: a page fault per 4 KiB, each page
zeroed by the kernel. An estimator whose step makes a few dozen temporaries of a few MiB each pays
that on every step: ``ship-gym evaluate bayes --env ShipPredictRandomSea-v0`` (100 episodes of
1024 particles, and the oracle's run) took 16.6 s with 690 000 page faults, 3.4 s of it in the
kernel, and 12.7 s with 26 000 once freed memory is kept (2 cores, one run each).

:func:`retain_freed_memory` sets glibc's thresholds for this process: arrays up to
:data:`MMAP_THRESHOLD` come from the heap, and up to :data:`TRIM_THRESHOLD` of free heap is kept.
The numbers are unchanged; the process's resident memory stays at its peak instead of shrinking
after it. Elsewhere than glibc it does nothing. A library call such as
:func:`ship_gym.arena.evaluation.evaluate` leaves the allocator of its caller's process alone.
"""

from __future__ import annotations

import ctypes
import sys

M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
"""glibc's ``mallopt`` parameters (``<malloc.h>``)."""

MMAP_THRESHOLD = 32 << 20
"""Allocations from this size up get a mapping of their own (glibc's largest threshold, 32 MiB)."""

TRIM_THRESHOLD = 256 << 20
"""Free memory at the top of the heap kept before any is handed back (256 MiB)."""

_retained: bool | None = None


def retain_freed_memory() -> bool:
    """Keep freed memory in this process's heap (see the module docstring); True where glibc took
    the settings. Once per process: later calls return the first answer."""
    global _retained
    if _retained is None:
        _retained = False
        if sys.platform.startswith("linux"):
            try:
                mallopt = ctypes.CDLL(None).mallopt  # the C library the interpreter runs on
            except (OSError, AttributeError):  # no mallopt: not glibc
                return False
            mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
            _retained = mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1 and mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
    return _retained


__all__ = ["MMAP_THRESHOLD", "TRIM_THRESHOLD", "retain_freed_memory"]
