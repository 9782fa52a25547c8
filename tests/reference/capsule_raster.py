"""A plain capsule rasteriser: label images of rods of known size, for the mask importer's tests.

Independent of :mod:`sessile.io.masks`: each capsule is its axis segment dilated by the radius
w/2, and a pixel (row r, column c), centred at (X, Y) = (c, r), belongs to it when its centre
is within w/2 of the segment (the textbook point-to-segment distance, one capsule at a time).
Where capsules touch or overlap, a pixel goes to the capsule whose surface is deepest (most
negative signed distance), and a pixel is left as background when the two deepest capsules
are within ``gap`` px of each other in signed distance: a ``gap``-wide seam of background
between touching cells, as segmenters leave one.
"""
from __future__ import annotations

import numpy as np


def point_segment_distance(px, py, ax, ay, bx, by):
    """Distance from points (px, py) to the segment from (ax, ay) to (bx, by) (broadcasting)."""
    dx, dy = bx - ax, by - ay
    den = dx * dx + dy * dy
    t = np.where(den > 0, ((px - ax) * dx + (py - ay) * dy) / np.where(den > 0, den, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    return np.hypot(px - (ax + t * dx), py - (ay + t * dy))


def rasterise(shape, centre, angle, length, width, *, gap: float = 0.0, labels=None) -> np.ndarray:
    """A (Y, X) uint32 label image of capsules.

    Parameters
    ----------
    shape : (int, int)
        Image shape (rows, columns).
    centre : (N, 2) float
        Capsule centres (X, Y) [px], X = column, Y = row.
    angle : (N,) float
        Axis angle [rad] from the +X (column) axis towards +Y (down the rows).
    length, width : (N,) float
        End-to-end length L and width w [px] (L >= w).
    gap : float
        Background seam [px] between touching capsules (0: none).
    labels : (N,) int, optional
        Label of each capsule (default 1..N).
    """
    centre = np.asarray(centre, dtype=float).reshape(-1, 2)
    n = centre.shape[0]
    angle = np.broadcast_to(np.asarray(angle, dtype=float), (n,))
    length = np.broadcast_to(np.asarray(length, dtype=float), (n,))
    width = np.broadcast_to(np.asarray(width, dtype=float), (n,))
    labels = np.arange(1, n + 1) if labels is None else np.asarray(labels)
    best = np.full(shape, np.inf)
    second = np.full(shape, np.inf)
    owner = np.zeros(shape, dtype=np.uint32)
    for k in range(n):
        half = 0.5 * (length[k] - width[k])
        ux, uy = np.cos(angle[k]), np.sin(angle[k])
        ax, ay = centre[k, 0] - half * ux, centre[k, 1] - half * uy
        bx, by = centre[k, 0] + half * ux, centre[k, 1] + half * uy
        reach = half + width[k] / 2 + gap + 2
        c0, c1 = int(max(np.floor(centre[k, 0] - reach), 0)), int(min(np.ceil(centre[k, 0] + reach) + 1, shape[1]))
        r0, r1 = int(max(np.floor(centre[k, 1] - reach), 0)), int(min(np.ceil(centre[k, 1] + reach) + 1, shape[0]))
        if c0 >= c1 or r0 >= r1:
            continue
        yy, xx = np.mgrid[r0:r1, c0:c1]
        sd = point_segment_distance(xx.astype(float), yy.astype(float), ax, ay, bx, by) - width[k] / 2
        b, s2, o = best[r0:r1, c0:c1], second[r0:r1, c0:c1], owner[r0:r1, c0:c1]
        deeper = sd < b
        s2[:] = np.where(deeper, b, np.minimum(s2, sd))
        o[deeper] = labels[k]
        b[:] = np.where(deeper, sd, b)
    inside = best <= 0
    if gap > 0:
        with np.errstate(invalid="ignore"):  # inf - inf far from every capsule: outside anyway
            inside &= (second - best) >= gap
    return np.where(inside, owner, 0).astype(np.uint32)
