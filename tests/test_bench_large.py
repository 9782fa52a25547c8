"""The large-colony benchmark runs at its smoke size, reports a blow-up as a row, and its
front-speed, area and memory helpers agree with direct calculations."""
import importlib.util
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from bench_helpers import BENCHMARKS, load_benchmark

FIELDS = {"cells", "t", "steps", "wall_s", "wall_s_with_python", "max_overlap", "mean_substeps", "recent_substeps",
          "peak_rss_mb", "state_mb", "radius", "front_speed", "dlnR_dt", "fit_window"}


@pytest.fixture(scope="module")
def bench():
    return load_benchmark("bench_large")


def test_bench_large_smoke(bench, tmp_path, capsys):
    out = tmp_path / "large.json"
    rows = bench.main(["--smoke", "--json", str(out)])
    text = capsys.readouterr().out
    stored = json.loads(out.read_text())
    assert stored["rows"] == rows
    assert stored["meta"]["target"] == 256 and stored["meta"]["backend"] == "cpu" and stored["meta"]["setup_s"] > 0
    assert all(FIELDS <= set(r) for r in rows) and not any("stopped" in r for r in rows)
    cells = [r["cells"] for r in rows]
    # a row at each power of two from 4 on (the first N at or above it), and the end at the target
    assert cells == sorted(set(cells)) and cells[0] >= 4 and cells[-1] >= 256
    marks = [2 ** k for k in range(2, 9)]
    assert all(lo <= n < 2 * lo for lo, n in zip(marks, cells)) and len(cells) == len(marks)
    for key in ("t", "steps", "wall_s", "max_overlap", "peak_rss_mb", "state_mb", "radius"):
        values = [r[key] for r in rows]
        assert values == sorted(values), key  # all monotone over a run
    limit = stored["meta"]["max_overlap_limit"]
    assert all(math.isfinite(r["max_overlap"]) and 0 < r["max_overlap"] <= limit for r in rows)
    assert all(r["mean_substeps"] >= 1 and r["recent_substeps"] >= 1 for r in rows)
    assert rows[-1]["peak_rss_mb"] > 10 and rows[-1]["state_mb"] > 0
    assert rows[-1]["wall_s_with_python"] >= rows[-1]["wall_s"] > 0
    # the last rows fit a whole time unit of R(t); the colony's area grows, so R does
    assert rows[-1]["fit_window"] == pytest.approx(1.0, abs=0.02)
    assert rows[-1]["front_speed"] > 0 and rows[-1]["dlnR_dt"] > 0
    # R is the radius of the cells' area: at least that of N discs of diameter d
    d = 1.0
    assert all(r["radius"] ** 2 >= r["cells"] * d ** 2 / 4 for r in rows)
    assert text.splitlines()[0].startswith("# ") and "pressure law" in text.splitlines()[0]
    assert "#         N        t    wall_s  overlap" in text
    assert f"{rows[-1]['cells']:9d}" in text.splitlines()[-1]


def test_blow_up_is_a_row_not_a_traceback(bench, capsys):
    rows = bench.main(["--smoke", "--max-overlap", "0.02"])
    text = capsys.readouterr().out
    last = rows[-1]
    assert last["stopped"].startswith("blow-up at step") and "\n" not in last["stopped"]
    assert last["cells"] < 256 and last["max_overlap"] <= 0.02
    assert "Traceback" not in text and f"(stopped: {last['stopped']})" in text


def test_wall_time_limit_stops_the_run(bench, capsys):
    rows = bench.main(["--smoke", "--limit", "0"])
    assert len(rows) == 1 and rows[0]["stopped"] == "wall-time limit 0 s" and rows[0]["steps"] == 1
    # R sampled at t = 0 and after the one step: the fit spans that step
    assert rows[0]["fit_window"] == pytest.approx(rows[0]["t"]) and rows[0]["dlnR_dt"] > 0
    assert "(stopped: wall-time limit 0 s)" in capsys.readouterr().out


def test_growth_overrides_reach_the_config(bench):
    config = bench.build_config("default", 3, 1, "cpu", "hill", 250.0, 4.0, 0.7)
    assert (config.growth.pressure_law, config.growth.p_stall, config.growth.hill_n) == ("hill", 250.0, 4.0)
    assert (config.run.seed, config.run.threads, config.run.max_overlap) == (3, 1, 0.7)
    # the CUDA backend refuses a thread setting, so it is not passed there
    assert bench.build_config("default", 0, 2, "cuda", None, None, None, None).run.threads is None


def test_rod_area_and_radius():
    bench = load_benchmark("bench_large")
    # a sphere (l = d) is a disc; a rod adds a rectangle (l - d) x d
    np.testing.assert_allclose(bench.rod_area(np.array([1.0, 3.0]), 1.0), [math.pi / 4, 2.0 + math.pi / 4])
    np.testing.assert_allclose(bench.rod_area(np.array([0.5, 2.5]), 0.5), [math.pi / 16, 1.0 + math.pi / 16])
    # four unit discs have the area of one disc of radius 1
    assert bench.colony_radius(np.ones(4), 1.0) == pytest.approx(1.0)


def test_front_speed_fits_the_last_time_unit():
    bench = load_benchmark("bench_large")
    t = np.linspace(0.0, 5.0, 501)
    # R = t up to t = 4, then a front at speed 5: only the last unit of time is fitted
    r = np.where(t < 4.0, t + 1.0, 5.0 + 5.0 * (t - 4.0))
    v, _, span = bench.front_speed(t, r)
    assert v == pytest.approx(5.0, rel=1e-9) and span == pytest.approx(1.0)
    # exponential growth R = e^{0.7 t}: d ln R/dt = 0.7 exactly, dR/dt the slope of the chord fit
    r = np.exp(0.7 * t)
    v, k, _ = bench.front_speed(t, r, window=0.5)
    keep = t >= 4.5 - 1e-12
    slope = np.cov(t[keep], r[keep], bias=True)[0, 1] / np.var(t[keep])
    assert k == pytest.approx(0.7, rel=1e-9) and v == pytest.approx(slope, rel=1e-9)
    assert bench.front_speed([1.0], [2.0])[:2] == (None, None)


def test_state_bytes_counts_every_array_once():
    from sessile.engine.state import EngineState

    bench = load_benchmark("bench_large")
    state = EngineState.allocate(64, max_neighbours=32)
    expected = sum(a.nbytes for a in (*state.rods, *state.lineage))
    nl = state.nlist
    expected += nl.nbr.nbytes + nl.count.nbytes + nl.ref_ends.nbytes + nl.moves.nbytes + nl.stale.nbytes
    assert expected == 64 * (8 * 17 + 8 * 4 + 32 * 4 + 4 + 5 * 8 + 8 + 1)
    assert bench.state_bytes(state) == expected
    scratch = np.zeros(1000)
    state.extra["buffers"] = {"a": scratch, "view": scratch[:10]}  # a view of counted memory adds nothing
    assert bench.state_bytes(state) == expected + 8000


@pytest.mark.slow  # ~25-60 s: every simulated GPU thread is a Python thread
@pytest.mark.skipif(importlib.util.find_spec("numba_cuda") is None, reason="numba-cuda is not installed")
def test_cuda_run_under_the_simulator_matches_the_cpu(bench, tmp_path):
    """``--backend cuda`` with a pressure law runs end to end under NUMBA_ENABLE_CUDASIM=1 and
    gives the CPU run's rows (the same divisions at the same steps, R to round-off)."""
    args = ["--cells", "3", "--sample-every", "50", "--pressure-law", "linear", "--p-stall", "50"]
    env = {k: v for k, v in os.environ.items() if not k.startswith("SESSILE_CUDA_")}
    env["NUMBA_ENABLE_CUDASIM"] = "1"
    out = tmp_path / "cuda.json"
    p = subprocess.run([sys.executable, str(BENCHMARKS / "bench_large.py"), "--backend", "cuda", *args,
                        "--json", str(out)], env=env, capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "CUDA simulator (NUMBA_ENABLE_CUDASIM=1): NOT GPU figures" in p.stdout.splitlines()[0]
    cuda = json.loads(out.read_text())
    assert cuda["meta"]["backend"] == "cuda" and cuda["meta"]["growth"]["pressure_law"] == "linear"
    cpu = bench.main(args)
    assert [(r["cells"], r["steps"]) for r in cuda["rows"]] == [(r["cells"], r["steps"]) for r in cpu]
    for a, b in zip(cuda["rows"], cpu):
        assert a["radius"] == pytest.approx(b["radius"], rel=1e-6)
        assert a["max_overlap"] == pytest.approx(b["max_overlap"], rel=1e-3, abs=1e-5)
        assert a["state_mb"] > 0 and "stopped" not in a


def test_table_shows_a_missing_slope_as_a_dash():
    bench = load_benchmark("bench_large")
    row = {"cells": 2, "t": 0.0, "wall_s": 0.0, "max_overlap": 0.0, "mean_substeps": 1.0, "recent_substeps": 1.0,
           "peak_rss_mb": 100.0, "state_mb": 0.02, "radius": 1.3, "front_speed": None, "dlnR_dt": None,
           "stopped": "wall-time limit 0 s"}
    lines = bench.table([row]).splitlines()
    assert lines[1].split()[-2:] == ["-", "-"] and lines[2] == "  (stopped: wall-time limit 0 s)"
    assert len(lines[1]) == len(lines[0])  # the columns line up with the header


@pytest.mark.parametrize("argv, message", [
    (["--p-stall", "-1"], "growth.p_stall: Input should be greater than 0 (got -1.0)"),
    (["--threads", "999"], "run.threads: must be an integer from 1 to"),
])
def test_bad_setting_is_one_line_and_exit_2(bench, capsys, argv, message):
    with pytest.raises(SystemExit) as e:
        bench.main(["--smoke", *argv])
    err = capsys.readouterr().err
    assert e.value.code == 2 and message in err and len(err.strip().splitlines()) == 1
