"""Microdomain analysis (thesis chapters 4-5): contact networks, community detection,
measures. The entry points, imported lazily (``from sessile.analysis import ...``):
:func:`analyze_colony`, :func:`analyze_trajectory`, :func:`write_outputs` (all from
:mod:`sessile.analysis.pipeline`)."""
from __future__ import annotations

__all__ = ["analyze_colony", "analyze_trajectory", "write_outputs", "AnalysisResult", "TrajectoryAnalysis"]


def __getattr__(name):
    if name in __all__:
        from . import pipeline

        return getattr(pipeline, name)
    raise AttributeError(f"module 'sessile.analysis' has no attribute {name!r}")
