"""Shared helpers of the experimental importers: read a CSV table, check columns, pick a frame,
and write frame numbers as ranges (also used by ``sessile info``).

Every failure is an :class:`~sessile.errors.InputError` whose one-line message names the
file, the column and, for bad values, the line of the file (1-based, the header is line 1).
"""
from __future__ import annotations

import os

import numpy as np
import pandas as pd

from ..errors import InputError

__all__ = ["read_table", "require_columns", "numeric_column", "integer_column", "select_frame", "format_frames"]


def read_table(path) -> pd.DataFrame:
    """Read a comma-separated table with a header line into a DataFrame of raw values.

    Blank lines are kept as rows while reading (so that ``index + 2`` is the file line of
    a row) and then dropped. Column names are stripped of surrounding white space.
    """
    path = os.fspath(path)
    try:
        table = pd.read_csv(path, skip_blank_lines=False, low_memory=False)
    except pd.errors.EmptyDataError:
        raise InputError(f"{path}: the file is empty (expected a CSV header line)") from None
    except pd.errors.ParserError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "parse error"
        raise InputError(f"{path}: not a readable CSV table ({first})") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text CSV file (it could not be decoded as UTF-8)") from None
    table.columns = [str(c).strip() for c in table.columns]
    table = table.dropna(how="all")
    if table.empty:
        raise InputError(f"{path}: the table has a header but no data rows")
    return table


def line_of(table: pd.DataFrame, position: int) -> int:
    """File line (1-based, header = line 1) of the row at ``position`` of ``table``."""
    return int(table.index[position]) + 2


def require_columns(table: pd.DataFrame, columns, path, what: str = "") -> None:
    """Raise InputError naming the first of ``columns`` that ``table`` lacks."""
    for name in columns:
        if name not in table.columns:
            suffix = f" ({what})" if what else ""
            raise InputError(f"{os.fspath(path)}: missing column '{name}'{suffix}")


def numeric_column(table: pd.DataFrame, name: str, path, allow_nan: bool = False, where=None) -> np.ndarray:
    """Column ``name`` as float64 (N,).

    A value that is not a number raises InputError naming column, value and line; so does
    a NaN/empty value unless ``allow_nan``. ``where(position) -> str`` may add a description
    of the row (e.g. which cell) to the message.
    """
    raw = table[name]
    values = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=np.float64)
    bad_text = np.flatnonzero(np.isnan(values) & raw.notna().to_numpy())
    if bad_text.size:
        k = int(bad_text[0])
        raise InputError(
            f"{os.fspath(path)}: column '{_clip(name)}' has a non-numeric value {_clip(repr(raw.iloc[k]))} "
            f"at line {line_of(table, k)}{_where(where, k)}"
        )
    if not allow_nan:
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            k = int(bad[0])
            raise InputError(
                f"{os.fspath(path)}: column '{name}' is {_describe(values[k])} at line {line_of(table, k)}"
                f"{_where(where, k)} ({bad.size} such row{'s' if bad.size > 1 else ''})"
            )
    return values


def integer_column(table: pd.DataFrame, name: str, path, missing=None, where=None) -> np.ndarray:
    """Column ``name`` as int64 (N,); NaN/empty become ``missing`` (an error when None).

    Non-integral values raise InputError naming column, value and line.
    """
    values = numeric_column(table, name, path, allow_nan=missing is not None, where=where)
    nan = np.isnan(values)
    frac = np.flatnonzero(~nan & ((values != np.round(values)) | (np.abs(values) > 2**62)))
    if frac.size:
        k = int(frac[0])
        raise InputError(
            f"{os.fspath(path)}: column '{name}' must hold integers, got {float(values[k])!r} "
            f"at line {line_of(table, k)}{_where(where, k)}"
        )
    out = np.where(nan, 0.0 if missing is None else float(missing), values)
    return out.astype(np.int64)


def format_frames(frames) -> str:
    """Sorted frame numbers as a short string of ranges, e.g. ``'86-89'`` or ``'0, 5, 10'``."""
    frames = [int(f) for f in frames]
    parts, start, prev = [], None, None
    for f in frames:
        if start is None:
            start = prev = f
        elif f == prev + 1:
            prev = f
        else:
            parts.append(str(start) if start == prev else f"{start}-{prev}")
            start = prev = f
    if start is not None:
        parts.append(str(start) if start == prev else f"{start}-{prev}")
    return ", ".join(parts)


def select_frame(values: np.ndarray, frame, column: str, path) -> int:
    """The frame number to import from the (N,) int frame column ``values``.

    ``frame=None`` takes the last (largest) frame. A value present in the column is taken
    as it is. A negative value not present counts from the end of the sorted frames
    (-1 = last, -2 = the one before), as ``sessile analyze --frame -1`` does. Anything
    else raises InputError listing the available frames.
    """
    available = np.unique(values)
    if frame is None:
        return int(available[-1])
    try:
        wanted = int(frame)
    except (TypeError, ValueError):
        raise InputError(f"frame: expected an integer, got {frame!r}") from None
    if wanted != frame:
        raise InputError(f"frame: expected an integer, got {frame!r}")
    if wanted in available:
        return wanted
    if wanted < 0 and -wanted <= available.size:
        return int(available[wanted])
    raise InputError(
        f"{os.fspath(path)}: frame {wanted} not found in column '{column}'; "
        f"available frames: {format_frames(available)}"
    )


#: Longest value (characters) an error message quotes; a 10 MB cell is cut to this.
VALUE_LIMIT = 80


def _clip(value, limit: int = VALUE_LIMIT) -> str:
    text = " ".join(str(value).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _where(where, k: int) -> str:
    return f" ({where(k)})" if where is not None else ""


def _describe(value: float) -> str:
    if np.isnan(value):
        return "NaN or empty"
    return f"not finite ({value})"
