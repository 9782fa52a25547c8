"""When does a colony on the substrate first extrude a cell into a second layer?

    python benchmarks/bench_extrusion.py                      # the default grid below, 3 seeds each
    python benchmarks/bench_extrusion.py --friction-wall 0 0.4 0.8 --gravity 1 --seeds 3
    python benchmarks/bench_extrusion.py --smoke              # one tiny case (run by the tests)
    python benchmarks/bench_extrusion.py --pad --friction-wall 0.2 0.4 --seeds 20   # under the default pad
    python benchmarks/bench_extrusion.py --pad --pad-modulus 1e3 1e4 1e5            # pads of other moduli

Each case grows two flat seed cells with the real driver (``run.dimensions = 3``,
``[walls] kind = "substrate"``, automatic sub-steps) until the first extrusion (the first
cell whose axis lies wholly above z = 1 d, checked every 10 steps:
:attr:`sessile.simulation.Simulation.first_extrusion`) or ``--max-cells``. The exposed
parameters varied here: the cell-wall friction mu_cw (``physics.friction_wall``), gravity g
(``physics.gravity``, the weight pressing cells onto the substrate), an agar-like top
(``walls.top``), the soft agarose pad (``--pad``: ``walls.pad = true``, with its modulus
``walls.pad_modulus``, default the config's), the cell stiffness k_n, and the preset. One JSON
row per case: the cell number N at the first extrusion (None if not reached) per seed, its
median and quartiles (over the seeds that extruded), and the wall time.
"""
from __future__ import annotations

import argparse
import itertools
import json
import statistics
import time

from sessile import load_config
from sessile.errors import BlowUpError
from sessile.simulation import Simulation


def first_extrusion(preset: str, mu_cw: float, gravity: float, top: float | None, stiffness: float | None,
                    seed: int, max_cells: int, threads: int, pad: bool = False,
                    pad_modulus: float | None = None) -> dict:
    physics = {"friction_wall": mu_cw, "gravity": gravity}
    if stiffness is not None:
        physics["stiffness"] = stiffness
    walls = {"kind": "substrate"}
    if top is not None:
        walls["top"] = top
    if pad:
        walls["pad"] = True
        if pad_modulus is not None:
            walls["pad_modulus"] = pad_modulus
    cfg = load_config(preset=preset, overrides={"run": {"dimensions": 3, "seed": seed, "threads": threads},
                                                "physics": physics, "walls": walls})
    sim = Simulation(cfg)
    stopped = None
    t0 = time.perf_counter()
    try:
        while sim.first_extrusion is None and sim.n < max_cells:
            sim.run(until_cells=min(max_cells, max(sim.n + 1, int(sim.n * 1.05))), progress=False)
    except BlowUpError as exc:
        stopped = str(exc).split(". ", 1)[0]
    hit = sim.first_extrusion
    return {"n": None if hit is None else int(hit["n"]), "t": None if hit is None else round(float(hit["t"]), 3),
            "cells": sim.n, "wall_s": round(time.perf_counter() - t0, 2), "stopped": stopped}


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", nargs="+", default=["default"])
    ap.add_argument("--friction-wall", type=float, nargs="+", default=[0.0, 0.2, 0.4, 0.8])
    ap.add_argument("--gravity", type=float, nargs="+", default=[1.0])
    ap.add_argument("--top", type=float, nargs="+", default=[None])
    ap.add_argument("--stiffness", type=float, nargs="+", default=[None])
    ap.add_argument("--pad", action="store_true", help="under the soft agarose pad (walls.pad = true)")
    ap.add_argument("--pad-modulus", type=float, nargs="+", default=[None],
                    help="walls.pad_modulus [rho d g] with --pad (default: the config's)")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--max-cells", type=int, default=3000)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--smoke", action="store_true")
    args = ap.parse_args(argv)
    if args.smoke:
        args.friction_wall, args.seeds, args.max_cells = [0.8], 1, 200
    if args.pad and args.top != [None]:
        ap.error("--pad and --top: the pad is the colony's top surface; give one of them")
    if not args.pad and args.pad_modulus != [None]:
        ap.error("--pad-modulus needs --pad")
    rows = []
    for preset, mu, g, top, k, modulus in itertools.product(args.preset, args.friction_wall, args.gravity, args.top,
                                                            args.stiffness, args.pad_modulus):
        runs = [first_extrusion(preset, mu, g, top, k, seed, args.max_cells, args.threads, args.pad, modulus)
                for seed in range(args.seeds)]
        hits = [r["n"] for r in runs if r["n"] is not None]
        quartiles = statistics.quantiles(hits, n=4, method="inclusive") if len(hits) > 1 else None
        row = {"preset": preset, "friction_wall": mu, "gravity": g, "top": top, "stiffness": k, "pad": args.pad,
               "pad_modulus": modulus,
               "n_first_extrusion": [r["n"] for r in runs], "median": statistics.median(hits) if hits else None,
               "q1": None if quartiles is None else quartiles[0], "q3": None if quartiles is None else quartiles[2],
               "not_reached": sum(r["n"] is None for r in runs), "max_cells": args.max_cells,
               "wall_s": round(sum(r["wall_s"] for r in runs), 1),
               "stopped": [r["stopped"] for r in runs if r["stopped"]]}
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


if __name__ == "__main__":
    main()
