"""The pair-shell counts behind g(r) (:mod:`.density`) and C2(r) (:mod:`.correlation`):
pairs (bulk centre, any other cell) binned by centre distance, on a cell grid.

Lengths in cell diameters d; 3D colonies are counted in their xy projection.
"""
from __future__ import annotations

import numba
import numpy as np

from ... import jit as _jit  # noqa: F401  (before any @njit: stamps numba's cache, sessile.jit)
from ...colony import Colony
from ...errors import InputError
from ..geometry import shell_edges

__all__ = ["shell_pairs", "pair_edges"]


@numba.njit(cache=True)
def _shell_pairs_kernel(x, u, centres, edges, dim, with_c2):
    """Pairs (centre i, partner j != i) by shell (e_k, e_k+1] of their centre distance:
    (B,) counts and, when ``with_c2``, (B,) sums of (dim (u_i.u_j)^2 - 1)/(dim - 1).
    A uniform grid of cells of side e_B (the largest edge) finds the partners."""
    nb = edges.shape[0] - 1
    rmax = edges[nb]
    count = np.zeros(nb, dtype=np.int64)
    total = np.zeros(nb)
    n = x.shape[0]
    if n == 0 or centres.shape[0] == 0 or rmax <= 0.0:
        return count, total
    x0 = x[:, 0].min()
    y0 = x[:, 1].min()
    h = rmax
    nx = int((x[:, 0].max() - x0) / h) + 1
    ny = int((x[:, 1].max() - y0) / h) + 1
    # occupied grid cells only, as sorted keys (memory O(N) however wide the colony is:
    # a dense nx * ny array would not fit for one stray cell far away)
    cell = np.empty(n, dtype=np.int64)
    for a in range(n):
        cx = min(int((x[a, 0] - x0) / h), nx - 1)
        cy = min(int((x[a, 1] - y0) / h), ny - 1)
        cell[a] = cx * ny + cy
    members = np.argsort(cell, kind="mergesort")
    keys = cell[members]
    r2max = rmax * rmax
    for q in range(centres.shape[0]):
        i = centres[q]
        cx = cell[i] // ny
        cy = cell[i] % ny
        for gx in range(max(cx - 1, 0), min(cx + 2, nx)):
            for gy in range(max(cy - 1, 0), min(cy + 2, ny)):
                c = gx * ny + gy
                lo = np.searchsorted(keys, c)
                hi = np.searchsorted(keys, c, side="right")
                for m in range(lo, hi):
                    j = members[m]
                    if j == i:
                        continue
                    dx = x[i, 0] - x[j, 0]
                    dy = x[i, 1] - x[j, 1]
                    d2 = dx * dx + dy * dy
                    if d2 > r2max:
                        continue
                    k = np.searchsorted(edges, np.sqrt(d2)) - 1   # shell (e_k, e_k+1]
                    if k < 0 or k >= nb:
                        continue
                    count[k] += 1
                    if with_c2:
                        dot = 0.0
                        for a in range(dim):
                            dot += u[i, a] * u[j, a]
                        total[k] += (dim * dot * dot - 1.0) / (dim - 1)
    return count, total


#: Most grid cells per axis of the pair search (keys nx * ny must fit in int64).
_MAX_GRID_SIDE = 2 ** 30


def shell_pairs(colony: Colony, centres: np.ndarray, edges: np.ndarray, with_c2: bool):
    """Pairs (centre i, any other cell j) of ``colony`` by shell (e_k, e_k+1] of their centre
    distance [d], for the row indices ``centres`` (M,) and shell ``edges`` (B+1,) [d]: (B,)
    int64 counts and (B,) float64 sums of (dim (u_i.u_j)^2 - 1)/(dim - 1) (zeros unless
    ``with_c2``). :class:`InputError` when the colony spans more grid cells than int64 keys hold."""
    x = np.ascontiguousarray(colony.x[:, :2], dtype=np.float64)
    if x.shape[0] and edges[-1] > 0:
        span = float(np.max(np.ptp(x, axis=0)))
        if span / float(edges[-1]) > _MAX_GRID_SIDE:
            raise InputError(f"colony: spans {span:.3g} d, over {_MAX_GRID_SIDE:.3g} shells of "
                             f"{float(edges[-1]):.3g} d; check the units of the coordinates")
    u = np.ascontiguousarray(colony.u, dtype=np.float64)
    return _shell_pairs_kernel(x, u, np.ascontiguousarray(centres, dtype=np.int64),
                               np.ascontiguousarray(edges, dtype=np.float64), colony.dim, with_c2)


def pair_edges(bins, margin: float, width: float) -> np.ndarray:
    """(B+1,) shell edges [d] of g(r) and C2(r): :func:`~sessile.analysis.geometry.shell_edges`
    out to the bulk ``margin`` [d] (8 d when the margin is 0), shells of ``width`` [d] when
    ``bins`` is None."""
    rmax = margin if margin > 0 else 8.0
    return shell_edges(bins, rmax, width, "bins")
