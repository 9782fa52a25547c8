"""Microdomain analysis (thesis chapters 4-5): contact networks, community detection,
measures. The entry points, imported lazily (``from sessile.analysis import ...``):
:func:`analyze_colony`, :func:`analyze_trajectory`, :class:`AnalysisResult`,
:class:`TrajectoryAnalysis` (from :mod:`sessile.reporting.pipeline`, the layer above), and
:func:`write_outputs`, which is :func:`sessile.viz.report.write_outputs` (the analysis
folder with its figures; figures are drawn in :mod:`sessile.viz`, and no module of this
package imports it: this name is resolved on first use, for the callers of the old
``sessile.analysis.write_outputs``).

Module families:

- network construction: :mod:`.contacts` (contact network, contact numbers),
  :mod:`.mappings` (contact-angle mappings J(c));
- community detection: :mod:`.communities` (Leiden, components), :mod:`.louvain`,
  :mod:`.similarity` (NMI, consensus), :mod:`.resampling`;
- geometry and input checks: :mod:`.geometry` (the one colony/network validator, cell
  areas, centre of mass, enclosing circles, bulk mask, radial profiles);
- measures (:mod:`.measures`): order (S, S_sigma, S_r), density (g(r), eta), correlation
  (C2(r), Pearson), contact structure, domains (sizes, radii, silhouette), layers (3D);
- :mod:`.growth` (generation, growth rate), :mod:`.channel` (alignment in a channel);
  test colonies: :mod:`.synthetic`.

The pipeline and its outputs (``pipeline``, ``summary``, ``report``: data files, no
drawing) live one layer up, in :mod:`sessile.reporting`; their old names here are aliases.
"""
from __future__ import annotations

__all__ = ["analyze_colony", "analyze_trajectory", "write_outputs", "AnalysisResult", "TrajectoryAnalysis"]


def __getattr__(name):
    if name == "write_outputs":
        from ..viz.report import write_outputs

        return write_outputs
    if name in __all__:
        from ..reporting import pipeline

        return getattr(pipeline, name)
    raise AttributeError(f"module 'sessile.analysis' has no attribute {name!r}")
