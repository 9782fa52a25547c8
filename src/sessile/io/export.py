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

import base64
import logging
import zlib
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd

from ..colony import Colony
from ..errors import InputError
from .safe import atomic_path, check_output

__all__ = ["FORMATS", "UNITS", "orientation_quaternion", "orientation_angle", "colony_table", "write_csv",
           "write_extxyz", "write_vtp", "write_vtp_series", "ct_key", "analysis_domains",
           "export_trajectory"]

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


#: Units written into every export header (lengths in cell diameters d, time in sqrt(d/g)).
UNITS = {"length": "d", "time": "sqrt(d/g)", "velocity": "d/sqrt(d/g)", "angular_velocity": "1/sqrt(d/g)",
         "angle": "rad"}
#: The particle type of every cell in extxyz (OVITO's Particle Type, ASE's species).
PARTICLE_TYPE = "Rod"


def orientation_angle(u: np.ndarray) -> np.ndarray:
    """(N,) theta mod pi [rad] in [0, pi): the angle of the axis (its xy projection in 3D)
    to the x axis; a rod's axis has no head, so theta and theta + pi are the same."""
    u = np.asarray(u, dtype=np.float64)
    theta = np.mod(np.arctan2(u[:, 1], u[:, 0]), np.pi)
    theta[theta >= np.pi] = 0.0
    return theta


def _omega3(colony: Colony) -> np.ndarray:
    w = np.asarray(colony.omega, dtype=np.float64).reshape(colony.n, -1)
    return np.column_stack([np.zeros((colony.n, 2)), w[:, :1]]) if w.shape[1] == 1 else w


def write_extxyz(frames: Frames, path, *, domains: dict | None = None) -> Path:
    """Extended XYZ for OVITO and ASE, one block per frame.

    Columns: ``species`` (the particle type ``Rod``), ``pos`` [d] (3, z = 0 in 2D),
    ``orientation`` (quaternion x, y, z, w rotating body z onto the cell axis),
    ``aspherical_shape`` (radius d/2, radius d/2, cylinder length l - d) [d], ``theta``
    (theta mod pi [rad]), ``velo`` [d/sqrt(d/g)] (3), ``omega`` [1/sqrt(d/g)] (3; about z in
    2D), ``id``, ``parent_id``, and with ``domains`` ({frame: (N,) int domain labels in
    the frame's cell order}) ``domain`` (-1 in frames without labels). The comment line
    carries ``Time``, ``step``, ``frame``, ``dimension`` (2 for a colony on the plane z = 0)
    and ``units``. OVITO draws ellipsoids from
    ``aspherical_shape`` until the Particles visual element's shape is set to
    Spherocylinder (docs/file-format.md, "View in OVITO").
    """
    path = Path(path)
    props = ("Properties=species:S:1:pos:R:3:orientation:R:4:aspherical_shape:R:3:theta:R:1:velo:R:3:omega:R:3"
             ":id:I:1:parent_id:I:1" + (":domain:I:1" if domains is not None else ""))
    units = ",".join(f"{k}:{v}" for k, v in UNITS.items())
    with atomic_path(path) as tmp, open(tmp, "w") as fh:
        for k, colony in frames:
            radius = np.full(colony.n, 0.5 * colony.diameter)
            shape = np.column_stack([radius, radius, np.maximum(colony.length - colony.diameter, 0.0)])
            table = pd.DataFrame(np.column_stack([_as_3d(colony.x), orientation_quaternion(colony.u), shape,
                                                  orientation_angle(colony.u), _as_3d(colony.v), _omega3(colony)]))
            table.insert(0, "species", PARTICLE_TYPE)
            table["id"], table["parent_id"] = colony.id, colony.parent
            if domains is not None:
                labels = domains.get(k)
                table["domain"] = np.full(colony.n, -1, np.int64) if labels is None else np.asarray(labels, np.int64)
            fh.write(f"{colony.n}\n{props} Time={colony.t!r} step={colony.step} frame={k} dimension={colony.dim} "
                     f"units=\"{units}\" pbc=\"F F F\"\n")
            table.to_csv(fh, sep=" ", header=False, index=False, float_format=_FLOAT)
    return path


_VTK_TYPES = {"Float64": np.float64, "Float32": np.float32, "Int64": np.int64, "Int32": np.int32,
              "UInt8": np.uint8}


def _data_array(values: np.ndarray, name: str | None, vtk_type: str, components: int = 1) -> str:
    """One DataArray, binary (base64) and zlib-compressed in one block (header UInt64:
    number of blocks, block size, last block size, compressed size); ASCII when empty."""
    data = np.ascontiguousarray(np.asarray(values, dtype=_VTK_TYPES[vtk_type]))
    name_attr = f' Name="{name}"' if name else ""
    if data.size == 0:
        return (f'<DataArray type="{vtk_type}"{name_attr} NumberOfComponents="{components}" format="ascii">'
                "</DataArray>")
    raw = data.tobytes()
    packed = zlib.compress(raw, 6)
    header = np.array([1, len(raw), len(raw), len(packed)], dtype="<u8").tobytes()
    text = base64.b64encode(header).decode() + base64.b64encode(packed).decode()
    return (f'<DataArray type="{vtk_type}"{name_attr} NumberOfComponents="{components}" format="binary">'
            f"{text}</DataArray>")


def write_vtp(colony: Colony, path, *, domains=None) -> Path:
    """One colony as VTK XML PolyData (.vtp) for ParaView: one line segment per cell.

    Each cell is the segment of its axis, from x - (l - d)/2 u to x + (l - d)/2 u [d]
    (two points per cell; z = 0 in 2D). A Tube filter with the point array ``radius``
    (d/2; "Vary Radius: By Absolute Scalar", radius factor 1) draws the cylinders, and a
    Glyph filter of spheres on the points scaled by ``diameter`` closes the caps (see
    docs/file-format.md, "View in ParaView"). Cell data: ``id``, ``parent_id``, ``length``
    l [d], ``theta`` (theta mod pi [rad]), ``orientation`` (3-vector axis), ``velocity``
    [d/sqrt(d/g)], ``omega`` [1/sqrt(d/g)] (3), and ``domain`` when ``domains`` ((N,) int)
    is given. Point data: ``radius`` and ``diameter`` [d]. Field data: ``TimeValue``
    [sqrt(d/g)] and ``Dimension`` (2: a colony on the plane z = 0). Arrays are binary and zlib-compressed (VTK's vtkZLibDataCompressor).

    The XML is written by hand: the format is small and documented, and the vtk package is
    not a dependency of sessile.
    """
    path = Path(path)
    n = colony.n
    p0, p1 = colony.endpoints()
    points = np.empty((2 * n, 3))
    points[0::2] = _as_3d(p0)
    points[1::2] = _as_3d(p1)
    radius = np.full(2 * n, 0.5 * colony.diameter)
    cell_arrays = [
        _data_array(colony.id, "id", "Int64"),
        _data_array(colony.parent, "parent_id", "Int64"),
        _data_array(colony.length, "length", "Float64"),
        _data_array(orientation_angle(colony.u), "theta", "Float64"),
        _data_array(_as_3d(colony.u), "orientation", "Float64", 3),
        _data_array(_as_3d(colony.v), "velocity", "Float64", 3),
        _data_array(_omega3(colony), "omega", "Float64", 3),
    ]
    if domains is not None:
        cell_arrays.append(_data_array(np.asarray(domains, dtype=np.int64), "domain", "Int64"))
    text = f"""<?xml version="1.0"?>
<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" header_type="UInt64" compressor="vtkZLibDataCompressor">
<PolyData>
<FieldData>
{_data_array(np.array([colony.t]), "TimeValue", "Float64").replace("<DataArray ", '<DataArray NumberOfTuples="1" ', 1)}
{_data_array(np.array([colony.dim]), "Dimension", "Int64").replace("<DataArray ", '<DataArray NumberOfTuples="1" ', 1)}
</FieldData>
<Piece NumberOfPoints="{2 * n}" NumberOfVerts="0" NumberOfLines="{n}" NumberOfStrips="0" NumberOfPolys="0">
<PointData Scalars="radius">
{_data_array(radius, "radius", "Float64")}
{_data_array(2 * radius, "diameter", "Float64")}
</PointData>
<CellData Scalars="theta" Vectors="orientation">
{chr(10).join(cell_arrays)}
</CellData>
<Points>
{_data_array(points, "Points", "Float64", 3)}
</Points>
<Lines>
{_data_array(np.arange(2 * n, dtype=np.int64), "connectivity", "Int64")}
{_data_array(np.arange(2, 2 * n + 1, 2, dtype=np.int64), "offsets", "Int64")}
</Lines>
</Piece>
</PolyData>
</VTKFile>
"""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return path


def _frame_domains(labels: dict, k: int, colony_or_traj, domains):
    if domains is None:
        return None
    if k in labels:
        return labels[k]
    n = colony_or_traj.n if isinstance(colony_or_traj, Colony) else colony_or_traj.frame(k).n
    return np.full(n, -1, dtype=np.int64)


def write_vtp_series(frames: Frames, path, *, domains=None) -> list[Path]:
    """Several frames: ``<stem>_<frame>.vtp`` per frame plus a ``<stem>.pvd`` collection
    (with the simulated times) that ParaView opens as a time series ("File > Open" the
    .pvd; the time steps are the simulated times [sqrt(d/g)]). Returns all files.
    ``domains``: a function (frame, colony) -> (N,) domain ids or None."""
    path = Path(path)
    frames = list(frames)
    names = vtp_series_names(path, [k for k, _ in frames])
    written, entries = [], []
    for (k, colony), out in zip(frames, names):
        written.append(write_vtp(colony, out, domains=None if domains is None else domains(k, colony)))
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


def ct_key(ct: float) -> str:
    """The name of c_t in domains.h5: up to 10 significant digits (``0.96`` -> ``"0.96"``;
    ``--ct`` values are rounded to 10 decimals, so two analysed c_t never share a name).
    :func:`sessile.reporting.report.write_domains_h5` writes a partition as ``<mapping>/<ct_key>``."""
    return f"{float(ct):.10g}"


def analysis_domains(analysis_dir, mapping: str | None = None, ct: float | None = None, repeat: int = 0):
    """(frame, ids (N,), labels (N,)) of one partition of an analysis folder: ``mapping``
    (default: the first analysed), ``ct`` (default: the representative c_t of run.json)
    and ``repeat`` of ``domains.h5``; ``frame`` is the analysed frame from run.json."""
    import json

    import h5py

    folder = Path(analysis_dir)
    h5, run = folder / "domains.h5", folder / "run.json"
    if not h5.is_file() or not run.is_file():
        raise InputError(f"--domains: {folder} is not a sessile analysis folder (no domains.h5 or run.json)")
    info = json.loads(run.read_text())
    frame = int((info.get("source") or {}).get("frame", -1))
    with h5py.File(h5, "r") as f:
        names = [str(n) for n in f.attrs["datasets"]]
        mapping = mapping or names[0].rsplit("/", 1)[0]
        ct = info.get("representative_ct") if ct is None else ct
        key = f"{mapping}/{ct_key(ct)}"
        if key not in f:
            raise InputError(f"--domains: no partition {key!r} in {h5}; it has {', '.join(names)}")
        data = f[key]
        if not 0 <= int(repeat) < data.shape[0]:
            raise InputError(f"--domain-repeat: {repeat} is not among the {data.shape[0]} repeats of {key}")
        return frame, f["id"][()], data[int(repeat)].astype(np.int64)


def export_trajectory(traj_path, fmt: str, out=None, frame: int | None = None, *,
                      overwrite: bool = True, domains=None) -> list[Path]:
    """Export frame ``frame`` (all frames if None) of a trajectory file; returns the files written.

    ``fmt`` is one of :data:`FORMATS`; ``out`` defaults to the input name with the format's
    suffix. vtp writes one file per frame (with a frame suffix) when several are exported.
    Every output is checked before anything is written (:func:`sessile.io.safe.check_output`):
    an output that is the input, a folder or a special file is refused, and so is an existing
    file unless ``overwrite`` (the command line's ``--overwrite``; True in the Python API).
    ``domains``: ``(frame, ids, labels)`` from :func:`analysis_domains`; the analysed frame's
    cells get their domain id (matched by cell id, -1 for cells the analysis lacks), other
    frames -1 (extxyz and vtp; refused for csv).
    """
    from .trajectory import Trajectory

    if fmt not in FORMATS:
        raise InputError(f"--format: unknown format {fmt!r} (choose one of {', '.join(FORMATS)})")
    traj_path = Path(traj_path)
    out = Path(out) if out is not None else traj_path.with_suffix(f".{fmt}")
    if domains is not None and fmt == "csv":
        raise InputError("--domains: domain ids are exported to extxyz and vtp only")
    with Trajectory(traj_path) as traj:
        indices = list(range(len(traj))) if frame is None else [traj._check_index(frame)]
        labels = {}
        if domains is not None:
            d_frame, ids, lab = domains
            d_frame = traj._check_index(d_frame)
            if d_frame in indices:
                colony = traj.frame(d_frame)
                lookup = dict(zip(ids.tolist(), lab.tolist()))
                labels[d_frame] = np.array([lookup.get(i, -1) for i in colony.id.tolist()], dtype=np.int64)
        targets = vtp_series_names(out, indices) if fmt == "vtp" and len(indices) != 1 else [out]
        for target in targets:
            check_output(target, overwrite=overwrite, inputs=[traj_path])
        frames = ((k, traj.frame(k)) for k in indices)
        if fmt == "csv":
            files = [write_csv(frames, out)]
        elif fmt == "extxyz":
            files = [write_extxyz(frames, out, domains=labels if domains is not None else None)]
        elif len(indices) == 1:
            k = indices[0]
            files = [write_vtp(traj.frame(k), out, domains=_frame_domains(labels, k, traj, domains))]
        else:
            files = write_vtp_series(frames, out, domains=(lambda k, c: _frame_domains(labels, k, c, domains)))
    log.info("exported %d frame(s) of %s to %s", len(indices), traj_path, ", ".join(map(str, files[:3])))
    return files
