"""The ``sessile`` command line: a thin typer layer over the Python API.

Each command lives in ``sessile.commands.<name>`` and exposes ``register(app)``.
User errors (:class:`~sessile.errors.SessileError`, config errors, missing or
corrupt files) are printed as one line on stderr and exit with status 2.
"""
from __future__ import annotations

import signal
import sys


from . import interrupts


# Installed before the heavy imports below (typer, the command modules and what they pull in);
# restored to Python's default at the end of this module, so that a command's own Ctrl-C
# handling (a run writes its last frame) is unchanged and importing this module in another
# program leaves its SIGINT handling as it was.
try:
    _PREVIOUS_SIGINT = signal.signal(signal.SIGINT, interrupts.interrupted_while_importing)
except ValueError:  # not the main thread
    _PREVIOUS_SIGINT = None

import importlib  # noqa: E402
import logging  # noqa: E402

import typer  # noqa: E402

from .config import ConfigError, format_validation_error  # noqa: E402
from .errors import SessileError  # noqa: E402
from .interrupts import clear_interrupt_report, was_interrupt_reported  # noqa: E402

app = typer.Typer(
    name="sessile",
    help="Grow colonies of rod-shaped bacteria and find their microdomains.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

# Commands, in the order `sessile --help` lists them.
_COMMAND_MODULES = ["simulate", "info", "render", "export", "config", "import_", "analyze", "calibrate", "study", "synth",
                   "segment", "roundtrip"]

for _name in _COMMAND_MODULES:
    importlib.import_module(f"sessile.commands.{_name}").register(app)

from pydantic import ValidationError  # noqa: E402

_original = interrupts.startup_sigint  # set when sessile/__init__ guarded the first imports
if _original is not None:
    signal.signal(signal.SIGINT, _original)
elif _PREVIOUS_SIGINT is not None:
    signal.signal(signal.SIGINT, _PREVIOUS_SIGINT)


#: Longest error line printed (characters); a message quoting a huge value is cut to it.
MESSAGE_LIMIT = 1000

def _fail(message: str) -> None:
    text = " ".join(str(message).split())
    if len(text) > MESSAGE_LIMIT:
        text = text[: MESSAGE_LIMIT - 3] + "..."
    print(f"sessile: error: {text}", file=sys.stderr)
    sys.exit(2)


class _StderrHandler(logging.StreamHandler):
    """A StreamHandler writing to whatever ``sys.stderr`` is when a record is emitted, not
    the stream of the first call (an in-process caller, e.g. pytest's capture, may replace
    and close it between calls; a bound stream then gives "--- Logging error ---")."""

    def __init__(self):
        super().__init__(sys.stderr)

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):  # StreamHandler.__init__ and setStream assign it; always sys.stderr
        pass


class _OncePerCommand(logging.Filter):
    """Passes a record logged with ``extra={"once": True}`` (a note about the input, such as
    "g(r): no cell lies more than m d inside the colony edge") only the first time its logger,
    level and message template occur in a command; a command that measures several colonies
    (``sessile roundtrip``: the truth and the segmented one) shows it once."""

    def __init__(self):
        super().__init__()
        self.seen: set = set()

    def filter(self, record: logging.LogRecord) -> bool:
        if getattr(record, "once", False):
            key = (record.name, record.levelno, str(record.msg))
            if key in self.seen:
                return False
            self.seen.add(key)
        return True


def _setup_logging() -> None:
    """Library warnings reach the terminal as one line each, prefixed like errors (a note
    marked ``once``: once per command)."""
    root = logging.getLogger("sessile")
    for h in root.handlers:
        for f in h.filters:
            if isinstance(f, _OncePerCommand):
                f.seen.clear()
    if not any(isinstance(h, _StderrHandler) for h in root.handlers):
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter("sessile: %(levelname)s: %(message)s"))
        handler.addFilter(_OncePerCommand())
        root.addHandler(handler)
        root.setLevel(logging.WARNING)
        # the one line that says which backend run.backend = 'auto' chose (logged at INFO, once
        # per process, by sessile.engine.backend.get_backend)
        logging.getLogger("sessile.engine.backend").setLevel(logging.INFO)


def _is_usage_error(exc: BaseException) -> bool:
    """A command-line usage error (click's, which typer vendors): it has these two attributes."""
    return hasattr(exc, "format_message") and hasattr(exc, "exit_code")


def main(argv: list[str] | None = None) -> None:
    """Entry point of the console script; exit status 2 on user errors, each on one line."""
    clear_interrupt_report()
    _setup_logging()
    try:
        status = app(args=argv, standalone_mode=False)
    except (SessileError, ConfigError) as exc:
        _fail(str(exc))
    except ValidationError as exc:  # a config value set after loading (e.g. --threads on resume)
        _fail(format_validation_error(exc, "config").replace("config: invalid configuration: ", "", 1))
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
    if status == 130 and not was_interrupt_reported():  # typer turns a KeyboardInterrupt into status 130
        print("sessile: interrupted", file=sys.stderr)
    sys.exit(status if isinstance(status, int) else 0)
