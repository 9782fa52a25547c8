"""How far and how fast a colony spreads: the centroid of the centres and the blow-up extent.

Both are engine quantities: :func:`centroid` is the dilation centre of the skin test that every
neighbour-list build records, and :func:`state_extent` is what a host backend's ``extent``
returns to the driver's blow-up check (:func:`sessile.checks.judge_extent` judges it). They live
in the engine so that the engine never imports :mod:`sessile.checks`.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["centroid", "state_extent"]


@njit(cache=True)
def centroid(n, pos):
    """Mean of the first ``n`` rows of ``pos`` (cap, dim) [d], the dilation centre of the
    skin test; returns (dim,). numpy's ``pos[:n].mean(axis=0)`` took 0.56 ms at 2.5x10^4 cells
    (its reduction over the first axis of an (N, 2) array), 4 % of a full list build."""
    dim = pos.shape[1]
    centre = np.zeros(dim)
    for i in range(n):
        for k in range(dim):
            centre[k] += pos[i, k]
    for k in range(dim):
        centre[k] /= n
    return centre


def state_extent(pos, vel, omega, length) -> tuple[float, float]:
    """(fastest tip speed |v| + |omega| l / 2 [d/sqrt(d/g)], largest distance of a centre from
    the centroid [d]) of centres ``pos`` and velocities ``vel`` (N, 2) or (N, 3), angular
    velocities ``omega`` (N,) in 2D or (N, 3) in 3D, lengths (N,) [d]. Non-finite inputs give
    NaN or inf exactly where numpy's norms and max would."""
    if len(pos) == 0:
        return 0.0, 0.0
    n = len(pos)
    pos = np.asarray(pos, dtype=np.float64)
    spin = np.reshape(np.asarray(omega, dtype=np.float64), (n, -1))
    return _extent(pos, np.asarray(vel, dtype=np.float64), spin, np.asarray(length, dtype=np.float64))


@njit(cache=True)
def _extent(pos, vel, spin, length):
    """:func:`state_extent` in two passes over the rods. Hand-written because numpy's
    reductions over the short last axis of (N, 2) arrays are slow: they took 3.2 ms at
    2.5x10^4 cells against 0.4 ms here, and the driver's blow-up check runs every
    CHECK_EVERY steps, where numpy cost about 6 % of the step time of a dense colony
    (docs/performance.md)."""
    n, dim = pos.shape
    centre = centroid(n, pos)
    tip_max = 0.0
    dist_max = 0.0
    tip_nan = False
    dist_nan = False
    for i in range(n):
        v2 = 0.0
        d2 = 0.0
        for k in range(dim):
            v2 += vel[i, k] * vel[i, k]
            d = pos[i, k] - centre[k]
            d2 += d * d
        w2 = 0.0
        for k in range(spin.shape[1]):
            w2 += spin[i, k] * spin[i, k]
        tip = math.sqrt(v2) + math.sqrt(w2) * 0.5 * length[i]
        dist = math.sqrt(d2)
        if tip != tip:
            tip_nan = True
        elif tip > tip_max:
            tip_max = tip
        if dist != dist:
            dist_nan = True
        elif dist > dist_max:
            dist_max = dist
    return (math.nan if tip_nan else tip_max), (math.nan if dist_nan else dist_max)
