"""A growing colony against the fixed-size step benchmark, in the same run.

    python benchmarks/bench_growth.py --cells 100000 --preset thesis --threads 1
    python benchmarks/bench_growth.py --cells 40000 --threads 1        # the fitted default (see below)
    python benchmarks/bench_growth.py --cells 100000 --preset default --threads 2 --max-overlap 1.0 --repeats 4
                                                                       # the default at 1e5
    python benchmarks/bench_growth.py --smoke                          # tiny, seconds (run by the tests)

For each repeat (the order of growth and packed bench swapped every other repeat, so that a
drift of the machine's load hits them alike):

1. **grow**: 2 -> N cells (``bench_engine.bench_grow``): particle-sub-steps/s and the
   share of the time in drift, list upkeep, forces, division and re-sorts;
2. **packed**: ``bench_engine.bench_steps`` at N cells, the packed patches of aligned rods
   the step benchmark uses, with the preset's cell lengths (one sub-step per step, as there);
3. **grown**: the same number of fixed-size steps continued on the grown colony of (1),
   sub-steps as the run chooses them, counted;
4. with ``--old-packed``, **packed_old**: (2) on the former packed colony (2-3 d rods for
   every preset), for comparison with figures measured on it.

Each row gives the contacts per cell (pairs whose axes are closer than d, i.e. the
Hertz law is active, over N: half the mean contact number) of the state it timed:
the packed patches have 0.2-0.6 contacts per cell (thesis, default), a grown colony ~2.6,
but the force kernel is branch-free (a pair whose bounding circles meet costs the same
whether or not it touches), so the cost per cell follows the pairs per cell, which the cell
lengths and the compression set, not the contacts (docs/performance.md, "Known limits").

Without a growth law a compressed preset cannot be grown far at run.dt = 1e-3 with its own
run.max_overlap = 0.5 d (the length fit, ``--preset k12-lengths``: ~4.9x10^4 cells; docs/model.md,
compression); ``--max-overlap 1.0`` lets it reach 10^5 (largest overlap there about 0.52 d). The
default's pressure law stalls its core and reaches 10^6 within 0.5 d (``bench_large.py``).
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numba

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_engine  # noqa: E402  (the step and growth benchmarks themselves)

from sessile.simulation import Simulation  # noqa: E402


def grown_steps(n_cells: int, threads: int, steps: int, preset: str, max_overlap: float | None = None
                ) -> tuple[dict, dict]:
    """Grow 2 -> n_cells (timed, with the time shares), then time ``steps`` more steps of the grown colony.
    ``max_overlap`` overrides run.max_overlap (the fitted default passes 0.5 d near 4.9x10^4 cells)."""
    extra = {} if max_overlap is None else {"max_overlap": max_overlap}
    sim = Simulation(bench_engine._config(threads, preset, "cpu", **extra))
    timings = sim.backend.profile(sim.state)
    t0 = time.perf_counter()
    sim.run(until_cells=n_cells, progress=False)
    wall = time.perf_counter() - t0
    grow = {"cells": sim.n, "wall_s": round(wall, 3), "particle_substeps_per_s": sim.particle_substeps / wall,
            "particle_steps_per_s": sim.particle_steps / wall, "mean_substeps": round(sim.mean_substeps, 3),
            "share": {k: round(v / wall, 3) for k, v in timings.items()},
            "contacts_per_cell": round(bench_engine.contacts_per_cell(sim), 3)}
    grow["share"]["other"] = round(1.0 - sum(timings.values()) / wall, 3)
    n0 = sim.n
    t0 = time.perf_counter()
    sim.run(steps=steps, progress=False)
    wall = time.perf_counter() - t0
    fixed = {"cells": n0, "steps": steps, "wall_s": round(wall, 3),
             "particle_substeps_per_s": sim.particle_substeps / wall,
             "mean_substeps": round(sim.mean_substeps, 3),
             "contacts_per_cell": round(bench_engine.contacts_per_cell(sim), 3)}
    return grow, fixed


def packed_steps(n_cells: int, threads: int, steps: int, preset: str, old: bool = False) -> dict:
    r = bench_engine.bench_steps(n_cells, threads, steps, substeps=1, preset=preset, old_colony=old)
    cfg = bench_engine._config(threads, preset, "cpu", substeps=1)
    sim = Simulation(cfg, colony=bench_engine.dense_colony(n_cells, cfg, old=old))
    sim.run(steps=20, progress=False)  # the state the step benchmark starts timing from
    return {"cells": r["cells"], "steps": steps, "wall_s": r["wall_s"],
            "particle_substeps_per_s": r["particle_steps_per_s"], "mean_substeps": 1.0,
            "contacts_per_cell": round(bench_engine.contacts_per_cell(sim), 3)}


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cells", type=int, default=100_000)
    ap.add_argument("--preset", default="thesis", help="config preset: thesis (grows to 1e5) or default")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--steps", type=int, default=200, help="fixed-size steps of the packed and grown benches")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--max-overlap", type=float, default=None,
                    help="run.max_overlap of the growth run [d]; 1.0 lets the fitted default reach 1e5 cells")
    ap.add_argument("--old-packed", action="store_true",
                    help="also time the former packed bench of 2-3 d rods for every preset")
    ap.add_argument("--smoke", action="store_true", help="tiny sizes (seconds)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.cells, args.steps, args.repeats = 300, 10, 1
    print(f"# {numba.config.NUMBA_NUM_THREADS} hardware threads, numba {numba.__version__}, "
          f"preset {args.preset}, {args.threads} thread(s)", flush=True)
    names = ["grow", "grown", "packed"] + (["packed_old"] if args.old_packed else [])
    rows = []
    for rep in range(args.repeats):
        jobs = ["grow", "packed"] + (["packed_old"] if args.old_packed else [])
        if rep % 2:  # reverse the order, so that a drift of the machine's speed hits all alike
            jobs.reverse()
        got = {}
        for job in jobs:
            if job == "grow":
                got["grow"], got["grown"] = grown_steps(args.cells, args.threads, args.steps, args.preset,
                                                        args.max_overlap)
            else:
                got[job] = packed_steps(args.cells, args.threads, args.steps, args.preset, old=job == "packed_old")
        for name in names:
            rows.append({"bench": name, "repeat": rep, "preset": args.preset, "threads": args.threads, **got[name]})
            print(json.dumps(rows[-1]), flush=True)
    rate = {name: statistics.median(r["particle_substeps_per_s"] for r in rows if r["bench"] == name)
            for name in names}
    summary = {"bench": "summary", **{f"grow_over_{k}": round(rate["grow"] / rate[k], 3) for k in names[1:]},
               **{f"{k}_Msubsteps_per_s": round(v / 1e6, 3) for k, v in rate.items()}}
    rows.append(summary)
    print(json.dumps(summary), flush=True)
    return rows


if __name__ == "__main__":
    main()
