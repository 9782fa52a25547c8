"""The study benchmark runs at its smoke size, so it cannot rot."""
import importlib.util
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def test_bench_study_smoke(capsys):
    spec = importlib.util.spec_from_file_location("bench_study", BENCHMARKS / "bench_study.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = module.main(["--smoke", "--workers", "2"])
    assert out["computed_again"] == 0
    assert out["timings"]["simulation_worker_s"] > 0 and out["timings"]["detection_worker_s"] > 0
    assert "second run (all cached)" in capsys.readouterr().out
