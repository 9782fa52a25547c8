"""Closest points between the axis segments of two spherocylinders.

Plain scalar Python on floats so that the same source is compiled for the CPU
(``numba.njit(inline="always")``, see :mod:`sessile.engine.cpu`) and for CUDA.

A rod is given by its centre ``x``, unit axis ``u`` and axis half-length
``h = (l - d)/2``; its axis is the segment ``x + s u`` for ``s`` in ``[-h, h]``.

Why hand-written: the engine needs a branch-light scalar routine that numba can
inline into its pair loop, and the nearly-parallel case needs the rule of
MODEL-NOTES (midpoint of the overlapping interval, after Vega & Lago 1994),
which general-purpose geometry libraries do not implement.
"""
from __future__ import annotations

import math

__all__ = ["PARALLEL_EPS", "clamp", "segment_parameters", "segment_parameters_3d", "segment_distance_2d"]

#: Below this value of 1 - (u_i·u_j)^2 the axes are treated as parallel and the
#: closest points are taken at the midpoint of the overlapping parameter interval.
PARALLEL_EPS = 1e-10


def clamp(value, lo, hi):
    """``value`` limited to ``[lo, hi]`` (lo <= hi).

    Written as min/max, which numba compiles to branch-free min/max instructions: the
    clamps of :func:`segment_parameters` go either way at random in a colony, and as
    branches they mispredicted often enough to cost the force kernel about 15 %
    (docs/performance.md, "Branch-free closest points"). The same values as the
    comparisons for every finite input.
    """
    return min(max(value, lo), hi)


def segment_parameters(b, dr_i, dr_j, h_i, h_j):
    """Parameters (s, t) of the closest points ``x_i + s u_i`` and ``x_j + t u_j``.

    Parameters are dimension-free scalars:

    b    : u_i · u_j
    dr_i : u_i · (x_i - x_j)
    dr_j : u_j · (x_i - x_j)
    h_i, h_j : axis half-lengths (>= 0)

    The squared distance ``|r + s u_i - t u_j|^2`` (r = x_i - x_j) is minimised
    over the box ``[-h_i, h_i] x [-h_j, h_j]``: clamp the unconstrained s, take
    the best t for it, clamp, and re-optimise s for that t (Ericson 2005, §5.1.9;
    exact for two segments). For parallel axes the minimum is not unique; then s
    is the midpoint of the interval where the two segments overlap along u_i,
    or the nearer end of segment i when they do not overlap.
    """
    denom = 1.0 - b * b
    if denom > PARALLEL_EPS:
        s = clamp((b * dr_j - dr_i) / denom, -h_i, h_i)
    else:
        # Parallel: segment j covers s in [c - b_abs h_j, c + b_abs h_j] along u_i,
        # where c = -dr_i is the projection of x_j onto axis i.
        c = -dr_i
        ext = abs(b) * h_j
        lo = max(-h_i, c - ext)
        hi = min(h_i, c + ext)
        if lo <= hi:
            s = 0.5 * (lo + hi)
        else:
            s = clamp(c, -h_i, h_i)
    t = dr_j + s * b
    # if t falls outside segment j, clamp it and re-optimise s; both are computed and
    # one is selected (a conditional move, not a branch: see clamp)
    t_end = clamp(t, -h_j, h_j)
    s_end = clamp(t_end * b - dr_i, -h_i, h_i)
    return (s if t == t_end else s_end), t_end


def segment_parameters_3d(xi, yi, zi, uxi, uyi, uzi, hi, xj, yj, zj, uxj, uyj, uzj, hj):
    """:func:`segment_parameters` from 3D coordinates (use z = 0, uz = 0 in 2D)."""
    rx = xi - xj
    ry = yi - yj
    rz = zi - zj
    b = uxi * uxj + uyi * uyj + uzi * uzj
    dr_i = uxi * rx + uyi * ry + uzi * rz
    dr_j = uxj * rx + uyj * ry + uzj * rz
    return segment_parameters(b, dr_i, dr_j, hi, hj)


def segment_distance_2d(xi, yi, uxi, uyi, hi, xj, yj, uxj, uyj, hj):
    """Closest-approach distance of two axis segments in the plane [d]."""
    rx = xi - xj
    ry = yi - yj
    b = uxi * uxj + uyi * uyj
    s, t = segment_parameters(b, uxi * rx + uyi * ry, uxj * rx + uyj * ry, hi, hj)
    dx = rx + s * uxi - t * uxj
    dy = ry + s * uyi - t * uyj
    return math.sqrt(dx * dx + dy * dy)
