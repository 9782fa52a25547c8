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
"""
from __future__ import annotations

import os
import signal
import sys

__all__ = ["interrupt_reported", "clear_interrupt_report", "was_interrupt_reported",
           "interrupted_while_importing", "guard_startup", "startup_sigint"]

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
