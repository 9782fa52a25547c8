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


#: When at most this many rods have left their skin, only their list rows are
#: rebuilt (:func:`neighbours.refresh_rows`); more trigger a full rebuild. In a
#: growing colony a rebuild is nearly always triggered by one or two fast rods.
MAX_REFRESH = 64
#: ... and only in colonies of at least this many cells.
REFRESH_MIN_CELLS = 2048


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
        self._lam_floor = 1.0      # smallest admissible dilation, raised by row refreshes
        self._moves = np.zeros(0)  # per-rod distance from the dilated reference segment
        self._stale = np.zeros(0, dtype=np.bool_)  # slots refreshed since the last full build
        self._grid = None          # cell list of the reference midpoints at the last full build
        self._n_build = 0
        self.rebuilds = 0
        self.refreshes = 0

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
        self._lam_floor = 1.0
        # cell list of the reference midpoints (the centres now), for row refreshes
        width = 0.5 * (2.0 * float(state.half[:n].max()) + self.body[0] + self.skin)
        _, start, order, nx, ny, xmin, ymin = neighbours._grid(n, state.pos, width)
        self._grid = ((float(xmin), float(ymin), float(width), float(nx), float(ny)), start, order)
        self._n_build = n
        if self._stale.shape[0] < state.capacity:
            self._stale = np.zeros(state.capacity, dtype=np.bool_)
        else:
            self._stale[:] = False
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
        if self._moves.shape[0] < s.capacity:
            self._moves = np.zeros(s.capacity)
        max_move, lam, finite = drift(n, self.nchunks, dt, growth, s.pos, s.theta, s.axis, s.vel, s.omega,
                                      s.force, s.torque, s.mass, s.inertia, s.length, s.half, s.ref_ends,
                                      self.body, self._centre, self._lam_floor, self._moves)
        rebuilt = False
        if finite and max_move > 0.5 * self.skin:
            if not self._refresh(s, lam):
                self.rebuild(s, sort=False)
                rebuilt = True
        max_overlap, max_rate2 = forces(n, self.nchunks, s.pos, s.axis, s.half, s.vel, s.omega, s.mass,
                                                s.inertia, s.nbr, s.nbr_count, self.law, self.drag,
                                                self._scratch(s), s.force, s.torque, dt)
        return StepReport(max_overlap=max_overlap, max_rate2=max_rate2, finite=finite, rebuilt=rebuilt)

    def _refresh(self, s: EngineState, lam: float) -> bool:
        """Refresh only the rows of the rods that left their skin, when they are few."""
        if s.n < REFRESH_MIN_CELLS:  # a full rebuild of a small colony is cheaper
            return False
        flagged = np.flatnonzero(self._moves[: s.n] > 0.5 * self.skin)
        if flagged.size > MAX_REFRESH:
            return False
        if self._stale.shape[0] < s.capacity:
            grown = np.zeros(s.capacity, dtype=np.bool_)
            grown[: self._stale.shape[0]] = self._stale
            self._stale = grown
        geometry, start, order = self._grid
        ok = neighbours.refresh_rows(s.n, flagged, lam, self._centre, geometry, start, order, self._n_build,
                                     self._stale, s.pos, s.axis, s.half, self.body[0], self.skin,
                                     s.nbr, s.nbr_count, s.ref_ends)
        if ok:
            self._lam_floor = lam
            self.refreshes += 1
        return ok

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
