"""Hand-written reductions and the prefix scan of the CUDA backend.

numba-cuda has ``cuda.reduce`` for a single value but no prefix scan and no
multi-column reduction with a fixed summation order, so these are written here.

- :func:`block_max`: the largest value over one block (shared memory, tree). Maxima
  and minima are exact whatever the order, so blocks then combine them with
  ``cuda.atomic.max``/``min`` and the result is deterministic.
- :func:`sum_columns`: the sums of the two columns of a (n, 2) float64 array, by a
  fixed tree: a grid-stride pass per thread, a shared-memory tree per block, then one
  block over the block totals. The order depends only on n and the launch geometry,
  never on thread timing, so the result is reproducible bit for bit (no float atomics).
- :func:`exclusive_scan`: exclusive prefix sums of an int64 array (each thread scans
  a chunk in order, the chunk totals are scanned recursively and added back): the
  cell-list offsets of the counting sort.
"""
from __future__ import annotations

import numpy as np
from numba import cuda, float64

from .device import MAX_BLOCKS, SHARED, SIMULATOR, THREADS, launch

__all__ = ["block_max", "block_min", "sum_columns", "exclusive_scan"]


@cuda.jit(device=True)
def block_max(buf, value):
    """The largest ``value`` over the block (every thread must call it); ``buf``: shared (SHARED,)."""
    width = cuda.blockDim.x
    if width == 1:
        return value
    tid = cuda.threadIdx.x
    cuda.syncthreads()  # an earlier reduction in the same buffer may still be read
    buf[tid] = value
    cuda.syncthreads()
    s = width // 2
    while s > 0:
        if tid < s:
            buf[tid] = max(buf[tid], buf[tid + s])
        cuda.syncthreads()
        s //= 2
    return buf[0]


@cuda.jit(device=True)
def block_min(buf, value):
    """The smallest ``value`` over the block (every thread must call it); ``buf``: shared (SHARED,)."""
    width = cuda.blockDim.x
    if width == 1:
        return value
    tid = cuda.threadIdx.x
    cuda.syncthreads()
    buf[tid] = value
    cuda.syncthreads()
    s = width // 2
    while s > 0:
        if tid < s:
            buf[tid] = min(buf[tid], buf[tid + s])
        cuda.syncthreads()
        s //= 2
    return buf[0]


@cuda.jit(cache=True)
def _sum2(values, n, out):
    """out[block] = the sums of values[:n, 0] and values[:n, 1] over this block's share."""
    buf = cuda.shared.array((SHARED, 2), float64)
    tid = cuda.threadIdx.x
    a = 0.0
    b = 0.0
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        a += values[i, 0]
        b += values[i, 1]
    width = cuda.blockDim.x
    if width == 1:
        out[cuda.blockIdx.x, 0] = a
        out[cuda.blockIdx.x, 1] = b
        return
    buf[tid, 0] = a
    buf[tid, 1] = b
    cuda.syncthreads()
    s = width // 2
    while s > 0:
        if tid < s:
            buf[tid, 0] += buf[tid + s, 0]
            buf[tid, 1] += buf[tid + s, 1]
        cuda.syncthreads()
        s //= 2
    if tid == 0:
        out[cuda.blockIdx.x, 0] = buf[0, 0]
        out[cuda.blockIdx.x, 1] = buf[0, 1]


def sum_columns(values, n: int, out, scratch) -> None:
    """``out[0, :]`` = column sums of the device array ``values[:n]`` (n, 2), in a fixed order.

    ``scratch``: a (>= blocks, 2) float64 device array for the block totals; ``out``: (>= 1, 2)."""
    blocks, threads = launch(n)
    _sum2[blocks, threads](values, n, scratch)
    _sum2[1, threads](scratch, blocks, out)


#: Smallest chunk of the scan per thread (a few on the simulator, so that its tests cross chunks).
SCAN_MIN_CHUNK = 2 if SIMULATOR else 16


@cuda.jit(cache=True)
def _scan_chunks(values, n, chunk, out, totals):
    """Thread t scans values[t chunk : (t + 1) chunk] in order (exclusive); totals[t] = its sum."""
    t = cuda.grid(1)
    if t < totals.shape[0]:
        acc = 0
        for k in range(t * chunk, min((t + 1) * chunk, n)):
            v = values[k]
            out[k] = acc
            acc += v
        totals[t] = acc


@cuda.jit(cache=True)
def _add_offsets(out, n, chunk, offsets):
    for k in range(cuda.grid(1), n, cuda.gridsize(1)):
        out[k] += offsets[k // chunk]


def exclusive_scan(values, n: int, out) -> None:
    """out[k] = sum(values[:k]) for k < n (int64 device arrays; integer sums are exact, so
    the chunking does not change the result). Each thread scans a chunk in order, the
    chunk totals are scanned recursively and added back."""
    chunk = max(SCAN_MIN_CHUNK, -(-n // (THREADS * MAX_BLOCKS)))
    chunks = -(-n // chunk)
    totals = cuda.device_array(chunks, dtype=np.int64)
    _scan_chunks[-(-chunks // THREADS), THREADS](values, n, chunk, out, totals)
    if chunks > 1:
        offsets = cuda.device_array(chunks, dtype=np.int64)
        exclusive_scan(totals, chunks, offsets)
        _add_offsets[launch(n)](out, n, chunk, offsets)
