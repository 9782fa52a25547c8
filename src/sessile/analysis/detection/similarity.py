"""Similarity of partitions: NMI (thesis §4.3.1, eq 4.8) and the consensus matrix (§4.3.2).

A partition is an (N,) integer array of domain labels (any integers; only equality
matters).
"""
from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import reverse_cuthill_mckee

from ...errors import InputError

__all__ = ["entropy", "entropy_of_counts", "mutual_information", "nmi", "consensus_matrix", "consensus_order"]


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


def consensus_matrix(memberships, dense: bool = False):
    """Co-assignment fraction P_ij over R partitions (§4.3.2).

    P_ij is the fraction of the R partitions in which cells i and j share a domain (P_ii = 1).

    Parameters
    ----------
    memberships : (R, N) integer array-like, or a sequence of R objects with a
        ``membership`` attribute (e.g. :class:`~sessile.analysis.detection.communities.Partition`).
    dense : bool
        Return a dense (N, N) float32 array instead of the default sparse matrix.

    Returns
    -------
    (N, N) :class:`scipy.sparse.csr_array` (float64) or dense float32 array.

    Notes
    -----
    P is dense in principle, but only pairs that share a domain in at least one repeat are
    nonzero, so for domains of tens of cells it is stored sparsely: it is the exact product
    M M^T / R of the stacked one-hot indicator matrices M (N x sum_r K_r). A dense float32
    copy costs 4 N^2 bytes (64 MB for N = 4,000); ask for it only on such sizes.
    """
    rows = [getattr(m, "membership", m) for m in memberships]
    if not rows:
        raise InputError("memberships: need at least one partition")
    labels = [_label_array(f"memberships[{r}]", m) for r, m in enumerate(rows)]
    n = labels[0].size
    if any(lab.size != n for lab in labels):
        raise InputError(f"memberships: partitions differ in size ({sorted({lab.size for lab in labels})})")
    offsets = np.cumsum([0] + [int(lab.max()) + 1 if n else 0 for lab in labels])
    cols = np.concatenate([lab + off for lab, off in zip(labels, offsets[:-1])])
    cells = np.tile(np.arange(n), len(labels))
    indicator = sparse.csr_array((np.ones(cols.size), (cells, cols)), shape=(n, int(offsets[-1])))
    product = (indicator @ indicator.T) / len(labels)
    product = sparse.csr_array(product)
    return product.toarray().astype(np.float32) if dense else product


def consensus_order(matrix, threshold: float = 0.0) -> np.ndarray:
    """(N,) cell order that gathers the consensus matrix near its diagonal.

    Reverse Cuthill-McKee (:func:`scipy.sparse.csgraph.reverse_cuthill_mckee`) on the
    symmetric pattern of entries > ``threshold``. Use as ``P[order][:, order]``.
    """
    m = matrix if sparse.issparse(matrix) else np.asarray(matrix)
    if m.ndim != 2 or m.shape[0] != m.shape[1]:
        raise InputError(f"matrix: expected a square (N, N) matrix, got shape {m.shape}")
    pattern = sparse.csr_matrix(m > threshold if not sparse.issparse(m) else (m > threshold).astype(np.int8))
    return np.asarray(reverse_cuthill_mckee(pattern.astype(np.int8), symmetric_mode=True), dtype=np.int64)
