"""3D engine benchmarks: particle-steps/s of the 3D CPU backend against the 2D one at the same N,
and a colony grown on the substrate (time to N, first extrusion into a second layer).

    python benchmarks/bench_engine3d.py                 # N = 1000 and 4000; growth 2 -> 2000 on the substrate
    python benchmarks/bench_engine3d.py --smoke         # tiny sizes, seconds
    python benchmarks/bench_engine3d.py --sizes 2000 --grow 0 --threads 1 2

**Same N, same cells.** The 2D colony is grown by the 2D driver (:class:`sessile.simulation.Simulation`,
fitted default); the 3D run starts from that very colony laid on the substrate (z = d/2 minus
the Hertz sag of each cell, u_z = 0), with gravity and mu_cw = 0.8. Both backends then run
``--steps`` steps of dt = 1e-3 with growth and divisions (random draws as the driver makes
them), one sub-step per step, best of ``--repeats`` runs each (the machine may be shared);
kernel compilation happens before any timer starts. The 3D
figure includes the two substrate contacts of every cell.

**Growth on the substrate.** Two flat seed cells (length 3, random in-plane orientations,
centres 4 d apart), fitted default physics, gravity g = 1 and mu_cw = 0.8, automatic
sub-steps (n = ceil(dt omega_max / 1.5), as the driver). Reports the wall time, the mean
sub-step count, and the cell number at the first extrusion: the first cell whose axis lies
wholly above z = 1 d.
"""
from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from types import SimpleNamespace

import numba
import numpy as np

from sessile import Colony, load_config
from sessile.engine.cpu.backend import CPUBackend
from sessile.seeding import draw_split
from sessile.engine.cpu3d.backend import CPU3DBackend, substrate_walls, warm_up
from sessile.physics import bodies
from sessile.simulation import Simulation
from sessile.stepper import STABILITY_TARGET


def lift(colony: Colony, stiffness: float) -> Colony:
    """A 2D colony laid on the substrate: z = d/2 - (m g / 2 k)^(2/3), u_z = 0, omega along z."""
    n = colony.n
    m = bodies.mass(colony.length, 1.0, 1.0)
    z = 0.5 - (0.5 * m / stiffness) ** (2.0 / 3.0)
    return Colony(x=np.column_stack([colony.x, z]), u=np.column_stack([colony.u, np.zeros(n)]),
                  length=colony.length, id=colony.id, parent=colony.parent, l_split=colony.l_split,
                  v=np.column_stack([colony.v, np.zeros(n)]),
                  omega=np.column_stack([np.zeros((n, 2)), colony.omega[:, 0]]), birth_time=colony.birth_time)


def backend_3d(cfg, threads, friction_wall=0.8):
    p = cfg.physics.model_dump()
    p["friction_wall"] = friction_wall
    return CPU3DBackend(SimpleNamespace(**p), skin=cfg.run.skin, threads=threads, walls=substrate_walls())


def _timed_steps(backend, state, cfg, steps, rng, next_id, substeps=1):
    """``steps`` steps of dt, each as ``substeps`` sub-steps of dt/substeps (growth per
    sub-step, divisions after each step, as the driver); returns (particle-sub-steps/s, wall)."""
    dt = cfg.run.dt
    h = dt / substeps
    growth = 1.0 + cfg.growth.rate * h
    g = cfg.growth
    particle_steps = 0
    t0 = time.perf_counter()
    for step in range(steps):
        for _ in range(substeps):
            rep = backend.step(state, h, growth)
            if not rep.finite:
                raise RuntimeError("blow-up in the benchmark")
            particle_steps += state.n
        mothers = backend.dividing(state)
        if len(mothers):
            k = len(mothers)
            backend.divide(state, mothers, rng.uniform(g.fraction_min, g.fraction_max, k),
                           draw_split(g, rng, 2 * k), np.arange(next_id, next_id + 2 * k), step * dt)
            next_id += 2 * k
    wall = time.perf_counter() - t0
    return particle_steps / wall, wall


def compare(n_cells: int, steps: int, threads: int, seed: int = 0, repeats: int = 3, substeps: int = 1) -> dict:
    """2D and 3D particle-(sub-)steps/s from the same colony of ~n_cells, ``substeps`` fixed
    sub-steps per step for both (a grown colony of 10^4 cells needs about 2 at dt = 1e-3:
    with one, both backends go unstable and rebuild their list nearly every step)."""
    cfg = load_config(overrides={"run": {"seed": seed}})
    sim = Simulation(cfg)
    sim.run(until_cells=n_cells)
    colony = sim.colony()
    out = {"N": colony.n, "threads": threads, "steps": steps, "substeps": substeps, "repeats": repeats}
    for label in ("2d", "3d"):
        best = 0.0
        for _ in range(repeats):  # best of the repeats: the machine may be shared
            if label == "2d":
                backend = CPUBackend(cfg.physics, skin=cfg.run.skin, threads=threads)
                start = colony
            else:
                backend = backend_3d(cfg, threads)
                start = lift(colony, cfg.physics.stiffness)
            state = backend.allocate(64)
            backend.load(state, start)
            backend.rebuild(state)
            backend.compute_forces(state)
            rebuilds0 = backend.counters(state)["rebuilds"]
            ps, _ = _timed_steps(backend, state, cfg, steps, np.random.default_rng(1), 10**9, substeps)
            best = max(best, ps)
        out[f"ps_{label}"] = best
        out[f"rebuilds_{label}"] = backend.counters(state)["rebuilds"] - rebuilds0
    out["ratio_3d_over_2d"] = out["ps_3d"] / out["ps_2d"]
    return out


def grow_on_substrate(target: int, threads: int, seed: int = 0, max_time: float = 60.0) -> dict:
    """Grow 2 -> target cells on the substrate; first extrusion N and wall time."""
    cfg = load_config()
    rng = np.random.default_rng(seed)
    g = cfg.growth
    theta = rng.uniform(0, 2 * math.pi, 2)
    z = 0.5 - (0.5 * bodies.mass(3.0, 1.0, 1.0) / cfg.physics.stiffness) ** (2.0 / 3.0)
    # centres 4 d apart: the axes (half-length 1) stay >= 2 d apart for any orientation
    colony = Colony(x=[[-2.0, 0.0, z], [2.0, 0.0, z]],
                    u=np.column_stack([np.cos(theta), np.sin(theta), np.zeros(2)]), length=[3.0, 3.0],
                    id=[0, 1], parent=[-1, -1], l_split=draw_split(g, rng, 2), birth_time=[0.0, 0.0])
    backend = backend_3d(cfg, threads)
    state = backend.allocate(64)
    backend.load(state, colony)
    backend.rebuild(state)
    rate2 = backend.compute_forces(state)[1]
    dt = cfg.run.dt
    next_id = 2
    t = 0.0
    first_extrusion = None
    substeps = 0
    steps = 0
    layer_fraction = 0.0
    t0 = time.perf_counter()
    while state.n < target and time.perf_counter() - t0 < max_time:
        nsub = max(1, math.ceil(dt * math.sqrt(max(rate2, 0.0)) / STABILITY_TARGET))
        h = dt / nsub
        for _ in range(nsub):
            rep = backend.step(state, h, 1.0 + g.rate * h)
            if not rep.finite or rep.max_overlap > cfg.run.max_overlap:
                raise RuntimeError(f"blow-up at N = {state.n}, t = {t:.3f}")
            rate2 = rep.max_rate2
        substeps += nsub
        steps += 1
        t += dt
        mothers = backend.dividing(state)
        if len(mothers):
            k = len(mothers)
            backend.divide(state, mothers, rng.uniform(g.fraction_min, g.fraction_max, k),
                           draw_split(g, rng, 2 * k), np.arange(next_id, next_id + 2 * k), t)
            next_id += 2 * k
        if steps % 50 == 0:
            a = backend.snapshot(state, ("x", "u", "length"), copy=False)
            half = 0.5 * (a["length"] - 1.0)
            low_end = a["x"][:, 2] - half * np.abs(a["u"][:, 2])
            up = low_end > 1.0
            layer_fraction = float(up.mean())
            if first_extrusion is None and up.any():
                first_extrusion = {"N": int(state.n), "t": round(t, 3), "generation": round(t * g.rate / math.log(2), 2)}
    wall = time.perf_counter() - t0
    a = backend.snapshot(state, ("x",))
    return {"target": target, "N": int(state.n), "t": round(t, 3), "wall_s": round(wall, 1),
            "mean_substeps": round(substeps / max(steps, 1), 2), "first_extrusion": first_extrusion,
            "fraction_out_of_first_layer": layer_fraction, "z_max": float(a["x"][:, 2].max()),
            "threads": threads}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="*", default=[1000, 4000])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--threads", type=int, nargs="*", default=[1, numba.config.NUMBA_NUM_THREADS])
    ap.add_argument("--grow", type=int, default=2000, help="grow 2 -> this many cells on the substrate (0: skip)")
    ap.add_argument("--grow-max-s", type=float, default=600.0)
    ap.add_argument("--repeats", type=int, default=3, help="best of this many runs per backend and size")
    ap.add_argument("--substeps", type=int, default=1,
                    help="fixed sub-steps per step in the comparison (2 for N >= 10^4)")
    ap.add_argument("--smoke", action="store_true")
    args = ap.parse_args(argv)
    if args.smoke:
        args.sizes, args.steps, args.threads, args.grow, args.grow_max_s, args.repeats = [30], 20, [1], 20, 30.0, 1
    warm_up()
    Simulation(load_config()).run(until_cells=3)  # loads the 2D kernels
    results = {"machine": platform.processor() or platform.machine(), "python": sys.version.split()[0],
               "numba": numba.__version__, "compare": [], "grow": None}
    for n in args.sizes:
        for threads in sorted(set(args.threads)):
            r = compare(n, args.steps, threads, repeats=args.repeats, substeps=args.substeps)
            results["compare"].append(r)
            print(f"N={r['N']:6d} threads={threads}: 2D {r['ps_2d']:.3g} particle-steps/s, "
                  f"3D {r['ps_3d']:.3g} ({r['ratio_3d_over_2d']:.2f}x); list rebuilds 2D {r['rebuilds_2d']}, "
                  f"3D {r['rebuilds_3d']}", flush=True)
    if args.grow:
        results["grow"] = grow_on_substrate(args.grow, max(args.threads), max_time=args.grow_max_s)
        print("grow on substrate:", results["grow"], flush=True)
    print(json.dumps(results, indent=1))
    return results


if __name__ == "__main__":
    main()
