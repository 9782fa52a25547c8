"""Synthetic colonies for tests and benchmarks.

Two generators, both returning a :class:`~sessile.colony.Colony` in reduced units
(lengths in cell diameters d):

- :func:`planted_domains`: a square grid of square patches; each patch is filled with
  aligned rods packed side by side in staggered rows, so its cells touch their
  neighbours (axis distance 1 d). Every patch has one orientation, chosen so that any two
  patches that share an edge or a corner differ by at least 45 degrees. The patch index of
  each cell is the planted domain label. Rods lie wholly inside their patch (rods at a
  patch edge are shortened to fit), so patches touch but do not overlap.
- :func:`random_rods`: rods with uniformly random centres, orientations and lengths in a
  box; dense, overlapping, no structure. Meant for checking geometry against brute force.
"""
from __future__ import annotations

import math

import numpy as np

from ..colony import Colony

__all__ = ["planted_domains", "random_rods", "patches_for_cells"]

#: Orientation offsets [rad] by patch parity: neighbours along x differ by 45 deg, along y
#: by 90 deg, along either diagonal by 45 deg (mod 180 deg).
_PARITY_ANGLES = np.array([0.0, 0.25, 0.5, 0.75]) * math.pi


def _row_interval(origin, u, lo, hi):
    """Parameter interval [t0, t1] of the line ``origin + t u`` inside the box [lo, hi]^2
    (slab method); t0 > t1 when the line misses the box."""
    t0, t1 = -np.inf, np.inf
    for k in range(2):
        if abs(u[k]) < 1e-12:
            if not lo[k] <= origin[k] <= hi[k]:
                return 1.0, 0.0
            continue
        a, b = (lo[k] - origin[k]) / u[k], (hi[k] - origin[k]) / u[k]
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    return t0, t1


def _fill_patch(rng, corner, size, theta, length, gap, margin):
    """Centres, axes and lengths of aligned rods filling one square patch.

    Rows run along u = (cos theta, sin theta), spaced 1 d apart across. In each row the
    rods' axis segments are laid end to end from the patch edge (cap tips ``gap`` [d]
    apart), and the last rod is shortened to end at the edge, so every rod's caps stay
    ``margin`` inside the patch while the patch is covered up to its edge. Alternate rows
    start with a shorter rod (staggered bricks). Rods shorter than 1.2 d are dropped.
    """
    u = np.array([math.cos(theta), math.sin(theta)])
    w = np.array([-u[1], u[0]])
    corner = np.asarray(corner, dtype=float)
    centre = corner + size / 2
    lo, hi = corner + margin + 0.5, corner + size - margin - 0.5
    xs, ls = [], []
    half_diag = size * math.sqrt(2) / 2
    for row, offset in enumerate(np.arange(-half_diag, half_diag + 1e-9, 1.0)):
        origin = centre + offset * w
        t0, t1 = _row_interval(origin, u, lo, hi)
        s = t0
        first = True
        while s <= t1:
            ell = rng.uniform(*length)
            if first and row % 2:
                ell = 1.0 + 0.5 * (ell - 1.0)
            first = False
            axis = min(ell - 1.0, t1 - s)
            if axis + 1.0 >= 1.2:
                xs.append(origin + (s + axis / 2) * u)
                ls.append(axis + 1.0)
            s += axis + 1.0 + gap
    us = [u] * len(xs)
    return xs, us, ls


def planted_domains(n_side: int = 3, patch_size: float = 8.0, length=(2.0, 3.0), gap: float = 0.1,
                    angle_noise: float = 0.02, margin: float = 0.05, seed: int = 0) -> tuple[Colony, np.ndarray]:
    """A 2D colony of ``n_side`` x ``n_side`` planted orientational domains.

    Parameters
    ----------
    n_side : int
        Patches per side of the square grid.
    patch_size : float
        Side of each square patch [d].
    length : float or (float, float)
        Rod length l [d] (caps included), or a range sampled uniformly per rod.
    gap : float
        End-to-end gap between consecutive rods in a row [d].
    angle_noise : float
        Standard deviation of a Gaussian orientation jitter per rod [rad].
    margin : float
        Each rod stays this far inside its patch edge [d]; rods of adjacent patches are
        then at least ``2 margin`` apart at the surface, so patches touch (delta_t = 1.2 d
        sees them) without overlapping.
    seed : int
        Seed of :func:`numpy.random.default_rng`.

    Returns
    -------
    colony : Colony
        N cells; ids 0..N-1.
    labels : (N,) int64
        Planted patch index of each cell, 0..n_side^2 - 1.
    """
    length = (float(length), float(length)) if np.isscalar(length) else tuple(map(float, length))
    rng = np.random.default_rng(seed)
    offset = rng.uniform(0, math.pi)
    xs, us, ls, labels = [], [], [], []
    for a in range(n_side):
        for b in range(n_side):
            theta = offset + _PARITY_ANGLES[(a % 2) + 2 * (b % 2)]
            px, pu, pl = _fill_patch(rng, (a * patch_size, b * patch_size), patch_size, theta, length, gap, margin)
            xs += px
            us += pu
            ls += pl
            labels += [a * n_side + b] * len(px)
    x = np.array(xs).reshape(-1, 2)
    theta = np.arctan2(np.array(us)[:, 1], np.array(us)[:, 0]) + rng.normal(0.0, angle_noise, len(xs))
    u = np.column_stack([np.cos(theta), np.sin(theta)])
    colony = Colony(x=x, u=u, length=np.array(ls), l_split=np.full(len(xs), 2 * length[1]))
    return colony, np.array(labels, dtype=np.int64)


def patches_for_cells(n_cells: int, patch_size: float = 8.0, length=(2.0, 3.0)) -> int:
    """``n_side`` for which :func:`planted_domains` gives roughly ``n_cells`` cells."""
    mean_length = float(np.mean(length))
    per_patch = patch_size ** 2 / (mean_length + 0.1)
    return max(1, int(round(math.sqrt(n_cells / per_patch))))


def random_rods(n: int, box: float, length=(1.0, 4.0), dim: int = 2, seed: int = 0) -> Colony:
    """``n`` rods with uniform random centres in ``[0, box)^dim``, random axes and lengths.

    ``length`` is a range [d] sampled uniformly (caps included). Rods overlap freely.
    """
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, box, (n, dim))
    u = rng.normal(size=(n, dim))
    u /= np.linalg.norm(u, axis=1)[:, None]
    ell = rng.uniform(length[0], length[1], n)
    return Colony(x=x, u=u, length=ell)
