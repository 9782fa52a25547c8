"""numba CPU kernels of the neighbour list: cell list, Verlet list, row refreshes, locality order.

``rods`` is a :class:`sessile.engine.state.Rods`, ``lists`` a
:class:`sessile.engine.state.ListArrays` (nbr, count, ref_ends). The Verlet list is a full
(symmetric) list: row i of ``nbr`` holds every rod whose axis came within
d + skin of rod i's axis when the list was built, in ascending order (sorted at
build; division only appends the largest slot or inserts in order), so the
order in which forces are summed does not depend on when the list was built.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .device import segment_parameters
from .twins import serial_twin

__all__ = ["build_neighbours", "build_neighbours_serial", "refresh_rows", "locality_order", "reference_grid",
           "sort_row"]


@njit(cache=True)
def _grid(n, pos, width):
    """Cell-list binning of the centres: (cell of each rod, first index per cell, order, nx, ny, origin)."""
    xmin = pos[0, 0]
    ymin = pos[0, 1]
    xmax = xmin
    ymax = ymin
    for i in range(n):
        xmin = min(xmin, pos[i, 0])
        xmax = max(xmax, pos[i, 0])
        ymin = min(ymin, pos[i, 1])
        ymax = max(ymax, pos[i, 1])
    nx = int((xmax - xmin) / width) + 1
    ny = int((ymax - ymin) / width) + 1
    cell = np.empty(n, dtype=np.int64)
    counts = np.zeros(nx * ny + 1, dtype=np.int64)
    for i in range(n):
        cx = min(int((pos[i, 0] - xmin) / width), nx - 1)
        cy = min(int((pos[i, 1] - ymin) / width), ny - 1)
        cell[i] = cx * ny + cy
        counts[cell[i] + 1] += 1
    for c in range(nx * ny):
        counts[c + 1] += counts[c]
    start = counts.copy()
    order = np.empty(n, dtype=np.int64)
    fill = counts[:-1].copy()
    for i in range(n):
        order[fill[cell[i]]] = i
        fill[cell[i]] += 1
    return cell, start, order, nx, ny, xmin, ymin


@njit(cache=True)
def locality_order(n, pos, width):
    """A permutation of the rods that sorts them by cell-list bin (for memory locality)."""
    cell, start, order, nx, ny, xmin, ymin = _grid(n, pos, width)
    return order


def reference_grid(n, pos, width):
    """The cell list of the first ``n`` centres ``pos`` (cap, 2) [d] with cells of side ``width``
    [d], in the form of :attr:`sessile.engine.state.NeighbourList.grid`: ``((xmin, ymin, width,
    nx, ny), start, order)``, ``start`` (nx ny + 1,) the first index of each cell in ``order``
    (n,), the slots sorted by cell."""
    _, start, order, nx, ny, xmin, ymin = _grid(n, pos, width)
    return (float(xmin), float(ymin), float(width), float(nx), float(ny)), start, order


@njit(inline="always", cache=True)
def sort_row(nbr, i, count):
    """Insertion sort of the first ``count`` entries of row i of ``nbr`` (rows are short): rows
    are kept ascending, so the order in which forces are summed does not depend on when the
    list was built (the 2D and 3D lists alike)."""
    for a in range(1, count):
        v = nbr[i, a]
        b = a - 1
        while b >= 0 and nbr[i, b] > v:
            nbr[i, b + 1] = nbr[i, b]
            b -= 1
        nbr[i, b + 1] = v


@njit(cache=True)
def build_neighbours(n, rods, diameter, skin, lists):
    """Fill the Verlet list ``lists`` (:class:`~sessile.engine.state.ListArrays`) of the
    :class:`~sessile.engine.state.Rods` ``rods`` for cutoff d + skin [d]: see
    :func:`_build_parallel`. Returns the largest row count."""
    return _build_parallel(n, rods.pos, rods.axis, rods.half, diameter, skin, lists.nbr, lists.count,
                           lists.ref_ends)


#: Bin width of the list build over (2 mean(h) + d + skin): measured on a grown default colony
#: of 2.5x10^4 cells (h up to 3.9 d, mean 1.5 d), the search took 11.8-12.3 ms at 0.5-0.6 and
#: 13.0 ms at 0.8 (one thread); with bins set by the longest rod it took 14.0 ms.
BIN_FACTOR = 0.6


@njit(parallel=True, cache=True)
def _build_parallel(n, pos, axis, half, diameter, skin, nbr, nbr_count, ref_ends):
    """Fill the Verlet list from a cell list; record the reference axis segments.

    A pair enters the list when the closest-approach distance of the two axis
    segments is below d + skin. Each pair is tested once, from the rod that comes first
    in bin order (bins column by column, slots in a bin in order): rod i searches the
    rods after it in its own bin column and all rods of the later columns, within its
    window |x_j - x_i|, |y_j - y_i| < R_i = h_i + max(h) + d + skin, which holds every
    partner j (their centres are less than h_i + h_j + d + skin apart). A window's part of
    a bin column is one contiguous run of the bin-ordered copies of the centres, axes and
    half-lengths, so the inner loop streams through memory; the bins are narrower than the
    longest rod (:data:`BIN_FACTOR`), so a short rod's window holds fewer candidates than a
    stencil of whole bins sized by the longest rod would (2.4x fewer here). The test itself
    is always evaluated with the lower slot as "i", exactly as the pairwise definition
    reads, so the list depends on neither the binning nor the slot order. Each rod's row first gets the
    partners it found (in parallel over rods), then a serial pass appends the mirror
    entries, and every row is sorted. Rows that would exceed the capacity of ``nbr``
    are truncated, but ``nbr_count`` holds the true count; the function returns the
    largest count, and the caller must grow ``nbr`` and rebuild when it exceeds
    ``nbr.shape[1]``.
    """
    hmax = 0.0
    hsum = 0.0
    for i in range(n):
        hmax = max(hmax, half[i])
        hsum += half[i]
    cutoff = diameter + skin
    cutoff2 = cutoff * cutoff
    width = BIN_FACTOR * (2.0 * hsum / n + cutoff)
    cell, start, order, nx, ny, xmin, ymin = _grid(n, pos, width)
    capacity = nbr.shape[1]
    # bin-ordered copies: x, y, ux, uy, h of the rod at bin position q
    packed = np.empty((n, 5))
    for q in prange(n):
        j = order[q]
        packed[q, 0] = pos[j, 0]
        packed[q, 1] = pos[j, 1]
        packed[q, 2] = axis[j, 0]
        packed[q, 3] = axis[j, 1]
        packed[q, 4] = half[j]
    found = np.empty(n, dtype=np.int64)
    for p in prange(n):
        i = order[p]
        ci = cell[i] // ny
        xi = packed[p, 0]
        yi = packed[p, 1]
        uxi = packed[p, 2]
        uyi = packed[p, 3]
        hi = packed[p, 4]
        # the window's bins (a margin of 1e-7 d covers the rounding of the binning)
        reach_max = hi + hmax + cutoff + 1e-7
        last_column = min(int((xi + reach_max - xmin) / width), nx - 1)
        low_row = max(int(math.floor((yi - reach_max - ymin) / width)), 0)
        high_row = min(int((yi + reach_max - ymin) / width), ny - 1)
        count = 0
        for gx in range(ci, last_column + 1):
            first = p + 1 if gx == ci else start[gx * ny + low_row]
            last = start[gx * ny + high_row + 1]
            for q in range(first, last):
                rx = xi - packed[q, 0]
                ry = yi - packed[q, 1]
                hj = packed[q, 4]
                reach = hi + hj + cutoff
                if rx * rx + ry * ry >= reach * reach:
                    continue
                j = order[q]
                uxj = packed[q, 2]
                uyj = packed[q, 3]
                b = uxi * uxj + uyi * uyj
                if i < j:
                    s, t = segment_parameters(b, uxi * rx + uyi * ry, uxj * rx + uyj * ry, hi, hj)
                    dx = rx + s * uxi - t * uxj
                    dy = ry + s * uyi - t * uyj
                else:  # the lower slot is j: r = x_j - x_i
                    s, t = segment_parameters(b, -(uxj * rx + uyj * ry), -(uxi * rx + uyi * ry), hj, hi)
                    dx = -rx + s * uxj - t * uxi
                    dy = -ry + s * uyj - t * uyi
                if dx * dx + dy * dy < cutoff2:
                    if count < capacity:
                        nbr[i, count] = j
                    count += 1
        found[i] = count
    for i in prange(n):
        h = half[i]
        ref_ends[i, 0] = pos[i, 0] - h * axis[i, 0]
        ref_ends[i, 1] = pos[i, 1] - h * axis[i, 1]
        ref_ends[i, 2] = pos[i, 0] + h * axis[i, 0]
        ref_ends[i, 3] = pos[i, 1] + h * axis[i, 1]
        ref_ends[i, 4] = 1.0 / (4.0 * h * h) if h > 0.0 else 0.0
    # mirror: i joins row j for every partner j that i found (reads only positions <
    # found[i], which the appends never touch)
    for i in range(n):
        nbr_count[i] = found[i]
    for i in range(n):
        for q in range(min(found[i], capacity)):
            j = nbr[i, q]
            k = nbr_count[j]
            if k < capacity:
                nbr[j, k] = i
            nbr_count[j] = k + 1
    largest = 0
    for i in prange(n):
        sort_row(nbr, i, min(nbr_count[i], capacity))
    for i in range(n):
        largest = max(largest, nbr_count[i])
    return largest


@njit(inline="always", cache=True)
def _insert_sorted(nbr, nbr_count, row, value):
    """Insert ``value`` into the ascending ``row``; False when the row is full."""
    k = nbr_count[row]
    if k >= nbr.shape[1]:
        return False
    b = k - 1
    while b >= 0 and nbr[row, b] > value:
        nbr[row, b + 1] = nbr[row, b]
        b -= 1
    nbr[row, b + 1] = value
    nbr_count[row] = k + 1
    return True


@njit(inline="always", cache=True)
def _remove(nbr, nbr_count, row, value):
    """Remove ``value`` from the ascending ``row`` (if present), keeping the order."""
    k = nbr_count[row]
    found = False
    for a in range(k):
        if found:
            nbr[row, a - 1] = nbr[row, a]
        elif nbr[row, a] == value:
            found = True
    if found:
        nbr_count[row] = k - 1


@njit(inline="always", cache=True)
def _near_dilated_reference(i, j, lam, cx, cy, pos, axis, half, ref_ends, cutoff):
    """Whether rod i's current axis comes within ``cutoff`` of rod j's reference dilated by lam."""
    ax = cx + lam * (ref_ends[j, 0] - cx)
    ay = cy + lam * (ref_ends[j, 1] - cy)
    bx = cx + lam * (ref_ends[j, 2] - cx)
    by = cy + lam * (ref_ends[j, 3] - cy)
    ex = bx - ax
    ey = by - ay
    length = math.sqrt(ex * ex + ey * ey)
    hj = 0.5 * length
    rx = pos[i, 0] - 0.5 * (ax + bx)
    ry = pos[i, 1] - 0.5 * (ay + by)
    reach = half[i] + hj + cutoff
    if rx * rx + ry * ry >= reach * reach:
        return False
    uxj = 1.0
    uyj = 0.0
    if length > 0.0:
        uxj = ex / length
        uyj = ey / length
    uxi = axis[i, 0]
    uyi = axis[i, 1]
    b = uxi * uxj + uyi * uyj
    s, t = segment_parameters(b, uxi * rx + uyi * ry, uxj * rx + uyj * ry, half[i], hj)
    dx = rx + s * uxi - t * uxj
    dy = ry + s * uyi - t * uyj
    return dx * dx + dy * dy < cutoff * cutoff


@njit(inline="always", cache=True)
def _bin(v, lo, width, count):
    """Bin index of coordinate v, clamped to [0, count); clamping never separates near points."""
    b = int(math.floor((v - lo) / width))
    return min(max(b, 0), count - 1)


@njit(cache=True)
def _link(i, j, nbr, nbr_count):
    return _insert_sorted(nbr, nbr_count, i, j) and _insert_sorted(nbr, nbr_count, j, i)


@njit(cache=True)
def refresh_rows(n, flagged, lam, centre, grid, n_build, stale, rods, cutoff, lists):
    """Rebuild the list rows of the few rods in ``flagged`` only; False if a row overflowed.

    The skin test measures motion against reference segments dilated by a common
    lam >= lam_floor (see :func:`sessile.engine.cpu.kernels.drift`). A refreshed
    rod i gets the reference c + (axis_i - c)/lam, its current axis in the
    undilated frame, and a row with every rod whose dilated reference comes within
    d + skin of its current axis. Every pair out of the list then stays at least
    d + skin apart under any dilation >= lam, so the caller raises lam_floor to
    lam and the test stays exact.

    ``cutoff`` = d + skin. Candidates: ``grid`` = ((xmin, ymin, width, nx, ny),
    grid_start, grid_order) is the cell list of the reference midpoints at the last full
    build, valid for slots < ``n_build`` whose reference has not changed since.
    The other slots (``stale``, refreshed since, and those born since) are binned
    here into a second cell list on the same bins. ``stale`` (cap,) is updated.
    """
    pos, axis, half = rods.pos, rods.axis, rods.half
    nbr, nbr_count, ref_ends = lists.nbr, lists.count, lists.ref_ends
    cx, cy = centre
    geometry, grid_start, grid_order = grid
    xmin, ymin, width, gnx, gny = geometry
    nx = int(gnx)
    ny = int(gny)
    min_inv = np.inf
    for j in range(n):
        if ref_ends[j, 4] > 0.0:
            min_inv = min(min_inv, ref_ends[j, 4])
    ref_hmax = 0.5 / math.sqrt(min_inv) if min_inv < np.inf else 0.0  # longest reference, undilated
    # cell list of the slots whose reference is not the binned one
    dirty_cell = np.empty(n, dtype=np.int64)
    dirty_start = np.zeros(nx * ny + 1, dtype=np.int64)
    n_dirty = 0
    for j in range(n):
        if j >= n_build or stale[j]:
            mx = 0.5 * (ref_ends[j, 0] + ref_ends[j, 2])
            my = 0.5 * (ref_ends[j, 1] + ref_ends[j, 3])
            g = _bin(mx, xmin, width, nx) * ny + _bin(my, ymin, width, ny)
            dirty_cell[j] = g
            dirty_start[g + 1] += 1
            n_dirty += 1
        else:
            dirty_cell[j] = -1
    for g in range(nx * ny):
        dirty_start[g + 1] += dirty_start[g]
    fill = dirty_start[:-1].copy()
    dirty_order = np.empty(max(n_dirty, 1), dtype=np.int64)
    for j in range(n):
        if dirty_cell[j] >= 0:
            dirty_order[fill[dirty_cell[j]]] = j
            fill[dirty_cell[j]] += 1
    done = np.empty(flagged.shape[0], dtype=np.int64)  # refreshed in this call: neither list has them right
    is_done = np.zeros(n, dtype=np.bool_)  # the same as a mask (a search of done was O(k) per candidate)
    for q in range(flagged.shape[0]):
        i = flagged[q]
        for r in range(nbr_count[i]):
            _remove(nbr, nbr_count, nbr[i, r], i)
        nbr_count[i] = 0
        h = half[i]
        for e in range(2):
            sign = -1.0 if e == 0 else 1.0
            ref_ends[i, 2 * e] = cx + (pos[i, 0] + sign * h * axis[i, 0] - cx) / lam
            ref_ends[i, 2 * e + 1] = cy + (pos[i, 1] + sign * h * axis[i, 1] - cy) / lam
        ref_ends[i, 4] = lam * lam / (4.0 * h * h) if h > 0.0 else 0.0
        if i < n_build:
            stale[i] = True
        done[q] = i
        is_done[i] = True
        # the bins that meet the disc about P, rod i's centre in the undilated frame: j can
        # link only if its reference midpoint m_j has |P - m_j| < (h_i + cutoff)/lam + h_ref_j
        # (the reach of _near_dilated_reference, over lam), so the disc has that radius with
        # the longest reference; a margin of 1e-7 d covers the rounding of the binning. A
        # square of bins around P would test ~4x the candidates.
        px = cx + (pos[i, 0] - cx) / lam
        py = cy + (pos[i, 1] - cy) / lam
        reach = (h + cutoff) / lam + ref_hmax + 1e-7
        for gx in range(_bin(px - reach, xmin, width, nx), _bin(px + reach, xmin, width, nx) + 1):
            # x-distance of P from the bin column; the outer columns reach to infinity,
            # since _bin clamps whatever lies beyond the grid into them
            lo = xmin + gx * width
            gap = 0.0
            if px < lo and gx > 0:
                gap = lo - px
            elif px > lo + width and gx < nx - 1:
                gap = px - (lo + width)
            if gap >= reach:
                continue
            rise = math.sqrt(reach * reach - gap * gap)
            for gy in range(_bin(py - rise, ymin, width, ny), _bin(py + rise, ymin, width, ny) + 1):
                g = gx * ny + gy
                for k in range(grid_start[g], grid_start[g + 1]):
                    j = grid_order[k]
                    if j == i or stale[j]:
                        continue
                    if _near_dilated_reference(i, j, lam, cx, cy, pos, axis, half, ref_ends, cutoff):
                        if not _link(i, j, nbr, nbr_count):
                            return False
                for k in range(dirty_start[g], dirty_start[g + 1]):
                    j = dirty_order[k]
                    if is_done[j]:  # i itself, or refreshed earlier in this call (the loop below)
                        continue
                    if _near_dilated_reference(i, j, lam, cx, cy, pos, axis, half, ref_ends, cutoff):
                        if not _link(i, j, nbr, nbr_count):
                            return False
        for p in range(q):  # rods refreshed earlier in this call, with their new references
            j = done[p]
            if _near_dilated_reference(i, j, lam, cx, cy, pos, axis, half, ref_ends, cutoff):
                if not _link(i, j, nbr, nbr_count):
                    return False
    return True


# the parallel kernel takes the arrays one by one (see sessile.engine.cpu.kernels)
_build_serial = serial_twin(_build_parallel, "_build_serial")
build_neighbours_serial = serial_twin(build_neighbours, "build_neighbours_serial",
                                      replace={"_build_parallel": _build_serial})
