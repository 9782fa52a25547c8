"""Time ``sessile import masks``: one large label mask, and a long tracked time-lapse.

The masks are rows of rods lying end to end (width 12 px, a 1-px seam between neighbours),
rasterised with one NumPy pass per frame and relabelled at random in every frame. In the
time-lapse every rod grows by ``growth`` per frame and divides in place past 2 x 36 px; each
row is laid out again from its middle, so rods towards the ends are pushed outwards as in a
growing colony.

    python benchmarks/bench_import_masks.py            # 2048 x 2048 with 3,000 cells; 100 frames of ~2,000
    python benchmarks/bench_import_masks.py --smoke    # tiny sizes, for CI

Targets (issue "Real microscopy in"): the single mask in under 2 s, the time-lapse tracked in
under 30 s. Reported: read + measure + write of the single mask, and for the time-lapse the
whole import (read, measure, track, write) with the time spent in tracking alone.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import tifffile

WIDTH = 12.0
GAP = 1.0
PITCH = WIDTH + GAP


def rasterise_rows(rows: list, shape: tuple, rng) -> tuple[np.ndarray, int]:
    """(Y, X) uint32 labels of rows of horizontal capsules, and the cell count.

    ``rows[i]`` is an array of rod lengths [px] of row i, laid end to end from the image's
    middle column with GAP px between rods; row i is centred on Y = (i + 1.5) * PITCH.
    """
    height, width = shape
    n_total = sum(len(r) for r in rows)
    labels = rng.permutation(n_total).astype(np.uint32) + 1
    out = np.zeros(shape, dtype=np.uint32)
    first = 0
    cols = np.arange(width, dtype=np.float64)
    for i, lengths in enumerate(rows):
        y0 = (i + 1.5) * PITCH
        r0, r1 = int(np.ceil(y0 - WIDTH / 2)), int(np.floor(y0 + WIDTH / 2)) + 1
        if r1 > height:
            break
        total = lengths.sum() + GAP * (len(lengths) - 1)
        start = width / 2 - total / 2 + np.concatenate([[0.0], np.cumsum(lengths[:-1] + GAP)])
        centre = start + lengths / 2
        k = np.clip(np.searchsorted(start, cols, side="right") - 1, 0, len(lengths) - 1)
        half = (lengths[k] - WIDTH) / 2
        dx = np.maximum(np.abs(cols - centre[k]) - half, 0.0)
        dy = np.arange(r0, r1, dtype=np.float64)[:, None] - y0
        inside = dx[None, :] ** 2 + dy ** 2 <= (WIDTH / 2) ** 2
        out[r0:r1] = np.where(inside, labels[first + k][None, :], 0)
        first += len(lengths)
    return out, n_total


def single_mask(n_rows: int, per_row: int, shape: tuple, seed: int = 0) -> tuple[np.ndarray, int]:
    rng = np.random.default_rng(seed)
    rows = [rng.uniform(2 * WIDTH, 4 * WIDTH, per_row) for _ in range(n_rows)]
    return rasterise_rows(rows, shape, rng)


def time_lapse(n_rows: int, per_row: int, frames: int, growth: float, seed: int = 0):
    """Frames of growing rows, the cell counts, and the number of divisions."""
    rng = np.random.default_rng(seed)
    rows = [rng.uniform(36.0, 72.0, per_row) for _ in range(n_rows)]
    history, divisions = [], 0
    for k in range(frames):
        if k:
            grown = []
            for lengths in rows:
                new = []
                for x in lengths * growth:
                    if x > 72.0:  # divides in place into two halves with a seam between them
                        new += [(x - GAP) / 2] * 2
                        divisions += 1
                    else:
                        new.append(x)
                grown.append(np.array(new))
            rows = grown
        history.append([r.copy() for r in rows])
    widest = max(r.sum() + GAP * len(r) for r in history[-1])
    shape = (int((n_rows + 3) * PITCH), int(widest + 4 * WIDTH))
    images, counts = [], []
    for snapshot in history:
        image, n = rasterise_rows(snapshot, shape, rng)
        images.append(image)
        counts.append(n)
    return images, counts, divisions


def run_single(tmp: Path, n_rows: int, per_row: int, shape: tuple) -> dict:
    from sessile.io.masks import import_masks
    from sessile.io.tracking import write_timelapse

    image, n = single_mask(n_rows, per_row, shape)
    path = tmp / "single.tif"
    tifffile.imwrite(path, image.astype(np.uint16))
    start = time.perf_counter()
    result = import_masks([path])
    write_timelapse(tmp / "single.h5", result.timelapse, source={"importer": "masks"}, overwrite=True)
    elapsed = time.perf_counter() - start
    colony = result.timelapse.colonies[0]
    assert colony.n == n, (colony.n, n)
    assert abs(result.diameter_px - WIDTH) < 0.1 * WIDTH, result.diameter_px
    print(f"single mask {shape[0]} x {shape[1]}, {n} cells: {elapsed:.3f} s "
          f"(d = {result.diameter_px:.2f} px, {result.diameter_from})")
    return {"shape": shape, "n": n, "single_s": elapsed}


def run_lapse(tmp: Path, n_rows: int, per_row: int, frames: int, growth: float) -> dict:
    import sessile.io.tracking as tracking
    from sessile.io.masks import import_masks
    from sessile.io.tracking import write_timelapse

    images, counts, divisions = time_lapse(n_rows, per_row, frames, growth)
    path = tmp / "lapse.tif"
    tifffile.imwrite(path, np.stack(images).astype(np.uint16), photometric="minisblack")
    spent = {"track": 0.0}
    link, overlap = tracking.link_frames, tracking.overlap_matrix

    def timed(fn):
        def wrapper(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                spent["track"] += time.perf_counter() - t0
        return wrapper

    tracking.link_frames, tracking.overlap_matrix = timed(link), timed(overlap)
    try:
        start = time.perf_counter()
        result = import_masks([path], frame_interval=5.0)
        write_timelapse(tmp / "lapse.h5", result.timelapse, source={"importer": "masks"}, overwrite=True)
        elapsed = time.perf_counter() - start
    finally:
        tracking.link_frames, tracking.overlap_matrix = link, overlap
    found = [c.n for c in result.timelapse.colonies]
    assert found == counts, (found[:5], counts[:5])
    assert result.timelapse.n_divisions == divisions, (result.timelapse.n_divisions, divisions)
    print(f"time-lapse {frames} frames of {counts[0]}..{counts[-1]} cells (mean {np.mean(counts):.0f}), "
          f"{images[0].shape[0]} x {images[0].shape[1]} px, {divisions} divisions: import {elapsed:.2f} s, "
          f"of which tracking {spent['track']:.2f} s")
    return {"frames": frames, "mean_cells": float(np.mean(counts)), "lapse_s": elapsed, "track_s": spent["track"],
            "divisions": divisions}


def main(argv=None) -> list:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="tiny sizes (CI)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if args.smoke:
            return [run_single(tmp, 6, 5, (128, 256)), run_lapse(tmp, 4, 4, 5, 1.1)]
        return [run_single(tmp, 150, 20, (2048, 2048)), run_lapse(tmp, 40, 35, 100, 1.007)]


if __name__ == "__main__":
    main()
