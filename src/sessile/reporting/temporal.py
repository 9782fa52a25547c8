"""The data files of a temporal-domain analysis (:mod:`sessile.analysis.temporal`).

:func:`write_temporal_tables` writes, into one folder:

- ``temporal.csv``: long form ``frame, id, domain`` (trajectory frame index, cell id, domain
  id shared across frames);
- ``events.csv``: the events table (:func:`sessile.analysis.temporal_events.domain_events`),
  with an ``event`` column;
- ``lifetimes.csv``: one row per domain (:func:`sessile.analysis.temporal_events.domain_lifetimes`),
  with its ``left_censored`` / ``right_censored`` flags;
- ``survival.csv``: the Kaplan-Meier lifetime distribution of the domains born inside the
  window, right-censored lifetimes as lower bounds
  (:func:`sessile.analysis.temporal_events.lifetime_survival`; ``lifetime`` in sqrt(d/g));
- ``frames.csv``: per analysed frame ``frame, t, n_cells, n_domains, quality, persistence``
  (persistence: from the previous analysed frame; empty in the first);
- ``omega_sweep.csv`` when a sweep table is given (:func:`sessile.analysis.temporal.omega_sweep`).

The figures are drawn by :mod:`sessile.viz.temporal`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import InputError

__all__ = ["TABLES", "frames_table", "write_temporal_tables"]

#: The files :func:`write_temporal_tables` may write.
TABLES = ("temporal.csv", "events.csv", "lifetimes.csv", "survival.csv", "frames.csv", "omega_sweep.csv")


def frames_table(result) -> pd.DataFrame:
    """One row per analysed frame of a TemporalDomains ``result`` (module docstring)."""
    n_domains = [np.unique(result.frame_labels(t)).size for t in range(result.supra.n_frames)]
    return pd.DataFrame({"frame": result.data.frames, "t": result.data.times, "n_cells": result.data.sizes,
                         "n_domains": n_domains, "quality": result.quality,
                         "persistence": np.concatenate([[np.nan], result.persistence])})


def write_temporal_tables(result, out_dir, *, sweep: pd.DataFrame | None = None, overwrite: bool = False,
                          threshold: float | None = None) -> list[Path]:
    """Write the tables of ``result`` into ``out_dir`` (created if missing) and return their
    paths. An existing table is refused unless ``overwrite``; each file is written under a
    temporary name and renamed into place, so a failed write leaves no half table."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: {out} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    from ..analysis.temporal_events import lifetime_survival

    lifetimes = result.lifetimes(threshold)
    tables = {"temporal.csv": result.table(), "events.csv": result.events(threshold), "lifetimes.csv": lifetimes,
              "survival.csv": lifetime_survival(lifetimes), "frames.csv": frames_table(result)}
    if sweep is not None:
        tables["omega_sweep.csv"] = sweep
    existing = [name for name in tables if (out / name).exists()]
    if existing and not overwrite:
        raise InputError(f"--out: {out / existing[0]} exists; give --overwrite to replace it")
    paths = []
    for name, table in tables.items():
        path = out / name
        tmp = out / f".{name}.partial"
        table.to_csv(tmp, index=False)
        tmp.replace(path)
        paths.append(path)
    return paths
