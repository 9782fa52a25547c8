"""Slow, direct references for the order, structure, packing and domain measures.

Each one follows the thesis's definition literally (all pairs, explicit loops or
dense matrices), independent of the grouped/prefix-sum/tree code in sessile.
"""
from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial import cKDTree


def naive_nematic_order(u) -> float:
    """Largest eigenvalue of Q = (dim <u u> - I)/(dim - 1), outer products summed one by one."""
    u = np.asarray(u, dtype=float)
    dim = u.shape[1]
    m = np.zeros((dim, dim))
    for v in u:
        m += np.outer(v, v)
    m /= len(u)
    return float(np.max(np.linalg.eigvals((dim * m - np.eye(dim)) / (dim - 1)).real))


def naive_enclosing_circle(points):
    """Smallest circle over all diametral pairs and circumcircles of triples that contains every point."""
    pts = np.asarray(points, dtype=float)
    if len(pts) == 1:
        return pts[0, 0], pts[0, 1], 0.0
    best = None

    def consider(cx, cy, r):
        nonlocal best
        if np.all(np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) <= r * (1 + 1e-9) + 1e-9):
            if best is None or r < best[2]:
                best = (cx, cy, r)

    for a, b in itertools.combinations(range(len(pts)), 2):
        c = 0.5 * (pts[a] + pts[b])
        consider(c[0], c[1], 0.5 * np.linalg.norm(pts[a] - pts[b]))
    for a, b, c in itertools.combinations(range(len(pts)), 3):
        (ax, ay), (bx, by), (cx, cy) = pts[a], pts[b], pts[c]
        d = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
        if abs(d) < 1e-12:
            continue
        ux = ((ax**2 + ay**2) * (by - cy) + (bx**2 + by**2) * (cy - ay) + (cx**2 + cy**2) * (ay - by)) / d
        uy = ((ax**2 + ay**2) * (cx - bx) + (bx**2 + by**2) * (ax - cx) + (cx**2 + cy**2) * (bx - ax)) / d
        consider(ux, uy, np.hypot(ax - ux, ay - uy))
    return best


def naive_silhouette(u, labels, i, j):
    """(C, s) of eqs 4.12-4.18 with the MODEL-NOTES conventions, cell by cell over all pairs."""
    u = np.asarray(u, dtype=float)
    labels = np.asarray(labels)
    n = len(u)
    dist = 1.0 - np.abs(u @ u.T)
    adjacent = {lab: set() for lab in np.unique(labels)}
    for a, b in zip(i, j):
        la, lb = labels[a], labels[b]
        if la != lb:
            adjacent[la].add(lb)
            adjacent[lb].add(la)
    s = np.zeros(n)
    for c in range(n):
        own = np.flatnonzero(labels == labels[c])
        if len(own) == 1:
            s[c] = -1.0
            continue
        if not adjacent[labels[c]]:
            s[c] = 0.0
            continue
        a = sum(dist[c, o] for o in own if o != c) / (len(own) - 1)
        b = min(np.mean(dist[c, labels == other]) for other in adjacent[labels[c]])
        denom = max(a, b)
        s[c] = 0.0 if denom == 0 else (b - a) / denom
    means = [s[labels == lab].mean() for lab in np.unique(labels)]
    return float(np.mean(means)), s


def naive_pair_histograms(x, u, bulk, edges):
    """Pair counts and C2 sums per shell (e_k, e_k+1] for pairs (bulk i, any j != i), all N^2 pairs."""
    x = np.asarray(x, dtype=float)[:, :2]
    dim = u.shape[1]
    counts = np.zeros(len(edges) - 1)
    c2 = np.zeros(len(edges) - 1)
    for a in np.flatnonzero(bulk):
        for b in range(len(x)):
            if a == b:
                continue
            r = np.hypot(*(x[a] - x[b]))
            k = np.searchsorted(edges, r, side="left") - 1
            if 0 <= k < len(edges) - 1:
                counts[k] += 1
                c2[k] += (dim * np.dot(u[a], u[b]) ** 2 - 1) / (dim - 1)
    return counts, c2


def naive_radial_order(x, u, centre, edges):
    """Shell means of |u . rhat| about ``centre``, cell by cell."""
    total = np.zeros(len(edges) - 1)
    count = np.zeros(len(edges) - 1)
    for xi, ui in zip(x, u):
        rel = xi[:2] - centre
        r = np.hypot(*rel)
        if r == 0:
            continue
        k = max(np.searchsorted(edges, r, side="left") - 1, 0)
        if k < len(edges) - 1:
            total[k] += abs(np.dot(ui[:2], rel / r))
            count[k] += 1
    with np.errstate(invalid="ignore"):
        return total / count


def raster_clipped_areas(points, radius, spacing=0.01):
    """Area of each point's region {y : nearest point is p and |y - p| <= radius}, by counting
    grid samples (no Voronoi): an independent check of clipped Voronoi areas."""
    pts = np.asarray(points, dtype=float)
    lo = pts.min(axis=0) - radius - spacing
    hi = pts.max(axis=0) + radius + spacing
    gx = np.arange(lo[0], hi[0], spacing) + spacing / 2
    gy = np.arange(lo[1], hi[1], spacing) + spacing / 2
    grid = np.stack(np.meshgrid(gx, gy, indexing="ij"), axis=-1).reshape(-1, 2)
    dist, nearest = cKDTree(pts).query(grid)
    inside = dist <= radius
    return np.bincount(nearest[inside], minlength=len(pts)) * spacing**2
