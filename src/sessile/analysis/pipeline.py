"""The microdomain analysis of one colony snapshot, end to end (thesis chapters 4-5).

:func:`analyze_colony` builds the contact network once, computes the colony-level
measures once (nematic order S, g(r), C2(r) and its first zero crossing, S_r(r), eta(r),
bulk contact statistics), runs community detection for every mapping x c_t x repeat on
that one network, measures every partition, and returns an :class:`AnalysisResult` with
tidy tables. :func:`write_outputs` (in :mod:`sessile.analysis.report`, re-exported here)
writes the tables, the resolved configuration and the figures.

Tables (pandas DataFrames):

- ``domains``: one row per cell, mapping, c_t and repeat: ``mapping, ct, repeat, seed,
  id, domain``;
- ``repeats``: one row per partition: ``mapping, ct, repeat, seed, algorithm, quality``
  and the measures of :data:`sessile.analysis.summary.PARTITION_COLUMNS`;
- ``summary``: one row per mapping and c_t, means and standard deviations over the
  repeats, mean pairwise NMI, and the colony-level columns of
  :meth:`ColonyMeasures.row`.

``docs/analysis.md`` lists every column with its equation.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..colony import Colony
from ..config import AnalysisConfig
from ..errors import InputError
from .communities import Partition, detect_communities
from .contacts import ContactNetwork, contact_network
from .mappings import Mapping, check_ct, get_mapping
from .order import nematic_order, radial_nematic_order
from .packing import PackingFraction, packing_fraction, radial_packing_fraction
from .resampling import resampled_network_test
from .similarity import consensus_matrix, consensus_order
from .structure import (
    ContactStatistics, PairCorrelation, RadialDistribution, RadialProfile, bulk_contact_statistics,
    checked_colony, default_margin, polar_pair_correlation, radial_distribution,
)
from .summary import PARTITION_COLUMNS, mean_pairwise_nmi, measure_partitions, summarise_repeats

__all__ = ["ColonyMeasures", "AnalysisResult", "build_mappings", "representative_ct", "colony_measures",
           "analyze_colony", "write_outputs"]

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
        }


@dataclass(eq=False)
class AnalysisResult:
    """Everything :func:`analyze_colony` found; read by :func:`write_outputs`.

    colony, network : the snapshot and its contact network;
    config : the resolved AnalysisConfig (bulk_margin filled in, mapping names normalised);
    partitions : {(mapping, ct): [Partition per repeat]};
    domains, repeats, summary : the tidy tables (module docstring);
    measures : :class:`ColonyMeasures`;
    representative_ct : the c_t of the per-mapping figures;
    consensus : {mapping: ((N, N) sparse consensus matrix at representative_ct, (N,) RCM order)};
    timings : seconds spent per stage; source : where the colony came from (file, frame).
    """

    colony: Colony
    network: ContactNetwork
    config: AnalysisConfig
    partitions: dict
    domains: pd.DataFrame
    repeats: pd.DataFrame
    summary: pd.DataFrame
    measures: ColonyMeasures
    representative_ct: float
    consensus: dict
    timings: dict = field(default_factory=dict)
    source: dict = field(default_factory=dict)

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


def analyze_colony(colony: Colony, config: AnalysisConfig | None = None, *, progress: bool = False) -> AnalysisResult:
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

    Returns
    -------
    AnalysisResult
    """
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
    cache: dict = {}
    bar = tqdm(total=len(mappings) * len(cts), desc="microdomains", unit="c_t", disable=None if progress else True)
    try:
        for name, mapping in mappings.items():
            for ct in cts:
                t1 = time.perf_counter()
                parts = detect_communities(network, mapping, ct, repeats=config.repeats, seed=config.seed,
                                           algorithm=config.algorithm)
                t2 = time.perf_counter()
                values = measure_partitions(colony, network, parts, cache)
                nmi_by_group[(name, ct)] = mean_pairwise_nmi(parts)
                measure_time += time.perf_counter() - t2
                detect_time += t2 - t1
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
    domains = _domains_table(colony, partitions)
    rep_ct = representative_ct(cts)
    consensus = {}
    for name in mappings:
        matrix = consensus_matrix(partitions[(name, rep_ct)])
        consensus[name] = (matrix, consensus_order(matrix))
    timings["tables"] = time.perf_counter() - t0

    resolved = config.model_copy(update={"mappings": list(mappings), "ct": cts, "bulk_margin": measures.margin,
                                         "contact_distance": network.contact_distance})
    log.info("analysed %d cells, %d contacts: %d mappings x %d c_t x %d repeats in %.2f s",
             colony.n, network.n_edges, len(mappings), len(cts), config.repeats, sum(timings.values()))
    return AnalysisResult(colony=colony, network=network, config=resolved, partitions=partitions,
                          domains=domains, repeats=repeats, summary=summary, measures=measures,
                          representative_ct=rep_ct, consensus=consensus, timings=timings)


def write_outputs(result: AnalysisResult, out_dir) -> list:
    """Write tables, resolved config and figures of ``result`` into ``out_dir``; see
    :func:`sessile.analysis.report.write_outputs`."""
    from .report import write_outputs as _write

    return _write(result, out_dir)

