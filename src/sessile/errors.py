"""User-facing errors. The CLI prints their message on one line and exits with status 2."""
from __future__ import annotations

__all__ = ["SessileError", "InputError", "BlowUpError", "OutputError"]


class SessileError(Exception):
    """Base class of errors whose message is meant for the user, without a traceback."""


class InputError(SessileError, ValueError):
    """Bad user input: a file, a column, a field or a value. The message names it."""


class BlowUpError(SessileError, RuntimeError):
    """The integration became unstable (NaN or overlap above the limit)."""


class OutputError(SessileError, OSError):
    """An output could not be written (a full disk, a lost mount); the message says what was kept."""
