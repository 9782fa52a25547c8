"""O(N^2) NumPy references for the contact pressure of pressure-limited growth.

Independent of the engine's kernels: every pair is visited (no neighbour list, no chunks, no
blocks), the closest points of two axis segments are found by a bounded scalar minimisation
(scipy) instead of the engine's case analysis, and the virial W_i = sum_j F_ij . (x_i - x_j)
is divided by 2 A_i (2D) or 3 V_i (3D), with the area and volume written out here.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize_scalar


def closest_points(xi, ui, hi, xj, uj, hj):
    """(p_i, p_j): the closest points of the segments x_i + s u_i, |s| <= h_i and x_j + t u_j,
    |t| <= h_j, in any dimension. For a given s the best t is the clipped projection; the
    squared distance is convex in s, so a bounded Brent search finds its minimum."""
    xi, ui, xj, uj = (np.asarray(a, float) for a in (xi, ui, xj, uj))

    def best_t(s):
        return float(np.clip((xi + s * ui - xj) @ uj, -hj, hj))

    def dist2(s):
        d = xi + s * ui - (xj + best_t(s) * uj)
        return float(d @ d)

    if hi > 0.0:
        s = minimize_scalar(dist2, bounds=(-hi, hi), method="bounded", options={"xatol": 1e-13}).x
        for end in (-hi, hi):  # the bounded search never evaluates the ends exactly
            if dist2(end) < dist2(s):
                s = end
    else:
        s = 0.0
    return xi + s * ui, xj + best_t(s) * uj


def static_pair_force(xi, ui, hi, xj, uj, hj, diameter, stiffness):
    """The Hertz force on rod i from rod j at rest: k_n delta^(3/2) along the normal from j's
    contact sphere to i's (no velocities, so no damping and no tangential force); 0 apart."""
    pi, pj = closest_points(xi, ui, hi, xj, uj, hj)
    sep = pi - pj
    dist = float(np.linalg.norm(sep))
    overlap = diameter - dist
    if overlap <= 0.0:
        return np.zeros_like(sep)
    return stiffness * overlap ** 1.5 * sep / dist


def rod_area(length, diameter):
    """Outline area of a 2D spherocylinder: a (l - d) x d rectangle and a disc of diameter d."""
    return (length - diameter) * diameter + math.pi * (diameter / 2) ** 2


def rod_volume(length, diameter):
    """Volume of a 3D spherocylinder: a cylinder of length l - d and a ball of diameter d."""
    return (length - diameter) * math.pi * (diameter / 2) ** 2 + 4.0 / 3.0 * math.pi * (diameter / 2) ** 3


def pressures(x, u, length, diameter, pair_force):
    """p_i = sum_j F_ij . (x_i - x_j) / (dim |cell_i|) over all pairs, O(N^2); ``pair_force(i, j)``
    returns the force on i from j (dim,). x, u (N, dim), length (N,)."""
    n, dim = x.shape
    virial = np.zeros(n)
    for i in range(n):
        for j in range(i + 1, n):
            f = pair_force(i, j)
            w = float(f @ (x[i] - x[j]))
            virial[i] += w
            virial[j] += w
    size = np.array([rod_area(l, diameter) if dim == 2 else rod_volume(l, diameter) for l in length])
    return virial / (dim * size)
