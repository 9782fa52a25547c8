"""Write an :class:`~sessile.analysis.pipeline.AnalysisResult` to a folder: domain
memberships, tables, resolved configuration, and figures (PNG; PDF on request).

Layout of ``out_dir``::

    domains.h5     domain labels: one (repeats, N) int32 array per mapping and c_t,
                   at ``/<mapping>/<c_t>``, and the cell ids at ``/id`` (docs/file-format.md)
    domains.csv    only with ``csv=True`` (``--csv``): one row per cell, mapping, c_t and repeat
    repeats.csv    one row per partition (mapping, c_t, repeat) with its measures
    summary.csv    one row per mapping and c_t
    config.toml    the resolved [analysis] section; `sessile analyze --config` reads it back
    run.json       input file and frame, sessile version, timings, representative c_t
    figures/       colony_orientation, colony_domains_<mapping>_ct<c_t>,
                   consensus_<mapping>_ct<c_t>, g_r, c2_r, s_r, eta_r, contact_angle,
                   and, with several c_t, summary_<measure> against c_t; PNG, and PDF
                   too with ``pdf=True`` (``--pdf``); none with ``figures=False``
    .sessile-manifest.json   every file this analysis writes (kept up to date as it goes)
    COMPLETE       written last: the folder holds one whole analysis

Every file is written under a temporary name and renamed into place when complete. A folder
is complete only if it has ``COMPLETE``. Writing into a folder that holds an earlier analysis
first removes ``COMPLETE``, then the earlier analysis's files (those its manifest lists, or
for a folder older than manifests the fixed names above); other files are never touched.
"""
from __future__ import annotations

import contextlib
import json
import logging
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import tomli_w
from matplotlib.figure import Figure
from scipy import sparse

from .. import __version__
from ..errors import InputError
from ..io.safe import atomic_path, check_output_folder, same_file, temp_name
from ..viz.figures import (
    colony_figure, consensus_matrix_figure, contact_angle_figure, pair_correlation_figure, packing_figure,
    fixed_axes, radial_distribution_figure, radial_order_figure, save_figure,
)

if TYPE_CHECKING:  # pragma: no cover
    from .pipeline import AnalysisResult

__all__ = ["CONSENSUS_MAX_PIXELS", "MANIFEST", "MARKER", "DOMAINS_FORMAT", "consensus_image", "summary_figure",
           "write_outputs", "write_domains_h5", "read_domains_h5", "ct_key", "previous_analysis", "check_analysis_folder"]

#: ``format`` attribute of domains.h5, and its version.
DOMAINS_FORMAT = "sessile-domains"
DOMAINS_VERSION = 1

#: The list of files an analysis folder holds, updated before each file is written.
MANIFEST = ".sessile-manifest.json"
#: Written last: an analysis folder without it is incomplete (a killed or failed analysis).
MARKER = "COMPLETE"
#: Files of an analysis folder written before manifests existed.
_FIXED = ("domains.csv", "domains.h5", "repeats.csv", "summary.csv", "config.toml", "run.json")

log = logging.getLogger(__name__)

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


def _figures(result: "AnalysisResult", folder: Path, writer: "_FolderWriter") -> list[Path]:
    colony, net, meas = result.colony, result.network, result.measures
    ct = result.representative_ct
    paths = []

    def save(fig, stem):
        paths.extend(writer.figure(fig, folder / stem))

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


def _safe_relative(out: Path, name) -> Path | None:
    """``out / name`` for a manifest entry that stays inside ``out`` (None otherwise)."""
    rel = Path(str(name))
    if rel.is_absolute() or ".." in rel.parts or not rel.parts:
        return None
    return out / rel


def previous_analysis(out_dir) -> list[Path]:
    """The existing files of an earlier analysis in ``out_dir``: those its manifest lists
    (temporary names included), else those its ``run.json`` lists, plus the fixed names and
    the marker. Never a file sessile did not write."""
    out = Path(out_dir)
    if not out.is_dir():
        return []
    names: list[str] = []
    for source, key in ((out / MANIFEST, "files"), (out / "run.json", "files")):
        try:
            data = json.loads(source.read_text())
            listed = data.get(key, []) if isinstance(data, dict) else []
            names += [str(n) for n in listed if isinstance(n, str)]
        except (OSError, ValueError, UnicodeDecodeError):
            pass
    names += [*_FIXED, MARKER, MANIFEST]
    found = []
    for name in dict.fromkeys(names):
        path = _safe_relative(out, name)
        if path is not None and (path.is_file() or path.is_symlink()):
            found.append(path)
    return found


def check_analysis_folder(out_dir, *, overwrite: bool = False, inputs=(), what: str = "--out") -> Path:
    """Check that ``out_dir`` may receive an analysis: a missing or existing folder, and, when
    it holds an earlier analysis, ``overwrite`` given and no input among its files."""
    out = check_output_folder(out_dir, what=what)
    old = previous_analysis(out)
    for source in inputs:
        if source is not None and any(same_file(source, p) for p in old):
            raise InputError(f"{what}: {out} holds the input {source} among an earlier analysis's files; "
                             "choose another folder")
    if old and not overwrite:
        raise InputError(f"{what}: {out} holds an earlier analysis; give --overwrite to replace it")
    return out


class _FolderWriter:
    """Writes the files of one analysis into ``out``: each is listed in the manifest first,
    then written under a temporary name and renamed into place."""

    def __init__(self, out: Path, pdf: bool = False):
        self.out = out
        self.listed: list[str] = []
        self.exts = (".png", ".pdf") if pdf else (".png",)

    def _list(self, *paths: Path) -> None:
        self.listed += [str(p.relative_to(self.out)) for p in paths]
        text = json.dumps({"format": "sessile-analysis-manifest", "files": self.listed}, indent=1) + "\n"
        with atomic_path(self.out / MANIFEST) as tmp:
            tmp.write_text(text)

    def file(self, name: str, write) -> Path:
        path = self.out / name
        self._list(path, temp_name(path))
        with atomic_path(path) as tmp:
            write(tmp)
        return path

    def figure(self, fig, stem: Path) -> list[Path]:
        stem.parent.mkdir(parents=True, exist_ok=True)
        tmp_stem = temp_name(stem)
        finals = [stem.with_name(stem.name + ext) for ext in self.exts]
        temps = [tmp_stem.with_name(tmp_stem.name + ext) for ext in self.exts]
        self._list(*finals, *temps)
        try:
            written = save_figure(fig, tmp_stem) if len(self.exts) == 1 else save_figure(fig, tmp_stem, ("png", "pdf"))
            for src, dst in zip(written, finals):
                os.replace(src, dst)
        finally:
            for t in temps:
                with contextlib.suppress(OSError):
                    t.unlink()
        return finals


def _clear(out: Path) -> None:
    """Remove an earlier analysis from ``out``: the marker first, then its listed files, then
    the manifest, and ``figures/`` if that leaves it empty."""
    old = previous_analysis(out)
    with contextlib.suppress(FileNotFoundError):
        (out / MARKER).unlink()
    for path in old:
        if path.name not in (MARKER, MANIFEST):
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
    with contextlib.suppress(FileNotFoundError):
        (out / MANIFEST).unlink()
    with contextlib.suppress(OSError):
        (out / "figures").rmdir()  # only when empty
    if old:
        log.info("%s: removed %d file(s) of an earlier analysis", out, len(old))


def ct_key(ct: float) -> str:
    """The name of c_t in domains.h5: up to 10 significant digits (``0.96`` -> ``"0.96"``;
    ``--ct`` values are rounded to 10 decimals, so two analysed c_t never share a name)."""
    return f"{float(ct):.10g}"


def write_domains_h5(result: "AnalysisResult", path) -> None:
    """Write the domain labels of every partition of ``result`` to the HDF5 file ``path``.

    Layout: ``/id`` (N,) int64 cell ids (the colony's ``id``, in its row order); for each
    mapping and c_t a dataset ``/<mapping>/<c_t>`` (c_t as :func:`ct_key`, e.g.
    ``linear/0.96``) of shape (repeats, N), int32, row r = repeat r, labels 0..K-1 in
    order of first appearance, with attributes ``ct``, ``seed`` (R,), ``quality`` (R,),
    ``algorithm``. Root attributes ``format = "sessile-domains"``, ``version``, ``n_cells``,
    ``datasets`` (the ``mapping/c_t`` names in analysis order).
    Datasets are gzip-compressed (level 1, shuffled). Read one array with
    ``h5py.File(path)["linear/0.96"][()]``.
    """
    import h5py

    n = result.colony.n
    with h5py.File(path, "w") as f:
        f.attrs["format"] = DOMAINS_FORMAT
        f.attrs["version"] = DOMAINS_VERSION
        f.attrs["n_cells"] = n
        f.create_dataset("id", data=np.asarray(result.colony.id, dtype=np.int64))
        f.attrs["datasets"] = [f"{name}/{ct_key(ct)}" for name, ct in result.partitions]
        for (name, ct), parts in result.partitions.items():
            data = np.stack([p.membership for p in parts]).astype(np.int32) if parts else np.empty((0, n), np.int32)
            kw = {"compression": "gzip", "compression_opts": 1, "shuffle": True} if data.size else {}
            ds = f.require_group(str(name)).create_dataset(ct_key(ct), data=data, **kw)
            ds.attrs["ct"] = float(ct)
            ds.attrs["seed"] = np.array([p.seed for p in parts], dtype=np.int64)
            ds.attrs["quality"] = np.array([p.quality for p in parts], dtype=np.float64)
            ds.attrs["algorithm"] = parts[0].algorithm if parts else ""


def read_domains_h5(path):
    """The long-form domains table (``mapping, ct, repeat, seed, id, domain``, as
    ``domains.csv``) from a ``domains.h5`` written by :func:`write_domains_h5`."""
    import h5py
    import pandas as pd

    blocks = []
    with h5py.File(path, "r") as f:
        if f.attrs.get("format") != DOMAINS_FORMAT:
            raise InputError(f"{path}: not a sessile domains file (format attribute missing)")
        ids = f["id"][()]
        for key in f.attrs["datasets"]:
            name = str(key).rsplit("/", 1)[0]
            ds = f[str(key)]
            data = ds[()]
            r, n = data.shape
            blocks.append(pd.DataFrame({
                "mapping": name, "ct": float(ds.attrs["ct"]), "repeat": np.repeat(np.arange(r), n),
                "seed": np.repeat(ds.attrs["seed"], n), "id": np.tile(ids, r),
                "domain": data.reshape(-1).astype(np.int64)}))
    return pd.concat(blocks, ignore_index=True) if blocks else pd.DataFrame(
        columns=["mapping", "ct", "repeat", "seed", "id", "domain"])


def write_outputs(result: "AnalysisResult", out_dir, *, overwrite: bool = True, csv: bool = False,
                  pdf: bool = False, figures: bool = True) -> list[Path]:
    """Write ``domains.h5``, ``repeats.csv``, ``summary.csv``, ``config.toml``,
    ``run.json`` and the figures (PNG, in ``figures/``) into ``out_dir`` (created if
    missing), then ``COMPLETE``. Returns the paths written.

    ``csv``: also write the long-form ``domains.csv`` (2.4 M rows for a 4,000-cell
    sweep); ``pdf``: each figure also as PDF; ``figures=False``: no figures.
    A folder holding an earlier analysis is refused unless ``overwrite`` (the Python
    default); with it, the earlier analysis's files are removed first (only those).
    """
    from .pipeline import gc_frozen

    with gc_frozen():
        return _write_outputs(result, out_dir, overwrite=overwrite, csv=csv, pdf=pdf, figures=figures)


def _write_outputs(result, out_dir, *, overwrite, csv, pdf, figures) -> list[Path]:
    out = check_analysis_folder(out_dir, overwrite=overwrite, what="out")
    out.mkdir(parents=True, exist_ok=True)
    _clear(out)
    writer = _FolderWriter(out, pdf=pdf)
    paths = [writer.file("domains.h5", lambda tmp: write_domains_h5(result, tmp))]
    tables = [("repeats", result.repeats), ("summary", result.summary)]
    if csv:
        tables.insert(0, ("domains", result.domains))
    for name, table in tables:
        paths.append(writer.file(f"{name}.csv", lambda tmp, table=table: table.to_csv(tmp, index=False)))
    toml_text = _config_toml(result)
    paths.append(writer.file("config.toml", lambda tmp: tmp.write_text(toml_text)))
    if figures:
        paths.extend(_figures(result, out / "figures", writer))
    run = {"sessile_version": __version__, "source": result.source, "representative_ct": result.representative_ct,
           "timings_s": result.timings, "files": [str(p.relative_to(out)) for p in paths]}
    run_text = json.dumps(run, indent=2, default=str) + "\n"
    paths.append(writer.file("run.json", lambda tmp: tmp.write_text(run_text)))
    marker = f"complete: {len(paths)} files, sessile {__version__}\n"
    writer.file(MARKER, lambda tmp: tmp.write_text(marker))
    log.info("wrote %d files to %s", len(paths), out)
    return paths
