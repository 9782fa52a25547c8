"""Ctrl-C on the command line: the handler for the imports, and whether a command has
already told the user that Ctrl-C stopped it.

While the ``sessile`` command imports numpy, pydantic and the rest, Ctrl-C prints one line
and exits with 130 (:func:`interrupted_while_importing`, installed by
:func:`guard_startup` from ``sessile/__init__``; :data:`startup_sigint` keeps the handler it
replaced, which :mod:`sessile.cli` restores once the command modules are loaded).

A command that handles its own interruption (``sessile simulate`` writes its last frame and
prints "the file is intact ...") calls :func:`interrupt_reported` before it exits with status
130, so that the command line's entry point (:func:`sessile.cli.main`) does not add a second
"sessile: interrupted" line.

Ctrl-C at a terminal sends SIGINT to the whole process group, worker processes included.
Only the parent handles it (it stops the pool and prints the one line): a worker is started
with SIGINT blocked (:func:`sigint_blocked` around the start; a child inherits the signal
mask through fork and exec, so the signal cannot reach it even while its interpreter starts)
and keeps it blocked and ignored (:func:`ignore_sigint`, from the worker's initializer).
"""
from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

__all__ = ["interrupt_reported", "clear_interrupt_report", "was_interrupt_reported",
           "interrupted_while_importing", "guard_startup", "startup_sigint", "sigint_blocked", "ignore_sigint", "exit_with_parent"]

_reported = False

#: SIGINT handler the ``sessile`` command had before its imports began (None elsewhere, and
#: before :func:`guard_startup` ran).
startup_sigint = None


def interrupted_while_importing(signum, frame):  # pragma: no cover - exercised in a subprocess
    """SIGINT handler while the command's modules import: one line, exit status 130."""
    try:
        sys.stderr.write("sessile: interrupted\n")
        sys.stderr.flush()
    finally:
        os._exit(130)


def guard_startup() -> None:
    """Install :func:`interrupted_while_importing` for SIGINT and keep the previous handler in
    :data:`startup_sigint` (nothing happens outside the main thread)."""
    global startup_sigint
    try:
        startup_sigint = signal.signal(signal.SIGINT, interrupted_while_importing)
    except ValueError:  # not the main thread
        startup_sigint = None


def interrupt_reported() -> None:
    """A command has printed its own line about a Ctrl-C and exits with status 130."""
    global _reported
    _reported = True


def clear_interrupt_report() -> None:
    """Forget an earlier report (at the start of each command)."""
    global _reported
    _reported = False


def was_interrupt_reported() -> bool:
    """True once :func:`interrupt_reported` was called since the last clear."""
    return _reported


@contextlib.contextmanager
def sigint_blocked(*, spawn: bool = False):
    """Block SIGINT in the calling thread while the ``with`` body runs, then restore the mask.

    A process forked or spawned, or a thread started, inside the body inherits the block, so a
    Ctrl-C sent to the process group while it starts never reaches it. A SIGINT that arrives
    meanwhile stays pending for this process and is handled as usual once the body ends (or
    at once by another thread of this process that does not block it).

    ``spawn``: the body starts processes with the ``spawn`` (or ``forkserver``) method. Their
    first start launches multiprocessing's resource tracker, which unblocks SIGINT in the
    calling thread once it is launched (it blocks the signal only around its own start), so it
    is launched here, before the block."""
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - not POSIX
        yield
        return
    if spawn:
        from multiprocessing import resource_tracker

        resource_tracker.ensure_running()
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def ignore_sigint() -> None:
    """In a worker process: ignore SIGINT (in the main thread) and block it in the calling
    thread, so that the parent alone handles a Ctrl-C sent to the whole process group.

    The block stays as well: a task may install its own SIGINT handler (a simulation that
    stops cleanly on Ctrl-C does), and in a worker that handler must not run, or the task
    would end early and be stored as finished."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})


def exit_with_parent(poll_s: float = 0.5) -> None:
    """In a worker process: start a daemon thread that ends this process (``os._exit(0)``)
    within ``poll_s`` seconds [s] of its parent's death. A worker ignores SIGINT, so one that
    its driver could not stop (killed with SIGKILL, or gone before it terminated the pool)
    would otherwise run on as an orphan, holding the terminal's pipes."""
    import time

    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll_s)
        os._exit(0)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()
