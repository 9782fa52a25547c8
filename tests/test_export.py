"""Exporters: the quaternion convention, extxyz/vtp/csv contents parsed back and compared."""
from __future__ import annotations

import base64
import math
import xml.etree.ElementTree as ET
import zlib

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from sessile.errors import InputError
from sessile.io.export import (colony_table, export_trajectory, orientation_quaternion, write_csv,
                               write_extxyz, write_vtp, write_vtp_series)
from sessile.io.trajectory import TrajectoryWriter

from io_helpers import synthetic_colony


def _rotate(q, v):
    """Rotate v by the unit quaternion q = (x, y, z, w): v + 2 w (r x v) + 2 r x (r x v)."""
    r, w = q[:, :3], q[:, 3:]
    t = 2.0 * np.cross(r, v)
    return v + w * t + np.cross(r, t)


@pytest.mark.parametrize("dim", [2, 3])
def test_quaternion_rotates_body_z_onto_axis(dim):
    col = synthetic_colony(200, dim=dim, seed=5)
    q = orientation_quaternion(col.u)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, rtol=0, atol=1e-14)
    u3 = col.u if dim == 3 else np.column_stack([col.u, np.zeros(col.n)])
    z = np.tile([0.0, 0.0, 1.0], (col.n, 1))
    np.testing.assert_allclose(_rotate(q, z), u3, atol=1e-14)
    # Independent check with scipy (scalar-last convention = OVITO's x, y, z, w).
    np.testing.assert_allclose(Rotation.from_quat(q).apply([0.0, 0.0, 1.0]), u3, atol=1e-14)


def test_quaternion_edge_cases_along_and_against_z():
    u = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [1e-9, 0.0, -1.0]])
    u /= np.linalg.norm(u, axis=1)[:, None]
    q = orientation_quaternion(u)
    np.testing.assert_allclose(q[0], [0, 0, 0, 1])
    np.testing.assert_allclose(Rotation.from_quat(q).apply([0.0, 0.0, 1.0]), u, atol=1e-8)


def _parse_extxyz(text):
    lines, blocks, i = text.splitlines(), [], 0
    while i < len(lines):
        n = int(lines[i])
        header = lines[i + 1]
        fields = [ln.split() for ln in lines[i + 2:i + 2 + n]]
        assert all(f[0] == "Rod" for f in fields)             # the particle type column
        rows = np.array([f[1:] for f in fields], dtype=float).reshape(n, -1)
        blocks.append((header, rows))
        i += 2 + n
    return blocks


@pytest.mark.parametrize("dim", [2, 3])
def test_extxyz_blocks_hold_pos_orientation_shape_and_ids(tmp_path, dim):
    cols = [synthetic_colony(7 + k, dim=dim, seed=k, t=0.5 * k, step=10 * k) for k in range(3)]
    path = write_extxyz(enumerate(cols), tmp_path / "c.extxyz")
    blocks = _parse_extxyz(path.read_text())
    assert len(blocks) == 3
    for (header, rows), col in zip(blocks, cols):
        assert header.startswith("Properties=species:S:1:pos:R:3:orientation:R:4:aspherical_shape:R:3:theta:R:1"
                                 ":velo:R:3:omega:R:3:id:I:1:parent_id:I:1 ")
        assert f"Time={col.t!r}" in header and f"step={col.step}" in header
        assert 'units="length:d,time:sqrt(d/g),' in header and f"dimension={dim} " in header
        pos = rows[:, :3]
        np.testing.assert_array_equal(pos[:, :dim], col.x)
        if dim == 2:
            assert np.all(pos[:, 2] == 0)
        u3 = Rotation.from_quat(rows[:, 3:7]).apply([0.0, 0.0, 1.0])
        np.testing.assert_allclose(u3[:, :dim], col.u, atol=1e-14)
        np.testing.assert_array_equal(rows[:, 7:9], 0.5)
        np.testing.assert_allclose(rows[:, 9], col.length - 1.0, rtol=0, atol=0)
        theta = rows[:, 10]
        assert np.all((theta >= 0) & (theta < math.pi))
        np.testing.assert_allclose(np.abs(np.cos(theta) * col.u[:, 0] + np.sin(theta) * col.u[:, 1])
                                   / np.hypot(col.u[:, 0], col.u[:, 1]), 1.0, atol=1e-12)
        np.testing.assert_array_equal(rows[:, 11:11 + dim], col.v)
        omega = rows[:, 14:17]
        if dim == 2:
            np.testing.assert_array_equal(omega[:, 2], col.omega.reshape(-1))
            assert np.all(omega[:, :2] == 0)
        else:
            np.testing.assert_array_equal(omega, col.omega)
        np.testing.assert_array_equal(rows[:, 17], col.id)
        np.testing.assert_array_equal(rows[:, 18], col.parent)


def test_extxyz_carries_domain_ids_of_chosen_frames(tmp_path):
    cols = [synthetic_colony(6, seed=k) for k in range(2)]
    labels = np.array([0, 0, 1, 2, 1, 0])
    path = write_extxyz(enumerate(cols), tmp_path / "d.extxyz", domains={1: labels})
    blocks = _parse_extxyz(path.read_text())
    assert blocks[0][0].split()[0].endswith(":domain:I:1")
    np.testing.assert_array_equal(blocks[0][1][:, -1], -1)
    np.testing.assert_array_equal(blocks[1][1][:, -1], labels)


@pytest.mark.parametrize("dim", [2, 3])
def test_csv_columns_and_exact_values(tmp_path, dim):
    cols = [synthetic_colony(5 + k, dim=dim, seed=k, t=0.1 * k) for k in range(3)]
    path = write_csv(enumerate(cols), tmp_path / "c.csv")
    table = pd.read_csv(path)
    expected = ["frame", "t", "n_cells", "id", "parent_id", "x", "y", "ux", "uy", "length"]
    if dim == 3:
        expected = ["frame", "t", "n_cells", "id", "parent_id", "x", "y", "z", "ux", "uy", "uz", "length"]
    assert list(table.columns) == expected
    assert len(table) == sum(c.n for c in cols)
    for k, col in enumerate(cols):
        part = table[table["frame"] == k]
        np.testing.assert_array_equal(part["t"], col.t)
        np.testing.assert_array_equal(part["n_cells"], col.n)
        np.testing.assert_array_equal(part["id"], col.id)
        np.testing.assert_array_equal(part["parent_id"], col.parent)
        np.testing.assert_array_equal(part[list("xyz"[:dim])].to_numpy(), col.x)
        np.testing.assert_array_equal(part[[f"u{a}" for a in "xyz"[:dim]]].to_numpy(), col.u)
        np.testing.assert_array_equal(part["length"], col.length)
    pd.testing.assert_frame_equal(colony_table(cols[1], 1).reset_index(drop=True),
                                  table[table["frame"] == 1].reset_index(drop=True))


_TYPES = {"Float64": "<f8", "Int64": "<i8"}


def _decode(arr):
    """A DataArray's values: ascii, or binary zlib-compressed with a UInt64 header."""
    if arr.get("format") == "ascii":
        return np.array((arr.text or "").split(), dtype=float)
    text = arr.text.strip()
    head_len = len(base64.b64encode(b"\0" * 8 * 4))          # one block: 4 UInt64
    header = np.frombuffer(base64.b64decode(text[:head_len]), dtype="<u8")
    assert header[0] == 1 and header[1] == header[2]
    raw = zlib.decompress(base64.b64decode(text[head_len:]))
    assert len(raw) == header[1] and header[3] == len(base64.b64decode(text[head_len:]))
    return np.frombuffer(raw, dtype=_TYPES[arr.get("type")])


def _vtp_arrays(path):
    root = ET.parse(path).getroot()
    assert root.tag == "VTKFile" and root.get("type") == "PolyData"
    assert root.get("compressor") == "vtkZLibDataCompressor" and root.get("header_type") == "UInt64"
    piece = root.find("PolyData/Piece")
    out = {"n": int(piece.get("NumberOfPoints")), "nlines": int(piece.get("NumberOfLines"))}
    field = {a.get("Name"): _decode(a)[0] for a in root.find("PolyData/FieldData").iter("DataArray")}
    out["TimeValue"], out["Dimension"] = float(field["TimeValue"]), int(field["Dimension"])
    for arr in piece.iter("DataArray"):
        comps = int(arr.get("NumberOfComponents", "1"))
        values = _decode(arr)
        out[arr.get("Name")] = values.reshape(-1, comps) if comps > 1 else values
    return out


@pytest.mark.parametrize("dim", [2, 3])
def test_vtp_is_one_line_segment_per_cell_along_its_axis(tmp_path, dim):
    col = synthetic_colony(11, dim=dim, seed=2, t=1.25)
    arrays = _vtp_arrays(write_vtp(col, tmp_path / "c.vtp", domains=np.arange(11) % 3))
    assert arrays["n"] == 2 * col.n and arrays["nlines"] == col.n and arrays["TimeValue"] == 1.25
    assert arrays["Dimension"] == dim
    p = arrays["Points"]
    p0, p1 = p[0::2, :dim], p[1::2, :dim]
    np.testing.assert_allclose(0.5 * (p0 + p1), col.x, atol=1e-12)               # centred on the cell
    np.testing.assert_allclose(np.linalg.norm(p1 - p0, axis=1), col.length - 1.0, atol=1e-12)  # l - d
    np.testing.assert_allclose((p1 - p0) / (col.length - 1.0)[:, None], col.u, atol=1e-12)     # along u
    np.testing.assert_array_equal(arrays["radius"], 0.5)
    np.testing.assert_array_equal(arrays["orientation"][:, :dim], col.u)
    np.testing.assert_array_equal(arrays["length"], col.length)
    np.testing.assert_array_equal(arrays["velocity"][:, :dim], col.v)
    np.testing.assert_array_equal(arrays["id"], col.id)
    np.testing.assert_array_equal(arrays["parent_id"], col.parent)
    np.testing.assert_array_equal(arrays["domain"], np.arange(11) % 3)
    np.testing.assert_array_equal(arrays["connectivity"], np.arange(2 * col.n))
    np.testing.assert_array_equal(arrays["offsets"], np.arange(2, 2 * col.n + 1, 2))


def test_vtp_read_by_vtk_gives_rods_of_the_right_length_width_and_orientation(tmp_path):
    """With the real VTK XML reader (optional: skipped when vtk is not installed), and a Tube
    filter of the point radius: the tube's extent across the axis is the diameter d."""
    pytest.importorskip("vtkmodules")
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkFiltersCore import vtkTubeFilter
    from vtkmodules.vtkIOXML import vtkXMLPolyDataReader

    col = synthetic_colony(9, seed=4, t=0.75)
    reader = vtkXMLPolyDataReader()
    reader.SetFileName(str(write_vtp(col, tmp_path / "c.vtp")))
    reader.Update()
    poly = reader.GetOutput()
    assert poly.GetNumberOfLines() == col.n and poly.GetNumberOfPoints() == 2 * col.n
    pts = vtk_to_numpy(poly.GetPoints().GetData())
    np.testing.assert_allclose(np.linalg.norm(pts[1::2] - pts[0::2], axis=1), col.length - 1.0, atol=1e-12)
    np.testing.assert_allclose((pts[1::2, :2] - pts[0::2, :2]) / (col.length - 1.0)[:, None], col.u, atol=1e-12)
    np.testing.assert_array_equal(vtk_to_numpy(poly.GetCellData().GetArray("id")), col.id)
    tube = vtkTubeFilter()
    tube.SetInputData(poly)
    tube.SetVaryRadiusToVaryRadiusByAbsoluteScalar()
    tube.SetNumberOfSides(24)
    poly.GetPointData().SetActiveScalars("radius")
    tube.Update()
    out = vtk_to_numpy(tube.GetOutput().GetPoints().GetData())
    # every tube vertex lies d/2 from its cell's axis
    k = np.arange(len(out)) // (len(out) // col.n)
    p0, p1 = pts[0::2][k], pts[1::2][k]
    axis = (p1 - p0) / np.linalg.norm(p1 - p0, axis=1)[:, None]
    rel = out - p0
    radial = rel - np.sum(rel * axis, axis=1)[:, None] * axis
    np.testing.assert_allclose(np.linalg.norm(radial, axis=1), 0.5, atol=1e-6)


def test_vtp_series_writes_frame_suffixed_files_and_pvd(tmp_path):
    cols = [synthetic_colony(3 + k, seed=k, t=0.5 * k) for k in range(3)]
    files = write_vtp_series(enumerate(cols), tmp_path / "run.vtp")
    assert [f.name for f in files] == ["run_0000.vtp", "run_0001.vtp", "run_0002.vtp", "run.pvd"]
    for f, col in zip(files, cols):
        np.testing.assert_array_equal(_vtp_arrays(f)["id"], col.id)
    pvd = ET.parse(files[-1]).getroot()
    entries = pvd.findall("Collection/DataSet")
    assert [e.get("file") for e in entries] == [f.name for f in files[:3]]
    assert [float(e.get("timestep")) for e in entries] == [0.0, 0.5, 1.0]


def _trajectory(path, n_frames=3):
    cols = [synthetic_colony(4 + k, seed=k, t=0.5 * k, step=k) for k in range(n_frames)]
    with TrajectoryWriter(path, config_json="{}", dim=2) as w:
        for c in cols:
            w.append_frame(c)
    return cols


def test_export_trajectory_all_frames_or_one(tmp_path):
    cols = _trajectory(tmp_path / "run.h5")
    (csv,) = export_trajectory(tmp_path / "run.h5", "csv")
    assert csv == tmp_path / "run.csv"
    assert pd.read_csv(csv)["frame"].tolist() == sum(([k] * c.n for k, c in enumerate(cols)), [])
    (one,) = export_trajectory(tmp_path / "run.h5", "csv", tmp_path / "last.csv", frame=-1)
    assert set(pd.read_csv(one)["frame"]) == {2}
    (xyz,) = export_trajectory(tmp_path / "run.h5", "extxyz", tmp_path / "one.xyz", frame=1)
    assert len(_parse_extxyz(xyz.read_text())) == 1
    (vtp,) = export_trajectory(tmp_path / "run.h5", "vtp", tmp_path / "f.vtp", frame=0)
    assert vtp.name == "f.vtp"
    assert len(export_trajectory(tmp_path / "run.h5", "vtp", tmp_path / "all.vtp")) == 4
    with pytest.raises(InputError, match="--format: unknown format 'pdb'"):
        export_trajectory(tmp_path / "run.h5", "pdb")
    with pytest.raises(InputError, match="frame 3 does not exist"):
        export_trajectory(tmp_path / "run.h5", "csv", frame=3)


def test_export_carries_the_domain_ids_of_an_analysis(tmp_path, capsys):
    from cli_helpers import run_cli
    from sessile.analysis.synthetic import planted_domains

    colony, _ = planted_domains(n_side=2, patch_size=6.0, angle_noise=0.05, seed=0)
    with TrajectoryWriter(tmp_path / "run.h5", config_json="{}", dim=2) as w:
        w.append_frame(colony)
        w.append_frame(colony)
    code, _, err = run_cli(capsys, "analyze", tmp_path / "run.h5", "--frame", "1", "--ct", "0.9", "--repeats", "2",
                           "--out", tmp_path / "res", "-q", "--no-figures")
    assert code == 0, err
    import h5py
    expected = h5py.File(tmp_path / "res" / "domains.h5")["linear/0.9"][1]
    code, _, err = run_cli(capsys, "export", tmp_path / "run.h5", "--format", "extxyz", "--out", tmp_path / "d.xyz",
                           "--domains", tmp_path / "res", "--domain-repeat", "1")
    assert code == 0, err
    blocks = _parse_extxyz((tmp_path / "d.xyz").read_text())
    np.testing.assert_array_equal(blocks[0][1][:, -1], -1)
    np.testing.assert_array_equal(blocks[1][1][:, -1], expected)
    code, _, err = run_cli(capsys, "export", tmp_path / "run.h5", "--format", "vtp", "--frame", "1",
                           "--out", tmp_path / "d.vtp", "--domains", tmp_path / "res")
    assert code == 0, err
    np.testing.assert_array_equal(_vtp_arrays(tmp_path / "d.vtp")["domain"],
                                  h5py.File(tmp_path / "res" / "domains.h5")["linear/0.9"][0])
    code, _, err = run_cli(capsys, "export", tmp_path / "run.h5", "--format", "vtp", "--out", tmp_path / "e.vtp",
                           "--domains", tmp_path / "res", "--domain-ct", "0.5")
    assert code == 2 and "no partition 'linear/0.5'" in err
