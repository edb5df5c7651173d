"""The allocator setting of ship-gym's own processes: freed memory reused, not faulted in again."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from ship_gym.allocator import retain_freed_memory

PATTERN = textwrap.dedent("""
    import resource, sys
    import numpy as np
    from ship_gym.allocator import retain_freed_memory

    def faults():  # page faults of 20 steps that each make four 2 MiB temporaries, freed together
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        for _ in range(20):
            step = [np.ones(1 << 18) for _ in range(4)]
            del step
        return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before

    retained = retain_freed_memory() if sys.argv[1] == "retain" else None
    faults()  # the heap's first growth
    print(retained, faults())
""")
PAGES = 20 * 4 * (2 << 20) // 4096


def run(mode: str) -> tuple[str, int]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}  # glibc's own defaults
    out = subprocess.run([sys.executable, "-c", PATTERN, mode], capture_output=True, text=True, env=env, check=True)
    retained, faults = out.stdout.split()
    return retained, int(faults)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator")
def test_freed_memory_is_reused_instead_of_faulted_in_again():
    _, default = run("default")
    retained, kept = run("retain")
    assert retained == "True"
    assert default > PAGES // 2  # glibc hands the freed temporaries back: every step faults them in again
    assert kept < PAGES // 50


def test_retain_freed_memory_answers_once_per_process():
    first = retain_freed_memory()
    assert isinstance(first, bool) and retain_freed_memory() is first
