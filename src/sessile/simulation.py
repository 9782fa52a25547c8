"""The simulation driver: the step loop (division, channel exits, slot sorting), writers,
stop conditions, Ctrl-C and resume.

A script reads as composition::

    from sessile import Simulation, load_config
    from sessile.writers import TrajectoryOutput

    sim = Simulation(load_config())                 # fitted default; load_config(preset="thesis") for §2.3
    sim.attach(TrajectoryOutput("run.h5", interval=0.25))
    sim.run(until_cells=4096)
    colony = sim.colony()

    sim = Simulation.from_trajectory("run.h5")      # continue it from its last frame
    sim.attach(TrajectoryOutput("run.h5", interval=0.25, resume=True))
    sim.run(until_cells=8192)

The integration of a step (sub-steps, stability, blow-up diagnosis) is
:class:`sessile.stepper.Stepper`'s, the starting colony :mod:`sessile.seeding`'s and the
writer protocol :mod:`sessile.writers`'s.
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
from .config import Config, clip_value
from .engine.backend import get_backend
from .engine.nutrient import STATE_KEY as NUTRIENT_KEY, NutrientField
from .errors import InputError
from .seeding import draw_split, seed_colony
from .stepper import Stepper
from .writers import ORIENTATION, ROTATIONS, Writer, check_writer

__all__ = ["Simulation", "check_threads", "check_mappings", "check_resumed_walls", "stored_config"]

log = logging.getLogger(__name__)

#: Slots are re-sorted by cell-list bin (for memory locality) at the end of every
#: step that is a multiple of this; a fixed schedule keeps resumed runs exact.
SORT_EVERY = 200

#: With SORT_GROWTH > 0, also at the end of every step whose divisions took N across a
#: power of (1 + SORT_GROWTH), from SORT_MIN_CELLS on (daughters take new slots at the
#: end of the arrays, far in memory from their neighbours). The rule depends on N alone,
#: so resumed runs stay exact. Off (0): at 0.1 it made no measurable difference to growth
#: 2 -> 3x10^4 (docs/performance.md), and it costs 2-3 % in extra full rebuilds.
SORT_GROWTH = 0.0
SORT_MIN_CELLS = 2048


def _sort_bucket(n: int) -> int:
    return int(math.log(max(n, 1)) / math.log1p(SORT_GROWTH))

#: The state is checked against the speed and spread bounds of :mod:`sessile.checks` every
#: this many steps, and before every frame is written.
CHECK_EVERY = 10


def check_threads(threads, where: str = "run.threads") -> None:
    """Refuse (one :class:`InputError` line naming ``where`` and the value) a thread count
    that is not an integer from 1 to NUMBA_NUM_THREADS (the cores numba found), instead of
    numba's traceback at the first step. None (numba's default) passes."""
    if threads is None:
        return
    import numba

    limit = int(numba.config.NUMBA_NUM_THREADS)
    if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= limit:
        raise InputError(f"{where}: must be an integer from 1 to {limit} (the cores numba can use), got {threads!r}")


def check_mappings(config: Config) -> None:
    """Refuse (one :class:`InputError` line) an unknown name in ``analysis.mappings``: before
    a run, not at the analysis after it."""
    from .analysis.network.mappings import MAPPINGS

    unknown = [m for m in config.analysis.mappings if str(m).strip().lower() not in MAPPINGS]
    if unknown:
        raise InputError(f"analysis.mappings: unknown mapping {clip_value(repr(unknown[0]))}; valid names: "
                         f"{', '.join(sorted(MAPPINGS))}")


def stored_config(path) -> Config:
    """The configuration stored in the trajectory ``path`` (the one a resume continues with);
    one :class:`InputError` line naming the file if it is not a valid configuration."""
    from pydantic import ValidationError

    from .config import format_validation_error
    from .io.trajectory import Trajectory

    with Trajectory(path) as traj:
        stored = traj.config
    try:
        return Config.model_validate(stored)
    except ValidationError as exc:
        what = format_validation_error(exc, "config_json").replace("config_json: invalid configuration: ",
                                                                     "config_json: ", 1)
        raise InputError(f"{path}: not a valid sessile trajectory ({what})") from None


def check_resumed_walls(colony: Colony, config: Config, path) -> None:
    """Refuse (the one :class:`InputError` line of :func:`sessile.checks.check_walls_clear`,
    naming the wall's field) a resumed frame that the walls of its stored configuration cut
    deeper than run.max_overlap (at least the seeds' tolerance): the run that wrote the frame
    stopped at any overlap above that limit, so such a cut comes from an edited configuration.
    Left to run, it would stop at the first step as an unstable integration."""
    walls, d = config.walls, config.physics.diameter
    if walls.kind == "none" or colony.n == 0:
        return
    if colony.dim == 3 or walls.kind == "substrate":
        from .engine.cpu3d.backend import walls_from_config
        from .physics.contact3d import wall_overlaps_3d

        # a soft pad may be indented deeper than run.max_overlap (its indentation is no overlap of cells)
        depth = wall_overlaps_3d(colony.x, colony.u, colony.length,
                                 walls_from_config(walls.model_copy(update={"pad": False})), d)
    else:
        from .physics.walls import wall_overlaps, wall_table

        depth = wall_overlaps(colony.x, colony.u, colony.length, wall_table(walls), d)
    if float(np.max(depth)) > max(checks.WALL_SEED_TOLERANCE, config.run.max_overlap):
        try:
            checks.check_walls_clear(colony.x, colony.u, colony.length, config, "resumed")
        except InputError as exc:
            raise InputError(f"{path}: stored {exc}") from None


def _close_writers(writers, failed: bool) -> None:
    """Close every writer. After a failure, an error while closing is logged, so that it does
    not hide the error that stopped the run."""
    first = None
    for w in writers:
        try:
            w.close(failed=failed)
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

    :meth:`from_trajectory` continues a stored run instead.
    """

    def __init__(self, config: Config, *, backend: str | None = None, colony: Colony | None = None):
        self._configure(config)
        # the seed is built and checked against the walls before the backend loads (on a
        # first run: compiles, a minute) its kernels, so that a bad seed is refused at once
        from_file = colony is None and config.seed.kind == "file"
        if colony is None:
            colony = seed_colony(config, self.rng, self.dim)
        where = "seed" if config.seed.kind != "file" else f"seed.file {config.seed.file}"
        if from_file:  # a file's colony may be spread too far for the run's bounds
            colony.validate_finite()
            checks.check_start_spread(colony, config, where)
        checks.check_walls_clear(colony.x, colony.u, colony.length, config, where)
        self._open_backend(backend)
        self._load(colony)
        if self.nutrient is not None:  # the reservoir's c0 everywhere, and each cell's m in it
            a = self.backend.snapshot(self.state, ("x", "u", "length"))
            self.nutrient.uptake_density(a["x"], a["u"], a["length"])  # refuses a colony off the grid
            self.backend.set_monod(self.state, self.nutrient.factors(a["x"]))
        ids = colony.id
        self.next_id = int(ids.max()) + 1 if colony.n else 0
        self.backend.rebuild(self.state)
        self._start(rate2=self.backend.compute_forces(self.state)[1])

    # ------------------------------------------------------------------ set-up
    def _configure(self, config: Config, threads_field: str = "run.threads") -> None:
        """The checks of ``config`` that need no backend, and the run's counters."""
        checks.validate_physics(config)
        check_threads(config.run.threads, threads_field)
        check_mappings(config)
        self.config = config
        self.dim = int(config.run.dimensions)
        self.rng = np.random.default_rng(config.run.seed)
        #: the nutrient field of Monod growth (nutrient.kind = "monod"), else None; refuses an
        #: unstable diffusion step here, before any kernel is compiled
        self.nutrient = NutrientField(config) if config.nutrient.kind != "none" else None
        self.exited = 0  # cells removed through the channel's open ends since this Simulation was built
        #: 3D: {"step", "t", "n"} at the first check (every CHECK_EVERY steps) that found a cell out
        #: of the first layer (axis wholly above z = 1 d, :mod:`sessile.analysis.measures.layers`)
        self.first_extrusion: dict | None = None
        self.step = 0
        self.t0 = 0.0  # simulated time at step 0
        self.writers: list = []
        self._stop_requested = False
        self.interrupted = False  # set when a run was stopped by Ctrl-C (SIGINT)
        self.emptied = False  # set when a run stopped because every cell had left the channel
        self._write_every: tuple = ()  # frame intervals in steps of the attached writers (set by run)
        self.wall_time = 0.0  # wall time of the last run() [s], kernel compilation excluded
        self.particle_steps = 0  # sum over the steps of the last run() of N
        self.particle_substeps = 0  # the same, times the sub-steps of each step

    def _open_backend(self, backend: str | None) -> None:
        """Get the backend (with the walls and the dynamics of the physics; it refuses what it
        cannot run with one InputError line) and an empty state."""
        config = self.config
        run = config.run
        self.backend = get_backend(backend or run.backend, physics=config.engine_physics(), skin=run.skin,
                                   threads=run.threads, dimensions=self.dim)
        self._exits = config.walls.kind == "channel" and config.walls.length is not None
        if self._exits and not (hasattr(self.backend, "leaving") and hasattr(self.backend, "remove")):
            raise InputError(f"walls.length = {config.walls.length:g}: the {self.backend.name} backend cannot "
                             "remove the cells that leave the channel (no leaving/remove); use run.backend = 'cpu'")
        self.state = self.backend.allocate(64)

    def _start(self, rate2: float) -> None:
        """The stepper of the loaded state, whose forces (bound ``rate2``) are evaluated."""
        self.stepper = Stepper(self.config, self.backend, self.state, rate2=rate2,
                               clock=lambda: (self.step, self.t))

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

    @property
    def mean_substeps(self) -> float:
        """Mean number of sub-steps per step since the simulation was built."""
        return self.stepper.mean_substeps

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
            split[missing] = draw_split(self.config.growth, self.rng, int(missing.sum()))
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
    def from_trajectory(cls, path, *, backend: str | None = None, threads: int | None = None) -> "Simulation":
        """Continue the run stored in the trajectory ``path`` from its last frame, with its
        stored configuration (``threads``: another numba thread count).

        Attach ``TrajectoryOutput(path, resume=True)`` to keep the trajectory growing in
        place. With the same backend, and the same thread count (CPU) or the same device
        (CUDA), the continued run equals an uninterrupted one bit for bit.
        """
        from .io.trajectory import Trajectory

        config = stored_config(path)
        if threads is not None:
            check_threads(threads, "threads")
            config.run.threads = threads
        with Trajectory(path) as traj:
            if len(traj) == 0:
                raise InputError(f"{path}: has no complete frame to resume from")
            if traj.dim != config.run.dimensions:
                raise InputError(f"{path}: a {traj.dim}D trajectory, but its config has run.dimensions = "
                                 f"{config.run.dimensions}")
            colony = traj.frame(-1)
            check_resumed_walls(colony, config, path)
            force, torque = traj.extra(-1, "force"), traj.extra(-1, "torque")
            # the contact pressure of the last evaluation, stored with a pressure law (growth reads it)
            stored = {"pressure": traj.extra(-1, "pressure")} if "pressure" in traj.extra_names else {}
            if config.nutrient.kind != "none":  # each cell's Monod factor of the field's last update
                if "monod" not in traj.extra_names:
                    raise InputError(f"{path}: nutrient.kind = {config.nutrient.kind!r} but the frames store no "
                                     "Monod factors (extra/monod)")
                stored["monod"] = traj.extra(-1, "monod")
            orientation = traj.extra(-1, ORIENTATION[traj.dim][0])
            state = traj.state(-1)
        sim = cls.__new__(cls)
        sim._configure(config, f"{path}: run.threads (stored; give threads to change it)")
        if sim.nutrient is not None:
            sim.nutrient.load_state(state.get(NUTRIENT_KEY, {}), f"{path}: state.{NUTRIENT_KEY}")
        sim._open_backend(backend)
        # the integrated orientation itself, not one computed from u: theta is unwrapped, and
        # cos/sin of a wrapped angle differ in the last bit (3D: the quaternion q); the axis is
        # the frame's u
        sim._load(colony, force=force, torque=torque, **{ORIENTATION[sim.dim][1]: orientation}, **stored)
        sim.step = int(state["step"])
        sim.t0 = float(state.get("t0", 0.0))
        sim.rng.bit_generator.state = state["rng"]
        sim.next_id = int(state["next_id"])
        sim.first_extrusion = state.get("first_extrusion")
        sim.backend.rebuild(sim.state, sort=False)  # keep the slot order of the frame
        sim._start(rate2=float(state.get("rate2", 0.0)))
        return sim

    #: The same as :meth:`from_trajectory`.
    resume = from_trajectory

    def resume_state(self) -> dict:
        """The JSON-able part of the dynamic state that is not in the Colony arrays."""
        state = {"step": self.step, "t0": self.t0, "rng": self.rng.bit_generator.state,
                 "next_id": self.next_id, "rate2": self.stepper.rate2}
        if self.dim == 3:
            state["first_extrusion"] = self.first_extrusion
        if self.nutrient is not None:
            state[NUTRIENT_KEY] = self.nutrient.to_state()
        return state

    # ------------------------------------------------------------------ output
    def attach(self, writer: Writer) -> None:
        """Add a writer (:class:`~sessile.writers.Writer`, e.g. :class:`TrajectoryOutput` or a
        subclass of :class:`~sessile.writers.WriterBase`); it fires every ``writer.interval``.
        An object without the protocol is refused (InputError naming its type)."""
        check_writer(writer)
        self.writers.append(writer)

    def colony(self, arrays: dict | None = None) -> Colony:
        """The current snapshot (copies of the live slots); ``arrays``: a fresh
        ``backend.snapshot`` of the current state to build it from."""
        a = self.backend.snapshot(self.state) if arrays is None else arrays
        # omega: (N,) in 2D -> (N, 1); (N, 3) in 3D (N = 0 once a channel has emptied)
        return Colony(x=a["x"], u=a["u"], length=a["length"], id=a["id"], parent=a["parent"],
                      l_split=a["l_split"], v=a["v"], omega=a["omega"].reshape(len(a["length"]), ROTATIONS[self.dim]),
                      birth_time=a["birth_time"],
                      t=self.t, step=self.step, diameter=self.config.physics.diameter)

    # ------------------------------------------------------------------ one step
    def _advance(self) -> tuple:
        """One step of length dt; returns (divisions, exits): the division events (new ids,
        parents, mother ids) or None, and the ids of the cells that left the channel or None."""
        self.stepper.advance()
        following = self.step + 1
        if following % CHECK_EVERY == 0 or any(following % e == 0 for e in self._write_every):
            self.stepper.check_state()  # before the step counts: a blow-up leaves step at the last good one
        self.step += 1
        n_before = self.n
        divisions = self._divide()
        exits = self._remove_exits() if self._exits else None
        if self.dim == 3 and self.first_extrusion is None and self.step % CHECK_EVERY == 0:
            self._note_extrusion()
        if self.step % SORT_EVERY == 0 or (SORT_GROWTH and self.n >= SORT_MIN_CELLS
                                            and _sort_bucket(self.n) > _sort_bucket(n_before)):
            self.backend.rebuild(self.state, sort=True)
        if self.nutrient is not None and self.step % self.config.nutrient.every == 0:
            self._update_nutrient()
        return divisions, exits

    def _update_nutrient(self) -> None:
        """Advance the nutrient field by nutrient.every steps with the cells' uptake, and give
        each cell its Monod factor in the new field (docs/model.md, "Nutrient-limited growth");
        at a step fixed by the step count alone, so a resumed run updates where the first did."""
        a = self.backend.snapshot(self.state, ("x", "u", "length"), copy=False)
        self.backend.set_monod(self.state, self.nutrient.update(a["x"], a["u"], a["length"]))

    def _note_extrusion(self) -> None:
        """Record step, time and N the first time a cell is out of the first layer (3D)."""
        from .analysis.measures.layers import out_of_first_layer

        a = self.backend.snapshot(self.state, ("x", "u", "length"), copy=False)
        if np.any(out_of_first_layer(a["x"], a["u"], a["length"], self.config.physics.diameter)):
            self.first_extrusion = {"step": self.step, "t": self.t, "n": self.n}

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
        new_split = draw_split(g, self.rng, 2 * k)
        new_ids = np.arange(self.next_id, self.next_id + 2 * k, dtype=np.int64)
        self.next_id += 2 * k
        mother_ids = self.backend.divide(self.state, mothers, fraction, new_split, new_ids, self.t)
        return new_ids, np.repeat(mother_ids, 2), mother_ids

    def _emit(self, events, writers) -> None:
        divisions, exits = events
        if exits is not None:
            for w in writers:
                w.add_exits(exits, np.full(exits.size, self.t))
        if divisions is None:
            return
        new_ids, parents, mother_ids = divisions
        for w in writers:
            w.add_lineage(new_ids, parents, np.full(new_ids.size, self.t))
            w.add_divisions(mother_ids, np.full(mother_ids.size, self.t))

    def _write(self, writers) -> None:
        self.stepper.check_state()  # a frame is committed only if it passes the blow-up checks
        for w in writers:
            w.write(self)

    # ------------------------------------------------------------------ run control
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
        7. with a nutrient field, every nutrient.every steps advance it and update each cell's
           Monod factor (:meth:`_update_nutrient`);
        8. fire writers whose interval has elapsed.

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
            for w in self.writers:
                w.open(self)
                opened.append(w)
                if not w.resume:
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
                if self.n == 0:  # only a channel's open ends remove cells
                    log.warning("step %d (t = %.4g): every cell has left the channel through its open ends; "
                                "the run ends here", self.step, self.t)
                    self.emptied = True
                    break
                events = self._advance()
                particle_steps += self.n
                particle_substeps += self.n * self.stepper.last_substeps
                self._emit(events, self.writers)
                due = [w for w in self.writers if self.step % every[id(w)] == 0]
                if due:
                    self._write(due)
                    last_written = self.step
                if not bar.disable and self.step % 50 == 0:
                    elapsed = _time.perf_counter() - start_wall
                    bar.n = min(bar_value(), bar_total)
                    bar.set_postfix_str(f"N={self.n} t={self.t:.3f} sub={self.stepper.last_substeps} "
                                        f"{particle_steps / max(elapsed, 1e-9):.3g} p-steps/s", refresh=False)
                    bar.refresh()
                if self._stop_requested:
                    # INFO: the caller reads self.interrupted and says so (the command line in one line)
                    log.info("interrupted at step %d (t = %.4g); writing the last frame", self.step, self.t)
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
