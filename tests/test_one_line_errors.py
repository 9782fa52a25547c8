"""One line instead of a traceback, for every hostile input (damaged trajectories,
`info --check`, options out of range, Ctrl-C while importing, configs that are not text or
not strictly numeric, absurd magnitudes, dangling CellProfiler parents, huge values in
messages, the logging handler). In-process CLI calls; a subprocess only for Ctrl-C."""
from __future__ import annotations

import io
import json
import logging
import shutil
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest

from sessile.config import ConfigError, load_config
from sessile.io.trajectory import Trajectory, TrajectoryWriter, write_colony

from cli_helpers import assert_one_line_error, run_cli
from io_helpers import synthetic_colony


def _one_line(code, err, *fragments):
    """Like assert_one_line_error, but warnings (``sessile: WARNING``) may precede the error."""
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("sessile: WARNING")]
    assert_one_line_error(code, "\n".join(lines), *fragments)


def _copy(src, tmp_path, name="bad.h5"):
    dst = tmp_path / name
    shutil.copy(src, dst)
    return dst


def _damage(path, kind):
    if kind == "header":  # flipped bytes in the object header of cells/x
        with h5py.File(path, "r") as f:
            addr = h5py.h5o.get_info(f["cells/x"].id).addr
        with open(path, "r+b") as fh:
            fh.seek(addr + 8)
            data = fh.read(4)
            fh.seek(addr + 8)
            fh.write(bytes(b ^ 0xFF for b in data))
        return
    with h5py.File(path, "r+") as f:
        if kind == "config":
            f.attrs["config_json"] = "{not json"
        elif kind == "cells_x":
            del f["cells/x"]
        elif kind == "lineage":
            del f["lineage"]
        elif kind == "state":  # the last frame's state, which a resume reads
            k = int(f["frames/committed"][0]) - 1
            start = int(f["frames/state_offset"][k])
            f["state/json"][start:start + 2] = np.frombuffer(b"\xff\xfe", dtype=np.uint8)
        elif kind == "negative_n":
            k = int(f["frames/committed"][0]) - 1
            f["frames/n"][k] = -3


_COMMANDS = {
    "info": lambda p, t: ["info", p],
    "info_json": lambda p, t: ["info", p, "--json"],
    "check": lambda p, t: ["info", p, "--check"],
    "check_json": lambda p, t: ["info", p, "--check", "--json"],
    "export": lambda p, t: ["export", p, "--format", "csv", "--out", t / "e.csv"],
    "resume": lambda p, t: ["simulate", "--resume", p, "--steps", "2", "-q"],
    "render": lambda p, t: ["render", p, "--out", t / "r.png"],
    "analyze": lambda p, t: ["analyze", p, "--out", t / "a", "-q", "--repeats", "1", "--ct", "0.9",
                             "--mapping", "linear"],
}
_WHAT = {"config": "config_json attribute is not JSON", "header": "cells/x", "cells_x": "missing cells/x",
         "lineage": "missing lineage", "negative_n": "has n = -3"}


@pytest.mark.parametrize("kind", sorted(_WHAT))
@pytest.mark.parametrize("command", sorted(_COMMANDS))
def test_damaged_trajectory_is_one_line_everywhere(short_run, tmp_path, capsys, kind, command):
    path = _copy(short_run, tmp_path)
    _damage(path, kind)
    code, out, err = run_cli(capsys, *_COMMANDS[command](path, tmp_path))
    _one_line(code, err, "bad.h5: not a valid sessile trajectory (", _WHAT[kind])


@pytest.mark.parametrize("command", ["check", "resume"])
def test_a_state_that_is_not_utf8_is_one_line(short_run, tmp_path, capsys, command):
    path = _copy(short_run, tmp_path)
    _damage(path, "state")
    code, out, err = run_cli(capsys, *_COMMANDS[command](path, tmp_path))
    _one_line(code, err, "bad.h5: not a valid sessile trajectory (")
    if command == "check":
        last = len(json.loads(run_cli(capsys, "info", short_run, "--check", "--json")[1])["frames"]) - 1
        assert f"frame {last}: the state of frame {last} is not UTF-8 JSON" in out
        assert f"frames that can be recovered: 0-{last - 1}" in err


def test_info_check_of_an_intact_file(short_run, capsys):
    code, out, err = run_cli(capsys, "info", short_run, "--check")
    assert code == 0 and err == "", err
    assert "damaged: none; lineage intact" in out and "what a resume needs" in out
    code, out, err = run_cli(capsys, "info", short_run, "--check", "--json")
    report = json.loads(out)
    assert code == 0 and report["ok"] and report["resumable"]
    assert report["recoverable"] == list(range(report["n_frames"])) and report["n_frames"] >= 3
    assert all(fr["ok"] and fr["problem"] is None for fr in report["frames"])


def test_info_check_names_the_damaged_frames_and_the_recoverable_ones(tmp_path, capsys):
    path = tmp_path / "t.h5"
    cols = [synthetic_colony(4 + k, seed=k, t=0.5 * k, step=k) for k in range(4)]
    with TrajectoryWriter(path, config_json="{}", dim=2) as w:
        for c in cols:
            w.add_lineage(c.id, c.parent, c.birth_time)
            w.append_frame(c, state={"k": c.step})
    with h5py.File(path, "r+") as f:  # frame 1's state bytes, and frame 2's cells run past the data
        start = int(f["frames/state_offset"][1])
        f["state/json"][start] = 0xFF
        f["frames/cell_offset"][2] = 10**6
    code, out, err = run_cli(capsys, "info", path, "--check", "--json")
    report = json.loads(out)
    assert [fr["ok"] for fr in report["frames"]] == [True, False, False, True]
    assert report["recoverable"] == [0, 3] and not report["ok"]
    assert "points past the cells data" in report["frames"][2]["problem"]
    _one_line(code, err, "t.h5: not a valid sessile trajectory (2 of 4 frame(s) damaged: 1-2)",
              "frames that can be recovered: 0, 3")
    code, out, err = run_cli(capsys, "info", path, "--check")
    assert "t.h5: frame 1: the state of frame 1 is not UTF-8 JSON" in out
    assert "intact (recoverable): 0, 3; damaged: 1-2" in out


# --------------------------------------------------------------------------- options
def test_threads_out_of_range_are_one_line(short_run, tmp_path, capsys):
    code, _, err = run_cli(capsys, "simulate", "--out", tmp_path / "r.h5", "--steps", "2", "-q", "--threads", "1000")
    _one_line(code, err, "--threads", "got 1000")
    code, _, err = run_cli(capsys, "simulate", "--resume", _copy(short_run, tmp_path), "--steps", "2", "-q",
                           "--threads", "0")
    _one_line(code, err, "--threads", "got 0")
    cfg = tmp_path / "c.toml"
    cfg.write_text("[run]\nthreads = 1000\n")
    code, _, err = run_cli(capsys, "simulate", cfg, "--out", tmp_path / "r.h5", "--steps", "2", "-q")
    _one_line(code, err, "run.threads", "got 1000")
    assert not (tmp_path / "r.h5").exists()


def test_a_stored_thread_count_beyond_this_machine_is_one_line(short_run, tmp_path, capsys):
    path = _copy(short_run, tmp_path)
    with h5py.File(path, "r+") as f:
        cfg = json.loads(f.attrs["config_json"])
        cfg["run"]["threads"] = 4096
        f.attrs["config_json"] = json.dumps(cfg)
    code, _, err = run_cli(capsys, "simulate", "--resume", path, "--steps", "2", "-q")
    _one_line(code, err, "run.threads (stored; give --threads to change it)", "got 4096")


def test_resume_with_negative_steps_is_one_line(short_run, tmp_path, capsys):
    code, _, err = run_cli(capsys, "simulate", "--resume", _copy(short_run, tmp_path), "--steps", "-5", "-q")
    _one_line(code, err, "-5")


def test_largest_seed_runs_and_larger_ones_are_one_line(tmp_path, capsys):
    code, _, err = run_cli(capsys, "simulate", "--out", tmp_path / "r.h5", "--steps", "2", "-q",
                           "--seed", str(2**63 - 1))
    assert code == 0, err
    with Trajectory(tmp_path / "r.h5") as traj:
        assert traj.config["run"]["seed"] == 2**63 - 1
    code, _, err = run_cli(capsys, "simulate", "--out", tmp_path / "s.h5", "--steps", "2", "-q", "--seed", str(2**64))
    _one_line(code, err, "run.seed", str(2**64))
    code, _, err = run_cli(capsys, "analyze", tmp_path / "r.h5", "--out", tmp_path / "a", "-q", "--seed",
                           str(2**63 - 1), "--repeats", "2")
    _one_line(code, err, "seed + repeats - 1 must be at most")


@pytest.mark.parametrize("args", [
    ["simulate", "--steps", "2", "-q"],
    ["import", "csv", "{csv}"],
    ["import", "cellprofiler", "{k12}"],
    ["export", "{h5}", "--format", "csv"],
])
def test_empty_out_is_one_line(short_run, tmp_path, capsys, args):
    from sessile.io.experimental import example_k12_path

    csv = tmp_path / "c.csv"
    pd.DataFrame({"x": [0.0, 3.0], "y": [0.0, 0.0], "length": [2.0, 2.0], "angle": [0.0, 0.0]}).to_csv(csv,
                                                                                                       index=False)
    subs = {"{csv}": str(csv), "{k12}": str(example_k12_path()), "{h5}": str(short_run)}
    code, _, err = run_cli(capsys, *[subs.get(a, a) for a in args], "--out", "")
    _one_line(code, err, "--out")


def test_render_to_an_unknown_format_is_one_line(short_run, tmp_path, capsys):
    code, _, err = run_cli(capsys, "render", short_run, "--out", tmp_path / "r.xyz")
    _one_line(code, err, "r.xyz", "unknown image format")


def test_bad_mappings_are_reported_before_the_run(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[analysis]\nmappings = ["bogus"]\n')
    t0 = time.monotonic()
    code, _, err = run_cli(capsys, "simulate", cfg, "--out", tmp_path / "r.h5", "--until-cells", "100000", "-q",
                           "--analyze", tmp_path / "a")
    _one_line(code, err, "analysis.mappings", "'bogus'")
    assert time.monotonic() - t0 < 20 and not (tmp_path / "r.h5").exists()


# --------------------------------------------------------------------------- Ctrl-C while importing
def _default_sigint():
    """Give the child the default SIGINT disposition: a test suite started in the background
    by a non-interactive shell inherits SIGINT ignored, and so would every child, which then
    never sees the Ctrl-C these tests send (a user's terminal delivers it to a foreground job)."""
    import signal as _signal

    _signal.signal(_signal.SIGINT, _signal.SIG_DFL)


CTRL_C = r"""
import importlib.abc, os, signal, sys
target, args = sys.argv[1], sys.argv[2:]
class Hook(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target_=None):
        if name == target:
            os.kill(os.getpid(), signal.SIGINT)
        return None
sys.meta_path.insert(0, Hook())
from sessile.cli import main
main(args)
"""


@pytest.mark.parametrize("target, args", [
    ("typer", ["info", "{h5}"]),  # while sessile.cli imports its command line library
    ("sessile.commands.analyze", ["info", "{h5}"]),  # while it imports the commands
    ("sessile.simulation", ["simulate", "--out", "{out}", "--steps", "2", "-q"]),  # a command's own import
])
def test_ctrl_c_while_modules_import_is_one_line_and_status_130(short_run, tmp_path, target, args):
    subs = {"{h5}": str(short_run), "{out}": str(tmp_path / "r.h5")}
    res = subprocess.run([sys.executable, "-c", CTRL_C, target, *[subs.get(a, a) for a in args]],
                         capture_output=True, text=True, timeout=120, preexec_fn=_default_sigint)
    assert res.returncode == 130, (res.returncode, res.stderr)
    assert res.stderr.strip() == "sessile: interrupted", res.stderr
    assert not (tmp_path / "r.h5").exists()


# --------------------------------------------------------------------------- config loader
@pytest.mark.parametrize("content", [b"\x89HDF\r\n\x1a\n\x00\x00\xff\xfe", "stiffness = 'é'".encode("latin-1"),
                                     bytes(range(256))])
def test_load_config_turns_a_binary_or_latin1_file_into_one_line(tmp_path, content):
    path = tmp_path / "c.toml"
    path.write_bytes(content)
    with pytest.raises(ConfigError, match=r"c.toml: not a UTF-8 text \(TOML\) file") as info:
        load_config(path)
    assert "\n" not in str(info.value)


def test_load_config_of_an_hdf5_file_given_by_mistake(short_run):
    with pytest.raises(ConfigError, match="not a UTF-8 text"):
        load_config(short_run)


@pytest.mark.parametrize("toml, field", [
    ("[physics]\nstiffness = true\n", "physics.stiffness"),
    ("[physics]\ndrag = false\n", "physics.drag"),
    ("[growth]\nrate = true\n", "growth.rate"),
    ("[run]\nthreads = true\n", "run.threads"),
    ("[run]\nsubsteps = true\n", "run.substeps"),
    ("[run]\nmax_overlap = true\n", "run.max_overlap"),
    ("[analysis]\nct = [0.5, true]\n", "analysis.ct"),
    ("[analysis]\nrepeats = true\n", "analysis.repeats"),
])
def test_booleans_are_not_numbers(tmp_path, capsys, toml, field):
    path = tmp_path / "c.toml"
    path.write_text(toml)
    with pytest.raises(ConfigError, match=f"{field}: expected a number, not a boolean"):
        load_config(path)
    code, _, err = run_cli(capsys, "simulate", path, "--out", tmp_path / "r.h5", "--steps", "2", "-q")
    _one_line(code, err, field, "not a boolean")


def test_integers_are_still_accepted_for_floats(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[physics]\nstiffness = 2000000\ndrag = 3\n")
    cfg = load_config(path)
    assert cfg.physics.stiffness == 2e6 and isinstance(cfg.physics.drag, float)


def test_a_huge_value_is_never_echoed_in_full(tmp_path, capsys):
    big = "9" * 10**7 + "x"
    csv = tmp_path / "c.csv"
    csv.write_text(f"x,y,length,angle\n{big},0,2,0\n")
    code, _, err = run_cli(capsys, "import", "csv", csv, "--out", tmp_path / "c.h5")
    _one_line(code, err, "c.csv", "column 'x' has a non-numeric value", "...")
    assert len(err) < 400
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[analysis]\nrepeats = "{big}"\nmappings = ["{big}"]\n')
    code, _, err = run_cli(capsys, "simulate", cfg, "--out", tmp_path / "r.h5", "--steps", "2", "-q")
    _one_line(code, err, "analysis.repeats", "...")
    assert len(err) < 400
    cfg.write_text(f'[analysis]\nmappings = ["{big}"]\n')
    code, _, err = run_cli(capsys, "simulate", cfg, "--out", tmp_path / "r.h5", "--steps", "2", "-q")
    _one_line(code, err, "analysis.mappings: unknown mapping", "...")
    assert len(err) < 400


# --------------------------------------------------------------------------- magnitudes
@pytest.mark.parametrize("scale", [1e300, 1e150, 1e20, 2e6])
def test_absurd_coordinates_are_refused_at_import(tmp_path, capsys, scale):
    csv = tmp_path / "c.csv"
    pd.DataFrame({"x": [0.0, scale], "y": [0.0, -scale], "length": [2.0, 2.0], "angle": [0.0, 0.0]}).to_csv(
        csv, index=False)
    code, _, err = run_cli(capsys, "import", "csv", csv, "--out", tmp_path / "c.h5")
    _one_line(code, err, "c.csv", f"{scale:.3g} d is beyond the bound of 1e+06 d", "MAX_COORDINATE")
    assert not (tmp_path / "c.h5").exists()


def test_absurd_lengths_are_refused_at_import(tmp_path, capsys):
    csv = tmp_path / "c.csv"
    pd.DataFrame({"x": [0.0, 3.0], "y": [0.0, 0.0], "length": [2.0, 1e300], "angle": [0.0, 0.0]}).to_csv(
        csv, index=False)
    code, _, err = run_cli(capsys, "import", "csv", csv, "--out", tmp_path / "c.h5")
    _one_line(code, err, "a cell length of 1e+300 d is beyond the bound")


@pytest.mark.parametrize("d", ["1e-150", "1e-300", "1e300", "0.01"])
def test_absurd_diameter_px_is_refused(tmp_path, capsys, d):
    from sessile.io.experimental import example_k12_path

    code, _, err = run_cli(capsys, "import", "cellprofiler", example_k12_path(), "--diameter-px", d,
                           "--out", tmp_path / "c.h5")
    _one_line(code, err, f"--diameter-px {float(d):.3g}", "median mask width", "within a factor of 100")
    assert not (tmp_path / "c.h5").exists()


@pytest.mark.parametrize("scale", [1e300, 1e20])
@pytest.mark.parametrize("command", ["analyze", "export", "render"])
def test_absurd_coordinates_in_a_trajectory_are_refused_at_analysis(tmp_path, capsys, scale, command):
    colony = synthetic_colony(5, seed=1)
    colony.x[0] = [scale, 0.0]
    path = tmp_path / "big.h5"
    write_colony(path, colony)
    code, _, err = run_cli(capsys, *_COMMANDS[command](path, tmp_path))
    _one_line(code, err, "big.h5: frame 0: a cell centre coordinate", "beyond the bound of 1e+06 d")


# --------------------------------------------------------------------------- CellProfiler parents
def _cellprofiler_table(path, parents):
    rows = []
    for image, n in ((1, 3), (2, 3)):
        for obj in range(1, n + 1):
            row = {"ImageNumber": image, "ObjectNumber": obj, "AreaShape_Center_X": 10.0 * obj,
                   "AreaShape_Center_Y": 5.0 * image, "AreaShape_Orientation": 90.0,
                   "AreaShape_MaxFeretDiameter": 20.0, "AreaShape_MinFeretDiameter": 6.0,
                   "TrackObjects_ParentImageNumber_50": 0, "TrackObjects_ParentObjectNumber_50": 0}
            if image == 2:
                row["TrackObjects_ParentImageNumber_50"] = 1
                row["TrackObjects_ParentObjectNumber_50"] = parents[obj - 1]
            rows.append(row)
    pd.DataFrame(rows).to_csv(path, index=False)


def test_a_dangling_cellprofiler_parent_is_warned_about_and_dropped(tmp_path, caplog):
    from sessile.io.cellprofiler import read_cellprofiler

    path = tmp_path / "cp.csv"
    _cellprofiler_table(path, parents=[1, 2, 7])  # object 7 is not in ImageNumber 1
    with caplog.at_level(logging.WARNING, logger="sessile"):
        colony = read_cellprofiler(path, frame=2, diameter_px=7.0)
    assert colony.parent.tolist() == [1_000_001, 1_000_002, -1]
    assert any("missing from ImageNumber 1" in r.getMessage() and "ObjectNumber 3 -> parent 7" in r.getMessage()
               for r in caplog.records), caplog.text
    caplog.clear()
    _cellprofiler_table(path, parents=[1, 2, 3])
    with caplog.at_level(logging.WARNING, logger="sessile"):
        colony = read_cellprofiler(path, frame=2, diameter_px=7.0)
    assert colony.parent.tolist() == [1_000_001, 1_000_002, 1_000_003] and not caplog.records


# --------------------------------------------------------------------------- logging handler
def test_the_cli_log_handler_writes_to_the_current_stderr(monkeypatch):
    from sessile import cli

    first = io.StringIO()
    monkeypatch.setattr(sys, "stderr", first)
    cli._setup_logging()
    first.close()  # what pytest's capture does to the stream of an earlier test
    second = io.StringIO()
    monkeypatch.setattr(sys, "stderr", second)
    cli._setup_logging()
    logging.getLogger("sessile.test").warning("hello")
    assert second.getvalue() == "sessile: WARNING: hello\n"
    handlers = [h for h in logging.getLogger("sessile").handlers if isinstance(h, cli._StderrHandler)]
    assert len(handlers) == 1


def test_in_process_cli_warnings_reach_the_captured_stderr(tmp_path, capsys):
    csv = tmp_path / "c.csv"
    pd.DataFrame({"x": [0.0, 3.0], "y": [0.0, 0.0], "length": [2.0, 2.0], "angle": [0.0, 0.0]}).to_csv(
        csv, index=False)
    for k in range(2):
        code, _, err = run_cli(capsys, "import", "csv", csv, "--out", tmp_path / f"c{k}.h5")
        assert code == 0 and "Logging error" not in err
    logging.getLogger("sessile.test").warning("after")
    assert "sessile: WARNING: after" in capsys.readouterr().err


@pytest.mark.parametrize("stored, fragment", [({"run": {"dt": -1}}, "config_json: run.dt"),
                                              ([1, 2], "config_json: (top level)")])
def test_resume_of_a_stored_config_that_is_json_but_not_a_config(short_run, tmp_path, capsys, stored, fragment):
    path = _copy(short_run, tmp_path)
    with h5py.File(path, "r+") as f:
        f.attrs["config_json"] = json.dumps(stored)
    code, _, err = run_cli(capsys, "simulate", "--resume", path, "--steps", "2", "-q")
    _one_line(code, err, "bad.h5: not a valid sessile trajectory (", fragment)


@pytest.mark.parametrize("command", ["info", "check", "export", "resume", "analyze"])
def test_a_truncated_trajectory_is_one_line_everywhere(short_run, tmp_path, capsys, command):
    import os

    path = _copy(short_run, tmp_path)
    os.truncate(path, os.path.getsize(path) // 2)
    code, _, err = run_cli(capsys, *_COMMANDS[command](path, tmp_path))
    _one_line(code, err, "bad.h5: not a valid sessile trajectory (cannot open the HDF5 file")


def test_ctrl_c_guard_covers_import_sessile_only_for_the_command():
    """The sessile command guards SIGINT from the first line of ``import sessile`` (numpy and
    pydantic import there), restores the original handler once the CLI has loaded, and a
    program that merely imports the library keeps its own SIGINT handling."""
    import subprocess
    import sys as _sys

    probe = (
        "import signal, sys\n"
        "sys.orig_argv = [sys.executable] + {argv!r}\n"
        "import sessile\n"
        "h = signal.getsignal(signal.SIGINT)\n"
        "print(getattr(h, '__name__', h))\n"
        "import sessile.cli\n"
        "print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)\n"
    )
    for argv, guarded in ((["/venv/bin/sessile", "study"], True), (["-m", "sessile", "info"], True),
                          (["-m", "pytest"], False), (["myscript.py"], False)):
        out = subprocess.run([_sys.executable, "-c", probe.format(argv=argv)], capture_output=True, text=True,
                             timeout=120, preexec_fn=_default_sigint)
        assert out.returncode == 0, out.stderr
        first, restored = out.stdout.split()
        assert (first == "interrupted_while_importing") == guarded, (argv, first)
        assert restored == "True", argv
