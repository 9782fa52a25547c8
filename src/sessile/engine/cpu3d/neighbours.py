"""numba CPU kernels of the 3D neighbour list: cell list, Verlet list, locality order.

``rods`` is a :class:`sessile.engine.state3d.Rods3`, ``lists`` a
:class:`sessile.engine.state3d.ListArrays3`. The Verlet list is a full (symmetric)
list: row i holds, in ascending order, every rod whose axis segment came within
d + skin of rod i's axis segment at the last build.

**Never-miss rule** (docs/model.md, "3D dynamics"). Let the reference axes (the
segments at the build, recorded in ``ref_ends``) be dilated by a common lam >= 1 about
one centre, and D_i the largest distance of rod i's current axis from its dilated
reference. A dilation by lam >= 1 multiplies every distance by lam, so a pair left out
of the list, r_ij(build) >= d + skin, has dilated references at least d + skin apart,
and r_ij(now) >= d + skin - D_i - D_j: it cannot touch (r_ij < d) while max_i D_i <=
skin/2. :func:`sessile.engine.cpu3d.kernels.drift` measures D_i exactly (at the axis
ends: the distance to a segment is convex along a segment), growth included, with lam
the colony's measured expansion, and the backend rebuilds when max D_i > skin/2.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..cpu.neighbours import sort_row
from ..cpu.twins import serial_twin
from .device import segment_parameters

__all__ = ["build_neighbours", "build_neighbours_serial", "locality_order"]


@njit(cache=True)
def _grid(n, pos, width):
    """Cubic cell list of the centres: (cell of each rod, first index per cell, order, (nx, ny, nz), origin)."""
    lo = np.empty(3)
    hi = np.empty(3)
    for a in range(3):
        lo[a] = pos[0, a]
        hi[a] = pos[0, a]
    for i in range(n):
        for a in range(3):
            lo[a] = min(lo[a], pos[i, a])
            hi[a] = max(hi[a], pos[i, a])
    nx = int((hi[0] - lo[0]) / width) + 1
    ny = int((hi[1] - lo[1]) / width) + 1
    nz = int((hi[2] - lo[2]) / width) + 1
    cell = np.empty(n, dtype=np.int64)
    counts = np.zeros(nx * ny * nz + 1, dtype=np.int64)
    for i in range(n):
        cx = min(int((pos[i, 0] - lo[0]) / width), nx - 1)
        cy = min(int((pos[i, 1] - lo[1]) / width), ny - 1)
        cz = min(int((pos[i, 2] - lo[2]) / width), nz - 1)
        cell[i] = (cx * ny + cy) * nz + cz
        counts[cell[i] + 1] += 1
    for c in range(nx * ny * nz):
        counts[c + 1] += counts[c]
    start = counts.copy()
    order = np.empty(n, dtype=np.int64)
    fill = counts[:-1].copy()
    for i in range(n):
        order[fill[cell[i]]] = i
        fill[cell[i]] += 1
    return cell, start, order, nx, ny, nz


@njit(cache=True)
def locality_order(n, pos, width):
    """A permutation of the rods that sorts them by cell-list bin (for memory locality)."""
    return _grid(n, pos, width)[2]


@njit(cache=True)
def build_neighbours(n, rods, diameter, skin, lists):
    """Fill the Verlet list ``lists`` for cutoff d + skin [d]: see :func:`_build_parallel`.
    Returns the largest row count."""
    return _build_parallel(n, rods.pos, rods.axis, rods.half, diameter, skin, lists.nbr, lists.count,
                           lists.ref_ends)


@njit(parallel=True, cache=True)
def _build_parallel(n, pos, axis, half, diameter, skin, nbr, nbr_count, ref_ends):
    """Fill the Verlet list from a cell list; record the reference axis segments.

    A pair enters the list when the closest-approach distance of its axis segments is
    below d + skin. Two such rods have centres closer than 2 max(h) + d + skin, the
    side of the cubic bins, so they lie in the same or adjacent bins (3 x 3 x 3
    stencil). Each pair is tested once (j > i, in parallel over i), mirrored serially,
    and every row sorted. Rows beyond the capacity of ``nbr`` are truncated but
    ``nbr_count`` keeps the true count; the caller grows ``nbr`` and rebuilds when the
    returned largest count exceeds ``nbr.shape[1]``.
    """
    hmax = 0.0
    for i in range(n):
        hmax = max(hmax, half[i])
    cutoff = diameter + skin
    width = 2.0 * hmax + cutoff
    cell, start, order, nx, ny, nz = _grid(n, pos, width)
    capacity = nbr.shape[1]
    upper = np.empty(n, dtype=np.int64)
    for i in prange(n):
        g = cell[i]
        ck = g % nz
        cj = (g // nz) % ny
        ci = g // (nz * ny)
        count = 0
        xi = pos[i, 0]
        yi = pos[i, 1]
        zi = pos[i, 2]
        for gx in range(max(ci - 1, 0), min(ci + 2, nx)):
            for gy in range(max(cj - 1, 0), min(cj + 2, ny)):
                for gz in range(max(ck - 1, 0), min(ck + 2, nz)):
                    b_ = (gx * ny + gy) * nz + gz
                    for q in range(start[b_], start[b_ + 1]):
                        j = order[q]
                        if j <= i:
                            continue
                        rx = xi - pos[j, 0]
                        ry = yi - pos[j, 1]
                        rz = zi - pos[j, 2]
                        reach = half[i] + half[j] + cutoff
                        if rx * rx + ry * ry + rz * rz >= reach * reach:
                            continue
                        b = axis[i, 0] * axis[j, 0] + axis[i, 1] * axis[j, 1] + axis[i, 2] * axis[j, 2]
                        s, t = segment_parameters(b, axis[i, 0] * rx + axis[i, 1] * ry + axis[i, 2] * rz,
                                                  axis[j, 0] * rx + axis[j, 1] * ry + axis[j, 2] * rz,
                                                  half[i], half[j])
                        dx = rx + s * axis[i, 0] - t * axis[j, 0]
                        dy = ry + s * axis[i, 1] - t * axis[j, 1]
                        dz = rz + s * axis[i, 2] - t * axis[j, 2]
                        if dx * dx + dy * dy + dz * dz < cutoff * cutoff:
                            if count < capacity:
                                nbr[i, count] = j
                            count += 1
        upper[i] = count
        h = half[i]
        for a in range(3):
            ref_ends[i, a] = pos[i, a] - h * axis[i, a]
            ref_ends[i, 3 + a] = pos[i, a] + h * axis[i, a]
        ref_ends[i, 6] = 1.0 / (4.0 * h * h) if h > 0.0 else 0.0
    for i in range(n):
        nbr_count[i] = upper[i]
    for i in range(n):
        for q in range(min(upper[i], capacity)):
            j = nbr[i, q]
            k = nbr_count[j]
            if k < capacity:
                nbr[j, k] = i
            nbr_count[j] = k + 1
    for i in prange(n):
        sort_row(nbr, i, min(nbr_count[i], capacity))
    largest = 0
    for i in range(n):
        largest = max(largest, nbr_count[i])
    return largest


_build_serial = serial_twin(_build_parallel, "_build3_serial")
build_neighbours_serial = serial_twin(build_neighbours, "build3_neighbours_serial",
                                      replace={"_build_parallel": _build_serial})
