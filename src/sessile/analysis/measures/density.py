"""Density measures: the radial distribution function g(r) (eq 4.9) and the packing
fraction eta (eqs 4.10-4.11, :mod:`.packing`).

Lengths are in cell diameters d; 3D colonies are measured in their xy projection.
"Bulk" cells are those more than ``margin`` inside the smallest circle enclosing all
centres (MODEL-NOTES; default margin 2 <l_split>).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ...colony import Colony
from ..geometry import checked_margin, checked_colony, smallest_enclosing_circle
from ._pairs import pair_edges, shell_pairs
# eta belongs to this family; packing.py holds its kernels
from .packing import PackingFraction, axis_points, packing_fraction, radial_packing_fraction

__all__ = ["RadialDistribution", "radial_distribution",
           "PackingFraction", "axis_points", "packing_fraction", "radial_packing_fraction"]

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
    m = checked_margin(colony, margin)
    edges = pair_edges(bins, m, 0.05)
    x = colony.x[:, :2]
    circle = smallest_enclosing_circle(x)
    density = colony.n / (np.pi * circle.radius ** 2) if circle.radius > 0 else np.inf
    bulk = circle.radius - np.hypot(x[:, 0] - circle.x, x[:, 1] - circle.y) > m
    nb = int(bulk.sum())
    if nb == 0:
        # once: the note is about the input, and a command may measure several colonies like it
        log.warning("g(r): no cell lies more than %.3g d inside the colony edge (R = %.3g d)", m, circle.radius,
                    extra={"once": True})
        g = np.full(len(edges) - 1, np.nan)
    else:
        counts, _ = shell_pairs(colony, np.flatnonzero(bulk), edges, False)
        shell_area = np.pi * np.diff(edges ** 2)
        g = counts.astype(np.float64) / (nb * density * shell_area)
    return RadialDistribution(edges, 0.5 * (edges[1:] + edges[:-1]), g, nb, float(density), m)
