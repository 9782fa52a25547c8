"""Per-partition measures and their summary over repeats, for the analysis pipeline.

One partition (a repeat of one mapping at one c_t) gets the domain measures of thesis
§4.3-4.4: the number of domains K, the mean domain number size N_sigma = N / K, the
N-weighted radius r_sigma of the smallest enclosing circles (eq 4.20), the domain-weighted
nematic order S_sigma (eq 4.11), the silhouette index C (eqs 4.12-4.18) and the
normalised quality Q. The repeats of one (mapping, c_t) are summarised by their mean and
standard deviation and by the mean pairwise NMI (eq 4.8) between repeats.

Identical partitions (Heaviside repeats are always identical, signed ones often) are
measured once: the partitions are keyed by their labels in order of first appearance.
"""
from __future__ import annotations

import hashlib
import math

import numpy as np
import pandas as pd

from ..colony import Colony
from ..analysis.detection.communities import Partition
from ..analysis.network.contacts import ContactNetwork
from ..analysis.measures.domains import enclosing_radius, silhouette
from ..analysis.detection.louvain import relabel
from ..analysis.measures.order import domain_nematic_order
from ..analysis.detection.similarity import entropy_of_counts

__all__ = ["PARTITION_COLUMNS", "partition_measures", "measure_partitions", "mean_pairwise_nmi",
           "summarise_repeats"]

#: Measure columns of one partition (see :func:`partition_measures`).
PARTITION_COLUMNS = ("n_domains", "domain_size", "r_sigma", "S_sigma", "silhouette")


def partition_measures(colony: Colony, network: ContactNetwork, membership) -> dict[str, float]:
    """Domain measures of one partition.

    Parameters
    ----------
    colony : Colony
        The snapshot (centres [d], axes).
    network : ContactNetwork
        Its contact network; its edges define which domains are adjacent (silhouette).
    membership : (N,) int
        Domain label of each cell.

    Returns
    -------
    dict with ``n_domains`` K; ``domain_size`` N_sigma = N / K [cells] (Fig 5.13);
    ``r_sigma`` [d] (eq 4.20); ``S_sigma`` (eq 4.11); ``silhouette`` C (eq 4.18).
    """
    m = np.asarray(membership)
    k = int(np.count_nonzero(np.bincount(m))) if m.size and m.dtype.kind in "iu" and m.min() >= 0 \
        else int(np.unique(m).size)
    radii = enclosing_radius(colony, m)
    order = domain_nematic_order(colony.u, m)
    sil = silhouette(colony.u, m, network.i, network.j)
    return {"n_domains": k, "domain_size": colony.n / k, "r_sigma": radii.weighted,
            "S_sigma": order.weighted, "silhouette": sil.index}


def _key(membership: np.ndarray) -> bytes:
    """A digest of the partition (labels in order of first appearance), so that a cache of
    hundreds of partitions of 1e5 cells stays small."""
    return hashlib.blake2b(relabel(membership).astype(np.int64).tobytes(), digest_size=20).digest()


def measure_partitions(colony: Colony, network: ContactNetwork, partitions: list[Partition],
                       cache: dict | None = None) -> list[dict[str, float]]:
    """:func:`partition_measures` of each partition; equal partitions are measured once.

    ``cache`` (a dict, optional) carries measured partitions across calls, e.g. across
    c_t values, where Heaviside often gives the same components. The measures depend on
    the partition only, so one cache serves every mapping and c_t of a colony.
    """
    cache = {} if cache is None else cache
    out = []
    for p in partitions:
        key = _key(p.membership)
        if key not in cache:
            cache[key] = partition_measures(colony, network, p.membership)
        out.append(cache[key])
    return out


def mean_pairwise_nmi(memberships) -> float:
    """Mean NMI (eq 4.8, natural logs, arithmetic normalisation) over all pairs of partitions.

    ``memberships``: sequence of R (N,) integer label arrays (or Partitions). NaN when
    R < 2. Gives the same values as :func:`sessile.analysis.detection.similarity.nmi` on each pair
    (tested), but relabels and counts each partition once and skips identical pairs
    (NMI 1), so that 45 pairs of 10 repeats cost a few milliseconds.
    """
    labels = [relabel(getattr(m, "membership", m)) for m in memberships]
    r = len(labels)
    if r < 2:
        return float("nan")
    n = labels[0].size
    if n == 0:
        return 1.0
    sizes = [int(lab.max()) + 1 for lab in labels]
    counts = [np.bincount(lab, minlength=k) for lab, k in zip(labels, sizes)]
    entropies = [entropy_of_counts(c, n) for c in counts]
    keys = [lab.tobytes() for lab in labels]
    values = []
    for a in range(r):
        for b in range(a + 1, r):
            h = entropies[a] + entropies[b]
            if keys[a] == keys[b] or h == 0.0:
                values.append(1.0)  # identical partitions, or two trivial ones (MODEL-NOTES)
                continue
            joint = labels[a] * sizes[b] + labels[b]
            if sizes[a] * sizes[b] <= 8 * n:
                c = np.bincount(joint)
                cells = np.flatnonzero(c)
                c = c[cells].astype(np.float64)
            else:
                cells, c = np.unique(joint, return_counts=True)
                c = c.astype(np.float64)
            row, col = cells // sizes[b], cells % sizes[b]
            mi = float(np.sum(c / n * np.log(c * n / (counts[a][row] * counts[b][col]))))
            values.append(min(2.0 * max(mi, 0.0) / h, 1.0))
    return float(np.mean(values))


def _spread(values: pd.Series) -> float:
    """Population standard deviation; exactly 0 when all repeats agree (np.std of equal
    floats can give 1e-15)."""
    v = values.to_numpy(dtype=np.float64)
    return 0.0 if v.size == 0 or np.ptp(v) == 0 else float(np.std(v))


def summarise_repeats(table: pd.DataFrame, nmi_by_group: dict | None = None) -> pd.DataFrame:
    """One row per (mapping, ct) from the per-repeat ``table``.

    ``table`` has columns ``mapping, ct, repeat, algorithm, quality`` and
    :data:`PARTITION_COLUMNS`. For each measure X the result has ``X_mean`` and ``X_std``
    (population standard deviation over the repeats, ddof = 0, so 0 for one repeat or
    identical repeats), plus ``algorithm``, ``repeats`` and ``nmi_mean`` from
    ``nmi_by_group`` {(mapping, ct): mean pairwise NMI}.
    """
    measures = [*PARTITION_COLUMNS, "quality"]
    groups = table.groupby(["mapping", "ct"], sort=False)
    stats = groups[measures].agg(["mean", _spread])
    stats.columns = [f"{name}_{'mean' if how == 'mean' else 'std'}" for name, how in stats.columns]
    head = groups.agg(algorithm=("algorithm", "first"), repeats=("repeat", "size"))
    out = head.join(stats).reset_index()
    nmi_by_group = nmi_by_group or {}
    out["nmi_mean"] = [nmi_by_group.get((m, c), math.nan) for m, c in zip(out["mapping"], out["ct"])]
    return out
