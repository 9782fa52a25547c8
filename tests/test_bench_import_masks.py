"""The mask-import benchmark runs at its smoke size, so it cannot rot."""
import importlib.util
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_import_masks.py"


def test_bench_import_masks_smoke(capsys):
    spec = importlib.util.spec_from_file_location("bench_import_masks", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    single, lapse = module.main(["--smoke"])
    assert single["n"] == 30 and single["single_s"] > 0
    assert lapse["frames"] == 5 and lapse["divisions"] > 0 and lapse["track_s"] > 0
    out = capsys.readouterr().out
    assert "single mask" in out and "of which tracking" in out
