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

__all__ = ["Backend", "StepReport", "get_backend", "cuda_unusable", "real_gpu"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class StepReport:
    """What one integration step reports back to the driver."""

    max_overlap: float   # largest overlap delta [d]
    max_rate2: float     # bound on the largest squared contact frequency [g/d]
    finite: bool         # all positions finite
    rebuilt: bool        # the Verlet list was rebuilt during the step


class Backend(Protocol):
    """What the driver may ask of a backend. The driver never indexes the state's arrays:
    it goes through these methods, so a backend may keep the state on a device.

    A backend holds configuration only (physics parameters, skin, threads); everything
    that changes lives in the :class:`~sessile.engine.state.EngineState` it allocates.
    Random draws stay with the driver (one RNG stream on every backend).
    """

    name: str

    def allocate(self, capacity: int = 64) -> EngineState:
        """An empty state with room for ``capacity`` rods."""

    def load(self, state: EngineState, colony, **stored) -> None:
        """Fill ``state`` from a :class:`~sessile.colony.Colony` of the backend's dimension
        with finite l_split and birth_time. ``stored``: the values of a frame that a colony
        does not carry, for an exact resume: in 2D ``theta`` (n,), ``force`` (n, 2) and
        ``torque`` (n,); in 3D ``quaternion`` (n, 4), ``force`` and ``torque`` (n, 3). The
        driver passes them by name from the frame (:meth:`snapshot`'s keys)."""

    def snapshot(self, state: EngineState, names=None, *, copy: bool = True) -> dict:
        """Host numpy arrays of the live slots, or of those in ``names``: x, u, length, v,
        omega, force, torque, l_split, id, parent, birth_time, and the orientation (2D:
        theta (n,); 3D: q (n, 4)). Vectors are (n, dim); omega and torque are (n,) in 2D
        (about z) and (n, 3) in 3D."""

    def extent(self, state: EngineState) -> tuple[float, float]:
        """(fastest tip speed |v| + |omega| l/2 [d/sqrt(d/g)], largest distance of a centre from
        the centroid [d]) of the live rods, NaN where an input is NaN, as
        :func:`sessile.engine.extent.state_extent` computes them: what the driver's blow-up check
        needs, two numbers instead of four arrays (a device backend reduces on the device)."""

    def counters(self, state: EngineState) -> dict:
        """Diagnostics: list rebuilds, row refreshes, mean neighbours per rod."""

    def rebuild(self, state: EngineState, *, sort: bool = True) -> None:
        """Rebuild the Verlet list (optionally re-sorting slots by cell for locality)."""

    def compute_forces(self, state: EngineState) -> tuple[float, float]:
        """Evaluate forces and torques without integrating; returns (max_overlap, max_rate2)."""

    def step(self, state: EngineState, dt: float, growth: float) -> StepReport:
        """One velocity-Verlet step of length dt with growth factor l -> growth * l."""

    def dividing(self, state: EngineState) -> np.ndarray:
        """Slots (ascending, int64, on the host) of the rods with l >= l_split."""

    def divide(self, state: EngineState, mothers: np.ndarray, fraction: np.ndarray,
               new_split: np.ndarray, new_ids: np.ndarray, t: float) -> np.ndarray:
        """Divide the rods in ``mothers`` (reserving capacity as needed); returns their ids."""

    def leaving(self, state: EngineState) -> np.ndarray:
        """Slots (ascending, int64, on the host) of the rods that left a channel through an open end."""

    def remove(self, state: EngineState, slots: np.ndarray) -> np.ndarray:
        """Remove the rods in ``slots`` (ascending), the others keeping their order; returns their ids."""


def cuda_unusable() -> str | None:
    """Why the CUDA backend cannot run here (None when it can: a GPU, or the simulator)."""
    try:
        from numba import cuda
    except Exception as exc:  # pragma: no cover - depends on the machine
        return f"numba.cuda cannot be imported ({exc}); install sessile[cuda] (numba-cuda)"
    try:
        usable = cuda.is_available()
    except Exception as exc:  # pragma: no cover - depends on the machine
        return f"numba.cuda cannot query the driver ({exc})"
    if not usable:
        return "numba.cuda reports no usable GPU (no CUDA driver or device; NUMBA_ENABLE_CUDASIM=1 runs the simulator)"
    return None


def real_gpu() -> bool:
    """A usable CUDA device that is not the simulator (numba.cuda is imported only when the
    simulator is off)."""
    import numba

    if numba.config.ENABLE_CUDASIM:
        return False
    return cuda_unusable() is None


_auto_logged = False


def get_backend(name: str, *, physics, skin: float, threads: int | None = None, dimensions: int = 2) -> Backend:
    """The backend called ``name`` ("cpu", "cuda" or "auto"), configured for ``physics``.

    "auto" takes CUDA when a real GPU is usable (never the simulator) and says which, once
    per process, in the log; otherwise the CPU. Asking for "cuda" where it cannot run
    raises :class:`InputError` with the reason; nothing is swapped silently.

    ``dimensions`` = 3 gives the 3D engine (:class:`~sessile.engine.cpu3d.backend.CPU3DBackend`,
    which reads ``physics.walls``, ``physics.gravity`` and ``physics.dynamics``); it runs on the
    CPU only, so "auto" takes the CPU and "cuda" is refused in one line.
    """
    global _auto_logged
    if dimensions not in (2, 3):
        raise InputError(f"run.dimensions: must be 2 or 3, got {dimensions!r}")
    if dimensions == 3:
        if name not in ("cpu", "auto", "cuda"):
            raise InputError(f"run.backend: unknown backend {name!r} (choose cpu, cuda or auto)")
        if name == "cuda":
            raise InputError("run.backend = 'cuda' with run.dimensions = 3: the 3D engine runs on the CPU only "
                             "(use run.backend = 'cpu' or 'auto')")
        from .cpu3d.backend import CPU3DBackend

        return CPU3DBackend(physics, skin=skin, threads=threads)
    if name == "auto":
        use_cuda = real_gpu()
        if not _auto_logged:
            log.info("backend 'auto': using the %s", "CUDA backend" if use_cuda else "CPU backend (no usable GPU)")
            _auto_logged = True
        name = "cuda" if use_cuda else "cpu"
    if name == "cpu":
        from .cpu.backend import CPUBackend

        return CPUBackend(physics, skin=skin, threads=threads)
    if name == "cuda":
        reason = cuda_unusable()
        if reason is not None:
            raise InputError("run.backend = 'cuda' is not available: " + reason)
        from .cuda.backend import CUDABackend

        return CUDABackend(physics, skin=skin, threads=threads)
    raise InputError(f"run.backend: unknown backend {name!r} (choose cpu, cuda or auto)")
