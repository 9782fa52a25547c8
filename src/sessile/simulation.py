"""The simulation driver: seeding, the step loop, division, writers, resume.

A script reads as composition::

    from sessile import Simulation, load_config
    from sessile.simulation import TrajectoryOutput

    sim = Simulation(load_config())                 # fitted default; load_config(preset="thesis") for §2.3
    sim.attach(TrajectoryOutput("run.h5", interval=0.25))
    sim.run(until_cells=4096)
    colony = sim.colony()
"""
from __future__ import annotations

import logging
import math
import signal
import threading
import time as _time

import numpy as np
from tqdm import tqdm

from . import checks
from .colony import Colony
from .config import Config
from .engine.backend import get_backend
from .engine.warmup import NOTICE_AFTER, compile_with_notice
from .errors import BlowUpError, InputError
from .physics.geometry import segment_distance_2d
from .physics.walls import wall_overlaps, wall_table

__all__ = ["Simulation", "TrajectoryOutput", "STABILITY_TARGET"]

log = logging.getLogger(__name__)

#: With ``run.substeps = "auto"`` (the default) each step of length dt is split into
#: n = ceil(dt * omega_max / STABILITY_TARGET) sub-steps, where omega_max is an
#: upper bound on the fastest contact frequency (see
#: :func:`sessile.engine.cpu.kernels.forces`). Velocity Verlet is stable for
#: dt * omega < 2; at dt = 1e-3 the bound reaches 2.0-2.3 in dense parts of a
#: colony, and the default colony blows up near N = 37,000 with one sub-step.
STABILITY_TARGET = 1.5

#: A blow-up on run.max_overlap counts as compression (not instability) only when the
#: evaluation before it already had overlaps of this fraction of the limit (a colony
#: compressed that far), besides a sub-step inside its stability limit.
COMPRESSED_FRACTION = 0.5

#: Slots are re-sorted by cell-list bin (for memory locality) at the end of every
#: step that is a multiple of this; a fixed schedule keeps resumed runs exact.
SORT_EVERY = 200

#: With SORT_GROWTH > 0, also at the end of every step whose divisions took N across a
#: power of (1 + SORT_GROWTH), from SORT_MIN_CELLS on (daughters take new slots at the
#: end of the arrays, far in memory from their neighbours). The rule depends on N alone,
#: so resumed runs stay exact. Off (0): at 0.1 it made no measurable difference to growth
#: 2 -> 3x10^4 (docs/performance.md, issue 8), and it costs 2-3 % in extra full rebuilds.
SORT_GROWTH = 0.0
SORT_MIN_CELLS = 2048


def _sort_bucket(n: int) -> int:
    return int(math.log(max(n, 1)) / math.log1p(SORT_GROWTH))

#: The state is checked against the speed and spread bounds of :mod:`sessile.checks` every
#: this many steps, and before every frame is written.
CHECK_EVERY = 10

#: The stored orientation of a frame, by dimension: (name in the backend's snapshot and the
#: trajectory's extras, keyword of ``backend.load``). 2D keeps the unwrapped angle theta (N,),
#: 3D the unit quaternion q (N, 4), scalar first (docs/model.md, "3D dynamics").
_ORIENTATION = {2: ("theta", "theta"), 3: ("q", "quaternion")}


class TrajectoryOutput:
    """Write frames to an HDF5 trajectory every ``interval`` of simulated time.

    The frame holds the whole dynamic state (the forces of the last evaluation, the
    unwrapped axis angle theta and the RNG state included), so a run can be resumed
    from its last frame exactly.
    """

    def __init__(self, path, interval: float = 0.25, *, resume: bool = False, overwrite: bool = True):
        if not interval > 0:
            raise InputError(f"frame interval must be positive, got {interval}")
        self.path = path
        self.interval = float(interval)
        self.resume = resume
        self.overwrite = overwrite
        self._writer = None

    def open(self, sim: "Simulation") -> None:
        """Open the file (taking its writer lock). An existing file that is overwritten is
        replaced only once the run has committed its second frame (the first after the
        starting state), or at a clean close."""
        from pathlib import Path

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
        orientation = _ORIENTATION[sim.dim][0]
        # 2D: force (N, 2), torque (N, 1), theta (N,); 3D: force, torque (N, 3), q (N, 4)
        self._writer.append_frame(
            sim.colony(arrays),
            extra={"force": arrays["force"], "torque": arrays["torque"].reshape(n, -1),
                   orientation: arrays[orientation]},
            state=sim.resume_state(),
        )

    def close(self, failed: bool = False) -> None:
        """Close the file; ``failed``: the run stopped on an error (an overwritten file that the
        run has not replaced yet is then kept)."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.close(failed=failed)


def _close_writers(writers, failed: bool) -> None:
    """Close every writer (``close(failed=...)`` where it takes the flag). After a failure, an
    error while closing is logged, so that it does not hide the error that stopped the run."""
    import inspect

    first = None
    for w in writers:
        try:
            try:
                takes_flag = "failed" in inspect.signature(w.close).parameters
            except (TypeError, ValueError):
                takes_flag = False
            w.close(failed=failed) if takes_flag else w.close()
        except Exception as exc:  # noqa: BLE001 - reported below
            if failed:
                log.warning("closing %s after the error failed too: %s", getattr(w, "path", w), exc)
            elif first is None:
                first = exc
    if first is not None:
        raise first


class Simulation:
    """A growing colony under the Volfson model, in 2D or (``run.dimensions = 3``) in 3D on a
    substrate, alone or with a channel's or a well's side walls (docs/model.md, "3D dynamics").

    Parameters
    ----------
    config : Config
        The resolved configuration (physics, growth, seed, run).
    backend : str, optional
        "cpu", "cuda" or "auto"; default ``config.run.backend``.
    colony : Colony, optional
        Start from this snapshot instead of ``config.seed``.
    """

    def __init__(self, config: Config, *, backend: str | None = None, colony: Colony | None = None,
                 _restore: dict | None = None):
        checks.validate_physics(config)
        self.config = config
        run = config.run
        # the backend gets the walls and the dynamics with the physics, and refuses what it
        # cannot run with one InputError line
        self.dim = int(run.dimensions)
        self.rng = np.random.default_rng(run.seed)
        if _restore is None:
            # the seed is built and checked against the walls before the backend loads (on a
            # first run: compiles, a minute) its kernels, so that a bad seed is refused at once
            if colony is None:
                colony = self._seed_colony()
            checks.check_walls_clear(colony.x, colony.u, colony.length, config,
                                     "seed" if config.seed.kind != "file" else f"seed.file {config.seed.file}")
        self.backend = get_backend(backend or run.backend, physics=config.engine_physics(), skin=run.skin,
                                   threads=run.threads, dimensions=self.dim)
        self._exits = config.walls.kind == "channel" and config.walls.length is not None
        if self._exits and not (hasattr(self.backend, "leaving") and hasattr(self.backend, "remove")):
            raise InputError(f"walls.length = {config.walls.length:g}: the {self.backend.name} backend cannot "
                             "remove the cells that leave the channel (no leaving/remove); use run.backend = 'cpu'")
        self.exited = 0  # cells removed through the channel's open ends since this Simulation was built
        #: 3D: {"step", "t", "n"} at the first check (every CHECK_EVERY steps) that found a cell out
        #: of the first layer (axis wholly above z = 1 d, :mod:`sessile.analysis.measures.layers`)
        self.first_extrusion: dict | None = None
        self.step = 0
        self.t0 = 0.0  # simulated time at step 0
        self.writers: list = []
        self._rate2 = 0.0
        self._stop_requested = False
        self.interrupted = False  # set when a run was stopped by Ctrl-C (SIGINT)
        self._substeps_taken = 0
        self._steps_taken = 0
        self._last_substeps = 1
        self._last_overlap = 0.0  # largest overlap of the last evaluation [d]
        # "auto" sizes a step by the stiffest contact of the last evaluation, so a contact that
        # forms during the step is first met at that sub-step length: never longer than the
        # velocity-Verlet limit dt * omega = 2 for a light contact (REFERENCE_OVERLAP between the
        # two smallest daughters), which every growing colony has. 1 at the default dt = 1e-3;
        # at dt = 1e-2 (12 sub-steps needed on average) "auto" blew up at N ~ 17 without it.
        self._substep_floor = 1
        if not self._overdamped:
            reference = checks.estimated_substeps(config) * STABILITY_TARGET  # dt * omega of that contact
            if math.isfinite(reference):
                self._substep_floor = max(1, math.ceil(reference / 2.0))
        self._warned_unstable = False
        self._write_every: tuple = ()  # frame intervals in steps of the attached writers (set by run)
        self.wall_time = 0.0  # wall time of the last run() [s], kernel compilation excluded
        self.particle_steps = 0  # sum over the steps of the last run() of N
        self.particle_substeps = 0  # the same, times the sub-steps of each step
        self.state = self.backend.allocate(64)
        if _restore is not None:
            # the integrated orientation itself, not one computed from u: theta is unwrapped,
            # and cos/sin of a wrapped angle differ in the last bit (3D: the quaternion q); the
            # axis is the frame's u
            self._load(_restore["colony"], force=_restore["force"], torque=_restore["torque"],
                       **{_ORIENTATION[self.dim][1]: _restore["orientation"]})
            self.step = int(_restore["state"]["step"])
            self.t0 = float(_restore["state"].get("t0", 0.0))
            self.rng.bit_generator.state = _restore["state"]["rng"]
            self.next_id = int(_restore["state"]["next_id"])
            self._rate2 = float(_restore["state"].get("rate2", 0.0))
            self.first_extrusion = _restore["state"].get("first_extrusion")
            self.backend.rebuild(self.state, sort=False)  # keep the slot order of the frame
        else:
            self._load(colony)
            ids = colony.id
            self.next_id = int(ids.max()) + 1 if colony.n else 0
            self.backend.rebuild(self.state)
            self._rate2 = self.backend.compute_forces(self.state)[1]
        # the blow-up bounds never go below the starting colony's own speed and size
        # the first call compiles the check's kernel (~1.5 s, once after an install)
        extent = []
        compile_with_notice(lambda: extent.append(self.backend.extent(self.state)), "blow-up checks", NOTICE_AFTER)
        self._reference = extent[0]
        self._contact_speed = checks.contact_speed(config)  # the same for every check of this run
        self._substeps()  # a starting state that already needs too many sub-steps fails here

    # ------------------------------------------------------------------ set-up
    @property
    def dt(self) -> float:
        return self.config.run.dt

    @property
    def t(self) -> float:
        """Simulated time, t0 + step * dt [sqrt(d/g)]."""
        return self.t0 + self.step * self.dt

    @property
    def n(self) -> int:
        return self.state.n

    def _draw_split(self, k: int) -> np.ndarray:
        """k division lengths from N(split_mean, split_std) truncated to [split_min, split_max]."""
        g = self.config.growth
        out = self.rng.normal(g.split_mean, g.split_std, k)
        bad = (out < g.split_min) | (out > g.split_max)
        while bad.any():
            out[bad] = self.rng.normal(g.split_mean, g.split_std, int(bad.sum()))
            bad = (out < g.split_min) | (out > g.split_max)
        return out

    def _seed_colony(self) -> Colony:
        seed = self.config.seed
        d = self.config.physics.diameter
        if seed.kind == "file":
            from .io.trajectory import read_colony

            col = read_colony(seed.file)
            if col.dim != self.dim:
                raise InputError(f"seed.file: {seed.file} holds a {col.dim}D colony; run.dimensions = {self.dim}")
            return col
        walls = self.config.walls
        # the side walls in the plane: in 3D the seeds lie flat on the substrate, where the 2D
        # lines and circle are the sections of the 3D side planes and cylinder
        table = wall_table(walls) if walls.kind in ("channel", "well") else None

        def clear(x, theta):  # the seeds fit inside the side walls (always, without any)
            if table is None:
                return True
            u = np.column_stack([np.cos(theta), np.sin(theta)])
            return bool(np.all(wall_overlaps(x, u, np.full(len(x), seed.length), table, d) <= 0.0))

        if seed.kind == "one":
            x = np.zeros((1, 2))
            for _ in range(10_000):
                theta = self.rng.uniform(0, 2 * np.pi, 1)
                if clear(x, theta):
                    break
        else:
            half = 0.5 * (seed.length - d)
            for _ in range(10_000):
                theta = self.rng.uniform(0, 2 * np.pi, 2)
                r = self.rng.uniform(seed.separation_min, seed.separation_max)
                phi = self.rng.uniform(0, 2 * np.pi)
                x = 0.5 * r * np.array([[math.cos(phi), math.sin(phi)], [-math.cos(phi), -math.sin(phi)]])
                gap = segment_distance_2d(x[0, 0], x[0, 1], math.cos(theta[0]), math.sin(theta[0]), half,
                                          x[1, 0], x[1, 1], math.cos(theta[1]), math.sin(theta[1]), half)
                if gap >= d and clear(x, theta):
                    break
            else:
                if walls.kind == "none":  # pragma: no cover - only for absurd seed settings
                    raise InputError("seed: could not place two non-overlapping seed cells; widen separation_max")
        # seeds that cannot be placed inside the walls fail the wall check of the caller
        k = len(theta)
        u = np.column_stack([np.cos(theta), np.sin(theta)])
        length = np.full(k, seed.length)
        if self.dim == 3:  # the same draws, laid flat on the substrate (at z = 0 without one)
            x = np.column_stack([x, np.full(k, self._resting_height(seed.length) if walls.kind != "none"
                                               else 0.0)])
            u = np.column_stack([u, np.zeros(k)])
        return Colony(x=x, u=u, length=length, id=np.arange(k), parent=np.full(k, -1),
                      l_split=self._draw_split(k), birth_time=np.zeros(k), diameter=d)

    def _resting_height(self, length: float) -> float:
        """Centre height [d] at which a rod of ``length`` [d] lies at rest on the substrate:
        z = d/2 - (m g/2 k_n)^(2/3), each of its two end spheres carrying half its weight m g
        (m = :func:`sessile.physics.bodies.mass` [rho d^3], g = physics.gravity; docs/model.md,
        "3D dynamics"). Seeds placed at z = d/2 would ring by ~1e-4 d until drag damps them."""
        from .physics import bodies

        p = self.config.physics
        m = float(bodies.mass(np.array([float(length)]), p.diameter, p.density)[0])
        return 0.5 * p.diameter - (m * p.gravity / (2.0 * p.stiffness)) ** (2.0 / 3.0)

    def _check_lengths(self, length: np.ndarray, split: np.ndarray) -> None:
        """Refuse (InputError naming the field, the cell and the value) a colony with a rod
        shorter than one diameter, or one whose division length would give a daughter
        shorter than one diameter: the model's rods are spherocylinders of length l >= d
        (axis half-length (l - d)/2 >= 0), which the contact geometry assumes (for the
        configured split lengths checks.validate_physics ensures it)."""
        d = float(self.config.physics.diameter)
        tol = 1e-9 * d
        short = np.flatnonzero(length < d - tol)
        if short.size:
            i = int(short[0])
            raise InputError(f"colony.length = {length[i]:g} at cell index {i} ({short.size} cells) is below one "
                             f"diameter (physics.diameter = {d:g}): the engine's rods are at least one diameter long")
        share, field = checks.smallest_daughter_fraction(self.config.growth)
        small = np.flatnonzero(split * share < d - tol)
        if small.size:
            i = int(small[0])
            raise InputError(f"colony.l_split = {split[i]:g} at cell index {i} ({small.size} cells): with "
                             f"{field} a daughter would be {split[i] * share:g} d, shorter "
                             f"than one diameter (physics.diameter = {d:g}); division lengths must be >= "
                             f"{d / share:g}")

    def _load(self, colony: Colony, **stored) -> None:
        """Hand ``colony`` to the backend, with missing split lengths drawn (in slot order)
        and missing birth times set to the colony's time; ``stored``: the orientation (theta
        in 2D, quaternion in 3D), force, torque of a frame (resume)."""
        if colony.dim != self.dim:
            raise InputError(f"colony: a {colony.dim}D colony, but run.dimensions = {self.dim}")
        colony.validate_finite()
        split = colony.l_split.copy()
        missing = ~np.isfinite(split)
        if missing.any():
            split[missing] = self._draw_split(int(missing.sum()))
        self._check_lengths(colony.length, split)
        birth = colony.birth_time.copy()
        birth[~np.isfinite(birth)] = colony.t
        full = Colony(x=colony.x, u=colony.u, length=colony.length, id=colony.id, parent=colony.parent,
                      l_split=split, v=colony.v, omega=colony.omega, birth_time=birth, t=colony.t,
                      step=colony.step, diameter=colony.diameter)
        self.backend.load(self.state, full, **stored)
        self.step = 0
        self.t0 = float(colony.t)

    # ------------------------------------------------------------------ resume
    @classmethod
    def resume(cls, path, *, backend: str | None = None, threads: int | None = None) -> "Simulation":
        """Continue the run stored in the trajectory ``path`` from its last frame.

        The trajectory keeps growing in place. With the same backend, and the same thread
        count (CPU) or the same device (CUDA), the continued run equals an uninterrupted one
        bit for bit.
        """
        from .io.trajectory import Trajectory

        with Trajectory(path) as traj:
            if len(traj) == 0:
                raise InputError(f"{path}: has no complete frame to resume from")
            config = Config.from_json(traj.config_json)
            if threads is not None:
                config.run.threads = threads
            restore = {
                "colony": traj.frame(-1),
                "force": traj.extra(-1, "force"),
                "torque": traj.extra(-1, "torque"),
                "orientation": traj.extra(-1, _ORIENTATION[traj.dim][0]),
                "state": traj.state(-1),
            }
            if traj.dim != config.run.dimensions:
                raise InputError(f"{path}: a {traj.dim}D trajectory, but its config has run.dimensions = "
                                 f"{config.run.dimensions}")
        sim = cls(config, backend=backend, _restore=restore)
        sim._resume_path = path
        return sim

    def resume_state(self) -> dict:
        """The JSON-able part of the dynamic state that is not in the Colony arrays."""
        state = {"step": self.step, "t0": self.t0, "rng": self.rng.bit_generator.state,
                 "next_id": self.next_id, "rate2": self._rate2}
        if self.dim == 3:
            state["first_extrusion"] = self.first_extrusion
        return state

    # ------------------------------------------------------------------ output
    def attach(self, writer) -> None:
        """Add a writer (e.g. :class:`TrajectoryOutput`); it fires every ``writer.interval``."""
        self.writers.append(writer)

    def colony(self, arrays: dict | None = None) -> Colony:
        """The current snapshot (copies of the live slots); ``arrays``: a fresh
        ``backend.snapshot`` of the current state to build it from."""
        a = self.backend.snapshot(self.state) if arrays is None else arrays
        # omega: (N,) in 2D -> (N, 1); (N, 3) in 3D
        return Colony(x=a["x"], u=a["u"], length=a["length"], id=a["id"], parent=a["parent"],
                      l_split=a["l_split"], v=a["v"], omega=a["omega"].reshape(len(a["length"]), -1),
                      birth_time=a["birth_time"],
                      t=self.t, step=self.step, diameter=self.config.physics.diameter)

    # ------------------------------------------------------------------ stepping
    @property
    def _overdamped(self) -> bool:
        return self.config.physics.dynamics == "overdamped"

    def _stability(self, h: float) -> float:
        """h omega_max (inertial, velocity Verlet: stable below 2) or h lambda_max (overdamped,
        forward Euler: monotone below 1, stable below 2) for a sub-step of length h."""
        if self._rate2 < 0:
            return math.inf
        return h * (self._rate2 if self._overdamped else math.sqrt(self._rate2))

    def _substeps(self) -> int:
        sub = self.config.run.substeps
        if sub == "auto":
            target = checks.OVERDAMPED_TARGET if self._overdamped else STABILITY_TARGET
            need = self._stability(self.dt) / target
            if not need <= checks.MAX_SUBSTEPS:
                p = self.config.physics
                shown = f"{math.ceil(need)}" if math.isfinite(need) else "an unbounded number of"
                where = (f"step {self.step} (t = {self.t:.4g}, N = {self.n}): the contacts need {shown} sub-steps "
                         f"per step, above the cap of {checks.MAX_SUBSTEPS}: ")
                if self._overdamped:
                    zeta = getattr(self.backend, "zeta", None)
                    friction = f" (zeta = {zeta:.3g})" if zeta is not None else ""
                    raise BlowUpError(
                        where + f"physics.stiffness = {p.stiffness:g} against the overdamped friction{friction} "
                        f"needs dt * lambda <= 1 at run.dt = {self.dt:g}; lower physics.stiffness or raise "
                        "physics.friction_length (run.dt lower only splits the same work into more steps). "
                        "No frame was written for this state.")
                raise BlowUpError(
                    where + f"physics.stiffness = {p.stiffness:g}, physics.density = {p.density:g} and run.dt = "
                    f"{self.dt:g} make contacts too stiff to integrate; lower the stiffness or run.dt, or raise "
                    "the density. No frame was written for this state.")
            return max(self._substep_floor, math.ceil(need))
        return sub

    @property
    def mean_substeps(self) -> float:
        """Mean number of sub-steps per step since the simulation was built."""
        return self._substeps_taken / max(self._steps_taken, 1)

    def _advance(self) -> list:
        """One step of length dt; returns the division events (new ids, parents, mother ids)."""
        run = self.config.run
        nsub = self._substeps()
        if nsub != self._last_substeps:
            log.info("step %d (N = %d): %d sub-step(s) per step", self.step, self.n, nsub)
            self._last_substeps = nsub
        self._steps_taken += 1
        if self._overdamped and run.substeps == "auto":
            h = self._advance_overdamped(nsub)
        else:
            self._substeps_taken += nsub
            h = self.dt / nsub
            growth = 1.0 + self.config.growth.rate * h  # eq 3.11
            for _ in range(nsub):
                rep = self.backend.step(self.state, h, growth)
                if not rep.finite or rep.max_overlap > run.max_overlap:
                    self._blow_up(rep, h=h)
                self._rate2 = rep.max_rate2
                self._last_overlap = rep.max_overlap
        adaptive = self._overdamped and run.substeps == "auto"  # the next move is re-split anyway
        if not adaptive and self._stability(h) > 2.0 and not self._warned_unstable:
            # beyond the velocity-Verlet (forward-Euler) limit; "auto" catches up on the next step
            log.warning("step %d (N = %d): dt * %s = %.2g per sub-step exceeds the %s stability limit 2%s",
                        self.step, self.n, "lambda_max" if self._overdamped else "omega_max", self._stability(h),
                        "forward-Euler" if self._overdamped else "velocity-Verlet",
                        "" if run.substeps == "auto" else "; consider run.substeps = 'auto' or a smaller run.dt")
            self._warned_unstable = True
        following = self.step + 1
        if following % CHECK_EVERY == 0 or any(following % e == 0 for e in self._write_every):
            self._check_state()  # before the step counts: a blow-up leaves step at the last good one
        self.step += 1
        n_before = self.n
        events = self._divide()
        if self._exits:
            events = (events, self._remove_exits())
        if self.dim == 3 and self.first_extrusion is None and self.step % CHECK_EVERY == 0:
            self._note_extrusion()
        if self.step % SORT_EVERY == 0 or (SORT_GROWTH and self.n >= SORT_MIN_CELLS
                                            and _sort_bucket(self.n) > _sort_bucket(n_before)):
            self.backend.rebuild(self.state, sort=True)
        return events

    def _advance_overdamped(self, nsub: int) -> float:
        """The sub-steps of one overdamped step with ``run.substeps = "auto"``; returns the last
        sub-step's length.

        Forward Euler moves the rods with the forces of the previous evaluation, so a contact
        found by an evaluation acts only in the next sub-step. After every sub-step the rest of
        the step is therefore re-split when the new bound lambda_max asks for shorter sub-steps
        (never longer ones): the remaining time over ceil(rest lambda_max / OVERDAMPED_TARGET)
        sub-steps. A fresh contact is so integrated with dt lambda <= 1 from its first move on
        (docs/model.md, "Overdamped dynamics"). Each sub-step grows the rods by 1 + alpha h."""
        run = self.config.run
        rest, left, h = self.dt, nsub, self.dt / nsub
        while left > 0:
            h = rest / left
            rep = self.backend.step(self.state, h, 1.0 + self.config.growth.rate * h)
            if not rep.finite or rep.max_overlap > run.max_overlap:
                self._blow_up(rep, h=h)
            self._rate2 = rep.max_rate2
            self._last_overlap = rep.max_overlap
            self._substeps_taken += 1
            rest -= h
            left -= 1
            if left > 0:
                need = rest * self._rate2 / checks.OVERDAMPED_TARGET
                if need > left:
                    if not need <= checks.MAX_SUBSTEPS:
                        self._substeps()  # raises the too-stiff error, naming the parameters
                    left = math.ceil(need)
        return h

    def _note_extrusion(self) -> None:
        """Record step, time and N the first time a cell is out of the first layer (3D)."""
        from .analysis.measures.layers import out_of_first_layer

        a = self.backend.snapshot(self.state, ("x", "u", "length"), copy=False)
        if np.any(out_of_first_layer(a["x"], a["u"], a["length"], self.config.physics.diameter)):
            self.first_extrusion = {"step": self.step, "t": self.t, "n": self.n}

    def _check_state(self) -> None:
        """Stop with :class:`BlowUpError` when rods fly apart or move far faster than growth
        can push them (bounds of :func:`sessile.checks.frame_bounds`)."""
        try:
            checks.judge_extent(self.backend.extent(self.state), self.n, self.config, reference=self._reference,
                                contact=self._contact_speed)
        except BlowUpError as exc:
            self._blow_up(None, str(exc).split(": ", 1)[1])

    def _blow_up(self, rep, what: str | None = None, h: float | None = None) -> None:
        """Stop the run: an unstable integration, or (an overlap above run.max_overlap reached
        by steps inside their stability limit) a colony compressed beyond the contact model.
        ``h``: the length of the sub-step that overshot."""
        where = f"blow-up at step {self.step} (t = {self.t:.4g}, N = {self.n})"
        if what is None and rep.finite and h is not None:
            # the evaluation before this sub-step sized it: within the limit (dt omega <= 2 in
            # velocity Verlet, dt lambda <= 2 in forward Euler), in a colony already compressed
            # to half the limit overlap, the overlap was not reached by an unstable step but by
            # the colony's growth pressure. Measured at the fitted default's stop near N = 5e4:
            # dt omega = 1.46-1.50, the overlap before 0.43-0.50; where one sub-step of a large
            # dt blew up: dt omega = 2.5-18 (overlaps before 0.05-0.42)
            stability = self._stability(h)
            creeping = self._last_overlap >= COMPRESSED_FRACTION * self.config.run.max_overlap
            if self._rate2 > 0.0 and stability <= 2.0 and creeping:
                p = self.config.physics
                cause, knob = self._compression_cause()
                raise BlowUpError(
                    f"{where}: overlap {rep.max_overlap:.3g} d > run.max_overlap = {self.config.run.max_overlap:g} "
                    f"with each sub-step inside its stability limit (dt * "
                    f"{'lambda' if self._overdamped else 'omega'} = {stability:.2g} < 2): the colony is compressed "
                    f"beyond the overlaps the contact model is meant for, not integrated unstably. {cause}; "
                    f"raise physics.stiffness = {p.stiffness:g} (overlaps scale as k_n^(-2/3)), {knob}, or raise "
                    "run.max_overlap if such overlaps are acceptable. No frame was written for this state.")
        if what is None:
            what = ("non-finite positions" if not rep.finite
                    else f"overlap {rep.max_overlap:.3g} d > run.max_overlap = {self.config.run.max_overlap:g}")
        remedy = ("use run.substeps = 'auto' or a smaller run.dt" if self.config.run.substeps != "auto"
                  else "use a smaller run.dt")
        raise BlowUpError(
            f"{where}: {what}. The integration is unstable: "
            f"the time step run.dt = {self.dt:g} is too large for physics.stiffness = "
            f"{self.config.physics.stiffness:g} (or a parameter drives the rods too hard); {remedy}. "
            f"No frame was written for this state.")

    def _compression_cause(self) -> tuple[str, str]:
        """What builds up the pressure of a compressed colony, and the parameter besides the
        stiffness that lowers it, for the message of :meth:`_blow_up`."""
        p, walls = self.config.physics, self.config.walls
        if walls.kind == "channel":
            return ("In a channel the growth pressure rises with the distance the cells are pushed along the "
                    "walls, against the drag and the wall friction (docs/model.md, \"Walls and channels\")",
                    f"lower physics.friction_wall = {p.friction_wall:g} or physics.drag = {p.drag:g}, "
                    + ("give the channel a walls.length (cells leave through its ends)" if walls.length is None
                       else f"shorten walls.length = {walls.length:g}"))
        if walls.kind == "well":
            return ("A well keeps every cell, so its pressure rises until the colony fills it",
                    "stop earlier (run.until_cells) or widen walls.radius")
        return ("Its growth pressure rises with its radius (the fitted default gets here near N = 4.9e4 "
                "in open growth, docs/model.md)", f"lower physics.drag = {p.drag:g}")

    def _remove_exits(self):
        """Remove the cells whose centre left the channel through an open end in this step;
        returns their ids (or None), recorded with exit time t (docs/model.md, "Walls and channels")."""
        leaving = self.backend.leaving(self.state)
        if leaving.size == 0:
            return None
        self.exited += int(leaving.size)
        return self.backend.remove(self.state, leaving)

    def _divide(self):
        mothers = self.backend.dividing(self.state)
        k = mothers.size
        if k == 0:
            return None
        g = self.config.growth
        fraction = self.rng.uniform(g.fraction_min, g.fraction_max, k)
        new_split = self._draw_split(2 * k)
        new_ids = np.arange(self.next_id, self.next_id + 2 * k, dtype=np.int64)
        self.next_id += 2 * k
        mother_ids = self.backend.divide(self.state, mothers, fraction, new_split, new_ids, self.t)
        return new_ids, np.repeat(mother_ids, 2), mother_ids

    def _emit(self, events, writers) -> None:
        if self._exits:
            events, exits = events
            if exits is not None:
                for w in writers:  # run() checked that each has add_exits
                    w.add_exits(exits, np.full(exits.size, self.t))
        if events is None:
            return
        new_ids, parents, mother_ids = events
        for w in writers:
            w.add_lineage(new_ids, parents, np.full(new_ids.size, self.t))
            w.add_divisions(mother_ids, np.full(mother_ids.size, self.t))

    def _write(self, writers) -> None:
        self._check_state()  # a frame is committed only if it passes the blow-up checks
        for w in writers:
            w.write(self)

    def run(self, *, until_time: float | None = None, until_cells: int | None = None,
            steps: int | None = None, progress: bool | None = None) -> "Simulation":
        """Advance until a time, a cell count or a number of steps (whichever comes first).

        Order of operations in each step of length dt (split into sub-steps when
        ``run.substeps`` > 1 or "auto"):

        1. half kick with the forces of the previous evaluation, drift, rotate, grow
           l <- l (1 + alpha dt) (eq 3.11), update mass and inertia;
        2. rebuild the Verlet list if any axis moved more than half the skin;
        3. evaluate contact forces (velocity-dependent terms with the half-step
           velocities) and drag; stop with :class:`BlowUpError` on NaN or an
           overlap above ``run.max_overlap``;
        4. second half kick;
        5. divide every cell with l >= l_split;
        6. every SORT_EVERY steps (and, if SORT_GROWTH > 0, whenever divisions took N
           across a power of 1 + SORT_GROWTH), re-sort the slots by bin and rebuild the list;
        7. fire writers whose interval has elapsed.

        The final state is always written as the last frame. Ctrl-C stops at the
        end of the current step, writes that state and closes the file.
        """
        if until_time is None and until_cells is None and steps is None:
            raise InputError("run: give until_time, until_cells or steps")
        if until_time is not None and not until_time > 0:
            raise InputError(f"until_time must be positive, got {until_time}")
        if until_cells is not None and until_cells < 1:
            raise InputError(f"until_cells must be >= 1, got {until_cells}")
        if steps is not None and steps < 1:
            raise InputError(f"steps must be >= 1, got {steps}")
        stop_step = None
        if until_time is not None:
            stop_step = round((until_time - self.t0) / self.dt)
        if steps is not None:
            stop_step = self.step + steps if stop_step is None else min(stop_step, self.step + steps)
        every = {id(w): max(1, round(w.interval / self.dt)) for w in self.writers}
        self._write_every = tuple(set(every.values()))
        fresh, opened = [], []
        failed = True
        try:
            if self._exits:
                lacking = [type(w).__name__ for w in self.writers if not hasattr(w, "add_exits")]
                if lacking:
                    raise InputError(f"writer {lacking[0]}: has no add_exits(ids, time) for the cells that leave "
                                     "the channel (walls.length)")
            for w in self.writers:
                w.open(self)
                opened.append(w)
                if not getattr(w, "resume", False):
                    fresh.append(w)
                    a = self.backend.snapshot(self.state, ("id", "parent", "birth_time"))
                    w.add_lineage(a["id"], a["parent"], a["birth_time"])
            if fresh:
                self._write(fresh)
            self._run_loop(stop_step, until_cells, every, progress)
            failed = False
        finally:
            _close_writers(opened, failed)
        return self

    def _run_loop(self, stop_step, until_cells, every, progress) -> None:
        # the bar counts cells towards until_cells, else steps towards a time or a step count
        if until_cells is not None:
            bar_total, bar_unit = until_cells, "cells"
        else:
            bar_total, bar_unit = stop_step, "steps"

        def bar_value():
            return self.n if until_cells is not None else self.step

        bar = tqdm(total=bar_total, unit=bar_unit, disable=(None if progress is None else not progress),
                   dynamic_ncols=True, leave=False)
        previous = self._install_sigint()
        start_wall = _time.perf_counter()
        particle_steps = 0
        particle_substeps = 0
        last_written = self.step
        try:
            while not self._done(stop_step, until_cells):
                events = self._advance()
                particle_steps += self.n
                particle_substeps += self.n * self._last_substeps
                self._emit(events, self.writers)
                due = [w for w in self.writers if self.step % every[id(w)] == 0]
                if due:
                    self._write(due)
                    last_written = self.step
                if not bar.disable and self.step % 50 == 0:
                    elapsed = _time.perf_counter() - start_wall
                    bar.n = min(bar_value(), bar_total)
                    bar.set_postfix_str(f"N={self.n} t={self.t:.3f} sub={self._last_substeps} "
                                        f"{particle_steps / max(elapsed, 1e-9):.3g} p-steps/s", refresh=False)
                    bar.refresh()
                if self._stop_requested:
                    log.warning("interrupted at step %d (t = %.4g); writing the last frame", self.step, self.t)
                    self.interrupted = True
                    break
            if self.writers and last_written != self.step:
                self._write(self.writers)
        finally:
            self._restore_sigint(previous)
            bar.close()
            self.wall_time = _time.perf_counter() - start_wall
            self.particle_steps = particle_steps
            self.particle_substeps = particle_substeps

    def _done(self, stop_step, until_cells) -> bool:
        if stop_step is not None and self.step >= stop_step:
            return True
        if until_cells is not None and self.n >= until_cells:
            return True
        return False

    # ------------------------------------------------------------------ Ctrl-C
    def _install_sigint(self):
        if threading.current_thread() is not threading.main_thread():
            return None
        self._stop_requested = False

        def handler(signum, frame):
            if self._stop_requested:  # second Ctrl-C: stop now
                raise KeyboardInterrupt
            self._stop_requested = True

        return signal.signal(signal.SIGINT, handler)

    def _restore_sigint(self, previous) -> None:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
