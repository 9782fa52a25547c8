"""Physical-sense checks: parameters that cannot make a meaningful run, and frames that are not
a colony any more. See docs/model.md, "Robustness: what the run refuses".

- :func:`validate_physics` (called by :class:`~sessile.simulation.Simulation` and by
  ``sessile simulate`` before anything is written) rejects, with one line naming the fields:
  a division length below the seed length or a daughter shorter than one diameter, a seed
  shorter than one diameter, an explicit ``run.substeps`` above :data:`MAX_SUBSTEPS`, and
  stiffness, density and time step whose contact frequency needs more than
  :data:`MAX_SUBSTEPS` sub-steps per step.
- :func:`frame_bounds` and :func:`check_state` flag a state whose rods fly apart or move far
  faster than growth can push them (the blow-up that overlaps alone do not see).
"""
from __future__ import annotations

import math

import numpy as np

from .engine.extent import state_extent
from .errors import BlowUpError, InputError

__all__ = ["load_config_checked", "MAX_COORDINATE", "check_magnitudes", "MAX_SPREAD", "check_spread", "check_start_spread",
           "MAX_SUBSTEPS", "SPEED_FACTOR", "SPREAD_FACTOR", "REFERENCE_OVERLAP", "validate_physics",
           "estimated_substeps", "smallest_daughter_fraction", "colony_scale", "frame_bounds", "check_state", "judge_extent",
           "check_walls_clear", "overdamped_friction", "OVERDAMPED_TARGET"]

#: Most sub-steps per step a run may need ("auto") or ask for (an integer); beyond it a step
#: of length dt costs over a thousand force evaluations, which means the parameters are wrong.
MAX_SUBSTEPS = 1000

#: A light contact, delta = 0.01 d, between the two smallest possible daughters sets the
#: load-time estimate of the sub-step count (every growing colony has such contacts).
REFERENCE_OVERLAP = 0.01

#: Blow-up bound on speeds: the fastest rod tip, |v| + |omega| l / 2, may not exceed
#: SPEED_FACTOR * alpha * R_N + v_c, where R_N is the colony scale of :func:`colony_scale`
#: and v_c = :func:`contact_speed`. Normal runs stay below 1.7 alpha R_N (default and dense
#: colonies, N <= 300, docs/model.md).
SPEED_FACTOR = 20.0

#: Blow-up bound on positions: no centre may lie further than SPREAD_FACTOR * R_N from the
#: colony's centroid (the loose default colony spans about 2 R_N).
SPREAD_FACTOR = 20.0


#: Largest |coordinate| and length [d] a colony read from a file (import, analysis) may have.
#: 10^6 d is about a metre for micron-wide cells: a colony of 10^12 cells. Beyond it the input
#: is in the wrong unit (pixels or nm, or a --diameter-px that is far too small), and k-d
#: trees, Qhull and grids overflow or run out of memory (docs/model.md, "Robustness").
MAX_COORDINATE = 1e6


def check_magnitudes(x, length, where: str, hint: str = "") -> None:
    """Raise :class:`InputError` (one line naming ``where``, the value and the bound) when a
    centre coordinate or a length exceeds :data:`MAX_COORDINATE` in magnitude."""
    x = np.asarray(x, dtype=np.float64)
    length = np.asarray(length, dtype=np.float64)
    with np.errstate(all="ignore"):
        big_x = float(np.max(np.abs(x))) if x.size else 0.0
        big_l = float(np.max(np.abs(length))) if length.size else 0.0
    for what, value in (("a cell centre coordinate", big_x), ("a cell length", big_l)):
        if value > MAX_COORDINATE:
            raise InputError(f"{where}: {what} of {value:.3g} d is beyond the bound of {MAX_COORDINATE:g} d "
                             f"(sessile.checks.MAX_COORDINATE){hint or '; are the values in cell diameters?'}")


def colony_scale(n: int, split_max: float, diameter: float) -> float:
    """R_N = sqrt(N l_max d / pi) + l_max: the radius of a disc tiled by N rods of the
    largest length l_max = growth.split_max, plus one rod [d]."""
    return math.sqrt(max(int(n), 1) * split_max * diameter / math.pi) + split_max


def contact_speed(config) -> float:
    """v_c = sqrt(0.8 k_n delta_max^(5/2) / m_min): the speed the elastic energy
    (2/5) k_n delta^(5/2) of the largest overlap the run allows (delta_max = run.max_overlap)
    gives the lightest daughter. Any speed below it can come from a legal contact.

    Overdamped (``physics.dynamics``): velocities follow the force at once, so v_c is the tip
    speed the Hertz force of that overlap gives the lightest daughter, translation plus
    rotation about its centre at lever arm l/2: k_n delta_max^(3/2) (1/zeta_t + (l/2)^2/zeta_r)."""
    from .physics import bodies, overdamped

    p, g = config.physics, config.growth
    length = max(smallest_daughter_fraction(g)[0] * g.split_min, p.diameter)
    if getattr(p, "dynamics", "inertial") == "overdamped":
        zeta = overdamped_friction(config)
        with np.errstate(all="ignore"):
            try:
                force = p.stiffness * (config.run.max_overlap * p.diameter) ** 1.5
                return force * (1.0 / overdamped.friction_translational(length, zeta)
                                + (0.5 * length) ** 2 / overdamped.friction_rotational(length, zeta))
            except (ZeroDivisionError, OverflowError, ValueError):
                return math.inf
    with np.errstate(all="ignore"):
        m = float(bodies.mass(np.array([length]), p.diameter, p.density)[0])
        try:
            return math.sqrt(0.8 * p.stiffness * (config.run.max_overlap * p.diameter) ** 2.5 / m)
        except (ZeroDivisionError, OverflowError, ValueError):
            return math.inf


def _error(message: str) -> InputError:
    return InputError(f"config: {message}")


#: Overdamped runs split a step so that dt * lambda_max <= OVERDAMPED_TARGET per sub-step, with
#: lambda = 1.5 k_n delta^(1/2) sum(1/zeta_t + (h + d/2)^2/zeta_r) the bound on the relaxation rate
#: of the stiffest contact (:func:`sessile.engine.cpu.kernels.forces_overdamped`). Forward Euler
#: of d delta/dt = -lambda delta is stable for dt lambda < 2 and monotone (no overshoot) for
#: dt lambda < 1: MODEL-NOTES' "k dt / zeta < 1 for the stiffest contact".
OVERDAMPED_TARGET = 1.0


def overdamped_friction(config) -> float:
    """zeta, the overdamped friction per unit length [rho d^2 sqrt(g/d)]: physics.friction_length,
    else physics.drag * density * pi d^2 / 4 (:mod:`sessile.physics.overdamped`)."""
    from .physics import overdamped

    p = config.physics
    if p.friction_length is not None:
        return float(p.friction_length)
    return overdamped.default_friction_per_length(p.drag, p.density, p.diameter)


def estimated_substeps(config) -> float:
    """Sub-steps per step that "auto" needs for a contact of REFERENCE_OVERLAP between the two
    smallest daughters (the engine's own bound: omega^2 = 1.5 k delta^(1/2) / m_eff; overdamped:
    dt lambda / OVERDAMPED_TARGET with lambda = 1.5 k delta^(1/2) sum(1/zeta_t + arm^2/zeta_r))."""
    from .physics import bodies, overdamped

    p, g = config.physics, config.growth
    length = max(smallest_daughter_fraction(g)[0] * g.split_min, p.diameter)
    if p.dynamics == "overdamped":
        zeta = overdamped_friction(config)
        arm = 0.5 * length
        with np.errstate(all="ignore"):
            try:
                mobility = 2.0 * (1.0 / overdamped.friction_translational(length, zeta)
                                  + arm * arm / overdamped.friction_rotational(length, zeta))
                rate = 1.5 * p.stiffness * math.sqrt(REFERENCE_OVERLAP * p.diameter) * mobility
                return config.run.dt * rate / OVERDAMPED_TARGET
            except (ZeroDivisionError, OverflowError, ValueError):
                return math.inf
    with np.errstate(all="ignore"):
        m = float(bodies.mass(np.array([length]), p.diameter, p.density)[0])
        inertia = float(bodies.inertia_perp(np.array([length]), p.diameter, p.density)[0])
        arm = 0.5 * (length - p.diameter) + 0.5 * p.diameter
        try:
            inv_m = 2.0 * (1.0 / m + arm * arm / inertia)
            rate2 = 1.5 * p.stiffness * math.sqrt(REFERENCE_OVERLAP * p.diameter) * inv_m
            return config.run.dt * math.sqrt(rate2) / 1.5
        except (ZeroDivisionError, OverflowError, ValueError):
            return math.inf


def smallest_daughter_fraction(growth) -> tuple[float, str]:
    """The smallest share of its mother a daughter can get, and the field that sets it: a
    mother of length L splits at p in [fraction_min, fraction_max] into p L and (1 - p) L,
    so the smaller daughter is min(fraction_min, 1 - fraction_max) L."""
    lo, hi = float(growth.fraction_min), float(growth.fraction_max)
    if 1.0 - hi < lo - 1e-12:  # (1 - 0.55 rounds below 0.45: then fraction_min is meant)
        return 1.0 - hi, f"1 - growth.fraction_max = {1.0 - hi:g}"
    return lo, f"growth.fraction_min = {lo:g}"


def validate_physics(config) -> None:
    """Raise :class:`InputError` (one line naming the fields and values) for parameters that
    cannot give a meaningful run; see the module docstring."""
    p, g, seed, run = config.physics, config.growth, config.seed, config.run
    d = p.diameter
    share, field = smallest_daughter_fraction(g)
    smallest = share * g.split_min
    if g.split_min < d or smallest < d:
        raise _error(f"growth.split_min = {g.split_min:g} with {field} gives "
                     f"daughters of {smallest:g} d, shorter than one diameter (physics.diameter = {d:g}); "
                     f"cells must divide at >= {d / share:g}")
    if seed.kind != "file":
        if seed.length < d:
            raise _error(f"seed.length = {seed.length:g} is below one diameter (physics.diameter = {d:g})")
        if g.split_mean < seed.length:
            raise _error(f"growth.split_mean = {g.split_mean:g} is below seed.length = {seed.length:g}: "
                         "the seeds would divide at once")
    if isinstance(run.substeps, int) and run.substeps > MAX_SUBSTEPS:
        raise _error(f"run.substeps = {run.substeps} is above the cap of {MAX_SUBSTEPS} sub-steps per step; "
                     "use a smaller run.dt")
    _validate_walls(config)
    if p.dynamics == "overdamped":
        if p.friction_length is None and not p.drag > 0:
            raise _error(f"physics.dynamics = 'overdamped' with physics.drag = {p.drag:g} and no "
                         "physics.friction_length: the friction zeta = drag rho pi d^2/4 is zero, so v = F/zeta "
                         "is unbounded; set physics.friction_length (or a positive drag)")
        need = estimated_substeps(config)
        if isinstance(run.substeps, int) and math.isfinite(need) and run.substeps < need:
            raise _error(f"physics.dynamics = 'overdamped' with run.substeps = {run.substeps} and run.dt = "
                         f"{run.dt:g}: a sub-step of {run.dt / run.substeps:.3g} exceeds the forward-Euler "
                         f"bound dt lambda <= {OVERDAMPED_TARGET:g} (about {math.ceil(need)} sub-steps are needed "
                         "for a light contact); use run.substeps = 'auto' or run.dt <= "
                         f"{run.dt * run.substeps / need:.3g}")
    need = estimated_substeps(config)
    if not need <= MAX_SUBSTEPS:
        shown = "an unbounded number of" if not math.isfinite(need) else f"about {need:.3g}"
        raise _error(f"physics.stiffness = {p.stiffness:g}, physics.density = {p.density:g} and run.dt = "
                     f"{run.dt:g} need {shown} sub-steps per step (cap {MAX_SUBSTEPS}); lower the stiffness "
                     "or the time step, or raise the density")


def _validate_dimensions(config) -> None:
    """Options of one dimension asked for in the other: a substrate or a top surface in 2D; in
    3D the overdamped dynamics or the CUDA backend (the 3D engine has neither yet), no walls
    under gravity, or a top surface no higher than one cell. A 3D channel or well lies on the
    substrate (docs/model.md, "3D dynamics")."""
    w, d = config.walls, config.physics.diameter
    dims = getattr(config.run, "dimensions", 2)
    if dims == 2:
        if w.kind == "substrate":
            raise _error("walls.kind = 'substrate' needs run.dimensions = 3 (a 2D colony has no substrate; "
                         "use kind = 'channel', 'well' or 'none')")
        if w.top is not None:
            raise _error(f"walls.top = {w.top:g} needs run.dimensions = 3 (a 2D {w.kind} has no top surface)")
        if getattr(w, "pad", False):
            raise _error(f"walls.pad = true needs run.dimensions = 3 (a 2D {w.kind} has no pad above it)")
        return
    if w.kind == "none" and config.physics.gravity > 0:
        raise _error(f"run.dimensions = 3 with walls.kind = 'none' and physics.gravity = {config.physics.gravity:g}: "
                     "the cells would fall for ever; add [walls] kind = 'substrate', 'channel' or 'well' (or set "
                     "physics.gravity = 0)")
    if config.physics.dynamics != "inertial":
        raise _error(f"physics.dynamics = '{config.physics.dynamics}' with run.dimensions = 3: the 3D engine "
                     "integrates the inertial dynamics only")
    if config.run.backend == "cuda":
        raise _error("run.backend = 'cuda' with run.dimensions = 3: the 3D engine runs on the CPU only "
                     "(use run.backend = 'cpu' or 'auto')")
    if w.top is not None and not w.top > d:
        raise _error(f"walls.top = {w.top:g} is not above one cell (physics.diameter = {d:g}): the top surface "
                     "must lie higher than the cells on the substrate")
    if getattr(w, "pad", False) and not w.pad_height >= d:
        raise _error(f"walls.pad_height = {w.pad_height:g} is below one cell (physics.diameter = {d:g}): the pad "
                     "lies on the monolayer, at least one diameter above the substrate")


def _validate_walls(config) -> None:
    """A channel no wider than a cell, or a well too small to hold one."""
    _validate_dimensions(config)
    w, d = config.walls, config.physics.diameter
    if w.kind == "channel" and not w.width > d:
        raise _error(f"walls.width = {w.width:g} is not wider than one cell (physics.diameter = {d:g}): "
                     "no cell fits between the walls")
    if w.kind == "channel" and w.length is not None and not w.length > config.seed.length:
        raise _error(f"walls.length = {w.length:g} is not longer than a seed cell (seed.length = "
                     f"{config.seed.length:g}): the seeds would leave at once")
    if w.kind == "well" and not w.radius > d:
        raise _error(f"walls.radius = {w.radius:g} leaves no room for a cell (physics.diameter = {d:g})")


#: A starting cell may overlap a wall by up to this [d]: a contact (a colony saved from a walled
#: run presses on its walls); beyond it the wall cuts the cell.
WALL_SEED_TOLERANCE = 0.1


def check_walls_clear(x, u, length, config, where: str = "seed") -> None:
    """Raise :class:`InputError` (one line naming the wall's field and value) when a starting
    cell (centres ``x`` (N, 2) in 2D, (N, 3) in 3D, axes ``u`` alike, lengths ``length`` [d])
    overlaps a wall of ``config.walls`` by more than :data:`WALL_SEED_TOLERANCE`, or lies
    beyond a channel's open end."""
    from .physics.walls import wall_overlaps, wall_table

    w = config.walls
    if w.kind == "none" or len(x) == 0:
        return
    if getattr(config.run, "dimensions", 2) == 3 or w.kind == "substrate":
        _check_walls_clear_3d(x, u, length, config, where)
    else:
        depth = wall_overlaps(x, u, length, wall_table(w), config.physics.diameter)
        worst = float(np.max(depth))
        if worst > WALL_SEED_TOLERANCE:
            field = f"walls.width = {w.width:g}" if w.kind == "channel" else f"walls.radius = {w.radius:g}"
            raise InputError(f"config: {field}: the {w.kind}'s wall intersects the {where} cells (overlap "
                             f"{worst:.3g} d; the walls are centred on the origin); make the {w.kind} wider or "
                             "place the cells inside it")
    if w.kind == "channel" and w.length is not None and float(np.max(np.abs(np.asarray(x)[:, 0]))) > 0.5 * w.length:
        raise InputError(f"config: walls.length = {w.length:g}: a {where} cell lies beyond the channel's open end "
                         f"|x| = {0.5 * w.length:g}")


def _check_walls_clear_3d(x, u, length, config, where: str) -> None:
    """The 3D check of :func:`check_walls_clear`: the starting cells (``x`` (N, 3), ``u`` (N, 3)
    [d]) must lie above the substrate z = 0, below the top z = h, between a channel's side walls
    and inside a well, each end sphere overlapping a wall by at most WALL_SEED_TOLERANCE
    (:func:`sessile.physics.contact3d.wall_overlaps_3d`). The walls are checked in the order of
    the table (substrate, top, sides), and the first one cut names its field."""
    from .engine.cpu3d.backend import walls_from_config
    from .physics.contact3d import wall_overlaps_3d

    w, d = config.walls, config.physics.diameter
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise InputError(f"config: walls.kind = '{w.kind}' with run.dimensions = 3: the {where} cells must be 3D "
                         f"(got {x.shape[-1]}D)")
    table = walls_from_config(w)
    has_top = w.top is not None or getattr(w, "pad", False)
    for k, row in enumerate(table):
        worst = float(np.max(wall_overlaps_3d(x, u, length, row, d)))
        if worst <= WALL_SEED_TOLERANCE:
            continue
        if k == 0:
            raise InputError(f"config: walls.kind = '{w.kind}': the substrate z = 0 cuts the {where} cells "
                             f"(overlap {worst:.3g} d); place the cells above z = 0")
        if k == 1 and has_top:
            field = f"walls.top = {w.top:g}" if w.top is not None else f"walls.pad_height = {w.pad_height:g}"
            raise InputError(f"config: {field}: the top surface lies below the {where} cells "
                             f"(overlap {worst:.3g} d); raise {field.split(' = ')[0]}")
        field = f"walls.width = {w.width:g}" if w.kind == "channel" else f"walls.radius = {w.radius:g}"
        raise InputError(f"config: {field}: the {w.kind}'s wall intersects the {where} cells (overlap "
                         f"{worst:.3g} d; the walls are centred on the origin); make the {w.kind} wider or "
                         "place the cells inside it")


def frame_bounds(n: int, config, reference: tuple[float, float] = (0.0, 0.0),
                 contact: float | None = None) -> tuple[float, float]:
    """(largest allowed tip speed, largest allowed centre distance from the centroid) for N
    cells; ``reference`` (speed, radius) of the starting colony raises them for an imported
    colony that starts larger or faster. In a channel of width w the colony grows along x:
    the scale is then at least N l_max d / w (the length N rods fill, twice the largest
    distance from the centroid at full packing). ``contact``: :func:`contact_speed` of
    ``config`` when the caller has it (a run checks every few steps with the same config;
    computing it took ~50 us, a tenth of a small colony's step)."""
    scale = colony_scale(n, config.growth.split_max, config.physics.diameter)
    walls = getattr(config, "walls", None)
    if walls is not None and walls.kind == "channel":
        scale = max(scale, max(int(n), 1) * config.growth.split_max * config.physics.diameter / walls.width)
    if contact is None:
        contact = contact_speed(config)
    speed = SPEED_FACTOR * max(config.growth.rate * scale, reference[0]) + contact
    spread = SPREAD_FACTOR * max(scale, reference[1])
    return speed, spread


#: Floor of the spread bound of a colony read from a file [d]: no cell may lie further than
#: max(MAX_SPREAD, SPREAD_FACTOR * R_N) from the centroid (:func:`check_spread`). 10^4 d is
#: a centimetre of micron-wide cells, beyond any microscope field; a colony of 10^6 cells
#: (R_N ~ 1700 d) gets 20 R_N instead.
MAX_SPREAD = 1e4


def check_spread(x, length, where: str, split_max: float | None = None, diameter: float = 1.0) -> None:
    """Raise :class:`InputError` when a colony read from a file (an import, a seed file) has a
    cell further than max(:data:`MAX_SPREAD`, SPREAD_FACTOR * R_N) from its centroid: a stray
    cell far away, or a colony in the wrong unit. Grids over the colony (a run's neighbour
    grid, the pair counts of g(r)) cover the whole spread, so such an input would cost memory
    and time set by its spread, not by N (the K-12 colony x 1000: 4 GiB for 20 steps).
    R_N is :func:`colony_scale` with l_max = ``split_max`` (default: the longest cell)."""
    x = np.asarray(x, dtype=np.float64)
    n = len(x)
    if n == 0:
        return
    x = x[:, :2]
    with np.errstate(all="ignore"):
        spread = float(np.max(np.hypot(*(x - x.mean(axis=0)).T)))
    l_max = float(np.max(length)) if split_max is None else float(split_max)
    scale = colony_scale(n, max(l_max, diameter), diameter)
    bound = max(MAX_SPREAD, SPREAD_FACTOR * scale)
    if not spread <= bound:
        raise InputError(f"{where}: a cell lies {spread:.3g} d from the colony's centre, beyond the bound of "
                         f"{bound:.3g} d for N = {n} (max(sessile.checks.MAX_SPREAD = {MAX_SPREAD:g} d, "
                         f"{SPREAD_FACTOR:g} R_N)); remove stray cells or check the units")


def check_start_spread(colony, config, where: str) -> None:
    """:func:`check_spread` of a starting colony (``seed.kind = "file"``) with the run's R_N."""
    check_spread(colony.x, colony.length, where, config.growth.split_max, config.physics.diameter)


def check_state(pos, vel, omega, length, config, *, reference=(0.0, 0.0), where: str = "",
                contact: float | None = None) -> None:
    """Raise :class:`BlowUpError` when the state is not finite or exceeds :func:`frame_bounds`
    (``contact`` as there)."""
    judge_extent(state_extent(pos, vel, omega, length), len(pos), config, reference=reference, where=where,
                 contact=contact)


def judge_extent(extent, n: int, config, *, reference=(0.0, 0.0), where: str = "",
                 contact: float | None = None) -> None:
    """:func:`check_state` on the (fastest tip speed, largest distance from the centroid) of
    :func:`state_extent` (or of a backend's ``extent``) of ``n`` rods."""
    speed, spread = extent
    max_speed, max_spread = frame_bounds(n, config, reference, contact)
    what = None
    if not (math.isfinite(speed) and math.isfinite(spread)):
        what = "non-finite positions or velocities"
    elif speed > max_speed:
        what = (f"a rod moves at {speed:.3g} d/sqrt(d/g), above the bound {max_speed:.3g} "
                f"({SPEED_FACTOR:g} x the growth speed alpha R_N plus the contact speed)")
    elif spread > max_spread:
        what = (f"a rod lies {spread:.3g} d from the colony's centre, beyond the bound {max_spread:.3g} "
                f"({SPREAD_FACTOR:g} x the colony scale R_N)")
    if what is not None:
        raise BlowUpError(f"blow-up {where}: {what}")


def load_config_checked(path=None, overrides: dict | None = None, **kwargs):
    """:func:`sessile.config.load_config`, but a file that is not UTF-8 text (a binary file,
    Latin-1, an HDF5 file given by mistake) is an :class:`InputError` naming it."""
    from pathlib import Path

    from .config import load_config

    if path is not None and Path(path).is_file():
        try:
            Path(path).read_bytes().decode("utf-8")
        except UnicodeDecodeError as exc:
            raise InputError(f"{path}: not a UTF-8 text (TOML) file (byte {exc.start}); "
                             "give a sessile TOML config") from None
    return load_config(path, overrides, **kwargs)


def finite_number(text, option: str, what: str) -> float:
    """``text`` as a finite float, else :class:`InputError` naming the option, e.g.
    ``--ct: start 'x' is not a number``."""
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise InputError(f"{option}: {what} {str(text).strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise InputError(f"{option}: {what} {str(text).strip()!r} is not a finite number")
    return value
