"""The 3D engine benchmark runs at its smoke size, so it cannot rot."""
import importlib.util
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.mark.slow  # among the slowest of the suite: `pytest -m 'not slow'` skips them
def test_bench_engine3d_smoke(capsys):
    spec = importlib.util.spec_from_file_location("bench_engine3d", BENCHMARKS / "bench_engine3d.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    results = module.main(["--smoke"])
    (row,) = results["compare"]
    assert row["N"] >= 30 and row["ps_2d"] > 0 and row["ps_3d"] > 0
    grow = results["grow"]
    assert grow["N"] >= grow["target"] and grow["mean_substeps"] >= 1
    assert grow["z_max"] < 1.0  # a 20-cell colony is still flat
    assert "particle-steps/s" in capsys.readouterr().out
