"""The network benchmarks run at their smoke size, so they cannot rot."""
import pytest

from bench_helpers import load_benchmark


def test_bench_contacts_smoke(capsys):
    rows = load_benchmark("bench_contacts").main(["--smoke"])
    n, candidates, contacts, mean_contacts, _, _ = rows[0]
    assert n > 100 and contacts > n and candidates >= contacts and 2 < mean_contacts < 8
    assert "total" in capsys.readouterr().out


@pytest.mark.parametrize("algorithm", ["leiden", "louvain"])
def test_bench_sweep_smoke(algorithm, capsys):
    total, per_mapping = load_benchmark("bench_sweep").main(["--smoke", "--algorithm", algorithm])
    assert set(per_mapping) == {"heaviside", "signum", "linear"}
    assert total > 0 and all(len(k) == 3 for _, k in per_mapping.values())
    assert algorithm in capsys.readouterr().out
