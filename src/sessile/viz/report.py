"""The figures of an analysis (thesis chapter 5), and the writer that puts them in its folder.

The analysis layer (:mod:`sessile.analysis`) computes and hands over data; this module
draws it. :func:`analysis_figures` lists the standard figures of an
:class:`~sessile.reporting.pipeline.AnalysisResult` as (stem, builder) pairs, built only
when drawn; :func:`write_outputs` writes the analysis folder
(:func:`sessile.reporting.report.write_outputs`) with these figures. ``sessile analyze``
uses it, and ``sessile.write_outputs`` is this function.

Figures (stems, in ``figures/``): colony_orientation, colony_domains_<mapping>_ct<c_t>,
consensus_<mapping>_ct<c_t> (at the representative c_t), g_r, c2_r, s_r, eta_r,
contact_angle, and with several c_t summary_<measure> against c_t.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np
from matplotlib.figure import Figure
from scipy import sparse

from ..reporting import report as _outputs
from ..errors import InputError
from .figures import (
    colony_figure, consensus_matrix_figure, contact_angle_figure, fixed_axes, packing_figure,
    pair_correlation_figure, radial_distribution_figure, radial_order_figure,
)

if TYPE_CHECKING:  # pragma: no cover
    from ..reporting.pipeline import AnalysisResult

__all__ = ["CONSENSUS_MAX_PIXELS", "SUMMARY_PLOTS", "consensus_image", "summary_figure", "analysis_figures",
           "write_outputs"]

#: The consensus figure shows at most this many rows and columns; larger colonies are
#: shown as block means (a 1e4-cell matrix has 1e8 entries, more than any screen or PDF).
#: 600 is about the width of its axes in the 150-dpi PNG, so no pixel is lost there.
CONSENSUS_MAX_PIXELS = 600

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
    ax = fixed_axes((5, 3.6))
    fig = ax.figure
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


def _consensus_figure(result: "AnalysisResult", name: str, ct: float) -> Figure:
    matrix, order = result.consensus[name]
    k, n = matrix.shape[0], result.colony.n
    fig = consensus_matrix_figure(consensus_image(matrix, order))
    ax = fig.axes[0]
    ax.images[0].set_extent((0, k, k, 0))
    title = f"consensus, {name}, $c_t$ = {ct:g}, {len(result.partitions[(name, ct)])} repeats"
    if k < n:  # large colonies: the window of cells nearest the centre (AnalysisResult.consensus_cells)
        title += f"\ncentral window of {k} of {n} cells"
    ax.set_title(title)
    return fig


def _domains_figure(result: "AnalysisResult", name: str, ct: float) -> Figure:
    best = result.best_partition(name, ct)
    net = result.network
    title = f"{name}, $c_t$ = {ct:g}: {best.n_domains} domains (repeat {best.repeat})"
    return colony_figure(result.colony, color_by="domain", labels=best.membership, edges=(net.i, net.j), title=title)


def _contact_angle_figure(result: "AnalysisResult") -> Figure:
    bulk_angles = result.measures.contacts.angle
    angles, which = (bulk_angles, "bulk contacts") if bulk_angles.size else (result.network.angle, "all contacts")
    with np.errstate(invalid="ignore", divide="ignore"):  # no contacts: an empty histogram, not a warning
        return contact_angle_figure(angles, label=f"{which} ({angles.size})")


def analysis_figures(result: "AnalysisResult") -> list[tuple[str, Callable[[], Figure]]]:
    """The standard figures of ``result`` as (stem, builder) pairs, in drawing order;
    ``builder()`` draws one and returns its Figure (nothing is drawn before that)."""
    colony, meas = result.colony, result.measures
    ct = result.representative_ct
    rdf, c2 = meas.radial_distribution, meas.pair_correlation
    items = [("colony_orientation", lambda: colony_figure(colony, title=f"N = {colony.n}, t = {colony.t:g}"))]
    for name in result.consensus:
        items.append((f"colony_domains_{name}_{_ct_tag(ct)}", lambda name=name: _domains_figure(result, name, ct)))
        items.append((f"consensus_{name}_{_ct_tag(ct)}", lambda name=name: _consensus_figure(result, name, ct)))
    items += [
        ("g_r", lambda: radial_distribution_figure(rdf.r, rdf.g, label=f"{rdf.n_bulk} bulk cells")),
        ("c2_r", lambda: pair_correlation_figure(c2.r, c2.c2, c2.zero_crossing,
                                                 label=f"zero at {c2.zero_crossing:.3g} d")),
        ("s_r", lambda: radial_order_figure(meas.radial_order.r, meas.radial_order.value)),
        ("eta_r", lambda: packing_figure(meas.radial_packing.r, meas.radial_packing.value)),
        ("contact_angle", lambda: _contact_angle_figure(result)),
    ]
    if result.summary["ct"].nunique() > 1:
        for column, ylabel in SUMMARY_PLOTS:
            items.append((f"summary_{column}", lambda column=column, ylabel=ylabel:
                          summary_figure(result.summary, column, ylabel)))
    return items


def write_outputs(result: "AnalysisResult", out_dir, *, overwrite: bool = True, csv: bool = False,
                  pdf: bool = False, figures: bool = True, processes="auto") -> list[Path]:
    """Write memberships, tables, resolved config and (unless ``figures=False``) the
    standard figures of ``result`` into ``out_dir``, as
    :func:`sessile.reporting.report.write_outputs` documents (``csv``, ``pdf``,
    ``overwrite``, ``processes``). Returns the paths written."""
    return _outputs.write_outputs(result, out_dir, overwrite=overwrite, csv=csv, pdf=pdf,
                                  figures=analysis_figures(result) if figures else None, processes=processes)
