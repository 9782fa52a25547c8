"""Time ``read_cellprofiler`` (CSV parse + diameter estimate + Colony) on large frames.

The frames are made by tiling frame 89 of the shipped K-12 example (409 cells) k x k times
side by side, so the estimated diameter must stay that of the example.

    python benchmarks/bench_experimental_import.py           # ~10^3, 10^4, 10^5 cells
    python benchmarks/bench_experimental_import.py --smoke   # one tile, for CI
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from sessile.io.experimental import example_k12_path, read_cellprofiler, read_cellprofiler_frame


def tiled_table(k: int) -> pd.DataFrame:
    """Frame 89 of the example tiled k x k (ObjectNumber renumbered, tracking links dropped)."""
    rows = pd.read_csv(example_k12_path())
    rows = rows[rows.ImageNumber == 89]
    span_x = rows.AreaShape_Center_X.max() - rows.AreaShape_Center_X.min() + 50.0
    span_y = rows.AreaShape_Center_Y.max() - rows.AreaShape_Center_Y.min() + 50.0
    tiles = []
    for i in range(k):
        for j in range(k):
            tile = rows.copy()
            tile["AreaShape_Center_X"] += i * span_x
            tile["AreaShape_Center_Y"] += j * span_y
            tiles.append(tile)
    table = pd.concat(tiles, ignore_index=True)
    table["ObjectNumber"] = np.arange(1, len(table) + 1)
    return table.drop(columns=[c for c in table.columns if c.startswith("TrackObjects")])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="one tile only (CI)")
    args = parser.parse_args()
    reference_d = read_cellprofiler_frame(example_k12_path()).estimate_diameter_px()
    with tempfile.TemporaryDirectory() as tmp:
        for k in ([1] if args.smoke else [2, 5, 16]):
            path = Path(tmp) / f"tiled_{k}.csv"
            tiled_table(k).to_csv(path, index=False)
            start = time.perf_counter()
            frame = read_cellprofiler_frame(path)
            parsed = time.perf_counter()
            d = frame.estimate_diameter_px()
            colony = frame.to_colony(d)
            done = time.perf_counter()
            assert abs(d - reference_d) < 1e-9, (d, reference_d)
            assert colony.n == 409 * k * k
            print(f"{colony.n:>7d} cells: read {parsed - start:6.3f} s, diameter + colony "
                  f"{done - parsed:6.3f} s, total {done - start:6.3f} s (d = {d:.3f} px)")
    # the public one-call path too
    read_cellprofiler(example_k12_path())


if __name__ == "__main__":
    main()
