"""Driver end to end: trajectory, resume bit for bit, SIGKILL, Ctrl-C, CLI."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from sessile import load_config
from sessile.io.trajectory import Trajectory
from sessile.simulation import Simulation
from sessile.writers import TrajectoryOutput

THREADS = min(2, os.cpu_count() or 1)
CONFIG = {"run": {"seed": 3, "threads": THREADS, "frame_interval": 0.05}}


def _fresh(path, steps):
    sim = Simulation(load_config(preset="thesis", overrides=CONFIG))
    sim.attach(TrajectoryOutput(path, interval=0.05))
    sim.run(steps=steps, progress=False)
    return sim


def _assert_same_colony(a, b):
    for name in ("id", "parent", "x", "u", "length", "l_split", "v", "omega", "birth_time"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.t == b.t and a.step == b.step


def test_resume_equals_an_uninterrupted_run_bit_for_bit(tmp_path):
    full = _fresh(tmp_path / "full.h5", 2500)
    # stop off the frame schedule (the last frame is written at step 1333), then resume
    _fresh(tmp_path / "part.h5", 1333)
    resumed = Simulation.from_trajectory(tmp_path / "part.h5")
    resumed.attach(TrajectoryOutput(tmp_path / "part.h5", interval=0.05, resume=True))
    resumed.run(steps=2500 - 1333, progress=False)
    assert full.n > 30
    _assert_same_colony(full.colony(), resumed.colony())
    with Trajectory(tmp_path / "full.h5") as a, Trajectory(tmp_path / "part.h5") as b:
        _assert_same_colony(a.frame(-1), b.frame(-1))
        steps_a = [f["step"] for f in a.frames_info()]
        steps_b = [f["step"] for f in b.frames_info()]
        assert set(steps_a) <= set(steps_b)  # b has the extra off-schedule frame at 1333
        assert 1333 in steps_b
        la, lb = a.lineage(), b.lineage()
        assert la["id"].tolist() == lb["id"].tolist()
        np.testing.assert_array_equal(la["division_time"].to_numpy(), lb["division_time"].to_numpy())


def test_the_last_frame_is_the_final_state(tmp_path):
    sim = _fresh(tmp_path / "run.h5", 137)
    with Trajectory(tmp_path / "run.h5") as traj:
        assert traj.frames_info()[-1]["step"] == 137
        _assert_same_colony(traj.frame(-1), sim.colony())
        assert traj.frames_info()[0]["step"] == 0
        assert [f["step"] for f in traj.frames_info()] == [0, 50, 100, 137]


def _simulate_cmd(out, *extra):
    return [sys.executable, "-m", "sessile", "simulate", "--preset", "thesis", "--out", str(out), "--quiet",
            "--frame-interval", "0.02",
            "--seed", "3", "--threads", str(THREADS), *extra]


def test_a_killed_run_leaves_every_finished_frame_readable_and_resumes(tmp_path):
    out = tmp_path / "killed.h5"
    proc = subprocess.Popen(_simulate_cmd(out, "--steps", "100000"), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    deadline = time.time() + 300  # the loop ends at 8 frames; a cold numba cache compiles first
    frames = 0
    while time.time() < deadline and frames < 8:
        time.sleep(0.3)
        if out.exists():
            try:
                with Trajectory(out) as t:
                    frames = len(t)
            except Exception:
                frames = 0
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert frames >= 8, proc.stderr.read().decode()
    with Trajectory(out) as traj:
        n = len(traj)
        assert n >= frames
        for k in range(n):
            c = traj.frame(k)
            assert np.all(np.isfinite(c.x))
        last_step = traj.frames_info()[-1]["step"]
    # resuming the killed run reproduces an uninterrupted one
    resumed = Simulation.from_trajectory(out)
    resumed.run(steps=200, progress=False)
    ref = Simulation(load_config(preset="thesis",
                                 overrides={"run": {"seed": 3, "threads": THREADS, "frame_interval": 0.02}}))
    ref.run(steps=last_step + 200, progress=False)
    _assert_same_colony(ref.colony(), resumed.colony())


def test_ctrl_c_stops_cleanly_with_the_file_intact(tmp_path):
    out = tmp_path / "int.h5"
    proc = subprocess.Popen(_simulate_cmd(out, "--steps", "100000"), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    deadline = time.time() + 60
    while time.time() < deadline:
        time.sleep(0.3)
        try:
            with Trajectory(out) as t:
                if len(t) >= 3:
                    break
        except Exception:
            pass
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err.decode()
    assert b"--resume" in err and b"Traceback" not in err
    with Trajectory(out) as traj:
        assert len(traj) >= 3
        info = traj.frames_info()
        assert info[-1]["step"] > info[-2]["step"]


def test_cli_simulate_writes_a_trajectory(tmp_path):
    out = tmp_path / "cli.h5"
    r = subprocess.run(_simulate_cmd(out, "--until-cells", "20"), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    with Trajectory(out) as traj:
        assert traj.frame(-1).n >= 20
        assert traj.config["run"]["seed"] == 3


def test_missing_and_corrupt_files_exit_2(tmp_path):
    r = subprocess.run([sys.executable, "-m", "sessile", "simulate", str(tmp_path / "nope.toml")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "nope.toml" in r.stderr and "Traceback" not in r.stderr
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"not hdf5 at all")
    r = subprocess.run([sys.executable, "-m", "sessile", "simulate", "--resume", str(bad)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "bad.h5" in r.stderr and "Traceback" not in r.stderr


def test_blow_up_keeps_the_earlier_frames_and_writes_no_garbage(tmp_path):
    grown = Simulation(load_config(preset="thesis", overrides={"run": {"seed": 4}}))
    grown.run(until_cells=40, progress=False)
    cfg = load_config(preset="thesis", overrides={"run": {"seed": 4, "dt": 0.004, "substeps": 1}})
    sim = Simulation(cfg, colony=grown.colony())
    sim.attach(TrajectoryOutput(tmp_path / "blow.h5", interval=0.004))
    from sessile import BlowUpError
    with pytest.raises(BlowUpError):
        sim.run(steps=5000, progress=False)
    with Trajectory(tmp_path / "blow.h5") as traj:
        assert len(traj) >= 1
        for k in range(len(traj)):
            c = traj.frame(k)
            assert np.all(np.isfinite(c.x))
        assert traj.frames_info()[-1]["step"] == sim.step  # the last completed step, not the blown-up state


def _one_line_exit_2(args, *names):
    r = subprocess.run([sys.executable, "-m", "sessile", *args], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    for name in names:
        assert name in r.stderr
    return r.stderr


@pytest.mark.parametrize("toml, field", [
    ("[physics]\nstiffness = -1\n", "physics.stiffness"),
    ("[run]\ndt = 0\n", "run.dt"),
    ("[physics]\nstiffnes = 3\n", "physics.stiffnes"),
    ("[growth]\nrate = 'fast'\n", "growth.rate"),
    ("[run]\ndt = inf\n", "run.dt"),
    ("[physics]\nstiffness = inf\n", "physics.stiffness"),
    ("[growth]\nrate = nan\n", "growth.rate"),
])
def test_bad_configs_are_rejected_with_the_field_named(tmp_path, toml, field):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(toml)
    _one_line_exit_2(["simulate", str(cfg), "--out", str(tmp_path / "x.h5")], field)


def test_option_type_errors_are_one_line():
    _one_line_exit_2(["simulate", "--until-cells", "abc"], "--until-cells")
    _one_line_exit_2(["nonexistent-command"], "nonexistent-command")


def test_corrupt_axes_and_coordinates_in_a_file_give_one_line(tmp_path):
    import h5py

    path = tmp_path / "run.h5"
    _fresh(path, 120)
    with h5py.File(path, "r+") as f:
        f["cells/u"][-1] = [0.0, 0.0]  # a zero axis in the last frame
        f["cells/x"][0] = [np.nan, 0.0]  # a NaN centre in frame 0
    for args in (["analyze", str(path), "--out", str(tmp_path / "a")],
                 ["render", str(path), "--out", str(tmp_path / "c.png")],
                 ["export", str(path), "--format", "csv", "--out", str(tmp_path / "c.csv")]):
        _one_line_exit_2(args, "Colony.u")
    _one_line_exit_2(["render", str(path), "--frame", "0", "--out", str(tmp_path / "d.png")], "Colony.x")


def test_resume_is_exact_with_parallel_kernels_and_row_refreshes(tmp_path, monkeypatch):
    # above 2048 cells the parallel kernels run, and rows are refreshed between rebuilds
    # (from 2048 cells here; the engine's own threshold is larger)
    from sessile import Colony
    from sessile.analysis.synthetic import planted_domains
    from sessile.engine.cpu import backend

    monkeypatch.setattr(backend, "REFRESH_MIN_CELLS", 2048)

    c, _ = planted_domains(n_side=11, seed=2)
    assert c.n > 2048
    start = Colony(x=c.x, u=c.u, length=c.length, v=0.5 * np.log(4) * (c.x - c.x.mean(axis=0)))
    cfg = load_config(preset="thesis", overrides={"run": {"seed": 1, "threads": THREADS}})

    def run(path, steps):
        sim = Simulation(cfg, colony=start)
        sim.attach(TrajectoryOutput(path, interval=0.05))
        sim.run(steps=steps, progress=False)
        return sim

    full = run(tmp_path / "full.h5", 160)
    assert full.state.nlist.refreshes > 0
    run(tmp_path / "part.h5", 77)
    resumed = Simulation.from_trajectory(tmp_path / "part.h5")
    resumed.run(steps=160 - 77, progress=False)
    _assert_same_colony(full.colony(), resumed.colony())


def test_generation_is_reported_next_to_n(tmp_path):
    import math

    import pandas as pd

    path = tmp_path / "g.h5"
    _fresh(path, 1200)
    out = tmp_path / "analysis"
    r = subprocess.run([sys.executable, "-m", "sessile", "analyze", str(path), "--out", str(out), "--quiet",
                        "--repeats", "2"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    summary = pd.read_csv(out / "summary.csv")
    alpha = load_config(preset="thesis").growth.rate
    assert summary["generation"].iloc[0] == pytest.approx(summary["t"].iloc[0] * alpha / math.log(2))
    assert list(summary.columns).index("generation") == list(summary.columns).index("t") + 1
    text = subprocess.run([sys.executable, "-m", "sessile", "info", str(path)], capture_output=True, text=True,
                          timeout=60).stdout
    assert " g " in text.splitlines()[2] + " "


def test_a_loaded_colony_with_rods_or_daughters_shorter_than_a_diameter_is_refused():
    """The contact geometry assumes l >= d (axis half-length >= 0); a colony that breaks it,
    or whose division lengths would give daughters below d, is refused naming the field."""
    import numpy as np
    import pytest

    from sessile import Colony, load_config
    from sessile.errors import InputError
    from sessile.simulation import Simulation

    cfg = load_config(overrides={"run": {"threads": 1}})
    x = [[0.0, 0.0], [0.0, 2.0]]
    u = [[1.0, 0.0], [1.0, 0.0]]
    with pytest.raises(InputError, match=r"colony\.length = 0\.8 at cell index 1 .*physics\.diameter = 1"):
        Simulation(cfg, colony=Colony(x=x, u=u, length=[3.0, 0.8], l_split=[5.0, 5.0]))
    with pytest.raises(InputError,
                       match=r"colony\.l_split = 2 at cell index 0 .*growth\.fraction_min = 0\.45 .*>= 2\.22"):
        Simulation(cfg, colony=Colony(x=x, u=u, length=[1.5, 3.0], l_split=[2.0, 5.0]))
    # at the limits it loads: l = d, and l_split = d / fraction_min
    sim = Simulation(cfg, colony=Colony(x=x, u=u, length=[1.0, 2.0], l_split=[1.0 / 0.45, 5.0]))
    assert sim.n == 2
    assert np.all(sim.colony().length >= 1.0)


def test_auto_substeps_survive_a_large_time_step():
    """With run.dt = 1e-2 (about ten sub-steps needed) "auto" used to meet a new contact at the
    full step length and blew up near N = 17; the floor (the velocity-Verlet limit for a light
    contact) keeps it stable, in 2D and 3D, and leaves the default dt = 1e-3 unchanged."""
    from sessile import load_config
    from sessile.simulation import Simulation

    assert Simulation(load_config(overrides={"run": {"threads": 1}})).stepper.substep_floor == 1
    for over in ({}, {"run": {"dimensions": 3}, "walls": {"kind": "substrate"}}):
        run = {"dt": 1e-2, "threads": 1, **over.get("run", {})}
        sim = Simulation(load_config(overrides={**over, "run": run}))
        floor = sim.stepper.substep_floor  # 9-10 for the fitted defaults (their lightest contact)
        assert 5 <= floor <= 20
        sim.run(until_cells=300, progress=False)  # raised BlowUpError at N ~ 17 before
        assert sim.n >= 300 and sim.mean_substeps >= floor


def test_a_compressed_colony_is_not_reported_as_an_unstable_step():
    """An overlap above run.max_overlap reached with every sub-step inside its stability
    limit is the colony's growth pressure (the fitted default near 4.9e4 cells): the message
    says so and names stiffness, drag and max_overlap, not run.dt. A low max_overlap makes a
    small colony reach it; the literal scheme at a large dt still reports an instability."""
    import pytest

    from sessile import load_config
    from sessile.errors import BlowUpError
    from sessile.simulation import Simulation

    sim = Simulation(load_config(overrides={"run": {"threads": 1, "max_overlap": 0.05}}))
    with pytest.raises(BlowUpError, match=r"overlap 0\.05\d* d > run\.max_overlap = 0\.05 with each sub-step "
                                          r"inside its stability limit .*compressed.*physics\.stiffness = 2e\+06"
                                          r".*physics\.drag = 4\.98.*growth\.p_stall = 10000.*run\.max_overlap") as info:
        sim.run(until_cells=5000, progress=False)
    assert "unstable:" not in str(info.value) and "smaller run.dt" not in str(info.value)
    assert 200 < sim.n < 5000  # the overlaps of a growing default colony reach 0.05 d near 500 cells
    unstable = Simulation(load_config(overrides={"run": {"threads": 1, "dt": 0.004, "substeps": 1}}))
    with pytest.raises(BlowUpError, match=r"The integration is unstable: the time step run\.dt = 0\.004"):
        unstable.run(until_cells=5000, progress=False)


@pytest.mark.parametrize("walls, names", [
    ({"kind": "channel", "width": 8.0, "length": 60.0},
     r"In a channel .*wall friction.*physics\.friction_wall = 0\.8 or physics\.drag = 4\.98, shorten walls\.length = 60"),
    ({"kind": "well", "radius": 10.0}, r"A well keeps every cell.*widen walls\.radius"),
])
def test_a_compressed_channel_or_well_names_its_own_cause(walls, names):
    """In a channel the pressure comes from pushing cells along the walls to the open ends,
    in a well from filling it: the compression message says so and names the knobs of that
    geometry, not the open colony's radius (a thesis channel of 24 x 200 d was told about
    "the fitted default near N = 4.9e4")."""
    from sessile import load_config
    from sessile.errors import BlowUpError
    from sessile.simulation import Simulation

    sim = Simulation(load_config(overrides={"run": {"threads": 1, "max_overlap": 0.1}, "walls": walls}))
    with pytest.raises(BlowUpError, match=r"compressed beyond the overlaps .*" + names) as info:
        sim.run(until_cells=3000, progress=False)
    assert "radius (the fitted default" not in str(info.value) and "smaller run.dt" not in str(info.value)


def test_the_smaller_daughter_is_set_by_fraction_max_too():
    """A mother splits at p in [fraction_min, fraction_max] into p L and (1 - p) L: with
    fraction_max = 0.95 a daughter can be 0.05 L, which the checks must see (they looked at
    fraction_min alone, and such a daughter, h < 0, reached the kernels)."""
    import pytest

    from sessile import Colony, load_config
    from sessile.config import ConfigError
    from sessile.errors import InputError
    from sessile.simulation import Simulation

    with pytest.raises((ConfigError, InputError), match=r"1 - growth\.fraction_max = 0\.05 gives daughters"):
        Simulation(load_config(overrides={"growth": {"fraction_min": 0.45, "fraction_max": 0.95}}))
    # the division lengths of a loaded colony under an asymmetric split: >= d / 0.3
    cfg = load_config(overrides={"run": {"threads": 1}, "growth": {"fraction_min": 0.45, "fraction_max": 0.7,
                                                                   "split_min": 3.5}})
    col = Colony(x=[[0.0, 0.0]], u=[[1.0, 0.0]], length=[2.0], l_split=[3.0])
    with pytest.raises(InputError, match=r"colony\.l_split = 3 .*1 - growth\.fraction_max = 0\.3.*>= 3\.33"):
        Simulation(cfg, colony=col)


# ---------------------------------------------------------------- writers, library checks, resume
def test_writers_get_the_protocol_calls_in_order_and_a_non_writer_is_refused():
    from sessile.errors import InputError
    from sessile.writers import WriterBase

    class Calls(WriterBase):
        def __init__(self):
            super().__init__(interval=0.05)
            self.calls = []

        def open(self, sim):
            self.calls.append(("open", sim.step))

        def add_lineage(self, ids, parents, birth_time):
            self.calls.append(("lineage", len(ids)))

        def write(self, sim):
            self.calls.append(("write", sim.step))

        def close(self, failed=False):
            self.calls.append(("close", failed))

    sim = Simulation(load_config(preset="thesis", overrides=CONFIG))
    with pytest.raises(InputError, match=r"^writer dict: has no interval, resume, open, write, add_lineage, "
                                         r"add_divisions, add_exits, close of the Writer protocol"):
        sim.attach({"interval": 0.1})
    w = Calls()
    sim.attach(w)
    sim.run(steps=120, progress=False)
    assert w.calls[:3] == [("open", 0), ("lineage", 2), ("write", 0)]
    writes = [c[1] for c in w.calls if c[0] == "write"]
    assert writes == [0, 50, 100, 120] and w.calls[-1] == ("close", False)
    # an error during the run closes the writers with failed=True
    sim.stepper.rate2 = float("inf")
    w.calls.clear()
    with pytest.raises(Exception, match="sub-steps per step"):
        sim.run(steps=5, progress=False)
    assert w.calls[-1] == ("close", True)


def test_the_library_refuses_bad_threads_and_mappings_in_one_line():
    import numba

    from sessile.errors import InputError

    limit = int(numba.config.NUMBA_NUM_THREADS)
    with pytest.raises(InputError, match=rf"^run\.threads: must be an integer from 1 to {limit} .*got {limit + 1}$"):
        Simulation(load_config(overrides={"run": {"threads": limit + 1}}))
    with pytest.raises(InputError, match=r"^analysis\.mappings: unknown mapping 'cosine'; valid names: "):
        Simulation(load_config(overrides={"analysis": {"mappings": ["heaviside", "cosine"]}}))


def test_resume_is_refused_for_another_out_file(tmp_path, capsys):
    from cli_helpers import assert_one_line_error, run_cli

    _fresh(tmp_path / "r.h5", 60)
    with Trajectory(tmp_path / "r.h5") as traj:
        before = len(traj)
    code, _, err = run_cli(capsys, "simulate", "--resume", tmp_path / "r.h5", "--out", tmp_path / "other.h5",
                           "--steps", "10", "-q")
    assert_one_line_error(code, err, f"--out {tmp_path / 'other.h5'}", f"--resume {tmp_path / 'r.h5'}")
    assert not (tmp_path / "other.h5").exists()
    with Trajectory(tmp_path / "r.h5") as traj:
        assert len(traj) == before
    # --out naming the resumed file itself is what --resume does anyway
    code, _, err = run_cli(capsys, "simulate", "--resume", tmp_path / "r.h5", "-o", tmp_path / "r.h5",
                           "--steps", "10", "-q")
    assert code == 0, err
    with Trajectory(tmp_path / "r.h5") as traj:
        assert len(traj) == before + 1 and traj.frames_info()[-1]["step"] == 70


@pytest.mark.parametrize("dim", [2, 3])
def test_a_resume_whose_stored_walls_were_edited_to_cut_the_cells_names_the_walls(tmp_path, capsys, dim):
    import json

    import h5py

    from cli_helpers import assert_one_line_error, run_cli
    from sessile.errors import InputError

    over = {"walls": {"kind": "channel", "width": 6.0, "length": 14.0}, "run": {"seed": 3, "threads": 1,
                                                                              "dimensions": dim}}
    path = tmp_path / "ch.h5"
    sim = Simulation(load_config(overrides=over))
    sim.attach(TrajectoryOutput(path, interval=0.5))
    sim.run(steps=2500, progress=False)
    assert sim.n > 10
    # unedited, the pressed-on walls do not stop the resume
    Simulation.from_trajectory(path)
    with h5py.File(path, "r+") as f:
        cfg = json.loads(f.attrs["config_json"])
        cfg["walls"]["width"] = 3.0
        f.attrs["config_json"] = json.dumps(cfg)
    with pytest.raises(InputError, match=rf"^{path}: stored config: walls\.width = 3: the channel's wall "
                                         r"intersects the resumed cells \(overlap .*make the channel wider"):
        Simulation.from_trajectory(path)
    code, _, err = run_cli(capsys, "simulate", "--resume", path, "--steps", "10", "-q")
    assert_one_line_error(code, err, "walls.width = 3", "resumed cells")
    assert "run.dt" not in err


@pytest.mark.parametrize("dim", [2, 3])
def test_an_open_channel_that_empties_ends_cleanly(tmp_path, capsys, dim):
    from cli_helpers import run_cli

    # one seed along a channel barely longer than it: both daughters of its first division leave
    toml = tmp_path / "short.toml"
    toml.write_text(f'[seed]\nkind = "one"\n[walls]\nkind = "channel"\nwidth = 1.5\nlength = 3.2\n'
                    f"[run]\nthreads = 1\ndimensions = {dim}\n")
    out = tmp_path / "e.h5"
    code, stdout, err = run_cli(capsys, "simulate", toml, "--out", out, "--steps", "3000", "-q")
    assert code == 0, err
    assert "every cell has left the channel through its open ends" in err and "Traceback" not in err
    assert f"{out}: N = 0 cells" in stdout and "; 2 cells left the channel" in stdout
    with Trajectory(out) as traj:
        last = traj.frame(-1)
        assert last.n == 0 and last.step < 3000
        assert traj.extra(-1, "torque").shape == (0, 1 if dim == 2 else 3)
        lineage = traj.lineage()
    # the seed divided; its two daughters left, the last at the time of the empty frame
    assert lineage["parent"].tolist() == [-1, 0, 0]
    assert lineage["exit_time"].iloc[1:].notna().all() and lineage["exit_time"].max() == pytest.approx(last.t)
    # the Python API ends the same way, and a resume of the empty file ends at once
    sim = Simulation.from_trajectory(out)
    sim.run(steps=100, progress=False)
    assert sim.emptied and sim.n == 0 and sim.step == last.step


def test_the_library_refuses_a_seed_file_spread_beyond_the_bound(tmp_path):
    from sessile.colony import Colony
    from sessile.errors import InputError
    from sessile.io.trajectory import write_colony

    seed = tmp_path / "seed.h5"
    far = Colony(x=[[0.0, 0.0], [3e5, 0.0]], u=[[1.0, 0.0], [1.0, 0.0]], length=[3.0, 3.0], t=0.0, step=0)
    write_colony(seed, far)
    cfg = load_config(overrides={"seed": {"kind": "file", "file": str(seed)}, "run": {"threads": 1}})
    with pytest.raises(InputError, match=rf"^seed\.file {seed}.*beyond the bound"):
        Simulation(cfg)
    near = Colony(x=[[0.0, 0.0], [0.0, 3.0]], u=[[1.0, 0.0], [1.0, 0.0]], length=[3.0, 3.0], t=0.0, step=0)
    write_colony(seed, near)
    assert Simulation(cfg).n == 2
