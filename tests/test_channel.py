"""Channels: exits through the open ends (removal, lineage exit times, exact resume), the
file format with exits (and version-1 files without them), and bad wall input."""
import json

import h5py
import numpy as np
import pytest

from cli_helpers import assert_simulate_refuses, run_cli
from io_helpers import FrameRecorder, assert_exits_at_the_open_ends, assert_same_engine_state
from sessile import load_config
from sessile.errors import InputError
from sessile.io.trajectory import Trajectory
from sessile.simulation import Simulation
from sessile.writers import TrajectoryOutput

CHANNEL = {"kind": "channel", "width": 5.0, "length": 24.0}


def _config(**walls):
    return load_config(preset="thesis", overrides={"walls": {**CHANNEL, **walls}, "run": {"threads": 1}})


def test_cells_leaving_the_open_ends_are_removed_at_the_step_they_cross():
    cfg = _config()
    sim = Simulation(cfg)
    rec = FrameRecorder(interval=cfg.run.dt)  # a frame after every step
    sim.attach(rec)
    sim.run(steps=2500, progress=False)
    assert len(rec.exits) > 20
    half = 0.5 * CHANNEL["length"]
    assert_exits_at_the_open_ends(rec, cfg.run.dt, half, 0.05, sim.step)
    for frame in rec.frames.values():
        assert all(abs(x) <= half for x, _ in frame.values())


def test_exit_times_go_to_the_lineage_table_and_account_for_every_cell(tmp_path):
    cfg = _config()
    sim = Simulation(cfg)
    sim.attach(TrajectoryOutput(tmp_path / "ch.h5", interval=0.1))
    sim.run(steps=2500, progress=False)
    with Trajectory(tmp_path / "ch.h5") as traj:
        lin = traj.lineage().set_index("id")
        last = traj.frame(-1)
        first_seen = {}
        for k in range(len(traj)):
            c = traj.frame(k)
            for i in c.id.tolist():
                first_seen.setdefault(i, c.t)
        assert traj.attrs["format_version"] == 2
    exited = lin["exit_time"].notna()
    assert exited.sum() > 20
    # alive = born - divided - exited, and a cell that left never divides afterwards
    alive = lin.index[lin["division_time"].isna() & ~exited]
    assert sorted(alive) == sorted(last.id.tolist())
    assert (lin.loc[exited, "division_time"].isna()).all()
    assert (lin.loc[exited, "exit_time"] >= lin.loc[exited, "birth_time"]).all()
    assert (lin.loc[exited, "exit_time"] <= last.t).all()


def test_a_resumed_channel_run_equals_a_straight_one_bit_for_bit(tmp_path):
    cfg = _config()
    full = Simulation(cfg)
    full.attach(TrajectoryOutput(tmp_path / "full.h5", interval=0.1))
    full.run(steps=2600, progress=False)
    part = Simulation(cfg)
    part.attach(TrajectoryOutput(tmp_path / "part.h5", interval=0.1))
    part.run(steps=1333, progress=False)  # off the frame schedule; exits before and after
    resumed = Simulation.resume(tmp_path / "part.h5")
    resumed.attach(TrajectoryOutput(tmp_path / "part.h5", interval=0.1, resume=True))
    resumed.run(steps=2600 - 1333, progress=False)
    assert_same_engine_state(full, resumed)
    with Trajectory(tmp_path / "full.h5") as f1, Trajectory(tmp_path / "part.h5") as f2:
        l1, l2 = f1.lineage(), f2.lineage()
        assert l1["exit_time"].notna().sum() > 10
        assert l1.equals(l2)


def test_a_version_1_file_without_exits_is_read_and_resumed(tmp_path):
    """Files written before the exits table existed (format version 1: no /exits, no
    /frames/exit_rows) read as before, with exit_time NaN, and resume into version 2."""
    cfg = load_config(preset="thesis", overrides={"run": {"threads": 1}})
    sim = Simulation(cfg)
    path = tmp_path / "old.h5"
    sim.attach(TrajectoryOutput(path, interval=0.2))
    sim.run(steps=600, progress=False)
    with h5py.File(path, "a") as f:  # make it exactly the version-1 layout
        del f["exits"]
        del f["frames/exit_rows"]
        f.attrs["format_version"] = 1
    with Trajectory(path) as traj:
        assert traj.format_version == 1 and len(traj) == 4
        lin = traj.lineage()
        np.testing.assert_array_equal(traj.frame(-1).x, sim.colony().x)
    assert lin["exit_time"].isna().all() and len(lin) > 2
    resumed = Simulation.resume(path)
    resumed.attach(TrajectoryOutput(path, interval=0.2, resume=True))
    resumed.run(steps=200, progress=False)
    with Trajectory(path) as traj:
        assert traj.format_version == 2 and len(traj) == 5
        assert traj.lineage()["exit_time"].isna().all()


def test_the_seeds_are_drawn_inside_a_narrow_channel():
    cfg = load_config(preset="thesis", overrides={"walls": {"kind": "channel", "width": 1.6}, "run": {"threads": 1}})
    sim = Simulation(cfg)
    s = sim.backend.snapshot(sim.state)
    assert np.all(np.abs(s["u"][:, 1]) < 0.3)  # lying along the channel, the only way they fit


@pytest.mark.parametrize("toml, fragments", [
    ('[walls]\nkind = "channel"\nwidth = 0.8\n', ["walls.width = 0.8", "not wider than one cell"]),
    ('[walls]\nkind = "channel"\nwidth = 1.0\n', ["walls.width = 1", "not wider than one cell"]),
    ('[walls]\nkind = "well"\nradius = -2\n', ["walls.radius", "greater than 0", "-2"]),
    ('[walls]\nkind = "well"\nradius = 0\n', ["walls.radius", "greater than 0"]),
    ('[walls]\nkind = "box"\n', ["walls.kind", "'box'"]),
    ('[walls]\nkind = "well"\n', ["walls", "needs radius"]),
    ('[walls]\nkind = "channel"\nwidth = 4\nradius = 3\n', ["walls", "radius = 3 is for kind = 'well'"]),
    ('[walls]\nkind = "well"\nradius = 1.5\n', ["walls.radius = 1.5", "intersects the seed cells"]),
    ('[walls]\nkind = "channel"\nwidth = 4\nlength = 2\n', ["walls.length = 2", "not longer than a seed cell"]),
    ('[physics]\ndynamics = "overdamped"\ndrag = 0\n', ["physics.drag = 0", "physics.friction_length"]),
    ('[physics]\ndynamics = "overdamped"\n[run]\nsubsteps = 1\n', ["run.substeps = 1", "run.dt = 0.001"]),
    ('[physics]\ndynamics = "brownian"\n', ["physics.dynamics", "'brownian'"]),
])
def test_bad_walls_and_dynamics_are_one_line_and_exit_2(tmp_path, capsys, toml, fragments):
    assert_simulate_refuses(tmp_path, capsys, toml, *fragments)


def test_a_seed_file_outside_the_channel_is_refused(tmp_path):
    from sessile import Colony
    from sessile.io.trajectory import write_colony

    seed = tmp_path / "seed.h5"
    write_colony(seed, Colony(x=np.array([[0.0, 4.0]]), u=np.array([[1.0, 0.0]]), length=np.array([3.0])))
    cfg = load_config(preset="thesis", overrides={"walls": {"kind": "channel", "width": 4.0},
                                                  "seed": {"kind": "file", "file": str(seed)}})
    with pytest.raises(InputError, match=r"walls.width = 4: the channel's wall intersects the seed.file"):
        Simulation(cfg)


def test_the_config_round_trips_with_walls_and_dynamics():
    cfg = _config()
    again = type(cfg).from_json(cfg.to_json())
    assert again == cfg and json.loads(cfg.to_json())["walls"]["length"] == 24.0
    assert cfg.engine_physics().walls.kind == "channel" and cfg.engine_physics().dynamics == "inertial"


def test_simulate_reports_the_cells_that_left(tmp_path, capsys):
    path = tmp_path / "ch.toml"
    path.write_text('preset = "thesis"\n[walls]\nkind = "channel"\nwidth = 5\nlength = 24\n[run]\nthreads = 1\n')
    code, out, err = run_cli(capsys, "simulate", path, "--out", tmp_path / "ch.h5", "--steps", "2500", "-q")
    assert code == 0, err
    with Trajectory(tmp_path / "ch.h5") as traj:
        left = int(traj.lineage()["exit_time"].notna().sum())
    assert left > 20 and f"; {left} cells left the channel" in out


def test_a_writer_without_add_exits_is_refused_when_attached():
    class Old:
        interval = 0.1

        def open(self, sim):
            raise AssertionError("must not open")

        def add_lineage(self, *a):
            pass

        def add_divisions(self, *a):
            pass

        def write(self, sim):
            pass

        def close(self):
            pass

    sim = Simulation(_config())
    with pytest.raises(InputError, match="writer Old: has no resume, add_exits of the Writer protocol"):
        sim.attach(Old())
    assert sim.writers == []


def test_a_backend_that_cannot_remove_cells_is_refused(monkeypatch):
    from sessile.engine.cpu import backend as cpu

    class NoExits(cpu.CPUBackend):
        name = "noexits"
        leaving = property(lambda self: (_ for _ in ()).throw(AttributeError("leaving")))

    monkeypatch.setattr(cpu, "CPUBackend", NoExits)
    with pytest.raises(InputError, match=r"walls.length = 24: the noexits backend cannot remove"):
        Simulation(_config())
