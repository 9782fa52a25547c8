"""Benchmark: `sessile analyze` against a bare reference pipeline, in the same run.

    python benchmarks/bench_reference.py             # 4,374-cell colony, 3 mappings x 20 c_t x 10 repeats
    python benchmarks/bench_reference.py --cells 100000 --skip-reference
    python benchmarks/bench_reference.py --one-frame # one frame, default settings and outputs
    python benchmarks/bench_reference.py --smoke     # tiny size, for the test suite

The **bare reference** is the least a user would write by hand for the same community
detection: build the contact network (sessile's, its time excluded), then for every
mapping (heaviside, signum, linear) and c_t = 0.5 .. 0.99 (20 values) run 10 repeats of
igraph's ``community_leiden(objective_function="CPM", resolution=0, n_iterations=-1)``
on the edges with J != 0 (a new Graph per c_t), or scipy's connected components of the
edges with J > 0 for heaviside (once per repeat, as a naive loop would). No measures, no
outputs.

**sessile analyze** is the full command (:func:`sessile.commands.analyze.analyze_file`,
in-process and warm): reading the file, contact network, all colony measures, detection,
every partition's measures, NMI, tables, and the default outputs written to a folder.

The ratio ``analyze / reference`` is the number to quote (the target: at most 1): the
machine is shared, so absolute times drift; both run in one process, interleaved over
``--rounds`` rounds (default 5), and the median of the per-round ratios is reported.
Also reported: the ratio of CPU seconds (ours including the forked worker and figure
processes), which a loaded machine disturbs less than wall time.
The colony is :func:`sessile.analysis.synthetic.planted_domains` (aligned patches with
0.15 rad orientation noise).
"""
from __future__ import annotations

import argparse
import random
import tempfile
import time
from pathlib import Path

import numpy as np

CTS = [round(float(c), 4) for c in np.linspace(0.5, 0.99, 20)]
MAPPINGS = ("heaviside", "signum", "linear")


def _cpu_seconds() -> float:
    """User + system CPU seconds of this process and of its ended child processes (the
    analysis's forked workers and figure process are waited for, so they count)."""
    import resource

    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def reference(network, cts, repeats: int) -> float:
    """Seconds for the bare pipeline on ``network`` (a ContactNetwork)."""
    import igraph
    from scipy import sparse
    from scipy.sparse import csgraph

    c = network.angle
    edges = np.column_stack([network.i, network.j])
    t0 = time.perf_counter()
    for mapping in MAPPINGS:
        for ct in cts:
            if mapping == "heaviside":
                keep = c >= ct
                for _ in range(repeats):
                    adj = sparse.coo_array((np.ones(int(keep.sum())), (network.i[keep], network.j[keep])),
                                           shape=(network.n, network.n)).tocsr()
                    csgraph.connected_components(adj, directed=False)
                continue
            w = np.where(c >= ct, 1.0, -1.0) if mapping == "signum" else c - ct
            keep = w != 0
            g = igraph.Graph(n=network.n, edges=edges[keep], edge_attrs={"weight": w[keep]})
            for r in range(repeats):
                random.seed(r)
                g.community_leiden(objective_function="CPM", weights="weight", resolution=0, n_iterations=-1)
    return time.perf_counter() - t0


def run(n_cells: int, cts, repeats: int, skip_reference: bool = False, rounds: int = 1, workers="auto") -> dict:
    """Time the reference and ``sessile analyze`` ``rounds`` times each, interleaved (reference,
    analyze, reference, analyze, ...), and report the medians and the median of the per-round
    ratios (a load change on the shared machine then hits both alike)."""
    import statistics

    from sessile.analysis.network.contacts import contact_network
    from sessile.analysis.synthetic import patches_for_cells, planted_domains
    from sessile.commands.analyze import analyze_file
    from sessile.config import AnalysisConfig
    from sessile.io.trajectory import write_colony

    config = AnalysisConfig(mappings=list(MAPPINGS), ct=list(cts), repeats=repeats)
    colony, _ = planted_domains(n_side=patches_for_cells(n_cells), patch_size=8.0, angle_noise=0.15, seed=0)
    small, _ = planted_domains(n_side=2, patch_size=8.0, angle_noise=0.15, seed=1)
    out = {"N": colony.n, "reference_times": [], "analyze_times": [], "reference_cpu": [], "analyze_cpu": []}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        write_colony(tmp / "small.h5", small)
        write_colony(tmp / "colony.h5", colony)
        analyze_file(tmp / "small.h5", tmp / "warm", config=config.model_copy(update={"ct": list(cts)[:2],
                                                                                      "repeats": 2}), quiet=True)
        net = contact_network(colony)
        for k in range(rounds):
            if not skip_reference:
                c0 = _cpu_seconds()
                out["reference_times"].append(reference(net, cts, repeats))
                out["reference_cpu"].append(_cpu_seconds() - c0)
            c0 = _cpu_seconds()
            t0 = time.perf_counter()
            result = analyze_file(tmp / "colony.h5", tmp / f"out{k}", config=config, quiet=True, workers=workers)
            out["analyze_times"].append(time.perf_counter() - t0)
            out["analyze_cpu"].append(_cpu_seconds() - c0)
            if k == 0:
                out["files"] = sum(1 for p in (tmp / "out0").rglob("*") if p.is_file())
                out["bytes"] = sum(p.stat().st_size for p in (tmp / "out0").rglob("*") if p.is_file())
            line = f"  round {k + 1}: analyze {out['analyze_times'][-1]:6.2f} s ({out['analyze_cpu'][-1]:.2f} CPU s)"
            if not skip_reference:
                line += f", reference {out['reference_times'][-1]:6.2f} s, " \
                        f"ratio {out['analyze_times'][-1] / out['reference_times'][-1]:.3f}; CPU seconds " \
                        f"{out['analyze_cpu'][-1]:.2f} / {out['reference_cpu'][-1]:.2f} = " \
                        f"{out['analyze_cpu'][-1] / out['reference_cpu'][-1]:.3f}"
            print(line, flush=True)
    out["analyze"] = statistics.median(out["analyze_times"])
    print(f"N = {colony.n}, contacts = {net.n_edges}, {len(MAPPINGS)} mappings x {len(cts)} c_t x {repeats} repeats, "
          f"{rounds} interleaved round(s), workers = {workers}")
    if not skip_reference:
        out["reference"] = statistics.median(out["reference_times"])
        print(f"  bare reference (igraph Leiden n_iterations=-1 + scipy components) median {out['reference']:7.2f} s")
    print(f"  sessile analyze (all measures, outputs written)                    median {out['analyze']:7.2f} s")
    print("    last round by stage:")
    for stage, seconds in result.timings.items():
        print(f"      {stage:28s} {seconds:7.2f}")
    print(f"  output folder: {out['files']} files, {out['bytes'] / 1e6:.2f} MB")
    if not skip_reference:
        ratios = [a / r for a, r in zip(out["analyze_times"], out["reference_times"])]
        out["ratios"] = ratios
        out["ratio"] = statistics.median(ratios)
        print(f"  ratio analyze / reference: median {out['ratio']:.3f}, range {min(ratios):.3f} .. {max(ratios):.3f}")
        cpu = [a / r for a, r in zip(out["analyze_cpu"], out["reference_cpu"])]
        out["cpu_ratio"] = statistics.median(cpu)
        print(f"  CPU seconds analyze (with its worker processes) / reference: median {out['cpu_ratio']:.3f}, "
              f"range {min(cpu):.3f} .. {max(cpu):.3f}")
    return out


def one_frame(n_cells: int, rounds: int) -> dict:
    """Median seconds of one-frame ``sessile analyze`` with the default settings (linear,
    c_t = 0.96, 10 repeats) and default outputs, in-process and warm (the target: < 3 s at
    4,000 cells)."""
    import statistics

    from sessile.analysis.synthetic import patches_for_cells, planted_domains
    from sessile.commands.analyze import analyze_file
    from sessile.io.trajectory import write_colony

    colony, _ = planted_domains(n_side=patches_for_cells(n_cells), patch_size=8.0, angle_noise=0.15, seed=0)
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        write_colony(tmp / "colony.h5", colony)
        analyze_file(tmp / "colony.h5", tmp / "warm", quiet=True)
        for k in range(rounds):
            t0 = time.perf_counter()
            analyze_file(tmp / "colony.h5", tmp / f"out{k}", quiet=True)
            times.append(time.perf_counter() - t0)
    out = {"N": colony.n, "times": times, "median": statistics.median(times)}
    print(f"one frame, default settings and outputs, N = {colony.n}: median {out['median']:.2f} s "
          f"over {rounds} rounds ({', '.join(f'{t:.2f}' for t in times)})")
    return out


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="tiny size")
    parser.add_argument("--cells", type=int, default=4374)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--skip-reference", action="store_true")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds of reference and analyze")
    parser.add_argument("--workers", default="auto", help="sessile analyze --workers (default auto; 1: serial)")
    parser.add_argument("--one-frame", action="store_true", help="time one-frame analyze with the default settings")
    args = parser.parse_args(argv)
    if args.one_frame:
        return one_frame(200 if args.smoke else args.cells, 2 if args.smoke else args.rounds)
    workers = args.workers if args.workers == "auto" else int(args.workers)
    if args.smoke:
        return run(200, CTS[::7], 2, rounds=2)
    return run(args.cells, CTS, args.repeats, args.skip_reference, args.rounds, workers)


if __name__ == "__main__":
    main()
