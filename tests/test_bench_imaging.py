"""The imaging benchmark runs at its smoke size, so it cannot rot."""
from bench_helpers import load_benchmark


def test_bench_imaging_smoke(capsys):
    result = load_benchmark("bench_imaging").main(["--smoke"])
    assert result["n"] > 100 and result["shape"] == (600, 600)
    assert result["render_s"] > 0 and result["segment_s"] > 0
    assert result["f1"] > 0.9  # the tiled colony is segmented, not just timed
    out = capsys.readouterr().out
    assert "render" in out and "classical segmentation" in out
