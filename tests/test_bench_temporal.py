"""The temporal-domain benchmark runs at its smoke size, so it cannot rot."""
import pytest

from bench_helpers import load_benchmark

pytest.importorskip("leidenalg")


def test_bench_temporal_smoke(capsys):
    out = load_benchmark("bench_temporal").main(["--smoke"])
    timings = out["timings"]
    assert {"prepare_frames", "supra_graph", "optimise", "events_lifetimes", "pipeline", "layers_merged",
            "layers_frames", "time_slices_to_layers"} <= set(timings)
    assert all(t >= 0 for t in timings.values()) and timings["pipeline"] > 0
    assert out["nodes"] > 600 and 0 < out["rss_pipeline_gb"] <= out["rss_gb"]
    text = capsys.readouterr().out
    assert "supra-nodes" in text and "ratio time_slices_to_layers / layers_frames" in text
