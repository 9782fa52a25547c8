"""CPU backend: numba kernels, parallel over rods."""
from __future__ import annotations

import numba
import numpy as np

from ..backend import StepReport
from ..state import EngineState
from . import kernels, neighbours

__all__ = ["CPUBackend", "PARALLEL_MIN_CELLS"]

#: Below this many cells the serial twins of the kernels run (same results, no
#: thread-pool overhead, which dominates a step of a few hundred cells).
PARALLEL_MIN_CELLS = 2048


def _kernels(n: int):
    if n >= PARALLEL_MIN_CELLS:
        return kernels.drift, kernels.forces, neighbours.build_neighbours
    return kernels.drift_serial, kernels.forces_serial, neighbours.build_neighbours_serial


class CPUBackend:
    """Runs the 2D engine with the numba kernels of :mod:`sessile.engine.cpu.kernels`.

    ``threads`` sets numba's thread count (default: numba's, i.e. all cores). The
    force kernel splits rows into one chunk per thread; results are bit-for-bit
    reproducible for a fixed thread count.
    """

    name = "cpu"

    def __init__(self, physics, *, skin: float, threads: int | None = None):
        if threads is not None:
            numba.set_num_threads(threads)
        self.nchunks = numba.get_num_threads()
        self.skin = float(skin)
        self.body = (float(physics.diameter), float(physics.density))
        self.law = (float(physics.diameter), float(physics.stiffness), float(physics.damping_normal),
                    float(physics.damping_tangential), float(physics.friction_cell))
        self.drag = float(physics.drag)
        self._buffer = np.zeros((self.nchunks, 0, 3))
        self._centre = (0.0, 0.0)  # centre of the dilation in the skin test (centroid at the last build)
        self.rebuilds = 0

    # ------------------------------------------------------------------ list
    def rebuild(self, state: EngineState, *, sort: bool = True) -> None:
        n = state.n
        if n == 0:
            return
        if sort and n > 1:
            width = 2.0 * float(state.half[:n].max()) + self.body[0] + self.skin
            order = neighbours.locality_order(n, state.pos, width)
            state.permute(order)
        build = _kernels(n)[2]
        while True:
            largest = build(n, state.pos, state.axis, state.half, self.body[0], self.skin,
                                               state.nbr, state.nbr_count, state.ref_ends)
            if largest <= state.nbr.shape[1]:
                break
            state.grow_neighbour_rows(int(largest * 1.25) + 1)
        centre = state.pos[:n].mean(axis=0)
        self._centre = (float(centre[0]), float(centre[1]))
        self.rebuilds += 1

    # ------------------------------------------------------------------ step
    def _scratch(self, state: EngineState) -> np.ndarray:
        if self._buffer.shape[1] < state.capacity:
            self._buffer = np.zeros((self.nchunks, state.capacity, 3))
        return self._buffer

    def step(self, state: EngineState, dt: float, growth: float) -> StepReport:
        s = state
        n = s.n
        drift, forces, _ = _kernels(n)
        max_move, finite = drift(n, self.nchunks, dt, growth, s.pos, s.theta, s.axis, s.vel, s.omega,
                                         s.force, s.torque, s.mass, s.inertia, s.length, s.half, s.ref_ends,
                                         self.body, self._centre)
        rebuilt = False
        if finite and max_move > 0.5 * self.skin:
            self.rebuild(s, sort=False)
            rebuilt = True
        max_overlap, max_rate2 = forces(n, self.nchunks, s.pos, s.axis, s.half, s.vel, s.omega, s.mass,
                                                s.inertia, s.nbr, s.nbr_count, self.law, self.drag,
                                                self._scratch(s), s.force, s.torque, dt)
        return StepReport(max_overlap=max_overlap, max_rate2=max_rate2, finite=finite, rebuilt=rebuilt)

    def compute_forces(self, state: EngineState) -> tuple[float, float]:
        """Evaluate forces and torques for the current state (no integration)."""
        s = state
        return _kernels(s.n)[1](s.n, self.nchunks, s.pos, s.axis, s.half, s.vel, s.omega, s.mass, s.inertia,
                              s.nbr, s.nbr_count, self.law, self.drag, self._scratch(s), s.force, s.torque, 0.0)

    # ------------------------------------------------------------------ division
    def divide(self, state, mothers, fraction, new_split, new_ids, t) -> None:
        s = state
        n_new, list_ok = neighbours.divide(
            s.n, mothers, fraction, new_split, new_ids, float(t), self.body,
            s.pos, s.theta, s.axis, s.length, s.half, s.vel, s.omega, s.force, s.torque, s.mass, s.inertia,
            s.l_split, s.ids, s.parent, s.birth_time, s.ref_ends, s.nbr, s.nbr_count)
        s.n = n_new
        if not list_ok:
            self.rebuild(s, sort=False)
