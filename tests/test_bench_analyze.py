"""The analysis-pipeline benchmark runs at its smoke size, so it cannot rot."""
import importlib.util
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.mark.parametrize("algorithm", ["leiden", "louvain"])
def test_bench_analyze_smoke(algorithm, capsys):
    spec = importlib.util.spec_from_file_location("bench_analyze", BENCHMARKS / "bench_analyze.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    timings = module.main(["--smoke", "--algorithm", algorithm])
    assert {"analyze_colony", "network", "detection", "partition_measures", "write_outputs"} <= set(timings)
    assert all(t >= 0 for t in timings.values()) and timings["analyze_colony"] > 0
    out = capsys.readouterr().out
    assert f"algorithm = {algorithm}" in out and "analyze_colony total" in out


def test_bench_reference_smoke(capsys):
    spec = importlib.util.spec_from_file_location("bench_reference", BENCHMARKS / "bench_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = module.main(["--smoke"])
    assert out["reference"] > 0 and out["analyze"] > 0 and out["ratio"] > 0 and out["files"] > 5
    assert "ratio analyze / reference" in capsys.readouterr().out


def test_bench_reference_one_frame_smoke(capsys):
    spec = importlib.util.spec_from_file_location("bench_reference", BENCHMARKS / "bench_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = module.main(["--smoke", "--one-frame"])
    assert len(out["times"]) == 2 and out["median"] > 0
    assert "one frame, default settings" in capsys.readouterr().out
