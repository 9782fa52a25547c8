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
    assert steps[0]["list_build_ms"] > 0 and steps[0]["force_eval_ms"] > 0 and steps[0]["refresh_32_ms"] > 0
    assert grow[0]["cells"] >= grow[0]["target"]
    assert grow[0]["particle_substeps_per_s"] >= grow[0]["particle_steps_per_s"] > 0
    assert set(grow[0]["share"]) >= {"drift", "list", "forces", "division", "other"}
    assert grow[0]["mean_substeps"] >= 1
    assert "particle_steps_per_s" in capsys.readouterr().out


def test_bench_engine_contended_smoke(capsys):
    spec = importlib.util.spec_from_file_location("bench_engine", BENCHMARKS / "bench_engine.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    rows = module.main(["--smoke", "--contended", "--repeats", "1", "--competitor-s", "20"])
    assert sorted((r["competitor"], str(r["setting"])) for r in rows) == [
        (False, "1"), (False, "default"), (True, "1"), (True, "default")]
    assert all(r["cells"] >= 200 and r["wall_s"] > 0 for r in rows)
    out = capsys.readouterr().out
    wall = {(r["competitor"], str(r["setting"])): r["wall_s"] for r in rows}
    assert f"contended: default / 1 thread = {wall[(True, 'default')] / wall[(True, '1')]:.2f}" in out
    assert f"  default  {wall[(False, 'default')]:8.3f} {wall[(True, 'default')]:10.3f}" in out
