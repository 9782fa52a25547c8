"""`sessile study`: the task graph, resume, kill -9, partial recompute, local pool against
dask, aggregates against direct computations, and bad study files."""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sessile.study import Study
from sessile.study.spec import load_study
from study_files import TINY


def _write(tmp_path: Path, text: str = TINY, name: str = "study.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _cli(*args, cwd=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "sessile", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """One tiny study run on a local two-process pool."""
    tmp = tmp_path_factory.mktemp("study")
    study = Study.from_toml(_write(tmp))
    out = tmp / "out"
    run = study.run(out, workers=2, progress=False, pdf=False)
    return study, out, run


def test_tiny_study_runs_every_task(tiny):
    study, out, run = tiny
    assert run.ok, run.failed
    n_series = 3 * 2
    assert len(run.computed) == 2 + n_series + 2 * 2 + 1 + 2  # grow, series, sweep, real, match
    for name in ("report.html", "claims.csv", "study.toml", "config.toml", "tables/frames.csv",
                 "tables/consensus.npz"):
        assert (out / name).exists(), name
    assert not list((out / "tasks").rglob(".*.tmp-*"))


def test_rerun_recomputes_nothing(tiny):
    study, out, _ = tiny
    t0 = time.perf_counter()
    again = Study.from_toml(out / "study.toml").run(out, workers=1, progress=False, pdf=False)
    assert again.computed == [] and again.products_cached
    assert time.perf_counter() - t0 < 30
    before = pd.read_csv(out / "tables/partitions.csv")
    report = (out / "report.html").stat().st_mtime_ns
    Study.from_toml(out / "study.toml").redraw(out, pdf=False)   # figures and report from the tables alone
    assert (out / "report.html").stat().st_mtime_ns > report
    pd.testing.assert_frame_equal(pd.read_csv(out / "tables/partitions.csv"), before)


@pytest.mark.slow  # among the slowest of the suite: `pytest -m 'not slow'` skips them
def test_changed_setting_recomputes_only_its_dependents(tiny, tmp_path):
    study, out, _ = tiny
    text = (out / "study.toml").read_text()
    # a new series c_t: the series analyses change; growth, sweeps, the real colony and matches do not
    changed = load_study(out / "study.toml").model_dump()
    changed["series"]["ct"] = [0.9, 0.96]
    spec = type(study.spec).model_validate(changed)
    run = Study(spec).run(out, workers=2, progress=False, pdf=False)
    assert run.ok
    assert sorted(run.computed) == sorted(n for n in run.computed if n.startswith("series["))
    assert len(run.computed) == 6
    assert any(n.startswith("grow[") for n in run.cached)
    frames = pd.read_csv(out / "tables/partitions.csv")
    assert set(frames[frames.analysis == "series"].ct) == {0.9, 0.96}
    # and back: everything is stored already
    back = Study.from_toml(_write(tmp_path, text)).run(out, workers=1, progress=False, pdf=False)
    assert back.computed == []


def test_aggregates_match_direct_computation(tiny):
    """Each aggregate against a direct computation on the stored trajectories."""
    from sessile.analysis.measures.order import nematic_order
    from sessile.reporting.pipeline import analyze_colony
    from sessile.config import AnalysisConfig
    from sessile.io.trajectory import Trajectory, read_colony

    study, out, _ = tiny
    tables = study.results
    col = tables["colonies"]
    assert list(col.colony.astype(int)) == [0, 1]
    alpha = study.spec.model_config_for().growth.rate
    for s, key in zip(col.colony.astype(int), col.key):
        path = out / "tasks" / "grow" / f"{key}.h5"
        with Trajectory(path) as traj:
            info = traj.frames_info()
            lineage = traj.lineage()
        growth = tables["growth"][tables["growth"].colony.astype(int) == s]
        np.testing.assert_allclose(growth.generation, growth.t * alpha / math.log(2))
        assert np.all(np.diff(growth.generation) > 0) and growth.generation.max() == pytest.approx(6.0)
        # N(t) against a direct count over the lineage, and against the frames at frame times
        for t, n in zip(growth.t, growth.N):
            alive = (lineage.birth_time <= t) & ~(lineage.division_time <= t)
            assert n == int(alive.sum())
        for f in info:
            at = growth[np.isclose(growth.t, f["t"], rtol=0, atol=1e-9)]
            assert list(at.N) == [f["n"]]
        frames = tables["frames"][(tables["frames"].source == "sim") & (tables["frames"].colony.astype(str) == str(s))]
        assert sorted(frames.generation.round(6)) == [5.0, 5.5, 6.0]
        for _, row in frames.iterrows():
            colony = read_colony(path, int(row.frame))
            assert row.N == colony.n
            assert row.S == pytest.approx(nematic_order(colony.u), abs=1e-12)
        # one sweep row against the pipeline run directly
        sweep = tables["partitions"][(tables["partitions"].analysis == "sweep")
                                     & (tables["partitions"].colony.astype(str) == str(s))]
        frame = int(sweep.frame.max())
        direct = analyze_colony(read_colony(path, frame), AnalysisConfig(mappings=["heaviside", "linear"],
                                                                         ct=[0.2, 0.96], repeats=2))
        got = sweep[sweep.frame == frame].set_index(["mapping", "ct"]).sort_index()
        want = direct.summary.set_index(["mapping", "ct"]).sort_index()
        for c in ("n_domains_mean", "silhouette_mean", "S_sigma_mean", "r_sigma_mean", "nmi_mean"):
            np.testing.assert_allclose(got[c].to_numpy(float), want[c].to_numpy(float), rtol=1e-12, err_msg=c)
    # ensemble-mean time series: the mean over colonies of the per-frame values
    f = tables["frames"][tables["frames"].source == "sim"]
    series = f.groupby(f.generation.round(6))["C2_zero_crossing"].mean()
    assert len(series) == 3
    # matches: the simulated frame closest in N to the real colony
    m = tables["matches"]
    real_n = int(tables["reals"].N.iloc[0])
    for _, row in m.iterrows():
        key = col.key[col.colony.astype(int) == int(row.colony)].iloc[0]
        with Trajectory(out / "tasks" / "grow" / f"{key}.h5") as traj:
            sizes = np.array([f["n"] for f in traj.frames_info()])
        assert abs(row.N_sim - real_n) == np.abs(sizes - real_n).min()
    # the NMI table: Heaviside repeats are identical
    nmi = tables["nmi"]
    assert (nmi[(nmi.mapping_a == "heaviside") & (nmi.mapping_b == "heaviside")].value == 1.0).all()
    assert set(zip(nmi.mapping_a, nmi.mapping_b)) == {("heaviside", "heaviside"), ("heaviside", "linear"),
                                                     ("linear", "linear")}


@pytest.mark.slow  # among the slowest of the suite: `pytest -m 'not slow'` skips them
def test_local_pool_and_dask_give_identical_tables(tiny, tmp_path):
    from sessile.study.executor import open_executor

    study, out, _ = tiny
    with open_executor(2, "local") as ex:
        run = Study.from_toml(out / "study.toml").run(tmp_path / "dask", executor=ex, progress=False, pdf=False)
    assert run.ok and len(run.computed) == 15
    for name in ("frames", "partitions", "repeats", "profiles", "distributions", "domain_sizes", "nmi", "growth"):
        a = pd.read_csv(out / "tables" / f"{name}.csv")
        b = pd.read_csv(tmp_path / "dask" / "tables" / f"{name}.csv")
        pd.testing.assert_frame_equal(a, b, check_exact=True, obj=name)


@pytest.mark.slow  # among the slowest of the suite: `pytest -m 'not slow'` skips them
def test_kill_9_loses_only_running_tasks(tmp_path):
    """SIGKILL the driver mid-run: finished tasks stay, the rerun does only the rest."""
    study = _write(tmp_path, TINY.replace("colonies = 2", "colonies = 3"))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "sessile", "study", str(study), "--out", str(out),
                             "--workers", "2", "--no-pdf", "-q"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.time() + 240
    while time.time() < deadline:
        done = list((out / "tasks").glob("*/*.json")) if (out / "tasks").exists() else []
        if len(done) >= 4:
            break
        time.sleep(0.1)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    time.sleep(1.5)  # the workers notice the driver is gone and exit
    before = {p.name for p in (out / "tasks").glob("*/*.json")}
    assert len(before) >= 4
    total = 3 + 3 * 3 + 3 * 2 + 1 + 3
    assert len(before) < total, "the study finished before it could be killed"
    run = Study.from_toml(study).run(out, workers=2, progress=False, pdf=False)
    assert run.ok, run.failed
    assert len(run.cached) >= len(before) - 1 and len(run.computed) >= 1
    assert len(run.computed) + len(run.cached) == total
    assert not list((out / "tasks").rglob(".*.tmp-*"))
    assert (out / "report.html").is_file()


def test_failed_task_is_reported_and_others_go_on(tmp_path):
    """A colony that blows up fails its own tasks only; exit status 1 with the task named."""
    text = TINY.replace('[model.physics]\ndrag = 2.0', '[model.physics]\ndrag = 2.0\n[model.run]\ndt = 0.05\nsubsteps = 1')
    res = _cli("study", _write(tmp_path, text), "--out", tmp_path / "out", "--workers", "2", "--no-pdf", "-q")
    assert res.returncode == 1, res.stderr
    assert "task grow[0] (key " in res.stderr and "BlowUpError" in res.stderr
    assert "Traceback" not in res.stderr
    assert (tmp_path / "out" / "tasks" / "real").is_dir()  # the real colony was still analysed


@pytest.mark.parametrize("edit, needle", [
    (("[sweep]", "[sweep]\nbogus = 1"), "sweep.bogus: unknown key"),
    (("generations = [5.0, 6.0]", "generations = [5.0, 6.0, 8.0]"), "beyond the run"),
    (("ct = [0.2, 0.96]", "ct = [0.2, 1.5]"), "outside [0, 1]"),
    (('file = "bundled:k12"', 'file = "nowhere.csv"'), "nowhere.csv not found"),
    (("colonies = 2", "colonies = 0"), "ensemble.colonies"),
    (("colonies = 2", "colonies = true"), "ensemble.colonies: expected a number, not a boolean"),
    (("generations = [5.0, 6.0]", "generations = [5.3, 6.0]"), "multiple of 0.5"),
    (("[model.physics]\ndrag = 2.0", "[model.physics]\ndrag = -2.0"), "physics.drag"),
])
def test_bad_study_file_one_line_exit_2(tmp_path, edit, needle):
    text = TINY.replace(*edit)
    assert text != TINY
    res = _cli("study", _write(tmp_path, text), "--out", tmp_path / "out")
    assert res.returncode == 2, res.stderr
    assert needle in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr


def test_scheduler_that_does_not_answer(tmp_path):
    res = _cli("study", _write(tmp_path), "--out", tmp_path / "out", "--scheduler", "tcp://127.0.0.1:9")
    assert res.returncode == 2
    assert "no dask scheduler answers at tcp://127.0.0.1:9" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_print_default_round_trips(tmp_path):
    res = _cli("study", "--print-default")
    assert res.returncode == 0
    path = _write(tmp_path, res.stdout)
    spec = load_study(path)
    assert spec.frames.generations == [7.0, 9.0, 11.0] and spec.ensemble.colonies >= 3
    assert [r.frame for r in spec.real] == [88, 89]
    assert _cli("config", "default", "--study").stdout == res.stdout
    quick = _cli("study", "--print-default", "--quick")
    assert load_study(_write(tmp_path, quick.stdout, "q.toml")).until_generation == 9.0


def test_out_folder_that_is_not_a_study_is_refused(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    res = _cli("study", _write(tmp_path), "--out", tmp_path / "mine")
    assert res.returncode == 2 and "other than a sessile study" in res.stderr
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"
