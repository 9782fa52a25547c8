"""sessile: simulate and analyse growing colonies of rod-shaped bacteria.

The main entry points are importable from the package::

    from sessile import Simulation, analyze_colony, load_config, Trajectory

``Simulation`` (:mod:`sessile.simulation`), ``analyze_colony`` and ``analyze_trajectory``
(:mod:`sessile.reporting.pipeline`), ``write_outputs`` (:mod:`sessile.viz.report`: an
analysis folder with its figures) and ``Trajectory`` (:mod:`sessile.io.trajectory`) are
imported on first use, so ``import sessile`` stays light.
"""
from __future__ import annotations

import os as _os
import sys as _sys

__version__ = "0.1.0"

# the sources as this process starts with them, before any physics is imported (sessile.jit's
# cache stamps: kernels compiled after an edit of the files are not filed under the new files)
from . import sources as _sources  # noqa: E402,F401


def _is_sessile_command() -> bool:
    """True when this process is the ``sessile`` command (console script or ``python -m sessile``)."""
    argv = list(getattr(_sys, "orig_argv", []))
    return len(argv) > 1 and (_os.path.basename(argv[1]) == "sessile" or argv[1:3] == ["-m", "sessile"])


# Ctrl-C while numpy, pydantic and the rest import prints one line and exits with 130;
# sessile.cli restores the previous handler once the command modules are loaded, so a run's
# own Ctrl-C handling is unchanged, and importing the library in another program changes nothing.
if _is_sessile_command():
    from . import interrupts as _interrupts

    _interrupts.guard_startup()

from .colony import Colony  # noqa: E402
from .config import Config, load_config  # noqa: E402
from .errors import BlowUpError, InputError, SessileError  # noqa: E402

_LAZY = {
    "Simulation": ("sessile.simulation", "Simulation"),
    "analyze_colony": ("sessile.reporting.pipeline", "analyze_colony"),
    "analyze_trajectory": ("sessile.reporting.pipeline", "analyze_trajectory"),
    "Trajectory": ("sessile.io.trajectory", "Trajectory"),
    "write_outputs": ("sessile.viz.report", "write_outputs"),
}

__all__ = ["Colony", "Config", "load_config", "SessileError", "InputError", "BlowUpError", "__version__",
           *_LAZY]


def __getattr__(name):
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'sessile' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
