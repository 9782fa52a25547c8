"""The one Backend interface between the driver and the compute kernels.

The backend is chosen once, when the Simulation is built (``"cpu" | "cuda" |
"auto"``); nothing else branches on the device. A backend is stateless: it acts
on an :class:`~sessile.engine.state.EngineState`.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..errors import InputError
from .state import EngineState

__all__ = ["Backend", "StepReport", "get_backend"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class StepReport:
    """What one integration step reports back to the driver."""

    max_overlap: float   # largest overlap delta [d]
    max_rate2: float     # bound on the largest squared contact frequency [g/d]
    finite: bool         # all positions finite
    rebuilt: bool        # the Verlet list was rebuilt during the step


class Backend(Protocol):
    name: str

    def rebuild(self, state: EngineState, *, sort: bool = True) -> None:
        """Rebuild the Verlet list (optionally re-sorting slots by cell for locality)."""

    def step(self, state: EngineState, dt: float, growth: float) -> StepReport:
        """One velocity-Verlet step of length dt with growth factor l -> growth * l."""

    def divide(self, state: EngineState, mothers: np.ndarray, fraction: np.ndarray,
               new_split: np.ndarray, new_ids: np.ndarray, t: float) -> None:
        """Divide the rods in ``mothers`` (slot indices); capacity must already be reserved."""


def get_backend(name: str, *, physics, skin: float, threads: int | None = None) -> Backend:
    """The backend called ``name`` ("cpu", "cuda" or "auto"), configured for ``physics``.

    Asking for "cuda" where it cannot run raises :class:`InputError` with the reason;
    nothing is swapped silently.
    """
    if name in ("cpu", "auto"):
        from .cpu.backend import CPUBackend

        if name == "auto":
            log.info("backend 'auto': using the CPU backend (no CUDA backend in this version)")
        return CPUBackend(physics, skin=skin, threads=threads)
    if name == "cuda":
        reasons = ["this version of sessile has no CUDA backend yet"]
        try:
            from numba import cuda

            if not cuda.is_available():
                reasons.append("numba.cuda reports no usable GPU")
        except Exception as exc:  # pragma: no cover - depends on the machine
            reasons.append(f"numba.cuda cannot be imported ({exc})")
        raise InputError("run.backend = 'cuda' is not available: " + "; ".join(reasons))
    raise InputError(f"run.backend: unknown backend {name!r} (choose cpu, cuda or auto)")
