"""Wall time to grow a colony to N cells in each mode of the engine.

    python benchmarks/bench_modes.py                          # 2 -> 10^4 cells, all modes, 1 thread
    python benchmarks/bench_modes.py --modes 2d 3d --cells 5000 --threads 2
    python benchmarks/bench_modes.py --smoke                  # 2 -> 60 cells (run by the tests)

Every mode runs the real driver (:class:`sessile.simulation.Simulation`, two seed cells,
automatic sub-steps, no output) with the fitted default physics unless the mode says
otherwise; kernel compilation is excluded (``sim.wall_time``):

- ``2d``: the default 2D inertial model;
- ``thesis``: the same with the literal §2.3 parameters (``--preset thesis``);
- ``3d``: ``run.dimensions = 3`` on the substrate (``[walls] kind = "substrate"``, g = 1,
  mu_cw = 0.8);
- ``overdamped``: ``physics.dynamics = "overdamped"`` (v = F/zeta_t, omega = T/zeta_r,
  sub-steps under dt lambda <= 1), the default zeta.

Each row: cells reached, simulated time t [sqrt(d/g)], steps, the mean sub-steps per step
(the time step is run.dt / that; also weighted by N, as the cost is), particle-steps/s and
particle-sub-steps/s, the wall time [s], and where a run stopped early (a blow-up, or
--limit seconds of wall time; then the wall time to N extrapolated from the rate of the last
10 % of the cells, scaled with N, is ``wall_s_estimate``: a lower bound where the sub-step
count keeps rising).
"""
from __future__ import annotations

import argparse
import json
import time

import numba

from sessile import load_config
from sessile.errors import BlowUpError
from sessile.simulation import Simulation

MODES = {
    "2d": ("default", {}),
    "thesis": ("thesis", {}),
    "3d": ("default", {"run": {"dimensions": 3}, "walls": {"kind": "substrate"}}),
    "overdamped": ("default", {"physics": {"dynamics": "overdamped"}}),
}


def _merge(a: dict, b: dict) -> dict:
    out = {k: dict(v) for k, v in a.items()}
    for k, v in b.items():
        out.setdefault(k, {}).update(v)
    return out


def grow(mode: str, cells: int, threads: int | None, seed: int, limit: float | None) -> dict:
    preset, over = MODES[mode]
    run = {"seed": seed}
    if threads:
        run["threads"] = threads
    sim = Simulation(load_config(preset=preset, overrides=_merge({"run": run}, over)))
    stopped = None
    elapsed = 0.0
    psteps = psubsteps = 0  # summed over the run() calls (each reports its own)
    marks = []  # (wall s, cells) after each chunk, for the estimate
    t0 = time.perf_counter()
    try:
        while sim.n < cells:
            target = min(cells, max(sim.n + 1, int(sim.n * 1.1)))
            sim.run(until_cells=target, progress=False)
            elapsed += sim.wall_time
            psteps += sim.particle_steps
            psubsteps += sim.particle_substeps
            marks.append((elapsed, sim.n))
            if limit is not None and elapsed > limit and sim.n < cells:
                stopped = f"wall-time limit {limit:g} s"
                break
    except BlowUpError as exc:
        stopped = str(exc).split(". ", 1)[0]
        # run() records the failed chunk's time and particle steps too (in its finally)
        elapsed += sim.wall_time
        psteps += sim.particle_steps
        psubsteps += sim.particle_substeps
    total = time.perf_counter() - t0
    row = {"mode": mode, "preset": preset, "target": cells, "cells": sim.n, "t": round(sim.t, 4),
           "steps": sim.step, "mean_substeps": round(sim.mean_substeps, 3),
           "wall_s": round(elapsed, 3), "wall_s_with_python": round(total, 3),
           "particle_steps_per_s": psteps / max(elapsed, 1e-12),
           "particle_substeps_per_s": psubsteps / max(elapsed, 1e-12),
           # the sub-steps per step weighted by N (the late, large steps dominate the cost)
           "substeps_per_particle_step": round(psubsteps / max(psteps, 1), 3),
           "threads": numba.get_num_threads()}
    if stopped:
        row["stopped"] = stopped
        if len(marks) >= 2 and sim.n < cells and "limit" in stopped:
            (w0, n0), (w1, n1) = marks[-2], marks[-1]
            # cells grow exponentially in t, and the cost of a step grows with N: with the
            # wall time per doubling T at size n1 scaling as n, the rest from n1 to the target
            # is T (cells - n1) / (n1 ln 2) (a lower bound where the sub-step count rises too)
            import math

            per_doubling = (w1 - w0) / max(math.log2(n1 / n0), 1e-12)
            row["wall_s_estimate"] = round(w1 + per_doubling * (cells - n1) / (n1 * math.log(2)), 1)
    return row


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--modes", nargs="+", default=list(MODES), choices=list(MODES))
    ap.add_argument("--cells", type=int, default=10_000)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--limit", type=float, default=None, help="stop a mode after this many seconds of wall time")
    ap.add_argument("--smoke", action="store_true", help="2 -> 60 cells")
    args = ap.parse_args(argv)
    if args.smoke:
        args.cells = 60
    rows = []
    for mode in args.modes:
        rows.append(grow(mode, args.cells, args.threads, args.seed, args.limit))
        print(json.dumps(rows[-1]), flush=True)
    return rows


if __name__ == "__main__":
    main()
