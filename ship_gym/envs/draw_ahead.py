"""The simulator's next chunks of random numbers, drawn ahead on a second core (:class:`DrawAhead`).

A refill of the simulator's chunk (:meth:`ShipSimulator.advance
<ship_gym.envs.simulator.ShipSimulator.advance>`) draws all of the chunk's standard normals in one
call, and at thousands of sub-environments those draws are half of a step's time (numpy's
float64 ziggurat, 17-26 ns per normal on a 2.0 GHz Xeon). Nothing between two refills depends on
them, so a helper thread draws the next :data:`DEPTH` chunks while the env steps through the
current one: numpy's generators release the GIL while they fill an array.

The numbers stay those of ``np_random``, bit for bit. The helper draws from a copy of the
generator taken where the next refill would start, chunk after chunk, and keeps the copy's state
at the end of each. A refill takes a chunk only if the generator is exactly where that chunk
starts (the same generator object, the same state: no reset drew from it in between) and then
moves the generator on to the chunk's end, as if it had drawn the numbers itself; otherwise it
draws them as always and the helper's chunks are dropped. A seeded run therefore gives the same
trajectories with the helper and without it, pickled or not, in any process: the helper changes
when the numbers are drawn, never which.

Only where it helps: a simulator of at least :data:`AHEAD_MIN_ENVS` sub-environments in a process
that may run on two cores (:func:`draws_ahead`), unless :data:`SWITCH` is ``0`` in the environment
(a machine whose CPU quota is smaller than its affinity shows, say). The arena's evaluations (batches of at most
``EVAL_BATCH`` = 1 000 episodes, a process per core) never start it.
"""

from __future__ import annotations

import collections
import copy
import os
import threading

import numpy as np

from ship_gym.threads import usable_cpus

AHEAD_MIN_ENVS = 1024
"""Sub-environments from which a simulator draws its chunks ahead: a 1024-env chunk of the paper
sea holds 196 608 normals, about 4 ms of draws, far above the cost of starting a thread (0.1 ms)."""

DEPTH = 2
"""Chunks drawn ahead: two, so that the helper need not wait for the env to take one (alternated,
best of 7 at 4096 sub-environments: the random sea's vector env at 7.65 M env-steps/s against
7.15 M with one and 7.59 M with three; the paper sea's equal within the noise)."""

PIECE = 1 << 17
"""Normals per call of the helper (about 3 ms): dropped work stops within one piece, and the
helper takes the GIL once a piece (smaller pieces measured slower: each waits for the env's thread
to let go of the GIL)."""


THREAD_NAME = "ship-gym draw-ahead"
"""The helper thread's name (``threading.enumerate`` shows it while it draws)."""


SWITCH = "SHIP_GYM_DRAW_AHEAD"
"""The environment variable that turns drawing ahead off (``0``) or leaves it on (``1``, the default)."""


def draws_ahead(n: int) -> bool:
    """Whether a simulator of ``n`` sub-environments draws its chunks ahead (read when it is made)."""
    switch = os.environ.get(SWITCH, "1")
    if switch not in ("0", "1"):
        raise ValueError(f"{SWITCH} must be 0 (off) or 1 (on), got {switch!r}")
    return switch == "1" and n >= AHEAD_MIN_ENVS and usable_cpus() >= 2


class DrawAhead:
    """Chunks of ``size`` standard normals of a generator, drawn ahead on a helper thread.

    :meth:`start` points it at a generator (the next chunks it would draw), :meth:`take` hands over
    the next chunk and moves the generator past it, :meth:`drop` stops when the generator is about
    to draw something else. A helper thread runs only while there is a free buffer to fill.
    Belongs to the process that made it (:attr:`pid`): a forked child makes its own.
    """

    def __init__(self, size: int, depth: int = DEPTH):
        self.pid = os.getpid()
        self._size = int(size)
        self._depth = int(depth)
        self._cond = threading.Condition()
        self._free = [np.empty(self._size) for _ in range(depth)]  # with the ready ones and the one filled: depth buffers
        self._ready = collections.deque()  # (normals, the generator's state after them)
        self._source = None  # (generator, its state where the next ready chunk starts, the copy drawing)
        self._running = False

    @property
    def nbytes(self) -> int:
        """Bytes of the buffers it draws into."""
        return self._size * 8 * self._depth

    def start(self, rng: np.random.Generator) -> None:
        """Draw ahead the chunks that ``rng.standard_normal(out=chunk)`` would draw from now on."""
        state = rng.bit_generator.state
        drawer = np.random.Generator(copy.deepcopy(rng.bit_generator))
        with self._cond:
            self._clear()
            self._source = (rng, state, drawer)
            self._spawn()

    def drop(self) -> None:
        """Stop: the generator is about to draw something else, the chunks drawn are not its next."""
        with self._cond:
            self._clear()
            self._source = None

    def take(self, rng: np.random.Generator, into: np.ndarray) -> np.ndarray | None:
        """The next chunk, with ``rng`` moved past it, if ``rng`` is where the chunk starts (else
        None, ``rng`` untouched, and the helper stopped). ``into`` is the caller's chunk buffer,
        no longer needed: it is filled next."""
        state = rng.bit_generator.state
        with self._cond:
            if self._source is None or self._source[0] is not rng or self._source[1] != state:
                self._clear()
                self._source = None
                return None
            while not self._ready and self._running:
                self._cond.wait()
            if not self._ready:  # the helper failed: draw here
                return None
            normals, end = self._ready.popleft()
            self._source = (rng, end, self._source[2])
            self._free.append(into)
            self._spawn()
        rng.bit_generator.state = end
        return normals

    def _spawn(self) -> None:
        """Start the helper if it is not running and has a buffer to fill (under the lock)."""
        if self._free and not self._running:
            self._running = True
            threading.Thread(target=self._fill, name=THREAD_NAME, daemon=True).start()

    def _draws_for(self, drawer) -> bool:
        """Whether ``drawer``'s chunks are still the ones wanted (a :meth:`take` keeps the drawer;
        :meth:`start` and :meth:`drop` replace it)."""
        source = self._source
        return source is not None and source[2] is drawer

    def _clear(self) -> None:
        """Ready chunks back to the free list (under the lock)."""
        while self._ready:
            self._free.append(self._ready.popleft()[0])

    def _fill(self) -> None:
        """The helper: fill free buffers from the current source's copy until none is free."""
        try:
            while True:
                with self._cond:
                    if self._source is None or not self._free:
                        return
                    drawer, buffer = self._source[2], self._free.pop()
                for lo in range(0, self._size, PIECE):
                    if not self._draws_for(drawer):
                        break
                    drawer.standard_normal(out=buffer[lo:lo + PIECE])  # one stream, piece by piece
                else:
                    end = drawer.bit_generator.state
                    with self._cond:
                        if self._draws_for(drawer):
                            self._ready.append((buffer, end))
                            self._cond.notify_all()
                            continue
                with self._cond:
                    self._free.append(buffer)
        finally:
            with self._cond:
                self._running = False
                self._cond.notify_all()


__all__ = ["AHEAD_MIN_ENVS", "DEPTH", "SWITCH", "THREAD_NAME", "DrawAhead", "draws_ahead"]
