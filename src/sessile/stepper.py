"""Integration of one step of length run.dt: the sub-step count, the stability limit, the
state checks, and the diagnosis of a blow-up (unstable integration or a compressed colony).

:class:`Stepper` owns no run control: the :class:`~sessile.simulation.Simulation` asks it to
advance, then divides, removes the cells that left a channel, writes frames and decides when
to stop. It reaches the state only through the Backend protocol.
"""
from __future__ import annotations

import logging
import math
from typing import Callable

from . import checks
from .config import Config
from .engine.warmup import NOTICE_AFTER, compile_with_notice
from .errors import BlowUpError

__all__ = ["Stepper", "STABILITY_TARGET", "COMPRESSED_FRACTION"]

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


class Stepper:
    """Advances a backend's state by whole steps of run.dt, split into sub-steps.

    Parameters
    ----------
    config : Config
        The run's configuration (physics, growth, run).
    backend, state
        The compute backend and its loaded state (forces of the starting state evaluated).
    rate2 : float
        The contact bound of that evaluation: omega_max^2 [g/d] (inertial) or lambda_max
        [sqrt(g/d)] (overdamped); negative or infinite for a state too stiff to bound.
    clock : callable
        ``clock() -> (step, t)``: the step number and simulated time [sqrt(d/g)] that messages name.

    The blow-up bounds never go below the starting state's own speed and spread; a starting
    state that already needs more than ``checks.MAX_SUBSTEPS`` sub-steps is refused here.
    """

    def __init__(self, config: Config, backend, state, *, rate2: float, clock: Callable[[], tuple[int, float]]):
        self.config = config
        self.backend = backend
        self.state = state
        self.rate2 = float(rate2)
        self._clock = clock
        self.overdamped = config.physics.dynamics == "overdamped"
        self.substeps_taken = 0
        self.steps_taken = 0
        self.last_substeps = 1
        self.last_overlap = 0.0  # largest overlap of the last evaluation [d]
        self._warned_unstable = False
        # "auto" sizes a step by the stiffest contact of the last evaluation, so a contact that
        # forms during the step is first met at that sub-step length: never longer than the
        # velocity-Verlet limit dt * omega = 2 for a light contact (REFERENCE_OVERLAP between the
        # two smallest daughters), which every growing colony has. 1 at the default dt = 1e-3;
        # at dt = 1e-2 (12 sub-steps needed on average) "auto" blew up at N ~ 17 without it.
        self.substep_floor = 1
        if not self.overdamped:
            reference = checks.estimated_substeps(config) * STABILITY_TARGET  # dt * omega of that contact
            if math.isfinite(reference):
                self.substep_floor = max(1, math.ceil(reference / 2.0))
        # the first call compiles the check's kernel (~1.5 s, once after an install)
        extent = []
        compile_with_notice(lambda: extent.append(backend.extent(state)), "blow-up checks", NOTICE_AFTER)
        self.reference = extent[0]
        self.contact_speed = checks.contact_speed(config)  # the same for every check of this run
        self.substeps()  # a starting state that already needs too many sub-steps fails here

    @property
    def dt(self) -> float:
        return self.config.run.dt

    @property
    def mean_substeps(self) -> float:
        """Mean number of sub-steps per step since the stepper was built."""
        return self.substeps_taken / max(self.steps_taken, 1)

    def _where(self) -> tuple[int, float, int]:
        step, t = self._clock()
        return step, t, self.state.n

    def stability(self, h: float) -> float:
        """h omega_max (inertial, velocity Verlet: stable below 2) or h lambda_max (overdamped,
        forward Euler: monotone below 1, stable below 2) for a sub-step of length h [sqrt(d/g)]."""
        if self.rate2 < 0:
            return math.inf
        return h * (self.rate2 if self.overdamped else math.sqrt(self.rate2))

    def substeps(self) -> int:
        """Sub-steps for the next step: run.substeps, or ("auto") the fewest that keep
        dt * omega_max (dt * lambda_max) per sub-step at the target, never below the floor;
        :class:`BlowUpError` above ``checks.MAX_SUBSTEPS``."""
        sub = self.config.run.substeps
        if sub != "auto":
            return sub
        target = checks.OVERDAMPED_TARGET if self.overdamped else STABILITY_TARGET
        need = self.stability(self.dt) / target
        if not need <= checks.MAX_SUBSTEPS:
            p = self.config.physics
            step, t, n = self._where()
            shown = f"{math.ceil(need)}" if math.isfinite(need) else "an unbounded number of"
            where = (f"step {step} (t = {t:.4g}, N = {n}): the contacts need {shown} sub-steps "
                     f"per step, above the cap of {checks.MAX_SUBSTEPS}: ")
            if self.overdamped:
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
        return max(self.substep_floor, math.ceil(need))

    def advance(self) -> None:
        """Integrate one step of length dt (move, grow, forces); :class:`BlowUpError` on
        non-finite positions or an overlap above run.max_overlap. Division is the caller's."""
        run = self.config.run
        nsub = self.substeps()
        if nsub != self.last_substeps:
            step, _, n = self._where()
            log.info("step %d (N = %d): %d sub-step(s) per step", step, n, nsub)
            self.last_substeps = nsub
        self.steps_taken += 1
        adaptive = self.overdamped and run.substeps == "auto"  # the next move is re-split anyway
        if adaptive:
            h = self._advance_overdamped(nsub)
        else:
            self.substeps_taken += nsub
            h = self.dt / nsub
            growth = 1.0 + self.config.growth.rate * h  # eq 3.11
            for _ in range(nsub):
                rep = self.backend.step(self.state, h, growth)
                if not rep.finite or rep.max_overlap > run.max_overlap:
                    self.blow_up(rep, h=h)
                self.rate2 = rep.max_rate2
                self.last_overlap = rep.max_overlap
        if not adaptive and self.stability(h) > 2.0 and not self._warned_unstable:
            # beyond the velocity-Verlet (forward-Euler) limit; "auto" catches up on the next step
            step, _, n = self._where()
            log.warning("step %d (N = %d): dt * %s = %.2g per sub-step exceeds the %s stability limit 2%s",
                        step, n, "lambda_max" if self.overdamped else "omega_max", self.stability(h),
                        "forward-Euler" if self.overdamped else "velocity-Verlet",
                        "" if run.substeps == "auto" else "; consider run.substeps = 'auto' or a smaller run.dt")
            self._warned_unstable = True

    def _advance_overdamped(self, nsub: int) -> float:
        """The sub-steps of one overdamped step with ``run.substeps = "auto"``; returns the last
        sub-step's length [sqrt(d/g)].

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
                self.blow_up(rep, h=h)
            self.rate2 = rep.max_rate2
            self.last_overlap = rep.max_overlap
            self.substeps_taken += 1
            rest -= h
            left -= 1
            if left > 0:
                need = rest * self.rate2 / checks.OVERDAMPED_TARGET
                if need > left:
                    if not need <= checks.MAX_SUBSTEPS:
                        self.substeps()  # raises the too-stiff error, naming the parameters
                    left = math.ceil(need)
        return h

    def check_state(self) -> None:
        """Stop with :class:`BlowUpError` when rods fly apart or move far faster than growth
        can push them (bounds of :func:`sessile.checks.frame_bounds`)."""
        try:
            checks.judge_extent(self.backend.extent(self.state), self.state.n, self.config,
                                reference=self.reference, contact=self.contact_speed)
        except BlowUpError as exc:
            self.blow_up(None, str(exc).split(": ", 1)[1])

    def blow_up(self, rep, what: str | None = None, h: float | None = None) -> None:
        """Stop the run: an unstable integration, or (an overlap above run.max_overlap reached
        by steps inside their stability limit) a colony compressed beyond the contact model.
        ``rep``: the backend's report of the sub-step (None for a failed state check);
        ``what``: the failure, if not read from ``rep``; ``h``: the length of the sub-step
        that overshot."""
        step, t, n = self._where()
        where = f"blow-up at step {step} (t = {t:.4g}, N = {n})"
        run = self.config.run
        if what is None and rep.finite and h is not None:
            # the evaluation before this sub-step sized it: within the limit (dt omega <= 2 in
            # velocity Verlet, dt lambda <= 2 in forward Euler), in a colony already compressed
            # to half the limit overlap, the overlap was not reached by an unstable step but by
            # the colony's growth pressure. Measured at the fitted default's stop near N = 5e4:
            # dt omega = 1.46-1.50, the overlap before 0.43-0.50; where one sub-step of a large
            # dt blew up: dt omega = 2.5-18 (overlaps before 0.05-0.42)
            stability = self.stability(h)
            creeping = self.last_overlap >= COMPRESSED_FRACTION * run.max_overlap
            if self.rate2 > 0.0 and stability <= 2.0 and creeping:
                p = self.config.physics
                cause, knob = self._compression_cause()
                raise BlowUpError(
                    f"{where}: overlap {rep.max_overlap:.3g} d > run.max_overlap = {run.max_overlap:g} "
                    f"with each sub-step inside its stability limit (dt * "
                    f"{'lambda' if self.overdamped else 'omega'} = {stability:.2g} < 2): the colony is compressed "
                    f"beyond the overlaps the contact model is meant for, not integrated unstably. {cause}; "
                    f"raise physics.stiffness = {p.stiffness:g} (overlaps scale as k_n^(-2/3)), {knob}, or raise "
                    "run.max_overlap if such overlaps are acceptable. No frame was written for this state.")
        if what is None:
            what = ("non-finite positions" if not rep.finite
                    else f"overlap {rep.max_overlap:.3g} d > run.max_overlap = {run.max_overlap:g}")
        remedy = ("use run.substeps = 'auto' or a smaller run.dt" if run.substeps != "auto"
                  else "use a smaller run.dt")
        raise BlowUpError(
            f"{where}: {what}. The integration is unstable: "
            f"the time step run.dt = {self.dt:g} is too large for physics.stiffness = "
            f"{self.config.physics.stiffness:g} (or a parameter drives the rods too hard); {remedy}. "
            f"No frame was written for this state.")

    def _compression_cause(self) -> tuple[str, str]:
        """What builds up the pressure of a compressed colony, and the parameter besides the
        stiffness that lowers it, for the message of :meth:`blow_up`."""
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
        g = self.config.growth
        law = ("limit growth by pressure (growth.pressure_law = 'power', the default)" if g.pressure_law == "none"
               else f"lower growth.p_stall = {g.p_stall:g}")
        return ("Its growth pressure rises with its radius (without a growth law the fitted default gets here "
                "near N = 1.8e4 in open growth; with its law it grows past 10^6, docs/model.md)",
                f"lower physics.drag = {p.drag:g}, {law}")
