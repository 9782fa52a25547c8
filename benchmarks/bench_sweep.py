"""Benchmark: a c_t sweep, 3 mappings x 20 c_t x 10 repeats on a 4096-cell colony (target < 15 s).

    python benchmarks/bench_sweep.py                       # Leiden (default)
    python benchmarks/bench_sweep.py --algorithm louvain   # our signed Louvain
    python benchmarks/bench_sweep.py --smoke               # tiny size, for the test suite
    python benchmarks/bench_sweep.py --cells 100000 --ct-min 0.05   # 10^5 cells, c_t 0.05 .. 0.99

Mappings heaviside (connected components), signum and linear; c_t = 0.5 (--ct-min) .. 0.99. The
contact network is built once; its time is included. Each (mapping, c_t) also computes
the normalised quality of every repeat (part of detection). Leiden runs
``sessile.analysis.detection.communities.LEIDEN_ITERATIONS`` iterations (``--converged``: -1).
"""
from __future__ import annotations

import argparse
import resource
import time

import numpy as np

from sessile.analysis.detection.communities import detect_communities
from sessile.analysis.network.contacts import contact_network
from sessile.analysis.synthetic import patches_for_cells, planted_domains


def run(n_cells, n_ct, repeats, algorithm, n_iterations=None, ct_min=0.5):
    colony, _ = planted_domains(n_side=patches_for_cells(n_cells), patch_size=8.0, angle_noise=0.15, seed=0)
    warm = contact_network(colony)
    detect_communities(warm, "linear", 0.9, repeats=1, algorithm="louvain")  # load numba caches
    cts = np.linspace(ct_min, 0.99, n_ct)
    t0 = time.perf_counter()
    net = contact_network(colony)
    per_mapping = {}
    for mapping in ("heaviside", "signum", "linear"):
        t1 = time.perf_counter()
        n_domains = [np.mean([p.n_domains for p in detect_communities(net, mapping, ct, repeats=repeats,
                                                                        algorithm=algorithm,
                                                                        n_iterations=n_iterations)])
                     for ct in cts]
        per_mapping[mapping] = (time.perf_counter() - t1, n_domains)
    total = time.perf_counter() - t0
    print(f"N = {colony.n}, contacts = {net.n_edges}, {n_ct} c_t x {repeats} repeats, algorithm = {algorithm}")
    for mapping, (t, k) in per_mapping.items():
        print(f"  {mapping:10s} {t:7.2f} s   <K> from {k[0]:.0f} (c_t = {cts[0]:.2f}) to {k[-1]:.0f} (c_t = {cts[-1]:.2f})")
    print(f"  total      {total:7.2f} s")
    print(f"  peak RSS   {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:7.0f} MB")
    return total, per_mapping


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="tiny size")
    parser.add_argument("--algorithm", default="leiden", choices=["leiden", "louvain"])
    parser.add_argument("--converged", action="store_true", help="Leiden to convergence (n_iterations=-1)")
    parser.add_argument("--cells", type=int, default=4096)
    parser.add_argument("--ct-min", type=float, default=0.5, help="lowest of the 20 c_t (default 0.5)")
    args = parser.parse_args(argv)
    iterations = -1 if args.converged else None
    if args.smoke:
        return run(200, 3, 2, args.algorithm, iterations)
    return run(args.cells, 20, 10, args.algorithm, iterations, ct_min=args.ct_min)


if __name__ == "__main__":
    main()
