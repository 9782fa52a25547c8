"""The channel alignment measures (sessile.analysis.channel) on colonies with known order."""
import math

import numpy as np
import pytest

from sessile import Colony
from sessile.analysis.channel import channel_alignment_in_time, channel_profiles, orientation_order


def _axes(angles):
    a = np.asarray(angles, dtype=float)
    return np.column_stack([np.cos(a), np.sin(a)])


def test_order_of_known_sets():
    along = orientation_order(_axes([0.0, math.pi, 0.0]))  # head-tail symmetric
    assert along["S"] == pytest.approx(1) and along["S_axis"] == pytest.approx(1)
    assert along["director_deg"] == pytest.approx(0, abs=1e-12) and along["angle_deg"] == pytest.approx(0)
    across = orientation_order(_axes([math.pi / 2, -math.pi / 2]))
    assert across["S"] == pytest.approx(1) and across["S_axis"] == pytest.approx(-1)
    assert abs(across["director_deg"]) == pytest.approx(90) and across["angle_deg"] == pytest.approx(90)
    tilted = orientation_order(_axes([math.radians(30)] * 4))
    assert tilted["S"] == pytest.approx(1) and tilted["S_axis"] == pytest.approx(0.5)
    assert tilted["director_deg"] == pytest.approx(30) and tilted["angle_deg"] == pytest.approx(30)
    iso = orientation_order(_axes(np.linspace(0, math.pi, 3600, endpoint=False)))
    assert iso["S"] < 1e-9 and abs(iso["S_axis"]) < 1e-9 and iso["angle_deg"] == pytest.approx(45, abs=0.03)
    assert math.isnan(orientation_order(np.zeros((0, 2)))["S"])


def test_order_against_the_q_tensor_eigenvalue():
    rng = np.random.default_rng(1)
    u = _axes(rng.vonmises(0.4, 2.0, 500))
    q = 2 * (u[:, :, None] * u[:, None, :]).mean(0) - np.eye(2)
    assert orientation_order(u)["S"] == pytest.approx(np.linalg.eigvalsh(q).max(), rel=1e-12)


def test_profiles_bin_along_and_across():
    # left half along the channel, right half across it; lower half at 45 degrees
    x = np.array([[-5.0, 1.0], [-3.0, 1.5], [3.0, 1.0], [5.0, 1.5], [-4.0, -1.0], [4.0, -1.5]])
    u = _axes([0, 0, math.pi / 2, math.pi / 2, math.pi / 4, math.pi / 4])
    p = channel_profiles(Colony(x=x, u=u, length=np.full(6, 2.0)), width=4.0, length=12.0, bins_along=2,
                         bins_across=2)
    along = p[p.profile == "along"].reset_index()
    assert list(along["n"]) == [3, 3] and along["centre"].tolist() == [-3.0, 3.0]
    assert along["S_axis"][0] == pytest.approx(2 / 3) and along["S_axis"][1] == pytest.approx(-2 / 3)
    across = p[p.profile == "across"].reset_index()
    assert list(across["n"]) == [2, 4] and across["S_axis"][1] == pytest.approx(0.0, abs=1e-12)
    assert across["S_axis"][0] == pytest.approx(0.0, abs=1e-12) and across["S"][0] == pytest.approx(1.0)


def test_alignment_in_time_one_row_per_frame():
    frames = [Colony(x=np.array([[0.0, 0.0], [2.0, 0.5]]), u=_axes([0.0, 0.2 * k]), length=np.array([3.0, 3.0]),
                     t=0.5 * k) for k in range(4)]
    table = channel_alignment_in_time(frames, width=4.0, length=20.0, core=1.0)
    assert table["t"].tolist() == [0.0, 0.5, 1.0, 1.5]
    assert table["S_axis"].is_monotonic_decreasing and table["n_core"].tolist() == [1] * 4
    area = 2 * (3.0 - (1 - math.pi / 4))
    assert table["fill_channel"][0] == pytest.approx(area / 80.0) and table["extent"][0] == 2.0


def _bench(name):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_bench_channel_smoke(capsys):
    summary, series, profiles = _bench("bench_channel").main(["--smoke", "--threads", "1"])
    assert sorted(summary["width"]) == [4.0, 8.0]
    assert (summary["S_axis_late"] > 0.5).all()  # aligned along the channel once it is full
    assert set(profiles["profile"]) == {"along", "across"} and series["t"].max() == pytest.approx(2.5)
    assert "Late-state alignment by width" in capsys.readouterr().out


def test_bench_overdamped_smoke(capsys):
    table = _bench("bench_overdamped").main(["--smoke", "--threads", "1"])
    assert set(table["dynamics"]) == {"inertial", "overdamped"} and (table["N"] >= 60).all()
    sub = table.groupby("dynamics")["substeps"].mean()
    assert sub["overdamped"] > 10 * sub["inertial"]
    assert "silhouette_mean" in capsys.readouterr().out
