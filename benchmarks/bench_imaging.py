"""Time ``sessile synth`` and ``sessile segment``: one 2048 x 2048 phase-contrast frame of
3,000 cells.

The colony is a dense tiling of rods (lengths 2.5 to 5.5 d, 0.08 d apart along a row, rows
1.08 d apart), in square tiles of 16 d whose rods lie along x or along y in a checkerboard,
so that the segmenter meets cells touching side by side, end to end and at right angles.
The frame is rendered with the default optics (100x/1.45 phase contrast, 0.065 um/px: d =
15.4 px, oversample 2) and segmented with the classical method; the detection F1 against
the true masks is printed with the times.

    python benchmarks/bench_imaging.py            # 2048 x 2048, ~3,000 cells
    python benchmarks/bench_imaging.py --smoke    # a small frame, for CI

Targets (issue "Synthetic microscopy and the round trip"): rendering under 3 s, classical
segmentation under 5 s. The numba rasteriser is compiled (or loaded from its cache) by a
small warm-up render first, outside the timing.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

TILE = 16.0
ROW = 1.08
GAP = 0.08


def tiled_colony(side: float, seed: int = 0):
    """A Colony of rods tiling a square of ``side`` [d] centred on the origin (module docstring)."""
    from sessile.colony import Colony

    rng = np.random.default_rng(seed)
    xs, us, ls = [], [], []
    n_tiles = int(side // TILE)
    for a in range(n_tiles):
        for b in range(n_tiles):
            along_x = (a + b) % 2 == 0
            for r in range(int(TILE // ROW)):
                pos = 0.0
                while True:
                    length = rng.uniform(2.5, 5.5)
                    if pos + length > TILE:
                        break
                    s, t = pos + length / 2, (r + 0.5) * ROW
                    x, y = (s, t) if along_x else (t, s)
                    xs.append((a * TILE + x - side / 2, b * TILE + y - side / 2))
                    us.append((1.0, 0.0) if along_x else (0.0, 1.0))
                    ls.append(length)
                    pos += length + GAP
    return Colony(x=np.array(xs), u=np.array(us), length=np.array(ls))


def run(side: float, shape: tuple) -> dict:
    from sessile.imaging.render import ImagingParams, render_frame
    from sessile.imaging.roundtrip import detection_scores, match_labels
    from sessile.imaging.segment import segment_classical

    params = ImagingParams()
    colony = tiled_colony(side)
    warm = tiled_colony(TILE)
    render_frame(warm, params)  # compile or load the rasteriser outside the timing
    origin = (-shape[1] / params.diameter_px / 2, shape[0] / params.diameter_px / 2)
    t0 = time.perf_counter()
    frame = render_frame(colony, params, seed=1, origin=origin, shape=shape)
    render_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    labels = segment_classical(frame.image, params.diameter_px)
    segment_s = time.perf_counter() - t0
    scores = detection_scores(match_labels(frame.labels, labels))
    print(f"frame {shape[1]} x {shape[0]} px, {colony.n} cells: render {render_s:.2f} s (target < 3 s), "
          f"classical segmentation {segment_s:.2f} s (target < 5 s); F1 {scores['f1']:.3f} "
          f"(precision {scores['precision']:.3f}, recall {scores['recall']:.3f})")
    return {"n": colony.n, "shape": shape, "render_s": render_s, "segment_s": segment_s, **scores}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="a small frame (CI)")
    args = parser.parse_args(argv)
    if args.smoke:
        return run(2 * TILE, (600, 600))
    return run(8 * TILE, (2048, 2048))


if __name__ == "__main__":
    main()
