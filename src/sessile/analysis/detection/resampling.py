"""Resampled-network test (thesis §5.6, MODEL-NOTES "Resampling").

Keep the contact topology, permute the contact angles among the edges (seeded), detect
domains again, and compare the domain sizes N_sigma of the real and the resampled networks
with a one-way ANOVA (:func:`scipy.stats.f_oneway`). A small p means that contact angles
and topology are not independent; the sign of the difference says which way.

The thesis found real domains larger. That is a finding about colonies, not a property of
the test: on a tree the number of Heaviside domains, N minus the cohesive edges, does not
change under permutation, and where cohesive contacts cluster into closed regions (e.g.
the planted patches of :mod:`sessile.analysis.synthetic`) the resampled domains are larger.
"""
from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np
from scipy import stats

from ...errors import InputError
from .communities import detect_communities
from ..network.contacts import ContactNetwork
from ..network.mappings import Mapping

__all__ = ["ResamplingResult", "permute_angles", "resampled_network_test"]


@dataclass(frozen=True, eq=False)
class ResamplingResult:
    """Outcome of :func:`resampled_network_test`.

    Attributes
    ----------
    observed_sizes : (M,) int64
        Domain sizes N_sigma [cells] of the real network, pooled over the repeats.
    resampled_sizes : (M',) int64
        Domain sizes of the resampled networks, pooled over resamples and repeats.
    statistic, pvalue : float
        One-way ANOVA F statistic and p-value of the two groups (NaN when undefined, e.g.
        both groups constant).
    n_resamples : int
        Number of angle permutations.
    """

    observed_sizes: np.ndarray
    resampled_sizes: np.ndarray
    statistic: float
    pvalue: float
    n_resamples: int

    @property
    def observed_mean(self) -> float:
        """Mean domain size of the real network [cells]."""
        return float(np.mean(self.observed_sizes))

    @property
    def resampled_mean(self) -> float:
        """Mean domain size of the resampled networks [cells]."""
        return float(np.mean(self.resampled_sizes))


def permute_angles(network: ContactNetwork, seed: int = 0) -> ContactNetwork:
    """The same edges with their contact angles randomly permuted (numpy ``default_rng(seed)``)."""
    rng = np.random.default_rng(seed)
    return network.with_angles(rng.permutation(network.angle))


def _sizes(partitions) -> np.ndarray:
    # The deterministic algorithm gives the same partition every repeat; count it once.
    if partitions and partitions[0].algorithm == "components":
        partitions = partitions[:1]
    return np.concatenate([p.sizes for p in partitions]).astype(np.int64)


def resampled_network_test(network: ContactNetwork, mapping: str | Mapping = "linear", ct: float = 0.96,
                           n_resamples: int = 10, repeats: int = 1, seed: int = 0, algorithm: str = "leiden",
                           **mapping_params) -> ResamplingResult:
    """Compare domain sizes of ``network`` with those of angle-permuted copies (§5.6).

    Parameters
    ----------
    network : ContactNetwork
        The real contact network.
    mapping, ct, algorithm, mapping_params
        As for :func:`~sessile.analysis.detection.communities.detect_communities`.
    n_resamples : int
        Number of permutations; permutation k uses seed ``seed + k``.
    repeats : int
        Detection repeats per network (seeds ``seed + r``). With the deterministic
        ``components`` algorithm (Heaviside) only one partition per network is counted.
    seed : int
        Base seed.

    Returns
    -------
    ResamplingResult
    """
    if int(n_resamples) != n_resamples or n_resamples < 1:
        raise InputError(f"n_resamples: must be a positive integer, got {n_resamples!r}")
    kwargs = dict(mapping=mapping, ct=ct, repeats=repeats, seed=seed, algorithm=algorithm, **mapping_params)
    observed = _sizes(detect_communities(network, **kwargs))
    resampled = np.concatenate([
        _sizes(detect_communities(permute_angles(network, seed + k), **kwargs)) for k in range(int(n_resamples))
    ])
    if np.ptp(observed) == 0 and np.ptp(resampled) == 0:
        statistic, pvalue = np.nan, np.nan  # F is undefined without within-group variance
    elif math.isclose(observed.mean(), resampled.mean(), rel_tol=1e-12, abs_tol=1e-12):
        # equal means: F = 0 exactly; scipy returns rounding noise (even negative F, NaN p)
        statistic, pvalue = 0.0, 1.0
    else:
        result = stats.f_oneway(observed, resampled)
        statistic, pvalue = float(result.statistic), float(result.pvalue)
    return ResamplingResult(observed, resampled, statistic, pvalue, int(n_resamples))
