"""The engine benchmark runs at its smoke size, so it cannot rot."""
import importlib.util
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def test_bench_engine_smoke(capsys):
    spec = importlib.util.spec_from_file_location("bench_engine", BENCHMARKS / "bench_engine.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    rows = module.main(["--smoke"])
    steps = [r for r in rows if r["bench"] == "steps"]
    grow = [r for r in rows if r["bench"] == "grow"]
    assert steps and grow
    assert steps[0]["cells"] > 100 and steps[0]["particle_steps_per_s"] > 0
    assert steps[0]["list_build_ms"] > 0 and steps[0]["force_eval_ms"] > 0
    assert grow[0]["cells"] >= grow[0]["target"]
    assert "particle_steps_per_s" in capsys.readouterr().out
