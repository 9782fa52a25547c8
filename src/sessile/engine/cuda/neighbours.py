"""CUDA neighbour search: a cell list by counting sort on bin index, and the Verlet list.

The same list as the CPU backend's (:mod:`sessile.engine.cpu.neighbours`, docs/model.md
"Neighbour search"): row i holds every rod whose axis segment comes within d + skin of
rod i's, ascending, so the forces do not depend on when the list was built.

Cell list (:func:`cell_list`): the bounds of the centres and the largest half-length
(block minima/maxima combined with atomics: exact, so deterministic), one bin per rod,
bin counts (integer atomics), an exclusive scan of the counts
(:func:`sessile.engine.cuda.reduce.exclusive_scan`: numba-cuda has no scan or sort
primitive, so the counting sort is hand-written), then each rod is placed in its bin.
The placement order within a bin depends on thread timing, so every bin is then sorted
by slot: the cell list, and the locality order taken from it, are deterministic and
equal the CPU backend's stable counting sort.

Verlet list (:func:`build`): one thread per rod scans the 5 x 5 bins around its own,
tests every other rod in them and writes its own row (no atomics), then sorts it. The
test of a pair is evaluated in the orientation (lo, hi), lo < hi, on both sides, so the
list is symmetric bit for bit.
"""
from __future__ import annotations

import math

import numpy as np
from numba import cuda, float64, int64

from .device import SHARED, launch, segment_parameters
from .reduce import block_max, block_min, exclusive_scan

__all__ = ["bounds", "cell_list", "build", "set_centre", "gather", "copy_prefix"]


@cuda.jit(cache=True)
def _bounds(pos, half, n, box):
    """box = (min x, max x, min y, max y, max half) over the n live rods (box initialised by the caller)."""
    buf = cuda.shared.array(SHARED, float64)
    xmin = math.inf
    xmax = -math.inf
    ymin = math.inf
    ymax = -math.inf
    hmax = 0.0
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        xmin = min(xmin, pos[i, 0])
        xmax = max(xmax, pos[i, 0])
        ymin = min(ymin, pos[i, 1])
        ymax = max(ymax, pos[i, 1])
        hmax = max(hmax, half[i])
    xmin = block_min(buf, xmin)
    xmax = block_max(buf, xmax)
    ymin = block_min(buf, ymin)
    ymax = block_max(buf, ymax)
    hmax = block_max(buf, hmax)
    if cuda.threadIdx.x == 0:
        cuda.atomic.min(box, 0, xmin)
        cuda.atomic.max(box, 1, xmax)
        cuda.atomic.min(box, 2, ymin)
        cuda.atomic.max(box, 3, ymax)
        cuda.atomic.max(box, 4, hmax)


def bounds(rods, n: int) -> tuple[float, float, float, float, float]:
    """(xmin, xmax, ymin, ymax, hmax) of the live rods [d], on the host."""
    box = cuda.to_device(np.array([np.inf, -np.inf, np.inf, -np.inf, 0.0]))
    _bounds[launch(n)](rods.pos, rods.half, n, box)
    return tuple(float(v) for v in box.copy_to_host())


@cuda.jit(cache=True)
def _bin(pos, n, origin, width, nx, ny, cell, counts):
    """cell[i] = cx * ny + cy, clamped as on the CPU; counts[cell] += 1."""
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        cx = min(int((pos[i, 0] - origin[0]) / width), nx - 1)
        cy = min(int((pos[i, 1] - origin[1]) / width), ny - 1)
        c = cx * ny + cy
        cell[i] = c
        cuda.atomic.add(counts, c, 1)


@cuda.jit(cache=True)
def _place(cell, n, start, fill, order):
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        c = cell[i]
        order[start[c] + cuda.atomic.add(fill, c, 1)] = i


@cuda.jit(cache=True)
def _sort_bins(start, ncell, order):
    """Insertion sort of each bin's slots (bins hold a few rods): a deterministic, stable order."""
    for c in range(cuda.grid(1), ncell, cuda.gridsize(1)):
        lo = start[c]
        for a in range(lo + 1, start[c + 1]):
            v = order[a]
            b = a - 1
            while b >= lo and order[b] > v:
                order[b + 1] = order[b]
                b -= 1
            order[b + 1] = v


def cell_list(rods, n: int, width: float, box) -> tuple:
    """Bin the live centres in square bins of side ``width`` [d] from the corner of ``box``
    (:func:`bounds`). Returns ``(cell, start, order, nx, ny)``: device arrays cell (n,)
    int64, start (nx ny + 1,) int64 and order (n,) int64 (slots by bin, ascending in each)."""
    xmin, xmax, ymin, ymax, _ = box
    nx = int((xmax - xmin) / width) + 1
    ny = int((ymax - ymin) / width) + 1
    ncell = nx * ny
    grid = launch(n)
    origin = cuda.to_device(np.array([xmin, ymin]))
    cell = cuda.device_array(n, dtype=np.int64)
    counts = cuda.to_device(np.zeros(ncell + 1, dtype=np.int64))
    _bin[grid](rods.pos, n, origin, float(width), nx, ny, cell, counts)
    start = cuda.device_array(ncell + 1, dtype=np.int64)
    exclusive_scan(counts, ncell + 1, start)
    fill = cuda.to_device(np.zeros(ncell, dtype=np.int64))
    order = cuda.device_array(n, dtype=np.int64)
    _place[grid](cell, n, start, fill, order)
    _sort_bins[launch(ncell)](start, ncell, order)
    return cell, start, order, nx, ny


@cuda.jit(cache=True)
def _build(rods, n, cutoff, cells, ny, nx, lists, istats):
    """Row i of the Verlet list: every rod j whose axis comes within ``cutoff`` = d + skin of
    rod i's, ascending; record rod i's reference segment. ``cells = (cell, start, order)``.
    Rows longer than ``nbr.shape[1]`` are truncated, ``count`` holds the true length and
    ``istats[0]`` the largest (the caller grows the rows and builds again)."""
    ibuf = cuda.shared.array(SHARED, int64)
    cell, start, order = cells
    pos, axis, half = rods.pos, rods.axis, rods.half
    nbr, count, ref_ends = lists.nbr, lists.count, lists.ref_ends
    capacity = nbr.shape[1]
    largest = 0
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        ci = cell[i] // ny
        cj = cell[i] % ny
        k = 0
        for gx in range(max(ci - 2, 0), min(ci + 3, nx)):
            for gy in range(max(cj - 2, 0), min(cj + 3, ny)):
                g = gx * ny + gy
                for q in range(start[g], start[g + 1]):
                    j = order[q]
                    if j == i:
                        continue
                    lo = min(i, j)
                    hi = max(i, j)
                    rx = pos[lo, 0] - pos[hi, 0]
                    ry = pos[lo, 1] - pos[hi, 1]
                    reach = half[lo] + half[hi] + cutoff
                    if rx * rx + ry * ry >= reach * reach:
                        continue
                    b = axis[lo, 0] * axis[hi, 0] + axis[lo, 1] * axis[hi, 1]
                    s, t = segment_parameters(b, axis[lo, 0] * rx + axis[lo, 1] * ry,
                                              axis[hi, 0] * rx + axis[hi, 1] * ry, half[lo], half[hi])
                    dx = rx + s * axis[lo, 0] - t * axis[hi, 0]
                    dy = ry + s * axis[lo, 1] - t * axis[hi, 1]
                    if dx * dx + dy * dy < cutoff * cutoff:
                        if k < capacity:
                            nbr[i, k] = j
                        k += 1
        count[i] = k
        sort_row(nbr, i, min(k, capacity))
        largest = max(largest, k)
        h = half[i]
        ref_ends[i, 0] = pos[i, 0] - h * axis[i, 0]
        ref_ends[i, 1] = pos[i, 1] - h * axis[i, 1]
        ref_ends[i, 2] = pos[i, 0] + h * axis[i, 0]
        ref_ends[i, 3] = pos[i, 1] + h * axis[i, 1]
        ref_ends[i, 4] = 1.0 / (4.0 * h * h) if h > 0.0 else 0.0
    largest = block_max(ibuf, largest)
    if cuda.threadIdx.x == 0:
        cuda.atomic.max(istats, 0, largest)


@cuda.jit(device=True)
def sort_row(nbr, i, count):
    """Insertion sort of the first ``count`` entries of row i (rows are short)."""
    for a in range(1, count):
        v = nbr[i, a]
        b = a - 1
        while b >= 0 and nbr[i, b] > v:
            nbr[i, b + 1] = nbr[i, b]
            b -= 1
        nbr[i, b + 1] = v


def build(rods, n: int, cutoff: float, cells, nx: int, ny: int, lists) -> int:
    """Fill ``lists`` (:class:`~sessile.engine.state.ListArrays` of device arrays) for
    ``cutoff`` = d + skin [d] from the cell list ``cells`` = (cell, start, order) of bins
    of side >= (2 h_max + cutoff)/2. Returns the largest row length (on the host)."""
    istats = cuda.to_device(np.zeros(1, dtype=np.int64))
    _build[launch(n)](rods, n, float(cutoff), cells, ny, nx, lists, istats)
    return int(istats.copy_to_host()[0])


@cuda.jit(cache=True)
def set_centre(sums, n, centre):
    """centre = column sums / n: the centroid of the live centres [d] (one thread)."""
    if cuda.grid(1) == 0:
        centre[0] = sums[0, 0] / n
        centre[1] = sums[0, 1] / n


@cuda.jit(cache=True)
def _gather1(src, order, n, dst):
    for k in range(cuda.grid(1), n, cuda.gridsize(1)):
        dst[k] = src[order[k]]


@cuda.jit(cache=True)
def _gather2(src, order, n, dst):
    for k in range(cuda.grid(1), n, cuda.gridsize(1)):
        for c in range(src.shape[1]):
            dst[k, c] = src[order[k], c]


def gather(src, order, n: int):
    """A new device array whose first n slots are ``src[order[:n]]`` (the rest undefined)."""
    dst = cuda.device_array(src.shape, dtype=src.dtype)
    (_gather1 if src.ndim == 1 else _gather2)[launch(n)](src, order, n, dst)
    return dst


@cuda.jit(cache=True)
def _copy1(src, n, dst):
    for k in range(cuda.grid(1), n, cuda.gridsize(1)):
        dst[k] = src[k]


@cuda.jit(cache=True)
def _copy2(src, n, dst):
    cols = min(src.shape[1], dst.shape[1])
    for k in range(cuda.grid(1), n, cuda.gridsize(1)):
        for c in range(cols):
            dst[k, c] = src[k, c]


def copy_prefix(src, n: int, dst) -> None:
    """dst[:n] = src[:n] on the device (2D: the common columns)."""
    if n > 0:
        (_copy1 if src.ndim == 1 else _copy2)[launch(n)](src, n, dst)
