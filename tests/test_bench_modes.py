"""The mode and first-extrusion benchmarks run at their smoke sizes, so they cannot rot."""
from bench_helpers import load_benchmark


def test_bench_modes_smoke():
    rows = {r["mode"]: r for r in load_benchmark("bench_modes").main(["--smoke"])}
    assert set(rows) == {"2d", "thesis", "3d", "overdamped"}
    for r in rows.values():
        assert r["cells"] >= r["target"] == 60 and "stopped" not in r
        assert r["particle_substeps_per_s"] >= r["particle_steps_per_s"] > 0
    # growth does not depend on the dynamics; the overdamped time step is far shorter
    assert abs(rows["overdamped"]["t"] - rows["2d"]["t"]) < 0.05
    assert rows["overdamped"]["mean_substeps"] > 10 * rows["2d"]["mean_substeps"]


def test_bench_extrusion_smoke():
    rows = load_benchmark("bench_extrusion").main(["--smoke"])
    (row,) = rows
    assert row["friction_wall"] == 0.8 and len(row["n_first_extrusion"]) == 1
    n = row["n_first_extrusion"][0]
    # the default model with mu_cw = 0.8 extrudes at ~10^2 cells (seed 0: at 40, docs/model.md)
    assert n is not None and 2 < n <= 200 and row["median"] == n and row["not_reached"] == 0
