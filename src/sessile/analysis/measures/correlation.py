"""Correlation measures: the polar pair correlation C2(r) (eq 4.19) and its first zero
crossing, and Pearson's r between feature-size series (eq 4.21).

Lengths are in cell diameters d; 3D colonies are measured in their xy projection, their
axes keep all three components in C2.
"""
from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.stats import pearsonr

from ...colony import Colony
from ...errors import InputError
from ..geometry import checked_margin, bulk_mask, checked_colony
from ._pairs import pair_edges, shell_pairs

__all__ = ["PairCorrelation", "polar_pair_correlation", "first_zero_crossing", "Pearson", "pearson_correlation"]

log = logging.getLogger(__name__)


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
    m = checked_margin(colony, margin)
    edges = pair_edges(bins, m, 0.25)
    nbins = len(edges) - 1
    bulk = bulk_mask(colony, m)
    bulk_idx = np.flatnonzero(bulk)
    total = np.zeros(nbins)
    count = np.zeros(nbins, dtype=np.int64)
    if bulk_idx.size:
        count, total = shell_pairs(colony, bulk_idx, edges, True)
    else:
        log.warning("C2(r): no cell lies more than %.3g d inside the colony edge", m, extra={"once": True})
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
