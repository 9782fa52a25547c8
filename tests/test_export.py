"""Exporters: the quaternion convention, extxyz/vtp/csv contents parsed back and compared."""
from __future__ import annotations

import xml.etree.ElementTree as ET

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
        rows = np.array([ln.split() for ln in lines[i + 2:i + 2 + n]], dtype=float).reshape(n, 12)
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
        assert header.startswith("Properties=pos:R:3:orientation:R:4:aspherical_shape:R:3:id:I:1:parent_id:I:1 ")
        assert f"Time={col.t!r}" in header and f"step={col.step}" in header
        pos = rows[:, :3]
        np.testing.assert_array_equal(pos[:, :dim], col.x)
        if dim == 2:
            assert np.all(pos[:, 2] == 0)
        u3 = Rotation.from_quat(rows[:, 3:7]).apply([0.0, 0.0, 1.0])
        np.testing.assert_allclose(u3[:, :dim], col.u, atol=1e-14)
        np.testing.assert_array_equal(rows[:, 7:9], 0.5)
        np.testing.assert_allclose(rows[:, 9], col.length - 1.0, rtol=0, atol=0)
        np.testing.assert_array_equal(rows[:, 10], col.id)
        np.testing.assert_array_equal(rows[:, 11], col.parent)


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


def _vtp_arrays(path):
    root = ET.parse(path).getroot()
    assert root.tag == "VTKFile" and root.get("type") == "PolyData"
    piece = root.find("PolyData/Piece")
    out = {"n": int(piece.get("NumberOfPoints")), "nverts": int(piece.get("NumberOfVerts"))}
    time = root.find("PolyData/FieldData/DataArray")
    out["TimeValue"] = float(time.text)
    for arr in piece.iter("DataArray"):
        comps = int(arr.get("NumberOfComponents", "1"))
        dtype = float if arr.get("type").startswith("Float") else np.int64
        values = np.array((arr.text or "").split(), dtype=dtype)
        out[arr.get("Name")] = values.reshape(-1, comps) if comps > 1 else values
    return out


@pytest.mark.parametrize("dim", [2, 3])
def test_vtp_parses_back_to_the_colony(tmp_path, dim):
    col = synthetic_colony(11, dim=dim, seed=2, t=1.25)
    arrays = _vtp_arrays(write_vtp(col, tmp_path / "c.vtp"))
    assert arrays["n"] == arrays["nverts"] == col.n and arrays["TimeValue"] == 1.25
    np.testing.assert_array_equal(arrays["Points"][:, :dim], col.x)
    np.testing.assert_array_equal(arrays["orientation"][:, :dim], col.u)
    np.testing.assert_array_equal(arrays["length"], col.length)
    np.testing.assert_array_equal(arrays["id"], col.id)
    np.testing.assert_array_equal(arrays["parent_id"], col.parent)
    np.testing.assert_array_equal(arrays["connectivity"], np.arange(col.n))
    np.testing.assert_array_equal(arrays["offsets"], np.arange(1, col.n + 1))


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
