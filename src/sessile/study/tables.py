"""The tidy tables of a study: their names and columns (the contract between the
task graph that fills them and the figures, claims and report that read them).

Every table is a CSV file ``DIR/tables/<name>.csv`` with one row per observation.
Common key columns:

- ``source``: ``"sim"`` (a simulated colony of the ensemble) or ``"real"`` (an imported
  experimental colony);
- ``colony``: the colony's index in the ensemble (0, 1, ...) or the real colony's label
  (e.g. ``"k12_f88"``); in a table holding both, the indices are written as text
  ("0", "1", ...), so compare with ``str(s)``;
- ``frame``: the trajectory frame index (real colonies: their single frame, 0);
- ``t`` [sqrt(d/g)] and ``generation`` g = t alpha / ln 2 (MODEL-NOTES; real colonies:
  log2(N / 2), the generation at which a two-cell seed reaches N);
- ``N``: the number of cells.

Lengths are in cell diameters d, areas in d^2.

Tables
------
colonies
    One row per simulated colony: colony, seed, frames, N_final, t_final.
growth
    N(t) of every simulated colony every 0.05 generation, from its lineage (cells born
    by t minus cells divided by t), for the growth synchrony of Fig 5.2: colony, t,
    generation, N.
frames
    One row per analysed frame (simulated frames of the time series, and real colonies),
    colony-level measures: :data:`FRAME_COLUMNS`.
partitions
    One row per analysed frame x analysis x mapping x c_t, summarised over repeats:
    :data:`PARTITION_KEYS` + the ``*_mean``/``*_std`` columns of
    :func:`sessile.reporting.summary.summarise_repeats` (n_domains, domain_size, r_sigma,
    S_sigma, silhouette, quality), ``nmi_mean`` (mean pairwise NMI of the repeats),
    ``repeats``, and, where the resampled-network test ran (§5.6), ``resamples,
    resample_observed_size_mean, resample_permuted_size_mean, resample_F, resample_p``.
    ``analysis`` is ``"series"`` (every analysed frame: few c_t, few repeats), ``"sweep"``
    (the generations of the sweep figures: the full c_t sweep) or ``"match"`` (the
    simulated frame closest in N to each real colony, and the real colonies: linear at
    the sweep's c_t).
repeats
    One row per partition (repeat): PARTITION_KEYS + repeat, seed, quality, n_domains,
    domain_size, r_sigma, S_sigma, silhouette.
profiles
    Radial and pair functions: source, colony, frame, t, generation, N, quantity, r,
    value, count. ``quantity`` is ``"g"`` (g(r) of the bulk, eq 4.9), ``"C2"`` (C2(r),
    eq 4.19), ``"S_r"`` (radial nematic order, eq 5.2, r from the centre of mass) or
    ``"eta"`` (packing fraction in radial shells, eq 5.1). ``r`` is the bin mid-point
    [d] and ``count`` the number of cells (S_r, eta) or pairs (g, C2) in it.
distributions
    Histograms of bulk quantities (Fig 5.5): source, colony, frame, t, generation, N,
    quantity, lo, hi, count. ``quantity`` is ``"contact_number"`` (integer bins
    [k - 1/2, k + 1/2)) or ``"contact_angle"`` (c = |u_i . u_j| in 50 bins on [0, 1]).
domain_sizes
    Every domain of the best-quality repeat: PARTITION_KEYS + domain, size (cells),
    area (sum of cell areas, d^2), radius (smallest enclosing circle of its centres, d).
    Kept for the series analyses at the series c_t closest to 0.96 (every series
    mapping), for the sweep analyses at the sweep c_t closest to 0.96 (every mapping),
    and for the "match" analyses and real colonies at every sweep c_t (linear only).
nmi
    Pairwise NMI of partitions at the NMI generation (Fig 5.8): source, colony, frame,
    generation, N, ct, mapping_a, mapping_b, value; one row per pair of repeats (for
    mapping_a == mapping_b, the R(R-1)/2 distinct pairs; otherwise all R x R pairs).
reals
    One row per real colony: real (label), N, key (its task key; the imported colony is
    ``DIR/tasks/real/<key>.h5``).
matches
    The simulated frame closest in N to each real colony, per simulated colony (Figs
    5.15-5.16): real, colony, frame, N_real, N_sim. Their analyses are the "match"
    rows of the other tables (one analysis per distinct frame).
memberships
    Domain of every cell for the colony drawings (Fig 5.7): colony, frame, generation,
    mapping, ct, id, domain (best-quality repeat) — for colony 0 at the snapshot
    generations.

Non-tabular data: ``DIR/tables/consensus.npz`` holds the RCM-ordered consensus matrices
(Fig 5.9) as dense arrays averaged down to at most 400 x 400, under keys
``"<mapping>_g<generation>_ct<ct>"``.
"""
from __future__ import annotations

__all__ = ["TABLES", "EXTRA_TABLES", "FRAME_COLUMNS", "PARTITION_KEYS", "FRAME_KEYS"]

#: Columns that identify an analysed frame.
FRAME_KEYS = ("source", "colony", "frame", "t", "generation", "N")

#: Colony-level measures of one analysed frame (table ``frames``).
FRAME_COLUMNS = FRAME_KEYS + (
    "n_contacts", "contact_number_mean", "n_bulk", "bulk_contact_number_mean", "contact_angle_mean",
    "parallel_fraction", "S", "C2_zero_crossing", "packing_fraction_mean", "bulk_packing_fraction_mean",
    "bulk_S_r", "edge_S_r", "colony_radius", "bulk_margin",
)

#: Columns that identify one partition setting (tables partitions, repeats, domain_sizes).
PARTITION_KEYS = FRAME_KEYS + ("analysis", "mapping", "ct")

#: Table names, in the order they are written.
TABLES = ("colonies", "growth", "frames", "partitions", "repeats", "profiles", "distributions",
          "domain_sizes", "nmi", "memberships")

#: Tables of the colonies themselves: the real colonies and the frames matched to them.
EXTRA_TABLES = ("reals", "matches")
