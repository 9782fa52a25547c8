"""How many threads the parallel kernels run with: the cores that other processes leave free.

numba's OpenMP threads meet at a barrier several times per step, and a static chunk waits
for the slowest thread. With another busy process on one of two cores, the thread that
shares that core gets a time slice only every few milliseconds, and a 2-thread run took
4-14x as long as a 1-thread run. The governor measures, every
:data:`SAMPLE_S` of wall time, how much CPU time *other* processes used (all CPUs' busy
time from ``/proc/stat`` minus this process's own CPU time) and runs the parallel kernels
on the cores left free, between 1 and the chunk count.

Results do not depend on it: the kernels split the rods into a fixed number of chunks
(``nchunks``, the configured thread count) and sum them in a fixed order, so any number
of threads up to ``nchunks`` gives the same bits, and resume stays exact.
"""
from __future__ import annotations

import logging
import os
import time

import numba

__all__ = ["ThreadGovernor"]

log = logging.getLogger(__name__)

#: Wall time between two measurements of the load [s].
SAMPLE_S = 0.25
#: A core counts as free when other processes used less than this fraction of it.
BUSY_FRACTION = 0.5


def _cpu_busy() -> float | None:
    """Busy CPU time of all CPUs since boot [s] (user + nice + system + irq + softirq + steal)."""
    try:
        with open("/proc/stat", "rb") as f:
            fields = f.readline().split()
    except OSError:
        return None
    if not fields or fields[0] != b"cpu":
        return None
    ticks = [int(v) for v in fields[1:]]
    busy = ticks[0] + ticks[1] + ticks[2] + sum(ticks[5:8])
    return busy / os.sysconf("SC_CLK_TCK")


def _own_cpu() -> float:
    t = os.times()
    return t.user + t.system


class ThreadGovernor:
    """Chooses numba's active thread count (<= ``nchunks``) from the cores that are free.

    ``adaptive=False`` keeps ``nchunks`` threads (an explicit ``run.threads``).
    """

    def __init__(self, nchunks: int, *, adaptive: bool = True):
        self.nchunks = int(nchunks)
        self.adaptive = adaptive and self.nchunks > 1 and _cpu_busy() is not None
        self.threads = self.nchunks
        self.changes = 0
        self._last = None
        if self.adaptive:
            self._mark()

    def _mark(self) -> None:
        self._last = (time.perf_counter(), _cpu_busy(), _own_cpu())

    def tick(self) -> int:
        """Call before a parallel kernel; re-measures at most every SAMPLE_S. Returns the threads."""
        if not self.adaptive:
            return self.threads
        now = time.perf_counter()
        wall0, busy0, own0 = self._last
        if now - wall0 < SAMPLE_S:
            return self.threads
        busy = _cpu_busy()
        own = _own_cpu()
        self._last = (now, busy, own)
        if busy is None:
            return self.threads
        others = max(0.0, (busy - busy0) - (own - own0)) / (now - wall0)  # cores used by other processes
        cores = os.cpu_count() or 1
        free = int(cores - others + (1.0 - BUSY_FRACTION))
        threads = max(1, min(self.nchunks, free))
        if threads != self.threads:
            log.debug("other processes use %.2f cores: %d thread(s)", others, threads)
            self.threads = threads
            self.changes += 1
        numba.set_num_threads(self.threads)
        return self.threads
