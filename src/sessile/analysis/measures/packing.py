"""Local packing fraction eta from a Voronoi tessellation (thesis eq 5.1) and its radial profile.

Each cell is represented by ``points_per_cell`` (default 10) points evenly spaced
along its axis segment, from one cap centre to the other (x +- (l - d)/2 u). With the
Voronoi cells of all these points,

    eta_i = A_i / sum_k a_k^(i),   A_i = (l_i - d) d + pi d^2 / 4,

where a_k^(i) are the areas of the (clipped) Voronoi cells of cell i's points.

Boundary clipping: each Voronoi cell is intersected with the disc of radius
``clip_radius`` (default d) about its own point. Because a Voronoi cell holds the
points nearest to its generator, the union of these clipped cells is exactly the
union of the discs about all axis points, i.e. the colony outline (capsules of
radius d/2) grown by d/2, up to a scalloping below 0.01 d for 10 points per cell.
Cells in the bulk are smaller than that disc and are not changed; cells at the
edge or next to a hole end d/2 outside the cell surface.

Two exact ways to get the clipped areas (same values up to rounding, ~1e-12 d^2):

- ``method="clip"`` (default): no tessellation. A clipped cell only depends on the
  points within 2 clip_radius (a farther point's bisector lies beyond the disc), so
  each point's cell is cut out of a square of half-side 2 clip_radius by the
  bisectors of those neighbours, nearest first (half-plane clipping; a grid of
  occupied squares finds them), and intersected exactly with the disc. Points are
  independent, so they run in parallel (numba prange). A stray cell far away costs
  nothing: the grid keeps occupied squares only.
- ``method="delaunay"``: a Delaunay triangulation (``scipy.spatial.Delaunay``) of the
  points; the reference, 4-8x slower (10^6 points: about 8 s of Qhull). To make every
  Voronoi cell finite, ghost points surround every group of points: on a grid of
  squares of side clip_radius, one ghost at the centre of each square exactly three
  squares (Chebyshev distance) away from the nearest square holding a point. A ghost
  is then at least 2.5 clip_radius from every point, and ghosts farther than 2
  clip_radius from every point cannot change a clipped cell. The shell follows the
  points, so its size is bounded by the number of points (at most ~50 ghosts per
  point), whatever their spread. Before that, empty bands wider than 8 clip_radius
  in the x and y projections are narrowed (whole bands translated; points within 2
  clip_radius of each other move together, so no clipped cell changes), so a far
  stray cell costs neither memory nor Qhull's precision (docs/model.md, "Robustness").

Lengths in d, areas in d^2; 2D (3D colonies: xy projection of centres and axes).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from scipy.spatial import Delaunay

from ... import jit as _jit  # noqa: F401  (before any @njit: stamps numba's cache, sessile.jit)
from ...colony import Colony
from ...errors import InputError
from ..geometry import RadialProfile, cell_area, centre_of_mass, checked_colony, radial_profile

__all__ = ["PackingFraction", "axis_points", "packing_fraction", "radial_packing_fraction"]

#: Ghosts sit in the grid squares (side clip_radius) at this Chebyshev distance from the
#: nearest square holding a point: at least (_GHOST_SQUARES - 0.5) clip_radius from it.
_GHOST_SQUARES = 3


def axis_points(colony: Colony, points_per_cell: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Points evenly spaced on each axis segment: ((N * n, 2) positions [d], (N * n,) owner index).

    Near-spherical cells (l - d < 1e-3 d) get a segment of 1e-3 d so their points stay distinct.
    """
    n = int(points_per_cell)
    x = colony.x[:, :2]
    u = colony.u[:, :2]
    if colony.dim == 3:
        norm = np.linalg.norm(u, axis=1)
        u = np.where(norm[:, None] > 1e-12, u / np.maximum(norm, 1e-12)[:, None], np.array([1.0, 0.0]))
        half = 0.5 * np.maximum(colony.length - colony.diameter, 0.0) * norm
    else:
        half = 0.5 * np.maximum(colony.length - colony.diameter, 0.0)
    half = np.maximum(half, 0.5e-3 * colony.diameter)
    s = np.linspace(-1.0, 1.0, n) if n > 1 else np.zeros(1)
    pts = x[:, None, :] + (half[:, None] * s[None, :])[:, :, None] * u[:, None, :]
    owner = np.repeat(np.arange(colony.n, dtype=np.int64), n)
    return pts.reshape(-1, 2), owner


@numba.njit(cache=True)
def _edge_disc_area(ax, ay, bx, by, r):
    """Signed area of (disc of radius r at the origin) intersected with triangle (0, a, b)."""
    dx = bx - ax
    dy = by - ay
    qa = dx * dx + dy * dy
    qb = 2.0 * (ax * dx + ay * dy)
    qc = ax * ax + ay * ay - r * r
    ts = np.empty(4)
    ts[0] = 0.0
    m = 1
    disc = qb * qb - 4.0 * qa * qc
    if qa > 0.0 and disc > 0.0:
        sq = math.sqrt(disc)
        t1 = (-qb - sq) / (2.0 * qa)
        t2 = (-qb + sq) / (2.0 * qa)
        if 0.0 < t1 < 1.0:
            ts[m] = t1
            m += 1
        if 0.0 < t2 < 1.0:
            ts[m] = t2
            m += 1
    ts[m] = 1.0
    m += 1
    area = 0.0
    for k in range(m - 1):
        p0x = ax + ts[k] * dx
        p0y = ay + ts[k] * dy
        p1x = ax + ts[k + 1] * dx
        p1y = ay + ts[k + 1] * dy
        mx = 0.5 * (p0x + p1x)
        my = 0.5 * (p0y + p1y)
        cross = p0x * p1y - p0y * p1x
        if mx * mx + my * my <= r * r:
            area += 0.5 * cross
        else:
            area += 0.5 * r * r * math.atan2(cross, p0x * p1x + p0y * p1y)
    return area


@numba.njit(cache=True)
def _clipped_areas(points, simplices, radius, n_real):
    """Clipped Voronoi area of the first ``n_real`` points from their Delaunay triangles.

    The Voronoi cell of a point p is the union, over its Delaunay triangles (p, q, r)
    (counter-clockwise) with circumcentre o, of the quadrilaterals (p, m_pq, o, m_pr),
    m being edge midpoints; with signed areas this also holds for obtuse triangles.
    The clipped area is therefore the sum of the signed disc-triangle areas along the
    chains m_pq -> o -> m_pr (Green's theorem: splitting a boundary edge at any point of
    its line leaves the signed integral unchanged).
    """
    out = np.zeros(n_real)
    for t in range(simplices.shape[0]):
        a = simplices[t, 0]
        b = simplices[t, 1]
        c = simplices[t, 2]
        ax, ay = points[a, 0], points[a, 1]
        bx, by = points[b, 0], points[b, 1]
        cx, cy = points[c, 0], points[c, 1]
        cross = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        if cross == 0.0:
            continue
        if cross < 0.0:
            b, c = c, b
            bx, by, cx, cy = cx, cy, bx, by
            cross = -cross
        # circumcentre, relative to a
        b2 = (bx - ax) ** 2 + (by - ay) ** 2
        c2 = (cx - ax) ** 2 + (cy - ay) ** 2
        ox = ax + ((cy - ay) * b2 - (by - ay) * c2) / (2.0 * cross)
        oy = ay + ((bx - ax) * c2 - (cx - ax) * b2) / (2.0 * cross)
        for k in range(3):
            if k == 0:
                p, q, r = a, b, c
            elif k == 1:
                p, q, r = b, c, a
            else:
                p, q, r = c, a, b
            if p >= n_real:
                continue
            px, py = points[p, 0], points[p, 1]
            mqx = 0.5 * (points[q, 0] - px)
            mqy = 0.5 * (points[q, 1] - py)
            mrx = 0.5 * (points[r, 0] - px)
            mry = 0.5 * (points[r, 1] - py)
            out[p] += _edge_disc_area(mqx, mqy, ox - px, oy - py, radius)
            out[p] += _edge_disc_area(ox - px, oy - py, mrx, mry, radius)
    return out


@numba.njit(cache=True)
def _clip_halfplane(px, py, n, dx, dy, c, qx, qy):
    """Clip the convex polygon (px, py)[:n] (counter-clockwise) to the half-plane
    {z : z . (dx, dy) <= c} (Sutherland-Hodgman); the result goes to (qx, qy), its size is returned."""
    m = 0
    if n == 0:
        return 0
    sx = px[n - 1]
    sy = py[n - 1]
    fs = sx * dx + sy * dy - c
    for k in range(n):
        ex = px[k]
        ey = py[k]
        fe = ex * dx + ey * dy - c
        if fe <= 0.0:
            if fs > 0.0:
                t = fs / (fs - fe)
                qx[m] = sx + t * (ex - sx)
                qy[m] = sy + t * (ey - sy)
                m += 1
            qx[m] = ex
            qy[m] = ey
            m += 1
        elif fs <= 0.0:
            t = fs / (fs - fe)
            qx[m] = sx + t * (ex - sx)
            qy[m] = sy + t * (ey - sy)
            m += 1
        sx = ex
        sy = ey
        fs = fe
    return m


@numba.njit(cache=True)
def _cell_area(points, members, keys, cell, nx, ny, s, radius, cdx, cdy, cd2, px, py, qx, qy):
    """(clipped Voronoi area of point members[s] divided by its multiplicity, candidates found).

    The cell starts as the square of half-side 2 radius about the point (it holds the disc
    with room to spare) and is cut by the bisector of every other point within 2 radius,
    nearest first (in four distance bands), skipping bisectors that lie beyond the disc or
    beyond the cell's farthest vertex (they cut nothing inside the disc); the area is then
    that of (convex polygon) intersected with (disc), exactly, from the signed disc-triangle
    areas of its edges. Returns (-1, m) when the scratch arrays (capacity cdx.shape[0]) are
    too small, so the caller can grow them.
    """
    i = members[s]
    cx = cell[i] // ny
    cy = cell[i] % ny
    xi = points[i, 0]
    yi = points[i, 1]
    lo_y = max(cy - 2, 0)
    hi_y = min(cy + 2, ny - 1)
    reach2 = 4.0 * radius * radius
    m = 0
    dup = 1
    for gx in range(max(cx - 2, 0), min(cx + 3, nx)):
        lo = np.searchsorted(keys, gx * ny + lo_y)
        hi = np.searchsorted(keys, gx * ny + hi_y, side="right")
        for t in range(lo, hi):
            j = members[t]
            dx = points[j, 0] - xi
            dy = points[j, 1] - yi
            d2 = dx * dx + dy * dy
            if d2 >= reach2:
                continue
            if d2 == 0.0:
                if j != i:
                    dup += 1
                continue
            if m == cdx.shape[0]:
                return -1.0, m
            cdx[m] = dx
            cdy[m] = dy
            cd2[m] = d2
            m += 1
    b = 2.0 * radius  # the starting square, counter-clockwise
    px[0], py[0] = b, -b
    px[1], py[1] = b, b
    px[2], py[2] = -b, b
    px[3], py[3] = -b, -b
    nv = 4
    r2 = radius * radius
    lim = 8.0 * r2  # farthest vertex^2 of the starting square; a bisector at (d/2)^2 >= min(this, r^2) cuts nothing
    prev = 0.0
    for level in range(4):
        upto = (0.0625, 0.25, 1.0, 4.0)[level] * r2
        for k in range(m):
            d2 = cd2[k]
            if d2 < prev or d2 >= upto:
                continue
            if 0.25 * d2 >= min(lim, r2):
                continue
            nv = _clip_halfplane(px, py, nv, cdx[k], cdy[k], 0.5 * d2, qx, qy)
            px, qx = qx, px
            py, qy = qy, py
            lim = 0.0
            for v in range(nv):
                rv = px[v] * px[v] + py[v] * py[v]
                if rv > lim:
                    lim = rv
        prev = upto
    area = 0.0
    for v in range(nv):
        w = v + 1 if v + 1 < nv else 0
        area += _edge_disc_area(px[v], py[v], px[w], py[w], radius)
    return area / dup, m


@numba.njit(cache=True, parallel=True)
def _direct_areas(points, radius, chunks):
    """(P,) clipped Voronoi area of each point [d^2], by half-plane clipping (no tessellation).

    A uniform grid of squares of side ``radius`` (occupied squares only, as sorted keys: memory
    O(P) however far apart the points are) finds each point's neighbours within 2 radius;
    ``chunks`` blocks of points in grid order run in parallel (numba prange), each with its own
    scratch arrays. Coincident points share their cell's area equally.
    """
    n = points.shape[0]
    out = np.zeros(n)
    if n == 0:
        return out
    h = radius
    x0 = points[:, 0].min()
    y0 = points[:, 1].min()
    nx = int((points[:, 0].max() - x0) / h) + 1
    ny = int((points[:, 1].max() - y0) / h) + 1
    cell = np.empty(n, dtype=np.int64)
    for a in range(n):
        cx = min(int((points[a, 0] - x0) / h), nx - 1)
        cy = min(int((points[a, 1] - y0) / h), ny - 1)
        cell[a] = cx * ny + cy
    members = np.argsort(cell, kind="mergesort")
    keys = cell[members]
    chunks = max(1, min(n, chunks))
    for c in numba.prange(chunks):
        # scratch: candidates (cap), polygons (at most 4 + cap vertices after cap cuts)
        cap = 64
        cdx, cdy, cd2 = np.empty(cap), np.empty(cap), np.empty(cap)
        px, py, qx, qy = np.empty(cap + 5), np.empty(cap + 5), np.empty(cap + 5), np.empty(cap + 5)
        for s in range(c * n // chunks, (c + 1) * n // chunks):
            while True:
                area, m = _cell_area(points, members, keys, cell, nx, ny, s, radius, cdx, cdy, cd2, px, py, qx, qy)
                if area >= 0.0:
                    break
                cap *= 2
                cdx, cdy, cd2 = np.empty(cap), np.empty(cap), np.empty(cap)
                px, py, qx, qy = np.empty(cap + 5), np.empty(cap + 5), np.empty(cap + 5), np.empty(cap + 5)
            out[members[s]] = area
    return out


#: Gaps in the projections of the points wider than this many clip radii are narrowed to it.
_GAP_SQUARES = 8


def _close_gaps(points: np.ndarray, radius: float) -> np.ndarray:
    """The points with every empty band wider than ``_GAP_SQUARES`` squares (side ``radius``)
    of their x and of their y projection narrowed to that width, by translating whole bands.

    Points within 2 radius of each other lie in the same bands, so they move together and
    their clipped Voronoi cells are unchanged; points of different bands stay at least
    (_GAP_SQUARES - 1) radius apart, beyond any clipped cell and ghost. The result spans at
    most ~9 radius per point, so a stray cell 10^5 d away (or a colony in the wrong unit)
    neither costs ghosts nor Qhull's precision (it would, relative to the largest coordinate).
    """
    out = np.array(points, dtype=np.float64, copy=True)
    for axis in range(2):
        v = out[:, axis]
        square = np.floor((v - v.min()) / radius).astype(np.int64)
        occupied = np.unique(square)
        excess = np.maximum(np.diff(occupied) - _GAP_SQUARES, 0)
        if not excess.any():
            continue
        shift = np.concatenate([[0], np.cumsum(excess)])[np.searchsorted(occupied, square)]
        out[:, axis] = v - shift * radius
    return out


def _ghost_shell(points: np.ndarray, radius: float) -> np.ndarray:
    """(G, 2) ghost points around ``points`` (see the module notes): the centres of the grid
    squares of side ``radius`` at Chebyshev distance exactly ``_GHOST_SQUARES`` from the
    nearest square holding a point. G is O(P) whatever the spread of the points."""
    margin = _GHOST_SQUARES + 1
    origin = points.min(axis=0)
    with np.errstate(all="ignore"):
        span = (points.max(axis=0) - origin) / radius
    if not np.all(np.isfinite(span)) or float(np.prod(span + 2 * margin + 1)) > 2.0**62:
        raise InputError(f"packing fraction: points spread over {float(np.max(span)) * radius:.3g} d, too wide "
                         f"for clip_radius = {radius:g} d (the ghost grid would overflow)")
    ij = np.floor((points - origin) / radius).astype(np.int64) + margin
    width = int(ij[:, 1].max()) + margin + 1
    keys = np.unique(ij[:, 0] * width + ij[:, 1])
    steps = (np.array([-1, 0, 1], dtype=np.int64), np.array([-width, 0, width], dtype=np.int64))

    def dilate(k):  # by one square in each of the 8 directions
        for step in steps:
            k = np.unique((k[:, None] + step[None, :]).ravel())
        return k

    inner = keys
    for _ in range(_GHOST_SQUARES - 1):
        inner = dilate(inner)
    shell = np.setdiff1d(dilate(inner), inner, assume_unique=True)
    i, j = np.divmod(shell, width)
    return origin + (np.column_stack([i, j]).astype(np.float64) - margin + 0.5) * radius


def _delaunay_areas(points: np.ndarray, radius: float) -> np.ndarray:
    """(P,) clipped Voronoi areas from a Delaunay triangulation of the points and a ghost shell
    (``scipy.spatial.Delaunay``, Qhull): the reference for :func:`_direct_areas` (``method=
    "delaunay"``), 4-8x slower (10^6 points: 8 s of Qhull). Coincident points share their
    cell's area equally."""
    uniq, inverse, counts = np.unique(points, axis=0, return_inverse=True, return_counts=True)
    if len(uniq) < len(points):
        return (_delaunay_areas(uniq, radius) / counts)[inverse.reshape(-1)]
    points = _close_gaps(points, radius)
    points = points - np.median(points, axis=0)
    ghosts = _ghost_shell(points, radius)
    tri = Delaunay(np.vstack([points, ghosts]))
    return _clipped_areas(tri.points, tri.simplices.astype(np.int64), float(radius), len(points))


#: Most grid squares per axis of the direct method (keys nx * ny must fit in int64).
_MAX_GRID_SIDE = 2 ** 30

#: Ways to compute the clipped Voronoi areas (``packing_fraction(method=...)``).
METHODS = ("clip", "delaunay")


def _clipped_voronoi_areas(points: np.ndarray, radius: float, method: str = "clip") -> np.ndarray:
    """(P,) area [d^2] of each point's Voronoi cell clipped to the disc of ``radius`` about it.

    ``method="clip"`` (default): each cell by half-plane clipping against its neighbours
    within 2 radius (:func:`_direct_areas`, numba, parallel); ``"delaunay"``: from a Qhull
    triangulation (:func:`_delaunay_areas`). Both are exact up to rounding and agree to
    ~1e-12 d^2 (tests/test_packing.py). Coincident points share their cell's area equally.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    if method == "delaunay":
        return _delaunay_areas(points, radius)
    if method != "clip":
        raise InputError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    if len(points) == 0:
        return np.zeros(0)
    with np.errstate(all="ignore"):
        span = float(np.max(np.ptp(points, axis=0))) / radius
    if not np.isfinite(span) or span > _MAX_GRID_SIDE:
        raise InputError(f"packing fraction: points spread over {span * radius:.3g} d, too wide for "
                         f"clip_radius = {radius:g} d (over {_MAX_GRID_SIDE:.3g} grid squares)")
    return _direct_areas(points, float(radius), 64 * numba.get_num_threads())


@dataclass(frozen=True)
class PackingFraction:
    """Local packing fraction (eq 5.1).

    eta : (N,) A_i / sum of the clipped Voronoi areas of the cell's points;
    cell_area : (N,) A_i [d^2]; voronoi_area : (N,) the denominator [d^2].
    """

    eta: np.ndarray
    cell_area: np.ndarray
    voronoi_area: np.ndarray


def packing_fraction(colony: Colony, *, points_per_cell: int = 10, clip_radius: float | None = None,
                     method: str = "clip") -> PackingFraction:
    """Local packing fraction eta_i of every cell (eq 5.1), boundary clipped as in the module notes.

    ``clip_radius`` [d] defaults to the cell diameter (outline grown by d/2). ``method``:
    ``"clip"`` (default; half-plane clipping, about 2 s for 10^5 cells on 2 cores) or
    ``"delaunay"`` (Qhull tessellation of the N * points_per_cell points, the slower
    reference); both give the same areas up to rounding.
    """
    colony = checked_colony(colony)
    if int(points_per_cell) != points_per_cell or points_per_cell < 1:
        raise InputError(f"points_per_cell: must be a positive integer, got {points_per_cell!r}")
    radius = colony.diameter if clip_radius is None else float(clip_radius)
    if not np.isfinite(radius) or radius <= 0:
        raise InputError(f"clip_radius: must be a positive length [d], got {clip_radius!r}")
    pts, owner = axis_points(colony, int(points_per_cell))
    areas = _clipped_voronoi_areas(pts, radius, method)
    vor_area = np.bincount(owner, weights=areas, minlength=colony.n)
    a = cell_area(colony.length, colony.diameter)
    return PackingFraction(a / vor_area, a, vor_area)


def radial_packing_fraction(colony: Colony, bins=None, *, eta=None, centre=None, **kwargs) -> RadialProfile:
    """eta(r): mean local packing fraction in radial shells about the centre of mass.

    ``bins`` int or edges [d] (default width 2 d); ``eta`` (N,) reuses a computed
    :func:`packing_fraction`; other keywords go to :func:`packing_fraction`.
    """
    colony = checked_colony(colony)
    if eta is None:
        eta = packing_fraction(colony, **kwargs).eta
    eta = np.asarray(eta, dtype=np.float64)
    if eta.shape != (colony.n,):
        raise InputError(f"eta: expected shape ({colony.n},), got {eta.shape}")
    c = centre_of_mass(colony) if centre is None else np.asarray(centre, dtype=np.float64)[:2]
    r = np.hypot(colony.x[:, 0] - c[0], colony.x[:, 1] - c[1])
    return radial_profile(r, eta, bins, default_width=2.0)
