"""The dome benchmark runs at its smoke size, and its shape measures agree with hand-built colonies."""
import math

import numpy as np
import pytest

from bench_helpers import load_benchmark


@pytest.fixture(scope="module")
def bench():
    return load_benchmark("bench_dome")


def test_shape_of_a_flat_disc_and_a_stack(bench):
    # 400 flat spheres (l = d) on a square lattice of spacing 1 d inside a disc of radius 10 d,
    # and 10 spheres stacked at the centre at z = 1.5, 2.5, ..., 10.5 d
    g = np.arange(-10, 11, dtype=float)
    xx, yy = np.meshgrid(g, g)
    keep = np.hypot(xx, yy) <= 10.0
    flat = np.column_stack([xx[keep], yy[keep], np.full(keep.sum(), 0.5)])
    stack = np.column_stack([np.zeros(10), np.zeros(10), 1.5 + np.arange(10)])
    x = np.vstack([flat, stack])
    u = np.tile([1.0, 0.0, 0.0], (len(x), 1))
    length = np.ones(len(x))
    s = bench.shape(x, u, length)
    n = len(x)
    r = np.hypot(flat[:, 0], flat[:, 1])
    assert s["R"] == pytest.approx(np.percentile(r, 95))
    assert s["R_max"] == pytest.approx(10.0)
    assert s["R_area"] == pytest.approx(math.sqrt(len(flat) * math.pi / 4 / math.pi))
    assert s["h"] == pytest.approx(11.0)  # the top sphere's centre 10.5 d, plus its radius
    assert s["h_mid"] == pytest.approx(1.0)  # half-way out there is only the flat layer
    assert s["apex_r"] == pytest.approx(0.0, abs=0.05)  # the stack stands on the centroid of the disc
    assert s["h_over_R"] == pytest.approx(11.0 / s["R"])
    assert s["layer1"] == pytest.approx(len(flat) / n)
    assert s["layer2"] == pytest.approx(1 / n)  # z = 1.5
    assert s["layer3plus"] == pytest.approx(9 / n)
    assert s["touching"] == pytest.approx(len(flat) / n)


def test_shape_of_tilted_rods(bench):
    # a rod of l = 5 d standing at 30 degrees from the vertical, its lower end sphere on the substrate
    # (centre z = d/2 + 2 cos 30), and one lying flat at z = 0.5 d, 4 d away
    c = math.cos(math.radians(30))
    x = np.array([[0.0, 0.0, 0.5 + 2 * c], [4.0, 0.0, 0.5]])
    u = np.array([[math.sin(math.radians(30)), 0.0, c], [0.0, 1.0, 0.0]])
    s = bench.shape(x, u, np.array([5.0, 5.0]))
    assert s["h"] == pytest.approx(1.0 + 4 * c)  # the upper end: centre 0.5 + 4 cos 30, plus d/2
    assert s["touching"] == 1.0  # the standing rod touches with its lower end
    # centre-height bins put the standing rod (centre z = 2.23 d) in layer 3 although it touches
    assert s["layer1"] == 0.5 and s["layer2"] == 0.0 and s["layer3plus"] == 0.5
    # projected outlines: 4 sin 30 + pi/4 and 4 + pi/4
    assert s["R_area"] == pytest.approx(math.sqrt((2.0 + 4.0 + math.pi / 2) / math.pi))


def test_shape_refuses_a_lifted_colony(bench):
    with pytest.raises(ValueError, match="no cell touches the substrate"):
        bench.shape(np.array([[0.0, 0.0, 3.0]]), np.array([[1.0, 0.0, 0.0]]), np.array([2.0]))


@pytest.mark.slow  # grows two small 3D colonies
def test_bench_dome_smoke(bench, capsys):
    rows = bench.main(["--smoke"])
    cases = [r for r in rows if r.get("summary")]
    assert [c["law"] for c in cases] == ["none", "linear"]
    for c in cases:
        assert c["N_reached"] >= 150 and c["stopped"] is None and c["peak_rss_mb"] > 0
    points = [r for r in rows if not r.get("summary")]
    assert [r["N"] >= cp for r, cp in zip(points, [60, 150, 60, 150])] == [True] * 4
    for r in points:
        assert 0 < r["h"] and 0 < r["R"] and r["h_over_R"] == pytest.approx(r["h"] / r["R"])
        assert r["layer1"] + r["layer2"] + r["layer3plus"] == pytest.approx(1.0)
        assert r["wall_s"] >= 0
    # the pressure is there only with a law, and the second checkpoint has the growth speeds
    assert points[0]["p_median"] is None and points[3]["p99"] >= points[3]["p_median"] >= 0
    assert "V_R" in points[1] and "V_R" not in points[0]
    assert '"summary": true' in capsys.readouterr().out
