"""Benchmark: contact network construction for 1e4 and 1e5 cells (target < 1 s for 1e5).

    python benchmarks/bench_contacts.py            # 1e4 and 1e5 cells
    python benchmarks/bench_contacts.py --smoke    # tiny size, for the test suite

The colony is :func:`sessile.analysis.synthetic.planted_domains` (dense, aligned patches,
rod lengths 2-3 d, about 4 contacts per cell). Times exclude the first (JIT) call and are
the best of ``--repeat`` runs.
"""
from __future__ import annotations

import argparse
import time

from sessile.analysis.network.contacts import candidate_pairs, contact_network
from sessile.analysis.synthetic import patches_for_cells, planted_domains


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
        colony, _ = planted_domains(n_side=patches_for_cells(target), patch_size=8.0, angle_noise=0.1, seed=0)
        contact_network(colony)  # compile / load the numba cache
        half = 0.5 * (colony.length - colony.diameter)
        t_pairs, (ci, _) = _best(lambda: candidate_pairs(colony.x, half, 1.2), repeat)
        t_total, net = _best(lambda: contact_network(colony), repeat)
        rows.append((colony.n, ci.size, net.n_edges, float(net.contact_number.mean()), t_pairs, t_total))
        print(f"N = {colony.n:7d}  candidates = {ci.size:8d}  contacts = {net.n_edges:7d}  "
              f"<N_c> = {rows[-1][3]:.2f}  k-d tree = {t_pairs * 1e3:7.1f} ms  total = {t_total * 1e3:7.1f} ms")
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="tiny size, one repeat")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    if args.smoke:
        return run([300], 1)
    return run([10_000, 100_000], args.repeat)


if __name__ == "__main__":
    main()
