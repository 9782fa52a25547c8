"""The nutrient benchmark runs at its smoke size and its summary is consistent with its rows."""
import pytest

from bench_helpers import load_benchmark


def test_bench_nutrient_smoke(capsys):
    rows = load_benchmark("bench_nutrient").main(["--smoke"])
    assert [r["bench"] for r in rows] == ["off", "on", "update", "summary"]
    off, on, update, summary = rows
    assert off["cells"] >= 200 and off["ms_per_step"] > 0 and on["ms_per_step"] > 0
    assert on["grid"][0] == on["grid"][1] >= 5 and on["diffusion_steps_per_update"] >= 1
    assert summary["ratio"] == pytest.approx(on["ms_per_step"] / off["ms_per_step"], rel=1e-9)
    assert summary["field_ms_per_step"] == pytest.approx(update["ms_per_update"] / 10, rel=1e-9)
    assert '"bench": "summary"' in capsys.readouterr().out
