"""Benchmark: overdamped against inertial colonies at the same N and c_t (docs/model.md, "Overdamped dynamics").

    python benchmarks/bench_overdamped.py               # N = 400, 3 seeds, default (fitted) model
    python benchmarks/bench_overdamped.py --smoke       # N = 60, 1 seed

Both modes grow from the same seeds with the same physics (stiffness, growth, division);
the overdamped run uses v = F/(zeta l), omega = T/(zeta l^3/12) with the default zeta =
drag rho pi d^2/4 (or --zeta) and auto sub-steps under dt lambda <= 1. For each it reports
the wall time, the mean sub-steps per step (the time step), particle-steps/s, and the
microdomain analysis of the final colony at c_t = 0.96 (:func:`sessile.reporting.pipeline.analyze_colony`):
contacts per cell (bulk), domain counts, S_sigma, silhouette, and the global order S.
"""
from __future__ import annotations

import argparse
import time

import pandas as pd

from sessile import load_config
from sessile import analyze_colony
from sessile.simulation import Simulation

COLUMNS = ["contact_number_mean", "bulk_contact_number_mean", "n_domains_mean", "domain_size_mean",
           "S_sigma_mean", "silhouette_mean", "S", "packing_fraction_mean"]


def grow(dynamics, n, seed, preset, zeta=None, threads=None):
    physics = {"dynamics": dynamics}
    if zeta is not None and dynamics == "overdamped":
        physics["friction_length"] = zeta
    cfg = load_config(preset=preset, overrides={"physics": physics, "run": {"seed": seed, "threads": threads}})
    sim = Simulation(cfg)
    t0 = time.perf_counter()
    sim.run(until_cells=n, progress=False)
    return sim, time.perf_counter() - t0, cfg


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=400)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--preset", default="default")
    ap.add_argument("--zeta", type=float, default=None, help="physics.friction_length of the overdamped runs")
    ap.add_argument("--ct", type=float, nargs="+", default=[0.96])
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--smoke", action="store_true")
    args = ap.parse_args(argv)
    if args.smoke:
        args.cells, args.seeds = 60, 1
    rows = []
    for seed in range(args.seeds):
        for dynamics in ("inertial", "overdamped"):
            sim, wall, cfg = grow(dynamics, args.cells, seed, args.preset, args.zeta, args.threads)
            analysis = cfg.analysis.model_copy(update={"ct": list(args.ct)})
            summary = analyze_colony(sim.colony(), analysis).summary
            for _, r in summary.iterrows():
                rows.append({"dynamics": dynamics, "seed": seed, "mapping": r["mapping"], "ct": r["ct"],
                             "N": sim.n, "t": sim.t, "wall_s": wall, "substeps": sim.mean_substeps,
                             "p_steps_per_s": sim.particle_steps / max(wall, 1e-9),
                             **{c: r[c] for c in COLUMNS}})
            print(f"{dynamics:10s} seed {seed}: N = {sim.n}, t = {sim.t:.3f}, {wall:.1f} s, "
                  f"{sim.mean_substeps:.1f} sub-steps/step", flush=True)
    table = pd.DataFrame(rows)
    pd.set_option("display.width", 220)
    agg = table.groupby(["mapping", "ct", "dynamics"])[["t", "wall_s", "substeps", *COLUMNS]].mean()
    print(agg.round(3).to_string())
    return table


if __name__ == "__main__":
    main()
