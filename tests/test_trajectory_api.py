"""The multi-frame API: Trajectory iteration and slicing, analyze_trajectory, the package's
top-level imports, and the generation column shared by the CLI and the Python API."""
import json
import math

import numpy as np
import pandas as pd
import pytest

from cli_helpers import run_cli
from io_helpers import assert_colony_equal
from sessile.analysis.growth import fitted_growth_rate, generation, growth_rate, insert_generation
from sessile.analysis.synthetic import planted_domains
from sessile.config import AnalysisConfig
from sessile.errors import InputError
from sessile.io.trajectory import Trajectory, TrajectoryWriter

RATE = 1.3
CONFIG = AnalysisConfig(mappings=["linear", "heaviside"], ct=[0.9, 0.96], repeats=2)


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    """A 5-frame 'simulation' of planted patches (growth rate 1.3 in its config)."""
    path = tmp_path_factory.mktemp("traj") / "run.h5"
    with TrajectoryWriter(path, config_json=json.dumps({"growth": {"rate": RATE}}), dim=2) as w:
        for k in range(5):
            colony, _ = planted_domains(n_side=2, patch_size=6.0, angle_noise=0.05, seed=k)
            w.append_frame(_with_time(colony, 0.5 * k, 10 * k))
    return path


def _with_time(colony, t, step):
    from sessile.colony import Colony

    return Colony(x=colony.x, u=colony.u, length=colony.length, id=colony.id, parent=colony.parent,
                  l_split=colony.l_split, birth_time=colony.birth_time, t=t, step=step)


def test_trajectory_is_iterable_and_sliceable(run_file):
    with Trajectory(run_file) as traj:
        every = list(traj)
        assert len(every) == 5 and [c.t for c in every] == [0.0, 0.5, 1.0, 1.5, 2.0]
        part = traj[1:5:2]
        assert [c.step for c in part] == [10, 30]
        assert_colony_equal(part[0], traj.frame(1))
        assert_colony_equal(traj[-1], traj.frame(4))
        assert traj[10:] == [] and len(traj[::-1]) == 5
        with pytest.raises(InputError, match="frame 7 does not exist"):
            traj[7]
        with pytest.raises(InputError, match="integer or a slice"):
            traj["a"]


def test_analyze_trajectory_stacks_frames_and_equals_single_frames(run_file, tmp_path, capsys):
    from sessile import analyze_trajectory
    from sessile.reporting.pipeline import analyze_colony

    res = analyze_trajectory(run_file, CONFIG, frames=slice(1, 5, 2), keep_results=True)
    assert res.frames == [1, 3] and list(res.summary.columns[:1]) == ["frame"]
    assert len(res.summary) == 2 * 4 and set(res.repeats["frame"]) == {1, 3} and len(res.repeats) == 2 * 4 * 2
    cols = list(res.summary.columns)
    assert cols.index("generation") == cols.index("t") + 1
    np.testing.assert_allclose(res.summary["generation"], res.summary["t"] * RATE / math.log(2))
    with Trajectory(run_file) as traj:
        one = analyze_colony(traj[3], CONFIG, growth_rate=growth_rate(traj))
    pd.testing.assert_frame_equal(res.summary[res.summary["frame"] == 3].drop(columns="frame").reset_index(drop=True),
                                  one.summary)
    # the CLI's summary.csv equals the Python API's rows of that frame
    out = tmp_path / "cli"
    code, _, err = run_cli(capsys, "analyze", run_file, "--frame", "3", "--mapping", "linear,heaviside",
                           "--ct", "0.9,0.96", "--repeats", "2", "--out", out, "-q", "--no-figures")
    assert code == 0, err
    pd.testing.assert_frame_equal(pd.read_csv(out / "summary.csv"), one.summary, check_dtype=False,
                                  check_categorical=False)
    # all frames, an open Trajectory, negative and listed frames
    with Trajectory(run_file) as traj:
        assert analyze_trajectory(traj, CONFIG, frames=[-1, 0]).frames == [4, 0]
    with pytest.raises(InputError, match="frames"):
        analyze_trajectory(run_file, CONFIG, frames="all")


def test_top_level_imports():
    import sessile
    from sessile import Simulation, Trajectory as T, analyze_colony, load_config  # noqa: F401

    assert T is Trajectory and "analyze_trajectory" in dir(sessile)
    with pytest.raises(AttributeError):
        sessile.nope  # noqa: B018


def test_generation_and_growth_rate_fit(run_file):
    assert growth_rate(run_file) == RATE and growth_rate({"growth": {}}) is None
    assert generation(2.0, None) != generation(2.0, None)  # NaN
    assert generation(math.log(2), 1.0) == pytest.approx(1.0)
    table = pd.DataFrame({"N": [1, 2], "t": [0.0, 1.0], "S": [0.1, 0.2]})
    insert_generation(table, 2.0)
    assert list(table.columns) == ["N", "t", "generation", "S"]
    t = np.linspace(0, 3, 7)
    assert fitted_growth_rate(t, 2 * np.exp(0.8 * t)) == pytest.approx(0.8)
    with pytest.raises(InputError, match="two frames"):
        fitted_growth_rate([1.0], [2])
