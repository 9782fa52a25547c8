"""The trajectory/export benchmark runs at its smoke size, so it cannot rot."""
import importlib.util
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_trajectory.py"


def test_bench_trajectory_smoke(capsys):
    spec = importlib.util.spec_from_file_location("bench_trajectory", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    (result,) = module.main(["--smoke"])
    assert result["n"] == 100 and result["append_frame_s"] > 0 and result["read_frame_s"] > 0
    assert all(result[f"export_{fmt}_s"] > 0 for fmt in ("csv", "extxyz", "vtp"))
    assert "append_frame" in capsys.readouterr().out
