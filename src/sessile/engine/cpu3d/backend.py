"""CPU backend of the 3D engine: the Backend protocol on a host :class:`EngineState3`.

The methods are those of :class:`sessile.engine.backend.Backend` with the same
meaning as in 2D; what differs is the state (positions and velocities in R^3, unit
quaternions, space-frame angular velocities and torques, both moments of inertia)
and the external field: gravity g along -z and a table of wall primitives (planes,
cylinder insides and a soft pad: the substrate, a top or a pad, a channel's side walls, a well). Channel exits
(:meth:`CPU3DBackend.leaving`, :meth:`CPU3DBackend.remove`) are those of 2D, with the
Verlet list compacted rather than rebuilt.
"""
from __future__ import annotations

import logging
import math
import threading

import numba
import numpy as np

from ...errors import InputError
from ...physics import bodies, rigid
from ...physics.contact3d import WALL_CYLINDER_INSIDE, WALL_PAD, WALL_PLANE
from ...physics.walls import pad_stiffness
from ..host import HostBackend
from ..state3d import EngineState3
from ..warmup import NOTICE_AFTER, compile_with_notice
from . import division, kernels, neighbours

log = logging.getLogger(__name__)

__all__ = ["CPU3DBackend", "substrate_walls", "channel_walls", "well_walls", "pad_wall", "walls_from_config",
           "exit_bound_from_config", "PARALLEL_MIN_CELLS", "warm_up"]

#: The "compiling 3D kernels" line is logged when loading the kernels takes longer than this [s].
COMPILE_NOTICE_AFTER = NOTICE_AFTER

#: Below this many cells the serial twins of the kernels run (same results).
PARALLEL_MIN_CELLS = 2048

# snapshot name -> (group, field)
_SNAPSHOT = {
    "x": ("rods", "pos"), "u": ("rods", "axis"), "q": ("rods", "quat"), "length": ("rods", "length"),
    "v": ("rods", "vel"), "omega": ("rods", "omega"), "force": ("rods", "force"), "torque": ("rods", "torque"),
    "l_split": ("lineage", "l_split"), "id": ("lineage", "ids"), "parent": ("lineage", "parent"),
    "birth_time": ("lineage", "birth_time"), "pressure": ("rods", "pressure"), "monod": ("rods", "monod"),
}


def substrate_walls(top: float | None = None) -> np.ndarray:
    """The wall table of a substrate: the plane z = 0 with normal +e_z, and with ``top``
    = h a confining plane z = h with normal -e_z. Returns (nwalls, 7) rows ``(kind, px,
    py, pz, nx, ny, nz)`` (:func:`sessile.physics.contact3d.sphere_wall_force`)."""
    rows = [(WALL_PLANE, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)]
    if top is not None:
        top = float(top)
        if not (math.isfinite(top) and top > 1.0):
            raise InputError(f"walls.top: the top surface must lie above one cell diameter (> 1 d), got {top!r}")
        rows.append((WALL_PLANE, 0.0, 0.0, top, 0.0, 0.0, -1.0))
    return np.array(rows, dtype=np.float64)


def channel_walls(width: float, top: float | None = None) -> np.ndarray:
    """The wall table of a 3D channel of width w along x, centred on the origin (Volfson's
    geometry on a substrate): the substrate (and optional top) of :func:`substrate_walls`,
    then the side walls y = -w/2 (normal +e_y) and y = +w/2 (normal -e_y). Its open ends
    are not walls: cells leaving them are removed by the driver (``walls.length``).
    Returns (nwalls, 7) rows [d]."""
    width = float(width)
    if not (math.isfinite(width) and width > 0.0):
        raise InputError(f"walls.width: the channel width must be a positive number of diameters, got {width!r}")
    half = 0.5 * width
    sides = [(WALL_PLANE, 0.0, -half, 0.0, 0.0, 1.0, 0.0), (WALL_PLANE, 0.0, half, 0.0, 0.0, -1.0, 0.0)]
    return np.vstack([substrate_walls(top), np.array(sides, dtype=np.float64)])


def well_walls(radius: float, top: float | None = None) -> np.ndarray:
    """The wall table of a 3D well of radius R centred on the origin: the substrate (and
    optional top) of :func:`substrate_walls`, then the inside of the vertical cylinder
    through the origin, the row ``(WALL_CYLINDER_INSIDE, 0, 0, 0, 0, 0, R)``
    (:mod:`sessile.physics.contact3d`). Returns (nwalls, 7) rows [d]."""
    radius = float(radius)
    if not (math.isfinite(radius) and radius > 0.0):
        raise InputError(f"walls.radius: the well radius must be a positive number of diameters, got {radius!r}")
    cylinder = np.array([(WALL_CYLINDER_INSIDE, 0.0, 0.0, 0.0, 0.0, 0.0, radius)], dtype=np.float64)
    return np.vstack([substrate_walls(top), cylinder])


def pad_wall(height: float, stiffness: float, friction: float) -> np.ndarray:
    """The wall row (1, 7) of a soft pad whose lower surface is the plane z = ``height`` h [d]
    (> 0), pressing down with the Hertz stiffness ``stiffness`` k_pad [rho d^3 g / d^(3/2)] (> 0;
    :func:`sessile.physics.walls.pad_stiffness`) and the Coulomb coefficient ``friction``
    mu_pad (>= 0): ``(WALL_PAD, h, k_pad, mu_pad, 0, 0, 0)`` (:mod:`sessile.physics.contact3d`)."""
    height, stiffness, friction = float(height), float(stiffness), float(friction)
    if not (math.isfinite(height) and height > 0.0):
        raise InputError(f"walls.pad_height: the pad must lie above the substrate (> 0 d), got {height!r}")
    if not (math.isfinite(stiffness) and stiffness > 0.0):
        raise InputError(f"walls.pad_modulus: the pad's stiffness must be a positive number, got {stiffness!r}")
    if not (math.isfinite(friction) and friction >= 0.0):
        raise InputError(f"walls.pad_friction: must be a number >= 0, got {friction!r}")
    return np.array([(WALL_PAD, height, stiffness, friction, 0.0, 0.0, 0.0)], dtype=np.float64)


def walls_from_config(walls, physics=None) -> np.ndarray:
    """The 3D wall table of a ``[walls]`` section (any object with ``kind`` and the fields
    ``width``, ``radius``, ``top``, ``pad``, ``pad_modulus``, ``pad_height``, ``pad_friction``
    of :class:`sessile.config.WallsConfig`; None: no walls): "none" gives no walls,
    "substrate" :func:`substrate_walls`, "channel" :func:`channel_walls`, "well"
    :func:`well_walls`; all three lie on the substrate z = 0, with the optional top z = h.
    With ``pad`` true the row of :func:`pad_wall` follows the substrate (row 1, where a top
    would be): its k_pad is :func:`sessile.physics.walls.pad_stiffness` of ``pad_modulus``
    and of ``physics`` (``stiffness``, ``diameter``), its friction ``pad_friction`` or, when
    that is None, ``physics.friction_wall``. Without ``physics`` (the overlap checks, which
    need the geometry only) the defaults of :class:`sessile.config.PhysicsConfig` stand in."""
    kind = "none" if walls is None else getattr(walls, "kind", "none")
    top = getattr(walls, "top", None)
    if kind == "none":
        return np.zeros((0, 7))
    if kind == "substrate":
        table = substrate_walls(top)
    elif kind == "channel":
        table = channel_walls(walls.width, top)
    elif kind == "well":
        table = well_walls(walls.radius, top)
    else:
        raise InputError(f"walls.kind = {kind!r}: the 3D backend has 'substrate', 'channel' and 'well'")
    if not getattr(walls, "pad", False):
        return table
    if physics is None:
        from ...config import PhysicsConfig

        physics = PhysicsConfig()
    friction = walls.pad_friction if walls.pad_friction is not None else physics.friction_wall
    row = pad_wall(walls.pad_height, pad_stiffness(float(walls.pad_modulus), float(physics.stiffness),
                                                   float(physics.diameter)), friction)
    return np.vstack([table[:1], row, table[1:]])


def exit_bound_from_config(walls) -> float:
    """Cells whose centre has |x| beyond this [d] leave a channel through an open end: L/2
    for a channel with ``length`` L, inf otherwise (no exits)."""
    length = getattr(walls, "length", None) if getattr(walls, "kind", "none") == "channel" else None
    return 0.5 * float(length) if length is not None else math.inf


def _check_walls(walls, diameter: float) -> np.ndarray:
    """The wall table as a C-contiguous (nwalls, 7) float64 array, each row checked: a known
    kind, finite, a unit plane normal, a cylinder radius above d/2 (so that a sphere on the
    axis is out of contact and every contact has a normal), a pad with a positive stiffness
    and a friction >= 0."""
    table = np.ascontiguousarray(np.asarray(walls, dtype=np.float64).reshape(-1, 7))
    for row in table:
        if row[0] not in (WALL_PLANE, WALL_CYLINDER_INSIDE, WALL_PAD):
            raise InputError(f"walls: unknown wall kind {row[0]!r} (planes, kind {WALL_PLANE:g}, cylinder "
                             f"insides, kind {WALL_CYLINDER_INSIDE:g}, and pads, kind {WALL_PAD:g})")
        if not np.isfinite(row).all():
            raise InputError(f"walls: a wall row is not finite: {row.tolist()}")
        if row[0] == WALL_PAD and not (row[2] > 0.0 and row[3] >= 0.0):
            raise InputError(f"walls: a pad needs a stiffness > 0 and a friction >= 0, got {row[2]!r} and {row[3]!r}")
        if row[0] == WALL_PLANE and abs(np.linalg.norm(row[4:7]) - 1.0) > 1e-12:
            raise InputError(f"walls: a wall normal must be a unit vector, got {row[4:7].tolist()}")
        if row[0] == WALL_CYLINDER_INSIDE and not np.linalg.norm(row[4:7]) > 0.5 * diameter:
            raise InputError(f"walls: a cylinder's radius |a| must exceed half a diameter ({0.5 * diameter:g}), "
                             f"got a = {row[4:7].tolist()}")
    return table


def _kernels(n: int):
    if n >= PARALLEL_MIN_CELLS:
        return kernels.drift, kernels.forces, neighbours.build_neighbours
    return kernels.drift_serial, kernels.forces_serial, neighbours.build_neighbours_serial


class CPU3DBackend(HostBackend):
    """Runs the 3D engine with the numba kernels of :mod:`sessile.engine.cpu3d.kernels`.

    ``physics`` needs diameter, density, stiffness, damping_normal, damping_tangential,
    friction_cell (mu_cc), friction_wall (mu_cw) and drag, as the config's physics
    section (with ``dynamics``, if present, "inertial"). ``gravity`` g [g] acts along -z
    (default ``physics.gravity`` if present, else 1 in reduced units; 0 for free space);
    ``walls`` is the (nwalls, 7) wall table (:func:`substrate_walls`, :func:`channel_walls`,
    :func:`well_walls`, with a :func:`pad_wall` row for a soft pad; empty: no walls), default
    :func:`walls_from_config` of ``physics.walls`` (and ``physics`` for the pad's law) if
    present, else none. ``exit_bound`` [d]: rods whose centre has
    |x| beyond it leave through a channel's open ends (:meth:`leaving`), default
    :func:`exit_bound_from_config` of ``physics.walls`` (inf: none).
    ``threads`` and the fixed chunking are as in :class:`sessile.engine.cpu.backend.CPUBackend`:
    results are bit-for-bit reproducible for a chunk count. What the 2D and 3D backends share
    is in :class:`~sessile.engine.host.HostBackend`; this class adds the 3D state, gravity
    and the wall table, and compacts the Verlet list on removal instead of rebuilding it.
    """

    name = "cpu3d"
    dimensions = 3
    state_type = EngineState3
    SNAPSHOT = _SNAPSHOT
    parallel_min_cells = PARALLEL_MIN_CELLS
    force_columns = 6  # force (3) and torque (3)
    locality_order = staticmethod(neighbours.locality_order)
    divide_rods = staticmethod(division.divide)

    def __init__(self, physics, *, skin: float, threads: int | None = None, gravity: float | None = None,
                 walls=None, exit_bound: float | None = None, _warm: bool = True):
        dynamics = getattr(physics, "dynamics", "inertial")
        if dynamics != "inertial":
            raise InputError(f"physics.dynamics = {dynamics!r}: the 3D backend integrates the inertial "
                             "(Newtonian) dynamics only")
        if walls is None:
            walls = walls_from_config(getattr(physics, "walls", None), physics)
        if gravity is None:
            gravity = getattr(physics, "gravity", 1.0)
        if _warm:
            warm_up()  # first: no compilation inside a timed run, and no thread count left behind
        self._configure(physics, skin, threads, adaptive=threads is None)
        if not (math.isfinite(self.skin) and self.skin > 0.0):
            raise InputError(f"run.skin: must be a positive number of diameters, got {skin!r}")
        gravity = float(gravity)
        if not (math.isfinite(gravity) and gravity >= 0.0):
            raise InputError(f"gravity: must be finite and >= 0 (units of g), got {gravity!r}")
        self.wall_law = self.law[:4] + (float(physics.friction_wall),)
        self.walls = _check_walls(np.zeros((0, 7)) if walls is None else walls, self.body[0])
        if exit_bound is None:
            exit_bound = exit_bound_from_config(getattr(physics, "walls", None))
        #: cells whose centre has |x| beyond this leave the channel [d] (inf: no exits; :meth:`leaving`)
        self.exit_bound = float(exit_bound)
        self.field = (gravity, float(physics.drag))

    # ------------------------------------------------------------------ state
    def load(self, state: EngineState3, colony, *, quaternion=None, force=None, torque=None,
             pressure=None, monod=None) -> None:
        """Fill ``state`` with a 3D ``colony`` (finite l_split and birth_time).

        Without ``quaternion`` (n, 4) each orientation is the shortest rotation of e_z
        onto the colony's u (:func:`sessile.physics.rigid.quat_from_axis`), and the axis
        is recomputed from it; with the stored quaternions of a frame (resume) the axis
        is the frame's u. ``force``/``torque`` (n, 3): the last evaluation's (resume),
        otherwise zero, as is ``pressure`` (n,) unless given (a frame's, with a pressure law);
        ``monod`` (n,) exactly 1 unless given (a frame's, with a nutrient field). The neighbour
        list is not built.
        """
        if colony.dim != 3:
            raise InputError(f"colony: the 3D backend needs a 3D colony, got a {colony.dim}D one")
        diameter, density = self.body
        r, n = self._load_common(state, colony, force, pressure, monod)
        if quaternion is None:
            for i in range(n):
                q = rigid.quat_from_axis(*colony.u[i])
                r.quat[i] = q
                r.axis[i] = rigid.quat_axis(*q)
        else:
            quaternion = np.asarray(quaternion, dtype=np.float64)
            if quaternion.shape != (n, 4):
                raise InputError(f"quaternion: expected shape {(n, 4)}, got {quaternion.shape}")
            r.quat[:n] = quaternion
            r.axis[:n] = colony.u
        r.omega[:n] = colony.omega
        r.inertia_axis[:n] = bodies.inertia_axis(colony.length, diameter, density)
        r.inertia_perp[:n] = bodies.inertia_perp(colony.length, diameter, density)
        r.torque[:n] = 0.0 if torque is None else torque

    # ------------------------------------------------------------------ list
    def _build_kernel(self, n: int):
        return _kernels(n)[2]

    def _after_build(self, state: EngineState3) -> None:
        """Every rod's axis is on its new reference: no move yet."""
        state.nlist.moves[: state.n] = 0.0

    # ------------------------------------------------------------------ step
    def _drift(self, state: EngineState3, dt: float, growth: float) -> tuple:
        """Kick, drift, free rotation and growth; the dilation is about the list's centre
        (the never-miss rule of :mod:`.neighbours`)."""
        s = state
        return _kernels(s.n)[0](s.n, self.nchunks, dt, growth, s.rods, self.body, s.nlist.ref_ends, s.nlist.moves,
                                s.nlist.centre, self.pressure_law)

    def _forces(self, state: EngineState3, dt: float) -> tuple[float, float]:
        """Contacts, walls and gravity, and the step's closing half-kick (none for dt = 0)."""
        s = state
        return _kernels(s.n)[1](s.n, self.nchunks, s.rods, s.nlist.arrays, self.law, (self.walls, self.wall_law),
                                self.field, self._scratch(s), dt, self.pressure_law)

    # ------------------------------------------------------------------ exits
    def _compact(self, state: EngineState3, slots: np.ndarray) -> None:
        """Compact the slots and the Verlet list with them (:func:`sessile.engine.cpu3d.division.remove`).

        The list is compacted rather than rebuilt: a row loses the removed rods and is
        renumbered (still ascending), and each survivor keeps its reference axis and dilation
        centre. Removing rods removes pairs only, and any dilation lam >= 1 about any centre
        keeps the never-miss bound (:mod:`.neighbours`), so the list stays valid; the forces,
        summed over the contacts in ascending order, are the same as after a rebuild, which
        keeps runs (and resumes) exact."""
        s = state
        s.n = division.remove(s.n, slots, s.rods, s.lineage, s.nlist.arrays, s.nlist.moves)


_warm_lock = threading.Lock()
_warm = False


def warm_up() -> float:
    """Load (or, on the first run after an install, compile: ~25 s) every 3D kernel once per
    process, on a tiny state with the engine's own types, so that no compilation falls inside
    a timed run; logs one line when that takes longer than :data:`COMPILE_NOTICE_AFTER`.
    Returns the seconds spent (0 when already warm)."""
    global _warm
    with _warm_lock:
        if _warm:
            return 0.0
        spent = compile_with_notice(_load_kernels, "3D kernels", COMPILE_NOTICE_AFTER, log)
        _warm = True
        return spent


def _load_kernels() -> None:
    """Call every 3D kernel once, serial and parallel, on a tiny state."""
    from types import SimpleNamespace

    physics = SimpleNamespace(diameter=1.0, density=1.0, stiffness=1e3, damping_normal=1.0,
                              damping_tangential=1.0, friction_cell=0.1, friction_wall=0.8, drag=0.1)
    backend = CPU3DBackend(physics, skin=0.8, threads=numba.get_num_threads(), walls=substrate_walls(3.0),
                           _warm=False)
    s = backend.allocate(8)
    s.n = 3
    r = s.rods
    r.pos[:3] = [[0.0, 0.0, 0.5], [0.0, 1.0, 0.5], [3.0, 0.0, 0.5]]
    r.quat[:3] = rigid.quat_from_axis(1.0, 0.0, 0.0)
    r.axis[:3, 0] = 1.0
    r.length[:3] = 3.0
    r.half[:3] = 1.0
    r.mass[:3] = 1.0
    r.inertia_axis[:3] = 1.0
    r.inertia_perp[:3] = 1.0
    s.lineage.l_split[:3] = 4.0
    for drift, forces, build in (_kernels(0), _kernels(PARALLEL_MIN_CELLS)):
        build(s.n, r, 1.0, backend.skin, s.nlist.arrays)
        # with the growth-law tuple every backend passes (its type; the value is read at run time)
        forces(s.n, backend.nchunks, r, s.nlist.arrays, backend.law, (backend.walls, backend.wall_law),
               backend.field, backend._scratch(s), 1e-4, backend.pressure_law)
        drift(s.n, backend.nchunks, 1e-4, 1.0, r, backend.body, s.nlist.ref_ends, s.nlist.moves, (0.0, 0.0, 0.0),
              backend.pressure_law)
    backend.rebuild(s)
    backend.divide(s, np.array([0], dtype=np.int64), np.array([0.5]), np.array([4.0, 4.0]),
                   np.array([10, 11], dtype=np.int64), 0.0)
    backend.leaving(s)  # channel exits
    backend.remove(s, np.array([s.n - 1], dtype=np.int64))
