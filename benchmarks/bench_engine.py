"""Engine benchmarks: particle-steps per second, list/force split, and growth wall time.

    python benchmarks/bench_engine.py              # full sizes (1e3, 1e4, 1e5), 1 and 2 threads
    python benchmarks/bench_engine.py --smoke      # tiny sizes, seconds (run in CI by the tests)
    python benchmarks/bench_engine.py --grow 10000 100000

Dense colonies for the step benchmark are packed patches of aligned, touching rods
(:func:`sessile.analysis.synthetic.planted_domains`), relaxed for a few steps; the
step loop then runs the full engine (growth, forces, list upkeep, divisions).
"""
from __future__ import annotations

import argparse
import json
import platform
import time

import numba
import numpy as np

from sessile import Colony, load_config
from sessile.analysis.synthetic import patches_for_cells, planted_domains
from sessile.simulation import Simulation


def dense_colony(n_cells: int, seed: int = 0, rate: float = 2 * np.log(2)):
    """Packed patches of touching rods, moving with the affine expansion v = alpha (x - c) / 2
    of a dense, exponentially growing colony (so the run does not start with a shock)."""
    n_side = patches_for_cells(n_cells)
    c, _ = planted_domains(n_side=n_side, seed=seed)
    v = 0.5 * rate * (c.x - c.x.mean(axis=0))
    return Colony(x=c.x, u=c.u, length=c.length, v=v)  # l_split drawn by the simulation


def bench_steps(n_cells: int, threads: int, steps: int, substeps="auto", preset: str = "default") -> dict:
    numba.set_num_threads(threads)
    cfg = load_config(overrides={"run": {"threads": threads, "substeps": substeps}}, preset=preset)
    sim = Simulation(cfg, colony=dense_colony(n_cells))
    sim.run(steps=20, progress=False)  # relax and warm up
    n0 = sim.n
    t0 = time.perf_counter()
    sim.run(steps=steps, progress=False)
    wall = time.perf_counter() - t0
    # split: time one list build and one force evaluation on the final state
    s, b = sim.state, sim.backend
    reps = 5
    t1 = time.perf_counter()
    for _ in range(reps):
        b.rebuild(s, sort=False)
    t_list = (time.perf_counter() - t1) / reps
    t1 = time.perf_counter()
    for _ in range(reps):
        b.compute_forces(s)
    t_force = (time.perf_counter() - t1) / reps
    return {
        "cells": int(n0), "threads": threads, "steps": steps, "wall_s": round(wall, 4),
        "particle_steps_per_s": sim.particle_steps / wall,
        "rebuilds_per_step": b.rebuilds / max(sim.step, 1), "mean_substeps": round(sim.mean_substeps, 3),
        "list_build_ms": 1e3 * t_list, "force_eval_ms": 1e3 * t_force,
        "mean_neighbours": float(s.nbr_count[: s.n].mean()),
    }


def bench_grow(n_cells: int, threads: int | None = None, preset: str = "default") -> dict:
    if threads:
        numba.set_num_threads(threads)
    cfg = load_config(overrides={"run": {"threads": threads}} if threads else None, preset=preset)
    sim = Simulation(cfg)
    t0 = time.perf_counter()
    sim.run(until_cells=n_cells, progress=False)
    wall = time.perf_counter() - t0
    return {"target": n_cells, "cells": sim.n, "t": round(sim.t, 4), "steps": sim.step, "wall_s": round(wall, 3),
            "particle_steps": sim.particle_steps, "particle_steps_per_s": sim.particle_steps / wall,
            "mean_substeps": round(sim.mean_substeps, 3), "threads": numba.get_num_threads()}


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--smoke", action="store_true", help="tiny sizes for CI")
    ap.add_argument("--sizes", type=int, nargs="*", default=[1_000, 10_000, 100_000])
    ap.add_argument("--threads", type=int, nargs="*", default=[1, 2])
    ap.add_argument("--grow", type=int, nargs="*", default=None, help="targets for the growth benchmark")
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--substeps", default="1",
                    help="sub-steps for the step benchmark: 1 (default, cost of one step of dt) or 'auto'")
    ap.add_argument("--preset", default="default", help="config preset: default (fitted) or thesis (§2.3)")
    args = ap.parse_args(argv)
    if args.smoke:
        sizes, threads, grow = [200], [1], [200]
    else:
        sizes, threads = args.sizes, args.threads
        grow = args.grow if args.grow is not None else [10_000, 100_000]
    print(f"# {platform.processor() or platform.machine()}, {numba.config.NUMBA_NUM_THREADS} hardware threads, "
          f"numba {numba.__version__}")
    results = []
    for n in sizes:
        for th in threads:
            steps = args.steps or (20 if args.smoke else 200)  # the colony grows ~30 % in 200 steps
            r = bench_steps(n, th, steps, args.substeps if args.substeps == "auto" else int(args.substeps),
                            preset=args.preset)
            results.append({"bench": "steps", "preset": args.preset, **r})
            print(json.dumps(results[-1]))
    for n in grow:
        r = bench_grow(n, preset=args.preset)
        results.append({"bench": "grow", "preset": args.preset, **r})
        print(json.dumps(results[-1]))
    return results


if __name__ == "__main__":
    main()
