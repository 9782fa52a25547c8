"""`sessile info`, `sessile export` and `sessile render` through the real command line."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from sessile.io.trajectory import TrajectoryWriter

from io_helpers import synthetic_colony


def sessile(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "sessile", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=120)


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "run.h5"
    with TrajectoryWriter(path, config_json=json.dumps({"run": {"dt": 0.001}}), dim=2) as w:
        for k in range(4):
            col = synthetic_colony(3 + 2 * k, seed=k, t=0.25 * k, step=250 * k)
            w.add_lineage(col.id, col.parent, col.birth_time)
            w.append_frame(col, extra={"force": np.zeros((col.n, 2))})
    return path


def test_info_json_is_one_object_with_frames(run_file):
    res = sessile("info", run_file, "--json")
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    assert info["frames"] == [{"index": k, "step": 250 * k, "t": 0.25 * k, "n": 3 + 2 * k} for k in range(4)]
    assert info["dim"] == 2 and info["config"] == {"run": {"dt": 0.001}} and info["extra"] == ["force"]
    assert info["version"] and info["n_frames"] == 4


def test_info_text_lists_frames_and_config(run_file):
    res = sessile("info", run_file)
    assert res.returncode == 0, res.stderr
    assert "frames: 4" in res.stdout and "cells 3 .. 9" in res.stdout and '"dt": 0.001' in res.stdout


def test_export_csv_and_extxyz_via_cli(run_file, tmp_path):
    res = sessile("export", run_file, "--format", "csv", "--out", tmp_path / "a.csv")
    assert res.returncode == 0, res.stderr
    table = pd.read_csv(tmp_path / "a.csv")
    assert list(table.columns) == ["frame", "t", "n_cells", "id", "parent_id", "x", "y", "ux", "uy", "length"]
    assert len(table) == 3 + 5 + 7 + 9
    res = sessile("export", run_file, "--format", "extxyz", "--frame", "-1", "--out", tmp_path / "a.xyz")
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "a.xyz").read_text().splitlines()[0] == "9"
    res = sessile("export", run_file, "--format", "vtp", "--out", tmp_path / "a.vtp")
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in tmp_path.glob("a_*.vtp")) == [f"a_000{k}.vtp" for k in range(4)]


def test_render_png_and_gif(run_file, tmp_path):
    pytest.importorskip("sessile.viz.colony")
    res = sessile("render", run_file, "--frame", "-1", "--out", tmp_path / "c.png", "--movie", tmp_path / "m.gif",
                  "--every", "2", "--dpi", "40")
    assert res.returncode == 0, res.stderr
    with Image.open(tmp_path / "c.png") as img:
        assert img.size[0] > 100 and len(np.unique(np.asarray(img.convert("L")))) > 2  # not blank
    with Image.open(tmp_path / "m.gif") as gif:
        assert gif.n_frames == 3  # frames 0, 2 and the last (3)


@pytest.mark.parametrize("args, message", [
    (["info", "{missing}"], "missing.h5: file not found"),
    (["info", "{text}"], "text.h5: not an HDF5 file"),
    (["export", "{run}", "--format", "pdb"], "--format: unknown format 'pdb'"),
    (["export", "{run}", "--format", "csv", "--frame", "12"], "frame 12 does not exist (file has 4 frames: 0..3)"),
    (["render", "{run}", "--frame", "7", "--out", "{tmp}/x.png"], "frame 7 does not exist"),
    (["render", "{run}", "--movie", "{tmp}/x.mp4"], "--movie:"),
])
def test_bad_input_is_one_line_exit_2(run_file, tmp_path, args, message):
    (tmp_path / "text.h5").write_text("hello")
    subs = {"missing": tmp_path / "missing.h5", "text": tmp_path / "text.h5", "run": run_file, "tmp": tmp_path}
    res = sessile(*[a.format(**subs) for a in args])
    assert res.returncode == 2, res.stderr
    assert message in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
