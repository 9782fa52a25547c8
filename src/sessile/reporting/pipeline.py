"""The microdomain analysis of one colony snapshot, end to end (thesis chapters 4-5).

:func:`analyze_colony` builds the contact network once, computes the colony-level
measures once (nematic order S, g(r), C2(r) and its first zero crossing, S_r(r), eta(r),
bulk contact statistics), runs community detection for every mapping x c_t x repeat on
that one network, measures every partition, and returns an :class:`AnalysisResult` with
tidy tables. :func:`sessile.viz.report.write_outputs` (also ``sessile.write_outputs``)
writes the tables, the resolved configuration and the figures; the data files alone are
:func:`sessile.reporting.report.write_outputs`.

Tables (pandas DataFrames):

- ``domains``: one row per cell, mapping, c_t and repeat: ``mapping, ct, repeat, seed,
  id, domain``;
- ``repeats``: one row per partition: ``mapping, ct, repeat, seed, algorithm, quality``
  and the measures of :data:`sessile.reporting.summary.PARTITION_COLUMNS`;
- ``summary``: one row per mapping and c_t, means and standard deviations over the
  repeats, mean pairwise NMI, and the colony-level columns of
  :meth:`ColonyMeasures.row`.

``docs/analysis.md`` lists every column with its equation.
"""
from __future__ import annotations

import contextlib
import gc
import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..colony import Colony
from ..config import AnalysisConfig
from ..errors import InputError
from ..analysis.detection.communities import Partition, detect_communities
from ..analysis.network.contacts import ContactNetwork, contact_network
from ..analysis.growth import growth_rate as _trajectory_growth_rate, insert_generation
from ..analysis.network.mappings import Mapping, check_ct, get_mapping
from ..analysis.measures.order import nematic_order, radial_nematic_order
from ..analysis.measures.density import (
    PackingFraction, RadialDistribution, packing_fraction, radial_distribution, radial_packing_fraction,
)
from ..analysis.measures.correlation import PairCorrelation, polar_pair_correlation
from ..analysis.detection.resampling import resampled_network_test
from ..analysis.detection.similarity import CONSENSUS_CELLS, consensus_matrix, consensus_order, consensus_window
from ..analysis.measures.structure import ContactStatistics, bulk_contact_statistics
from ..analysis.geometry import RadialProfile, centre_of_mass, checked_colony, default_margin
from .summary import PARTITION_COLUMNS, mean_pairwise_nmi, measure_partitions, summarise_repeats

__all__ = ["ColonyMeasures", "AnalysisResult", "TrajectoryAnalysis", "build_mappings", "representative_ct",
           "colony_measures", "analyze_colony", "analyze_trajectory"]

log = logging.getLogger(__name__)

#: c_t used for the per-mapping figures when it is among the analysed values (thesis §5.5).
PREFERRED_CT = 0.96


@dataclass(frozen=True, eq=False)
class ColonyMeasures:
    """Measures of the whole colony, computed once per snapshot.

    nematic_order : S of all cells (eq 4.10); margin : bulk margin [d];
    radial_distribution : g(r) of the bulk (eq 4.9); pair_correlation : C2(r) (eq 4.19);
    radial_order : S_r(r) (eq 5.2); packing : eta of each cell (eq 5.1);
    radial_packing : eta(r); contacts : bulk contact numbers and angles (§5.2.1).
    """

    nematic_order: float
    margin: float
    radial_distribution: RadialDistribution
    pair_correlation: PairCorrelation
    radial_order: RadialProfile
    packing: PackingFraction
    radial_packing: RadialProfile
    contacts: ContactStatistics

    def row(self, colony: Colony, network: ContactNetwork) -> dict:
        """Colony-level columns of the summary table."""
        bulk_nc = self.contacts.contact_number
        bulk_eta = self.packing.eta[self.contacts.bulk]
        return {
            "N": colony.n, "t": colony.t, "step": colony.step, "n_contacts": network.n_edges,
            "contact_number_mean": float(network.contact_number.mean()) if colony.n else math.nan,
            "n_bulk": int(self.contacts.bulk.sum()),
            "bulk_contact_number_mean": float(bulk_nc.mean()) if bulk_nc.size else math.nan,
            "contact_angle_mean": float(network.angle.mean()) if network.n_edges else math.nan,
            "S": self.nematic_order,
            "C2_zero_crossing": self.pair_correlation.zero_crossing,
            "packing_fraction_mean": float(self.packing.eta.mean()),
            "bulk_packing_fraction_mean": float(bulk_eta.mean()) if bulk_eta.size else math.nan,
            "contact_distance": network.contact_distance, "bulk_margin": self.margin,
            **(_layer_columns(colony) if colony.dim == 3 else {}),
        }


def _layer_columns(colony: Colony) -> dict:
    """3D only: cells out of the first layer (axis wholly above z = 1 d), count and fraction
    (:mod:`sessile.analysis.measures.layers`)."""
    from ..analysis.measures.layers import layer_summary

    s = layer_summary(colony)
    return {"n_out_of_first_layer": s["n_out_of_first_layer"],
            "fraction_out_of_first_layer": s["fraction_out_of_first_layer"]}


@dataclass(eq=False)
class AnalysisResult:
    """Everything :func:`analyze_colony` found; read by :func:`write_outputs`.

    colony, network : the snapshot and its contact network;
    config : the resolved AnalysisConfig (bulk_margin filled in, mapping names normalised);
    partitions : {(mapping, ct): [Partition per repeat]};
    repeats, summary : the tidy tables (module docstring);
    domains : the long-form membership table, built from ``partitions`` when first read
    (N x mappings x c_t x repeats rows: 2.4 M for a 4,000-cell sweep);
    :meth:`memberships` gives the same as one (repeats, N) array per (mapping, c_t);
    measures : :class:`ColonyMeasures`;
    representative_ct : the c_t of the per-mapping figures;
    consensus : {mapping: ((K, K) sparse consensus matrix at representative_ct, (K,) RCM order)}
    over the K cells ``consensus_cells``;
    consensus_cells : (K,) ascending indices of the cells the consensus is built on: all N
    cells when N <= :data:`~sessile.analysis.detection.similarity.CONSENSUS_CELLS` (3,000),
    otherwise the 3,000 cells nearest the colony's centre of mass
    (:func:`~sessile.analysis.detection.similarity.consensus_window`), so that the matrix
    has at most 9x10^6 entries whatever N, the mapping or c_t;
    timings : seconds spent per stage; source : where the colony came from (file, frame).
    """

    colony: Colony
    network: ContactNetwork
    config: AnalysisConfig
    partitions: dict
    repeats: pd.DataFrame
    summary: pd.DataFrame
    measures: ColonyMeasures
    representative_ct: float
    consensus: dict
    consensus_cells: np.ndarray | None = None
    timings: dict = field(default_factory=dict)
    source: dict = field(default_factory=dict)
    _domains: pd.DataFrame | None = field(default=None, repr=False)

    @property
    def domains(self) -> pd.DataFrame:
        """One row per cell, mapping, c_t and repeat: ``mapping, ct, repeat, seed, id, domain``."""
        if self._domains is None:
            self._domains = _domains_table(self.colony, self.partitions)
        return self._domains

    def memberships(self, mapping: str, ct: float) -> np.ndarray:
        """(repeats, N) int64 domain labels of every repeat at (``mapping``, ``ct``), rows in
        repeat order, columns in the colony's cell order (ids: ``colony.id``)."""
        parts = self.partitions[(mapping, ct)]
        return np.stack([p.membership for p in parts]) if parts else np.empty((0, self.colony.n), np.int64)

    def best_partition(self, mapping: str, ct: float | None = None) -> Partition:
        """The repeat with the highest normalised quality (the first on ties)."""
        ct = self.representative_ct if ct is None else ct
        parts = self.partitions[(mapping, ct)]
        return max(parts, key=lambda p: (p.quality, -p.repeat))


def build_mappings(config: AnalysisConfig) -> dict[str, Mapping]:
    """{name: Mapping} for ``config.mappings``, with the linear exponent and sigmoid steepness.

    Names are matched case-insensitively; unknown names raise :class:`InputError`.
    """
    if not config.mappings:
        raise InputError("mappings: give at least one contact-angle mapping")
    out = {}
    for name in config.mappings:
        key = str(name).strip().lower()
        params = {"linear": {"exponent": config.linear_exponent},
                  "sigmoid": {"steepness": config.sigmoid_steepness}}.get(key, {})
        mapping = get_mapping(key, **params)
        out[mapping.name or key] = mapping
    return out


def representative_ct(cts) -> float:
    """The c_t of the per-mapping figures: the analysed value closest to 0.96 (thesis §5.5)."""
    return min(cts, key=lambda c: abs(c - PREFERRED_CT))


def colony_measures(colony: Colony, network: ContactNetwork, margin: float | None = None) -> ColonyMeasures:
    """The colony-level measures, once per snapshot (``margin`` [d]: default 2 <l_split>)."""
    m = default_margin(colony) if margin is None else float(margin)
    pack = packing_fraction(colony)
    return ColonyMeasures(
        nematic_order=nematic_order(colony.u),
        margin=m,
        radial_distribution=radial_distribution(colony, margin=m),
        pair_correlation=polar_pair_correlation(colony, margin=m),
        radial_order=radial_nematic_order(colony),
        packing=pack,
        radial_packing=radial_packing_fraction(colony, eta=pack.eta),
        contacts=bulk_contact_statistics(colony, network.i, network.j, network.angle, margin=m),
    )


def _domains_table(colony: Colony, partitions: dict) -> pd.DataFrame:
    blocks = [(name, ct, p) for (name, ct), parts in partitions.items() for p in parts]
    n = colony.n
    names = [name for name, _, _ in blocks]
    categories = list(dict.fromkeys(names))
    codes = np.repeat(np.array([categories.index(x) for x in names], dtype=np.int64), n)
    return pd.DataFrame({
        "mapping": pd.Categorical.from_codes(codes, categories=categories),
        "ct": np.repeat(np.array([ct for _, ct, _ in blocks], dtype=np.float64), n),
        "repeat": np.repeat(np.array([p.repeat for _, _, p in blocks], dtype=np.int64), n),
        "seed": np.repeat(np.array([p.seed for _, _, p in blocks], dtype=np.int64), n),
        "id": np.tile(colony.id, len(blocks)),
        "domain": np.concatenate([p.membership for _, _, p in blocks]) if blocks else np.empty(0, np.int64),
    })


@contextlib.contextmanager
def gc_frozen():
    """Leave the objects alive at the start out of Python's cyclic garbage collection while
    the block runs (``gc.freeze``), and put them back after. A full collection over the
    ~2x10^5 objects of a loaded session costs 0.25 s, and the thousands of small objects a
    sweep or its figures make triggered several. Nothing is frozen when the caller already
    froze objects (``gc.get_freeze_count() > 0``)."""
    if gc.get_freeze_count():
        yield
        return
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


#: With ``workers="auto"``, run in parallel only when cells x groups x repeats reaches this
#: (a 4,000-cell sweep of 3 x 20 x 10 has 2.4e6; one frame at one c_t has 4e4).
PARALLEL_MIN_WORK = 500_000

_WORKER: dict = {}


def _worker_count(workers, work: int, n_groups: int) -> int:
    import os

    if workers is None:
        return 1
    if workers == "auto":
        if work < PARALLEL_MIN_WORK:
            return 1
        workers = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise InputError(f"workers: expected a positive integer or 'auto', got {workers!r}")
    return max(1, min(int(workers), n_groups))


def _group(name: str, ct: float, colony, network, mappings, config, cache):
    """Detection, partition measures and NMI of one (mapping, c_t)."""
    t1 = time.perf_counter()
    parts = detect_communities(network, mappings[name], ct, repeats=config.repeats, seed=config.seed,
                               algorithm=config.algorithm)
    t2 = time.perf_counter()
    values = measure_partitions(colony, network, parts, cache)
    nmi = mean_pairwise_nmi(parts)
    return parts, values, nmi, t2 - t1, time.perf_counter() - t2


def _worker_group(key):
    w = _WORKER
    return _group(*key, w["colony"], w["network"], w["mappings"], w["config"], w["cache"])


def _run_groups(colony, network, mappings, config, groups, n_workers):
    """Results of :func:`_group` for each of ``groups``, in order; on ``n_workers`` forked
    processes when more than one (each group is seeded, so the results do not depend on it)."""
    import multiprocessing

    if n_workers <= 1 or "fork" not in multiprocessing.get_all_start_methods() \
            or multiprocessing.current_process().daemon:
        cache: dict = {}
        for name, ct in groups:
            yield _group(name, ct, colony, network, mappings, config, cache)
        return
    from ..interrupts import sigint_blocked

    _WORKER.update(colony=colony, network=network, mappings=mappings, config=config, cache={})
    pool = None
    try:
        # forked with SIGINT blocked and then ignored: a Ctrl-C sent to the process group
        # reaches this process alone, which terminates the pool (no worker tracebacks)
        with sigint_blocked():
            pool = multiprocessing.get_context("fork").Pool(n_workers, initializer=_worker_start)
        yield from pool.imap(_worker_group, groups, chunksize=1)
    finally:
        if pool is not None:
            pool.terminate()
        _WORKER.clear()


def _worker_start() -> None:
    """Initializer of a forked analysis worker: leave Ctrl-C to the parent and end with it."""
    from ..interrupts import exit_with_parent, ignore_sigint

    ignore_sigint()
    exit_with_parent()


def analyze_colony(colony: Colony, config: AnalysisConfig | None = None, *, progress: bool = False,
                   workers=None, growth_rate: float | None = None) -> AnalysisResult:
    """Microdomains of ``colony`` for every mapping and c_t of ``config``, with all measures.

    Parameters
    ----------
    colony : Colony
        The snapshot (2D or 3D; lengths in d). NaN coordinates raise :class:`InputError`.
    config : AnalysisConfig
        contact_distance delta_t [d], mappings, ct values, repeats, algorithm (leiden or
        louvain), linear_exponent, sigmoid_steepness, bulk_margin [d] (default
        2 <l_split>), seed (repeat r uses seed + r), resamples (number of angle
        permutations for the resampled-network test of §5.6; 0 = off). Default:
        ``AnalysisConfig()``.
    progress : bool
        Show a tqdm progress bar over (mapping, c_t) (only on a terminal).
    workers : int, "auto" or None
        Processes for the detection and partition measures of the (mapping, c_t) groups
        (forked; POSIX only). None or 1: in this process (the default). "auto": as many
        as the CPUs this process may use, when cells x groups x repeats is at least
        :data:`PARALLEL_MIN_WORK` (``sessile analyze`` uses it). The partitions do not
        depend on it (every repeat is seeded).
    growth_rate : float, optional
        The simulation's growth rate alpha [1/sqrt(d/g)]; when given, the summary gets the
        column ``generation`` = t alpha / ln 2 after ``t`` (as ``sessile analyze`` writes it
        for simulated colonies; :func:`sessile.analysis.growth.growth_rate` reads alpha
        from a trajectory).

    Returns
    -------
    AnalysisResult
    """
    with gc_frozen():
        return _analyze_colony(colony, config, progress, workers, growth_rate)


def _analyze_colony(colony, config, progress, workers, growth_rate) -> AnalysisResult:
    from tqdm.auto import tqdm

    config = AnalysisConfig() if config is None else config
    if not isinstance(config, AnalysisConfig):
        raise InputError(f"config: expected an AnalysisConfig, got {type(config).__name__}")
    colony = checked_colony(colony)
    mappings = build_mappings(config)
    cts = list(dict.fromkeys(check_ct(c) for c in config.ct))
    if not cts:
        raise InputError("ct: give at least one threshold contact angle")
    timings = {}
    t0 = time.perf_counter()
    network = contact_network(colony, config.contact_distance)
    timings["network"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    measures = colony_measures(colony, network, config.bulk_margin)
    timings["colony_measures"] = time.perf_counter() - t0

    partitions, rows, nmi_by_group, resampling_rows = {}, [], {}, []
    detect_time = measure_time = resample_time = 0.0
    groups = [(name, ct) for name in mappings for ct in cts]
    n_workers = _worker_count(workers, colony.n * len(groups) * config.repeats, len(groups))
    bar = tqdm(total=len(groups), desc="microdomains", unit="c_t", disable=None if progress else True)
    t_groups = time.perf_counter()
    try:
        for (name, ct), (parts, values, nmi, t_detect, t_measure) in zip(
                groups, _run_groups(colony, network, mappings, config, groups, n_workers)):
            mapping = mappings[name]
            detect_time += t_detect
            measure_time += t_measure
            nmi_by_group[(name, ct)] = nmi
            partitions[(name, ct)] = parts
            if config.resamples:
                t3 = time.perf_counter()
                test = resampled_network_test(network, mapping, ct, n_resamples=config.resamples, repeats=1,
                                              seed=config.seed, algorithm=config.algorithm)
                resampling_rows.append({
                    "mapping": name, "ct": ct, "resamples": config.resamples,
                    "resample_observed_size_mean": test.observed_mean,
                    "resample_permuted_size_mean": test.resampled_mean,
                    "resample_F": test.statistic, "resample_p": test.pvalue})
                resample_time += time.perf_counter() - t3
            for p, v in zip(parts, values):
                rows.append({"mapping": name, "ct": ct, "repeat": p.repeat, "seed": p.seed,
                             "algorithm": p.algorithm, "quality": p.quality, **v})
            bar.update()
    finally:
        bar.close()
    if n_workers > 1:  # detection and measures are then the workers' summed times
        timings["workers"] = n_workers
        timings["detection_and_measures_wall"] = time.perf_counter() - t_groups
    timings["detection"] = detect_time
    timings["partition_measures"] = measure_time
    if config.resamples:
        timings["resampling"] = resample_time

    t0 = time.perf_counter()
    repeats = pd.DataFrame(rows, columns=["mapping", "ct", "repeat", "seed", "algorithm", "quality",
                                          *PARTITION_COLUMNS])
    summary = summarise_repeats(repeats, nmi_by_group)
    if resampling_rows:
        summary = summary.merge(pd.DataFrame(resampling_rows), on=["mapping", "ct"], how="left")
    for key, value in measures.row(colony, network).items():
        summary[key] = value
    insert_generation(summary, growth_rate)
    timings["tables"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    rep_ct = representative_ct(cts)
    window = consensus_window(colony.x, CONSENSUS_CELLS, centre_of_mass(colony)) if colony.n > CONSENSUS_CELLS \
        else np.arange(colony.n, dtype=np.int64)
    consensus = {}
    for name in mappings:
        matrix = consensus_matrix(partitions[(name, rep_ct)], cells=window if window.size < colony.n else None)
        consensus[name] = (matrix, consensus_order(matrix))
    timings["consensus"] = time.perf_counter() - t0

    resolved = config.model_copy(update={"mappings": list(mappings), "ct": cts, "bulk_margin": measures.margin,
                                         "contact_distance": network.contact_distance})
    log.info("analysed %d cells, %d contacts: %d mappings x %d c_t x %d repeats in %.2f s",
             colony.n, network.n_edges, len(mappings), len(cts), config.repeats, sum(timings.values()))
    return AnalysisResult(colony=colony, network=network, config=resolved, partitions=partitions,
                          repeats=repeats, summary=summary, measures=measures,
                          representative_ct=rep_ct, consensus=consensus, consensus_cells=window,
                          timings=timings)


@dataclass(eq=False)
class TrajectoryAnalysis:
    """What :func:`analyze_trajectory` found, frame by frame.

    frames : (F,) the trajectory frame indices analysed, in order;
    summary : the per-frame ``summary`` tables stacked, with a first column ``frame``
    (one row per frame, mapping and c_t; ``generation`` after ``t`` for simulations);
    repeats : the per-frame ``repeats`` tables stacked, with a first column ``frame``;
    results : {frame: AnalysisResult} when ``keep_results=True``, else empty;
    timings : {frame: seconds for that frame}.
    """

    frames: list
    summary: pd.DataFrame
    repeats: pd.DataFrame
    results: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)


def analyze_trajectory(trajectory, config: AnalysisConfig | None = None, frames=slice(None), *,
                       keep_results: bool = False, workers=None, progress: bool = False) -> TrajectoryAnalysis:
    """:func:`analyze_colony` on several frames of a trajectory, tables stacked.

    Parameters
    ----------
    trajectory : Trajectory or path
        A sessile trajectory (an open :class:`~sessile.io.trajectory.Trajectory` or its file).
    config : AnalysisConfig
        The same analysis settings as :func:`analyze_colony` (default ``AnalysisConfig()``).
    frames : slice, int or sequence of ints
        Which frames (trajectory indices; negative counts from the end). Default: all.
    keep_results : bool
        Keep every frame's :class:`AnalysisResult` (memory grows with the frames).
    workers, progress : as for :func:`analyze_colony`.

    Returns
    -------
    TrajectoryAnalysis
        ``summary`` and ``repeats`` have a ``frame`` column; the generation column is
        filled from the trajectory's growth rate, so each frame's rows equal what
        ``sessile analyze --frame k`` writes to summary.csv.
    """
    from ..io.trajectory import Trajectory

    if not isinstance(trajectory, Trajectory):
        with Trajectory(trajectory) as traj:
            return analyze_trajectory(traj, config, frames, keep_results=keep_results, workers=workers,
                                      progress=progress)
    n = len(trajectory)
    if isinstance(frames, slice):
        indices = list(range(*frames.indices(n)))
    elif isinstance(frames, (int, np.integer)) and not isinstance(frames, bool):
        indices = [int(frames)]
    else:
        try:
            indices = [int(k) for k in frames]
        except (TypeError, ValueError):
            raise InputError(f"frames: expected a slice, an int or a sequence of ints, got {frames!r}") from None
    indices = [k % n if -n <= k < n else k for k in indices]
    rate = _trajectory_growth_rate(trajectory)
    summaries, repeats, results, timings = [], [], {}, {}
    for k in indices:
        t0 = time.perf_counter()
        colony = trajectory.frame(k)
        res = analyze_colony(colony, config, workers=workers, progress=progress, growth_rate=rate)
        res.source = {"input": str(trajectory.path), "frame": int(k), "t": colony.t, "step": colony.step}
        summaries.append(res.summary.assign(frame=k))
        repeats.append(res.repeats.assign(frame=k))
        if keep_results:
            results[k] = res
        timings[k] = time.perf_counter() - t0
        log.info("frame %d: %d cells in %.2f s", k, colony.n, timings[k])

    def stack(tables):
        if not tables:
            return pd.DataFrame({"frame": pd.Series(dtype=np.int64)})
        out = pd.concat(tables, ignore_index=True)
        return out[["frame", *[c for c in out.columns if c != "frame"]]]

    return TrajectoryAnalysis(frames=indices, summary=stack(summaries), repeats=stack(repeats), results=results,
                              timings=timings)
