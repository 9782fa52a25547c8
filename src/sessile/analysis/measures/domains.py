"""Geometry and quality of microdomains: enclosing circles, sizes and the silhouette index.

A partition is given as ``labels``, an (N,) integer array with the domain of each
cell (any integer values; they are compressed internally). Contact edges are two
(E,) integer arrays ``i, j`` of cell indices, as returned by
:func:`sessile.analysis.network.contacts.contact_network`.

Lengths are in cell diameters d.

Quantities (thesis §4.4):

- smallest enclosing circle of each domain's centres, R_sigma, and its N-weighted
  mean r_sigma (eq 4.20);
- domain sizes N_sigma;
- the silhouette index C of the thesis (eqs 4.12-4.18, with the MODEL-NOTES rulings).
"""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from ... import jit as _jit  # noqa: F401  (before any @njit: stamps numba's cache, sessile.jit)
from ...colony import Colony
from ...errors import InputError
from ..geometry import _grouped_min_discs, _points_2d, checked_edges as _checked_edges

__all__ = [
    "DomainRadii", "enclosing_radius",
    "DomainSizes", "domain_sizes", "Silhouette", "silhouette", "domain_adjacency",
]

# --------------------------------------------------------------------------- labels and sizes
def _domain_labels(labels, n: int, name: str = "labels") -> tuple[np.ndarray, np.ndarray]:
    """(unique labels, compressed labels 0..K-1) with a check of shape and dtype."""
    lab = np.asarray(labels)
    if lab.shape != (n,):
        raise InputError(f"{name}: expected shape ({n},) (one label per cell), got {lab.shape}")
    if lab.dtype.kind not in "iub":
        if lab.dtype.kind == "f" and np.all(np.isfinite(lab)) and np.all(lab == np.round(lab)):
            lab = lab.astype(np.int64)
        else:
            raise InputError(f"{name}: domain labels must be integers, got dtype {lab.dtype}")
    if n and lab.dtype.kind in "iu":  # compact labels 0..K-1 (every Partition's): no sort needed
        lo, hi = int(lab.min()), int(lab.max())
        if lo == 0 and hi < 2 * n and np.all(np.bincount(lab, minlength=hi + 1)):
            return np.arange(hi + 1, dtype=lab.dtype), lab.astype(np.int64, copy=False)
    uniq, inv = np.unique(lab, return_inverse=True)
    return uniq, inv.astype(np.int64).reshape(n)


def _grouping(inv: np.ndarray, k: int, seed: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Cell indices sorted by domain (random order within a domain when seed is given) and offsets."""
    if seed is None:
        order = np.argsort(inv, kind="stable")
    else:
        perm = np.random.default_rng(seed).permutation(len(inv))
        order = perm[np.argsort(inv[perm], kind="stable")]
    offsets = np.zeros(k + 1, dtype=np.int64)
    np.cumsum(np.bincount(inv, minlength=k), out=offsets[1:])
    return order.astype(np.int64), offsets


@dataclass(frozen=True)
class DomainSizes:
    """Domain number sizes N_sigma.

    labels : (K,) the domain labels; sizes : (K,) cells per domain;
    mean : N / K, the average domain number size (Fig 5.13);
    weighted_mean : sum N_sigma^2 / sum N_sigma, the size of the domain of a random cell.
    """

    labels: np.ndarray
    sizes: np.ndarray
    mean: float
    weighted_mean: float


def domain_sizes(labels) -> DomainSizes:
    """Number of cells in each domain, N_sigma, and its averages."""
    lab = np.asarray(labels)
    uniq, inv = _domain_labels(lab, lab.shape[0] if lab.ndim else -1)
    if len(uniq) == 0:
        raise InputError("labels: empty partition")
    sizes = np.bincount(inv, minlength=len(uniq))
    return DomainSizes(uniq, sizes, float(sizes.mean()), float((sizes.astype(float) ** 2).sum() / sizes.sum()))


@dataclass(frozen=True)
class DomainRadii:
    """Smallest enclosing circles of the domains (eq 4.20).

    labels, sizes : (K,) domain labels and N_sigma; centres : (K, 2) [d];
    radius : (K,) R_sigma [d]; weighted : r_sigma = sum N R / sum N [d].
    """

    labels: np.ndarray
    sizes: np.ndarray
    centres: np.ndarray
    radius: np.ndarray
    weighted: float


def enclosing_radius(colony, labels, *, seed: int = 0) -> DomainRadii:
    """R_sigma of every domain and the N-weighted mean radius r_sigma (eq 4.20).

    ``colony`` is a Colony or an (N, 2) array of centres [d] (3D: xy projection).
    A one-cell domain has R = 0.
    """
    pts = _points_2d(colony, "colony" if isinstance(colony, Colony) else "points")
    uniq, inv = _domain_labels(labels, len(pts))
    if len(uniq) == 0:
        raise InputError("labels: empty partition")
    order, offsets = _grouping(inv, len(uniq), seed=seed)
    out = _grouped_min_discs(np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]), order, offsets)
    sizes = np.diff(offsets)
    weighted = float((sizes * out[:, 2]).sum() / sizes.sum())
    return DomainRadii(uniq, sizes, out[:, :2].copy(), out[:, 2].copy(), weighted)


# --------------------------------------------------------------------------- silhouette
def domain_adjacency(labels_compressed: np.ndarray, i: np.ndarray, j: np.ndarray, k: int):
    """CSR adjacency (indptr (K+1,), indices) of the domain graph: domains joined by a contact edge."""
    a = labels_compressed[i]
    b = labels_compressed[j]
    cross = a != b
    key = np.unique(np.concatenate([a[cross] * k + b[cross], b[cross] * k + a[cross]]))
    src = key // k
    dst = key % k
    indptr = np.zeros(k + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=k), out=indptr[1:])
    return indptr, dst.astype(np.int64)


def _abs_dot_sums_2d(u, inv, k, qcell, qgroup):
    """sum_{j in group} |u_i . u_j| for each query (cell i, group), exact, O(log n) per query.

    With alpha = theta mod pi, |cos(alpha_j - alpha_i)| = cos(alpha_j - alpha_i) for
    |alpha_j - alpha_i| <= pi/2 and minus it otherwise. Within a group sorted by alpha
    the first set is one contiguous range, so prefix sums of cos(alpha) and sin(alpha)
    give the sum: 2 * (range sum) - (group sum), projected on (cos alpha_i, sin alpha_i).
    """
    alpha = np.mod(np.arctan2(u[:, 1], u[:, 0]), np.pi)
    alpha[alpha >= np.pi] = 0.0
    key = inv * 4.0 + alpha          # alpha < pi < 4 keeps the groups apart
    order = np.argsort(key, kind="stable")
    skey = key[order]
    cs = np.concatenate([[0.0], np.cumsum(np.cos(alpha[order]))])
    sn = np.concatenate([[0.0], np.cumsum(np.sin(alpha[order]))])
    starts = np.searchsorted(skey, np.arange(k) * 4.0, side="left")
    ends = np.searchsorted(skey, np.arange(k) * 4.0 + 3.999, side="right")
    return _prefix_queries(skey, cs, sn, starts, ends, alpha, qcell, qgroup)


@numba.njit(cache=True)
def _prefix_queries(skey, cs, sn, starts, ends, alpha, qcell, qgroup):
    """The queries of :func:`_abs_dot_sums_2d`: a binary search inside each query's group."""
    out = np.empty(qcell.shape[0])
    half = np.pi / 2
    for q in range(qcell.shape[0]):
        g = qgroup[q]
        aq = alpha[qcell[q]]
        base = g * 4.0
        g0 = starts[g]
        g1 = ends[g]
        lo = np.searchsorted(skey[g0:g1], base + max(aq - half, 0.0), side="left") + g0
        hi = np.searchsorted(skey[g0:g1], base + min(aq + half, np.pi), side="right") + g0
        c_in = cs[hi] - cs[lo]
        s_in = sn[hi] - sn[lo]
        c_all = cs[g1] - cs[g0]
        s_all = sn[g1] - sn[g0]
        out[q] = np.cos(aq) * (2 * c_in - c_all) + np.sin(aq) * (2 * s_in - s_all)
    return out


@numba.njit(cache=True)
def _abs_dot_sums_loop(u, order, offsets, qcell, qgroup):
    """Direct sum_{j in group} |u_i . u_j| for each query; any dimension."""
    out = np.empty(qcell.shape[0])
    dim = u.shape[1]
    for q in range(qcell.shape[0]):
        i = qcell[q]
        g = qgroup[q]
        total = 0.0
        for m in range(offsets[g], offsets[g + 1]):
            j = order[m]
            dot = 0.0
            for a in range(dim):
                dot += u[i, a] * u[j, a]
            total += abs(dot)
        out[q] = total
    return out


@dataclass(frozen=True)
class Silhouette:
    """The silhouette index of a partition (eqs 4.12-4.18).

    index : C, mean over domains of the domain-mean silhouette (eq 4.18);
    cell : (N,) silhouette width s(i) (eq 4.16); domain : (K,) domain means (eq 4.17);
    labels : (K,) the domain labels matching ``domain``.
    """

    index: float
    cell: np.ndarray
    domain: np.ndarray
    labels: np.ndarray


def silhouette(u, labels, i, j, *, method: str = "auto") -> Silhouette:
    """The thesis's silhouette index C of a partition of the contact network.

    Parameters
    ----------
    u : (N, dim) unit axes (a Colony is accepted too).
    labels : (N,) int domain labels.
    i, j : (E,) int contact edges; they define which domains are adjacent.
    method : "auto" (exact prefix sums in 2D, direct sums in 3D), "prefix" or "direct".

    Definitions (MODEL-NOTES): d(i, j) = 1 - |u_i . u_j| (eq 4.12); a(i) is the
    mean distance to the other cells of i's domain (4.13); b(i) the smallest mean
    distance to the cells of an *adjacent* domain, i.e. one joined to i's domain
    by at least one contact edge (4.14-4.15); s = (b - a) / max(a, b) (4.16).
    Conventions: a cell alone in its domain gets s = -1; a cell of a domain that
    has no adjacent domain gets s = 0; s = 0 when a = b = 0.

    Cost: O(Q log N) in 2D for Q = N + sum over cells of the number of domains
    adjacent to the cell's domain; the direct method costs the sum of the sizes
    of those domains.
    """
    if isinstance(u, Colony):
        u = u.u
    u = np.ascontiguousarray(u, dtype=np.float64)
    if u.ndim != 2 or u.shape[1] not in (2, 3):
        raise InputError(f"u: expected an (N, 2) or (N, 3) array of axes, got shape {u.shape}")
    n = len(u)
    uniq, inv = _domain_labels(labels, n)
    k = len(uniq)
    if k == 0:
        raise InputError("labels: empty partition")
    ei, ej = _checked_edges(i, j, n)
    if method not in ("auto", "prefix", "direct"):
        raise InputError(f"method: expected 'auto', 'prefix' or 'direct', got {method!r}")
    if method == "prefix" and u.shape[1] != 2:
        raise InputError("method: 'prefix' works for 2D axes only")
    use_prefix = method == "prefix" or (method == "auto" and u.shape[1] == 2)

    sizes = np.bincount(inv, minlength=k)
    indptr, nbr = domain_adjacency(inv, ei, ej, k)
    deg = np.diff(indptr)
    cell_deg = deg[inv]
    # queries: (cell, own domain) for every cell, then (cell, adjacent domain)
    q_total = int(cell_deg.sum())
    q_cell_adj = np.repeat(np.arange(n, dtype=np.int64), cell_deg)
    first = np.repeat(np.cumsum(cell_deg) - cell_deg, cell_deg)
    q_group_adj = nbr[np.repeat(indptr[inv], cell_deg) + (np.arange(q_total) - first)]
    qcell = np.concatenate([np.arange(n, dtype=np.int64), q_cell_adj])
    qgroup = np.concatenate([inv, q_group_adj])
    if use_prefix:
        sums = _abs_dot_sums_2d(u, inv, k, qcell, qgroup)
    else:
        order, offsets = _grouping(inv, k)
        sums = _abs_dot_sums_loop(u, order, offsets, qcell, qgroup)

    own = sums[:n] - np.einsum("ij,ij->i", u, u)            # remove the self term |u_i.u_i| = 1
    n_own = sizes[inv]
    with np.errstate(invalid="ignore", divide="ignore"):
        a = 1.0 - own / (n_own - 1)
    mean_d = 1.0 - sums[n:] / sizes[q_group_adj]
    b = np.full(n, np.inf)
    if q_total:
        starts = np.flatnonzero(cell_deg > 0)
        b[starts] = np.minimum.reduceat(mean_d, (np.cumsum(cell_deg) - cell_deg)[starts])
    s = np.zeros(n)
    ok = (n_own > 1) & (cell_deg > 0)
    a_ok = np.clip(a[ok], 0.0, 1.0)
    b_ok = np.clip(b[ok], 0.0, 1.0)
    denom = np.maximum(a_ok, b_ok)
    with np.errstate(invalid="ignore", divide="ignore"):
        s[ok] = np.where(denom > 0, (b_ok - a_ok) / np.where(denom > 0, denom, 1.0), 0.0)
    s[n_own == 1] = -1.0
    domain_mean = np.bincount(inv, weights=s, minlength=k) / sizes
    return Silhouette(float(domain_mean.mean()), s, domain_mean, uniq)
