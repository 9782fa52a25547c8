"""What a :class:`~sessile.simulation.Simulation` hands its outputs: the :class:`Writer`
protocol, its no-op base :class:`WriterBase`, and :class:`TrajectoryOutput` (HDF5 frames).

A run calls, in this order: ``open(sim)``; for a writer that does not continue a file
(``resume`` false) ``add_lineage`` with the starting cells and ``write(sim)`` with the
starting state; then after every step ``add_exits`` (cells that left a channel's open ends),
``add_lineage`` and ``add_divisions`` (the daughters and mothers of that step's divisions),
``write(sim)`` every ``interval`` of simulated time and with the final state; at last
``close(failed)``, ``failed`` true when the run stopped on an error. Ids are int64 arrays
(K,), times float64 arrays (K,) in sqrt(d/g).

A writer that keeps frames in memory::

    class Frames(WriterBase):
        def __init__(self, interval):
            super().__init__(interval)
            self.colonies = []

        def write(self, sim):
            self.colonies.append(sim.colony())
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from .errors import InputError

if TYPE_CHECKING:  # the simulation imports this module, never the other way round
    from .simulation import Simulation

__all__ = ["Writer", "WriterBase", "TrajectoryOutput", "ORIENTATION", "ROTATIONS", "WRITER_MEMBERS", "check_writer"]

#: The stored orientation of a frame, by dimension: (name in the backend's snapshot and the
#: trajectory's extras, keyword of ``backend.load``). 2D keeps the unwrapped angle theta (N,),
#: 3D the unit quaternion q (N, 4), scalar first (docs/model.md, "3D dynamics").
ORIENTATION = {2: ("theta", "theta"), 3: ("q", "quaternion")}

#: Components of the angular velocity and the torque per cell, by dimension: omega (N, 1) in
#: 2D (about z), (N, 3) in 3D.
ROTATIONS = {2: 1, 3: 3}

#: The attributes and methods of the :class:`Writer` protocol, in the order a message lists them.
WRITER_MEMBERS = ("interval", "resume", "open", "write", "add_lineage", "add_divisions", "add_exits", "close")


@runtime_checkable
class Writer(Protocol):
    """An output of a run.

    ``interval``: simulated time between frames [sqrt(d/g)], rounded to whole steps of
    run.dt (at least one). ``resume``: true for a writer that continues a file which already
    holds the starting state (it gets neither the starting lineage nor a first frame).
    """

    interval: float
    resume: bool

    def open(self, sim: "Simulation") -> None:
        """Called once before the first step (take locks, create files)."""

    def write(self, sim: "Simulation") -> None:
        """Record the current state (``sim.colony()``, ``sim.resume_state()``, ``sim.t``)."""

    def add_lineage(self, ids: np.ndarray, parents: np.ndarray, birth_time: np.ndarray) -> None:
        """Cells born (the starting cells, then daughters): ids (K,), parent ids (K,), -1 for
        seeds, birth times (K,) [sqrt(d/g)]."""

    def add_divisions(self, ids: np.ndarray, time: np.ndarray) -> None:
        """Cells that divided: ids (K,) and division times (K,) [sqrt(d/g)]."""

    def add_exits(self, ids: np.ndarray, time: np.ndarray) -> None:
        """Cells removed through a channel's open end: ids (K,) and exit times (K,) [sqrt(d/g)]."""

    def close(self, failed: bool = False) -> None:
        """Called once at the end of a run, also after an error (``failed`` true)."""


class WriterBase:
    """A :class:`Writer` that ignores every event: subclasses override what they record
    (usually ``write``). ``interval`` [sqrt(d/g)] must be positive."""

    resume = False

    def __init__(self, interval: float = 0.25):
        if not interval > 0:
            raise InputError(f"frame interval must be positive, got {interval}")
        self.interval = float(interval)

    def open(self, sim: "Simulation") -> None:
        pass

    def write(self, sim: "Simulation") -> None:
        pass

    def add_lineage(self, ids, parents, birth_time) -> None:
        pass

    def add_divisions(self, ids, time) -> None:
        pass

    def add_exits(self, ids, time) -> None:
        pass

    def close(self, failed: bool = False) -> None:
        pass


def check_writer(writer) -> None:
    """Refuse (one :class:`InputError` line naming the writer's type and what it lacks) an
    object that does not provide the :class:`Writer` protocol."""
    if isinstance(writer, Writer):
        return
    missing = [name for name in WRITER_MEMBERS if not hasattr(writer, name)]
    raise InputError(f"writer {type(writer).__name__}: has no {', '.join(missing)} of the Writer protocol "
                     f"({', '.join(WRITER_MEMBERS)}); subclass sessile.writers.WriterBase")


class TrajectoryOutput(WriterBase):
    """Write frames to an HDF5 trajectory every ``interval`` of simulated time [sqrt(d/g)].

    The frame holds the whole dynamic state (the forces of the last evaluation, the
    unwrapped axis angle theta and the RNG state included), so a run can be resumed
    from its last frame exactly. ``resume``: continue the existing file ``path``;
    ``overwrite``: an existing file may be replaced.
    """

    def __init__(self, path, interval: float = 0.25, *, resume: bool = False, overwrite: bool = True):
        super().__init__(interval)
        self.path = path
        self.resume = resume
        self.overwrite = overwrite
        self._writer = None

    def open(self, sim: "Simulation") -> None:
        """Open the file (taking its writer lock). An existing file that is overwritten is
        replaced only once the run has committed its second frame (the first after the
        starting state), or at a clean close."""
        from .io.trajectory import TrajectoryWriter

        publish_after = 2 if not self.resume and Path(self.path).exists() else 1
        self._writer = TrajectoryWriter(self.path, config_json=sim.config.to_json(), dim=sim.dim, resume=self.resume,
                                        overwrite=self.overwrite, publish_after=publish_after)

    def add_lineage(self, ids, parents, birth_time) -> None:
        self._writer.add_lineage(ids, parents, birth_time)

    def add_divisions(self, ids, time) -> None:
        self._writer.add_divisions(ids, time)

    def add_exits(self, ids, time) -> None:
        self._writer.add_exits(ids, time)

    def write(self, sim: "Simulation") -> None:
        arrays = sim.backend.snapshot(sim.state)
        n = len(arrays["length"])
        orientation = ORIENTATION[sim.dim][0]
        # 2D: force (N, 2), torque (N, 1), theta (N,); 3D: force, torque (N, 3), q (N, 4)
        extra = {"force": arrays["force"], "torque": arrays["torque"].reshape(n, ROTATIONS[sim.dim]),
                 orientation: arrays[orientation]}
        if sim.config.growth.pressure_law != "none":  # the next step's growth reads it: resume needs it
            extra["pressure"] = arrays["pressure"]
        if sim.config.nutrient.kind != "none":  # each cell's Monod factor, read by the next steps' growth
            extra["monod"] = arrays["monod"]
        self._writer.append_frame(sim.colony(arrays), extra=extra, state=sim.resume_state())

    def close(self, failed: bool = False) -> None:
        """Close the file; ``failed``: the run stopped on an error (an overwritten file that the
        run has not replaced yet is then kept)."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.close(failed=failed)
