"""Similarity of partitions: NMI (thesis §4.3.1, eq 4.8) and the consensus matrix (§4.3.2).

A partition is an (N,) integer array of domain labels (any integers; only equality
matters).

The consensus matrix is dense in the worst case (one domain spanning the colony gives
N^2 nonzero entries: 80 GB at N = 10^5), so the analysis builds it only on what a figure
can show: on all cells when N <= :data:`CONSENSUS_CELLS`, otherwise on the window of the
:data:`CONSENSUS_CELLS` cells nearest the colony centre (:func:`consensus_window`), a
contiguous patch in which domains stay visible. It then has at most
``CONSENSUS_CELLS ** 2`` stored entries whatever N, the mapping or c_t.
"""
from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import reverse_cuthill_mckee

from ...errors import InputError

__all__ = ["CONSENSUS_CELLS", "entropy", "entropy_of_counts", "mutual_information", "nmi", "consensus_window",
           "consensus_matrix", "consensus_order"]

#: Largest number of cells a consensus matrix is built on. Larger colonies get it on the
#: window of this many cells nearest their centre, so it holds at most 9x10^6 entries
#: (about 110 MB as float64 with int32 indices), five cells per pixel of the 600-pixel figure.
CONSENSUS_CELLS = 3000


def _label_array(name: str, a) -> np.ndarray:
    arr = np.asarray(a)
    if arr.ndim != 1:
        raise InputError(f"{name}: expected a 1-D array of labels, got shape {arr.shape}")
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise InputError(f"{name}: labels must be integers")
    return np.unique(arr, return_inverse=True)[1].reshape(-1)


def _contingency(a: np.ndarray, b: np.ndarray) -> sparse.coo_array:
    counts = sparse.coo_array((np.ones(a.size), (a, b)), shape=(a.max() + 1, b.max() + 1))
    counts.sum_duplicates()
    return counts


def entropy_of_counts(counts: np.ndarray, n: int) -> float:
    """Entropy in nats of a partition given its (K,) domain sizes ``counts`` of ``n`` cells (eq 4.6)."""
    p = counts[counts > 0] / n
    return float(-np.sum(p * np.log(p)))


def entropy(a) -> float:
    """H(Sigma) = -sum_sigma P(sigma) ln P(sigma) in nats (eq 4.6)."""
    labels = _label_array("a", a)
    return entropy_of_counts(np.bincount(labels), labels.size) if labels.size else 0.0


def mutual_information(a, b) -> float:
    """MI(Sigma, Pi) = sum P(s, p) ln[P(s, p) / (P(s) P(p))] in nats (eq 4.7)."""
    la, lb = _label_array("a", a), _label_array("b", b)
    if la.shape != lb.shape:
        raise InputError(f"b: partitions differ in size ({la.size} vs {lb.size} cells)")
    n = la.size
    if n == 0:
        return 0.0
    joint = _contingency(la, lb)
    pa = np.bincount(la) / n
    pb = np.bincount(lb) / n
    p = joint.data / n
    return float(max(np.sum(p * np.log(p / (pa[joint.row] * pb[joint.col]))), 0.0))


def nmi(a, b) -> float:
    """Normalised mutual information 2 MI / (H(a) + H(b)) (eq 4.8), natural logs.

    1 for identical partitions (up to relabelling), including two trivial ones (every cell
    in one domain), where both entropies vanish; expected 0 for independent partitions.
    """
    la, lb = _label_array("a", a), _label_array("b", b)
    if la.shape != lb.shape:
        raise InputError(f"b: partitions differ in size ({la.size} vs {lb.size} cells)")
    h = entropy(la) + entropy(lb)
    if h == 0.0:
        return 1.0
    return float(min(2.0 * mutual_information(la, lb) / h, 1.0))


def consensus_window(points, size: int = CONSENSUS_CELLS, centre=None) -> np.ndarray:
    """(K,) ascending indices of the K = min(N, ``size``) cells nearest the colony centre.

    Parameters
    ----------
    points : (N, dim) float array
        Cell centres [d]; only the first two coordinates (the plane) are used.
    size : int
        Most cells in the window (at least 1).
    centre : (2,) float array, optional
        The centre [d]; default the mean of ``points[:, :2]``.

    Returns
    -------
    (K,) int64, sorted; ``arange(N)`` when N <= ``size``. The window is the disc around
    ``centre`` holding the K nearest centres; equal distances are broken by the lower
    index, so the window is deterministic.
    """
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
        raise InputError(f"size: expected a positive integer number of cells, got {size!r}")
    x = np.asarray(points, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] < 2:
        raise InputError(f"points: expected an (N, 2) or (N, 3) array of centres, got shape {x.shape}")
    n = x.shape[0]
    if n <= size:
        return np.arange(n, dtype=np.int64)
    c = x[:, :2].mean(axis=0) if centre is None else np.asarray(centre, dtype=np.float64).reshape(-1)[:2]
    if c.shape != (2,) or not np.all(np.isfinite(c)):
        raise InputError(f"centre: expected a finite (2,) point, got {centre!r}")
    d2 = np.sum((x[:, :2] - c) ** 2, axis=1)
    return np.sort(np.argsort(d2, kind="stable")[:size]).astype(np.int64)


def consensus_matrix(memberships, dense: bool = False, cells=None):
    """Co-assignment fraction P_ij over R partitions (§4.3.2), on all cells or on ``cells``.

    P_ij is the fraction of the R partitions in which cells i and j share a domain (P_ii = 1).

    Parameters
    ----------
    memberships : (R, N) integer array-like, or a sequence of R objects with a
        ``membership`` attribute (e.g. :class:`~sessile.analysis.detection.communities.Partition`).
    dense : bool
        Return a dense float32 array instead of the default sparse matrix.
    cells : (K,) int array, optional
        Build P only among these cells (indices into the N cells, e.g. from
        :func:`consensus_window`); row and column a of the result is cell ``cells[a]``.
        Default: all N cells.

    Returns
    -------
    (K, K) :class:`scipy.sparse.csr_array` (float64) or dense float32 array; K = N
    without ``cells``.

    Notes
    -----
    Only pairs that share a domain in at least one repeat are nonzero, so P is stored
    sparsely: it is the exact product M M^T / R of the stacked one-hot indicator matrices
    M (K x sum_r K_r). It has at most K^2 stored entries, which are all reached when one
    domain spans the cells (low c_t); callers bound K (the analysis uses
    :func:`consensus_window` with :data:`CONSENSUS_CELLS`). A dense float32 copy costs
    4 K^2 bytes (64 MB for K = 4,000).
    """
    rows = [getattr(m, "membership", m) for m in memberships]
    if not rows:
        raise InputError("memberships: need at least one partition")
    arrays = [np.asarray(m) for m in rows]
    for r, arr in enumerate(arrays):
        if arr.ndim != 1:
            raise InputError(f"memberships[{r}]: expected a 1-D array of labels, got shape {arr.shape}")
    n = arrays[0].size
    if any(arr.size != n for arr in arrays):
        raise InputError(f"memberships: partitions differ in size ({sorted({arr.size for arr in arrays})})")
    if cells is not None:
        cells = np.asarray(cells)
        if cells.ndim != 1 or (cells.size and (not np.issubdtype(cells.dtype, np.integer)
                                               or cells.min() < 0 or cells.max() >= n)):
            raise InputError(f"cells: expected a 1-D array of cell indices in [0, {n}), got shape {cells.shape}")
        if np.unique(cells).size != cells.size:
            raise InputError("cells: indices must be distinct")
        arrays = [arr[cells] for arr in arrays]
        n = cells.size
    labels = [_label_array(f"memberships[{r}]", arr) for r, arr in enumerate(arrays)]
    r = len(labels)
    offsets = np.cumsum([0] + [int(lab.max()) + 1 if n else 0 for lab in labels])
    # Row i of M holds cell i's R domain columns, in partition order (so sorted); int32
    # indices where they fit keep the product's index array at 4 bytes an entry.
    index = np.int32 if max(int(offsets[-1]), n * r) < np.iinfo(np.int32).max else np.int64
    cols = np.empty((n, r), dtype=index)
    for k, (lab, off) in enumerate(zip(labels, offsets[:-1])):
        cols[:, k] = lab + off
    indicator = sparse.csr_array((np.ones(n * r), cols.reshape(-1), np.arange(0, n * r + 1, r, dtype=index)),
                                 shape=(n, int(offsets[-1])))
    product = sparse.csr_array(indicator @ indicator.T)
    # in place, as scipy's ``/ R`` would compute it (times 1 / R) without a second copy
    product.data *= 1 / len(labels)
    return product.toarray().astype(np.float32) if dense else product


def consensus_order(matrix, threshold: float = 0.0) -> np.ndarray:
    """(K,) cell order that gathers the (K, K) consensus matrix near its diagonal.

    Reverse Cuthill-McKee (:func:`scipy.sparse.csgraph.reverse_cuthill_mckee`) on the
    symmetric pattern of entries > ``threshold`` (>= 0). Use as ``P[order][:, order]``.
    A sparse matrix is read in place: beyond it, the order costs at most one copy of its
    index arrays (none when they are sorted and every stored entry exceeds ``threshold``).
    """
    threshold = float(threshold)
    if not threshold >= 0.0:
        raise InputError(f"threshold: expected a co-assignment fraction >= 0, got {threshold!r}")
    if not sparse.issparse(matrix):
        m = np.asarray(matrix)
        if m.ndim != 2 or m.shape[0] != m.shape[1]:
            raise InputError(f"matrix: expected a square (N, N) matrix, got shape {m.shape}")
        pattern = sparse.csr_matrix((m > threshold).astype(np.int8))
    else:
        if matrix.ndim != 2 or matrix.shape[0] != matrix.shape[1]:
            raise InputError(f"matrix: expected a square (N, N) matrix, got shape {matrix.shape}")
        m = sparse.csr_matrix(matrix)
        keep = m.data > threshold
        # RCM reads only the index arrays, and visits neighbours in stored order, so it gets
        # them sorted (as from a dense matrix); they are copied only to drop or sort entries.
        if keep.all() and m.has_sorted_indices:
            pattern = sparse.csr_matrix((keep.view(np.int8), m.indices, m.indptr), shape=m.shape)
        else:
            index = np.int32 if m.nnz < np.iinfo(np.int32).max else np.int64
            pattern = sparse.csr_matrix((keep.astype(np.int8), m.indices.astype(index), m.indptr.astype(index)),
                                        shape=m.shape)
            pattern.eliminate_zeros()
            pattern.sort_indices()
    return np.asarray(reverse_cuthill_mckee(pattern, symmetric_mode=True), dtype=np.int64)
