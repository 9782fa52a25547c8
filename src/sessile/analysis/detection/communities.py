"""Microdomains by signed community detection on the contact network (thesis §4.1, §4.5).

The objective is Q = sum_{i != j} J_ij delta(s_i, s_j) (eq 4.2 without null model;
MODEL-NOTES "Objective"), with J from a contact-angle mapping. It is reported normalised
by sum_{i != j} |J_ij|, so that Q lies in [-1, 1] (both sums count each edge twice).

When every weight is >= 0 (Heaviside) the optimum is exactly the connected components of
the edges with J > 0, so these are computed directly and deterministically
(:func:`scipy.sparse.csgraph.connected_components`), whatever ``algorithm`` says, unless
``components_if_nonnegative=False``. Otherwise ``algorithm=`` picks the optimiser:

- ``"leiden"`` (default; ``"auto"`` is the same): igraph's
  ``Graph.community_leiden(objective_function="CPM", resolution=0, n_iterations=n)``
  (accepts negative weights), with ``n = LEIDEN_ITERATIONS`` (2) unless
  ``n_iterations=`` says otherwise; ``-1`` iterates to convergence as MODEL-NOTES first
  asked. Two iterations were chosen by measured quality (docs/analysis.md, "Leiden
  iterations"): on the planted colonies and on K-12 the mean normalised Q of 2-iteration
  runs lies within 0.5 % of converged runs, and their NMI against converged runs within
  0.01 of the NMI between converged runs (``tests/test_leiden_iterations.py``), for 1.5-5x
  less time. igraph draws from Python's ``random`` module; it is seeded with ``seed``
  before the call and its state restored after.
- ``"louvain"``: :func:`sessile.analysis.detection.louvain.louvain`, our own signed Louvain.
- ``"components"``: only for J >= 0; refused for signed weights.

:attr:`Partition.algorithm` records what actually ran.

Edges with J = 0 carry no link and are left out of the graph handed to the optimiser.
"""
from __future__ import annotations

import logging
import random
import weakref
from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from ...errors import InputError
from ..network.contacts import ContactNetwork
from ..geometry import checked_network
from .louvain import louvain, relabel
from ..network.mappings import Mapping, check_ct, get_mapping

__all__ = [
    "Partition", "ALGORITHMS", "signed_quality", "normalised_quality", "connected_components",
    "leiden", "optimise", "detect_communities", "LEIDEN_ITERATIONS",
]

logger = logging.getLogger(__name__)

ALGORITHMS = ("auto", "components", "leiden", "louvain")

#: Leiden iterations per run (igraph ``n_iterations``; -1 = until the partition stops
#: changing). Chosen by measured quality against converged runs (module docstring).
LEIDEN_ITERATIONS = 2


@dataclass(frozen=True, eq=False)
class Partition:
    """One community-detection result.

    Attributes
    ----------
    membership : (N,) int64
        Domain label of each cell, 0..K-1 in order of first appearance.
    quality : float
        Q / sum_{i != j} |J_ij| in [-1, 1]; 0 when no edge has a nonzero weight.
    seed : int
        Seed of this repeat (``seed + r``); recorded also for the deterministic algorithm.
    algorithm : str
        ``"components"``, ``"leiden"`` or ``"louvain"``.
    repeat : int
        Repeat index r.
    """

    membership: np.ndarray
    quality: float
    seed: int
    algorithm: str
    repeat: int = 0

    @property
    def n_domains(self) -> int:
        """Number of domains K."""
        return int(self.membership.max()) + 1 if self.membership.size else 0

    @property
    def sizes(self) -> np.ndarray:
        """(K,) int64 number of cells N_sigma in each domain."""
        return np.bincount(self.membership, minlength=self.n_domains)


def _edge_arrays(network: ContactNetwork, weights) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (network.n_edges,):
        raise InputError(f"weights: expected one value per edge, shape ({network.n_edges},), got {w.shape}")
    if not np.all(np.isfinite(w)):
        raise InputError("weights: edge weights must be finite")
    return network.i, network.j, w


def signed_quality(network: ContactNetwork, weights, membership) -> tuple[float, float]:
    """(Q, sum_{i != j} |J_ij|) for a partition; each undirected edge counts twice (eq 4.2)."""
    i, j, w = _edge_arrays(network, weights)
    m = np.asarray(membership)
    if m.shape != (network.n,):
        raise InputError(f"membership: expected shape ({network.n},), got {m.shape}")
    same = m[i] == m[j]
    return 2.0 * float(w[same].sum()), 2.0 * float(np.abs(w).sum())


def normalised_quality(network: ContactNetwork, weights, membership) -> float:
    """Q / sum_{i != j} |J_ij| (dimensionless, in [-1, 1]); 0.0 if all weights are 0."""
    q, norm = signed_quality(network, weights, membership)
    return q / norm if norm > 0 else 0.0


def connected_components(network: ContactNetwork, weights) -> np.ndarray:
    """(N,) labels of the connected components of the edges with J > 0 (eq 4.1, 4.3)."""
    i, j, w = _edge_arrays(network, weights)
    keep = w > 0
    adj = sparse.coo_array((np.ones(int(keep.sum())), (i[keep], j[keep])), shape=(network.n, network.n))
    _, labels = csgraph.connected_components(adj.tocsr(), directed=False)
    return relabel(labels)


#: igraph Graph of all the edges of a network, built once and shared by every mapping and
#: c_t whose weights are all nonzero (the weights are passed per call).
_FULL_GRAPHS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _full_graph(network: ContactNetwork):
    import igraph

    g = _FULL_GRAPHS.get(network)
    if g is None:
        g = igraph.Graph(n=network.n, edges=np.column_stack([network.i, network.j]), directed=False)
        _FULL_GRAPHS[network] = g
    return g


def _nonzero_graph(network: ContactNetwork, w: np.ndarray):
    import igraph

    keep = w != 0
    edges = np.column_stack([network.i[keep], network.j[keep]])
    return igraph.Graph(n=network.n, edges=edges, edge_attrs={"weight": w[keep]}, directed=False)


def _leiden_run(graph, weights: list, seed: int, n_iterations: int) -> np.ndarray:
    """One igraph Leiden run (CPM, resolution 0) on ``graph`` with edge ``weights`` (a list
    in edge order), Python's ``random`` seeded with ``seed`` and restored after."""
    from igraph import GraphBase

    state = random.getstate()
    try:
        random.seed(seed)
        membership, _ = GraphBase.community_leiden(
            graph, edge_weights=weights, node_weights=None, node_in_weights=None, resolution=0,
            normalize_resolution=False, beta=0.01, initial_membership=None, n_iterations=n_iterations)
    finally:
        random.setstate(state)
    return relabel(np.asarray(membership, dtype=np.int64))


def leiden(network: ContactNetwork, weights, seed: int = 0, graph=None,
           n_iterations: int | None = None) -> np.ndarray:
    """(N,) labels from igraph's Leiden, CPM at resolution 0 on signed weights.

    ``graph``, an igraph Graph of the nonzero-weight edges with attribute ``"weight"``, may
    be passed to reuse it across repeats. ``n_iterations``: Leiden iterations (default
    :data:`LEIDEN_ITERATIONS`; -1 = to convergence). The result is reproducible for a
    given ``seed``.
    """
    n_iterations = _iterations(n_iterations)
    _, _, w = _edge_arrays(network, weights)
    g = _nonzero_graph(network, w) if graph is None else graph
    return _leiden_run(g, g.es["weight"], seed, n_iterations)


def _iterations(n_iterations) -> int:
    n = LEIDEN_ITERATIONS if n_iterations is None else n_iterations
    if int(n) != n or (n < 1 and n != -1):
        raise InputError(f"n_iterations: expected a positive integer or -1 (to convergence), got {n_iterations!r}")
    return int(n)


def _resolve(algorithm: str, w: np.ndarray, components_if_nonnegative: bool) -> str:
    algo = str(algorithm).lower()
    if algo not in ALGORITHMS:
        raise InputError(f"algorithm: unknown algorithm {algorithm!r}; valid: {', '.join(ALGORITHMS)}")
    nonnegative = bool(np.all(w >= 0))
    if nonnegative and (components_if_nonnegative or algo == "components"):
        return "components"
    if algo == "auto":
        return "leiden"
    if algo == "components":
        raise InputError("algorithm: 'components' is only optimal for non-negative weights (e.g. heaviside); "
                         "use 'leiden' or 'louvain' for signed mappings")
    return algo


def optimise(network: ContactNetwork, weights, repeats: int = 10, seed: int = 0, algorithm: str = "leiden",
             components_if_nonnegative: bool = True, n_iterations: int | None = None) -> list[Partition]:
    """``repeats`` partitions maximising Q for given edge ``weights`` (E,), seeds seed + r.

    ``algorithm`` and ``components_if_nonnegative`` as in the module docstring; pass
    ``components_if_nonnegative=False`` to run the general optimiser on J >= 0 too.
    ``n_iterations``: Leiden iterations per run (default :data:`LEIDEN_ITERATIONS`,
    -1 = to convergence); ignored by the other algorithms.
    """
    if int(repeats) != repeats or repeats < 1:
        raise InputError(f"repeats: must be a positive integer, got {repeats!r}")
    if int(seed) != seed or seed < 0:
        raise InputError(f"seed: must be a non-negative integer, got {seed!r}")
    _, _, w = _edge_arrays(network, weights)
    algo = _resolve(algorithm, w, components_if_nonnegative)
    n_iterations = _iterations(n_iterations)
    results = []
    if algo == "components":
        membership = connected_components(network, w)
        quality = normalised_quality(network, w, membership)
        return [Partition(membership, quality, int(seed) + r, algo, r) for r in range(int(repeats))]
    if algo == "leiden":  # one graph for every repeat (and every c_t when no weight is 0)
        graph, wlist = (_full_graph(network), w.tolist()) if np.all(w != 0) else (_nonzero_graph(network, w), None)
        wlist = graph.es["weight"] if wlist is None else wlist
    for r in range(int(repeats)):
        s = int(seed) + r
        if algo == "leiden":
            membership = _leiden_run(graph, wlist, s, n_iterations)
        else:
            membership = louvain(network.n, network.i, network.j, w, seed=s)
        results.append(Partition(membership, normalised_quality(network, w, membership), s, algo, r))
    logger.debug("%s: %d repeats, K = %s", algo, repeats, [p.n_domains for p in results])
    return results


def detect_communities(network: ContactNetwork, mapping: str | Mapping = "linear", ct: float = 0.96,
                       repeats: int = 10, seed: int = 0, algorithm: str = "leiden",
                       components_if_nonnegative: bool = True, n_iterations: int | None = None,
                       **mapping_params) -> list[Partition]:
    """Microdomains of a contact network for one mapping and threshold c_t.

    Parameters
    ----------
    network : ContactNetwork
        From :func:`sessile.analysis.network.contacts.contact_network`.
    mapping : str or Mapping
        A registered mapping name (``"heaviside"``, ``"signum"``, ``"linear"``,
        ``"sigmoid"``) or a :class:`Mapping` object; ``mapping_params`` go to
        :func:`get_mapping` (``exponent=``, ``steepness=``).
    ct : float
        Threshold contact angle c_t in [0, 1].
    repeats : int
        Number of repeats r = 0..repeats-1, each with seed ``seed + r`` (default 10).
    algorithm : str
        Optimiser for signed weights: ``"leiden"`` (default) or ``"louvain"``.
    components_if_nonnegative : bool
        Use the exact connected components when all weights are >= 0 (default True).
    n_iterations : int, optional
        Leiden iterations per run (default :data:`LEIDEN_ITERATIONS` = 2; -1 iterates to
        convergence).

    Returns
    -------
    list of :class:`Partition`, one per repeat.
    """
    checked_network(network)
    m = mapping if isinstance(mapping, Mapping) else get_mapping(mapping, **mapping_params)
    weights = m(network.angle, check_ct(ct))
    return optimise(network, weights, repeats=repeats, seed=seed, algorithm=algorithm,
                    components_if_nonnegative=components_if_nonnegative, n_iterations=n_iterations)
