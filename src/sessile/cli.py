"""The ``sessile`` command line: a thin typer layer over the Python API.

Each command lives in ``sessile.commands.<name>`` and exposes ``register(app)``.
User errors (:class:`~sessile.errors.SessileError`, config errors, missing or
corrupt files) are printed as one line on stderr and exit with status 2.
"""
from __future__ import annotations

import importlib
import logging
import sys

import typer

from .config import ConfigError
from .errors import SessileError

app = typer.Typer(
    name="sessile",
    help="Grow colonies of rod-shaped bacteria and find their microdomains.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

# Commands, in the order `sessile --help` lists them.
_COMMAND_MODULES = ["simulate", "info", "render", "export", "config", "import_", "analyze", "calibrate", "study"]

for _name in _COMMAND_MODULES:
    importlib.import_module(f"sessile.commands.{_name}").register(app)


def _fail(message: str) -> None:
    print(f"sessile: error: {message}", file=sys.stderr)
    sys.exit(2)


def _setup_logging() -> None:
    """Library warnings reach the terminal as one line each, prefixed like errors."""
    root = logging.getLogger("sessile")
    if not root.handlers:
        handler = logging.StreamHandler()
        handler.setFormatter(logging.Formatter("sessile: %(levelname)s: %(message)s"))
        root.addHandler(handler)
        root.setLevel(logging.WARNING)


def _is_usage_error(exc: BaseException) -> bool:
    """A command-line usage error (click's, which typer vendors): it has these two attributes."""
    return hasattr(exc, "format_message") and hasattr(exc, "exit_code")


def main(argv: list[str] | None = None) -> None:
    """Entry point of the console script; exit status 2 on user errors, each on one line."""
    _setup_logging()
    try:
        status = app(args=argv, standalone_mode=False)
    except (SessileError, ConfigError) as exc:
        _fail(str(exc))
    except FileNotFoundError as exc:
        _fail(f"{exc.filename or exc}: file not found")
    except OSError as exc:  # e.g. h5py on a corrupt file
        name = getattr(exc, "filename", None)
        _fail(f"{name + ': ' if name else ''}{exc.strerror or exc}")
    except KeyboardInterrupt:
        print("sessile: interrupted", file=sys.stderr)
        sys.exit(130)
    except Exception as exc:
        if not _is_usage_error(exc):
            raise
        if type(exc).__name__ == "NoArgsIsHelpError":  # bare `sessile` or `sessile config`
            exc.show()
            sys.exit(0)
        ctx = getattr(exc, "ctx", None)
        where = f"{ctx.command_path}: " if ctx is not None else ""
        _fail(where + " ".join(exc.format_message().split()))
    sys.exit(status if isinstance(status, int) else 0)
