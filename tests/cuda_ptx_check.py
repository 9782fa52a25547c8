"""Compile every kernel of the CUDA backend to PTX for a real GPU, without one.

The simulator runs the kernels as Python and so does not type them; this check does
(numba's CUDA type inference and NVVM), with the argument types the backend passes:

    pip install nvidia-cuda-nvcc nvidia-cuda-nvrtc nvidia-nvvm   # NVVM and NVRTC, no driver needed
    python tests/cuda_ptx_check.py [--cc 9.0]

(with those wheels installed elsewhere: PYTHONPATH=DIR LD_LIBRARY_PATH=DIR/nvidia/cu13/lib).
Prints one line per kernel and exits non-zero if one does not compile. Not run by the test
suite: NVVM is not a dependency of sessile.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np


def kernels_and_args():
    """(name, kernel, example host arguments with the backend's types)."""
    from sessile.engine.cuda import division, kernels, neighbours, reduce
    from sessile.engine.state import LINEAGE_ARRAYS, ROD_ARRAYS, Lineage, ListArrays, Rods

    cap = 8
    rods = Rods(**{k: np.zeros((cap,) + s, dtype=d) for k, (s, d) in ROD_ARRAYS.items()})
    lineage = Lineage(**{k: np.zeros((cap,) + s, dtype=d) for k, (s, d) in LINEAGE_ARRAYS.items()})
    lists = ListArrays(np.zeros((cap, 4), np.int32), np.zeros(cap, np.int32), np.zeros((cap, 5)))
    f2 = np.zeros((cap, 2))
    f1 = np.zeros(cap)
    i64 = np.zeros(cap, np.int64)
    stats = np.zeros(4)
    istats = np.zeros(1, np.int64)
    body = (1.0, 1.0)
    law = (1.0, 2e6, 155.0, 471.0, 0.8)
    cells = (i64, i64, i64)
    return [
        ("reset_stats float", kernels.reset_stats, (stats,)),
        ("reset_stats int", kernels.reset_stats, (istats,)),
        ("derive", kernels.derive, (rods, body, 4)),
        ("drift", kernels.drift, (rods, lists.ref_ends, body, np.zeros(2), 1e-3, 1.001, 4, f2, stats, (1.0, 1e4, 2.0))),
        ("extent", kernels.extent, (rods, np.zeros((1, 2)), 4, stats)),
        ("moves", kernels.moves, (rods, lists.ref_ends, np.zeros(2), 1.0, np.zeros((1, 2)), 4, f1, stats)),
        ("forces", kernels.forces, (rods, lists, law, 2.79, 4, stats, (1.0, 1e4, 2.0))),
        ("kick", kernels.kick, (rods, 1e-3, 4)),
        ("_sum2", reduce._sum2, (f2, 4, f2)),
        ("_scan_chunks", reduce._scan_chunks, (i64, 4, 2, i64, i64)),
        ("_add_offsets", reduce._add_offsets, (i64, 4, 2, i64)),
        ("_bounds", neighbours._bounds, (rods.pos, rods.half, 4, np.zeros(5))),
        ("_bin", neighbours._bin, (rods.pos, 4, np.zeros(2), 2.0, 3, 3, i64, i64)),
        ("_place", neighbours._place, (i64, 4, i64, i64, i64)),
        ("_sort_bins", neighbours._sort_bins, (i64, 4, i64)),
        ("_build", neighbours._build, (rods, 4, 1.8, cells, 3, 3, lists, istats)),
        ("set_centre", neighbours.set_centre, (np.zeros((1, 2)), 4, np.zeros(2))),
        *[(f"_gather1 {a.dtype}", neighbours._gather1, (a, i64, 4, a)) for a in (f1, i64)],
        ("_gather2", neighbours._gather2, (f2, i64, 4, f2)),
        *[(f"_copy1 {a.dtype}", neighbours._copy1, (a, 4, a)) for a in (f1, i64, lists.count, np.zeros(cap, bool))],
        *[(f"_copy2 {a.dtype}", neighbours._copy2, (a, 4, a)) for a in (f2, lists.nbr)],
        ("flag_dividing", division.flag_dividing, (rods.length, lineage.l_split, 4, i64, istats)),
        ("take", division.take, (lineage.ids, i64, i64)),
        ("divide", division.divide, (i64, (f1, f1, i64), 4, 0.5, body, rods, lineage, lists.ref_ends)),
        ("mark", division.mark, (i64, 4, i64, 1)),
        ("drop", division.drop, (i64, i64)),
        ("survivors", division.survivors, (i64, i64, 4, i64)),
        ("inherit_rows", division.inherit_rows, ((lists.nbr, lists.count), i64, i64, 4,
                                                 (lists.nbr, lists.count), istats)),
    ]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cc", default="9.0", help="compute capability, e.g. 8.0 or 9.0")
    args = ap.parse_args(argv)
    if os.environ.get("NUMBA_ENABLE_CUDASIM") == "1":
        raise SystemExit("cuda_ptx_check.py: unset NUMBA_ENABLE_CUDASIM (the simulator compiles nothing)")
    from numba import cuda, typeof

    cc = tuple(int(v) for v in args.cc.split("."))
    # device functions are compiled for the current device's compute capability; with no
    # driver there is none, so name the one asked for
    from types import SimpleNamespace

    from numba.cuda import dispatcher

    dispatcher.get_current_device = lambda: SimpleNamespace(compute_capability=cc)
    failed = 0
    for name, kernel, example in kernels_and_args():
        sig = tuple(typeof(a) for a in example)
        try:
            ptx, _ = cuda.compile_ptx(kernel.py_func, sig, cc=cc)
            print(f"ok    {name:22s} {len(ptx):7d} chars of PTX")
        except Exception as exc:  # noqa: BLE001 - reported
            failed += 1
            print(f"FAIL  {name:22s} {type(exc).__name__}: {str(exc).splitlines()[0][:300]}")
            if os.environ.get("VERBOSE"):
                print(exc)
    print(f"{failed} of {len(kernels_and_args())} kernels failed to compile")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
