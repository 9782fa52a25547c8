"""Contact structure of the bulk: contact numbers and contact-angle statistics (thesis §5.2.1).

g(r) lives in :mod:`.density`, C2(r) and Pearson's r in :mod:`.correlation`, the bulk
and cell geometry in :mod:`sessile.analysis.geometry`.

Lengths are in cell diameters d. Positions are the cell centres; the colony lies
on a substrate, so 3D colonies are measured in their xy projection (the axes keep
their three components in C2).

"Bulk" cells (MODEL-NOTES): centres more than ``margin`` inside the colony edge,
the edge being the smallest circle enclosing all centres. The default margin is
2 <l_split> (the mean of the colony's l_split, or of the default growth model,
4 d, when l_split is unknown, as for experimental colonies), i.e. 8 d.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...colony import Colony
from ...errors import InputError
from ..geometry import bulk_mask, checked_colony
from ..network.contacts import contact_numbers

__all__ = ["ContactStatistics", "bulk_contact_statistics", "Histogram", "contact_angle_distribution"]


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
