"""Slow O(N^2) NumPy references for the experimental importers' tests.

The 2D distance between two segments is computed the textbook way, independent of the
parametric clamping in ``sessile.physics.geometry``: it is 0 when the segments intersect,
and otherwise the smallest of the four endpoint-to-segment distances.
"""
from __future__ import annotations

import numpy as np


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def point_segment_distance(p, a, b):
    """Distance from points p to segments [a, b]; broadcasting (..., 2) arrays."""
    ab = b - a
    denom = np.einsum("...i,...i->...", ab, ab)
    s = np.where(denom > 0, np.einsum("...i,...i->...", p - a, ab) / np.where(denom > 0, denom, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    closest = a + s[..., None] * ab
    return np.linalg.norm(p - closest, axis=-1)


def segments_intersect(p0, p1, q0, q1):
    """True where segment [p0, p1] meets [q0, q1] (orientation test; collinear overlap counts)."""
    d1 = _cross(p1 - p0, q0 - p0)
    d2 = _cross(p1 - p0, q1 - p0)
    d3 = _cross(q1 - q0, p0 - q0)
    d4 = _cross(q1 - q0, p1 - q0)
    proper = (d1 * d2 < 0) & (d3 * d4 < 0)
    touching = (
        (point_segment_distance(q0, p0, p1) == 0) | (point_segment_distance(q1, p0, p1) == 0)
        | (point_segment_distance(p0, q0, q1) == 0) | (point_segment_distance(p1, q0, q1) == 0)
    )
    return proper | touching


def segment_distance(p0, p1, q0, q1):
    """Closest-approach distance of 2D segments [p0, p1] and [q0, q1] (broadcasting)."""
    ends = np.minimum.reduce([
        point_segment_distance(p0, q0, q1), point_segment_distance(p1, q0, q1),
        point_segment_distance(q0, p0, p1), point_segment_distance(q1, p0, p1),
    ])
    return np.where(segments_intersect(p0, p1, q0, q1), 0.0, ends)


def axis_endpoints(centre, axis, half):
    """Both ends of each axis segment centre ± half * axis; (N, 2) each."""
    return centre - half[:, None] * axis, centre + half[:, None] * axis


def pair_distance_matrix(centre, axis, half):
    """(N, N) axis distances of all pairs, +inf on the diagonal."""
    a, b = axis_endpoints(np.asarray(centre, float), np.asarray(axis, float), np.asarray(half, float))
    dist = segment_distance(a[:, None, :], b[:, None, :], a[None, :, :], b[None, :, :])
    np.fill_diagonal(dist, np.inf)
    return dist


def crossing_pairs(centre, axis, half) -> int:
    """Number of pairs i < j whose axis segments intersect."""
    a, b = axis_endpoints(np.asarray(centre, float), np.asarray(axis, float), np.asarray(half, float))
    hit = segments_intersect(a[:, None, :], b[:, None, :], a[None, :, :], b[None, :, :])
    return int(np.triu(hit, k=1).sum())


def mean_contact_number(colony, contact_distance=1.2) -> float:
    """Mean N_c: twice the number of pairs with axis distance <= contact_distance, over N."""
    half = 0.5 * np.maximum(colony.length - colony.diameter, 0.0)
    dist = pair_distance_matrix(colony.x, colony.u, half)
    return float((dist <= contact_distance).sum() / colony.n)
