"""Spatial structure: bulk selection, g(r) (eq 4.9), C2(r) (eq 4.19) and its first
zero crossing, contact statistics, radial profiles and Pearson's r (eq 4.21).

Lengths are in cell diameters d. Positions are the cell centres; the colony lies
on a substrate, so 3D colonies are measured in their xy projection (the axes keep
their three components in C2).

"Bulk" cells (MODEL-NOTES): centres more than ``margin`` inside the colony edge,
the edge being the smallest circle enclosing all centres. The default margin is
2 <l_split> (the mean of the colony's l_split, or of the default growth model,
4 d, when l_split is unknown, as for experimental colonies), i.e. 8 d.
"""
from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass

import numba
import numpy as np
from scipy.stats import pearsonr

from ...colony import Colony
from ...errors import InputError
from ..network.contacts import contact_numbers  # noqa: F401 - re-exported (its old home)
from ..geometry import (  # noqa: F401 - cell_area ... bulk_mask re-exported (their old home)
    RadialProfile, _margin, _shell_edges, bulk_mask, cell_area, centre_of_mass, checked_colony, default_margin,
    radial_profile, smallest_enclosing_circle,
)

__all__ = [
    "cell_area", "centre_of_mass", "RadialProfile", "radial_profile",
    "default_margin", "bulk_mask", "RadialDistribution", "radial_distribution",
    "PairCorrelation", "polar_pair_correlation", "first_zero_crossing",
    "contact_numbers", "ContactStatistics", "bulk_contact_statistics",
    "Histogram", "contact_angle_distribution", "Pearson", "pearson_correlation",
]

log = logging.getLogger(__name__)


# --------------------------------------------------------------------------- g(r)
@dataclass(frozen=True)
class RadialDistribution:
    """g(r) of the bulk (eq 4.9).

    edges : (B+1,) [d]; r : (B,) shell mid-points [d]; g : (B,);
    n_bulk : number of centre cells; density : N / (pi R^2) [1/d^2]; margin [d].
    """

    edges: np.ndarray
    r: np.ndarray
    g: np.ndarray
    n_bulk: int
    density: float
    margin: float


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


def _shell_pairs(colony: Colony, centres: np.ndarray, edges: np.ndarray, with_c2: bool):
    x = np.ascontiguousarray(colony.x[:, :2], dtype=np.float64)
    if x.shape[0] and edges[-1] > 0:
        span = float(np.max(np.ptp(x, axis=0)))
        if span / float(edges[-1]) > _MAX_GRID_SIDE:
            raise InputError(f"colony: spans {span:.3g} d, over {_MAX_GRID_SIDE:.3g} shells of "
                             f"{float(edges[-1]):.3g} d; check the units of the coordinates")
    u = np.ascontiguousarray(colony.u, dtype=np.float64)
    return _shell_pairs_kernel(x, u, np.ascontiguousarray(centres, dtype=np.int64),
                               np.ascontiguousarray(edges, dtype=np.float64), colony.dim, with_c2)


def _pair_edges(bins, margin: float, width: float) -> np.ndarray:
    rmax = margin if margin > 0 else 8.0
    return _shell_edges(bins, rmax, width, "bins")


def radial_distribution(colony: Colony, bins=None, margin: float | None = None) -> RadialDistribution:
    """Radial distribution function g(r) with bulk cells as centres and all cells as partners.

    g(r_k) = n_k / (N_bulk rho pi (e_k+1^2 - e_k^2)), with n_k the number of
    (bulk centre, other cell) pairs at centre distance in (e_k, e_k+1] and rho = N / (pi R^2)
    the mean number density inside the enclosing circle of radius R (this replaces
    the (N - 1) phi_0 of eq 4.9, MODEL-NOTES). Pairs are counted by a numba cell-grid
    loop (it gave the counts of ``scipy.spatial.cKDTree.count_neighbors``, tested, 10-20x
    faster). Default bins: width 0.05 d out to the
    margin (so every shell about a bulk centre lies inside the colony).
    With no bulk cell, g is NaN (and a warning is logged).
    """
    colony = checked_colony(colony)
    m = _margin(colony, margin)
    edges = _pair_edges(bins, m, 0.05)
    x = colony.x[:, :2]
    circle = smallest_enclosing_circle(x)
    density = colony.n / (np.pi * circle.radius ** 2) if circle.radius > 0 else np.inf
    bulk = circle.radius - np.hypot(x[:, 0] - circle.x, x[:, 1] - circle.y) > m
    nb = int(bulk.sum())
    if nb == 0:
        log.warning("g(r): no cell lies more than %.3g d inside the colony edge (R = %.3g d)", m, circle.radius)
        g = np.full(len(edges) - 1, np.nan)
    else:
        counts, _ = _shell_pairs(colony, np.flatnonzero(bulk), edges, False)
        shell_area = np.pi * np.diff(edges ** 2)
        g = counts.astype(np.float64) / (nb * density * shell_area)
    return RadialDistribution(edges, 0.5 * (edges[1:] + edges[:-1]), g, nb, float(density), m)


# --------------------------------------------------------------------------- C2(r)
@dataclass(frozen=True)
class PairCorrelation:
    """Equal-time polar pair correlation C2(r) (eq 4.19).

    edges : (B+1,) [d]; r : (B,) mid-points [d]; c2 : (B,) (NaN where no pair);
    count : (B,) pairs per shell; zero_crossing : first zero crossing [d] (NaN if none);
    n_bulk : centre cells; margin [d].
    """

    edges: np.ndarray
    r: np.ndarray
    c2: np.ndarray
    count: np.ndarray
    zero_crossing: float
    n_bulk: int
    margin: float


def polar_pair_correlation(colony: Colony, bins=None, margin: float | None = None) -> PairCorrelation:
    """C2(r) = < (dim (u_i . u_j)^2 - 1) / (dim - 1) > over pairs at distance r (eq 4.19).

    In 2D the summand is cos(2 (theta_i - theta_j)). Pairs have a bulk centre i and
    any partner j != i (as for g(r)); shells are (e_k, e_k+1]. Default bins: width
    0.25 d out to the margin. Also returns the first zero crossing, linearly
    interpolated between shell mid-points (:func:`first_zero_crossing`).
    """
    colony = checked_colony(colony)
    m = _margin(colony, margin)
    edges = _pair_edges(bins, m, 0.25)
    nbins = len(edges) - 1
    bulk = bulk_mask(colony, m)
    bulk_idx = np.flatnonzero(bulk)
    total = np.zeros(nbins)
    count = np.zeros(nbins, dtype=np.int64)
    if bulk_idx.size:
        count, total = _shell_pairs(colony, bulk_idx, edges, True)
    else:
        log.warning("C2(r): no cell lies more than %.3g d inside the colony edge", m)
    with np.errstate(invalid="ignore", divide="ignore"):
        c2 = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    r = 0.5 * (edges[1:] + edges[:-1])
    return PairCorrelation(edges, r, c2, count, first_zero_crossing(r, c2), int(bulk_idx.size), m)


def first_zero_crossing(r, y) -> float:
    """First r where y changes sign, linearly interpolated between samples (NaN if never).

    Non-finite samples are skipped. A sample exactly 0 is returned as is.
    """
    r = np.asarray(r, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if r.shape != y.shape or r.ndim != 1:
        raise InputError(f"first_zero_crossing: r and y must be 1-D of equal length, got {r.shape} and {y.shape}")
    ok = np.isfinite(r) & np.isfinite(y)
    r, y = r[ok], y[ok]
    if y.size == 0:
        return float("nan")
    zero = np.flatnonzero(y == 0)
    change = np.flatnonzero(np.sign(y[:-1]) * np.sign(y[1:]) < 0)
    first_zero = zero[0] if zero.size else np.inf
    first_change = change[0] if change.size else np.inf
    if first_zero == np.inf and first_change == np.inf:
        return float("nan")
    if first_zero <= first_change:
        return float(r[int(first_zero)])
    k = int(first_change)
    return float(r[k] + (r[k + 1] - r[k]) * y[k] / (y[k] - y[k + 1]))


# --------------------------------------------------------------------------- contacts
@dataclass(frozen=True)
class ContactStatistics:
    """Contacts of the bulk (thesis §5.2.1).

    bulk : (N,) bool mask; contact_number : (N_bulk,) N_c of the bulk cells;
    angle : (E_bulk,) contact angles |u_i . u_j| of the edges with at least one bulk end.
    """

    bulk: np.ndarray
    contact_number: np.ndarray
    angle: np.ndarray


def bulk_contact_statistics(colony: Colony, i, j, angle=None, margin: float | None = None) -> ContactStatistics:
    """Contact numbers and contact angles of the bulk cells, from contact edges (i, j).

    ``angle`` (E,) defaults to |u_i . u_j| computed here.
    """
    colony = checked_colony(colony)
    i = np.asarray(i, dtype=np.int64)
    j = np.asarray(j, dtype=np.int64)
    if i.shape != j.shape or i.ndim != 1:
        raise InputError(f"edges: i and j must be 1-D arrays of equal length, got {i.shape} and {j.shape}")
    if i.size and (min(i.min(), j.min()) < 0 or max(i.max(), j.max()) >= colony.n):
        raise InputError(f"edges: cell index out of range [0, {colony.n})")
    if angle is None:
        angle = np.abs(np.einsum("ij,ij->i", colony.u[i], colony.u[j]))
    angle = np.asarray(angle, dtype=np.float64)
    if angle.shape != i.shape:
        raise InputError(f"angle: expected shape {i.shape} (one per edge), got {angle.shape}")
    bulk = bulk_mask(colony, margin)
    nc = contact_numbers(colony.n, i, j)
    return ContactStatistics(bulk, nc[bulk], angle[bulk[i] | bulk[j]])


@dataclass(frozen=True)
class Histogram:
    """edges : (B+1,); density : (B,) probability density; counts : (B,)."""

    edges: np.ndarray
    density: np.ndarray
    counts: np.ndarray


def contact_angle_distribution(angle, bins=20) -> Histogram:
    """Histogram of contact angles c = |u_i . u_j| on [0, 1] (``bins``: int or edges)."""
    angle = np.asarray(angle, dtype=np.float64)
    if angle.size and (not np.all(np.isfinite(angle)) or angle.min() < 0 or angle.max() > 1 + 1e-12):
        raise InputError("angle: contact angles must be finite and lie in [0, 1]")
    counts, edges = np.histogram(np.clip(angle, 0.0, 1.0), bins=bins, range=(0.0, 1.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        density = counts / (counts.sum() * np.diff(edges))
    return Histogram(edges, density, counts)


# --------------------------------------------------------------------------- Pearson
@dataclass(frozen=True)
class Pearson:
    """Pearson's r (eq 4.21), its two-sided p-value and the number n of pairs used."""

    r: float
    pvalue: float
    n: int


def pearson_correlation(x, y) -> Pearson:
    """Pearson correlation of two feature-size series (eq 4.21, ``scipy.stats.pearsonr``).

    Pairs where either value is NaN are left out. Fewer than two pairs, or a
    constant series, give r = NaN.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 1:
        raise InputError(f"pearson_correlation: x and y must be 1-D of equal length, got {x.shape} and {y.shape}")
    ok = np.isfinite(x) & np.isfinite(y)
    n = int(ok.sum())
    if n < 2 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
        return Pearson(float("nan"), float("nan"), n)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = pearsonr(x[ok], y[ok])
    return Pearson(float(res.statistic), float(res.pvalue), n)
