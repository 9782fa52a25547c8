"""Data safety: no silent data loss (A), no partial output that looks complete (B),
no garbage frames (C). Small colonies only; the SIGKILL tests run real child processes."""
from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sessile import load_config
from sessile.checks import check_state
from sessile.errors import BlowUpError, InputError
from sessile.io.safe import WriterLock, lock_path
from sessile.io.trajectory import Trajectory, TrajectoryWriter, write_colony

from cli_helpers import assert_one_line_error, run_cli
from io_helpers import assert_colony_equal, synthetic_colony

TESTS_DIR = Path(__file__).parent


def _trajectory(path, n_frames=3):
    cols = [synthetic_colony(4 + k, seed=k, t=0.5 * k, step=k) for k in range(n_frames)]
    with TrajectoryWriter(path, config_json="{}", dim=2) as w:
        for c in cols:
            w.add_lineage(c.id, c.parent, c.birth_time)
            w.append_frame(c)
    return cols


def _frames_equal(path, cols):
    with Trajectory(path) as traj:
        assert len(traj) == len(cols)
        for k, c in enumerate(cols):
            assert_colony_equal(traj.frame(k), c)


def _sessile(*args, timeout=120, **kw):
    return subprocess.run([sys.executable, "-m", "sessile", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, **kw)


def _one_line(res, *fragments):
    assert res.returncode == 2, (res.returncode, res.stderr)
    lines = [ln for ln in res.stderr.strip().splitlines() if not ln.startswith("sessile: WARNING")]
    assert len(lines) == 1 and lines[0].startswith("sessile: error: ") and "Traceback" not in res.stderr, res.stderr
    for f in fragments:
        assert f in lines[0], (f, lines[0])


# --------------------------------------------------------------------------- A: silent data loss
def test_export_onto_its_own_input_is_refused(tmp_path, capsys):
    cols = _trajectory(tmp_path / "b.h5")
    for extra in ([], ["--overwrite"]):
        code, _, err = run_cli(capsys, "export", tmp_path / "b.h5", "--format", "csv", "--out", tmp_path / "b.h5",
                               *extra)
        assert_one_line_error(code, err, "b.h5", "input")
    _frames_equal(tmp_path / "b.h5", cols)


def test_existing_outputs_are_kept_without_overwrite(tmp_path, capsys):
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes\n")
    cols = _trajectory(tmp_path / "run.h5")
    src = tmp_path / "c.csv"
    pd.DataFrame({"x": [0.0, 3.0], "y": [0.0, 0.0], "length": [2.0, 2.0], "angle": [0.0, 90.0]}).to_csv(src,
                                                                                                        index=False)
    for args in (["simulate", "--out", notes, "--steps", "2", "-q"],
                 ["import", "csv", src, "--out", notes],
                 ["import", "cellprofiler", src, "--out", notes],
                 ["export", tmp_path / "run.h5", "--format", "csv", "--out", notes],
                 ["render", tmp_path / "run.h5", "--out", notes.with_suffix(".txt")]):
        code, _, err = run_cli(capsys, *args)
        assert_one_line_error(code, err, "notes.txt", "--overwrite")
        assert notes.read_text() == "my notes\n"
    # with --overwrite the replacement is atomic and complete
    code, _, err = run_cli(capsys, "import", "csv", src, "--out", tmp_path / "run.h5", "--overwrite")
    assert code == 0, err
    with Trajectory(tmp_path / "run.h5") as traj:
        assert len(traj) == 1 and traj.frame(0).n == 2
    assert not list(tmp_path.glob("*.partial")) and not list(tmp_path.glob(".*tmp*"))
    assert cols


def test_seed_file_equal_to_out_is_refused(tmp_path, capsys):
    seed = tmp_path / "seed.h5"
    write_colony(seed, synthetic_colony(3, seed=1))
    before = seed.read_bytes()
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[seed]\nkind = "file"\nfile = "{seed}"\n')
    code, _, err = run_cli(capsys, "simulate", cfg, "--out", seed, "--overwrite", "--steps", "2", "-q")
    assert_one_line_error(code, err, "seed.h5", "input")
    code, _, err = run_cli(capsys, "simulate", cfg, "--out", cfg, "--overwrite", "--steps", "2", "-q")
    assert_one_line_error(code, err, "c.toml", "input")
    assert seed.read_bytes() == before


@pytest.mark.parametrize("kind", ["dir", "fifo", "devnull", "empty"])
def test_special_outputs_are_refused(tmp_path, capsys, kind):
    _trajectory(tmp_path / "run.h5")
    if kind == "dir":
        target, what = tmp_path / "folder", "folder"
        target.mkdir()
    elif kind == "fifo":
        target, what = tmp_path / "pipe", "FIFO"
        os.mkfifo(target)
    elif kind == "devnull":
        target, what = Path(os.devnull), "device"
    else:
        target, what = "", "folder"  # typer turns '' into the path '.'

    for args in (["simulate", "--out", target, "--steps", "2", "--overwrite", "-q"],
                 ["export", tmp_path / "run.h5", "--format", "csv", "--out", target, "--overwrite"]):
        code, _, err = run_cli(capsys, *args)
        assert_one_line_error(code, err, what)
    if kind == "devnull":
        assert Path(os.devnull).is_char_device()


def test_failed_overwrite_keeps_the_old_trajectory(tmp_path, capsys):
    """A run that blows up right after its first frame does not replace the old file."""
    cols = _trajectory(tmp_path / "old.h5")
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[run]\ndt = 0.05\nsubsteps = 1\nframe_interval = 5.0\n")
    code, _, err = run_cli(capsys, "simulate", cfg, "--out", tmp_path / "old.h5", "--overwrite",
                           "--until-cells", "200", "-q")
    assert code == 2 and "blow-up" in err, err
    _frames_equal(tmp_path / "old.h5", cols)
    assert not (tmp_path / "old.h5.partial").exists()


def test_second_writer_is_refused_in_process(tmp_path):
    path = tmp_path / "w.h5"
    with TrajectoryWriter(path, config_json="{}", dim=2) as w:
        w.append_frame(synthetic_colony(3))
        assert lock_path(path).exists()
        with pytest.raises(InputError, match="w.h5: is being written by another sessile process"):
            TrajectoryWriter(path, config_json="{}", dim=2)
        with pytest.raises(InputError, match="being written"):
            TrajectoryWriter(path, config_json="{}", dim=2, resume=True)
    assert not lock_path(path).exists()
    # released at close: a study writes a temporary path, closes, then os.replace's it into place
    tmp = tmp_path / "task.h5.tmp"
    with TrajectoryWriter(tmp, config_json="{}", dim=2) as w:
        w.append_frame(synthetic_colony(3))
    os.replace(tmp, tmp_path / "task.h5")
    with TrajectoryWriter(tmp_path / "task.h5", config_json="{}", dim=2, resume=True) as w:
        assert w.last_frame == 0


HOLDER = r"""
import sys, time
sys.path.insert(0, sys.argv[2])
from io_helpers import synthetic_colony
from sessile.io.trajectory import TrajectoryWriter
w = TrajectoryWriter(sys.argv[1], config_json='{}', dim=2)
w.append_frame(synthetic_colony(3))
print("ready", flush=True)
time.sleep(600)
"""


def test_second_writer_gets_one_line_and_sigkill_releases_the_lock(tmp_path):
    path = tmp_path / "live.h5"
    child = subprocess.Popen([sys.executable, "-c", HOLDER, str(path), str(TESTS_DIR)], stdout=subprocess.PIPE,
                             text=True)
    try:
        assert child.stdout.readline().strip() == "ready"
        res = _sessile("simulate", "--resume", path, "--steps", "2", "-q")
        _one_line(res, "live.h5", "being written", f"pid {child.pid}")
        res = _sessile("simulate", "--out", path, "--overwrite", "--steps", "2", "-q")
        _one_line(res, "live.h5", "being written")
        with Trajectory(path) as traj:  # the live writer's frame is still there
            assert len(traj) == 1
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=30)
    assert lock_path(path).exists()  # a stale lock file blocks nothing once its holder is dead
    with WriterLock(path):
        pass
    with TrajectoryWriter(path, config_json="{}", dim=2, resume=True) as w:
        assert w.last_frame == 0


OVERWRITER = r"""
import sys
sys.path.insert(0, sys.argv[2])
import numpy as np
from io_helpers import synthetic_colony
from sessile.io.trajectory import TrajectoryWriter
w = TrajectoryWriter(sys.argv[1], config_json='{"new": 1}', dim=2, overwrite=True, publish_after=2)
print("ready", flush=True)
k = 0
while True:
    w.append_frame(synthetic_colony(20000, seed=100 + k, t=k, step=k), extra={"force": np.zeros((20000, 2))})
    print(k, flush=True)
    k += 1
"""


def test_sigkill_during_an_overwrite_keeps_the_old_or_a_valid_new_file(tmp_path):
    rng = random.Random(11)
    path = tmp_path / "target.h5"
    cols = _trajectory(path)
    delays = [0.0, 0.0] + [rng.uniform(0.0, 0.3) for _ in range(4)]
    deadline = time.monotonic() + 15.0
    guard = time.monotonic() + 180.0  # at least 3 trials however slow the machine; this only stops a hang
    trials = 0
    outcomes = set()
    while trials < 6 and (time.monotonic() < deadline or trials < 3) and time.monotonic() < guard:
        child = subprocess.Popen([sys.executable, "-c", OVERWRITER, str(path), str(TESTS_DIR)],
                                 stdout=subprocess.PIPE, text=True)
        assert child.stdout.readline().strip() == "ready"
        time.sleep(delays[trials])
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=30)
        trials += 1
        with Trajectory(path) as traj:
            if traj.config == {}:
                _frames_equal(path, cols)  # the old file, intact
                outcomes.add("old")
            else:
                assert traj.config == {"new": 1} and len(traj) >= 2  # published after 2 frames
                for k in range(len(traj)):
                    assert_colony_equal(traj.frame(k), synthetic_colony(20000, seed=100 + k, t=k, step=k))
                outcomes.add("new")
                cols = _trajectory(path)  # start the next trial from an old file again
    assert trials >= 3 and "old" in outcomes, outcomes


# --------------------------------------------------------------------------- B: partial output
def test_truncated_csv_export_is_detected_on_import(tmp_path, capsys):
    _trajectory(tmp_path / "run.h5", n_frames=3)  # frames of 4, 5, 6 cells
    code, _, err = run_cli(capsys, "export", tmp_path / "run.h5", "--format", "csv", "--out", tmp_path / "a.csv")
    assert code == 0, err
    lines = (tmp_path / "a.csv").read_text().splitlines(keepends=True)
    assert lines[0].startswith("frame,t,n_cells,")
    (tmp_path / "cut.csv").write_text("".join(lines[:-2]))  # cut at a line boundary inside the last frame
    code, _, err = run_cli(capsys, "import", "csv", tmp_path / "cut.csv", "--out", tmp_path / "c.h5")
    assert_one_line_error(code, err, "cut.csv", "frame 2 has 4 row(s) but its n_cells column says 6", "truncated")
    (tmp_path / "mid.csv").write_text("".join(lines)[:-30])  # cut inside the last line
    code, _, err = run_cli(capsys, "import", "csv", tmp_path / "mid.csv", "--out", tmp_path / "c.h5")
    assert code == 2 and not (tmp_path / "c.h5").exists(), err
    code, _, err = run_cli(capsys, "import", "csv", tmp_path / "cut.csv", "--frame", "1", "--out", tmp_path / "c.h5")
    assert code == 0, err  # an earlier, whole frame still imports


def test_a_failing_export_leaves_no_partial_file(tmp_path, monkeypatch):
    from sessile.io import export

    _trajectory(tmp_path / "run.h5")
    real = export.colony_table
    calls = []

    def flaky(colony, frame=0):
        calls.append(frame)
        if len(calls) == 2:
            raise KeyboardInterrupt  # like a kill in the middle of the second frame
        return real(colony, frame)

    monkeypatch.setattr(export, "colony_table", flaky)
    (tmp_path / "a.csv").write_text("old export\n")
    with pytest.raises(KeyboardInterrupt):
        export.export_trajectory(tmp_path / "run.h5", "csv", tmp_path / "a.csv")
    assert (tmp_path / "a.csv").read_text() == "old export\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "run.h5"]


def test_reused_analysis_folder_is_cleared_and_marked_complete(planted_colony_file, tmp_path, capsys):
    from sessile.reporting.report import MANIFEST, MARKER

    out = tmp_path / "out"
    args = ["analyze", planted_colony_file, "--repeats", "1", "-q", "--out", out]
    code, _, err = run_cli(capsys, *args, "--ct", "0.8,0.9")
    assert code == 0, err
    assert (out / MARKER).is_file() and (out / "figures" / "summary_S_sigma.png").is_file()
    listed = json.loads((out / MANIFEST).read_text())["files"]
    assert "domains.h5" in listed and "figures/summary_S_sigma.png" in listed
    (out / "my_notes.txt").write_text("keep me")
    (out / "figures" / "my_plot.png").write_bytes(b"mine")
    code, _, err = run_cli(capsys, *args, "--ct", "0.9")
    assert_one_line_error(code, err, "earlier analysis", "--overwrite")
    code, _, err = run_cli(capsys, *args, "--ct", "0.9", "--overwrite")
    assert code == 0, err
    assert not (out / "figures" / "summary_S_sigma.png").exists()  # the earlier analysis's figure is gone
    assert (out / "my_notes.txt").read_text() == "keep me" and (out / "figures" / "my_plot.png").exists()
    assert set(pd.read_csv(out / "summary.csv")["ct"]) == {0.9}
    assert (out / MARKER).is_file()
    assert not [p for p in out.rglob(".*tmp*")]


def test_a_killed_analysis_leaves_no_marker_and_is_cleared_next_time(planted_colony_file, tmp_path, monkeypatch):
    from sessile.reporting import report
    from sessile.commands.analyze import analyze_file
    from sessile.config import AnalysisConfig

    out = tmp_path / "out"
    cfg = AnalysisConfig(mappings=["linear"], ct=[0.8, 0.9], repeats=1)
    analyze_file(planted_colony_file, out, config=cfg, quiet=True)
    assert (out / report.MARKER).exists()
    real = report.save_figure
    count = []

    def dies(fig, stem):
        count.append(stem)
        if len(count) == 3:
            raise KeyboardInterrupt
        return real(fig, stem)

    monkeypatch.setattr(report, "save_figure", dies)
    with pytest.raises(KeyboardInterrupt):
        analyze_file(planted_colony_file, out, config=cfg.model_copy(update={"ct": [0.9]}), quiet=True)
    assert not (out / report.MARKER).exists()
    assert not (out / "summary.csv").exists() or set(pd.read_csv(out / "summary.csv")["ct"]) == {0.9}
    assert not (out / "figures" / "summary_S_sigma.png").exists()  # old figures went before new files came
    monkeypatch.setattr(report, "save_figure", real)
    analyze_file(planted_colony_file, out, config=cfg.model_copy(update={"ct": [0.9]}), quiet=True)
    assert (out / report.MARKER).exists() and not [p for p in out.rglob(".*tmp*")]


# --------------------------------------------------------------------------- C: garbage frames
def test_rods_flying_apart_stop_the_run_and_no_committed_frame_is_garbage(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[run]\ndt = 0.05\nsubsteps = 1\nframe_interval = 0.05\n")
    out = tmp_path / "r.h5"
    res = _sessile("simulate", cfg, "--out", out, "--until-cells", "500", "-q")
    _one_line(res, "blow-up")
    config = load_config(cfg)
    with Trajectory(out) as traj:
        assert len(traj) >= 1
        for k in range(len(traj)):
            c = traj.frame(k)
            check_state(c.x, c.v, c.omega[:, 0], c.length, config)  # raises on a garbage frame


def _extent_numpy(pos, vel, omega, length):
    """The blow-up check's (fastest tip speed, largest distance from the centroid) in numpy."""
    n = len(pos)
    spin = np.sqrt(np.sum(np.square(np.reshape(omega, (n, -1))), axis=1))
    tip = np.sqrt(np.sum(np.square(vel), axis=1)) + spin * 0.5 * length
    dist = np.sqrt(np.sum(np.square(pos - pos.mean(axis=0)), axis=1))
    return float(np.max(tip)), float(np.max(dist))


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.filterwarnings("ignore:invalid value")
def test_state_extent_equals_numpy(dim):
    from sessile.engine.extent import state_extent

    rng = np.random.default_rng(dim)
    n = 500
    pos = rng.normal(0.0, 30.0, (n, dim)) + 1e3
    vel = rng.normal(0.0, 1.0, (n, dim))
    omega = rng.normal(0.0, 2.0, n if dim == 2 else (n, 3))
    length = rng.uniform(1.5, 5.0, n)
    assert np.allclose(state_extent(pos, vel, omega, length), _extent_numpy(pos, vel, omega, length),
                       rtol=1e-12, atol=0.0)
    assert state_extent(pos[:0], vel[:0], omega[:0], length[:0]) == (0.0, 0.0)
    # non-finite values come out as numpy's max gives them: NaN stays NaN, inf gives inf
    for array, k, value in [(vel, 7, np.nan), (vel, 8, np.inf), (omega, 3, np.nan), (pos, 9, np.nan),
                            (pos, 10, np.inf), (length, 11, np.inf)]:
        bad = [a.copy() for a in (pos, vel, omega, length)]
        which = [a is array for a in (pos, vel, omega, length)].index(True)
        bad[which][k] = value
        got, want = state_extent(*bad), _extent_numpy(*bad)
        np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
        np.testing.assert_array_equal(np.isinf(got), np.isinf(want))


@pytest.mark.parametrize("toml, fragment", [
    ("[growth]\nsplit_mean = 0.5\nsplit_min = 0.4\nsplit_max = 0.6\n", "shorter than one diameter"),
    ("[seed]\nlength = 20.0\n", "below seed.length"),
    ("[physics]\nstiffness = 1e300\n", "physics.stiffness"),
    ("[physics]\ndensity = 1e-300\n", "physics.density"),
    ("[run]\nsubsteps = 5000\n", "cap of 1000"),
])
def test_meaningless_parameters_are_rejected_at_load(tmp_path, capsys, toml, fragment):
    cfg = tmp_path / "c.toml"
    cfg.write_text(toml)
    t0 = time.monotonic()
    code, _, err = run_cli(capsys, "simulate", cfg, "--out", tmp_path / "r.h5", "--steps", "10", "-q")
    assert_one_line_error(code, err, fragment)
    assert time.monotonic() - t0 < 30 and not (tmp_path / "r.h5").exists()


def test_substep_cap_stops_a_run_that_stiffens(tmp_path):
    from sessile.simulation import Simulation

    sim = Simulation(load_config(overrides={"run": {"seed": 1}}))
    sim.stepper.rate2 = float("inf")  # what an absurdly stiff contact gives
    with pytest.raises(BlowUpError, match="sub-steps per step, above the cap of 1000"):
        sim.run(steps=1, progress=False)


def test_substep_cap_of_an_overdamped_run_names_its_own_remedies():
    """The overdamped bound (dt lambda <= 1) depends on k_n and zeta, not on the density."""
    from sessile.simulation import Simulation

    sim = Simulation(load_config(overrides={"run": {"seed": 1}, "physics": {"dynamics": "overdamped"}}))
    sim.stepper.rate2 = 2.5e6  # lambda [sqrt(g/d)]: 2500 sub-steps of dt = 1e-3
    with pytest.raises(BlowUpError, match=r"need 2500 sub-steps per step, above the cap of 1000: "
                                          r"physics\.stiffness = 2e\+06 against the overdamped friction "
                                          r"\(zeta = 3\.91\).*raise physics\.friction_length") as info:
        sim.run(steps=1, progress=False)
    assert "density" not in str(info.value)


FULL_DISK = r"""
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
limit = int(sys.argv[1])
resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
from sessile.cli import main
main(sys.argv[2:])
"""


def test_a_full_disk_stops_the_run_with_one_line_and_keeps_every_good_frame(tmp_path):
    out = tmp_path / "r.h5"
    res = subprocess.run([sys.executable, "-c", FULL_DISK, "1500000", "simulate", "--out", str(out),
                          "--until-cells", "400", "--frame-interval", "0.02", "-q"],
                         capture_output=True, text=True, timeout=300)
    _one_line(res, "r.h5", "no room for frame", "the file keeps frames 0..")
    kept = int(res.stderr.split("frames 0..")[1].split()[0])
    with Trajectory(out) as traj:
        assert len(traj) == kept + 1
        for k in range(len(traj)):
            c = traj.frame(k)
            np.testing.assert_allclose(np.hypot(*c.u.T), 1.0)
    assert not lock_path(out).exists()
