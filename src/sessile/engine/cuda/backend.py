"""CUDA backend: the engine state on the GPU, numba-cuda kernels (docs/gpu.md).

The :class:`~sessile.engine.state.EngineState` it allocates holds device arrays: the
:class:`~sessile.engine.state.Rods`, :class:`~sessile.engine.state.Lineage` and the
:class:`~sessile.engine.state.NeighbourList` (``nbr``, ``count``, ``ref_ends``,
``moves``; ``centre`` is a (2,) device array) stay on the device between steps and
frames. Back to the host come only snapshots, the slots of ``dividing()``, the step
report (a few scalars per step) and the list's largest row at a build.

Determinism: no result depends on thread timing or on the launch geometry (forces are
summed per rod in row order, no float atomics; maxima are exact in any order; the cell
list is sorted within bins), so a run with a fixed seed is reproducible bit for bit on a
device, and resume is exact.
"""
from __future__ import annotations

import logging
import threading
import time

import numpy as np
from numba import cuda

from ...errors import InputError
from ...physics.growth import NO_LAW
from ..backend import StepReport
from ..state import LINEAGE_ARRAYS, ROD_ARRAYS, EngineState, Lineage, NeighbourList, Rods
from ..warmup import NOTICE_AFTER, compile_with_notice
from . import division, kernels, neighbours
from .device import MAX_BLOCKS, SIMULATOR, launch
from .reduce import exclusive_scan, sum_columns

__all__ = ["CUDABackend", "warm_up"]

log = logging.getLogger(__name__)

#: The "compiling CUDA kernels" line is logged when loading the kernels takes longer than this [s].
COMPILE_NOTICE_AFTER = NOTICE_AFTER

# snapshot name -> (group, field)
_SNAPSHOT = {
    "x": ("rods", "pos"), "u": ("rods", "axis"), "theta": ("rods", "theta"), "length": ("rods", "length"),
    "v": ("rods", "vel"), "omega": ("rods", "omega"), "force": ("rods", "force"), "torque": ("rods", "torque"),
    "l_split": ("lineage", "l_split"), "id": ("lineage", "ids"), "parent": ("lineage", "parent"),
    "birth_time": ("lineage", "birth_time"), "pressure": ("rods", "pressure"), "monod": ("rods", "monod"),
}


def _zeros(shape, dtype):
    return cuda.to_device(np.zeros(shape, dtype=dtype))


def _grown(arr, capacity: int, live: int):
    """A device array of ``capacity`` slots holding the first ``live`` slots of ``arr``."""
    out = cuda.device_array((capacity,) + arr.shape[1:], dtype=arr.dtype)
    neighbours.copy_prefix(arr, live, out)
    return out


_warm_lock = threading.Lock()
_warm = False


def warm_up(*, force: bool = False) -> float:
    """Compile (or load from numba's disk cache) every kernel once per process on a tiny
    state, so that no compilation falls inside a timed run; logs one line when that takes
    longer than :data:`COMPILE_NOTICE_AFTER`. Nothing to compile under the simulator, where
    it runs only with ``force`` (the tests). Returns the seconds spent (0 when already warm)."""
    global _warm
    with _warm_lock:
        if _warm or (SIMULATOR and not force):
            return 0.0
        spent = compile_with_notice(_load_kernels, "CUDA kernels", COMPILE_NOTICE_AFTER, log)
        _warm = True
        return spent


def _load_kernels() -> None:
    """Call every kernel once on a tiny state."""
    from types import SimpleNamespace

    from ...colony import Colony

    physics = SimpleNamespace(diameter=1.0, density=1.0, stiffness=1e3, damping_normal=1.0,
                              damping_tangential=1.0, friction_cell=0.1, drag=0.1)
    backend = CUDABackend(physics, skin=0.8, _warm=False)
    s = backend.allocate(4)
    x = np.array([[0.0, 0.0], [0.0, 1.0], [3.0, 0.0], [0.0, 2.0]])
    u = np.tile([1.0, 0.0], (4, 1))
    backend.load(s, Colony(x=x, u=u, length=np.full(4, 3.0), l_split=np.array([2.0, 4.0, 4.0, 4.0]),
                           birth_time=np.zeros(4)))
    backend.rebuild(s)
    backend.compute_forces(s)
    backend.step(s, 1e-4, 1.0)
    backend.rebuild(s, sort=False)
    mothers = backend.dividing(s)
    backend.divide(s, mothers, np.full(mothers.size, 0.5), np.full(2 * mothers.size, 4.0),
                   np.arange(10, 10 + 2 * mothers.size, dtype=np.int64), 0.0)
    backend.snapshot(s)
    backend.extent(s)
    backend.counters(s)
    cuda.synchronize()


class CUDABackend:
    """Runs the 2D engine on one CUDA device with the kernels of :mod:`sessile.engine.cuda`.

    Same physics, list rule and division as :class:`~sessile.engine.cpu.backend.CPUBackend`
    (one copy of the model in :mod:`sessile.physics`). Differences: every list upkeep is a
    full rebuild on the device (no row refreshes: a rebuild is a few parallel passes over
    the rods, while a refresh of a few rows would run as a handful of threads), and each
    contact pair is evaluated once per rod (a full list summed per rod, for a fixed
    summation order). The backend holds configuration only; ``threads`` is a CPU setting
    and must be unset. It runs the inertial model without walls and refuses anything else
    (overdamped dynamics, walls) with one :class:`~sessile.errors.InputError` line.
    """

    name = "cuda"

    def __init__(self, physics, *, skin: float, threads: int | None = None, _warm: bool = True):
        if threads is not None:
            raise InputError(f"run.threads = {threads!r}: the CUDA backend runs no CPU threads; leave run.threads "
                             "unset with run.backend = 'cuda'")
        dynamics = getattr(physics, "dynamics", "inertial")
        if dynamics != "inertial":
            raise InputError(f"physics.dynamics = {dynamics!r}: the CUDA backend runs the inertial model only; "
                             "use run.backend = 'cpu'")
        walls = getattr(getattr(physics, "walls", None), "kind", "none")
        if walls != "none":
            raise InputError(f"walls.kind = {walls!r}: the CUDA backend has no walls; use run.backend = 'cpu'")
        self.skin = float(skin)
        self.body = (float(physics.diameter), float(physics.density))
        self.law = (float(physics.diameter), float(physics.stiffness), float(physics.damping_normal),
                    float(physics.damping_tangential), float(physics.friction_cell))
        self.drag = float(physics.drag)
        code, p_stall, hill_n = getattr(physics, "growth_law", NO_LAW)
        #: the growth law (code, p_stall, hill_n) the kernels take (:mod:`sessile.physics.growth`)
        self.pressure_law = (float(code), float(p_stall), float(hill_n))
        if _warm:
            warm_up()

    # ------------------------------------------------------------------ state
    def allocate(self, capacity: int = 64) -> EngineState:
        """An empty state with room for ``capacity`` rods, on the device."""
        capacity = max(int(capacity), 1)
        rods = Rods(**{k: _zeros((capacity,) + shape, dtype) for k, (shape, dtype) in ROD_ARRAYS.items()})
        lineage = Lineage(**{k: _zeros((capacity,) + shape, dtype) for k, (shape, dtype) in LINEAGE_ARRAYS.items()})
        nlist = NeighbourList(nbr=_zeros((capacity, 32), np.int32), count=_zeros(capacity, np.int32),
                              ref_ends=_zeros((capacity, 5), np.float64), moves=_zeros(capacity, np.float64),
                              stale=_zeros(capacity, np.bool_))
        nlist.centre = _zeros(2, np.float64)
        state = EngineState(n=0, rods=rods, lineage=lineage, nlist=nlist)
        self._scratch(state)
        return state

    def _scratch(self, state: EngineState) -> dict:
        """Per-slot and per-block work arrays in ``state.extra``, sized for the capacity."""
        x = state.extra
        cap = state.capacity
        if x.get("capacity") != cap:
            x["capacity"] = cap
            x["partial"] = cuda.device_array((cap, 2), dtype=np.float64)      # drift: |x-c|^2, |m-c|^2
            x["blocks"] = cuda.device_array((min(launch(cap)[0], MAX_BLOCKS), 2), dtype=np.float64)
            x["sums"] = cuda.device_array((1, 2), dtype=np.float64)
            x["slots"] = cuda.device_array(cap, dtype=np.int64)               # dividing() output
            x["dau"] = cuda.to_device(np.full(cap, -1, dtype=np.int64))       # mother -> daughter slot
            x.setdefault("stats", _zeros(4, np.float64))                      # step report
            x.setdefault("istats", _zeros(1, np.int64))
        nl = state.nlist
        spare = x.get("spare")
        if spare is None or spare[0].shape != nl.nbr.shape:
            x["spare"] = (cuda.device_array(nl.nbr.shape, dtype=np.int32),
                          cuda.device_array(nl.count.shape, dtype=np.int32))
        return x

    def _reserve(self, state: EngineState, needed: int) -> None:
        """Room for ``needed`` slots, doubling the capacity on the device as often as required."""
        cap = state.capacity
        if needed <= cap:
            return
        while cap < needed:
            cap *= 2
        n = state.n
        state.rods = Rods(*(_grown(a, cap, n) for a in state.rods))
        state.lineage = Lineage(*(_grown(a, cap, n) for a in state.lineage))
        nl = state.nlist
        for name in ("nbr", "count", "ref_ends", "moves", "stale"):
            setattr(nl, name, _grown(getattr(nl, name), cap, n))
        self._scratch(state)

    def load(self, state: EngineState, colony, *, theta=None, force=None, torque=None, pressure=None,
             monod=None) -> None:
        """Fill ``state`` with ``colony`` (finite l_split and birth_time), as the CPU backend does:
        theta = atan2(u) and u = (cos, sin) theta, or the stored theta and u of a frame
        (resume); ``force`` (n, 2), ``torque`` (n,) the last evaluation's, else zero. half,
        mass and inertia are derived on the device. The list is not built."""
        n = colony.n
        self._reserve(state, max(n, 1))
        state.n = n
        if n == 0:
            return
        if theta is None:
            th = np.arctan2(colony.u[:, 1], colony.u[:, 0])
            u = np.column_stack([np.cos(th), np.sin(th)])
        else:
            th = np.asarray(theta, dtype=np.float64)
            u = colony.u
        host = {
            ("rods", "pos"): colony.x, ("rods", "theta"): th, ("rods", "axis"): u,
            ("rods", "length"): colony.length, ("rods", "vel"): colony.v, ("rods", "omega"): colony.omega[:, 0],
            ("rods", "force"): np.zeros((n, 2)) if force is None else force,
            ("rods", "torque"): np.zeros(n) if torque is None else np.reshape(torque, n),
            ("rods", "pressure"): np.zeros(n) if pressure is None else np.reshape(pressure, n),
            # exactly 1 without a nutrient field (growth is then the pressure law's alone)
            ("rods", "monod"): np.ones(n) if monod is None else np.reshape(monod, n),
            ("lineage", "l_split"): colony.l_split, ("lineage", "ids"): colony.id,
            ("lineage", "parent"): colony.parent, ("lineage", "birth_time"): colony.birth_time,
        }
        for (group, field), values in host.items():
            arr = getattr(getattr(state, group), field)
            arr[:n].copy_to_device(np.ascontiguousarray(values, dtype=arr.dtype))
        kernels.derive[launch(n)](state.rods, self.body, n)

    def set_monod(self, state: EngineState, monod) -> None:
        """Copy the Monod factors ``monod`` (n,) of the live rods to the device (the nutrient
        field is advanced on the host, :mod:`sessile.engine.nutrient`: 8 bytes per cell each
        update, after a snapshot of x, u and l, 40 bytes per cell)."""
        n = state.n
        if n:
            state.rods.monod[:n].copy_to_device(np.ascontiguousarray(monod, dtype=np.float64))

    def snapshot(self, state: EngineState, names=None, *, copy: bool = True) -> dict:
        """Host copies of the live slots: ``names`` from x, u, theta, length, v, omega (n,),
        force, torque, l_split, id, parent, birth_time (default: all). Always fresh copies
        (``copy`` is accepted for the protocol)."""
        n = state.n
        out = {}
        for name in (names or _SNAPSHOT):
            group, field = _SNAPSHOT[name]
            arr = getattr(getattr(state, group), field)
            out[name] = arr[:n].copy_to_host() if n else np.zeros((0,) + arr.shape[1:], dtype=arr.dtype)
        return out

    def extent(self, state: EngineState) -> tuple[float, float]:
        """(fastest tip speed, largest distance from the centroid) of the live rods, reduced on
        the device (:func:`sessile.engine.cuda.kernels.extent`; 32 B back instead of the four
        arrays x, v, omega, length): see :meth:`sessile.engine.backend.Backend.extent`. The
        centroid's sums run in the fixed tree order of :func:`sum_columns`, not the CPU's
        sequential order, so the values agree with the CPU's to round-off."""
        n = state.n
        if n == 0:
            return 0.0, 0.0
        x = self._scratch(state)
        out = x.setdefault("extent", _zeros(4, np.float64))
        kernels.reset_stats[1, 1](out)
        sum_columns(state.rods.pos, n, x["sums"], x["blocks"])
        kernels.extent[launch(n)](state.rods, x["sums"], n, out)
        tip, dist, tip_nan, dist_nan = out.copy_to_host()
        return (float("nan") if tip_nan > 0.0 else float(tip)), (float("nan") if dist_nan > 0.0 else float(dist))

    def counters(self, state: EngineState) -> dict:
        """Full list builds so far, row refreshes (always 0: every upkeep is a full build) and
        the mean row length."""
        nl = state.nlist
        mean = float(nl.count[: state.n].copy_to_host().mean()) if state.n else 0.0
        return {"rebuilds": nl.rebuilds, "refreshes": nl.refreshes, "mean_neighbours": mean}

    # ------------------------------------------------------------------ list
    def _permute(self, state: EngineState, order) -> None:
        """Slot k takes the rod of slot ``order[k]``, for the ``state.n`` live slots (a
        permutation, or the survivors of a removal); the list must be rebuilt."""
        n = state.n
        state.rods = Rods(*(neighbours.gather(a, order, n) for a in state.rods))
        state.lineage = Lineage(*(neighbours.gather(a, order, n) for a in state.lineage))

    def rebuild(self, state: EngineState, *, sort: bool = True) -> None:
        """Rebuild the Verlet list in full on the device (optionally re-sorting the slots by
        bin first, the CPU backend's order)."""
        n = state.n
        if n == 0:
            return
        timings = state.extra.get("timings")
        t0 = time.perf_counter()
        box = neighbours.bounds(state.rods, n)
        diameter = self.body[0]
        if sort and n > 1:
            width = 2.0 * box[4] + diameter + self.skin
            order = neighbours.cell_list(state.rods, n, width, box)[2]
            self._permute(state, order)
        cutoff = diameter + self.skin
        cell, start, order, nx, ny = neighbours.cell_list(state.rods, n, 0.5 * (2.0 * box[4] + cutoff), box)
        nl = state.nlist
        while True:
            largest = neighbours.build(state.rods, n, cutoff, (cell, start, order), nx, ny, nl.arrays)
            if largest <= nl.nbr.shape[1]:
                break
            nl.nbr = cuda.device_array((nl.nbr.shape[0], int(largest * 1.25) + 1), dtype=np.int32)
        x = self._scratch(state)
        sum_columns(state.rods.pos, n, x["sums"], x["blocks"])
        neighbours.set_centre[1, 1](x["sums"], n, nl.centre)
        nl.lam_floor = 1.0
        nl.n_build = n
        nl.rebuilds += 1
        if timings is not None and sort:  # the scheduled re-sort with its full build
            cuda.synchronize()
            timings["sort"] += time.perf_counter() - t0

    # ------------------------------------------------------------------ step
    def step(self, state: EngineState, dt: float, growth: float) -> StepReport:
        """One velocity-Verlet step of length dt [sqrt(d/g)], lengths l -> growth * l."""
        s = state
        n = s.n
        nl = s.nlist
        x = self._scratch(s)
        stats = x["stats"]
        grid = launch(n)
        timings = s.extra.get("timings")
        t0 = time.perf_counter()
        kernels.reset_stats[1, 1](stats)
        kernels.drift[grid](s.rods, nl.ref_ends, self.body, nl.centre, float(dt), float(growth), n, x["partial"],
                            stats, self.pressure_law)
        sum_columns(x["partial"], n, x["sums"], x["blocks"])
        kernels.moves[grid](s.rods, nl.ref_ends, nl.centre, float(nl.lam_floor), x["sums"], n, nl.moves, stats)
        report = stats.copy_to_host()
        finite = not report[3] > 0.0
        if timings is not None:
            t1 = time.perf_counter()
            timings["drift"] += t1 - t0
        rebuilt = False
        if finite and report[0] > 0.5 * self.skin:
            self.rebuild(s, sort=False)
            rebuilt = True
        if timings is not None:
            cuda.synchronize()
            t2 = time.perf_counter()
            timings["list"] += t2 - t1
        kernels.forces[grid](s.rods, nl.arrays, self.law, self.drag, n, stats, self.pressure_law)
        kernels.kick[grid](s.rods, float(dt), n)
        report = stats.copy_to_host()
        if timings is not None:
            timings["forces"] += time.perf_counter() - t2
        return StepReport(max_overlap=float(report[1]), max_rate2=float(report[2]), finite=finite,
                          rebuilt=rebuilt)

    def compute_forces(self, state: EngineState) -> tuple[float, float]:
        """Evaluate forces and torques for the current state (no integration); returns
        (max_overlap [d], max_rate2 [g/d])."""
        s = state
        if s.n == 0:
            return 0.0, 0.0
        stats = self._scratch(s)["stats"]
        kernels.reset_stats[1, 1](stats)
        kernels.forces[launch(s.n)](s.rods, s.nlist.arrays, self.law, self.drag, s.n, stats, self.pressure_law)
        report = stats.copy_to_host()
        return float(report[1]), float(report[2])

    # ------------------------------------------------------------------ removal
    def leaving(self, state: EngineState) -> np.ndarray:
        """Slots of the rods that left a channel: none (the CUDA backend runs without walls)."""
        return np.zeros(0, dtype=np.int64)

    def remove(self, state: EngineState, slots: np.ndarray) -> np.ndarray:
        """Remove the rods in ``slots`` (ascending, distinct) on the device, the survivors
        keeping their order (compacted by a scan and a gather), and rebuild the list without
        re-sorting, as the CPU backend does; returns their ids (host)."""
        s = state
        slots = np.ascontiguousarray(slots, dtype=np.int64)
        k = slots.size
        if k == 0:
            return np.zeros(0, dtype=np.int64)
        n = s.n
        d_slots = cuda.to_device(slots)
        d_ids = cuda.device_array(k, dtype=np.int64)
        division.take[launch(k)](s.lineage.ids, d_slots, d_ids)
        keep = cuda.to_device(np.ones(n, dtype=np.int64))
        division.drop[launch(k)](d_slots, keep)
        rank = cuda.device_array(n, dtype=np.int64)
        exclusive_scan(keep, n, rank)
        order = cuda.device_array(n, dtype=np.int64)
        division.survivors[launch(n)](keep, rank, n, order)
        s.n = n - k
        self._permute(s, order)
        self.rebuild(s, sort=False)
        return d_ids.copy_to_host()

    # ------------------------------------------------------------------ division
    def dividing(self, state: EngineState) -> np.ndarray:
        """Slots (ascending, int64, on the host) of the rods due to divide (l >= l_split)."""
        n = state.n
        if n == 0:
            return np.zeros(0, dtype=np.int64)
        x = self._scratch(state)
        istats = x["istats"]
        kernels.reset_stats[1, 1](istats)
        division.flag_dividing[launch(n)](state.rods.length, state.lineage.l_split, n, x["slots"], istats)
        k = int(istats.copy_to_host()[0])
        if k == 0:
            return np.zeros(0, dtype=np.int64)
        return np.sort(x["slots"][:k].copy_to_host()).astype(np.int64)

    def divide(self, state, mothers, fraction, new_split, new_ids, t) -> np.ndarray:
        """Divide the rods in ``mothers`` (ascending slots, on the host) on the device, rows
        included (:mod:`sessile.engine.cuda.division`); returns the mothers' ids (host)."""
        s = state
        mothers = np.ascontiguousarray(mothers, dtype=np.int64)
        k = mothers.size
        if k == 0:
            return np.zeros(0, dtype=np.int64)
        timings = s.extra.get("timings")
        t0 = time.perf_counter()
        n = s.n
        self._reserve(s, n + k)
        x = self._scratch(s)
        d_mothers = cuda.to_device(mothers)
        draws = (cuda.to_device(np.ascontiguousarray(fraction, dtype=np.float64)),
                 cuda.to_device(np.ascontiguousarray(new_split, dtype=np.float64)),
                 cuda.to_device(np.ascontiguousarray(new_ids, dtype=np.int64)))
        grid = launch(k)
        d_ids = cuda.device_array(k, dtype=np.int64)
        division.take[grid](s.lineage.ids, d_mothers, d_ids)
        nl = s.nlist
        spare_nbr, spare_count = x["spare"]
        istats = x["istats"]
        kernels.reset_stats[1, 1](istats)
        division.mark[grid](d_mothers, n, x["dau"], 1)
        division.inherit_rows[launch(n + k)]((nl.nbr, nl.count), d_mothers, x["dau"], n, (spare_nbr, spare_count),
                                             istats)
        division.mark[grid](d_mothers, n, x["dau"], 0)
        division.divide[grid](d_mothers, draws, n, float(t), self.body, s.rods, s.lineage, nl.ref_ends)
        x["spare"] = (nl.nbr, nl.count)
        nl.nbr, nl.count = spare_nbr, spare_count
        s.n = n + k
        overflow = int(istats.copy_to_host()[0]) > 0
        mother_ids = d_ids.copy_to_host()
        if timings is not None:
            t1 = time.perf_counter()
            timings["division"] += t1 - t0
        if overflow:
            self.rebuild(s, sort=False)
            if timings is not None:
                timings["list"] += time.perf_counter() - t1
        return mother_ids

    def profile(self, state: EngineState) -> dict:
        """Start accumulating the wall time [s] of drift, list upkeep, forces, division and the
        scheduled re-sorts in ``state`` (the device is synchronised at each phase's end, which
        slows the run slightly); returns the dict that fills up."""
        timings = {"drift": 0.0, "list": 0.0, "forces": 0.0, "division": 0.0, "sort": 0.0}
        state.extra["timings"] = timings
        return timings
