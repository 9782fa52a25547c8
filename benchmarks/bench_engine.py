"""Engine benchmarks: particle-steps per second, list/force split, growth, contention.

    python benchmarks/bench_engine.py              # full sizes (1e3, 1e4, 1e5), 1 and 2 threads, growth
    python benchmarks/bench_engine.py --smoke      # tiny sizes, seconds (run in CI by the tests)
    python benchmarks/bench_engine.py --sizes 100000 --grow 100000   # growth against the bench at 1e5
    python benchmarks/bench_engine.py --sizes --grow 10000 --contended   # idle vs one busy competitor
    python benchmarks/bench_engine.py --backend cuda                # GPU: 1e4, 1e5, 1e6 cells, growth 2 -> 1e6,
                                                                    # and the CPU figures beside them
    NUMBA_ENABLE_CUDASIM=1 python benchmarks/bench_engine.py --backend cuda --sizes 20 --grow 3 --steps 2 \
        --threads 1 --cpu-grow-limit 3                              # the same script under the simulator (no GPU)

Dense colonies for the step benchmark are packed patches of aligned, touching rods
(:func:`sessile.analysis.synthetic.planted_domains`) with the preset's cell lengths and
division lengths (:func:`dense_colony`), relaxed for a few steps; the
step loop then runs the full engine (growth, forces, list upkeep, divisions). After it, one
full list build, one force evaluation and one row refresh of the 32 rods that moved most
(``refresh_32_ms``) are timed on the final state.

The growth benchmark grows 2 -> N cells with the chosen preset and reports particle-steps/s
both per step of tau (``particle_steps_per_s``) and per sub-step (``..._substeps``, the
figure comparable with the step benchmark at one sub-step), the share of the wall time in
drift, list upkeep, forces, division and the scheduled re-sorts, and the mean sub-step
count. Kernel loading (and a first compilation) happens before any timer starts.

``--backend cuda`` runs each size and growth target on the CUDA backend and then on the CPU
backend (``--threads``; CPU growth capped at ``--cpu-grow-limit`` cells, since growing a
CPU colony to 10^6 cells takes hours), and ends with one table of both. A growth run that
stops on a blow-up (the default preset passes run.max_overlap near 4.9x10^4 cells,
docs/model.md) is reported with the size it reached and its rate up to there; use
``--preset thesis`` for larger colonies. Under the simulator the figures are not GPU
figures: the script only proves that it runs end to end.

``--contended`` starts one busy-loop competitor process (bounded: it exits after
``--competitor-s`` seconds at most, and is killed when the benchmark ends) and reports the
growth run idle and under that load, for the default thread count and for one thread, then
a table of the idle and contended medians side by side with the contended default / 1-thread
ratio (the target: at most 1.2).
"""
from __future__ import annotations

import argparse
import copy
import json
import platform
import statistics
import subprocess
import sys
import time

import numba
import numpy as np

from sessile import Colony, load_config
from sessile.analysis.synthetic import patches_for_cells, planted_domains
from sessile.errors import BlowUpError
from sessile.physics.growth import PRESSURE_LAWS
from sessile.simulation import Simulation


def dense_colony(n_cells: int, config=None, seed: int = 0, old: bool = False):
    """About ``n_cells`` rods in packed patches of touching, aligned rods (:func:`planted_domains`),
    with the cell lengths of the preset's own cell cycle and moving with the affine expansion
    v = alpha (x - c) / 2 of a dense, exponentially growing colony (so the run does not start
    with a shock).

    ``config`` (a :class:`~sessile.config.Config`, default: the fitted default) sets the
    lengths l, drawn uniformly from [<l_split>/2, <l_split>] (growth.split_mean; rods at a
    patch edge are shortened to fit), the patch side 2 <l_split>, the growth rate alpha, and
    each rod's division length: the preset's truncated Gaussian, conditioned on l_split > l
    (a rod of length l has not divided yet), so the colony does not start with a burst of
    divisions. Rods of 2-3 d for every preset would be about the thesis preset's cells and
    would time a "default" bench on cells 1.4x shorter than the fitted model's, with a third
    fewer pairs per cell. ``old=True`` gives that former colony (2-3 d rods in 8 d patches,
    division lengths left to the simulation), for comparison with figures measured on it
    (``bench_growth.py --old-packed``).
    """
    from scipy.stats import truncnorm

    growth = (config if config is not None else load_config()).growth
    if old:
        c, _ = planted_domains(n_side=patches_for_cells(n_cells), seed=seed)
        return Colony(x=c.x, u=c.u, length=c.length, v=0.5 * growth.rate * (c.x - c.x.mean(axis=0)))
    length = (0.5 * growth.split_mean, growth.split_mean)
    patch = 2.0 * growth.split_mean
    # cells per patch from a 2 x 2 trial (all four patch orientations): the edge rods are
    # shortened, so a patch holds more rods than its area over the mean drawn length
    trial, _ = planted_domains(n_side=2, patch_size=patch, length=length, seed=seed)
    n_side = max(1, int(round(np.sqrt(n_cells / (trial.n / 4.0)))))
    c, _ = planted_domains(n_side=n_side, patch_size=patch, length=length, seed=seed)
    low = np.maximum(c.length, growth.split_min)
    if growth.split_std > 0:
        std = growth.split_std
        split = truncnorm.rvs((low - growth.split_mean) / std, (growth.split_max - growth.split_mean) / std,
                              loc=growth.split_mean, scale=std, random_state=np.random.default_rng(seed))
    else:
        split = np.full(c.n, growth.split_mean)
    split = np.maximum(split, np.nextafter(c.length, np.inf))  # a draw at the bound itself divides at once
    v = 0.5 * growth.rate * (c.x - c.x.mean(axis=0))
    return Colony(x=c.x, u=c.u, length=c.length, v=v, l_split=split)


def contacts_per_cell(sim: Simulation) -> float:
    """Pairs in contact (axis distance < d, the Hertz law active) per cell of the simulation's
    colony: 0.2-0.6 for the packed patches of :func:`dense_colony` (rows 1 d apart, rods 0.1 d
    apart end to end; thesis and default preset), ~2.6 in a grown colony (docs/performance.md,
    "Known limits")."""
    from sessile.analysis.network.contacts import contact_network

    colony = sim.colony()
    net = contact_network(colony, contact_distance=float(sim.config.physics.diameter))
    return net.n_edges / max(colony.n, 1)


#: [growth] overrides of every benchmark's config (``--pressure-law``, ``--p-stall``): the
#: pressure-limited growth law on or off (docs/model.md, "Pressure-limited growth").
GROWTH_OVERRIDES: dict = {}


def _config(threads, preset, backend, **run):
    over = {"run": {"backend": backend, **run}}
    if GROWTH_OVERRIDES:
        over["growth"] = dict(GROWTH_OVERRIDES)
    if threads:
        over["run"]["threads"] = threads
    return load_config(overrides=over, preset=preset)


def bench_steps(n_cells: int, threads: int, steps: int, substeps="auto", preset: str = "default",
                backend: str = "cpu", old_colony: bool = False) -> dict:
    cfg = _config(threads, preset, backend, substeps=substeps)
    sim = Simulation(cfg, colony=dense_colony(n_cells, cfg, old=old_colony))
    sim.run(steps=20, progress=False)  # relax and warm up
    n0 = sim.n
    b, s = sim.backend, sim.state
    before = b.counters(s)
    _synchronize(backend)
    t0 = time.perf_counter()
    sim.run(steps=steps, progress=False)
    wall = time.perf_counter() - t0
    after = b.counters(s)
    # split: time one list build and one force evaluation on the final state
    reps = 5
    t1 = time.perf_counter()
    for _ in range(reps):
        b.rebuild(s, sort=False)
    _synchronize(backend)
    t_list = (time.perf_counter() - t1) / reps
    t1 = time.perf_counter()
    for _ in range(reps):
        b.compute_forces(s)
    t_force = (time.perf_counter() - t1) / reps
    t_refresh = _refresh_ms(b, s, reps)
    return {
        "cells": int(n0), "threads": _threads(backend), "steps": steps, "wall_s": round(wall, 4),
        "particle_steps_per_s": sim.particle_steps / wall,
        "rebuilds_per_step": (after["rebuilds"] - before["rebuilds"]) / steps,
        "mean_substeps": round(sim.mean_substeps, 3),
        "list_build_ms": 1e3 * t_list, "force_eval_ms": 1e3 * t_force, "refresh_32_ms": t_refresh,
        "mean_neighbours": after["mean_neighbours"],
        "contacts_per_cell": round(contacts_per_cell(sim), 3),
    }


def _refresh_ms(backend, state, reps: int):
    """Milliseconds for one row refresh of the 32 rods that moved most since the last build
    (sessile.engine.cpu.neighbours.refresh_rows), each on a fresh copy of the state (a
    refresh changes the list); None on a backend without row refreshes."""
    if not hasattr(backend, "_refresh"):
        return None
    flagged = np.sort(np.argsort(-state.nlist.moves[: state.n])[:32]).astype(np.int64)
    best = float("inf")
    for _ in range(reps):
        trial = copy.deepcopy(state)
        t0 = time.perf_counter()
        backend._refresh(trial, trial.nlist.lam_floor, flagged)
        best = min(best, time.perf_counter() - t0)
    return 1e3 * best


def bench_grow(n_cells: int, threads: int | None = None, preset: str = "default", backend: str = "cpu",
               seed: int | None = None) -> dict:
    extra = {} if seed is None else {"seed": seed}
    sim = Simulation(_config(threads, preset, backend, **extra))
    timings = sim.backend.profile(sim.state) if hasattr(sim.backend, "profile") else None
    stopped = None
    t0 = time.perf_counter()
    try:
        sim.run(until_cells=n_cells, progress=False)
    except BlowUpError as exc:  # report how far it got, at the rate it had
        stopped = str(exc).split(". ", 1)[0]
    wall = time.perf_counter() - t0
    out = {"target": n_cells, "cells": sim.n, "t": round(sim.t, 4), "steps": sim.step, "wall_s": round(wall, 3),
           "particle_steps": sim.particle_steps, "particle_steps_per_s": sim.particle_steps / wall,
           "particle_substeps_per_s": sim.particle_substeps / wall,
           "mean_substeps": round(sim.mean_substeps, 3), "threads": _threads(backend)}
    if stopped:
        out["stopped"] = stopped
    if timings is not None:
        total = max(wall, 1e-12)
        out["share"] = {k: round(v / total, 3) for k, v in timings.items()}
        out["share"]["other"] = round(1.0 - sum(timings.values()) / total, 3)
    counters = sim.backend.counters(sim.state)
    out["rebuilds"], out["refreshes"] = counters["rebuilds"], counters["refreshes"]
    return out


def _threads(backend: str):
    return None if backend == "cuda" else numba.get_num_threads()


def _synchronize(backend: str) -> None:
    """Wait for the device (the CUDA backend's steps already end on a copy to the host)."""
    if backend == "cuda":
        from numba import cuda

        cuda.synchronize()


def device_line(backend: str) -> str:
    """The GPU the CUDA figures come from (or that they come from the simulator)."""
    if backend != "cuda":
        return ""
    if numba.config.ENABLE_CUDASIM:
        return "; CUDA simulator (NUMBA_ENABLE_CUDASIM=1): NOT GPU figures"
    from numba import cuda

    dev = cuda.get_current_device()
    name = dev.name.decode() if isinstance(dev.name, bytes) else str(dev.name)
    return f"; GPU {name}, compute capability {dev.compute_capability}"


def bench_cuda(sizes, grow, threads, steps, substeps, preset, cpu_grow_limit) -> list[dict]:
    """Each size and growth target on the CUDA backend, then on the CPU backend (``threads``
    settings; CPU growth to at most ``cpu_grow_limit`` cells), and a table of both."""
    rows = []
    for n in sizes:
        for backend, th in [("cuda", None)] + [("cpu", t) for t in threads]:
            r = bench_steps(n, th, steps, substeps, preset=preset, backend=backend)
            rows.append({"bench": "steps", "preset": preset, "backend": backend, **r})
            print(json.dumps(rows[-1]), flush=True)
    for n in grow:
        for backend, target in (("cuda", n), ("cpu", min(n, cpu_grow_limit))):
            r = bench_grow(target, None, preset=preset, backend=backend)
            rows.append({"bench": "grow", "preset": preset, "backend": backend, **r})
            print(json.dumps(rows[-1]), flush=True)
    print("\n# particle-steps/s (steps: one sub-step per step; grow: per step of tau, and per sub-step)")
    print(f"# {'bench':6s} {'backend':8s} {'threads':>7s} {'cells':>9s} {'p-steps/s':>11s} {'p-substeps/s':>12s} "
          f"{'wall_s':>8s}")
    for r in rows:
        print(f"  {r['bench']:6s} {r['backend']:8s} {str(r['threads']):>7s} {r['cells']:9d} "
              f"{r['particle_steps_per_s']:11.4g} {r.get('particle_substeps_per_s', r['particle_steps_per_s']):12.4g} "
              f"{r['wall_s']:8.3f}" + (f"  (stopped: {r['stopped']})" if r.get("stopped") else ""))
    return rows


#: The competitor: one core of pure-Python work that ends by itself after its time limit.
_BUSY = "import sys, time\nend = time.monotonic() + float(sys.argv[1])\nx = 0\nwhile time.monotonic() < end:\n    x += 1\n"


def bench_contended(n_cells: int, preset: str, repeats: int, competitor_s: float, threads=None) -> list[dict]:
    """Growth 2 -> n_cells idle and with one busy competitor, default threads and 1 thread."""
    rows = []
    for load in (False, True):
        proc = None
        if load:
            proc = subprocess.Popen([sys.executable, "-c", _BUSY, str(competitor_s)])
            time.sleep(0.5)
        try:
            for th in (threads, 1):
                for r in range(repeats):
                    g = bench_grow(n_cells, th, preset)
                    rows.append({"bench": "contended", "competitor": load, "repeat": r,
                                 "setting": "default" if th is None else th, "threads_at_end": g["threads"],
                                 "wall_s": g["wall_s"], "particle_steps_per_s": g["particle_steps_per_s"],
                                 "cells": g["cells"]})
                    print(json.dumps(rows[-1]), flush=True)
        finally:
            if proc is not None:
                proc.terminate()
                proc.wait()
    print(contended_table(rows))
    return rows


def contended_table(rows: list[dict]) -> str:
    """Idle and contended wall times side by side (medians over the repeats), and the two
    figures to compare: contended default / contended 1 thread (target <= 1.2) and idle
    default / idle 1 thread."""
    med = {(load, s): statistics.median(r["wall_s"] for r in rows if r["competitor"] == load and r["setting"] == s)
           for load, s in {(r["competitor"], r["setting"]) for r in rows}}
    lines = ["", "# wall time [s], median of the repeats", f"# {'threads':8s} {'idle':>8s} {'contended':>10s}"]
    for s in ("default", 1):
        lines.append(f"  {str(s):8s} {med[(False, s)]:8.3f} {med[(True, s)]:10.3f}")
    lines.append(f"# contended: default / 1 thread = {med[(True, 'default')] / med[(True, 1)]:.2f} (target <= 1.2); "
                 f"idle: default / 1 thread = {med[(False, 'default')] / med[(False, 1)]:.2f}")
    return "\n".join(lines)


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--smoke", action="store_true", help="tiny sizes for CI")
    ap.add_argument("--sizes", type=int, nargs="*", default=None,
                    help="cells of the step benchmark (default 1e3 1e4 1e5; with --backend cuda 1e4 1e5 1e6)")
    ap.add_argument("--threads", type=int, nargs="*", default=[1, 2])
    ap.add_argument("--grow", type=int, nargs="*", default=None, help="targets for the growth benchmark")
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--substeps", default="1",
                    help="sub-steps for the step benchmark: 1 (default, cost of one step of dt) or 'auto'")
    ap.add_argument("--preset", default="default", help="config preset: default (fitted) or thesis (§2.3)")
    ap.add_argument("--backend", default="cpu",
                    help="cpu, cuda or auto; cuda: each size on the GPU and then on the CPU, side by side")
    ap.add_argument("--cpu-grow-limit", type=int, default=100_000,
                    help="with --backend cuda: the CPU growth run stops at this many cells at most")
    ap.add_argument("--grow-threads", type=int, default=None,
                    help="threads of the growth runs (default: the default setting, governed by the load)")
    ap.add_argument("--contended", action="store_true",
                    help="growth to the first --grow target idle and with one busy competitor process")
    ap.add_argument("--repeats", type=int, default=3, help="repeats of each --contended run")
    ap.add_argument("--competitor-s", type=float, default=600.0, help="upper bound on the competitor's life [s]")
    ap.add_argument("--pressure-law", default=None, choices=list(PRESSURE_LAWS),
                    help="growth.pressure_law of every run (default: the preset's; the default's is 'power')")
    ap.add_argument("--p-stall", type=float, default=None, help="growth.p_stall with --pressure-law")
    args = ap.parse_args(argv)
    GROWTH_OVERRIDES.clear()
    if args.pressure_law is not None:
        GROWTH_OVERRIDES["pressure_law"] = args.pressure_law
    if args.p_stall is not None:
        GROWTH_OVERRIDES["p_stall"] = args.p_stall
    cuda_run = args.backend == "cuda"
    if args.smoke:
        sizes, threads, grow = [200], [1], [200]
    else:
        sizes, threads = args.sizes, args.threads
        if sizes is None:
            sizes = [10_000, 100_000, 1_000_000] if cuda_run else [1_000, 10_000, 100_000]
        grow = args.grow if args.grow is not None else ([1_000_000] if cuda_run else [10_000, 100_000])
    print(f"# {platform.processor() or platform.machine()}, {numba.config.NUMBA_NUM_THREADS} hardware threads, "
          f"numba {numba.__version__}, backend {args.backend}{device_line(args.backend)}; growth law: "
          + (", ".join(f"growth.{k} = {v}" for k, v in GROWTH_OVERRIDES.items()) or f"the preset's, growth.pressure_law = {load_config(preset=args.preset).growth.pressure_law}"))
    results = []
    substeps = args.substeps if args.substeps == "auto" else int(args.substeps)
    if cuda_run and not args.contended:
        return bench_cuda(sizes, grow, threads, args.steps or (20 if args.smoke else 200), substeps, args.preset,
                          args.cpu_grow_limit)
    if args.contended:
        return bench_contended(grow[0] if grow else 10_000, args.preset, args.repeats, args.competitor_s)
    for n in sizes:
        for th in threads:
            steps = args.steps or (20 if args.smoke else 200)  # the colony grows ~30 % in 200 steps
            r = bench_steps(n, th, steps, args.substeps if args.substeps == "auto" else int(args.substeps),
                            preset=args.preset, backend=args.backend)
            results.append({"bench": "steps", "preset": args.preset, "backend": args.backend, **r})
            print(json.dumps(results[-1]), flush=True)
    for n in grow:
        r = bench_grow(n, args.grow_threads, preset=args.preset, backend=args.backend)
        results.append({"bench": "grow", "preset": args.preset, "backend": args.backend, **r})
        print(json.dumps(results[-1]), flush=True)
    return results


if __name__ == "__main__":
    main()
