"""The contact network of a colony snapshot (thesis §4, eq 4.1; MODEL-NOTES "Contact").

Two cells are in contact when the closest-approach distance of their axis segments is
at most delta_t (default 1.2 d). Each contact edge carries the contact angle
c = |u_i·u_j| (dimensionless, in [0, 1]) and the axis distance [d].

The network is built once per snapshot and reused by every mapping and measure:
candidate pairs come from a k-d tree on the cell centres (:class:`scipy.spatial.cKDTree`),
never from all N^2 pairs, and the exact axis distance of each candidate comes from the
scalar routines of :mod:`sessile.physics.geometry`, compiled here with numba.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace

import numba
import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from ...errors import InputError
from ...jit import compile_functions
from ...physics import geometry

__all__ = ["ContactNetwork", "contact_network", "contact_numbers", "DEFAULT_CONTACT_DISTANCE"]

logger = logging.getLogger(__name__)

#: Default contact threshold delta_t on the axis distance [d] (MODEL-NOTES).
DEFAULT_CONTACT_DISTANCE = 1.2


# --------------------------------------------------------------------------- numba
# The scalar routines of sessile.physics.geometry compiled for numba (one source, see
# sessile.jit).
_GEOMETRY = compile_functions(
    [geometry.clamp, geometry.segment_parameters, geometry.segment_parameters_3d, geometry.segment_distance_2d],
    numba.njit(inline="always"),
)
_segment_distance_2d = _GEOMETRY["segment_distance_2d"]
_segment_parameters_3d = _GEOMETRY["segment_parameters_3d"]


@numba.njit(cache=True, parallel=True)
def _pair_distances_2d(x, u, half, pair_i, pair_j, cutoff):  # pragma: no cover - compiled
    """Axis distance [d] of each candidate pair in 2D; +inf where the centres are too far
    apart for the axes to come within ``cutoff`` (quick reject before the exact test)."""
    n_pairs = pair_i.shape[0]
    out = np.empty(n_pairs)
    for k in numba.prange(n_pairs):
        a = pair_i[k]
        b = pair_j[k]
        dx = x[a, 0] - x[b, 0]
        dy = x[a, 1] - x[b, 1]
        reach = half[a] + half[b] + cutoff
        if dx * dx + dy * dy > reach * reach:
            out[k] = np.inf
            continue
        out[k] = _segment_distance_2d(
            x[a, 0], x[a, 1], u[a, 0], u[a, 1], half[a],
            x[b, 0], x[b, 1], u[b, 0], u[b, 1], half[b],
        )
    return out


@numba.njit(cache=True, parallel=True)
def _pair_distances_3d(x, u, half, pair_i, pair_j, cutoff):  # pragma: no cover - compiled
    """As :func:`_pair_distances_2d` for 3D rods."""
    n_pairs = pair_i.shape[0]
    out = np.empty(n_pairs)
    for k in numba.prange(n_pairs):
        a = pair_i[k]
        b = pair_j[k]
        rx = x[a, 0] - x[b, 0]
        ry = x[a, 1] - x[b, 1]
        rz = x[a, 2] - x[b, 2]
        reach = half[a] + half[b] + cutoff
        if rx * rx + ry * ry + rz * rz > reach * reach:
            out[k] = np.inf
            continue
        s, t = _segment_parameters_3d(
            x[a, 0], x[a, 1], x[a, 2], u[a, 0], u[a, 1], u[a, 2], half[a],
            x[b, 0], x[b, 1], x[b, 2], u[b, 0], u[b, 1], u[b, 2], half[b],
        )
        dx = rx + s * u[a, 0] - t * u[b, 0]
        dy = ry + s * u[a, 1] - t * u[b, 1]
        dz = rz + s * u[a, 2] - t * u[b, 2]
        out[k] = math.sqrt(dx * dx + dy * dy + dz * dz)
    return out


# --------------------------------------------------------------------------- result
def contact_numbers(n: int, i, j) -> np.ndarray:
    """(n,) contact number N_c of each cell: how many contact edges (i, j) it is part of."""
    i = np.asarray(i, dtype=np.int64)
    j = np.asarray(j, dtype=np.int64)
    return np.bincount(i, minlength=n)[:n] + np.bincount(j, minlength=n)[:n]


@dataclass(frozen=True, eq=False)
class ContactNetwork:
    """Undirected contact network of one snapshot (edge list, each pair once).

    Attributes
    ----------
    n : int
        Number of cells (nodes), in the order of the colony's arrays.
    i, j : (E,) int64
        Edge endpoints as cell indices (not ids), ``i < j``, sorted by (i, j).
    angle : (E,) float64
        Contact angle c = |u_i·u_j| in [0, 1] (dimensionless).
    distance : (E,) float64
        Closest-approach distance of the two axis segments [d], <= ``contact_distance``.
    contact_distance : float
        The threshold delta_t [d] the network was built with.
    """

    n: int
    i: np.ndarray
    j: np.ndarray
    angle: np.ndarray
    distance: np.ndarray
    contact_distance: float = DEFAULT_CONTACT_DISTANCE

    @property
    def n_edges(self) -> int:
        """Number of contact edges E."""
        return int(self.i.shape[0])

    @property
    def contact_number(self) -> np.ndarray:
        """(N,) int64 contact number N_c of each cell (its degree in the network)."""
        return contact_numbers(self.n, self.i, self.j)

    def _check_weights(self, weights) -> np.ndarray | None:
        if weights is None:
            return None
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (self.n_edges,):
            raise InputError(f"weights: expected one value per edge, shape ({self.n_edges},), got {w.shape}")
        return w

    def graph(self, weights=None):
        """An undirected :class:`igraph.Graph` on the N cells.

        ``weights`` (E,) floats, one per edge in the order of ``i``/``j``, are stored as the
        edge attribute ``"weight"``; without them the graph is unweighted.
        """
        import igraph

        w = self._check_weights(weights)
        edges = np.column_stack([self.i, self.j])
        attrs = {} if w is None else {"weight": w}
        return igraph.Graph(n=self.n, edges=edges, edge_attrs=attrs, directed=False)

    def adjacency(self, weights=None) -> sparse.csr_array:
        """Symmetric (N, N) sparse adjacency matrix J with ``J[i, j] = J[j, i] = weights``.

        Without ``weights`` every edge has weight 1. Edges of weight 0 stay as explicit
        zeros (call ``eliminate_zeros()`` to drop them).
        """
        w = self._check_weights(weights)
        if w is None:
            w = np.ones(self.n_edges)
        rows = np.concatenate([self.i, self.j])
        cols = np.concatenate([self.j, self.i])
        return sparse.csr_array((np.concatenate([w, w]), (rows, cols)), shape=(self.n, self.n))

    def with_angles(self, angle) -> "ContactNetwork":
        """The same topology with other contact angles (E,), e.g. permuted for resampling."""
        a = np.ascontiguousarray(angle, dtype=np.float64)
        if a.shape != (self.n_edges,):
            raise InputError(f"angle: expected shape ({self.n_edges},), got {a.shape}")
        return replace(self, angle=a)


# --------------------------------------------------------------------------- builder
def _check_inputs(colony, contact_distance) -> float:
    from ..geometry import checked_colony

    checked_colony(colony, allow_empty=True)
    try:
        delta = float(contact_distance)
    except (TypeError, ValueError):
        raise InputError(f"contact_distance: expected a number, got {contact_distance!r}") from None
    if not (math.isfinite(delta) and delta > 0):
        raise InputError(f"contact_distance: must be a positive finite distance [d], got {contact_distance!r}")
    return delta


def candidate_pairs(x: np.ndarray, half: np.ndarray, contact_distance: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (i < j) whose centres lie within ``2 max(half) + contact_distance`` [d].

    ``x`` (N, dim) centres, ``half`` (N,) axis half-lengths (l - d)/2. Any pair whose axes
    come within ``contact_distance`` is among them (the triangle inequality); the search
    uses a k-d tree, so its cost grows with N times the number of neighbours, not N^2.
    """
    if x.shape[0] < 2:
        empty = np.empty(0, dtype=np.int64)
        return empty, empty.copy()
    radius = 2.0 * float(half.max()) + contact_distance
    pairs = cKDTree(x).query_pairs(radius, output_type="ndarray")
    pairs = pairs.astype(np.int64, copy=False)
    return np.ascontiguousarray(pairs[:, 0]), np.ascontiguousarray(pairs[:, 1])


def contact_network(colony, contact_distance: float = DEFAULT_CONTACT_DISTANCE) -> ContactNetwork:
    """Build the contact network of ``colony`` (thesis eq 4.1, MODEL-NOTES "Contact").

    Parameters
    ----------
    colony : Colony
        A snapshot in 2D or 3D; lengths in cell diameters d.
    contact_distance : float
        Threshold delta_t [d] on the closest-approach distance of the two axis segments
        (default 1.2). Two cells touch at axis distance 1 d.

    Returns
    -------
    ContactNetwork
        Edges i < j, sorted, with contact angle c = |u_i·u_j| and axis distance.
    """
    delta = _check_inputs(colony, contact_distance)
    half = 0.5 * np.maximum(colony.length - colony.diameter, 0.0)
    cand_i, cand_j = candidate_pairs(colony.x, half, delta)
    kernel = _pair_distances_2d if colony.dim == 2 else _pair_distances_3d
    dist = kernel(colony.x, colony.u, half, cand_i, cand_j, delta) if cand_i.size else np.empty(0)
    keep = dist <= delta
    i, j, dist = cand_i[keep], cand_j[keep], dist[keep]
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    order = np.lexsort((hi, lo))
    i, j, dist = lo[order], hi[order], dist[order]
    angle = np.minimum(np.abs(np.einsum("ij,ij->i", colony.u[i], colony.u[j])), 1.0)
    logger.debug("contact network: %d cells, %d candidate pairs, %d contacts", colony.n, cand_i.size, i.size)
    return ContactNetwork(
        n=colony.n, i=np.ascontiguousarray(i), j=np.ascontiguousarray(j),
        angle=np.ascontiguousarray(angle), distance=np.ascontiguousarray(dist),
        contact_distance=delta,
    )
