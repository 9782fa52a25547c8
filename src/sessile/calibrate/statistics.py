"""Summary statistics of one colony, and the calibration distance (MODEL-NOTES
"Calibration distance"; docs/model.md "Calibration").

Statistics of one snapshot (all cells, not only the bulk: the real colonies have a few
hundred cells and almost no bulk), in this order (:func:`statistic_names`). Every one
is dimensionless: lengths are divided by the colony's cell diameter d
(``Colony.diameter``) and the contact threshold delta_t is a multiple of d, so a
colony imported from masks, from CellProfiler or grown by a simulation, in whatever
length unit, is compared in the same way.

- ``length_mean``, ``length_std``, ``length_q10``, ``length_q50``, ``length_q90``:
  the end-to-end length l/d (std with ddof = 0, quantiles by linear interpolation);
- ``contacts_mean``: mean contact number N_c of the contact network (axes within
  delta_t = 1.2 d), i.e. 2E/N;
- ``angle_mean``, ``angle_frac90``, ``angle_q10``, ``angle_q50``: the contact angle
  c = |u_i·u_j| over the contact edges: its mean, the fraction with c > 0.9, and two
  quantiles;
- for each mapping m in (heaviside, linear) and each c_t (default 0.8, 0.9, 0.96):
  ``{m}_{ct}_mean_size`` = N/K, the mean domain size, and ``{m}_{ct}_cell_size`` =
  the median over **cells** of the size of the domain a cell belongs to (the size a
  typical cell sees; per-domain quantiles are 1 whenever most domains are singletons).
  Heaviside domains are the connected components of the edges with c >= c_t
  (deterministic); linear domains come from
  :func:`sessile.analysis.detection.communities.detect_communities` (Leiden, CPM at resolution
  0), the best of ``linear_repeats`` repeats by quality.

The distance of a candidate to the real colonies (:func:`distance`) is

    D = (1/R) sum_r (1/S) sum_s ((mean_k x_{r,s,k} - y_{r,s}) / sigma_{r,s})^2,
    sigma_{r,s} = max(std_k x_{r,s,k}, floor_rel * |y_{r,s}|, floor_abs),

over the R real colonies r, the S statistics s and the K seeds k of the ensemble grown
to the real colony's N (std with ddof = 1; with K = 1 only the floor is left).
"""
from __future__ import annotations

import math

import numpy as np

from ..analysis.detection.communities import detect_communities
from ..analysis.network.contacts import DEFAULT_CONTACT_DISTANCE, contact_network
from ..colony import Colony
from ..errors import InputError

__all__ = [
    "DEFAULT_CTS", "MAPPINGS", "FLOOR_REL", "FLOOR_ABS", "HIST_BINS", "statistic_names", "colony_statistics",
    "colony_histograms", "ensemble_summary", "distance",
]

#: Threshold contact angles of the domain statistics.
DEFAULT_CTS = (0.8, 0.9, 0.96)
#: Mappings of the domain statistics.
MAPPINGS = ("heaviside", "linear")
#: Floor of the spread sigma: a fraction of |real value| ...
FLOOR_REL = 0.02
#: ... and an absolute floor (same units as the statistic).
FLOOR_ABS = 1e-3

#: Fixed histogram bins (stored per seed in every trial, for the figures).
HIST_BINS = {
    "length": np.linspace(0.0, 10.0, 41),
    "contacts": np.arange(-0.5, 13.0, 1.0),
    "angle": np.linspace(0.0, 1.0, 21),
    "domain_size": np.unique(np.round(np.logspace(0, 3.5, 22))) - 0.5,
}
#: Mapping and c_t of the domain-size histogram.
HIST_DOMAINS = ("linear", 0.9)


def _ct_label(ct: float) -> str:
    return f"{ct:g}"


def statistic_names(cts=DEFAULT_CTS) -> list[str]:
    """The statistic names in their fixed order, for thresholds ``cts``."""
    names = ["length_mean", "length_std", "length_q10", "length_q50", "length_q90", "contacts_mean",
             "angle_mean", "angle_frac90", "angle_q10", "angle_q50"]
    for m in MAPPINGS:
        for ct in cts:
            names += [f"{m}_{_ct_label(ct)}_mean_size", f"{m}_{_ct_label(ct)}_cell_size"]
    return names


def _domain_stats(membership: np.ndarray) -> tuple[float, float]:
    sizes = np.bincount(membership)
    sizes = sizes[sizes > 0]
    n = membership.size
    return n / sizes.size, float(np.median(np.bincount(membership)[membership]))


def _best(parts):
    return max(parts, key=lambda p: p.quality)


def colony_statistics(colony: Colony, cts=DEFAULT_CTS, *, linear_repeats: int = 1, seed: int = 0,
                      contact_distance: float = DEFAULT_CONTACT_DISTANCE, network=None,
                      with_histograms: bool = False):
    """The summary statistics of ``colony`` as a dict name -> float (module docstring).

    ``contact_distance`` is delta_t in units of the colony's diameter d (1.2: axes within
    1.2 d touch). With ``with_histograms`` returns ``(statistics, histograms)``, the
    histograms as in :func:`colony_histograms` (lengths in d). A colony with fewer than 2
    cells or no contact raises :class:`InputError`.
    """
    if colony.n < 2:
        raise InputError(f"colony: needs at least 2 cells for the calibration statistics, got {colony.n}")
    d = float(colony.diameter)
    if not (math.isfinite(d) and d > 0):
        raise InputError(f"colony: diameter {d!r} is not a positive length")
    net = network if network is not None else contact_network(colony, contact_distance * d)
    if net.n_edges == 0:
        raise InputError("colony: has no contact, so no contact-angle statistics")
    length = np.asarray(colony.length, dtype=np.float64) / d
    angle = net.angle
    q = np.quantile(length, [0.1, 0.5, 0.9])
    qa = np.quantile(angle, [0.1, 0.5])
    out = {
        "length_mean": float(length.mean()), "length_std": float(length.std()),
        "length_q10": float(q[0]), "length_q50": float(q[1]), "length_q90": float(q[2]),
        "contacts_mean": float(net.contact_number.mean()),
        "angle_mean": float(angle.mean()), "angle_frac90": float(np.mean(angle > 0.9)),
        "angle_q10": float(qa[0]), "angle_q50": float(qa[1]),
    }
    memberships = {}
    for m in MAPPINGS:
        for ct in cts:
            reps = 1 if m == "heaviside" else int(linear_repeats)
            part = _best(detect_communities(net, m, ct, repeats=reps, seed=seed))
            memberships[(m, float(ct))] = part.membership
            mean_size, cell_size = _domain_stats(part.membership)
            out[f"{m}_{_ct_label(ct)}_mean_size"] = float(mean_size)
            out[f"{m}_{_ct_label(ct)}_cell_size"] = cell_size
    if not with_histograms:
        return out
    key = (HIST_DOMAINS[0], float(HIST_DOMAINS[1]))
    if key not in memberships:
        memberships[key] = _best(detect_communities(net, key[0], key[1], repeats=linear_repeats,
                                                    seed=seed)).membership
    return out, colony_histograms(length, net.contact_number, angle, memberships[key])


def colony_histograms(length, contacts, angle, membership) -> dict[str, list[int]]:
    """Counts on :data:`HIST_BINS`: cell lengths, contact numbers, contact angles, and
    domain sizes (one count per domain) of the ``HIST_DOMAINS`` partition."""
    sizes = np.bincount(np.asarray(membership))
    sizes = sizes[sizes > 0]
    data = {"length": length, "contacts": contacts, "angle": angle, "domain_size": sizes}
    return {k: np.histogram(np.clip(v, HIST_BINS[k][0], HIST_BINS[k][-1]), HIST_BINS[k])[0].astype(int).tolist()
            for k, v in data.items()}


def ensemble_summary(per_seed: list[dict]) -> tuple[dict, dict]:
    """Mean and spread (std across seeds, ddof = 1; 0 for one seed) of each statistic."""
    names = list(per_seed[0])
    arr = np.array([[s[n] for n in names] for s in per_seed], dtype=np.float64)
    mean = arr.mean(axis=0)
    spread = arr.std(axis=0, ddof=1) if len(per_seed) > 1 else np.zeros(len(names))
    return dict(zip(names, mean.tolist())), dict(zip(names, spread.tolist()))


def spread_floor(real_value: float, spread: float, floor_rel: float = FLOOR_REL,
                 floor_abs: float = FLOOR_ABS) -> float:
    """sigma = max(spread, floor_rel |real|, floor_abs)."""
    return max(float(spread), floor_rel * abs(float(real_value)), floor_abs)


def distance(ensembles: list[list[dict]], reals: list[dict], names=None, *, floor_rel: float = FLOOR_REL,
             floor_abs: float = FLOOR_ABS) -> float:
    """The calibration distance D (module docstring).

    ``ensembles[r]`` is the list of per-seed statistics grown to real colony r's N and
    ``reals[r]`` that colony's statistics; ``names`` (default: the real's keys) the
    statistics compared. Returns ``inf`` if any statistic is not finite.
    """
    if len(ensembles) != len(reals) or not reals:
        raise InputError(f"distance: {len(ensembles)} ensembles for {len(reals)} real colonies")
    total = 0.0
    for ens, real in zip(ensembles, reals):
        keys = list(names) if names is not None else list(real)
        mean, spread = ensemble_summary(ens)
        terms = [((mean[k] - real[k]) / spread_floor(real[k], spread[k], floor_rel, floor_abs)) ** 2 for k in keys]
        total += sum(terms) / len(keys)
    d = total / len(reals)
    return d if math.isfinite(d) else math.inf
