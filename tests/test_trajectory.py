"""TrajectoryWriter / Trajectory: round trips, lineage, resume, bad input."""
from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

import sessile
from sessile.errors import InputError
from sessile.io.trajectory import Trajectory, TrajectoryWriter, read_colony, write_colony

from io_helpers import assert_colony_equal, synthetic_colony

CONFIG = json.dumps({"physics": {"stiffness": 2e6}, "run": {"dt": 1e-3}})


def _write_run(path, n_frames=4, dim=2, extra=True):
    """Frames k with 5 + 3k cells; returns the colonies, extras and states written."""
    colonies, extras, states = [], [], []
    with TrajectoryWriter(path, config_json=CONFIG, dim=dim) as w:
        for k in range(n_frames):
            col = synthetic_colony(5 + 3 * k, dim=dim, seed=k, t=0.25 * k, step=250 * k, first_id=10 * k)
            ex = {"force": np.random.default_rng(k).normal(size=(col.n, dim)),
                  "torque": np.random.default_rng(k + 99).normal(size=(col.n, 1))} if extra else None
            st = {"rng": {"state": 2**100 + k, "inc": 12345}, "next_id": 10 * k + 100, "dt": 0.1 + 0.2}
            w.add_lineage(col.id, col.parent, col.birth_time)
            if k:
                w.add_divisions([10 * (k - 1)], [0.25 * k - 0.01])
            assert w.append_frame(col, extra=ex, state=st) == k
            assert w.last_frame == k
            colonies.append(col), extras.append(ex), states.append(st)
    return colonies, extras, states


@pytest.mark.parametrize("dim", [2, 3])
def test_round_trip_is_bit_exact_for_every_array(tmp_path, dim):
    path = tmp_path / "run.h5"
    colonies, extras, states = _write_run(path, dim=dim)
    with Trajectory(path) as traj:
        assert len(traj) == traj.n_frames == 4
        assert traj.dim == dim and traj.version == sessile.__version__
        assert traj.config_json == CONFIG and traj.config["run"]["dt"] == 1e-3
        assert traj.extra_names == ["force", "torque"]
        for k, col in enumerate(colonies):
            assert_colony_equal(traj.frame(k), col)
            for name, arr in extras[k].items():
                assert traj.extra(k, name).tobytes() == arr.tobytes()
            assert traj.state(k) == states[k]
        assert_colony_equal(traj.frame(-1), colonies[-1])
        assert traj.frames_info() == [{"index": k, "step": 250 * k, "t": 0.25 * k, "n": 5 + 3 * k} for k in range(4)]
    assert_colony_equal(read_colony(path, 1), colonies[1])


def test_file_is_plain_hdf5_with_documented_attributes(tmp_path):
    path = tmp_path / "run.h5"
    colonies, _, _ = _write_run(path, n_frames=2)
    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == "sessile-trajectory" and f.attrs["format_version"] == 2
        assert f.attrs["sessile_version"] == sessile.__version__ and f.attrs["dim"] == 2
        assert "created" in f.attrs and f.attrs["config_json"] == CONFIG
        n = int(f["frames/committed"][0])
        off, cnt = int(f["frames/cell_offset"][n - 1]), int(f["frames/n"][n - 1])
        np.testing.assert_array_equal(f["cells/x"][off:off + cnt], colonies[-1].x)


def test_lineage_table_joins_division_times(tmp_path):
    path = tmp_path / "run.h5"
    colonies, _, _ = _write_run(path, n_frames=3)
    with Trajectory(path) as traj:
        lin = traj.lineage()
    assert list(lin.columns) == ["id", "parent", "birth_time", "division_time", "exit_time"]
    assert lin["exit_time"].isna().all()  # no channel: nobody left
    np.testing.assert_array_equal(lin["id"], np.concatenate([c.id for c in colonies]))
    np.testing.assert_array_equal(lin["parent"], np.concatenate([c.parent for c in colonies]))
    divided = lin.set_index("id")["division_time"]
    assert divided[0] == 0.25 - 0.01 and divided[10] == 0.5 - 0.01
    assert divided.drop([0, 10]).isna().all()


def test_empty_frame_and_file_without_frames(tmp_path):
    path = tmp_path / "empty.h5"
    with TrajectoryWriter(path, config_json="{}", dim=2):
        pass
    with Trajectory(path) as traj:
        assert len(traj) == 0 and traj.frames_info() == [] and len(traj.lineage()) == 0
        with pytest.raises(InputError, match="frame -1 does not exist"):
            traj.frame()
    with TrajectoryWriter(path, config_json="{}", dim=3) as w:
        w.append_frame(synthetic_colony(0, dim=3))
    assert read_colony(path).n == 0


def test_resume_discards_everything_after_the_last_complete_frame(tmp_path):
    path = tmp_path / "run.h5"
    colonies, extras, states = _write_run(path, n_frames=3)
    # Simulate a killed writer: data and lineage rows written but never committed.
    with h5py.File(path, "r+", libver="latest") as f:
        for name in ("cells/id", "lineage/id"):
            f[name].resize(f[name].shape[0] + 7, axis=0)
            f[name][-7:] = 999
        f["frames/t"].resize(4, axis=0)
        f["frames/t"][3] = 42.0
    with TrajectoryWriter(path, config_json=CONFIG, dim=2, resume=True) as w:
        assert w.last_frame == 2
        col = synthetic_colony(6, seed=7, t=1.0, step=1000, first_id=50)
        w.add_lineage(col.id, col.parent, col.birth_time)
        assert w.append_frame(col, extra={"force": np.ones((6, 2)), "torque": np.zeros((6, 1))},
                              state={"k": 3}) == 3
    with Trajectory(path) as traj:
        assert len(traj) == 4
        for k in range(3):
            assert_colony_equal(traj.frame(k), colonies[k])
            assert traj.state(k) == states[k]
        assert_colony_equal(traj.frame(3), col)
        assert traj.state(3) == {"k": 3}
        lin = traj.lineage()
    assert 999 not in set(lin["id"])
    np.testing.assert_array_equal(lin["id"], np.concatenate([c.id for c in colonies + [col]]))


def test_resume_checks_dim_and_existence(tmp_path):
    path = tmp_path / "run.h5"
    _write_run(path, n_frames=1)
    with pytest.raises(InputError, match="cannot resume a 2D trajectory with dim=3"):
        TrajectoryWriter(path, config_json=CONFIG, dim=3, resume=True)
    with pytest.raises(InputError, match="missing.h5: file not found"):
        TrajectoryWriter(tmp_path / "missing.h5", config_json=CONFIG, dim=2, resume=True)


def test_extra_set_is_fixed_by_first_frame(tmp_path):
    with TrajectoryWriter(tmp_path / "r.h5", config_json="{}", dim=2) as w:
        w.append_frame(synthetic_colony(3), extra={"force": np.zeros((3, 2))})
        with pytest.raises(ValueError, match="fixed by the first frame"):
            w.append_frame(synthetic_colony(3))
        with pytest.raises(ValueError, match=r"extra\['force'\]: expected 4 rows"):
            w.append_frame(synthetic_colony(4), extra={"force": np.zeros((3, 2))})
        w.append_frame(synthetic_colony(4), extra={"force": np.ones((4, 2))})
    with Trajectory(tmp_path / "r.h5") as traj:
        assert len(traj) == 2
        np.testing.assert_array_equal(traj.extra(1, "force"), np.ones((4, 2)))
        with pytest.raises(InputError, match="'torque' not in"):
            traj.extra(1, "torque")


def test_write_colony_stores_lineage_and_source(tmp_path):
    col = synthetic_colony(9, seed=3, first_id=4)
    write_colony(tmp_path / "c.h5", col, source="image_001.csv")
    with Trajectory(tmp_path / "c.h5") as traj:
        assert len(traj) == 1 and traj.attrs["source"] == "image_001.csv" and traj.config == {}
        assert_colony_equal(traj.frame(0), col)
        np.testing.assert_array_equal(traj.lineage()["parent"], col.parent)


def test_reader_errors_name_the_file_and_frame(tmp_path):
    with pytest.raises(InputError, match="nope.h5: file not found"):
        Trajectory(tmp_path / "nope.h5")
    (tmp_path / "text.h5").write_text("not hdf5")
    with pytest.raises(InputError, match="text.h5: not an HDF5 file"):
        Trajectory(tmp_path / "text.h5")
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f["a"] = 1
    with pytest.raises(InputError, match="other.h5: not a sessile trajectory"):
        Trajectory(tmp_path / "other.h5")
    path = tmp_path / "run.h5"
    _write_run(path, n_frames=5, extra=False)
    with Trajectory(path) as traj:
        with pytest.raises(InputError, match=r"frame 12 does not exist \(file has 5 frames: 0..4\)"):
            traj.frame(12)
        with pytest.raises(InputError, match="frame -6 does not exist"):
            traj.frame(-6)
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(path.read_bytes()[:1500])
    with pytest.raises(InputError, match="truncated.h5"):
        Trajectory(truncated)


def test_reader_sees_frames_while_writer_is_open(tmp_path):
    path = tmp_path / "live.h5"
    with TrajectoryWriter(path, config_json="{}", dim=2) as w:
        w.append_frame(synthetic_colony(4, seed=1))
        with Trajectory(path) as traj:
            assert len(traj) == 1
            w.append_frame(synthetic_colony(5, seed=2, t=1.0))
            traj.refresh()
            assert len(traj) == 2 and traj.frame(1).n == 5


def test_corrupt_file_of_a_live_writer_fails_fast_with_input_error(tmp_path):
    path = tmp_path / "live.h5"
    with TrajectoryWriter(path, config_json="{}", dim=2) as w:
        w.append_frame(synthetic_colony(50, seed=1))
        snapshot = bytearray(path.read_bytes())  # still marked "open for writing"
    (tmp_path / "copy.h5").write_bytes(snapshot)
    with Trajectory(tmp_path / "copy.h5") as traj:  # SWMR read of a flagged file
        assert len(traj) == 1
    snapshot[600:4600] = b"\x5a" * 4000
    (tmp_path / "bad.h5").write_bytes(snapshot)
    with pytest.raises(InputError, match="bad.h5"):  # HDF5's default would retry for hours
        Trajectory(tmp_path / "bad.h5")
