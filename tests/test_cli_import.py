"""`sessile import cellprofiler` and `sessile import csv`: one-frame files and one-line errors."""
from __future__ import annotations

import json
import subprocess
import sys

import h5py
import numpy as np
import pandas as pd
import pytest

from cli_helpers import assert_one_line_error, run_cli
from sessile.io.experimental import example_k12_path, read_cellprofiler, read_csv_colony
from sessile.io.trajectory import read_colony


def _same_cells(a, b) -> None:
    for name in ("id", "parent", "x", "u", "length"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_import_cellprofiler_writes_a_one_frame_file(tmp_path, capsys):
    out = tmp_path / "k12.h5"
    code, stdout, err = run_cli(capsys, "import", "cellprofiler", example_k12_path(), "--out", out)
    assert code == 0, err
    assert "409 cells from ImageNumber 89" in stdout
    _same_cells(read_colony(out), read_cellprofiler(example_k12_path()))
    with h5py.File(out, "r") as f:
        source = json.loads(f.attrs["source"])
    assert source["importer"] == "cellprofiler" and source["ImageNumber"] == 89
    assert 7.3 < source["diameter_px"] < 7.9 and source["diameter_from"] == "neighbour axis spacing"


def test_import_cellprofiler_frame_and_diameter_options(tmp_path, capsys):
    out = tmp_path / "k12_88.h5"
    code, stdout, err = run_cli(capsys, "import", "cellprofiler", example_k12_path(), "--frame", "88",
                                "--diameter-px", "10", "--out", out)
    assert code == 0, err
    assert "356 cells from ImageNumber 88" in stdout and "10.000 px (given)" in stdout
    _same_cells(read_colony(out), read_cellprofiler(example_k12_path(), frame=88, diameter_px=10.0))
    code, _, err = run_cli(capsys, "import", "cellprofiler", example_k12_path(), "--frame", "-2", "--out", out,
                           "--overwrite")
    assert code == 0, err
    assert read_colony(out).n == 356


def test_import_csv_round_trips_an_export_layout(tmp_path, capsys):
    rng = np.random.default_rng(7)
    n = 25
    u = rng.normal(size=(n, 2))
    u /= np.linalg.norm(u, axis=1)[:, None]
    table = pd.DataFrame({"frame": 3, "t": 2.5, "id": np.arange(100, 100 + n), "parent_id": -1,
                          "x": rng.normal(size=n), "y": rng.normal(size=n), "ux": u[:, 0], "uy": u[:, 1],
                          "length": rng.uniform(1.5, 4, n)})
    src = tmp_path / "export.csv"
    pd.concat([table.assign(frame=2, t=2.0).iloc[:10], table]).to_csv(src, index=False)
    out = tmp_path / "c.h5"
    code, stdout, err = run_cli(capsys, "import", "csv", src, "--out", out)
    assert code == 0, err
    back = read_colony(out)
    _same_cells(back, read_csv_colony(src))
    assert back.n == n and back.t == 2.5
    np.testing.assert_array_equal(back.x[:, 0], table.x.to_numpy())
    code, _, err = run_cli(capsys, "import", "csv", src, "--frame", "2", "--out", out, "--overwrite")
    assert code == 0, err
    assert read_colony(out).n == 10 and read_colony(out).t == 2.0


@pytest.fixture()
def broken_cp(tmp_path):
    def make(edit) -> str:
        rows = pd.read_csv(example_k12_path())
        rows = edit(rows)
        path = tmp_path / "broken.csv"
        rows.to_csv(path, index=False)
        return path
    return make


def test_cellprofiler_bad_input_gives_one_line_and_status_2(tmp_path, capsys, broken_cp):
    out = tmp_path / "x.h5"
    cp = example_k12_path()
    code, _, err = run_cli(capsys, "import", "cellprofiler", cp, "--frame", "85", "--out", out)
    assert_one_line_error(code, err, "frame 85 not found", "available frames: 86-89")
    missing = broken_cp(lambda r: r.drop(columns=["AreaShape_Orientation"]))
    code, _, err = run_cli(capsys, "import", "cellprofiler", missing, "--out", out)
    assert_one_line_error(code, err, "missing column 'AreaShape_Orientation'")

    def nan_x(rows):
        rows.loc[rows.index[-1], "AreaShape_Center_X"] = np.nan
        return rows
    code, _, err = run_cli(capsys, "import", "cellprofiler", broken_cp(nan_x), "--out", out)
    assert_one_line_error(code, err, "'AreaShape_Center_X'", "NaN", "ObjectNumber 409", "line 1384")
    code, _, err = run_cli(capsys, "import", "cellprofiler", cp, "--diameter-px", "-4", "--out", out)
    assert_one_line_error(code, err, "diameter_px", "-4")
    code, _, err = run_cli(capsys, "import", "cellprofiler", tmp_path / "absent.csv", "--out", out)
    assert_one_line_error(code, err, "absent.csv", "not found")
    code, _, err = run_cli(capsys, "import", "cellprofiler", cp, "--out", tmp_path / "no" / "such" / "x.h5")
    assert_one_line_error(code, err, "--out", "does not exist")
    assert not out.exists()


def test_import_refuses_to_overwrite_its_input(tmp_path, capsys):
    src = tmp_path / "cells.csv"
    src.write_text("x,y,length,angle\n0,0,2,0\n")
    code, _, err = run_cli(capsys, "import", "csv", src, "--out", src)
    assert_one_line_error(code, err, "is the input file")
    assert src.read_text() == "x,y,length,angle\n0,0,2,0\n"


def test_csv_bad_input_gives_one_line_and_status_2(tmp_path, capsys):
    out = tmp_path / "x.h5"
    src = tmp_path / "cells.csv"
    src.write_text("frame,x,y,ux,uy\n0,0,0,1,0\n")
    code, _, err = run_cli(capsys, "import", "csv", src, "--out", out)
    assert_one_line_error(code, err, "cells.csv", "missing column 'length'")
    src.write_text("frame,x,y,ux,uy,length\n0,0,0,1,0,2\n0,,1,1,0,2\n")
    code, _, err = run_cli(capsys, "import", "csv", src, "--out", out)
    assert_one_line_error(code, err, "column 'x' is NaN or empty at line 3")
    code, _, err = run_cli(capsys, "import", "csv", src, "--frame", "4", "--out", out)
    assert_one_line_error(code, err, "frame 4 not found", "available frames: 0")


def test_console_script_prints_no_traceback(tmp_path):
    src = tmp_path / "cells.csv"
    src.write_text("x,y,angle\n0,0,0\n")
    proc = subprocess.run([sys.executable, "-m", "sessile", "import", "csv", str(src), "--out", str(tmp_path / "o.h5")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"sessile: error: {src}: missing column 'length'"


def test_sessile_export_csv_imports_back_unchanged(tmp_path, capsys):
    pytest.importorskip("sessile.io.export")
    from sessile.io.trajectory import write_colony

    original = read_cellprofiler(example_k12_path())
    first = tmp_path / "k12.h5"
    write_colony(first, original)
    exported = tmp_path / "k12.csv"
    code, _, err = run_cli(capsys, "export", first, "--format", "csv", "--out", exported)
    assert code == 0, err
    again = tmp_path / "again.h5"
    code, _, err = run_cli(capsys, "import", "csv", exported, "--out", again)
    assert code == 0, err
    back = read_colony(again)
    _same_cells(back, original)
    assert (back.t, back.dim) == (original.t, original.dim)
