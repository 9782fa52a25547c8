"""The 2D force kernel alone: the engine's blocked kernel against a pair-by-pair loop, same state.

    python benchmarks/bench_forces.py                            # grown and packed, 1e4 and 1e5 cells
    python benchmarks/bench_forces.py --cells 30000 --preset default
    python benchmarks/bench_forces.py --smoke                    # tiny, seconds (run by the tests)

For each state, one thread, serial kernels (one chunk), alternated ``--rounds`` times, best of 3:

- **blocked**: ``sessile.engine.cpu.kernels.forces_serial``, the engine's kernel (pairs staged
  into blocks and evaluated in a vectorised loop, docs/performance.md, "Vectorised pair blocks");
- **pair by pair**: :func:`pair_by_pair` below, the loop the engine ran before: each candidate
  pair evaluated by ``pair_force_2d`` as it is met. Its forces must equal the blocked kernel's
  bit for bit (``identical``; the frequency bound to 1e-12, summed in another order).

States: **grown**, a colony grown 2 -> N cells and re-sorted by bin (what users run; the
fitted default compresses past run.max_overlap near 4.9x10^4 cells, so use the thesis preset at
10^5); **packed**, the packed patches of ``bench_engine.py`` after its 20 relaxation steps.
Each row gives ns per cell per evaluation, list pairs and pairs in contact per cell.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_engine  # noqa: E402  (states and configs of the step benchmark)

from sessile.engine.cpu import kernels  # noqa: E402
from sessile.engine.cpu.device import pair_force_2d  # noqa: E402
from sessile.simulation import Simulation  # noqa: E402


# not cached: it inlines sessile.physics, and numba's cache would not see an edit there
# (the package's own kernels are stamped with a digest of those files, sessile.jit)
@njit(cache=False)
def pair_by_pair(n, pos, axis, half, vel, omega, mass_, inertia, nbr, count, law, drag, force, torque):
    """Contact forces, torques and drag of the list, one pair at a time in list order (no
    walls, one chunk): the engine's force loop before the blocks. Returns (max_overlap,
    max_rate2) as the engine's kernel does."""
    diameter = law[0]
    stiffness = law[1]
    radius = 0.5 * diameter
    buf = np.zeros((n, 3))
    max_overlap = 0.0
    max_rate2 = 0.0
    for i in range(n):
        xi = pos[i, 0]
        yi = pos[i, 1]
        for q in range(count[i]):
            j = nbr[i, q]
            if j <= i:
                continue
            rx = xi - pos[j, 0]
            ry = yi - pos[j, 1]
            reach = half[i] + half[j] + diameter
            if rx * rx + ry * ry >= reach * reach:
                continue
            fx, fy, ti, tj, overlap = pair_force_2d(i, j, pos, axis, half, vel, omega, mass_, law)
            if overlap <= 0.0:
                continue
            buf[i, 0] += fx
            buf[i, 1] += fy
            buf[i, 2] += ti
            buf[j, 0] -= fx
            buf[j, 1] -= fy
            buf[j, 2] += tj
            max_overlap = max(max_overlap, overlap)
            arm_i = half[i] + radius
            arm_j = half[j] + radius
            inv_m = 1.0 / mass_[i] + arm_i * arm_i / inertia[i] + 1.0 / mass_[j] + arm_j * arm_j / inertia[j]
            max_rate2 = max(max_rate2, 1.5 * stiffness * math.sqrt(overlap) * inv_m)
    for i in range(n):
        force[i, 0] = 0.0 + buf[i, 0] - drag * mass_[i] * vel[i, 0]
        force[i, 1] = 0.0 + buf[i, 1] - drag * mass_[i] * vel[i, 1]
        torque[i] = 0.0 + buf[i, 2] - drag * inertia[i] * omega[i]
    return max_overlap, max_rate2


def _state(kind: str, n_cells: int, preset: str) -> Simulation:
    if kind == "grown":
        sim = Simulation(bench_engine._config(1, preset, "cpu"))
        sim.run(until_cells=n_cells, progress=False)
        sim.backend.rebuild(sim.state, sort=True)
    else:
        cfg = bench_engine._config(1, preset, "cpu", substeps=1)
        sim = Simulation(cfg, colony=bench_engine.dense_colony(n_cells, cfg))
        sim.run(steps=20, progress=False)
    return sim


def _best(fn, n: int, reps: int) -> float:
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        best = min(best, (time.perf_counter() - t0) / reps)
    return 1e9 * best / n


def bench_state(kind: str, n_cells: int, preset: str, rounds: int, reps: int) -> dict:
    sim = _state(kind, n_cells, preset)
    b, s = sim.backend, sim.state
    n, r, nl = s.n, s.rods, s.nlist
    buffer = np.zeros((1, s.capacity, 3))
    force, torque = np.empty((n, 2)), np.empty(n)

    def blocked():
        return kernels.forces_serial(n, 1, r, nl.arrays, b.law, b.drag, buffer, 0.0)

    def reference():
        return pair_by_pair(n, r.pos, r.axis, r.half, r.vel, r.omega, r.mass, r.inertia, nl.nbr, nl.count, b.law,
                            b.drag, force, torque)

    stats, ref_stats = blocked(), reference()
    # the frequency bound is the same quantity summed in another order (kernels._chunk_forces)
    identical = (stats[0] == ref_stats[0] and math.isclose(stats[1], ref_stats[1], rel_tol=1e-12)
                 and np.array_equal(r.force[:n], force) and np.array_equal(r.torque[:n], torque))
    times = {"blocked": [], "pair_by_pair": []}
    for _ in range(rounds):
        times["blocked"].append(_best(blocked, n, reps))
        times["pair_by_pair"].append(_best(reference, n, reps))
    row = {"bench": "forces", "state": kind, "preset": preset, "cells": int(n),
           "list_pairs_per_cell": round(float(nl.count[:n].sum()) / (2 * n), 3),
           "contacts_per_cell": round(bench_engine.contacts_per_cell(sim), 3),
           "blocked_ns_per_cell": round(min(times["blocked"]), 1),
           "pair_by_pair_ns_per_cell": round(min(times["pair_by_pair"]), 1), "identical": bool(identical)}
    row["blocked_over_pair_by_pair"] = round(row["blocked_ns_per_cell"] / row["pair_by_pair_ns_per_cell"], 3)
    return row


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cells", type=int, nargs="+", default=[10_000, 100_000])
    ap.add_argument("--preset", default="thesis", help="config preset (thesis grows to 1e5; default to ~4.9e4)")
    ap.add_argument("--states", nargs="+", default=["grown", "packed"], choices=["grown", "packed"])
    ap.add_argument("--rounds", type=int, default=4, help="alternations of the two kernels")
    ap.add_argument("--reps", type=int, default=10, help="evaluations per timing")
    ap.add_argument("--smoke", action="store_true", help="tiny sizes (seconds)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.cells, args.rounds, args.reps = [600], 1, 2
    rows = []
    for n_cells in args.cells:
        for kind in args.states:
            rows.append(bench_state(kind, n_cells, args.preset, args.rounds, args.reps))
            print(json.dumps(rows[-1]), flush=True)
    return rows


if __name__ == "__main__":
    main()
