"""The force-kernel benchmark runs at its smoke size, so it cannot rot; its pair-by-pair loop
gives the engine's forces bit for bit on both states."""
from bench_helpers import load_benchmark


def test_bench_forces_smoke(capsys):
    rows = load_benchmark("bench_forces").main(["--smoke"])
    assert [r["state"] for r in rows] == ["grown", "packed"]
    for r in rows:
        assert r["cells"] > 500 and r["identical"]
        assert r["blocked_ns_per_cell"] > 0 and r["pair_by_pair_ns_per_cell"] > 0
        assert r["list_pairs_per_cell"] > r["contacts_per_cell"] >= 0
    assert '"state": "packed"' in capsys.readouterr().out
