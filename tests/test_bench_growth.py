"""The growth-against-bench comparison runs at its smoke size, and the step benchmark's packed colony
has the chosen preset's cells."""
import numpy as np
import pytest

from bench_helpers import load_benchmark
from sessile import load_config


def test_bench_growth_smoke(capsys):
    rows = load_benchmark("bench_growth").main(["--smoke", "--old-packed"])
    benches = [r["bench"] for r in rows]
    assert benches == ["grow", "grown", "packed", "packed_old", "summary"]
    for r in rows[:4]:
        assert r["cells"] >= 200 and r["particle_substeps_per_s"] > 0
    assert rows[0]["cells"] >= 300 and set(rows[0]["share"]) >= {"drift", "list", "forces", "division", "other"}
    summary = rows[-1]
    assert summary["grow_over_packed"] == pytest.approx(
        summary["grow_Msubsteps_per_s"] / summary["packed_Msubsteps_per_s"], rel=0.01)
    assert summary["grow_over_packed_old"] == pytest.approx(
        summary["grow_Msubsteps_per_s"] / summary["packed_old_Msubsteps_per_s"], rel=0.01)
    # the former packed colony: 2-3 d rods for every preset, division lengths left to the run
    old = load_benchmark("bench_engine").dense_colony(300, old=True)
    assert old.length.max() <= 3.0 and not np.isfinite(old.l_split).any()
    assert '"bench": "summary"' in capsys.readouterr().out


@pytest.mark.parametrize("preset", ["default", "thesis"])
def test_dense_colony_has_the_presets_cell_cycle(preset):
    config = load_config(preset=preset)
    g = config.growth
    colony = load_benchmark("bench_engine").dense_colony(3000, config)
    assert abs(colony.n - 3000) < 0.15 * 3000
    # lengths from [<l_split>/2, <l_split>]; only rods at a patch edge are shorter
    assert colony.length.max() <= g.split_mean + 1e-12 and colony.length.min() >= 1.2 - 1e-12
    assert np.mean(colony.length >= 0.5 * g.split_mean) > 0.6  # 68 % (default), 77 % (thesis)
    assert 0.55 * g.split_mean < colony.length.mean() < 0.75 * g.split_mean
    # no rod has passed its division length, and the division lengths are the preset's
    assert np.all(colony.l_split > colony.length)
    assert colony.l_split.min() >= g.split_min and colony.l_split.max() <= g.split_max
    assert abs(np.median(colony.l_split) - g.split_mean) < max(0.5 * g.split_std, 0.1)
    # the affine expansion of exponential growth
    np.testing.assert_allclose(colony.v, 0.5 * g.rate * (colony.x - colony.x.mean(axis=0)))
