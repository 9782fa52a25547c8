"""Exporters: extended XYZ (OVITO), VTK PolyData XML (ParaView) and CSV.

Every format carries ``id`` and ``parent_id``. Lengths are in cell diameters d, times in
sqrt(d/g). Frames are given as an iterable of ``(frame_index, Colony)`` pairs, so the same
writers serve a whole trajectory or a single colony.

Every file is written under a temporary name in its folder and renamed into place once it is
complete (:func:`sessile.io.safe.atomic_path`), so a killed export never leaves a partial
file. The CSV carries each frame's cell count (``n_cells``) on every row, so that a reader
can tell a frame cut short from a whole one.
"""
from __future__ import annotations

import io
import logging
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd

from ..colony import Colony
from ..errors import InputError
from .safe import atomic_path, check_output

__all__ = ["FORMATS", "orientation_quaternion", "colony_table", "write_csv", "write_extxyz", "write_vtp",
           "write_vtp_series", "export_trajectory"]

log = logging.getLogger(__name__)

FORMATS = ("extxyz", "vtp", "csv")
_FLOAT = "%.17g"  # enough digits to read every float64 back bit for bit

Frames = Iterable[tuple[int, Colony]]


def _as_3d(a: np.ndarray) -> np.ndarray:
    """(N, 2) or (N, 3) -> (N, 3), padding z = 0 in 2D."""
    return a if a.shape[1] == 3 else np.column_stack([a, np.zeros(len(a))])


def orientation_quaternion(u: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions (x, y, z, w) that rotate the body z axis (0, 0, 1) onto u.

    ``u`` is (N, 2) or (N, 3) unit axes (2D axes lie in the z = 0 plane). This is the shortest
    rotation: axis z × u, half-angle form q = (z × u, 1 + z·u) / |...|; for u = -z (no unique
    shortest rotation) a half turn about x is used. OVITO's spherocylinders lie along body z.
    """
    u3 = _as_3d(np.asarray(u, dtype=np.float64))
    q = np.column_stack([-u3[:, 1], u3[:, 0], np.zeros(len(u3)), 1.0 + u3[:, 2]])
    norm = np.linalg.norm(q, axis=1)
    flipped = norm < 1e-12
    q[flipped] = (1.0, 0.0, 0.0, 0.0)
    norm[flipped] = 1.0
    return q / norm[:, None]


def colony_table(colony: Colony, frame: int = 0) -> pd.DataFrame:
    """One row per cell: frame, t, n_cells, id, parent_id, x, y, [z], ux, uy, [uz], length
    (``n_cells``: the number of cells of the frame, the same on each of its rows)."""
    axes = "xyz"[: colony.dim]
    cols = {"frame": np.full(colony.n, frame, dtype=np.int64), "t": np.full(colony.n, colony.t),
            "n_cells": np.full(colony.n, colony.n, dtype=np.int64), "id": colony.id, "parent_id": colony.parent}
    cols.update({a: colony.x[:, i] for i, a in enumerate(axes)})
    cols.update({f"u{a}": colony.u[:, i] for i, a in enumerate(axes)})
    cols["length"] = colony.length
    return pd.DataFrame(cols)


def write_csv(frames: Frames, path) -> Path:
    """All frames in one CSV, one row per cell and frame (columns of :func:`colony_table`)."""
    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        header = True
        for k, colony in frames:
            colony_table(colony, k).to_csv(fh, index=False, header=header, float_format=_FLOAT)
            header = False
        if header:  # no frames: still write the header
            colony_table(Colony(x=np.zeros((0, 2)), u=np.zeros((0, 2)), length=np.zeros(0))).to_csv(fh, index=False)
    return path


def write_extxyz(frames: Frames, path) -> Path:
    """Extended XYZ for OVITO, one block per frame.

    Columns: ``pos`` (3, z = 0 in 2D), ``orientation`` (quaternion x, y, z, w rotating body z
    onto the cell axis), ``aspherical_shape`` (radius d/2, radius d/2, cylinder length l - d),
    ``id``, ``parent_id``. In OVITO choose the "Spherocylinder" shape in the Particles visual
    element. The comment line carries ``Time`` and ``step``.
    """
    path = Path(path)
    props = "Properties=pos:R:3:orientation:R:4:aspherical_shape:R:3:id:I:1:parent_id:I:1"
    with atomic_path(path) as tmp, open(tmp, "w") as fh:
        for k, colony in frames:
            radius = np.full(colony.n, 0.5 * colony.diameter)
            shape = np.column_stack([radius, radius, np.maximum(colony.length - colony.diameter, 0.0)])
            table = pd.DataFrame(np.column_stack([_as_3d(colony.x), orientation_quaternion(colony.u), shape]))
            table["id"], table["parent_id"] = colony.id, colony.parent
            fh.write(f"{colony.n}\n{props} Time={colony.t!r} step={colony.step} frame={k} pbc=\"F F F\"\n")
            table.to_csv(fh, sep=" ", header=False, index=False, float_format=_FLOAT)
    return path


def _data_array(values: np.ndarray, name: str | None, vtk_type: str, components: int = 1) -> str:
    buf = io.StringIO()
    fmt = _FLOAT if vtk_type.startswith("Float") else "%d"
    np.savetxt(buf, np.asarray(values).reshape(len(values), -1), fmt=fmt)
    name_attr = f' Name="{name}"' if name else ""
    return (f'<DataArray type="{vtk_type}"{name_attr} NumberOfComponents="{components}" format="ascii">\n'
            f"{buf.getvalue()}</DataArray>")


def write_vtp(colony: Colony, path) -> Path:
    """One colony as VTK XML PolyData (.vtp) for ParaView.

    Points are the cell centres (z = 0 in 2D), one vertex cell per point; point data:
    ``orientation`` (3-vector axis), ``length`` [d], ``cylinder_length`` l - d [d], ``id``,
    ``parent_id``; field data ``TimeValue`` [sqrt(d/g)]. Draw capsules with a Glyph filter
    (cylinder, oriented by ``orientation``, scaled by ``length``).

    The XML is written by hand: the format is small and documented, and the vtk package is
    not a dependency of sessile.
    """
    path = Path(path)
    n = colony.n
    point_data = "\n".join([
        _data_array(_as_3d(colony.u), "orientation", "Float64", 3),
        _data_array(colony.length, "length", "Float64"),
        _data_array(np.maximum(colony.length - colony.diameter, 0.0), "cylinder_length", "Float64"),
        _data_array(colony.id, "id", "Int64"),
        _data_array(colony.parent, "parent_id", "Int64"),
    ])
    text = f"""<?xml version="1.0"?>
<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" header_type="UInt64">
<PolyData>
<FieldData>
<DataArray type="Float64" Name="TimeValue" NumberOfTuples="1" format="ascii">{colony.t!r}</DataArray>
</FieldData>
<Piece NumberOfPoints="{n}" NumberOfVerts="{n}" NumberOfLines="0" NumberOfStrips="0" NumberOfPolys="0">
<PointData Scalars="length" Vectors="orientation">
{point_data}
</PointData>
<Points>
{_data_array(_as_3d(colony.x), "Points", "Float64", 3)}
</Points>
<Verts>
{_data_array(np.arange(n, dtype=np.int64), "connectivity", "Int64")}
{_data_array(np.arange(1, n + 1, dtype=np.int64), "offsets", "Int64")}
</Verts>
</Piece>
</PolyData>
</VTKFile>
"""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return path


def write_vtp_series(frames: Frames, path) -> list[Path]:
    """Several frames: ``<stem>_<frame>.vtp`` per frame plus a ``<stem>.pvd`` collection
    (with the simulated times) that ParaView opens as a time series. Returns all files."""
    path = Path(path)
    frames = list(frames)
    names = vtp_series_names(path, [k for k, _ in frames])
    written, entries = [], []
    for (k, colony), out in zip(frames, names):
        written.append(write_vtp(colony, out))
        entries.append(f'<DataSet timestep="{colony.t!r}" part="0" file="{out.name}"/>')
    pvd = names[-1]
    with atomic_path(pvd) as tmp:
        tmp.write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n<Collection>\n'
                       + "\n".join(entries) + "\n</Collection>\n</VTKFile>\n")
    return [*written, pvd]


def vtp_series_names(path, indices) -> list[Path]:
    """The files :func:`write_vtp_series` writes for frame ``indices``: one .vtp each, then the .pvd."""
    path = Path(path)
    width = max(4, len(str(max(indices, default=0))))
    return [*(path.with_name(f"{path.stem}_{k:0{width}d}{path.suffix or '.vtp'}") for k in indices),
            path.with_suffix(".pvd")]


def export_trajectory(traj_path, fmt: str, out=None, frame: int | None = None, *,
                      overwrite: bool = True) -> list[Path]:
    """Export frame ``frame`` (all frames if None) of a trajectory file; returns the files written.

    ``fmt`` is one of :data:`FORMATS`; ``out`` defaults to the input name with the format's
    suffix. vtp writes one file per frame (with a frame suffix) when several are exported.
    Every output is checked before anything is written (:func:`sessile.io.safe.check_output`):
    an output that is the input, a folder or a special file is refused, and so is an existing
    file unless ``overwrite`` (the command line's ``--overwrite``; True in the Python API).
    """
    from .trajectory import Trajectory

    if fmt not in FORMATS:
        raise InputError(f"--format: unknown format {fmt!r} (choose one of {', '.join(FORMATS)})")
    traj_path = Path(traj_path)
    out = Path(out) if out is not None else traj_path.with_suffix(f".{fmt}")
    with Trajectory(traj_path) as traj:
        indices = list(range(len(traj))) if frame is None else [traj._check_index(frame)]
        targets = vtp_series_names(out, indices) if fmt == "vtp" and len(indices) != 1 else [out]
        for target in targets:
            check_output(target, overwrite=overwrite, inputs=[traj_path])
        frames = ((k, traj.frame(k)) for k in indices)
        if fmt == "csv":
            files = [write_csv(frames, out)]
        elif fmt == "extxyz":
            files = [write_extxyz(frames, out)]
        elif len(indices) == 1:
            files = [write_vtp(traj.frame(indices[0]), out)]
        else:
            files = write_vtp_series(frames, out)
    log.info("exported %d frame(s) of %s to %s", len(indices), traj_path, ", ".join(map(str, files[:3])))
    return files
