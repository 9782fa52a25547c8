"""Benchmark: order, structure, packing and domain measures, and colony drawing, at 1e4 and 1e5 cells.

    python benchmarks/bench_measures.py            # 1e4 and 1e5 cells
    python benchmarks/bench_measures.py --smoke    # tiny size, for the test suite

The colony is :func:`sessile.analysis.synthetic.planted_domains` (dense aligned patches
of about 50 cells, rod lengths 2-3 d) and the partition is the planted one; the
silhouette is also timed on a coarse partition (16 patches per domain) and on the Heaviside
partition at c_t = 0.25, near percolation, where one domain touches hundreds of others (about
160 (cell, adjacent domain) pairs per cell at 1e5 cells). Times exclude
the first (JIT) call and are the best of ``--repeat`` runs. "packing (delaunay ref)" is
the Qhull-tessellation reference of the packing fraction (same areas), and "per-frame" the
contact network and all colony-level measures of one frame (the target: < 5 s at 1e5 cells).
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from sessile.analysis.detection.communities import detect_communities
from sessile.analysis.network.contacts import contact_network
from sessile.analysis.measures.domains import enclosing_radius, silhouette
from sessile.analysis.measures.order import domain_nematic_order, radial_nematic_order
from sessile.analysis.measures.packing import packing_fraction
from sessile.reporting.pipeline import colony_measures
from sessile.analysis.measures.correlation import polar_pair_correlation
from sessile.analysis.measures.density import radial_distribution
from sessile.analysis.synthetic import patches_for_cells, planted_domains
from sessile.viz.figures import colony_figure, save_figure


def _best(func, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = func()
        times.append(time.perf_counter() - t0)
    return min(times), result


def run(sizes, repeat):
    rows = []
    for target in sizes:
        colony, labels = planted_domains(n_side=patches_for_cells(target), patch_size=8.0, angle_noise=0.1, seed=0)
        net = contact_network(colony)
        coarse = labels // 16
        percolating = detect_communities(net, "heaviside", 0.25, repeats=1)[0].membership
        cases = {
            "S_sigma": lambda: domain_nematic_order(colony.u, labels),
            "S_r": lambda: radial_nematic_order(colony),
            "r_sigma": lambda: enclosing_radius(colony, labels),
            "silhouette": lambda: silhouette(colony.u, labels, net.i, net.j),
            "silhouette_coarse": lambda: silhouette(colony.u, coarse, net.i, net.j),
            "silhouette_heaviside_0.25": lambda: silhouette(colony.u, percolating, net.i, net.j),
            "g(r)": lambda: radial_distribution(colony),
            "C2(r)": lambda: polar_pair_correlation(colony),
            "packing": lambda: packing_fraction(colony),
            "packing (delaunay ref)": lambda: packing_fraction(colony, method="delaunay"),
            "per-frame (network + colony_measures)": lambda: colony_measures(colony, contact_network(colony)),
        }
        timings = {}
        for name, func in cases.items():
            func()  # compile / load the numba cache
            timings[name], _ = _best(func, repeat)
        with tempfile.TemporaryDirectory() as tmp:
            def draw():
                return save_figure(colony_figure(colony), Path(tmp) / "colony")
            timings["draw png+pdf"], _ = _best(draw, 1)
        rows.append((colony.n, timings))
        print(f"N = {colony.n:7d}  " + "  ".join(f"{k} = {v * 1e3:7.1f} ms" for k, v in timings.items()))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="tiny size, one repeat")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    if args.smoke:
        return run([300], 1)
    return run([10_000, 100_000], args.repeat)


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
