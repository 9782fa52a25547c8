"""Importers for experimental (and exported) colonies: each returns a 2D or 3D
:class:`~sessile.colony.Colony` in reduced units, with only what a microscope gives
(x, u, length, ids and parents where known; velocities zero, ``l_split`` and
``birth_time`` NaN).

- :func:`read_cellprofiler`: CellProfiler per-object output in pixels (see
  :mod:`sessile.io.cellprofiler` for the orientation convention and the length scale).
- :func:`read_csv_colony`: a plain CSV already in cell diameters, e.g. the one written by
  ``sessile export --format csv``.
- :func:`example_k12_path`: the shipped example, two frames of a growing *E. coli* K-12
  micro-colony segmented with CellProfiler (BSD-3-Clause, see ``sessile/data/README.md``).

Bad input raises :class:`~sessile.errors.InputError` with a one-line message naming the
file, the column and the line.
"""
from __future__ import annotations

import logging
import os
from importlib import resources
from pathlib import Path

import numpy as np

from ..checks import check_magnitudes, check_spread
from ..colony import Colony
from ..errors import InputError
from .tables import integer_column, numeric_column, read_table, require_columns, select_frame
from .cellprofiler import (
    CellProfilerFrame, estimate_diameter_px, nearest_axis_distances, read_cellprofiler, read_cellprofiler_frame,
)

__all__ = [
    "read_cellprofiler", "read_cellprofiler_frame", "CellProfilerFrame", "estimate_diameter_px",
    "nearest_axis_distances", "read_csv_colony", "example_k12_path", "EXAMPLE_K12_FILE",
]

logger = logging.getLogger(__name__)

#: File name of the shipped K-12 example inside the package's ``data`` folder.
EXAMPLE_K12_FILE = "k12_cellprofiler_frames_86_89.csv"


def example_k12_path() -> Path:
    """Path of the shipped CellProfiler example (frames 86 to 89 of the Trackrefiner
    K-12 data set: 290, 328, 356 and 409 cells, all 42 columns, rows unchanged, with the
    TrackObjects parent columns that link each frame to the one before).

    Import it with ``read_cellprofiler(example_k12_path())``.
    """
    path = resources.files("sessile").joinpath("data", EXAMPLE_K12_FILE)
    return Path(os.fspath(path))


def read_csv_colony(path, frame: int | None = None) -> Colony:
    """A colony from a plain CSV table in reduced units (one row per cell).

    Columns (header names, any order; others are ignored):

    - ``x, y`` [d], and ``z`` [d] for a 3D colony;
    - ``length`` [d], end-to-end, caps included;
    - the axis: ``ux, uy`` (and ``uz`` in 3D), normalised on import, or in 2D ``angle``
      [degrees, counter-clockwise from +x]; ``ux, uy`` win when both are given;
    - optional ``id`` (integers, unique within a frame; default 0..N-1) and ``parent_id``
      (-1 or empty for none);
    - optional ``frame`` (integers): the rows of one frame are imported; ``frame=None``
      takes the last, a negative value counts from the end;
    - optional ``t`` [sqrt(d/g)], the same on every row of the frame (default 0);
    - optional ``n_cells``, the frame's cell count on each of its rows: a frame with another
      number of rows (a file cut short) is refused.

    This is the layout ``sessile export --format csv`` writes
    (``frame, t, n_cells, id, parent_id, x, y, ux, uy, length``), so an export imports back unchanged.
    """
    path = os.fspath(path)
    table = read_table(path)
    require_columns(table, ["x", "y", "length"], path)
    if "frame" in table.columns:
        frames = integer_column(table, "frame", path)
        chosen = select_frame(frames, frame, "frame", path)
        table = table.iloc[np.flatnonzero(frames == chosen)]
    elif frame is not None and frame != -1:
        raise InputError(f"{path}: has no 'frame' column (it holds one frame), so frame {frame!r} does not exist")
    if "n_cells" in table.columns:
        _check_cell_count(table, path)
    dim = 3 if "z" in table.columns else 2
    coords = ["x", "y", "z"][:dim]
    axis_cols = ["ux", "uy", "uz"][:dim]
    ids = integer_column(table, "id", path) if "id" in table.columns else np.arange(len(table), dtype=np.int64)
    where = (lambda k: f"id {ids[k]}") if "id" in table.columns else None  # noqa: E731
    x = np.column_stack([numeric_column(table, c, path, where=where) for c in coords])
    u = _axis(table, axis_cols, dim, path, where)
    length = numeric_column(table, "length", path, where=where)
    if np.any(length <= 0):
        k = int(np.flatnonzero(length <= 0)[0])
        raise InputError(f"{path}: column 'length' must be positive, got {length[k]} at line {int(table.index[k]) + 2}")
    check_magnitudes(x, length, str(path))
    check_spread(x, length, str(path))
    if np.unique(ids).size != ids.size:
        dup = _first_duplicate(ids)
        raise InputError(f"{path}: column 'id' repeats the value {dup} within one frame")
    if "parent_id" in table.columns:
        parent = integer_column(table, "parent_id", path, missing=-1, where=where)
    else:
        parent = np.full(len(table), -1, dtype=np.int64)
    t = _frame_time(table, path, where)
    logger.debug("%s: imported %d cells in %dD", path, len(table), dim)
    return Colony(x=x, u=u, length=length, id=ids, parent=parent, t=t, step=0, diameter=1.0)


def _check_cell_count(table, path) -> None:
    """The frame's rows must number what its ``n_cells`` column says (written by
    ``sessile export --format csv``); fewer rows mean a file cut short."""
    import pandas as pd

    counts = pd.to_numeric(table["n_cells"], errors="coerce").to_numpy(dtype=np.float64)
    known = counts[np.isfinite(counts)]
    frame = f"frame {table['frame'].iloc[0]}" if "frame" in table.columns and len(table) else "the frame"
    if known.size == 0 or np.any(known != known[0]) or known[0] != np.round(known[0]) or known[0] < 0:
        raise InputError(f"{path}: column 'n_cells' of {frame} is not one non-negative integer "
                         "(the frame's cell count)")
    expected = int(known[0])
    if expected != len(table) or known.size != len(table):
        raise InputError(f"{path}: {frame} has {len(table)} row(s) but its n_cells column says {expected}"
                         f"{' (a row is cut short)' if known.size != len(table) and expected == len(table) else ''}"
                         "; the file is truncated or edited")


def _axis(table, axis_cols, dim, path, where) -> np.ndarray:
    if set(axis_cols) <= set(table.columns):
        u = np.column_stack([numeric_column(table, c, path, where=where) for c in axis_cols])
        zero = np.flatnonzero(np.linalg.norm(u, axis=1) == 0)
        if zero.size:
            k = int(zero[0])
            raise InputError(f"{path}: columns {', '.join(axis_cols)} give a zero axis vector "
                             f"at line {int(table.index[k]) + 2}")
        return u
    if dim == 3:
        missing = next(c for c in axis_cols if c not in table.columns)
        raise InputError(f"{path}: missing column '{missing}' (a 3D colony, with column 'z', needs ux, uy, uz)")
    if "angle" not in table.columns:
        present = [c for c in axis_cols if c in table.columns]
        if present:
            missing = next(c for c in axis_cols if c not in table.columns)
            raise InputError(f"{path}: missing column '{missing}' (column '{present[0]}' is there; "
                             "give ux and uy, or angle)")
        raise InputError(f"{path}: missing column 'angle' (degrees from +x), or columns 'ux' and 'uy'")
    angle = np.deg2rad(numeric_column(table, "angle", path, where=where))
    return np.column_stack([np.cos(angle), np.sin(angle)])


def _frame_time(table, path, where) -> float:
    if "t" not in table.columns:
        return 0.0
    t = numeric_column(table, "t", path, where=where)
    if np.any(t != t[0]):
        k = int(np.flatnonzero(t != t[0])[0])
        raise InputError(f"{path}: column 't' differs within one frame ({float(t[0])!r} and {float(t[k])!r} "
                         f"at line {int(table.index[k]) + 2})")
    return float(t[0])


def _first_duplicate(values: np.ndarray) -> int:
    seen = set()
    for v in values.tolist():
        if v in seen:
            return v
        seen.add(v)
    raise AssertionError("no duplicate")  # pragma: no cover - only called when there is one
