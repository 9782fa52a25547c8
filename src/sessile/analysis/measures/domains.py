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
from ..geometry import grouped_min_discs, points_2d, checked_edges as _checked_edges

__all__ = [
    "DomainRadii", "enclosing_radius",
    "DomainSizes", "domain_sizes", "Silhouette", "silhouette", "domain_adjacency", "domain_labels",
]

# --------------------------------------------------------------------------- labels and sizes
def domain_labels(labels, n: int, name: str = "labels") -> tuple[np.ndarray, np.ndarray]:
    """(K,) unique labels and (N,) int64 compressed labels 0..K-1 of the per-cell domain
    ``labels`` (N,), with a check of shape and dtype (:class:`InputError` naming ``name``;
    integer-valued floats are accepted)."""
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
    uniq, inv = domain_labels(lab, lab.shape[0] if lab.ndim else -1)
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
    pts = points_2d(colony, "colony" if isinstance(colony, Colony) else "points")
    uniq, inv = domain_labels(labels, len(pts))
    if len(uniq) == 0:
        raise InputError("labels: empty partition")
    order, offsets = _grouping(inv, len(uniq), seed=seed)
    out = grouped_min_discs(np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]), order, offsets)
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


def _alpha_prefix_sums(u, inv, k):
    """Cells sorted by (domain, alpha) and the prefix sums that give sum_{j in group} |u_i . u_j|.

    u : (N, 2) unit axes; inv : (N,) compressed domain labels 0..K-1.
    Returns skey (N,) sorted keys domain * 4 + alpha, cs and sn (N + 1,) prefix sums of
    cos(alpha) and sin(alpha) in that order, starts and ends (K,) each domain's range in
    skey, alpha (N,), the axis angle mod pi [rad], and order (N,), the cells in skey order.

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
    return skey, cs, sn, starts, ends, alpha, order.astype(np.int64)


@numba.njit(cache=True)
def _prefix_sum(skey, cs, sn, starts, ends, aq, ca, sa, g):
    """sum_{j in group g} |cos(alpha_j - aq)| from the prefix sums of :func:`_alpha_prefix_sums`,
    by a binary search inside the group; O(log N_g). ca, sa: cos(aq), sin(aq)."""
    half = np.pi / 2
    base = g * 4.0
    g0 = starts[g]
    g1 = ends[g]
    lo = np.searchsorted(skey[g0:g1], base + max(aq - half, 0.0), side="left") + g0
    hi = np.searchsorted(skey[g0:g1], base + min(aq + half, np.pi), side="right") + g0
    c_in = cs[hi] - cs[lo]
    s_in = sn[hi] - sn[lo]
    c_all = cs[g1] - cs[g0]
    s_all = sn[g1] - sn[g0]
    return ca * (2 * c_in - c_all) + sa * (2 * s_in - s_all)


@numba.njit(cache=True)
def _prefix_own(skey, cs, sn, starts, ends, alpha, inv):
    """(N,) sum over the cells j of i's own domain (i included) of |u_i . u_j|, 2D prefix sums."""
    out = np.empty(inv.shape[0])
    for c in range(inv.shape[0]):
        aq = alpha[c]
        out[c] = _prefix_sum(skey, cs, sn, starts, ends, aq, np.cos(aq), np.sin(aq), inv[c])
    return out


@numba.njit(cache=True)
def _prefix_nearest(skey, cs, sn, starts, ends, alpha, order, inv, indptr, nbr, sizes):
    """(N,) b(i): the smallest mean distance 1 - |u_i . u_j| from cell i to the cells of a domain
    adjacent to i's (CSR ``indptr``, ``nbr``), 2D prefix sums; inf where i's domain has no
    neighbour. The (cell, adjacent domain) pairs are streamed, never stored: O(N + E) memory.

    The cells of a domain are visited in increasing alpha, so the ends of each adjacent
    domain's half-circle range only move forward: one pointer pair per (domain, adjacent
    domain) replaces a binary search per pair, and finds the same indices.
    """
    n = inv.shape[0]
    half = np.pi / 2
    b = np.full(n, np.inf)
    lo = np.empty(nbr.shape[0], dtype=np.int64)
    hi = np.empty(nbr.shape[0], dtype=np.int64)
    for m in range(nbr.shape[0]):
        lo[m] = starts[nbr[m]]
        hi[m] = starts[nbr[m]]
    for t in range(n):
        c = order[t]
        d = inv[c]
        aq = alpha[c]
        ca = np.cos(aq)
        sa = np.sin(aq)
        t_lo = max(aq - half, 0.0)
        t_hi = min(aq + half, np.pi)
        for m in range(indptr[d], indptr[d + 1]):
            g = nbr[m]
            base = g * 4.0
            g0 = starts[g]
            g1 = ends[g]
            # first index with skey >= target (searchsorted left), then > target (right)
            x_lo = base + t_lo
            p = lo[m]
            while p < g1 and skey[p] < x_lo:
                p += 1
            lo[m] = p
            x_hi = base + t_hi
            q = max(hi[m], p)
            while q < g1 and skey[q] <= x_hi:
                q += 1
            hi[m] = q
            c_in = cs[q] - cs[p]
            s_in = sn[q] - sn[p]
            c_all = cs[g1] - cs[g0]
            s_all = sn[g1] - sn[g0]
            mean_d = 1.0 - (ca * (2 * c_in - c_all) + sa * (2 * s_in - s_all)) / sizes[g]
            if m == indptr[d] or mean_d < b[c] or mean_d != mean_d:  # NaN wins, as np.minimum
                b[c] = mean_d
    return b


@numba.njit(cache=True)
def _direct_sum(u, order, offsets, c, g):
    """Direct sum_{j in group g} |u_c . u_j|; any dimension, O(N_g)."""
    dim = u.shape[1]
    total = 0.0
    for m in range(offsets[g], offsets[g + 1]):
        j = order[m]
        dot = 0.0
        for a in range(dim):
            dot += u[c, a] * u[j, a]
        total += abs(dot)
    return total


@numba.njit(cache=True)
def _direct_own(u, order, offsets, inv):
    """(N,) sum over the cells j of i's own domain (i included) of |u_i . u_j|, direct sums."""
    out = np.empty(inv.shape[0])
    for c in range(inv.shape[0]):
        out[c] = _direct_sum(u, order, offsets, c, inv[c])
    return out


@numba.njit(cache=True)
def _direct_nearest(u, order, offsets, inv, indptr, nbr, sizes):
    """b(i) as in :func:`_prefix_nearest`, by direct sums over the adjacent domains' cells."""
    n = inv.shape[0]
    b = np.full(n, np.inf)
    for c in range(n):
        d = inv[c]
        for m in range(indptr[d], indptr[d + 1]):
            g = nbr[m]
            mean_d = 1.0 - _direct_sum(u, order, offsets, c, g) / sizes[g]
            if m == indptr[d] or mean_d < b[c] or mean_d != mean_d:  # NaN wins, as np.minimum
                b[c] = mean_d
    return b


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

    Cost: O(N log N + Q) time in 2D for Q = sum over cells of the number of domains
    adjacent to the cell's domain (the direct method: the sum of the sizes of those
    domains), and O(N + E) memory whatever Q: the (cell, domain) pairs are not stored.
    """
    if isinstance(u, Colony):
        u = u.u
    u = np.ascontiguousarray(u, dtype=np.float64)
    if u.ndim != 2 or u.shape[1] not in (2, 3):
        raise InputError(f"u: expected an (N, 2) or (N, 3) array of axes, got shape {u.shape}")
    n = len(u)
    uniq, inv = domain_labels(labels, n)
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
    cell_deg = np.diff(indptr)[inv]
    # b(i) takes the minimum over the (cell, adjacent domain) pairs inside the kernel, so their
    # number (millions near percolation, where one domain touches thousands) costs no memory
    if use_prefix:
        skey, cs, sn, starts, ends, alpha, order = _alpha_prefix_sums(u, inv, k)
        own_sums = _prefix_own(skey, cs, sn, starts, ends, alpha, inv)
        b = _prefix_nearest(skey, cs, sn, starts, ends, alpha, order, inv, indptr, nbr, sizes)
    else:
        order, offsets = _grouping(inv, k)
        own_sums = _direct_own(u, order, offsets, inv)
        b = _direct_nearest(u, order, offsets, inv, indptr, nbr, sizes)

    own = own_sums - np.einsum("ij,ij->i", u, u)            # remove the self term |u_i.u_i| = 1
    n_own = sizes[inv]
    with np.errstate(invalid="ignore", divide="ignore"):
        a = 1.0 - own / (n_own - 1)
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
