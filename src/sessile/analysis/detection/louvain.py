"""Louvain optimisation of the signed objective Q = sum_{i != j} J_ij delta(s_i, s_j).

The thesis used Louvain (GenLouvain, §4.5). leidenalg's Louvain mode segfaults on this
machine (MODEL-NOTES), and igraph's ``community_multilevel`` optimises Newman modularity
and rejects negative weights, so Louvain for signed weights without a null model (CPM at
resolution 0) is written here: local moving plus aggregation (Blondel et al. 2008).

- **Local moving** (numba): visit the nodes in a seeded random order; move each node to
  the neighbouring community, or to a new empty one, that raises Q the most, if any does
  (gain of moving v from c to d: 2 (k_v,d - k_v,c\\v), with k_v,X the weight from v to X).
  Passes repeat until none moves.
- **Aggregation** (scipy.sparse): communities become nodes, weights between them summed.
- Levels repeat until a level changes nothing. Then a node-level local-moving phase starts
  from that partition (aggregation can leave single cells better off elsewhere), and each
  community is split into the connected pieces of its nonzero-weight edges (this never
  changes Q, since no weight joins the pieces). If either changed anything, Louvain
  continues from the new partition. So the result is a local optimum for single-cell
  moves, every community is connected, and on a graph with J >= 0 the result is exactly
  the connected components of the edges with J > 0.
"""
from __future__ import annotations

import logging

import numba
import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from ... import jit as _jit  # noqa: F401  (before any @njit: stamps numba's cache, sessile.jit)

__all__ = ["louvain", "relabel"]

logger = logging.getLogger(__name__)

#: Moves must gain more than this times the largest |weight| (guards against ties and
#: round-off cycling).
_GAIN_TOLERANCE = 1e-12


@numba.njit(cache=True)
def _local_moving(indptr, indices, weights, order, tolerance, initial):  # pragma: no cover - compiled
    """Local moving phase on a symmetric CSR graph without self-loops.

    Starts from ``initial`` (n,) labels < n; returns (membership (n,) int64, moved: bool).
    """
    n = indptr.shape[0] - 1
    membership = initial.copy()
    size = np.zeros(n, dtype=np.int64)
    for v in range(n):
        size[membership[v]] += 1
    free = np.empty(n, dtype=np.int64)  # stack of empty community labels
    n_free = 0
    for c in range(n):
        if size[c] == 0:
            free[n_free] = c
            n_free += 1
    link = np.zeros(n)  # weight from the current node to each community
    seen = np.zeros(n, dtype=np.bool_)
    touched = np.empty(n, dtype=np.int64)
    moved_any = False
    while True:
        moved = False
        for v in order:
            own = membership[v]
            n_touched = 0
            for e in range(indptr[v], indptr[v + 1]):
                c = membership[indices[e]]
                if not seen[c]:
                    seen[c] = True
                    touched[n_touched] = c
                    n_touched += 1
                link[c] += weights[e]
            stay = link[own] if seen[own] else 0.0
            best = own
            best_gain = tolerance
            for k in range(n_touched):
                c = touched[k]
                if c != own and link[c] - stay > best_gain:
                    best_gain = link[c] - stay
                    best = c
            if best == own and size[own] > 1 and -stay > best_gain:
                best = -1  # leave for a new, empty community
            for k in range(n_touched):
                link[touched[k]] = 0.0
                seen[touched[k]] = False
            if best != own:
                if best == -1:
                    n_free -= 1
                    best = free[n_free]
                size[own] -= 1
                if size[own] == 0:
                    free[n_free] = own
                    n_free += 1
                size[best] += 1
                membership[v] = best
                moved = True
                moved_any = True
        if not moved:
            break
    return membership, moved_any


def relabel(membership) -> np.ndarray:
    """Labels renumbered 0..K-1 in order of first appearance (same partition)."""
    m = np.asarray(membership)
    if m.size == 0:
        return np.empty(0, dtype=np.int64)
    _, first, inverse = np.unique(m, return_index=True, return_inverse=True)
    rank = np.empty(first.size, dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(first.size)
    return rank[inverse.reshape(-1)]


def _aggregate(matrix: sparse.csr_array, membership: np.ndarray, k: int) -> sparse.csr_array:
    """Community graph: (k, k) symmetric weights summed over members, diagonal dropped."""
    coo = matrix.tocoo()
    rows, cols = membership[coo.row], membership[coo.col]
    off = rows != cols
    agg = sparse.csr_array((coo.data[off], (rows[off], cols[off])), shape=(k, k))
    agg.sum_duplicates()
    return agg


def _split_disconnected(matrix: sparse.csr_array, membership: np.ndarray) -> np.ndarray:
    """Split each community into the connected pieces of its nonzero intra-community edges."""
    coo = matrix.tocoo()
    keep = (membership[coo.row] == membership[coo.col]) & (coo.data != 0)
    intra = sparse.csr_array((np.ones(int(keep.sum())), (coo.row[keep], coo.col[keep])), shape=matrix.shape)
    _, pieces = csgraph.connected_components(intra, directed=False)
    return relabel(pieces)


def _csr_arrays(graph: sparse.csr_array):
    return graph.indptr.astype(np.int64), graph.indices.astype(np.int64), graph.data.astype(np.float64)


def _levels(matrix: sparse.csr_array, rng: np.random.Generator, tolerance: float) -> np.ndarray:
    """Louvain levels (local moving from singletons + aggregation) until nothing moves."""
    n = matrix.shape[0]
    total = np.arange(n)
    graph = matrix
    while True:
        k = graph.shape[0]
        order = rng.permutation(k).astype(np.int64)
        local, moved = _local_moving(*_csr_arrays(graph), order, tolerance, np.arange(k))
        if not moved:
            return total
        local = relabel(local)
        total = local[total]
        graph = _aggregate(graph, local, int(local.max()) + 1)


def louvain(n: int, i, j, weights, seed: int = 0, max_rounds: int = 100) -> np.ndarray:
    """Partition maximising Q = sum_{a != b} J_ab delta(s_a, s_b) by signed Louvain.

    Each round runs Louvain levels on the graph of the current communities, then one
    node-level local-moving phase from the result (so no single cell can raise Q by
    moving), then splits disconnected communities. Rounds repeat until none of these
    changes the partition; Q never decreases, and rises with every move.

    Parameters
    ----------
    n : int
        Number of nodes.
    i, j : (E,) int
        Edge endpoints (each undirected edge once, i != j).
    weights : (E,) float
        Signed edge weights J (dimensionless).
    seed : int
        Seed of the node visiting orders (:func:`numpy.random.default_rng`).
    max_rounds : int
        Safety limit on the number of rounds.

    Returns
    -------
    (n,) int64 membership, labels 0..K-1 in order of first appearance.
    """
    w = np.asarray(weights, dtype=np.float64)
    i = np.asarray(i, dtype=np.int64)
    j = np.asarray(j, dtype=np.int64)
    nonzero = w != 0
    i, j, w = i[nonzero], j[nonzero], w[nonzero]
    matrix = sparse.csr_array((np.concatenate([w, w]), (np.concatenate([i, j]), np.concatenate([j, i]))),
                              shape=(n, n))
    matrix.sum_duplicates()
    tolerance = _GAIN_TOLERANCE * (float(np.abs(w).max()) if w.size else 1.0)
    rng = np.random.default_rng(seed)
    membership = np.arange(n, dtype=np.int64)
    arrays = _csr_arrays(matrix)
    for _ in range(max_rounds):
        k = int(membership.max()) + 1 if n else 0
        coarse = _levels(_aggregate(matrix, membership, k), rng, tolerance)
        membership = relabel(coarse[membership])
        refined, moved = _local_moving(*arrays, rng.permutation(n).astype(np.int64), tolerance, membership)
        split = _split_disconnected(matrix, relabel(refined))
        n_before = int(membership.max()) + 1 if n else 0
        n_after = int(split.max()) + 1 if n else 0
        membership = split
        if not moved and n_after == n_before:
            break
    else:
        logger.warning("louvain: stopped after max_rounds=%d rounds", max_rounds)
    return membership
