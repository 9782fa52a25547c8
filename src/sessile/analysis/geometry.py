"""Geometry shared by the analysis, and its input checks (one place for each).

- input checks: :func:`checked_colony` (the one colony validator), :func:`checked_network`,
  :func:`checked_edges`, :func:`points_2d` (centres of a Colony or an (N, 2) array),
  :func:`checked_margin` (a bulk margin or its default);
- cells: :func:`cell_area` (spherocylinder area [d^2]), :func:`centre_of_mass` [d];
- circles: :func:`smallest_enclosing_circle` (Welzl), and the per-domain version
  :func:`grouped_min_discs` used by :func:`sessile.analysis.measures.domains.enclosing_radius`;
- the bulk: :func:`default_margin`, :func:`bulk_mask` (centres more than a margin inside
  the smallest enclosing circle of all centres);
- radial profiles: :class:`RadialProfile`, :func:`radial_profile` (shell means), and the shell
  edges of a ``bins`` argument, :func:`shell_edges`.

Lengths in cell diameters d; 3D colonies in their xy projection.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from .. import jit as _jit  # noqa: F401  (before any @njit: stamps numba's cache, sessile.jit)
from ..colony import Colony
from ..config import THESIS_GROWTH
from ..errors import InputError

__all__ = [
    "checked_colony", "checked_network", "checked_edges", "cell_area", "centre_of_mass", "Circle",
    "smallest_enclosing_circle", "default_margin", "bulk_mask", "RadialProfile", "radial_profile",
    "points_2d", "grouped_min_discs", "shell_edges", "checked_margin",
]


# --------------------------------------------------------------------------- input checks
def checked_colony(colony, *, allow_empty: bool = False) -> Colony:
    """``colony`` if it is a Colony with finite x, u and length (and at least one cell unless
    ``allow_empty``), else :class:`InputError` naming the field. The one colony check of
    the analysis: contacts, measures and the pipeline all call it."""
    if not isinstance(colony, Colony):
        raise InputError(f"colony: expected a sessile Colony, got {type(colony).__name__}")
    if colony.n == 0 and not allow_empty:
        raise InputError("colony: no cells to analyse")
    try:
        colony.validate_finite()
    except ValueError as exc:
        raise InputError(str(exc)) from None
    return colony


def checked_network(network):
    """``network`` if it is a :class:`~sessile.analysis.network.contacts.ContactNetwork`, else
    :class:`InputError` naming ``network``."""
    from .network.contacts import ContactNetwork

    if not isinstance(network, ContactNetwork):
        raise InputError(f"network: expected a ContactNetwork, got {type(network).__name__}")
    return network


def checked_edges(i, j, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(E,) int64 copies of the contact edges ``i, j`` after checking shapes, dtypes and that
    every index lies in [0, n); :class:`InputError` naming ``edges`` otherwise."""
    i = np.asarray(i)
    j = np.asarray(j)
    if i.shape != j.shape or i.ndim != 1:
        raise InputError(f"edges: i and j must be 1-D arrays of equal length, got shapes {i.shape} and {j.shape}")
    if i.size and (i.dtype.kind not in "iu" or j.dtype.kind not in "iu"):
        raise InputError(f"edges: cell indices must be integers, got dtypes {i.dtype} and {j.dtype}")
    i = i.astype(np.int64)
    j = j.astype(np.int64)
    if i.size:
        lo, hi = min(i.min(), j.min()), max(i.max(), j.max())
        if lo < 0 or hi >= n:
            raise InputError(f"edges: cell index out of range [0, {n}): got {lo if lo < 0 else hi}")
    return i, j


# Relative and absolute slack of the point-in-circle test, so that points on the
# circle (up to rounding) count as inside.
_REL_EPS = 1e-12
_ABS_EPS = 1e-12


# --------------------------------------------------------------------------- enclosing circle
# Hand-written because no maintained library (numpy/scipy/networkx/igraph) offers
# the smallest enclosing circle. This is the randomised incremental algorithm of
# Welzl (1991) in the iterative form of de Berg et al., "Computational Geometry",
# §4.7 (MiniDisc / MiniDiscWithPoint / MiniDiscWith2Points), expected O(n) for a
# random order. Degenerate triples (collinear or duplicate points) fall back to
# the circle on their farthest pair, which is then the exact answer.

@numba.njit(cache=True, inline="always")
def _inside(cx, cy, r, px, py):
    dx = px - cx
    dy = py - cy
    return math.sqrt(dx * dx + dy * dy) <= r * (1.0 + _REL_EPS) + _ABS_EPS


@numba.njit(cache=True, inline="always")
def _diametral(ax, ay, bx, by):
    cx = 0.5 * (ax + bx)
    cy = 0.5 * (ay + by)
    r = max(math.hypot(ax - cx, ay - cy), math.hypot(bx - cx, by - cy))
    return cx, cy, r


@numba.njit(cache=True)
def _circumcircle(ax, ay, bx, by, px, py):
    """Circle through three points; the farthest-pair circle when they are (nearly) collinear."""
    # Work relative to a for accuracy.
    bx -= ax
    by -= ay
    px -= ax
    py -= ay
    det = 2.0 * (bx * py - by * px)
    scale = (bx * bx + by * by) * (px * px + py * py)
    if det * det <= 1e-24 * scale or det == 0.0:
        d_ab = bx * bx + by * by
        d_ap = px * px + py * py
        d_bp = (bx - px) ** 2 + (by - py) ** 2
        if d_ab >= d_ap and d_ab >= d_bp:
            cx, cy, r = _diametral(0.0, 0.0, bx, by)
        elif d_ap >= d_bp:
            cx, cy, r = _diametral(0.0, 0.0, px, py)
        else:
            cx, cy, r = _diametral(bx, by, px, py)
        return cx + ax, cy + ay, r
    b2 = bx * bx + by * by
    p2 = px * px + py * py
    cx = (py * b2 - by * p2) / det
    cy = (bx * p2 - px * b2) / det
    r = max(math.hypot(cx, cy), math.hypot(cx - bx, cy - by), math.hypot(cx - px, cy - py))
    return cx + ax, cy + ay, r


@numba.njit(cache=True)
def _min_disc(xs, ys):
    """Smallest circle enclosing the points (xs, ys), taken in the given (random) order."""
    n = xs.shape[0]
    cx, cy, r = xs[0], ys[0], 0.0
    for a in range(1, n):
        if _inside(cx, cy, r, xs[a], ys[a]):
            continue
        # a lies on the boundary of the disc of points 0..a
        cx, cy, r = _diametral(xs[0], ys[0], xs[a], ys[a])
        for b in range(1, a):
            if _inside(cx, cy, r, xs[b], ys[b]):
                continue
            # a and b lie on the boundary of the disc of points 0..b plus a
            cx, cy, r = _diametral(xs[a], ys[a], xs[b], ys[b])
            for c in range(b):
                if not _inside(cx, cy, r, xs[c], ys[c]):
                    cx, cy, r = _circumcircle(xs[a], ys[a], xs[b], ys[b], xs[c], ys[c])
    return cx, cy, r


@numba.njit(cache=True)
def grouped_min_discs(x, y, order, offsets):
    """(K, 3) smallest enclosing circle (centre x, centre y, radius) [d] of each of K groups of
    points: group g is the points ``order[offsets[g]:offsets[g + 1]]`` of the centres ``x``,
    ``y`` (N,) [d]; ``offsets`` (K+1,) int64. Welzl's algorithm in the given order."""
    k = offsets.shape[0] - 1
    out = np.empty((k, 3))
    for g in range(k):
        idx = order[offsets[g]:offsets[g + 1]]
        cx, cy, r = _min_disc(x[idx], y[idx])
        out[g, 0] = cx
        out[g, 1] = cy
        out[g, 2] = r
    return out


@dataclass(frozen=True)
class Circle:
    """A circle with centre (x, y) and radius [d]."""

    x: float
    y: float
    radius: float


def points_2d(points, name="points") -> np.ndarray:
    """Contiguous (N, 2) float64 centres [d] of a Colony (3D: its xy projection) or of an
    (N, >=2) array; :class:`InputError` naming ``name`` for another shape or a non-finite
    coordinate."""
    if isinstance(points, Colony):
        points = points.x
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] < 2:
        raise InputError(f"{name}: expected an (N, 2) array of centres, got shape {pts.shape}")
    pts = np.ascontiguousarray(pts[:, :2])
    if not np.all(np.isfinite(pts)):
        bad = int(np.flatnonzero(~np.isfinite(pts).all(axis=1))[0])
        raise InputError(f"{name}: non-finite coordinate at index {bad}: {pts[bad].tolist()}")
    return pts


def smallest_enclosing_circle(points, *, seed: int = 0) -> Circle:
    """Smallest circle containing all ``points`` (Welzl's algorithm).

    Parameters
    ----------
    points : (N, 2) array or Colony
        Positions [d]; a Colony's centres (3D colonies: their xy projection).
    seed : int
        Seed of the random insertion order (the result does not depend on it
        beyond rounding; it fixes the run time and makes runs reproducible).

    Robust to duplicate and collinear points. One point gives radius 0.
    """
    pts = points_2d(points)
    if len(pts) == 0:
        raise InputError("points: the smallest enclosing circle needs at least one point")
    perm = np.random.default_rng(seed).permutation(len(pts))
    cx, cy, r = _min_disc(np.ascontiguousarray(pts[perm, 0]), np.ascontiguousarray(pts[perm, 1]))
    return Circle(float(cx), float(cy), float(r))



# --------------------------------------------------------------------------- cells
def cell_area(length, diameter: float = 1.0) -> np.ndarray:
    """Area of a 2D spherocylinder, A = (l - d) d + pi d^2 / 4 [d^2] (l end-to-end length)."""
    length = np.asarray(length, dtype=np.float64)
    return (length - diameter) * diameter + np.pi * diameter ** 2 / 4.0


def centre_of_mass(colony: Colony) -> np.ndarray:
    """(2,) centre of mass of the colony in the plane [d], cells weighted by their area
    (2D) or volume (3D), i.e. by their mass at uniform density."""
    colony = checked_colony(colony)
    d = colony.diameter
    if colony.dim == 2:
        w = cell_area(colony.length, d)
    else:
        w = np.pi * d ** 2 / 4.0 * (colony.length - d) + np.pi * d ** 3 / 6.0
    return (w[:, None] * colony.x[:, :2]).sum(axis=0) / w.sum()


# --------------------------------------------------------------------------- radial profiles
@dataclass(frozen=True)
class RadialProfile:
    """Mean of a per-cell quantity in radial shells.

    edges : (B+1,) shell edges [d]; r : (B,) shell mid-points [d];
    value : (B,) mean over the cells in each shell (NaN where empty); count : (B,) cells per shell.
    """

    edges: np.ndarray
    r: np.ndarray
    value: np.ndarray
    count: np.ndarray


def shell_edges(bins, rmax: float, width: float, name: str) -> np.ndarray:
    """(B+1,) increasing shell edges [d] from a ``bins`` argument: None gives shells of
    ``width`` [d] from 0 out to ``rmax`` [d] (at least one shell); an int B gives B equal
    shells over [0, rmax]; an array is taken as the edges, checked (non-negative, increasing,
    finite). Bad ``bins`` raise :class:`InputError` naming ``name``."""
    if bins is None:
        rmax = max(float(rmax), width)
        edges = np.arange(0.0, rmax + width, width)
    elif np.ndim(bins) == 0:
        nb = int(bins)
        if nb < 1 or nb != bins:
            raise InputError(f"{name}: number of bins must be a positive integer, got {bins!r}")
        edges = np.linspace(0.0, max(float(rmax), 1e-12) * (1 + 1e-9), nb + 1)
    else:
        edges = np.asarray(bins, dtype=np.float64)
        if edges.ndim != 1 or len(edges) < 2 or not np.all(np.isfinite(edges)):
            raise InputError(f"{name}: expected at least two finite bin edges, got {bins!r}")
        if np.any(np.diff(edges) <= 0) or edges[0] < 0:
            raise InputError(f"{name}: bin edges must be non-negative and increasing, got {edges.tolist()}")
    return edges


def radial_profile(r, values, bins=None, *, default_width: float = 1.0, name: str = "bins") -> RadialProfile:
    """Shell means of ``values`` (N,) at distances ``r`` (N,) [d]; shells are (e_k, e_k+1]
    (the first also holds r = e_0). ``bins``: None (width ``default_width`` out to max r),
    an int, or edges."""
    r = np.asarray(r, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    edges = shell_edges(bins, r.max() if r.size else 0.0, default_width, name)
    k = np.searchsorted(edges, r, side="left") - 1
    k[r == edges[0]] = 0
    ok = (k >= 0) & (k < len(edges) - 1) & np.isfinite(values)
    nb = len(edges) - 1
    count = np.bincount(k[ok], minlength=nb)
    total = np.bincount(k[ok], weights=values[ok], minlength=nb)
    with np.errstate(invalid="ignore", divide="ignore"):
        value = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    return RadialProfile(edges, 0.5 * (edges[1:] + edges[:-1]), value, count)


# --------------------------------------------------------------------------- bulk
def default_margin(colony: Colony) -> float:
    """2 <l_split> [d]: from the colony's l_split where known, else the thesis's <l_split> = 4
    (experimental colonies; kept at the §2.3 value, not the fitted default, so that their
    bulk does not change with the model's preset)."""
    ls = colony.l_split[np.isfinite(colony.l_split)] if colony.n else np.empty(0)
    mean = float(ls.mean()) if ls.size else THESIS_GROWTH["split_mean"]
    return 2.0 * mean


def checked_margin(colony: Colony, margin) -> float:
    """The bulk margin [d]: :func:`default_margin` of ``colony`` when ``margin`` is None, else
    ``margin`` as a float; :class:`InputError` unless it is finite and >= 0."""
    if margin is None:
        return default_margin(colony)
    m = float(margin)
    if not np.isfinite(m) or m < 0:
        raise InputError(f"margin: must be a finite length >= 0 [d], got {margin!r}")
    return m


def bulk_mask(colony: Colony, margin: float | None = None) -> np.ndarray:
    """(N,) bool: cells whose centre lies more than ``margin`` [d] inside the colony edge,
    the smallest circle enclosing all centres (default margin 2 <l_split>)."""
    colony = checked_colony(colony)
    m = checked_margin(colony, margin)
    circle = smallest_enclosing_circle(colony.x[:, :2])
    dist = np.hypot(colony.x[:, 0] - circle.x, colony.x[:, 1] - circle.y)
    return circle.radius - dist > m
