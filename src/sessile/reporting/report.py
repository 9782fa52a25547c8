"""Write an :class:`~sessile.reporting.pipeline.AnalysisResult` to a folder: domain
memberships, tables, resolved configuration, and the figures handed in (PNG; PDF on
request). This module draws nothing and does not import :mod:`sessile.viz`: the figures
come as (stem, builder) pairs, e.g. from :func:`sessile.viz.report.analysis_figures`;
:func:`sessile.viz.report.write_outputs` (what ``sessile analyze`` uses, also
``sessile.write_outputs``) passes them. It writes them with :func:`save_figure`,
in two processes when there are several and the machine has two CPUs.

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
                   too with ``pdf=True`` (``--pdf``); none without ``figures``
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
import signal
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import tomli_w

from .. import __version__
from ..errors import InputError
from ..io.safe import atomic_path, check_output_folder, same_file, temp_name

if TYPE_CHECKING:  # pragma: no cover
    from .pipeline import AnalysisResult

__all__ = ["MANIFEST", "MARKER", "DOMAINS_FORMAT", "PNG_DPI", "save_figure", "write_outputs", "write_domains_h5",
           "read_domains_h5", "previous_analysis", "check_analysis_folder"]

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

#: Resolution of PNG figures [dots per inch].
PNG_DPI = 150


def save_figure(fig, stem, formats=("png",)) -> list[Path]:
    """Write the matplotlib Figure ``fig`` as ``stem.png`` (150 dpi) and, when ``formats``
    has it, ``stem.pdf``; parent folders are created. (Re-exported as
    :func:`sessile.viz.figures.save_figure`.)

    ``stem`` is a path without extension; a dot in it (``c2_ct0.96``) is kept.
    ``formats``: a sequence of ``"png"`` and ``"pdf"`` (default PNG only: a PDF of a
    colony costs more than its PNG). A figure with a layout engine is laid out once and
    saved as laid out (no second drawing pass). Returns the paths, in ``formats`` order.
    """
    stem = Path(stem)
    formats = [str(f).lower().lstrip(".") for f in ([formats] if isinstance(formats, str) else formats)]
    bad = [f for f in formats if f not in ("png", "pdf")]
    if bad or not formats:
        raise InputError(f"formats: expected png and/or pdf, got {formats!r}")
    stem.parent.mkdir(parents=True, exist_ok=True)
    engine = fig.get_layout_engine()
    if engine is not None and type(engine).__name__ != "PlaceHolderLayoutEngine" and hasattr(fig, "_layout_engine"):
        # lay out once and freeze the positions: savefig would otherwise draw twice (a dry
        # draw for the layout, then the real one) and lay out on each draw
        engine.execute(fig)
        fig._layout_engine = None
    paths = []
    for ext in dict.fromkeys(formats):
        path = stem.with_name(f"{stem.name}.{ext}")
        if ext == "png":  # zlib level 1: a third of the encoding time, files ~20 % larger
            fig.savefig(path, dpi=PNG_DPI, pil_kwargs={"compress_level": 1})
        else:
            fig.savefig(path)
        paths.append(path)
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

    def _draw(self, make, tmp_stem: Path) -> None:
        fig = make()
        if len(self.exts) == 1:
            save_figure(fig, tmp_stem)
        else:
            save_figure(fig, tmp_stem, ("png", "pdf"))

    def figures(self, items, processes: int = 1) -> list[Path]:
        """Draw and write each (stem Path, builder) of ``items`` (``builder()`` returns a
        matplotlib Figure). All are listed in the manifest first, written under temporary
        names, and renamed into place once all are written. With ``processes`` > 1 and at
        least :data:`PARALLEL_FIGURES` figures, a forked process draws every second one
        (if it fails, this process draws its share again, so an error is raised here)."""
        plans = []
        for stem, make in items:
            stem.parent.mkdir(parents=True, exist_ok=True)
            tmp_stem = temp_name(stem)
            finals = [stem.with_name(stem.name + ext) for ext in self.exts]
            temps = [tmp_stem.with_name(tmp_stem.name + ext) for ext in self.exts]
            plans.append((make, tmp_stem, finals, temps))
        self._list(*[p for _, _, finals, temps in plans for p in (*finals, *temps)])
        child, theirs, mine = None, [], plans
        try:
            if processes > 1 and len(plans) >= PARALLEL_FIGURES and hasattr(os, "fork"):
                theirs, mine = plans[1::2], plans[0::2]
                child = _fork(lambda: [self._draw(make, tmp) for make, tmp, _, _ in theirs])
            for make, tmp, _, _ in mine:
                self._draw(make, tmp)
            if child is not None:
                _, status = os.waitpid(child, 0)
                child = None
                if status != 0:
                    log.warning("figure process failed (status %d); drawing its %d figures here", status, len(theirs))
                    for make, tmp, _, _ in theirs:
                        self._draw(make, tmp)
            for _, _, finals, temps in plans:
                for src, dst in zip(temps, finals):
                    os.replace(src, dst)
        finally:
            if child is not None:
                with contextlib.suppress(OSError):
                    os.kill(child, signal.SIGKILL)
                    os.waitpid(child, 0)
            for _, _, _, temps in plans:
                for t in temps:
                    with contextlib.suppress(OSError):
                        t.unlink()
        return [p for _, _, finals, _ in plans for p in finals]


#: Fewest figures worth a second drawing process (forking costs ~10 ms, a figure 50-300 ms).
PARALLEL_FIGURES = 4


def _fork(work) -> int:
    """Run ``work()`` in a forked child process; returns its pid (exit status 0 on success).

    The child is forked with SIGINT blocked and ignores it: a Ctrl-C sent to the process
    group is this process's alone, which kills the child (:meth:`figures`)."""
    from ..interrupts import ignore_sigint, sigint_blocked

    pid = -1
    try:
        with sigint_blocked():
            pid = os.fork()
            if pid == 0:  # pragma: no cover - the child's coverage is not collected
                ignore_sigint()
    except BaseException:  # a Ctrl-C held back by the block, raised (in this process) as it ends
        if pid > 0:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        raise
    if pid == 0:  # pragma: no cover
        code = 1
        try:
            work()
            code = 0
        except BaseException:  # noqa: BLE001 - the parent redraws and raises
            pass
        finally:
            os._exit(code)
    return pid


def _processes(processes) -> int:
    if processes == "auto":
        n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
        return min(n, 2)
    if isinstance(processes, bool) or int(processes) != processes or processes < 1:
        raise InputError(f"processes: expected a positive integer or 'auto', got {processes!r}")
    return int(processes)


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


def write_domains_h5(result: "AnalysisResult", path) -> None:
    """Write the domain labels of every partition of ``result`` to the HDF5 file ``path``.

    Layout: ``/id`` (N,) int64 cell ids (the colony's ``id``, in its row order); for each
    mapping and c_t a dataset ``/<mapping>/<c_t>`` (c_t as :func:`~sessile.io.export.ct_key`,
    e.g. ``linear/0.96``) of shape (repeats, N), int32, row r = repeat r, labels 0..K-1 in
    order of first appearance, with attributes ``ct``, ``seed`` (R,), ``quality`` (R,),
    ``algorithm``. Root attributes ``format = "sessile-domains"``, ``version``, ``n_cells``,
    ``datasets`` (the ``mapping/c_t`` names in analysis order).
    Datasets are gzip-compressed (level 1, shuffled). Read one array with
    ``h5py.File(path)["linear/0.96"][()]``.
    """
    import h5py

    from ..io.export import ct_key  # on use: the exporters load pandas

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
                  pdf: bool = False, figures=None, processes="auto") -> list[Path]:
    """Write ``domains.h5``, ``repeats.csv``, ``summary.csv``, ``config.toml``,
    ``run.json`` and the given figures (PNG, in ``figures/``) into ``out_dir`` (created if
    missing), then ``COMPLETE``. Returns the paths written.

    ``figures``: None (none) or an iterable of (stem, builder) pairs, ``stem`` a path
    relative to ``figures/`` without extension and ``builder()`` returning a matplotlib
    Figure (:func:`sessile.viz.report.analysis_figures` gives the standard set;
    :func:`sessile.viz.report.write_outputs` passes it). ``processes``: 1, 2, ... or
    "auto" (two when the machine has two CPUs) for drawing the figures. ``csv``: also
    write the long-form ``domains.csv`` (2.4 M rows for a 4,000-cell sweep); ``pdf``: each
    figure also as PDF. A folder holding an earlier analysis is refused unless
    ``overwrite`` (the Python default); with it, the earlier analysis's files are removed
    first (only those).
    """
    from .pipeline import gc_frozen

    if figures is True:
        raise InputError("figures: pass the figures to draw, e.g. sessile.viz.report.analysis_figures(result), "
                         "or use sessile.viz.report.write_outputs(result, out_dir)")
    n_processes = _processes(processes)
    with gc_frozen():
        return _write_outputs(result, out_dir, overwrite=overwrite, csv=csv, pdf=pdf,
                              figures=list(figures) if figures else [], processes=n_processes)


def _write_outputs(result, out_dir, *, overwrite, csv, pdf, figures, processes) -> list[Path]:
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
        paths.extend(writer.figures([(out / "figures" / str(stem), make) for stem, make in figures], processes))
    run = {"sessile_version": __version__, "source": result.source, "representative_ct": result.representative_ct,
           "timings_s": result.timings, "files": [str(p.relative_to(out)) for p in paths]}
    run_text = json.dumps(run, indent=2, default=str) + "\n"
    paths.append(writer.file("run.json", lambda tmp: tmp.write_text(run_text)))
    marker = f"complete: {len(paths)} files, sessile {__version__}\n"
    writer.file(MARKER, lambda tmp: tmp.write_text(marker))
    log.info("wrote %d files to %s", len(paths), out)
    return paths
