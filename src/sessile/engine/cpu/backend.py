"""CPU backend: numba kernels, parallel over rods, acting on a host :class:`EngineState`."""
from __future__ import annotations

import logging
import math
import threading

import numba
import numpy as np

from ...errors import InputError
from ...physics import bodies, overdamped, walls as wall_physics
from ..host import HostBackend
from ..state import EngineState
from ..warmup import NOTICE_AFTER, compile_with_notice
from . import division, kernels, neighbours

__all__ = ["CPUBackend", "PARALLEL_MIN_CELLS", "warm_up"]

log = logging.getLogger(__name__)

#: Below this many cells the serial twins of the kernels run (same results, no
#: thread-pool overhead, which dominates a step of a few hundred cells). Growing 2 -> 2048
#: cells took 0.62 s with 2048 here and 0.53 s with 1024 (512: 0.53 s, 256: 0.52 s; 2
#: threads, docs/performance.md): below 1024 the threshold no longer matters.
PARALLEL_MIN_CELLS = 1024

#: When at most this many rods have left their skin, only their list rows are
#: rebuilt (:func:`neighbours.refresh_rows`); more trigger a full rebuild. In a
#: growing colony a rebuild is nearly always triggered by one or two fast rods.
MAX_REFRESH = 64
#: ... and only in colonies of at least this many cells. Below it a refresh (~60-200 us,
#: ~7 us per rod, most of it the scans over all rods and the aged references) buys about
#: one step, while a full build lasts ~16 steps: list upkeep growing a default colony to
#: 3x10^4 cells took 1.24-1.37 s with 2048 here, 1.13 s with 4096, 0.98-1.01 s with 8192
#: and 1.17 s with 16384 (docs/performance.md), so 8192 is where refreshes start to pay.
REFRESH_MIN_CELLS = 8192

#: The "compiling kernels" line is logged when loading the kernels takes longer than this [s].
COMPILE_NOTICE_AFTER = NOTICE_AFTER

# snapshot name -> (group, field)
_SNAPSHOT = {
    "x": ("rods", "pos"), "u": ("rods", "axis"), "theta": ("rods", "theta"), "length": ("rods", "length"),
    "v": ("rods", "vel"), "omega": ("rods", "omega"), "force": ("rods", "force"), "torque": ("rods", "torque"),
    "l_split": ("lineage", "l_split"), "id": ("lineage", "ids"), "parent": ("lineage", "parent"),
    "birth_time": ("lineage", "birth_time"), "pressure": ("rods", "pressure"), "monod": ("rods", "monod"),
}


def _kernels(n: int, mode: str = "plain"):
    """(drift, forces, build) for N = n rods: ``mode`` "plain" (inertial, no walls), "walls"
    (inertial with walls) or "overdamped"; serial twins below PARALLEL_MIN_CELLS."""
    parallel = n >= PARALLEL_MIN_CELLS
    build = neighbours.build_neighbours if parallel else neighbours.build_neighbours_serial
    if mode == "overdamped":
        if parallel:
            return kernels.drift_overdamped, kernels.forces_overdamped, build
        return kernels.drift_overdamped_serial, kernels.forces_overdamped_serial, build
    if mode == "walls":
        return (kernels.drift, kernels.forces_walls, build) if parallel else \
            (kernels.drift_serial, kernels.forces_walls_serial, build)
    if parallel:
        return kernels.drift, kernels.forces, build
    return kernels.drift_serial, kernels.forces_serial, build


_warm_lock = threading.Lock()
_warm = False  # the plain kernels, list upkeep and division are loaded in this process
_warm_modes: set = set()  # and these kernel families: "walls" (with channel exits), "overdamped"


def _modes_for(dynamics: str, wall_table: np.ndarray) -> tuple:
    """The kernel families a backend with this dynamics and wall table runs besides the plain ones."""
    if dynamics == "overdamped":
        return ("overdamped",)
    return ("walls",) if wall_table.shape[0] else ()


def warm_up(modes=()) -> float:
    """Load (or, on the first run after an install, compile) the plain kernels and those of
    ``modes`` ("walls", "overdamped") once per process, on a tiny state with the engine's own
    types, so that no compilation falls inside a timed run. A run without walls in inertial
    dynamics compiles only the plain kernels (about 60 % of the set). Logs one line when that
    takes longer than :data:`COMPILE_NOTICE_AFTER` (a compilation, ~20-80 s on 2 cores; loading
    from numba's disk cache, about 1 s). Returns the seconds spent (0 when already warm)."""
    global _warm
    with _warm_lock:
        todo = [m for m in modes if m not in _warm_modes]
        if _warm and not todo:
            return 0.0
        plain = not _warm
        spent = compile_with_notice(lambda: _load_kernels(plain, todo), "kernels", COMPILE_NOTICE_AFTER, log)
        _warm = True
        _warm_modes.update(todo)
        return spent


def _load_kernels(plain: bool, modes) -> None:
    """Call each kernel of the plain set (if ``plain``) and of ``modes`` once, serial and parallel."""
    from types import SimpleNamespace

    physics = SimpleNamespace(diameter=1.0, density=1.0, stiffness=1e3, damping_normal=1.0,
                              damping_tangential=1.0, friction_cell=0.1, drag=0.1)
    backend = CPUBackend(physics, skin=0.8, threads=numba.get_num_threads(), _warm=False)
    s = backend.allocate(8)
    s.n = 4
    r = s.rods
    r.pos[:4] = [[0.0, 0.0], [0.0, 1.0], [3.0, 0.0], [0.0, 2.0]]
    r.axis[:4, 0] = 1.0
    r.length[:4] = 3.0
    r.half[:4] = 1.0
    r.mass[:4] = 1.0
    r.inertia[:4] = 1.0
    s.lineage.l_split[:4] = 4.0
    body, law, drag = backend.body, backend.law, backend.drag
    # the growth law's type, as every backend passes it (its value is read at run time)
    plaw = backend.pressure_law
    walls = (np.array([[0.0, 0.0, -3.0, 0.0, 1.0, 0.0]]), law)
    overdamped_body = (body[0], body[1], 1.0)
    friction = np.zeros((2, s.capacity))
    for size in (0, PARALLEL_MIN_CELLS):
        drift, forces, build = _kernels(size)
        if plain:
            build(s.n, r, body[0], backend.skin, s.nlist.arrays)
            forces(s.n, backend.nchunks, r, s.nlist.arrays, law, drag, backend._scratch(s), 1e-4, plaw)
            drift(s.n, backend.nchunks, 1e-4, 1.0, r, body, s.nlist.ref_ends, s.nlist.moves, (0.0, 0.0, 1.0), plaw)
        if "walls" in modes:
            _kernels(size, "walls")[1](s.n, backend.nchunks, r, s.nlist.arrays, law, walls, drag,
                                       backend._scratch(s), 1e-4, plaw)
        if "overdamped" in modes:
            drift, forces, _ = _kernels(size, "overdamped")
            forces(s.n, backend.nchunks, r, s.nlist.arrays, law, walls, 1.0, backend._scratch(s), friction, plaw)
            drift(s.n, backend.nchunks, 1e-6, 1.0, r, overdamped_body, s.nlist.arrays, s.nlist.moves,
                  (0.0, 0.0, 1.0), plaw)
    if "walls" in modes:  # channel exits
        division.leaving(s.n, r.pos, 1e300)
        backend.remove(s, np.array([3], dtype=np.int64))
    if plain:
        backend.rebuild(s)
        backend._refresh(s, 1.0, np.array([0], dtype=np.int64))
        backend.divide(s, backend.dividing(s), np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.int64), 0.0)
        backend.divide(s, np.array([0], dtype=np.int64), np.array([0.5]), np.array([4.0, 4.0]),
                       np.array([10, 11], dtype=np.int64), 0.0)


class CPUBackend(HostBackend):
    """Runs the 2D engine with the numba kernels of :mod:`sessile.engine.cpu.kernels`.

    ``threads`` sets the chunk count of the kernels (default: numba's thread count, i.e.
    all cores). The kernels split the rows into that many chunks and sum them in a fixed
    order, so results are bit-for-bit reproducible for a given chunk count. With the
    default (``threads=None``) the kernels run on the cores that other processes leave
    free (:class:`~sessile.engine.cpu.threads.ThreadGovernor`), which changes the speed
    but not the results; an explicit count always runs that many threads. The backend
    holds only configuration; everything that changes lives in the
    :class:`~sessile.engine.state.EngineState`. What the 2D and 3D backends share is in
    :class:`~sessile.engine.host.HostBackend`; this class adds the 2D state, the kernel
    families (plain, walls, overdamped) and the list's row refreshes.

    ``physics`` carries the physics parameters (:class:`~sessile.config.PhysicsConfig`'s
    fields, ``dynamics`` included: "inertial" or "overdamped") and, optionally, ``walls``
    (a :class:`~sessile.config.WallsConfig`; see
    :func:`sessile.config.engine_physics`). The walls become the primitive table of
    :func:`sessile.physics.walls.wall_table`; a channel with a ``length`` also gives the
    exit bound |x| > length/2 of :meth:`leaving`.
    """

    name = "cpu"
    dimensions = 2
    state_type = EngineState
    SNAPSHOT = _SNAPSHOT
    parallel_min_cells = PARALLEL_MIN_CELLS
    force_columns = 3  # fx, fy, torque
    locality_order = staticmethod(neighbours.locality_order)
    divide_rods = staticmethod(division.divide)

    def __init__(self, physics, *, skin: float, threads: int | None = None, _warm: bool = True):
        walls = getattr(physics, "walls", None)
        wall_table = np.ascontiguousarray(wall_physics.wall_table(walls), dtype=np.float64)
        if _warm:  # first: it must not leave its own thread count behind
            warm_up(_modes_for(getattr(physics, "dynamics", "inertial"), wall_table))
        self._configure(physics, skin, threads, adaptive=threads is None and _warm)
        self.drag = float(physics.drag)
        self.dynamics = getattr(physics, "dynamics", "inertial")
        if self.dynamics not in ("inertial", "overdamped"):
            raise InputError(f"physics.dynamics: unknown dynamics {self.dynamics!r} (choose inertial or overdamped)")
        self.wall_table = wall_table
        friction_wall = float(getattr(physics, "friction_wall", 0.0))
        self.wall_law = self.law[:4] + (friction_wall,)
        length = getattr(walls, "length", None) if walls is not None and walls.kind == "channel" else None
        #: cells whose centre has |x| beyond this leave the channel [d] (inf: no exits)
        self.exit_bound = 0.5 * float(length) if length is not None else math.inf
        if self.dynamics == "overdamped":
            zeta = getattr(physics, "friction_length", None)
            if zeta is None:
                zeta = overdamped.default_friction_per_length(self.drag, self.body[1], self.body[0])
            #: friction per unit length zeta [rho d^2 sqrt(g/d)] (docs/model.md, "Overdamped dynamics")
            self.zeta = float(zeta)
            # velocities are not state: the contact damping terms are dropped
            self.law = self.law[:2] + (0.0, 0.0) + self.law[4:]
            self.wall_law = self.law[:4] + (friction_wall,)
            self.mode = "overdamped"
        else:
            self.zeta = None
            self.mode = "walls" if self.wall_table.shape[0] else "plain"

    # ------------------------------------------------------------------ state
    def load(self, state: EngineState, colony, *, theta=None, force=None, torque=None, pressure=None,
             monod=None) -> None:
        """Fill ``state`` with ``colony`` (its l_split and birth_time must be finite).

        Without ``theta`` the angle is atan2(u) and the axis (cos, sin) of it; with the
        stored, unwrapped ``theta`` of a frame (resume) the axis is the frame's u as it
        was integrated, bit for bit. ``force`` (n, 2) and ``torque`` (n,) are the last
        evaluation's (resume); otherwise zero, as is ``pressure`` (n,) unless given (a
        frame's, with a pressure law), and ``monod`` (n,) is exactly 1 unless given (a frame's
        Monod factors, with a nutrient field). The neighbour list is not built.
        """
        diameter, density = self.body
        r, n = self._load_common(state, colony, force, pressure, monod)
        if theta is None:
            r.theta[:n] = np.arctan2(colony.u[:, 1], colony.u[:, 0])
            r.axis[:n] = np.column_stack([np.cos(r.theta[:n]), np.sin(r.theta[:n])])
        else:
            r.theta[:n] = theta
            r.axis[:n] = colony.u
        r.omega[:n] = colony.omega[:, 0]
        r.inertia[:n] = bodies.inertia_perp(colony.length, diameter, density)
        r.torque[:n] = 0.0 if torque is None else np.reshape(torque, n)

    # ------------------------------------------------------------------ list
    def _build_kernel(self, n: int):
        return _kernels(n)[2]

    def _after_build(self, state: EngineState) -> None:
        """Reset the dilation floor, and record the cell list of the reference midpoints (the
        centres now) and the stale flags, for row refreshes."""
        n, r, nl = state.n, state.rods, state.nlist
        nl.lam_floor = 1.0
        width = 0.5 * (2.0 * float(r.half[:n].max()) + self.body[0] + self.skin)
        nl.grid = neighbours.reference_grid(n, r.pos, width)
        nl.n_build = n
        nl.stale[:] = False

    def _refresh(self, s: EngineState, lam: float, flagged=None) -> bool:
        """Refresh only the rows of the rods that left their skin, when they are few."""
        nl = s.nlist
        if flagged is None:
            if s.n < REFRESH_MIN_CELLS:  # a full rebuild of a small colony is cheaper
                return False
            flagged = np.flatnonzero(nl.moves[: s.n] > 0.5 * self.skin)
            if flagged.size > MAX_REFRESH:
                return False
        ok = neighbours.refresh_rows(s.n, flagged, lam, nl.centre, nl.grid, nl.n_build, nl.stale, s.rods,
                                     self.body[0] + self.skin, nl.arrays)
        if ok:
            nl.lam_floor = lam
            nl.refreshes += 1
        return ok

    # ------------------------------------------------------------------ step
    def _friction_scratch(self, state: EngineState) -> np.ndarray:
        buf = state.extra.get("friction_buffer")
        if buf is None or buf.shape[1] < state.capacity:
            buf = np.zeros((2, state.capacity))
            state.extra["friction_buffer"] = buf
        return buf

    def _drift(self, state: EngineState, dt: float, growth: float) -> tuple:
        """Velocity Verlet's kick and drift (inertial), or forward Euler of the positions with
        v = F/zeta_t, omega = T/zeta_r (overdamped); the dilation's reference is the list's
        centre and floor."""
        s, n, nl = state, state.n, state.nlist
        drift = _kernels(n, self.mode)[0]
        reference = (nl.centre[0], nl.centre[1], nl.lam_floor)
        if self.mode == "overdamped":
            return drift(n, self.nchunks, dt, growth, s.rods, self.body + (self.zeta,), nl.arrays, nl.moves,
                         reference, self.pressure_law)
        return drift(n, self.nchunks, dt, growth, s.rods, self.body, nl.ref_ends, nl.moves, reference,
                     self.pressure_law)

    def _forces(self, state: EngineState, dt: float) -> tuple[float, float]:
        """Forces and torques of the mode's kernel; in overdamped dynamics ``max_rate2`` holds
        the bound on the relaxation *rate* (:func:`sessile.engine.cpu.kernels.forces_overdamped`)."""
        s = state
        forces = _kernels(s.n, self.mode)[1]
        plaw = self.pressure_law
        if self.mode == "plain":
            return forces(s.n, self.nchunks, s.rods, s.nlist.arrays, self.law, self.drag, self._scratch(s), dt, plaw)
        walls = (self.wall_table, self.wall_law)
        if self.mode == "walls":
            return forces(s.n, self.nchunks, s.rods, s.nlist.arrays, self.law, walls, self.drag, self._scratch(s),
                          dt, plaw)
        return forces(s.n, self.nchunks, s.rods, s.nlist.arrays, self.law, walls, self.zeta, self._scratch(s),
                      self._friction_scratch(s), plaw)

    # ------------------------------------------------------------------ exits
    def _compact(self, state: EngineState, slots: np.ndarray) -> None:
        """Compact the slots (:func:`sessile.engine.cpu.division.remove`) and rebuild the Verlet
        list without re-sorting (its cell list for row refreshes must be rebuilt too)."""
        state.n = division.remove(state.n, slots, state.rods, state.lineage)
        self.rebuild(state, sort=False)
