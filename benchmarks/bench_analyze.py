"""Benchmark: the full analysis pipeline, 3 mappings x 20 c_t x 10 repeats on a 4096-cell colony.

    python benchmarks/bench_analyze.py                       # Leiden (default), 4096 cells
    python benchmarks/bench_analyze.py --algorithm louvain   # our signed Louvain
    python benchmarks/bench_analyze.py --write               # also time write_outputs (domains.h5, tables, PNGs)
    python benchmarks/bench_analyze.py --smoke               # tiny size, for the test suite

The colony is :func:`sessile.analysis.synthetic.planted_domains` (aligned patches with
15 degree orientation noise). ``analyze_colony`` is timed as a whole: contact network,
colony measures (g, C2, S_r, eta, contacts), detection for heaviside, signum and linear at
c_t = 0.5 .. 0.99, every partition's measures, the mean pairwise NMI, tables and
consensus matrices. Issue 3's target for the sweep: under 15 s on the 2-core machine; issue
10's: no slower than a bare igraph + scipy pipeline (``bench_reference.py`` times both).
A warm-up on a small colony loads the numba caches first.
"""
from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

from sessile import analyze_colony, write_outputs
from sessile.analysis.synthetic import patches_for_cells, planted_domains
from sessile.config import AnalysisConfig


def run(n_cells: int, n_ct: int, repeats: int, algorithm: str, write: bool) -> dict:
    cts = [round(float(c), 4) for c in np.linspace(0.5, 0.99, n_ct)]
    config = AnalysisConfig(mappings=["heaviside", "signum", "linear"], ct=cts, repeats=repeats, algorithm=algorithm)
    small, _ = planted_domains(n_side=2, patch_size=8.0, angle_noise=0.15, seed=1)
    analyze_colony(small, config.model_copy(update={"ct": cts[:2], "repeats": 2}))  # numba caches
    colony, _ = planted_domains(n_side=patches_for_cells(n_cells), patch_size=8.0, angle_noise=0.15, seed=0)
    t0 = time.perf_counter()
    result = analyze_colony(colony, config)
    total = time.perf_counter() - t0
    print(f"N = {colony.n}, contacts = {result.network.n_edges}, 3 mappings x {n_ct} c_t x {repeats} repeats, "
          f"algorithm = {algorithm}")
    for stage, seconds in result.timings.items():
        print(f"  {stage:20s} {seconds:7.2f} s")
    print(f"  analyze_colony total {total:7.2f} s")
    timings = {"analyze_colony": total, **result.timings}
    if write:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            write_outputs(result, tmp)
            timings["write_outputs"] = time.perf_counter() - t0
        n_labels = sum(len(p) for p in result.partitions.values()) * result.colony.n
        print(f"  write_outputs        {timings['write_outputs']:7.2f} s  ({n_labels} labels in domains.h5)")
    return timings


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="tiny size")
    parser.add_argument("--algorithm", default="leiden", choices=["leiden", "louvain"])
    parser.add_argument("--write", action="store_true", help="also time write_outputs")
    args = parser.parse_args(argv)
    if args.smoke:
        return run(200, 3, 2, args.algorithm, write=True)
    return run(4096, 20, 10, args.algorithm, args.write)


if __name__ == "__main__":
    main()
