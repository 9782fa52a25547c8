"""What the 2D and 3D CPU backends share: a host state, chunked numba kernels and their threads.

:class:`HostBackend` implements the parts of the :class:`~sessile.engine.backend.Backend`
protocol that do not depend on the dimension: the thread count and its governor, snapshots
and the blow-up extent, the Verlet-list build with its growing rows, the step's order (drift,
list upkeep, forces), division, and the channel exits. A subclass
(:class:`~sessile.engine.cpu.backend.CPUBackend`, :class:`~sessile.engine.cpu3d.backend.CPU3DBackend`)
gives the state layout and the kernels of its dimension through these hooks:

- ``state_type``, ``SNAPSHOT`` (snapshot name -> (state group, field)), ``dimensions``,
  ``parallel_min_cells`` (below it the serial twins run) and ``force_columns`` (the columns
  of each chunk's force buffer);
- ``locality_order(n, pos, width)`` and ``divide_rods(n, mothers, draws, t, body, rods,
  lineage, lists)``: the dimension's numba kernels;
- :meth:`~HostBackend._build_kernel`, :meth:`~HostBackend._drift`,
  :meth:`~HostBackend._forces`, :meth:`~HostBackend._after_build`,
  :meth:`~HostBackend._compact` and, optionally, :meth:`~HostBackend._refresh`.

The CUDA backend keeps the state on the device and has its own implementation.
"""
from __future__ import annotations

import time
from typing import ClassVar

import numba
import numpy as np

from ..errors import InputError
from ..physics import bodies
from ..physics.growth import NO_LAW
from .backend import StepReport
from .cpu import division as host_division
from .cpu.threads import ThreadGovernor
from .extent import centroid, state_extent

__all__ = ["HostBackend"]


class HostBackend:
    """The Backend protocol on a host state, for the numba kernels of one dimension.

    The kernels split the rows into ``nchunks`` chunks (the configured thread count) and sum
    them in a fixed order, so results are bit-for-bit reproducible for a chunk count, whatever
    number of threads (up to ``nchunks``) the :class:`~sessile.engine.cpu.threads.ThreadGovernor`
    runs them on. The backend holds only configuration; everything that changes lives in the
    state it allocates.
    """

    name: ClassVar[str]
    dimensions: ClassVar[int]
    state_type: ClassVar[type]
    SNAPSHOT: ClassVar[dict]
    parallel_min_cells: ClassVar[int]
    force_columns: ClassVar[int]
    locality_order: ClassVar[staticmethod]
    divide_rods: ClassVar[staticmethod]

    # ------------------------------------------------------------------ configuration
    def _configure(self, physics, skin: float, threads: int | None, *, adaptive: bool) -> None:
        """The thread count, chunk count and governor, the skin [d], ``body`` = (diameter [d],
        density [rho]) and the contact ``law`` = (diameter, stiffness, damping_normal,
        damping_tangential, friction_cell) of ``physics``, and its ``growth_law`` = (code,
        p_stall, hill_n) of :mod:`sessile.physics.growth` (none when absent): with a law the
        force buffer gets one more column, for the contact virial. Call after the kernels'
        warm-up, which runs with its own thread count."""
        # the chunk count fixes the results; a thread count left behind by an earlier
        # governor in this process must not change it
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS if threads is None else threads)
        self.nchunks = numba.get_num_threads()
        self.governor = ThreadGovernor(self.nchunks, adaptive=adaptive)
        self.skin = float(skin)
        self.body = (float(physics.diameter), float(physics.density))
        self.law = (float(physics.diameter), float(physics.stiffness), float(physics.damping_normal),
                    float(physics.damping_tangential), float(physics.friction_cell))
        code, p_stall, hill_n = getattr(physics, "growth_law", NO_LAW)
        #: the growth law (code, p_stall, hill_n) the kernels take (:mod:`sessile.physics.growth`)
        self.pressure_law = (float(code), float(p_stall), float(hill_n))
        self.force_columns = type(self).force_columns + (1 if self.pressure_law[0] else 0)

    # ------------------------------------------------------------------ state
    def allocate(self, capacity: int = 64):
        """An empty state with room for ``capacity`` rods."""
        return self.state_type.allocate(capacity)

    def _load_common(self, state, colony, force, pressure=None, monod=None) -> tuple:
        """Fill the fields that 2D and 3D load alike: the count, centres, lengths, half-lengths,
        velocities, masses, ``force`` and ``pressure`` (n,) (the last evaluation's on a resume,
        else zero), the Monod factors ``monod`` (n,) (a frame's with a nutrient field, else
        exactly 1) and the lineage. Returns (rods, n) for the orientation, spin, inertia and
        torque."""
        diameter, density = self.body
        n = colony.n
        state.reserve(max(n, 1))
        state.n = n
        r, g = state.rods, state.lineage
        r.pos[:n] = colony.x
        r.length[:n] = colony.length
        r.half[:n] = 0.5 * (colony.length - diameter)
        r.vel[:n] = colony.v
        r.mass[:n] = bodies.mass(colony.length, diameter, density)
        r.force[:n] = 0.0 if force is None else force
        r.pressure[:n] = 0.0 if pressure is None else np.reshape(pressure, n)
        r.monod[:n] = 1.0 if monod is None else np.reshape(monod, n)
        g.l_split[:n] = colony.l_split
        g.ids[:n] = colony.id
        g.parent[:n] = colony.parent
        g.birth_time[:n] = colony.birth_time
        return r, n

    def set_monod(self, state, monod) -> None:
        """Store the Monod factors ``monod`` (n,) of the live rods (the nutrient field's
        update, :mod:`sessile.engine.nutrient`); the next drifts grow each rod by its own."""
        state.rods.monod[: state.n] = monod

    def snapshot(self, state, names=None, *, copy: bool = True) -> dict:
        """Host arrays of the live slots: ``names`` from the keys of ``SNAPSHOT`` (default:
        all; see :meth:`sessile.engine.backend.Backend.snapshot`). With ``copy=False`` they may
        be views into the state, valid until the next call that changes it."""
        n = state.n
        out = {}
        for name in (names or self.SNAPSHOT):
            if name not in self.SNAPSHOT:
                raise InputError(f"snapshot: unknown {self.dimensions}D field {name!r} "
                                 f"(choose from {', '.join(self.SNAPSHOT)})")
            group, field = self.SNAPSHOT[name]
            arr = getattr(getattr(state, group), field)[:n]
            out[name] = arr.copy() if copy else arr
        return out

    def extent(self, state) -> tuple[float, float]:
        """(fastest tip speed, largest distance from the centroid) of the live rods: see
        :meth:`sessile.engine.backend.Backend.extent` (:func:`sessile.engine.extent.state_extent`
        on views)."""
        k = self.snapshot(state, ("x", "v", "omega", "length"), copy=False)
        return state_extent(k["x"], k["v"], k["omega"], k["length"])

    def counters(self, state) -> dict:
        """Full list builds and row refreshes so far (a list without refreshes, as in 3D,
        reports 0), the active thread count and how often it changed, and the mean row length."""
        nl = state.nlist
        return {"rebuilds": nl.rebuilds, "refreshes": getattr(nl, "refreshes", 0), "threads": self.governor.threads,
                "thread_changes": self.governor.changes,
                "mean_neighbours": float(nl.count[: state.n].mean()) if state.n else 0.0}

    # ------------------------------------------------------------------ list
    def _build_kernel(self, n: int):
        """The list-build kernel for ``n`` rods (the serial twin below ``parallel_min_cells``)."""
        raise NotImplementedError

    def _after_build(self, state) -> None:
        """The list's bookkeeping of the dimension after a full build (centre and count are set)."""
        raise NotImplementedError

    def _refresh(self, state, lam: float) -> bool:
        """Refresh only the rows of the rods that left their skin, when that is cheaper than a
        full build; returns whether it did. This list is only ever rebuilt in full."""
        return False

    def rebuild(self, state, *, sort: bool = True) -> None:
        """Rebuild the Verlet list in full (optionally re-sorting the slots by bin first), widening
        the rows until the longest fits, and record the centroid of the centres as the centre of
        the skin test's dilation."""
        n = state.n
        if n == 0:
            return
        r, nl = state.rods, state.nlist
        timings = state.extra.get("timings")
        t0 = time.perf_counter()
        if sort and n > 1:
            width = 2.0 * float(r.half[:n].max()) + self.body[0] + self.skin
            state.permute(self.locality_order(n, r.pos, width))
        build = self._build_kernel(n)
        while True:
            largest = build(n, r, self.body[0], self.skin, nl.arrays)
            if largest <= nl.nbr.shape[1]:
                break
            nl.grow_rows(int(largest * 1.25) + 1)
        nl.centre = tuple(float(c) for c in centroid(n, r.pos))
        self._after_build(state)
        nl.rebuilds += 1
        if timings is not None and sort:  # the scheduled re-sort with its full build
            timings["sort"] += time.perf_counter() - t0

    # ------------------------------------------------------------------ step
    def _scratch(self, state) -> np.ndarray:
        """The per-chunk force buffer (nchunks, capacity, ``force_columns``), reallocated when
        the capacity or the chunk count changed."""
        buf = state.extra.get("force_buffer")
        if buf is None or buf.shape[0] != self.nchunks or buf.shape[1] < state.capacity:
            buf = np.zeros((self.nchunks, state.capacity, self.force_columns))
            state.extra["force_buffer"] = buf
        return buf

    def _drift(self, state, dt: float, growth: float) -> tuple:
        """The drift kernel's (largest move from the dilated reference [d], dilation, finite)."""
        raise NotImplementedError

    def _forces(self, state, dt: float) -> tuple[float, float]:
        """The force kernel's (max_overlap [d], max_rate2) for a step of ``dt`` (0: no step)."""
        raise NotImplementedError

    def step(self, state, dt: float, growth: float) -> StepReport:
        """One step of length dt [sqrt(d/g)], lengths l -> growth * l: the dimension's drift,
        then list upkeep when a rod's axis moved more than skin/2 from its dilated reference
        (row refreshes where the backend has them, else a full rebuild), then the forces."""
        s = state
        if s.n >= self.parallel_min_cells:
            self.governor.tick()
        timings = s.extra.get("timings")  # {"drift", "list", "forces", "division", "sort"} [s], when profiling
        if timings is not None:
            t0 = time.perf_counter()
        max_move, lam, finite = self._drift(s, dt, growth)
        if timings is not None:
            t1 = time.perf_counter()
            timings["drift"] += t1 - t0
        rebuilt = False
        if finite and max_move > 0.5 * self.skin:
            if not self._refresh(s, lam):
                self.rebuild(s, sort=False)
                rebuilt = True
        if timings is not None:
            t2 = time.perf_counter()
            timings["list"] += t2 - t1
        max_overlap, max_rate2 = self._forces(s, dt)
        if timings is not None:
            timings["forces"] += time.perf_counter() - t2
        return StepReport(max_overlap=max_overlap, max_rate2=max_rate2, finite=finite, rebuilt=rebuilt)

    def compute_forces(self, state) -> tuple[float, float]:
        """Evaluate forces and torques for the current state (no integration); returns
        (max_overlap [d], max_rate2 [g/d]; overdamped: the rate bound [sqrt(g/d)])."""
        return self._forces(state, 0.0)

    def profile(self, state) -> dict:
        """Start accumulating the wall time [s] of drift, list upkeep (rebuilds and row
        refreshes), forces, division and the scheduled re-sorts (with their full build) in
        ``state``; returns the dict that fills up."""
        timings = {"drift": 0.0, "list": 0.0, "forces": 0.0, "division": 0.0, "sort": 0.0}
        state.extra["timings"] = timings
        return timings

    # ------------------------------------------------------------------ exits
    def leaving(self, state) -> np.ndarray:
        """Slots (ascending, int64) of the rods whose centre has left the channel through an
        open end, |x| > length/2 (none without a channel length: ``exit_bound`` = inf)."""
        return host_division.leaving(state.n, state.rods.pos, self.exit_bound)

    def _compact(self, state, slots: np.ndarray) -> None:
        """Remove the rods in ``slots`` (ascending, distinct, int64) from the state, the others
        keeping their order, set the new count and leave a valid Verlet list."""
        raise NotImplementedError

    def remove(self, state, slots: np.ndarray) -> np.ndarray:
        """Remove the rods in ``slots`` (ascending, distinct), keeping the order of the others
        (slots are compacted, :meth:`_compact`); returns their ids."""
        slots = np.ascontiguousarray(slots, dtype=np.int64)
        ids = state.lineage.ids[slots].copy()
        if slots.size == 0:
            return ids
        self._compact(state, slots)
        return ids

    # ------------------------------------------------------------------ division
    def dividing(self, state) -> np.ndarray:
        """Slots (ascending, int64) of the rods due to divide (l >= l_split)."""
        return host_division.dividing(state.n, state.rods.length, state.lineage.l_split)

    def divide(self, state, mothers, fraction, new_split, new_ids, t) -> np.ndarray:
        """Divide the rods in ``mothers`` (slots, ascending) with the driver's draws: split
        fractions (k,), the daughters' division lengths (2k,) [d] and ids (2k,), at time t
        [sqrt(d/g)] (the dimension's ``divide_rods`` kernel), reserving capacity first;
        rebuilds the Verlet list when a row overflowed. Returns the mothers' ids."""
        s = state
        k = len(mothers)
        mother_ids = s.lineage.ids[mothers].copy()
        if k == 0:
            return mother_ids
        timings = s.extra.get("timings")
        t0 = time.perf_counter()
        s.reserve(s.n + k)
        draws = (np.asarray(fraction, dtype=np.float64), np.asarray(new_split, dtype=np.float64),
                 np.asarray(new_ids, dtype=np.int64))
        n_new, list_ok = self.divide_rods(s.n, np.asarray(mothers, dtype=np.int64), draws, float(t), self.body,
                                          s.rods, s.lineage, s.nlist.arrays)
        s.n = n_new
        if timings is not None:
            t1 = time.perf_counter()
            timings["division"] += t1 - t0
        if not list_ok:
            self.rebuild(s, sort=False)
            if timings is not None:
                timings["list"] += time.perf_counter() - t1
        return mother_ids
