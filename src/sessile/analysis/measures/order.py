"""Orientational order: nematic order S (eq 4.10), its domain-weighted mean S_sigma
(eq 4.11) and the radial nematic order S_r(r) (eq 5.2).

Axes are unit vectors u, (N, dim) with dim 2 or 3; a rod's axis has no sign, so
every quantity here is invariant under u -> -u.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...colony import Colony
from ...errors import InputError
from .domains import domain_labels
from ..geometry import RadialProfile, centre_of_mass, checked_colony, radial_profile

__all__ = ["nematic_order", "DomainOrder", "domain_nematic_order", "radial_nematic_order", "ISOTROPIC_RADIAL_ORDER"]

#: <|u . rhat|> for isotropic 2D orientations: 2/pi.
ISOTROPIC_RADIAL_ORDER = 2.0 / np.pi


def _axes(u) -> np.ndarray:
    if isinstance(u, Colony):
        u = u.u
    arr = np.asarray(u, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise InputError(f"u: expected an (N, 2) or (N, 3) array of unit axes, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
        raise InputError(f"u: non-finite axis at index {bad}: {arr[bad].tolist()}")
    norm = np.linalg.norm(arr, axis=1)
    if np.any(norm == 0):
        raise InputError(f"u: zero axis vector at index {int(np.flatnonzero(norm == 0)[0])}")
    return arr / norm[:, None]


def _order_from_moments(m: np.ndarray, dim: int) -> np.ndarray:
    """Largest eigenvalue of Q = (dim <uu> - I)/(dim - 1) for stacked second moments m (K, dim, dim)."""
    if dim == 2:
        # 2D: lambda_max = |<exp(2 i theta)>| = sqrt(<cos 2theta>^2 + <sin 2theta>^2)
        c2 = m[:, 0, 0] - m[:, 1, 1]
        s2 = 2.0 * m[:, 0, 1]
        return np.hypot(c2, s2)
    q = (dim * m - np.eye(dim)[None]) / (dim - 1)
    return np.linalg.eigvalsh(q)[:, -1]


def nematic_order(u) -> float:
    """Scalar nematic order S of a set of rods (eq 4.10): the largest eigenvalue of
    Q = (dim <u u> - I)/(dim - 1).

    In 2D S = |<exp(2 i theta)>|. S = 1 for a perfectly aligned set (and for one
    rod), S -> 0 for isotropic orientations (as 1/sqrt(N)); S is in [0, 1] in
    2D and 3D. ``u`` is (N, dim) or a Colony.
    """
    arr = _axes(u)
    if len(arr) == 0:
        raise InputError("u: the nematic order of an empty set is undefined")
    m = (arr.T @ arr)[None] / len(arr)
    return float(_order_from_moments(m, arr.shape[1])[0])


@dataclass(frozen=True)
class DomainOrder:
    """Nematic order of each domain.

    labels, sizes : (K,) domain labels and N_sigma; order : (K,) S of each domain;
    weighted : S_sigma = sum N_sigma S / sum N_sigma (eq 4.11).
    """

    labels: np.ndarray
    sizes: np.ndarray
    order: np.ndarray
    weighted: float


def domain_nematic_order(u, labels) -> DomainOrder:
    """S of every domain (eq 4.10) and the number-weighted mean S_sigma (eq 4.11).

    ``u`` (N, dim) axes or a Colony, ``labels`` (N,) integer domain labels. A one-cell
    domain has S = 1. Cost O(N): second moments summed per domain with bincount.
    """
    arr = _axes(u)
    uniq, inv = domain_labels(labels, len(arr))
    k = len(uniq)
    if k == 0:
        raise InputError("labels: empty partition")
    dim = arr.shape[1]
    sizes = np.bincount(inv, minlength=k)
    m = np.empty((k, dim, dim))
    for a in range(dim):
        for b in range(a, dim):
            m[:, a, b] = m[:, b, a] = np.bincount(inv, weights=arr[:, a] * arr[:, b], minlength=k) / sizes
    order = np.clip(_order_from_moments(m, dim), None, 1.0)
    return DomainOrder(uniq, sizes, order, float((sizes * order).sum() / sizes.sum()))


def radial_nematic_order(colony: Colony, bins=None, *, centre=None) -> RadialProfile:
    """Radial nematic order S_r(r) = <|u_i . rhat_ic|> in shells about the colony centre (eq 5.2).

    Parameters
    ----------
    colony : Colony (2D; a 3D colony uses its xy projection, with u projected and renormalised).
    bins : int or sequence of shell edges [d]; default shells of width 2 d from the
        centre out to the farthest cell.
    centre : optional (2,) centre [d]; default the area-weighted centre of mass.

    Isotropic orientations give 2/pi; rods tangent to the edge give 0, radial rods 1.
    A cell exactly at the centre (r = 0) has no radial direction and is skipped.
    """
    x, u = _planar(colony)
    c = centre_of_mass(colony) if centre is None else np.asarray(centre, dtype=np.float64)[:2]
    rel = x - c
    r = np.hypot(rel[:, 0], rel[:, 1])
    keep = r > 0
    proj = np.abs(np.einsum("ij,ij->i", u[keep], rel[keep]) / r[keep])
    return radial_profile(r[keep], proj, bins, default_width=2.0, name="bins")


def _planar(colony: Colony) -> tuple[np.ndarray, np.ndarray]:
    colony = checked_colony(colony)
    x = colony.x[:, :2]
    u = colony.u[:, :2]
    if colony.dim == 3:
        norm = np.linalg.norm(u, axis=1)
        u = np.where(norm[:, None] > 0, u / np.where(norm > 0, norm, 1.0)[:, None], 0.0)
    return x, u
