"""Slow, obviously-correct references for the engine tests."""
from __future__ import annotations

import numpy as np


def segment_distance_sampled(xi, ui, hi, xj, uj, hj, samples=2001):
    """Closest distance of two segments by dense sampling plus a local refinement.

    Independent of sessile.physics.geometry: sample both segments, take the best
    pair, then minimise the (convex) squared distance on a fine grid around it.
    """
    xi, ui, xj, uj = (np.asarray(a, float) for a in (xi, ui, xj, uj))
    s = np.linspace(-hi, hi, samples)
    t = np.linspace(-hj, hj, samples)
    pi = xi + s[:, None] * ui
    pj = xj + t[:, None] * uj
    # distance of every sampled point of i to segment j, exactly (projection), and vice versa
    def point_seg(p, x, u, h):
        tt = np.clip((p - x) @ u, -h, h)
        return np.linalg.norm(p - (x + tt[:, None] * u), axis=1)
    return min(point_seg(pi, xj, uj, hj).min(), point_seg(pj, xi, ui, hi).min())


def segment_distance_endpoints_2d(xi, ui, hi, xj, uj, hj):
    """Exact 2D segment distance by the classic case analysis, independent of the engine's method.

    Two segments in the plane either cross (distance 0) or their closest
    approach involves an end point of one of them.
    """
    a0, a1 = xi - hi * ui, xi + hi * ui
    b0, b1 = xj - hj * uj, xj + hj * uj

    def cross(o, p, q):
        return (p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0])

    d1, d2 = cross(b0, b1, a0), cross(b0, b1, a1)
    d3, d4 = cross(a0, a1, b0), cross(a0, a1, b1)
    if d1 * d2 < 0 and d3 * d4 < 0:
        return 0.0

    def point_seg(p, a, b):
        e = b - a
        ll = e @ e
        tt = 0.0 if ll == 0 else min(1.0, max(0.0, (p - a) @ e / ll))
        return float(np.linalg.norm(p - (a + tt * e)))

    return min(point_seg(a0, b0, b1), point_seg(a1, b0, b1), point_seg(b0, a0, a1), point_seg(b1, a0, a1))


def brute_force_pairs(x, u, half, cutoff):
    """Set of pairs (i, j), i < j, whose axis segments come closer than ``cutoff``; O(N^2).

    Uses the independent end-point case analysis, not the engine's geometry.
    """
    n = len(x)
    out = set()
    for i in range(n):
        for j in range(i + 1, n):
            if np.linalg.norm(x[i] - x[j]) > half[i] + half[j] + cutoff:
                continue
            if segment_distance_endpoints_2d(x[i], u[i], half[i], x[j], u[j], half[j]) < cutoff:
                out.add((i, j))
    return out


def dense_random_rods(n, rng, density=0.35, length_range=(1.8, 5.0)):
    """Random rods at a given number density [1/d^2] in a square, overlaps allowed."""
    side = np.sqrt(n / density)
    x = rng.uniform(0, side, (n, 2))
    th = rng.uniform(0, 2 * np.pi, n)
    u = np.column_stack([np.cos(th), np.sin(th)])
    length = rng.uniform(*length_range, n)
    return x, u, length
