"""The measures benchmark runs at its smoke size, so it cannot rot."""
import importlib.util
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def test_bench_measures_smoke(capsys):
    spec = importlib.util.spec_from_file_location("bench_measures", BENCHMARKS / "bench_measures.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    rows = module.main(["--smoke"])
    n, timings = rows[0]
    assert n > 100
    assert {"S_sigma", "silhouette", "packing", "draw png+pdf"} <= set(timings)
    assert all(t > 0 for t in timings.values())
    assert "packing" in capsys.readouterr().out
