"""Slow O(N^2) NumPy references for the contact network and the signed quality.

The axis distance here uses a different method from :mod:`sessile.physics.geometry`:
the distance of two segments is the smaller of (a) the four endpoint-to-segment
distances and (b) the line-to-line distance when the closest points of the two infinite
lines both fall inside the segments. This is exact for any pair (for parallel or
non-crossing segments (a) is attained), and it is evaluated for all N^2 pairs at once.
"""
from __future__ import annotations

import numpy as np


def _point_segment_distance(p, a, b):
    """Distance from points p to segments [a, b]; all (..., dim), broadcast."""
    ab = b - a
    denom = np.einsum("...k,...k->...", ab, ab)
    t = np.where(denom > 0, np.einsum("...k,...k->...", p - a, ab) / np.where(denom > 0, denom, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.linalg.norm(p - closest, axis=-1)


def naive_segment_distances(colony) -> np.ndarray:
    """(N, N) closest-approach distance of every pair of axis segments [d]."""
    p0, p1 = colony.endpoints()
    a0, a1 = p0[:, None, :], p1[:, None, :]
    b0, b1 = p0[None, :, :], p1[None, :, :]
    a0, a1, b0, b1 = np.broadcast_arrays(a0, a1, b0, b1)
    d = np.minimum.reduce([
        _point_segment_distance(a0, b0, b1), _point_segment_distance(a1, b0, b1),
        _point_segment_distance(b0, a0, a1), _point_segment_distance(b1, a0, a1),
    ])
    # Interior-interior closest points of the two infinite lines.
    da, db, r = a1 - a0, b1 - b0, a0 - b0
    aa = np.einsum("...k,...k->...", da, da)
    bb = np.einsum("...k,...k->...", db, db)
    ab = np.einsum("...k,...k->...", da, db)
    ar = np.einsum("...k,...k->...", da, r)
    br = np.einsum("...k,...k->...", db, r)
    denom = aa * bb - ab * ab
    ok = denom > 1e-9 * np.maximum(aa * bb, 1e-300)
    safe = np.where(ok, denom, 1.0)
    s = (ab * br - bb * ar) / safe
    t = (aa * br - ab * ar) / safe
    inside = ok & (s >= 0) & (s <= 1) & (t >= 0) & (t <= 1)
    gap = np.linalg.norm(r + s[..., None] * da - t[..., None] * db, axis=-1)
    return np.where(inside, np.minimum(d, gap), d)


def naive_contact_edges(colony, contact_distance=1.2):
    """Edges (i < j, sorted) with axis distance <= contact_distance; returns i, j, angle, distance."""
    dist = naive_segment_distances(colony)
    i, j = np.nonzero(np.triu(dist <= contact_distance, k=1))
    angle = np.abs(np.sum(colony.u[i] * colony.u[j], axis=1))
    return i, j, angle, dist[i, j]


def naive_quality(n, i, j, weights, membership) -> tuple[float, float]:
    """Q = sum_{a != b} J_ab delta(s_a, s_b) and its normaliser sum_{a != b} |J_ab|, from a
    dense N x N matrix (each undirected edge counted twice, as in the double sum)."""
    J = np.zeros((n, n))
    J[i, j] = weights
    J[j, i] = weights
    same = np.asarray(membership)[:, None] == np.asarray(membership)[None, :]
    np.fill_diagonal(same, False)
    return float(np.sum(J * same)), float(np.sum(np.abs(J)))
