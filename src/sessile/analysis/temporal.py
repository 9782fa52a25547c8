"""Temporal microdomains: domains followed through a time-lapse (thesis Appendix A.1).

The frames of a trajectory become the layers of one supra-graph (Mucha et al. 2010, eq A.1):

- **layer t** is frame t's contact network with the edge weights J of the chosen mapping
  and c_t, exactly as the static detection uses them (edges with J = 0 left out);
- **couplings** of weight omega join every cell of frame t+1 to its nearest ancestor present
  in frame t: itself when it lived through the interval, its mother (grandmother, ...) when it
  was born since. A mother whose two daughters are both in frame t+1 is therefore coupled to
  each of them with the full omega; omega is *not* split between the daughters. Every cell
  then has the same backward coupling omega whether or not it has just divided, so a newborn
  cell is no freer to leave its mother's domain than any other cell is to leave its own, and
  the persistence (below) is not biased by divisions. Splitting omega would halve the tie of
  every daughter to the past and make divisions look like domain changes (docs/temporal.md).

The objective is the signed CPM at resolution 0 of the static detection summed over the
layers plus the couplings, Q = sum_t sum_{i != j} J_ijt delta(s_it, s_jt) + 2 omega
sum_couplings delta(s_is, s_jr). It is maximised with leidenalg's multiplex optimiser
(``Optimiser.optimise_partition_multiplex``, ``n_iterations`` Leiden iterations, seeded with
``Optimiser.set_rng_seed``). leidenalg is GPL-3.0-or-later; sessile imports it as an optional
dependency (``pip install 'sessile[temporal]'``) and contains none of its code.

Two layer layouts, the same objective:

- ``layers="frames"``: one CPM layer per frame plus the coupling layer, every layer on all
  M = sum_t N_t supra-nodes with node size 1 for its own frame's cells and 0 elsewhere:
  leidenalg's own ``time_slices_to_layers`` layout, built here with NumPy. Without divisions
  it gives exactly ``leidenalg.find_partition_temporal``'s partition for the same seed
  (tested). Its cost grows as frames x M (each node is visited in every layer): 50 frames x
  4,000 cells took 438 s and 6.2 GB.
- ``layers="merged"`` (default): all frames' edges in one CPM layer plus the coupling layer.
  At resolution 0 the CPM quality of a layer is the sum of its internal edge weights, so the
  sum over per-frame layers and the merged layer are the same function of the partition; node
  sizes only enter CPM multiplied by the resolution, 0. The optimiser visits each node once per
  sweep: 50 x 4,000 cells in about 30 s and 0.6 GB on 2 shared cores (docs/temporal.md). Its partitions differ
  from the per-frame layout only by the optimiser's path (candidate order), not the objective.

Units: omega carries the units of the edge weights J (dimensionless), so its useful scale
depends on the mapping (linear J = c - c_t lies in [-c_t, 1 - c_t]; signum J = +-1).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..colony import Colony
from ..errors import InputError, SessileError
from .detection.communities import LEIDEN_ITERATIONS, normalised_quality
from .detection.louvain import relabel
from .network.contacts import DEFAULT_CONTACT_DISTANCE, contact_network
from .network.mappings import Mapping, check_ct, get_mapping

__all__ = [
    "DEFAULT_OMEGA", "LAYOUTS", "FrameData", "SupraGraph", "TemporalDomains", "check_omega", "load_leidenalg",
    "lineage_arrays", "nearest_ancestors", "prepare_frames", "build_supra_graph", "optimise_temporal",
    "persistence", "frame_qualities", "temporal_domains", "omega_sweep", "recommend_omega", "frame_indices",
]

#: Default coupling omega for the linear mapping at c_t = 0.96 (edge weights J in
#: [-0.96, 0.04]); chosen from the omega sweep in docs/temporal.md ("Choosing omega").
DEFAULT_OMEGA = 0.0075

#: Layer layouts of :func:`optimise_temporal` (module docstring).
LAYOUTS = ("merged", "frames")


def load_leidenalg():
    """The ``leidenalg`` module, or a one-line :class:`SessileError` saying how to install it."""
    try:
        import leidenalg
    except ImportError:
        raise SessileError("temporal domains need the optional package leidenalg (GPL-3.0): "
                           "pip install 'sessile[temporal]'") from None
    return leidenalg


def check_omega(omega) -> float:
    """omega as a float; a one-line :class:`InputError` unless it is finite and >= 0."""
    try:
        value = float(omega)
    except (TypeError, ValueError):
        raise InputError(f"omega: expected a finite number >= 0, got {omega!r}") from None
    if not math.isfinite(value) or value < 0:
        raise InputError(f"omega: expected a finite number >= 0, got {omega!r}")
    return value


# --------------------------------------------------------------------------- lineage
def lineage_arrays(colonies, lineage=None) -> tuple[np.ndarray, np.ndarray]:
    """(ids, parents), both (L,) int64 sorted by id: every cell's mother (-1 for none).

    Built from the ``id``/``parent`` arrays of ``colonies`` and, when given, a lineage table
    (a DataFrame with columns ``id``, ``parent``, e.g. :meth:`Trajectory.lineage`), which
    supplies the ancestors of cells born between two analysed frames. An id given two
    different parents is refused.
    """
    ids = [np.asarray(c.id, dtype=np.int64) for c in colonies]
    par = [np.asarray(c.parent, dtype=np.int64) for c in colonies]
    if lineage is not None:
        ids.append(np.asarray(lineage["id"], dtype=np.int64))
        par.append(np.asarray(lineage["parent"], dtype=np.int64))
    pairs = np.unique(np.column_stack([np.concatenate(ids), np.concatenate(par)]), axis=0)
    clash = np.flatnonzero(pairs[1:, 0] == pairs[:-1, 0])
    if clash.size:
        k = int(clash[0])
        raise InputError(f"parent: cell id {pairs[k, 0]} has two parents, {pairs[k, 1]} and {pairs[k + 1, 1]}")
    return pairs[:, 0].copy(), pairs[:, 1].copy()


def nearest_ancestors(prev_ids, cur_ids, lineage: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """(n_cur,) int64 index into ``prev_ids`` of each current cell's nearest ancestor-or-self
    present in the previous frame, -1 where none is (a cell that entered from outside).

    ``lineage`` = (ids, parents) sorted by id, from :func:`lineage_arrays`. The parent chain
    is followed one generation per pass for all cells at once, so the cost is
    O(n_cur log L) per generation between the two frames.
    """
    prev_ids = np.asarray(prev_ids, dtype=np.int64)
    cur = np.asarray(cur_ids, dtype=np.int64).copy()
    lin_ids, lin_par = lineage
    order = np.argsort(prev_ids, kind="stable")
    sorted_prev = prev_ids[order]
    result = np.full(cur.size, -1, dtype=np.int64)
    open_ = np.arange(cur.size)
    for _ in range(lin_ids.size + 1):  # a chain cannot be longer than the lineage table
        if open_.size == 0 or sorted_prev.size == 0:
            break
        probe = cur[open_]
        pos = np.minimum(np.searchsorted(sorted_prev, probe), sorted_prev.size - 1)
        hit = sorted_prev[pos] == probe
        result[open_[hit]] = order[pos[hit]]
        open_, probe = open_[~hit], probe[~hit]
        if lin_ids.size == 0:
            break
        lp = np.minimum(np.searchsorted(lin_ids, probe), lin_ids.size - 1)
        parent = np.where(lin_ids[lp] == probe, lin_par[lp], -1)
        alive = parent >= 0
        open_ = open_[alive]
        cur[open_] = parent[alive]
    return result


# --------------------------------------------------------------------------- frames
@dataclass(frozen=True, eq=False)
class FrameData:
    """The per-frame inputs of the supra-graph, built once and shared by every omega.

    Attributes
    ----------
    frames : (T,) int64
        Trajectory frame index of each layer.
    times : (T,) float64
        Time of each frame [sqrt(d/g)].
    ids : list of T (N_t,) int64
        Cell ids of each frame, in the colony's order.
    networks : list of T ContactNetwork
        Contact network of each frame.
    weights : list of T (E_t,) float64
        Edge weights J of each frame's network for the mapping and c_t.
    lineage : ((L,), (L,)) int64
        (ids, parents) sorted by id (:func:`lineage_arrays`).
    mapping, ct : the mapping name and threshold contact angle used.
    """

    frames: np.ndarray
    times: np.ndarray
    ids: list
    networks: list
    weights: list
    lineage: tuple
    mapping: str
    ct: float

    @property
    def n_frames(self) -> int:
        return len(self.ids)

    @property
    def sizes(self) -> np.ndarray:
        """(T,) int64 number of cells N_t of each frame."""
        return np.array([i.size for i in self.ids], dtype=np.int64)


def _check_ids(colonies, frames) -> None:
    for c, f in zip(colonies, frames):
        ids = np.asarray(c.id)
        if ids.size and ids.min() < 0:
            raise InputError(f"id: frame {f} has the negative cell id {int(ids.min())}; the temporal analysis "
                             "needs a stable id for every cell")
        uniq, counts = np.unique(ids, return_counts=True)
        if np.any(counts > 1):
            raise InputError(f"id: frame {f} repeats the cell id {int(uniq[counts > 1][0])}; the temporal "
                             "analysis needs a stable id for every cell")


def prepare_frames(colonies, *, frames=None, lineage=None, mapping: str | Mapping = "linear", ct: float = 0.96,
                   contact_distance: float = DEFAULT_CONTACT_DISTANCE, **mapping_params) -> FrameData:
    """Contact networks and edge weights of a sequence of colonies (at least two).

    ``colonies``: T :class:`Colony` snapshots in time order, with stable cell ids (a cell
    keeps its id while it lives; daughters get new ids with the mother as parent).
    ``frames``: their trajectory frame indices (default 0..T-1). ``lineage``: optional
    id/parent table for ancestors born between analysed frames. ``mapping``, ``ct``,
    ``contact_distance`` [d]: as in the static detection.
    """
    colonies = list(colonies)
    if len(colonies) < 2:
        raise InputError(f"frames: the temporal analysis needs at least two frames, got {len(colonies)}")
    if not all(isinstance(c, Colony) for c in colonies):
        raise InputError("colonies: expected a sequence of Colony snapshots")
    frames = np.arange(len(colonies), dtype=np.int64) if frames is None else np.asarray(frames, dtype=np.int64)
    if frames.shape != (len(colonies),):
        raise InputError(f"frames: expected {len(colonies)} frame indices, got shape {frames.shape}")
    _check_ids(colonies, frames)
    m = mapping if isinstance(mapping, Mapping) else get_mapping(mapping, **mapping_params)
    ct = check_ct(ct)
    networks = [contact_network(c, contact_distance) for c in colonies]
    weights = [m(net.angle, ct) for net in networks]
    data = FrameData(frames=frames, times=np.array([c.t for c in colonies], dtype=np.float64),
                     ids=[np.asarray(c.id, dtype=np.int64) for c in colonies], networks=networks, weights=weights,
                     lineage=lineage_arrays(colonies, lineage), mapping=str(getattr(m, "name", mapping)), ct=ct)
    for t in range(1, data.n_frames):
        if not np.any(nearest_ancestors(data.ids[t - 1], data.ids[t], data.lineage) >= 0):
            raise InputError(f"id: frames {frames[t - 1]} and {frames[t]} share no cell id or lineage link; "
                             "the trajectory carries no cell identity to follow")
    return data


# --------------------------------------------------------------------------- supra-graph
@dataclass(frozen=True, eq=False)
class SupraGraph:
    """The multilayer network of T frames as one graph on M = sum_t N_t supra-nodes.

    Supra-node ``offsets[t] + k`` is cell k of frame t (the colony's order).

    Attributes
    ----------
    offsets : (T+1,) int64
        First supra-node of each frame; ``offsets[-1]`` = M.
    intra_i, intra_j : (E,) int64
        Supra-node endpoints of the contact edges with J != 0, frame by frame, each frame in
        its network's edge order.
    intra_w : (E,) float64
        Their weights J.
    edge_offsets : (T+1,) int64
        First intra edge of each frame.
    coupling_i, coupling_j : (C,) int64
        Coupled supra-nodes: ``coupling_i`` in frame t, ``coupling_j`` its descendant-or-self
        in frame t+1; frame pair by frame pair, each sorted by (ancestor id, cell id).
    coupling_w : (C,) float64
        Coupling weights, all omega.
    ancestor : (M,) int64
        Supra-node of each node's nearest ancestor-or-self in the previous frame (-1 in the
        first frame and for cells without one).
    omega : float
        The coupling weight.
    """

    offsets: np.ndarray
    intra_i: np.ndarray
    intra_j: np.ndarray
    intra_w: np.ndarray
    edge_offsets: np.ndarray
    coupling_i: np.ndarray
    coupling_j: np.ndarray
    coupling_w: np.ndarray
    ancestor: np.ndarray
    omega: float

    @property
    def n_nodes(self) -> int:
        return int(self.offsets[-1])

    @property
    def n_frames(self) -> int:
        return int(self.offsets.size - 1)

    @property
    def frame_of(self) -> np.ndarray:
        """(M,) int64 layer index t of each supra-node."""
        return np.repeat(np.arange(self.n_frames), np.diff(self.offsets))


def build_supra_graph(data: FrameData, omega: float) -> SupraGraph:
    """The supra-graph of ``data`` with coupling ``omega`` (module docstring), vectorised."""
    omega = check_omega(omega)
    sizes = data.sizes
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    ii, jj, ww, counts = [], [], [], []
    for t, (net, w) in enumerate(zip(data.networks, data.weights)):
        keep = w != 0  # no link, as in the static detection
        ii.append(net.i[keep] + offsets[t])
        jj.append(net.j[keep] + offsets[t])
        ww.append(w[keep])
        counts.append(int(keep.sum()))
    ancestor = np.full(int(offsets[-1]), -1, dtype=np.int64)
    ci, cj = [], []
    for t in range(1, data.n_frames):
        anc = nearest_ancestors(data.ids[t - 1], data.ids[t], data.lineage)
        cur = np.flatnonzero(anc >= 0)
        prev = anc[cur]
        order = np.lexsort((data.ids[t][cur], data.ids[t - 1][prev]))
        ci.append(prev[order] + offsets[t - 1])
        cj.append(cur[order] + offsets[t])
        ancestor[offsets[t] + cur] = prev + offsets[t - 1]
    cat = lambda parts, dt: np.concatenate(parts).astype(dt) if parts else np.zeros(0, dt)  # noqa: E731
    coupling_i = cat(ci, np.int64)
    edge_offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    return SupraGraph(offsets=offsets, intra_i=cat(ii, np.int64), intra_j=cat(jj, np.int64),
                      intra_w=cat(ww, np.float64), edge_offsets=edge_offsets,
                      coupling_i=coupling_i, coupling_j=cat(cj, np.int64),
                      coupling_w=np.full(coupling_i.size, omega), ancestor=ancestor, omega=omega)


def _layer(la, n: int, i, j, w, node_sizes):
    import igraph

    graph = igraph.Graph(n=n, edges=np.column_stack([i, j]), directed=False)
    return la.CPMVertexPartition(graph, weights=np.asarray(w, dtype=np.float64).tolist(),
                                 node_sizes=np.asarray(node_sizes, dtype=np.int64).tolist(), resolution_parameter=0)


def _partitions(la, supra: SupraGraph, layers: str) -> list:
    m = supra.n_nodes
    parts = []
    if layers == "frames":
        for t in range(supra.n_frames):
            e = slice(int(supra.edge_offsets[t]), int(supra.edge_offsets[t + 1]))
            sizes = np.zeros(m, dtype=np.int64)
            sizes[supra.offsets[t]:supra.offsets[t + 1]] = 1
            parts.append(_layer(la, m, supra.intra_i[e], supra.intra_j[e], supra.intra_w[e], sizes))
    else:
        parts.append(_layer(la, m, supra.intra_i, supra.intra_j, supra.intra_w, np.ones(m, dtype=np.int64)))
    parts.append(_layer(la, m, supra.coupling_i, supra.coupling_j, supra.coupling_w, np.zeros(m, dtype=np.int64)))
    return parts


def optimise_temporal(supra: SupraGraph, *, seed: int = 0, n_iterations: int = LEIDEN_ITERATIONS,
                      layers: str = "merged") -> np.ndarray:
    """(M,) int64 shared domain labels of the supra-nodes, 0..K-1 in order of first appearance.

    leidenalg's ``Optimiser.optimise_partition_multiplex`` on CPM layers at resolution 0
    (``layers``: ``"merged"`` or ``"frames"``, module docstring), ``n_iterations`` Leiden
    iterations (-1: until no improvement), the optimiser's RNG seeded with ``seed``: the same
    inputs and seed give the same labels.
    """
    if layers not in LAYOUTS:
        raise InputError(f"layers: expected one of {', '.join(LAYOUTS)}, got {layers!r}")
    if int(seed) != seed or seed < 0:
        raise InputError(f"seed: must be a non-negative integer, got {seed!r}")
    if int(n_iterations) != n_iterations or (n_iterations < 1 and n_iterations != -1):
        raise InputError(f"n_iterations: expected a positive integer or -1, got {n_iterations!r}")
    la = load_leidenalg()
    parts = _partitions(la, supra, layers)
    optimiser = la.Optimiser()
    optimiser.set_rng_seed(int(seed))
    optimiser.optimise_partition_multiplex(parts, n_iterations=int(n_iterations))
    return relabel(np.asarray(parts[0].membership, dtype=np.int64))


# --------------------------------------------------------------------------- measures
def persistence(supra: SupraGraph, labels) -> np.ndarray:
    """(T-1,) fraction of the cells of frame t+1 that have the domain of their nearest
    ancestor-or-self in frame t (NaN where no cell of frame t+1 has one)."""
    labels = np.asarray(labels)
    out = np.full(supra.n_frames - 1, np.nan)
    for t in range(1, supra.n_frames):
        anc = supra.ancestor[supra.offsets[t]:supra.offsets[t + 1]]
        own = labels[supra.offsets[t]:supra.offsets[t + 1]]
        has = anc >= 0
        if has.any():
            out[t - 1] = float(np.mean(own[has] == labels[anc[has]]))
    return out


def frame_qualities(data: FrameData, supra: SupraGraph, labels) -> np.ndarray:
    """(T,) static normalised quality Q / sum|J| in [-1, 1] of each frame's labels (eq 4.2)."""
    labels = np.asarray(labels)
    return np.array([normalised_quality(net, w, labels[supra.offsets[t]:supra.offsets[t + 1]])
                     for t, (net, w) in enumerate(zip(data.networks, data.weights))])


@dataclass(frozen=True, eq=False)
class TemporalDomains:
    """Domains shared across the frames of a time-lapse.

    Attributes
    ----------
    data : FrameData
    supra : SupraGraph
    labels : (M,) int64
        Shared domain id of each supra-node; a domain id means the same domain in every frame.
    quality : (T,) float64
        Static normalised quality of each frame's labels.
    persistence : (T-1,) float64
        Fraction of cells keeping their (ancestor's) domain between consecutive frames.
    seed : int
    layers : str
    """

    data: FrameData
    supra: SupraGraph
    labels: np.ndarray
    quality: np.ndarray
    persistence: np.ndarray
    seed: int
    layers: str = "merged"
    _tables: dict = field(default_factory=dict, repr=False)

    @property
    def omega(self) -> float:
        return self.supra.omega

    def frame_labels(self, t: int) -> np.ndarray:
        """(N_t,) domain ids of the cells of layer t (the t-th analysed frame)."""
        return self.labels[self.supra.offsets[t]:self.supra.offsets[t + 1]]

    def table(self) -> pd.DataFrame:
        """Long form: one row per cell and frame, columns ``frame`` (trajectory frame index),
        ``id`` (cell id), ``domain`` (shared across frames)."""
        return pd.DataFrame({"frame": np.repeat(self.data.frames, self.data.sizes),
                             "id": np.concatenate(self.data.ids), "domain": self.labels})

    def events(self, threshold: float | None = None) -> pd.DataFrame:
        """Events table (:func:`sessile.analysis.temporal_events.domain_events`)."""
        from .temporal_events import DEFAULT_THRESHOLD, domain_events

        thr = DEFAULT_THRESHOLD if threshold is None else threshold
        key = ("events", float(thr))
        if key not in self._tables:
            self._tables[key] = domain_events(self, thr)
        return self._tables[key]

    def lifetimes(self, threshold: float | None = None) -> pd.DataFrame:
        """Lifetimes table (:func:`sessile.analysis.temporal_events.domain_lifetimes`)."""
        from .temporal_events import domain_lifetimes

        return domain_lifetimes(self, self.events(threshold))


def temporal_domains(source, *, omega: float = DEFAULT_OMEGA, seed: int = 0, n_iterations: int = LEIDEN_ITERATIONS,
                     layers: str = "merged", **frame_options) -> TemporalDomains:
    """Shared domains of a time-lapse.

    ``source``: a :class:`FrameData` (from :func:`prepare_frames`, reused across omegas) or
    a sequence of at least two Colony snapshots, which go through :func:`prepare_frames`
    with ``frame_options`` (``frames``, ``lineage``, ``mapping``, ``ct``,
    ``contact_distance``). ``omega`` >= 0 is the coupling (units of J).
    """
    omega = check_omega(omega)
    data = source if isinstance(source, FrameData) else prepare_frames(source, **frame_options)
    supra = build_supra_graph(data, omega)
    labels = optimise_temporal(supra, seed=seed, n_iterations=n_iterations, layers=layers)
    return TemporalDomains(data=data, supra=supra, labels=labels, quality=frame_qualities(data, supra, labels),
                           persistence=persistence(supra, labels), seed=int(seed), layers=layers)


def omega_sweep(data: FrameData, omegas, *, seed: int = 0, n_iterations: int = LEIDEN_ITERATIONS,
                layers: str = "merged", threshold: float | None = None) -> pd.DataFrame:
    """One row per omega: ``omega``, ``persistence`` (mean over frame pairs), ``quality``
    (mean static normalised Q over frames), ``quality_loss`` (relative to the smallest omega
    swept, 1 - Q/Q_0), ``domains_per_frame`` (mean number of domains present in a frame),
    ``domains`` (distinct shared ids), ``mean_lifetime`` [sqrt(d/g)] of the domains that are
    born and die within the window (NaN if none)."""
    rows = []
    for omega in omegas:
        res = temporal_domains(data, omega=omega, seed=seed, n_iterations=n_iterations, layers=layers)
        life = res.lifetimes(threshold)
        closed = life[~(life["left_censored"] | life["right_censored"])]
        per_frame = np.mean([np.unique(res.frame_labels(t)).size for t in range(data.n_frames)])
        rows.append({"omega": res.omega, "persistence": float(np.nanmean(res.persistence)),
                     "quality": float(np.mean(res.quality)), "domains_per_frame": float(per_frame),
                     "domains": int(res.labels.max()) + 1 if res.labels.size else 0,
                     "mean_lifetime": float(closed["lifetime"].mean()) if len(closed) else float("nan")})
    table = pd.DataFrame(rows)
    if len(table):
        base = table["quality"].iloc[int(np.argmin(table["omega"].to_numpy()))]
        table.insert(3, "quality_loss", 1.0 - table["quality"] / base if base else np.nan)
    return table


def recommend_omega(sweep: pd.DataFrame, max_quality_loss: float = 0.01) -> float:
    """The omega of ``sweep`` with the highest persistence whose mean static quality lies within
    ``max_quality_loss`` (relative) of the smallest omega's; ties go to the smaller omega.
    The rule trades the persistence of the labels for as little of each frame's own quality as
    the tolerance allows (docs/temporal.md)."""
    ok = sweep[sweep["quality_loss"] <= max_quality_loss]
    if not len(ok):
        return float(sweep["omega"].min())
    best = ok["persistence"].max()
    return float(ok[ok["persistence"] >= best - 1e-12]["omega"].min())


def frame_indices(spec: str | None, n_frames: int) -> list[int]:
    """Trajectory frame indices from ``--frames`` text ``a:b[:s]`` (Python slice rules: b is
    excluded, negative values count from the end, a or b may be left empty; None = all).

    A start or stop outside the file's frames is refused rather than clipped, as is a result
    of fewer than two frames.
    """
    n = int(n_frames)
    have = f"the file has {n} frame{'s' if n != 1 else ''}" + (f": 0..{n - 1}" if n else "")
    if spec is None:
        idx = list(range(n))
    else:
        parts = str(spec).strip().split(":")
        if len(parts) not in (2, 3):
            raise InputError(f"--frames: expected a:b or a:b:s, got {spec!r}")
        try:
            a, b, *s = (int(p) if p.strip() else None for p in parts)
        except ValueError:
            raise InputError(f"--frames: expected integers in a:b[:s], got {spec!r}") from None
        step = s[0] if s and s[0] is not None else 1
        if step <= 0:
            raise InputError(f"--frames: the step must be a positive integer, got {step} in {spec!r}")
        if a is not None and not -n <= a < n:
            raise InputError(f"--frames: start {a} is out of range ({have})")
        if b is not None and not -n <= b <= n:
            raise InputError(f"--frames: stop {b} is out of range ({have})")
        idx = list(range(*slice(a, b, step).indices(n)))
    if len(idx) < 2:
        raise InputError(f"--frames: the temporal analysis needs at least two frames, got {len(idx)} ({have})")
    return idx
