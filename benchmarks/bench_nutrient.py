"""The nutrient field's cost per step, against the step without it, on the same colony.

    python benchmarks/bench_nutrient.py --cells 10000 --threads 2     # the figure of docs/model.md
    python benchmarks/bench_nutrient.py --smoke                       # tiny, seconds (run by the tests)

A packed colony of about N cells (``bench_engine.dense_colony``, the fitted default's cell
cycle) is stepped ``--steps`` times without a field, then (same colony, same seed) with
``nutrient.kind = "monod"`` on a grid of spacing ``--spacing`` whose half-side is twice the colony's
extent, updated every ``--every`` steps (D = 1000 d^2/sqrt(d/g), q = 20, the section's
defaults). Separately, ``--updates`` field updates alone (deposit, the FTCS steps, the Monod
factors) are timed on the colony's snapshot. One JSON row per measurement and a summary:
``field_ms_per_step`` (an update over ``every``), ``step_ms`` without the field, and
``ratio`` = time per step with the field / without it (the whole run, snapshots included).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_engine  # noqa: E402

from sessile import Simulation, load_config  # noqa: E402
from sessile.engine.nutrient import NutrientField  # noqa: E402


def _config(threads: int, nutrient: dict | None):
    over = {"run": {"threads": threads, "seed": 0}}
    if nutrient is not None:
        over["nutrient"] = nutrient
    return load_config(overrides=over)


def _timed_steps(cfg, colony, steps: int) -> float:
    sim = Simulation(cfg, colony=colony)
    sim.run(steps=2, progress=False)  # the first steps load caches; not timed
    t0 = time.perf_counter()
    sim.run(steps=steps, progress=False)
    return (time.perf_counter() - t0) / steps, sim


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=10000)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--every", type=int, default=10)
    ap.add_argument("--spacing", type=float, default=1.0)
    ap.add_argument("--updates", type=int, default=20)
    ap.add_argument("--smoke", action="store_true", help="300 cells, 20 steps")
    args = ap.parse_args(argv)
    if args.smoke:
        args.cells, args.steps, args.updates = 300, 20, 3
    base = _config(args.threads, None)
    colony = bench_engine.dense_colony(args.cells, base)
    extent = float(np.abs(colony.x).max()) + 0.5 * float(colony.length.max())
    box = math.ceil(4.0 * extent / args.spacing) * args.spacing
    nutrient = {"kind": "monod", "box": box, "spacing": args.spacing, "every": args.every}
    rows = []
    off, _ = _timed_steps(base, colony, args.steps)
    rows.append({"bench": "off", "cells": colony.n, "ms_per_step": off * 1e3})
    on, sim = _timed_steps(_config(args.threads, nutrient), colony, args.steps)
    rows.append({"bench": "on", "cells": colony.n, "ms_per_step": on * 1e3, "grid": list(sim.nutrient.c.shape),
                 "diffusion_steps_per_update": sim.nutrient.steps})
    field = NutrientField(_config(args.threads, nutrient))
    a = sim.backend.snapshot(sim.state, ("x", "u", "length"))
    field.update(a["x"], a["u"], a["length"])
    t0 = time.perf_counter()
    for _ in range(args.updates):
        field.update(a["x"], a["u"], a["length"])
    update = (time.perf_counter() - t0) / args.updates
    rows.append({"bench": "update", "cells": colony.n, "ms_per_update": update * 1e3})
    rows.append({"bench": "summary", "cells": colony.n, "step_ms": off * 1e3,
                 "field_ms_per_step": update / args.every * 1e3, "field_share": update / args.every / off,
                 "ratio": on / off})
    for r in rows:
        print(json.dumps(r))
    return rows


if __name__ == "__main__":
    main()
