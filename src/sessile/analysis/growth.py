"""Generation and growth rate of a colony, once for the whole package (MODEL-NOTES: the
generation g = t alpha / ln 2 is shown next to N wherever a simulated time is).

``sessile analyze``, ``sessile render``, :func:`sessile.reporting.pipeline.analyze_trajectory`
and the Python API all use these, so their tables agree. Units: t in sqrt(d/g), the growth
rate alpha in 1/sqrt(d/g) (elongation rate dl/dt = alpha l, thesis §2.3).
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import InputError

__all__ = ["growth_rate", "generation", "insert_generation", "fitted_growth_rate"]


def growth_rate(source) -> float | None:
    """The growth rate alpha of the simulation that wrote ``source`` (a
    :class:`~sessile.io.trajectory.Trajectory`, a path to one, or its config dict);
    for an imported file the rate fitted to its N(t) (its ``growth_rate`` attribute, in the
    file's time unit), None when it has none; None when the config has no rate."""
    from ..io.trajectory import Trajectory

    if isinstance(source, dict):
        config, imported = source, False
    elif isinstance(source, Trajectory):
        config, imported = source.config or {}, bool(source.attrs.get("source"))
    else:
        with Trajectory(source) as traj:
            return growth_rate(traj)
    if imported:
        # an imported time-lapse stores the rate fitted to its N(t) (sessile import masks)
        rate = source.attrs.get("growth_rate")
        return float(rate) if rate else None
    rate = (config.get("growth") or {}).get("rate")
    return float(rate) if rate else None


def generation(t, rate: float | None):
    """Generation g = t alpha / ln 2 (a float or array like ``t``); NaN when ``rate`` is None."""
    if rate is None:
        return np.nan * np.asarray(t, dtype=np.float64) if np.ndim(t) else math.nan
    return np.asarray(t, dtype=np.float64) * float(rate) / math.log(2) if np.ndim(t) else float(t) * rate / math.log(2)


def insert_generation(table, rate: float | None, t_column: str = "t"):
    """Insert the column ``generation`` right after ``t_column`` of the DataFrame ``table``
    (in place; returned too). Nothing is inserted when ``rate`` is None (imported colonies)."""
    if rate is None or t_column not in table.columns:
        return table
    if "generation" in table.columns:
        table["generation"] = generation(table[t_column].to_numpy(), rate)
    else:
        table.insert(int(table.columns.get_loc(t_column)) + 1, "generation",
                     generation(table[t_column].to_numpy(), rate))
    return table


def fitted_growth_rate(t, n) -> float:
    """Colony growth rate fitted to cell counts: the least-squares slope of ln N against t
    [1/sqrt(d/g)], from at least two frames with N > 0 at distinct times. For exponential
    growth N ~ e^(alpha t) it estimates alpha (the doubling time is ln 2 / slope)."""
    t = np.asarray(t, dtype=np.float64).ravel()
    n = np.asarray(n, dtype=np.float64).ravel()
    if t.shape != n.shape:
        raise InputError(f"n: expected one cell count per time, got {n.size} counts for {t.size} times")
    ok = np.isfinite(t) & np.isfinite(n) & (n > 0)
    if ok.sum() < 2 or np.ptp(t[ok]) == 0:
        raise InputError("t: a growth-rate fit needs at least two frames with cells at distinct times")
    slope, _ = np.polyfit(t[ok], np.log(n[ok]), 1)
    return float(slope)
