"""The experimental-import benchmark runs at its smoke size, so it cannot rot."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_experimental_import.py"


def test_import_benchmark_smoke_runs():
    proc = subprocess.run([sys.executable, str(BENCH), "--smoke"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "409 cells" in proc.stdout
