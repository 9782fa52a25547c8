"""Loading a backend's kernels once per process, with one line when that is a compilation.

numba compiles a kernel on its first call and caches it on disk; the first run after an
install therefore spends 20-80 s compiling (2 cores; the 2D and 3D sets each), and a timed run
would count it.
Each backend's ``warm_up`` calls every kernel once on a tiny state through
:func:`compile_with_notice`, before its first timed step.
"""
from __future__ import annotations

import logging
import threading
import time

__all__ = ["NOTICE_AFTER", "compile_with_notice"]

#: Seconds after which loading kernels is announced as a compilation. Loading the plain 2D set
#: from numba's disk cache took 0.9 s on the idle 2-core machine (more under load), so a 1 s
#: threshold announced "compiling" on runs that compiled nothing; a compilation takes 20-80 s.
NOTICE_AFTER = 3.0

log = logging.getLogger("sessile.engine")


def compile_with_notice(body, what: str, notice_after: float, logger: logging.Logger | None = None) -> float:
    """Run ``body()`` (the calls that load or compile ``what``); if it has not finished after
    ``notice_after`` seconds, log "compiling {what} (first run only)..." once while it runs,
    and "{what} ready after T s" when it is done. Returns the seconds spent."""
    logger = logger or log
    t0 = time.perf_counter()
    done = threading.Event()

    def notice():
        if not done.wait(notice_after):
            logger.warning("compiling %s (first run only)...", what)

    watcher = threading.Thread(target=notice, daemon=True)
    watcher.start()
    try:
        body()
    finally:
        done.set()
        watcher.join()
    spent = time.perf_counter() - t0
    if spent > notice_after:
        logger.info("%s ready after %.1f s", what, spent)
    return spent
