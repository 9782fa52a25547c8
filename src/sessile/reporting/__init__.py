"""Reporting on top of the analysis library: :mod:`.pipeline` (``analyze_colony`` and
``analyze_trajectory``: contacts -> mappings -> communities -> measures, the tables),
:mod:`.summary` (per-partition measures and their summary over repeats) and
:mod:`.report` (an analysis folder's data files; the figures are drawn by
:mod:`sessile.viz.report`). The study (:mod:`sessile.study`) builds on this layer.
"""
