"""Cost of one calibration candidate: growing a colony to N and computing its summary
statistics (sessile.calibrate), per preset, in this process (one numba thread).

    python benchmarks/bench_calibrate.py [--n 400] [--seeds 3] [--smoke]

Prints one JSON line per preset: seconds to grow, seconds for the statistics, mean
sub-steps, and the derived simulations per minute on one worker.
"""
from __future__ import annotations

import argparse
import json
import time

import numba


def bench(preset: str, n: int, seeds: int) -> dict:
    from sessile.calibrate.statistics import colony_statistics
    from sessile.config import preset_config
    from sessile.simulation import Simulation

    grow = stats = sub = 0.0
    for s in range(seeds):
        cfg = preset_config(preset, {"run": {"seed": s, "threads": 1}})
        t0 = time.perf_counter()
        sim = Simulation(cfg)
        sim.run(until_cells=n, progress=False)
        t1 = time.perf_counter()
        colony_statistics(sim.colony(), with_histograms=True)
        t2 = time.perf_counter()
        grow += t1 - t0
        stats += t2 - t1
        sub += sim.mean_substeps
    return {"preset": preset, "n": n, "seeds": seeds, "grow_s": round(grow / seeds, 4),
            "statistics_s": round(stats / seeds, 4), "mean_substeps": round(sub / seeds, 3),
            "simulations_per_min_per_worker": round(60 * seeds / (grow + stats), 1)}


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=400)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--smoke", action="store_true")
    args = ap.parse_args(argv)
    numba.set_num_threads(1)
    n, seeds = (60, 1) if args.smoke else (args.n, args.seeds)
    bench("default", 30, 1)  # compile / load the numba cache
    rows = [bench(p, n, seeds) for p in ("default", "thesis")]
    for r in rows:
        print(json.dumps(r))
    return rows


if __name__ == "__main__":
    main()
