"""A kinematic growing colony for the tracking tests: rows of rods that grow, push each other
apart and divide, with the true identity and lineage of every cell in every frame.

Each row is a chain of rods lying end to end along x, centred on the row's middle. Every
frame each rod grows by the factor ``growth``; the chain is laid out again from its middle
(so the end rods are pushed outwards, as in a growing colony), with ``gap`` px between
neighbours. A rod longer than ``split`` divides into two halves (each ``(L - gap)/2`` long)
in its place. Rows lie ``width + gap`` px apart, so rods never overlap.
"""
from __future__ import annotations

import numpy as np

from .capsule_raster import rasterise


def growing_rows(n_rows=3, n_cells=3, frames=6, width=10.0, length=(30.0, 50.0), growth=1.12, split=60.0,
                 gap=1.0, seed=0, shape=None):
    """Frames of a growing colony.

    Returns ``(images, truth)``: ``images`` a list of (Y, X) uint32 label images (labels
    shuffled in every frame); ``truth`` a list of dicts per frame with ``label`` (N,),
    ``id`` (N,), ``parent`` (N,) (true mother id, -1 for the first frame's cells),
    ``centre`` (N, 2) (X, Y) [px], ``length`` (N,) [px]. Ids are unique; a dividing rod's
    id ends and its two daughters get new ids.
    """
    rng = np.random.default_rng(seed)
    next_id = 0
    rows = []
    for _ in range(n_rows):
        lens = list(rng.uniform(*length, n_cells))
        ids = list(range(next_id, next_id + n_cells))
        next_id += n_cells
        rows.append({"len": lens, "id": ids, "parent": [-1] * n_cells})
    history = []
    for k in range(frames):
        if k:
            for row in rows:
                new = {"len": [], "id": [], "parent": []}
                for ln, i, p in zip(row["len"], row["id"], row["parent"]):
                    ln *= growth
                    if ln > split:
                        half = (ln - gap) / 2
                        new["len"] += [half, half]
                        new["id"] += [next_id, next_id + 1]
                        new["parent"] += [i, i]
                        next_id += 2
                    else:
                        new["len"].append(ln)
                        new["id"].append(i)
                        new["parent"].append(p)
                row.update(new)
        history.append([dict(len=list(r["len"]), id=list(r["id"]), parent=list(r["parent"])) for r in rows])
    widest = max(sum(r["len"]) + gap * (len(r["len"]) - 1) for r in history[-1])
    if shape is None:
        shape = (int(n_rows * (width + gap) + 4 * width), int(widest + 4 * width))
    mid_x = shape[1] / 2
    images, truth = [], []
    for k, snapshot in enumerate(history):
        centre, lens, ids, parents = [], [], [], []
        for r, row in enumerate(snapshot):
            y = 2 * width + r * (width + gap)
            total = sum(row["len"]) + gap * (len(row["len"]) - 1)
            x = mid_x - total / 2
            for ln, i, p in zip(row["len"], row["id"], row["parent"]):
                centre.append((x + ln / 2, y))
                x += ln + gap
                lens.append(ln)
                ids.append(i)
                parents.append(p)
        n = len(ids)
        labels = rng.permutation(np.arange(1, n + 1)) * 7 + 3  # shuffled, not 1..N
        images.append(rasterise(shape, np.array(centre), np.zeros(n), np.array(lens), width, gap=gap, labels=labels))
        truth.append({"label": labels, "id": np.array(ids), "parent": np.array(parents),
                      "centre": np.array(centre), "length": np.array(lens)})
    return images, truth
