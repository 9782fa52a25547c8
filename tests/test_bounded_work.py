"""Bounded work, no hangs. Every command's work is bounded by its real input size: a stray cell
far from a small colony, or a colony in the wrong units, no longer makes the packing
fraction's tessellation (or a run's neighbour grid) scale with the spread; sweeps are capped;
a trajectory whose last frame has n < 0 is refused."""
from __future__ import annotations

import time

import h5py
import numpy as np
import pytest

from sessile.colony import Colony
from sessile.io.trajectory import TrajectoryWriter, write_colony

from cli_helpers import assert_one_line_error, run_cli
from io_helpers import synthetic_colony


def _one_line(code, err, *fragments):
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("sessile: WARNING")]
    assert_one_line_error(code, "\n".join(lines), *fragments)


@pytest.fixture(scope="module")
def colony():
    from sessile.analysis.synthetic import planted_domains

    col, _ = planted_domains(n_side=2, seed=3)
    return col


def _with_stray(col: Colony, distance: float) -> Colony:
    x = np.vstack([col.x, col.x.mean(axis=0) + [distance, 0.0]])
    return Colony(x=x, u=np.vstack([col.u, [1.0, 0.0]]), length=np.append(col.length, 3.0),
                  id=np.append(col.id, col.id.max() + 1), parent=np.append(col.parent, -1), t=0.0, step=0,
                  diameter=1.0)


def _scaled(col: Colony, factor: float) -> Colony:
    return Colony(x=col.x * factor, u=col.u, length=col.length, id=col.id, parent=col.parent, t=0.0, step=0,
                  diameter=1.0)


@pytest.mark.parametrize("distance", [1e4, 1e5, 9e5])
def test_a_stray_cell_leaves_the_packing_fraction_fast_and_unchanged(colony, distance):
    from sessile.analysis.measures.packing import _ghost_shell, axis_points, packing_fraction

    near = packing_fraction(colony).eta
    strayed = _with_stray(colony, distance)
    t0 = time.monotonic()
    eta = packing_fraction(strayed).eta
    assert time.monotonic() - t0 < 5.0  # was 123 s at 10^4 d (K-12), minutes and GiB beyond
    np.testing.assert_allclose(eta[:-1], near, rtol=0, atol=1e-12)
    alone = packing_fraction(Colony(x=strayed.x[-1:], u=strayed.u[-1:], length=strayed.length[-1:],
                                    id=strayed.id[-1:], parent=strayed.parent[-1:], t=0.0, step=0,
                                    diameter=1.0)).eta
    np.testing.assert_allclose(eta[-1], alone[0], rtol=1e-6)
    pts, _ = axis_points(strayed)
    assert len(_ghost_shell(pts, 1.0)) < 60 * len(pts)  # bounded by the points, not by the spread


def test_a_colony_in_the_wrong_units_is_fast_and_each_cell_is_isolated(colony):
    from sessile.analysis.measures.packing import packing_fraction

    big = _scaled(colony, 1000.0)
    t0 = time.monotonic()
    eta = packing_fraction(big).eta
    assert time.monotonic() - t0 < 5.0  # was > 150 s for the K-12 colony x 1000
    for k in (0, big.n // 2, big.n - 1):
        one = Colony(x=big.x[k:k + 1], u=big.u[k:k + 1], length=big.length[k:k + 1], id=big.id[k:k + 1],
                     parent=big.parent[k:k + 1], t=0.0, step=0, diameter=1.0)
        np.testing.assert_allclose(eta[k], packing_fraction(one).eta[0], rtol=1e-9)


def test_ghost_shell_keeps_its_distance_and_encloses_every_point():
    from scipy.spatial import ConvexHull, cKDTree

    from sessile.analysis.measures.packing import _ghost_shell

    rng = np.random.default_rng(4)
    pts = np.vstack([rng.uniform(0, 20, (300, 2)), [[5e4, -3e3]], rng.uniform(-1, 1, (5, 2)) + [-2e3, 7e2]])
    ghosts = _ghost_shell(pts, 1.0)
    dist = cKDTree(pts).query(ghosts)[0]
    assert dist.min() >= 2.5 - 1e-9  # farther than 2 clip radii: no clipped cell changes
    hull = ConvexHull(np.vstack([pts, ghosts]))
    assert not set(hull.vertices.tolist()) & set(range(len(pts)))  # every point is inside: bounded cells
    assert len(ghosts) < 60 * len(pts)


@pytest.mark.parametrize("kind", ["stray", "units"])
def test_analyze_of_a_spread_out_colony_is_bounded(colony, tmp_path, capsys, kind):
    path = tmp_path / "c.h5"
    write_colony(path, _with_stray(colony, 1e5) if kind == "stray" else _scaled(colony, 1000.0))
    t0 = time.monotonic()
    code, _, err = run_cli(capsys, "analyze", path, "--out", tmp_path / "a", "-q", "--repeats", "1", "--ct", "0.9",
                           "--mapping", "linear")
    assert code == 0, err
    assert time.monotonic() - t0 < 60.0


@pytest.mark.parametrize("kind", ["stray", "units"])
def test_a_run_from_a_spread_out_seed_file_is_refused_before_it_starts(colony, tmp_path, capsys, kind):
    seed = tmp_path / "seed.h5"
    write_colony(seed, _with_stray(colony, 2e4) if kind == "stray" else _scaled(colony, 3000.0))
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[seed]\nkind = "file"\nfile = "{seed}"\n')
    t0 = time.monotonic()
    code, _, err = run_cli(capsys, "simulate", cfg, "--out", tmp_path / "r.h5", "--steps", "5", "-q")
    _one_line(code, err, "seed.file", "from the colony's centre, beyond the bound", "MAX_SPREAD")
    assert time.monotonic() - t0 < 20.0 and not (tmp_path / "r.h5").exists()


def test_a_compact_seed_file_still_runs(colony, tmp_path, capsys):
    seed = tmp_path / "seed.h5"
    write_colony(seed, colony)
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[seed]\nkind = "file"\nfile = "{seed}"\n')
    code, _, err = run_cli(capsys, "simulate", cfg, "--out", tmp_path / "r.h5", "--steps", "2", "-q")
    assert code == 0, err


@pytest.mark.parametrize("sweep", ["0.5:0.9:1e-12", "0:1:1e-300", "0:1:0.0009"])
def test_ct_sweeps_are_capped(colony, tmp_path, capsys, sweep):
    from sessile.analysis.network.mappings import MAX_CT_VALUES

    path = tmp_path / "c.h5"
    write_colony(path, colony)
    t0 = time.monotonic()
    code, _, err = run_cli(capsys, "analyze", path, "--ct", sweep, "--out", tmp_path / "a", "-q")
    _one_line(code, err, "--ct", f"at most {MAX_CT_VALUES} are allowed")
    assert time.monotonic() - t0 < 5.0 and not (tmp_path / "a").exists()


def test_a_last_frame_with_negative_n_is_refused(tmp_path, capsys):
    path = tmp_path / "t.h5"
    with TrajectoryWriter(path, config_json="{}", dim=2) as w:
        for k in range(2):
            c = synthetic_colony(4, seed=k, t=0.5 * k, step=k)
            w.add_lineage(c.id, c.parent, c.birth_time)
            w.append_frame(c)
    with h5py.File(path, "r+") as f:
        f["frames/n"][1] = -4
    for args in (["simulate", "--resume", path, "--steps", "5", "-q"], ["info", path], ["info", path, "--check"],
                 ["analyze", path, "--out", tmp_path / "a", "-q"]):
        t0 = time.monotonic()
        code, _, err = run_cli(capsys, *args)
        _one_line(code, err, "t.h5: not a valid sessile trajectory (frame 1 has n = -4)")
        assert time.monotonic() - t0 < 10.0


@pytest.mark.parametrize("kind", ["stray", "units"])
def test_an_import_spread_absurdly_for_its_n_is_refused(colony, tmp_path, capsys, kind):
    import pandas as pd

    col = _with_stray(colony, 2e4) if kind == "stray" else _scaled(colony, 3000.0)
    csv = tmp_path / "c.csv"
    pd.DataFrame({"x": col.x[:, 0], "y": col.x[:, 1], "length": col.length, "ux": col.u[:, 0],
                  "uy": col.u[:, 1]}).to_csv(csv, index=False)
    code, _, err = run_cli(capsys, "import", "csv", csv, "--out", tmp_path / "c.h5")
    _one_line(code, err, "c.csv: a cell lies", "from the colony's centre", "MAX_SPREAD = 10000 d",
              f"N = {col.n}")
    assert not (tmp_path / "c.h5").exists()


def test_a_compact_colony_far_from_the_origin_imports(colony, tmp_path, capsys):
    import pandas as pd

    csv = tmp_path / "c.csv"
    pd.DataFrame({"x": colony.x[:, 0] + 5e5, "y": colony.x[:, 1] - 5e5, "length": colony.length,
                  "ux": colony.u[:, 0], "uy": colony.u[:, 1]}).to_csv(csv, index=False)
    code, _, err = run_cli(capsys, "import", "csv", csv, "--out", tmp_path / "c.h5")
    assert code == 0, err
