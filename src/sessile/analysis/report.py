"""Write an :class:`~sessile.analysis.pipeline.AnalysisResult` to a folder: tables,
resolved configuration, and figures (PNG and PDF).

Layout of ``out_dir``::

    domains.csv    one row per cell, mapping, c_t and repeat
    repeats.csv    one row per partition (mapping, c_t, repeat) with its measures
    summary.csv    one row per mapping and c_t
    config.toml    the resolved [analysis] section; `sessile analyze --config` reads it back
    run.json       input file and frame, sessile version, timings, representative c_t
    figures/       colony_orientation, colony_domains_<mapping>_ct<c_t>,
                   consensus_<mapping>_ct<c_t>, g_r, c2_r, s_r, eta_r, contact_angle,
                   and, with several c_t, summary_<measure> against c_t
"""
from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import tomli_w
from matplotlib.figure import Figure
from scipy import sparse

from .. import __version__
from ..errors import InputError
from ..viz.figures import (
    colony_figure, consensus_matrix_figure, contact_angle_figure, pair_correlation_figure, packing_figure,
    radial_distribution_figure, radial_order_figure, save_figure,
)

if TYPE_CHECKING:  # pragma: no cover
    from .pipeline import AnalysisResult

__all__ = ["CONSENSUS_MAX_PIXELS", "consensus_image", "summary_figure", "write_outputs"]

log = logging.getLogger(__name__)

#: The consensus figure shows at most this many rows and columns; larger colonies are
#: shown as block means (a 1e4-cell matrix has 1e8 entries, more than any screen or PDF).
CONSENSUS_MAX_PIXELS = 1000

#: Summary measures drawn against c_t: column stem, axis label.
SUMMARY_PLOTS = (
    ("S_sigma", r"domain nematic order $S_\sigma$ (eq 4.11)"),
    ("silhouette", "silhouette index C (eq 4.18)"),
    ("domain_size", r"mean domain size $N_\sigma$ [cells]"),
    ("r_sigma", r"enclosing radius $r_\sigma$ [d] (eq 4.20)"),
)


def consensus_image(matrix, order, max_size: int = CONSENSUS_MAX_PIXELS) -> np.ndarray:
    """The consensus matrix in ``order`` (RCM) as a dense (B, B) image, B = min(N, max_size).

    For N <= max_size it is exactly ``P[order][:, order]``. Otherwise cells are grouped in
    order into B nearly equal consecutive blocks and each pixel is the mean of P over its
    block pair, computed from the sparse entries (never an N x N array).
    """
    coo = sparse.coo_array(matrix)
    n = coo.shape[0]
    order = np.asarray(order, dtype=np.int64)
    if coo.shape != (n, n) or order.shape != (n,):
        raise InputError(f"order: expected a permutation of the {n} cells, got shape {order.shape}")
    position = np.empty(n, dtype=np.int64)
    position[order] = np.arange(n)
    rows, cols = position[coo.row], position[coo.col]
    if n <= max_size:
        image = np.zeros((n, n))
        np.add.at(image, (rows, cols), coo.data)
        return image
    b = int(max_size)
    block = np.arange(n) * b // n          # block of each ordered position
    sizes = np.bincount(block, minlength=b).astype(np.float64)
    sums = np.bincount(block[rows] * b + block[cols], weights=coo.data, minlength=b * b).reshape(b, b)
    return sums / np.outer(sizes, sizes)


def summary_figure(summary, column: str, ylabel: str) -> Figure:
    """``<column>_mean`` against c_t, one line per mapping, error bars ``<column>_std``."""
    fig = Figure(figsize=(5, 3.6), layout="constrained")
    ax = fig.add_subplot()
    for name, rows in summary.groupby("mapping", sort=False):
        rows = rows.sort_values("ct")
        ax.errorbar(rows["ct"], rows[f"{column}_mean"], yerr=rows[f"{column}_std"], marker="o", ms=3,
                    capsize=2, label=str(name))
    ax.set_xlabel("threshold contact angle $c_t$")
    ax.set_ylabel(ylabel)
    ax.legend()
    return fig


def _ct_tag(ct: float) -> str:
    return f"ct{ct:g}"


def _figures(result: "AnalysisResult", folder: Path) -> list[Path]:
    colony, net, meas = result.colony, result.network, result.measures
    ct = result.representative_ct
    paths = []

    def save(fig, stem):
        paths.extend(save_figure(fig, folder / stem))

    save(colony_figure(colony, title=f"N = {colony.n}, t = {colony.t:g}"), "colony_orientation")
    for name, (matrix, order) in result.consensus.items():
        best = result.best_partition(name, ct)
        title = f"{name}, $c_t$ = {ct:g}: {best.n_domains} domains (repeat {best.repeat})"
        save(colony_figure(colony, color_by="domain", labels=best.membership, edges=(net.i, net.j), title=title),
             f"colony_domains_{name}_{_ct_tag(ct)}")
        fig = consensus_matrix_figure(consensus_image(matrix, order))
        ax = fig.axes[0]
        ax.images[0].set_extent((0, colony.n, colony.n, 0))
        ax.set_title(f"consensus, {name}, $c_t$ = {ct:g}, {len(result.partitions[(name, ct)])} repeats")
        save(fig, f"consensus_{name}_{_ct_tag(ct)}")
    rdf = meas.radial_distribution
    save(radial_distribution_figure(rdf.r, rdf.g, label=f"{rdf.n_bulk} bulk cells"), "g_r")
    c2 = meas.pair_correlation
    save(pair_correlation_figure(c2.r, c2.c2, c2.zero_crossing, label=f"zero at {c2.zero_crossing:.3g} d"), "c2_r")
    save(radial_order_figure(meas.radial_order.r, meas.radial_order.value), "s_r")
    save(packing_figure(meas.radial_packing.r, meas.radial_packing.value), "eta_r")
    bulk_angles = meas.contacts.angle
    angles, which = (bulk_angles, "bulk contacts") if bulk_angles.size else (net.angle, "all contacts")
    with np.errstate(invalid="ignore", divide="ignore"):  # no contacts: an empty histogram, not a warning
        save(contact_angle_figure(angles, label=f"{which} ({angles.size})"), "contact_angle")
    if result.summary["ct"].nunique() > 1:
        for column, ylabel in SUMMARY_PLOTS:
            save(summary_figure(result.summary, column, ylabel), f"summary_{column}")
    return paths


def _config_toml(result: "AnalysisResult") -> str:
    data = {k: v for k, v in result.config.model_dump().items() if v is not None}
    return tomli_w.dumps({"analysis": data})


def write_outputs(result: "AnalysisResult", out_dir) -> list[Path]:
    """Write ``domains.csv``, ``repeats.csv``, ``summary.csv``, ``config.toml``,
    ``run.json`` and the figures (PNG + PDF, in ``figures/``) into ``out_dir``
    (created if missing). Returns the paths written."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"out: {out} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, table in (("domains", result.domains), ("repeats", result.repeats), ("summary", result.summary)):
        path = out / f"{name}.csv"
        table.to_csv(path, index=False)
        paths.append(path)
    (out / "config.toml").write_text(_config_toml(result))
    paths.append(out / "config.toml")
    paths.extend(_figures(result, out / "figures"))
    run = {"sessile_version": __version__, "source": result.source, "representative_ct": result.representative_ct,
           "timings_s": result.timings, "files": [str(p.relative_to(out)) for p in paths]}
    (out / "run.json").write_text(json.dumps(run, indent=2, default=str) + "\n")
    paths.append(out / "run.json")
    log.info("wrote %d files to %s", len(paths), out)
    return paths
