"""sessile: simulate and analyse growing colonies of rod-shaped bacteria.

The main entry points are importable from the package::

    from sessile import Simulation, analyze_colony, load_config, Trajectory

``Simulation`` (:mod:`sessile.simulation`), ``analyze_colony`` and ``analyze_trajectory``
(:mod:`sessile.analysis.pipeline`) and ``Trajectory`` (:mod:`sessile.io.trajectory`) are
imported on first use, so ``import sessile`` stays light.
"""
from __future__ import annotations

__version__ = "0.1.0"

from .colony import Colony  # noqa: E402
from .config import Config, load_config  # noqa: E402
from .errors import BlowUpError, InputError, SessileError  # noqa: E402

_LAZY = {
    "Simulation": ("sessile.simulation", "Simulation"),
    "analyze_colony": ("sessile.analysis.pipeline", "analyze_colony"),
    "analyze_trajectory": ("sessile.analysis.pipeline", "analyze_trajectory"),
    "Trajectory": ("sessile.io.trajectory", "Trajectory"),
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
