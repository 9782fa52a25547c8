"""Benchmark: temporal domains of 50 frames x 4,000 cells (target < 60 s and < 4 GB on 2 cores).

    python benchmarks/bench_temporal.py              # 50 frames x 4,000 cells
    python benchmarks/bench_temporal.py --smoke      # 3 frames x 300 cells, for the test suite
    python benchmarks/bench_temporal.py --frames 25 --cells 8000 --no-reference

The trajectory is synthetic: a :func:`~sessile.analysis.synthetic.planted_domains` colony
whose patch orientations drift by a random walk (0.05 rad per frame) under 0.15 rad of
per-cell noise; every frame 2 % of the cells are replaced by a daughter (a new id, the old
id as parent), so the lineage couplings are exercised. Linear mapping, c_t = 0.96, omega =
:data:`~sessile.analysis.temporal.DEFAULT_OMEGA` (0.0075), seed 0, leidenalg's multiplex
optimiser with the merged layout (the default).

Timed stages: contact networks and weights (``prepare_frames``), the supra-graph
(``build_supra_graph``), the leidenalg layers built with NumPy in both layouts (``merged``:
two layers; ``frames``: one per frame plus the coupling layer, leidenalg's own layout), the
optimiser, the events and lifetimes. The reference is leidenalg's ``time_slices_to_layers``
on the same frames, which builds the per-frame layout in Python loops (it couples equal ids
only, so it sees no lineage). Peak RSS is read after the pipeline (before the reference) and
at the end.
"""
from __future__ import annotations

import argparse
import resource
import time

import numpy as np

from sessile.analysis import temporal as tm
from sessile.analysis.synthetic import patches_for_cells, planted_domains
from sessile.colony import Colony


def peak_rss_gb() -> float:
    """Peak resident set size of this process so far [GB] (Linux reports kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6


def synthetic_trajectory(n_frames: int, n_cells: int, seed: int = 0) -> list[Colony]:
    """``n_frames`` colonies of about ``n_cells`` cells (module docstring)."""
    base, patch = planted_domains(n_side=patches_for_cells(n_cells), angle_noise=0.0, seed=seed)
    rng = np.random.default_rng(seed + 1)
    theta0 = base.theta
    drift = np.zeros(patch.max() + 1)
    ids = np.arange(base.n, dtype=np.int64)
    parents = np.full(base.n, -1, dtype=np.int64)
    next_id = base.n
    out = []
    for t in range(n_frames):
        if t:
            drift += rng.normal(0.0, 0.05, drift.size)
            born = np.flatnonzero(rng.random(base.n) < 0.02)
            parents = parents.copy()
            parents[born] = ids[born]
            ids = ids.copy()
            ids[born] = np.arange(next_id, next_id + born.size)
            next_id += born.size
        th = theta0 + drift[patch] + rng.normal(0.0, 0.15, base.n)
        out.append(Colony(x=base.x, u=np.column_stack([np.cos(th), np.sin(th)]), length=base.length,
                          id=ids, parent=parents, t=0.1 * t))
    return out


def _timed(timings: dict, name: str, func):
    t0 = time.perf_counter()
    result = func()
    timings[name] = time.perf_counter() - t0
    return result


def reference_layers(data, omega: float):
    """leidenalg's ``time_slices_to_layers`` on the frames of ``data`` (equal ids coupled)."""
    import igraph
    import leidenalg

    graphs = []
    for net, w, ids in zip(data.networks, data.weights, data.ids):
        keep = w != 0
        g = igraph.Graph(n=net.n, edges=np.column_stack([net.i[keep], net.j[keep]]).tolist())
        g.es["weight"] = w[keep].tolist()
        g.vs["id"] = ids.tolist()
        graphs.append(g)
    return leidenalg.time_slices_to_layers(graphs, interslice_weight=omega)


def run(n_frames: int, n_cells: int, omega: float = tm.DEFAULT_OMEGA, reference: bool = True) -> dict:
    la = tm.load_leidenalg()
    colonies = synthetic_trajectory(n_frames, n_cells)
    timings: dict[str, float] = {}
    t_start = time.perf_counter()
    data = _timed(timings, "prepare_frames", lambda: tm.prepare_frames(colonies, mapping="linear", ct=0.96))
    supra = _timed(timings, "supra_graph", lambda: tm.build_supra_graph(data, omega))
    labels = _timed(timings, "optimise", lambda: tm.optimise_temporal(supra, seed=0))
    res = tm.TemporalDomains(data=data, supra=supra, labels=labels, quality=tm.frame_qualities(data, supra, labels),
                             persistence=tm.persistence(supra, labels), seed=0)
    _timed(timings, "events_lifetimes", lambda: res.lifetimes())
    timings["pipeline"] = time.perf_counter() - t_start
    rss_pipeline = peak_rss_gb()
    _timed(timings, "layers_merged", lambda: tm._partitions(la, supra, "merged"))
    _timed(timings, "layers_frames", lambda: tm._partitions(la, supra, "frames"))
    if reference:
        _timed(timings, "time_slices_to_layers", lambda: reference_layers(data, omega))
    n = int(supra.n_nodes)
    print(f"{n_frames} frames x {data.sizes.mean():.0f} cells = {n} supra-nodes, {supra.intra_w.size} contact "
          f"edges with J != 0, {supra.coupling_w.size} couplings; omega = {omega:g}")
    print(f"domains {int(labels.max()) + 1}, persistence {np.nanmean(res.persistence):.3f}, "
          f"mean static Q {np.mean(res.quality):.4f}")
    for name, value in timings.items():
        print(f"  {name:22s} {value:8.2f} s")
    if reference:
        print(f"  ratio time_slices_to_layers / layers_frames: "
              f"{timings['time_slices_to_layers'] / max(timings['layers_frames'], 1e-9):.1f}x")
    print(f"  peak RSS after the pipeline {rss_pipeline:.2f} GB, at the end {peak_rss_gb():.2f} GB")
    return {"timings": timings, "rss_pipeline_gb": rss_pipeline, "rss_gb": peak_rss_gb(), "nodes": n}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="3 frames x 300 cells")
    parser.add_argument("--frames", type=int, default=50)
    parser.add_argument("--cells", type=int, default=4000)
    parser.add_argument("--omega", type=float, default=tm.DEFAULT_OMEGA)
    parser.add_argument("--no-reference", action="store_true", help="skip leidenalg's time_slices_to_layers")
    args = parser.parse_args(argv)
    if args.smoke:
        return run(3, 300, args.omega, reference=not args.no_reference)
    return run(args.frames, args.cells, args.omega, reference=not args.no_reference)


if __name__ == "__main__":
    main()
