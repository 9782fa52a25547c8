"""Microdomain analysis (thesis chapters 4-5): contact networks, community detection and
the measures of a colony and its partitions.

Module families:

- network construction (:mod:`.network`): :mod:`.network.contacts` (the contact network,
  contact numbers), :mod:`.network.mappings` (contact-angle mappings J(c));
- community detection (:mod:`.detection`): :mod:`.detection.communities` (Leiden,
  components), :mod:`.detection.louvain`, :mod:`.detection.similarity` (NMI, consensus),
  :mod:`.detection.resampling`;
- geometry and input checks: :mod:`.geometry` (the one colony/network validator, cell
  areas, centre of mass, enclosing circles, bulk mask, radial profiles);
- measures (:mod:`.measures`): order (S, S_sigma, S_r), density (g(r), eta), correlation
  (C2(r), Pearson), contact structure, domains (sizes, radii, silhouette), layers (3D);
- :mod:`.growth` (generation, growth rate), :mod:`.channel` (alignment in a channel);
  test colonies: :mod:`.synthetic`.

The names in ``__all__`` are the public API, each importable from here (loaded on first
use, so that importing one module does not load them all) or from its module. The
pipeline that runs them over a colony or a trajectory, and its output files, live one
layer up in :mod:`sessile.reporting.pipeline`; figures in :mod:`sessile.viz`. No module
of this package imports either.
"""
from __future__ import annotations

import importlib

_HOMES = {
    **dict.fromkeys(["channel_alignment_in_time", "channel_profiles", "orientation_order"], ".channel"),
    **dict.fromkeys(["ALGORITHMS", "Partition", "connected_components", "detect_communities", "leiden", "normalised_quality", "signed_quality"], ".detection.communities"),
    **dict.fromkeys(["louvain"], ".detection.louvain"),
    **dict.fromkeys(["ResamplingResult", "permute_angles", "resampled_network_test"], ".detection.resampling"),
    **dict.fromkeys(["CONSENSUS_CELLS", "consensus_matrix", "consensus_order", "consensus_window", "mutual_information", "nmi"], ".detection.similarity"),
    **dict.fromkeys(["Circle", "RadialProfile", "bulk_mask", "cell_area", "centre_of_mass", "checked_colony", "default_margin", "radial_profile", "smallest_enclosing_circle"], ".geometry"),
    **dict.fromkeys(["fitted_growth_rate", "generation", "growth_rate"], ".growth"),
    **dict.fromkeys(["PairCorrelation", "Pearson", "first_zero_crossing", "pearson_correlation", "polar_pair_correlation"], ".measures.correlation"),
    **dict.fromkeys(["PackingFraction", "RadialDistribution", "packing_fraction", "radial_distribution", "radial_packing_fraction"], ".measures.density"),
    **dict.fromkeys(["DomainRadii", "DomainSizes", "Silhouette", "domain_sizes", "enclosing_radius", "silhouette"], ".measures.domains"),
    **dict.fromkeys(["layer_fraction", "layer_summary"], ".measures.layers"),
    **dict.fromkeys(["DomainOrder", "domain_nematic_order", "nematic_order", "radial_nematic_order"], ".measures.order"),
    **dict.fromkeys(["ContactStatistics", "bulk_contact_statistics", "contact_angle_distribution"], ".measures.structure"),
    **dict.fromkeys(["DEFAULT_CONTACT_DISTANCE", "ContactNetwork", "contact_network", "contact_numbers"], ".network.contacts"),
    **dict.fromkeys(["MAPPINGS", "Mapping", "check_ct", "get_mapping", "parse_ct", "register_mapping"], ".network.mappings"),
}

__all__ = [
    # network
    "ContactNetwork", "contact_network", "contact_numbers", "DEFAULT_CONTACT_DISTANCE",
    "Mapping", "MAPPINGS", "get_mapping", "register_mapping", "check_ct", "parse_ct",
    # detection
    "Partition", "ALGORITHMS", "detect_communities", "leiden", "louvain", "connected_components",
    "signed_quality", "normalised_quality", "nmi", "mutual_information", "consensus_matrix", "consensus_order", "consensus_window", "CONSENSUS_CELLS",
    "ResamplingResult", "permute_angles", "resampled_network_test",
    # geometry
    "checked_colony", "cell_area", "centre_of_mass", "Circle", "smallest_enclosing_circle", "default_margin",
    "bulk_mask", "RadialProfile", "radial_profile",
    # measures
    "nematic_order", "DomainOrder", "domain_nematic_order", "radial_nematic_order",
    "RadialDistribution", "radial_distribution", "PackingFraction", "packing_fraction", "radial_packing_fraction",
    "PairCorrelation", "polar_pair_correlation", "first_zero_crossing", "Pearson", "pearson_correlation",
    "ContactStatistics", "bulk_contact_statistics", "contact_angle_distribution",
    "DomainSizes", "domain_sizes", "DomainRadii", "enclosing_radius", "Silhouette", "silhouette",
    "layer_fraction", "layer_summary",
    # growth and channels
    "growth_rate", "generation", "fitted_growth_rate",
    "orientation_order", "channel_profiles", "channel_alignment_in_time",
]


def __getattr__(name):
    if name in _HOMES:
        value = getattr(importlib.import_module(_HOMES[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'sessile.analysis' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
