"""Benchmark: the full analysis pipeline, 3 mappings x 20 c_t x 10 repeats on a 4096-cell colony.

    python benchmarks/bench_analyze.py                       # Leiden (default), 4096 cells
    python benchmarks/bench_analyze.py --algorithm louvain   # our signed Louvain
    python benchmarks/bench_analyze.py --write               # also time write_outputs (domains.h5, tables, PNGs)
    python benchmarks/bench_analyze.py --smoke               # tiny size, for the test suite
    python benchmarks/bench_analyze.py --cells 100000 --workers 2               # the 10^5-cell sweep
    python benchmarks/bench_analyze.py --cells 100000 --workers 2 --ct-min 0.05 # c_t 0.05 .. 0.99
    python benchmarks/bench_analyze.py --cells 100000 --ct 0.05 --mappings linear   # one low c_t
    python benchmarks/bench_analyze.py --cells 1000000 --ct 0.3 0.96 --repeats 2    # 10^6 cells

Every run prints the peak resident memory of this process and of its worker processes
(``resource.getrusage``, the largest single process), so memory bounds can be checked at
sizes too large for the test suite.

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
import resource
import tempfile
import time

import numpy as np

from sessile import analyze_colony, write_outputs
from sessile.analysis.synthetic import patches_for_cells, planted_domains
from sessile.config import AnalysisConfig


def _peak_rss_mb() -> tuple[float, float]:
    """Peak resident memory [MB] of this process and of its largest finished child (Linux: KiB)."""
    return (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)


def run(n_cells: int, n_ct: int, repeats: int, algorithm: str, write: bool, cts=None,
        mappings=("heaviside", "signum", "linear"), workers=None, ct_min: float = 0.5) -> dict:
    """Time ``analyze_colony`` (and ``write_outputs`` with ``write``); ``cts`` (list) overrides the
    ``n_ct`` values ``ct_min`` .. 0.99. Returns the stage timings [s] and ``peak_rss_mb``,
    ``peak_rss_workers_mb`` [MB]."""
    cts = [round(float(c), 4) for c in np.linspace(ct_min, 0.99, n_ct)] if cts is None else [float(c) for c in cts]
    config = AnalysisConfig(mappings=list(mappings), ct=cts, repeats=repeats, algorithm=algorithm)
    small, _ = planted_domains(n_side=2, patch_size=8.0, angle_noise=0.15, seed=1)
    analyze_colony(small, config.model_copy(update={"ct": cts[:2], "repeats": 2}))  # numba caches
    colony, _ = planted_domains(n_side=patches_for_cells(n_cells), patch_size=8.0, angle_noise=0.15, seed=0)
    t0 = time.perf_counter()
    result = analyze_colony(colony, config, workers=workers)
    total = time.perf_counter() - t0
    print(f"N = {colony.n}, contacts = {result.network.n_edges}, {len(mappings)} mappings x {len(cts)} c_t x "
          f"{repeats} repeats, algorithm = {algorithm}, workers = {workers}")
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
    nnz = max((m.nnz for m, _ in result.consensus.values()), default=0)
    print(f"  consensus on {result.consensus_cells.size} of {colony.n} cells, at most {nnz} entries")
    timings["peak_rss_mb"], timings["peak_rss_workers_mb"] = _peak_rss_mb()
    print(f"  peak RSS             {timings['peak_rss_mb']:7.0f} MB (largest worker "
          f"{timings['peak_rss_workers_mb']:.0f} MB)")
    return timings


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="tiny size")
    parser.add_argument("--algorithm", default="leiden", choices=["leiden", "louvain"])
    parser.add_argument("--write", action="store_true", help="also time write_outputs")
    parser.add_argument("--cells", type=int, default=4096, help="colony size (about; default 4096)")
    parser.add_argument("--ct", type=float, nargs="+", help="c_t values (default 20 from --ct-min to 0.99)")
    parser.add_argument("--ct-min", type=float, default=0.5, help="lowest of the 20 default c_t (default 0.5)")
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--mappings", nargs="+", default=["heaviside", "signum", "linear"])
    parser.add_argument("--workers", default=None,
                        help="processes for the (mapping, c_t) groups: an integer or auto (default: 1)")
    args = parser.parse_args(argv)
    workers = None if args.workers is None else args.workers if args.workers == "auto" else int(args.workers)
    if args.smoke:
        return run(200, 3, 2, args.algorithm, write=True)
    return run(args.cells, 20, args.repeats, args.algorithm, args.write, cts=args.ct, mappings=args.mappings,
               workers=workers, ct_min=args.ct_min)


if __name__ == "__main__":
    main()
