"""sessile calibrate: statistics against numpy, the distance on a hand case, parsing and
errors, failed trials, resume, and parameter recovery on a colony of known parameters."""
import math

import numpy as np
import pandas as pd
import pytest
from scipy.sparse import csgraph

from cli_helpers import assert_one_line_error, run_cli
from sessile.analysis.network.contacts import contact_network
from sessile.calibrate.search import DEFAULT_RANGES, calibrate, candidate_config, parse_fit, trial_key
from sessile.calibrate.statistics import colony_statistics, distance, statistic_names
from sessile.config import ConfigError, load_config, preset_config
from sessile.errors import InputError
from sessile.simulation import Simulation
from sessile.writers import TrajectoryOutput

TRUTH = {"physics.drag": 3.0, "growth.split_mean": 4.6}


def _grow(path, n, seed, params=None, base=None):
    cfg = candidate_config(base or preset_config("thesis"), params or {})
    cfg.run.seed = seed
    sim = Simulation(cfg)
    sim.attach(TrajectoryOutput(path, interval=1e6))  # first and last frame only
    sim.run(until_cells=n, progress=False)
    return sim.colony()


@pytest.fixture(scope="module")
def real_small(tmp_path_factory):
    """A 'real' colony of 60 cells at drag 3, split_mean 4.6 (seed 1000, not a calibration seed)."""
    path = tmp_path_factory.mktemp("real") / "real60.h5"
    col = _grow(path, 60, 1000, TRUTH)
    return path, col


def test_statistics_equal_direct_numpy_computations(real_small):
    _, col = real_small
    stats = colony_statistics(col)
    assert list(stats) == statistic_names()
    net = contact_network(col, 1.2)
    length = col.length
    assert stats["length_mean"] == pytest.approx(np.mean(length))
    assert stats["length_std"] == pytest.approx(np.std(length))
    for q in (10, 50, 90):
        assert stats[f"length_q{q}"] == pytest.approx(np.percentile(length, q))
    assert stats["contacts_mean"] == pytest.approx(2 * net.n_edges / col.n)
    c = np.abs(np.einsum("ij,ij->i", col.u[net.i], col.u[net.j]))
    assert stats["angle_mean"] == pytest.approx(c.mean())
    assert stats["angle_frac90"] == pytest.approx(np.mean(c > 0.9))
    assert stats["angle_q10"] == pytest.approx(np.percentile(c, 10))
    for ct in (0.8, 0.9, 0.96):
        keep = c >= ct
        adj = np.zeros((col.n, col.n))
        adj[net.i[keep], net.j[keep]] = 1
        k, labels = csgraph.connected_components(adj, directed=False)
        assert stats[f"heaviside_{ct:g}_mean_size"] == pytest.approx(col.n / k)
        sizes = np.bincount(labels)
        assert stats[f"heaviside_{ct:g}_cell_size"] == pytest.approx(np.median(sizes[labels]))
        assert 1.0 <= stats[f"linear_{ct:g}_mean_size"] <= col.n


def test_distance_on_a_hand_case():
    ens = [[{"a": 1.0, "b": 10.0}, {"a": 3.0, "b": 10.0}]]
    real = [{"a": 0.0, "b": 11.0}]
    # a: mean 2, std sqrt(2) -> z^2 = 2; b: spread 0 -> floor 0.02 * 11 = 0.22 -> z^2 = (1/0.22)^2
    expected = (2.0 + (1 / 0.22) ** 2) / 2
    assert distance(ens, real) == pytest.approx(expected)
    # two real colonies: the mean of their distances
    assert distance(ens * 2, [real[0], {"a": 2.0, "b": 10.0}]) == pytest.approx(
        (expected + (0 + 0) / 2) / 2)
    # one seed: only the floors (absolute 1e-3 where the real value is 0)
    assert distance([[{"a": 0.5}]], [{"a": 0.0}]) == pytest.approx((0.5 / 1e-3) ** 2)
    assert distance([[{"a": math.nan}, {"a": 1.0}]], [{"a": 0.0}]) == math.inf


def test_fit_names_ranges_and_their_errors():
    ps = parse_fit("drag,growth.split_mean", ["drag=0.1:20"])
    assert [p.key for p in ps] == ["physics.drag", "growth.split_mean"]
    assert (ps[0].low, ps[0].high, ps[0].log) == (0.1, 20.0, True)
    assert (ps[1].low, ps[1].high) == DEFAULT_RANGES["growth.split_mean"][:2]
    assert parse_fit("friction_cell", ["friction_cell=0.1:1:log"])[0].log
    for fit, ranges, fragment in [
        ("drgа", (), "unknown field 'drgа'"),
        ("physics.nope", (), "unknown field 'physics.nope'"),
        ("diameter", (), "cannot be fitted"),
        ("drag", ["drag=5:1"], "low 5 must be below high 1"),
        ("drag", ["drag=0:1"], "must be > 0 on a log scale"),
        ("drag", ["drag=a:1"], "'a' is not a number"),
        ("drag", ["split_mean=3:5"], "not among the fitted fields"),
        ("drag", ["drag"], "expected field=low:high"),
        ("drag,drag", (), "named twice"),
    ]:
        with pytest.raises(InputError, match=fragment):
            parse_fit(fit, ranges)


def test_candidate_split_bounds_follow_the_fitted_mean_and_spread():
    cfg = candidate_config(preset_config("thesis"), {"growth.split_mean": 6.0, "growth.split_std": 0.5})
    assert (cfg.growth.split_min, cfg.growth.split_max) == (4.5, 7.5)
    cfg = candidate_config(preset_config("thesis"), {"growth.split_mean": 3.0, "growth.split_std": 0.5})
    assert cfg.growth.split_min == 2.25  # the floor: a daughter stays at least one diameter long
    with pytest.raises(ConfigError, match="split_mean"):
        candidate_config(preset_config("thesis"), {"growth.split_min": 4.5})  # above split_mean 4


def test_trial_key_depends_on_parameters_seeds_and_targets():
    base = preset_config("thesis")
    a = candidate_config(base, {"physics.drag": 2.0})
    b = candidate_config(base, {"physics.drag": 2.5})
    s = {"cts": [0.9], "linear_repeats": 1, "contact_distance": 1.2}
    assert trial_key(a, [60], [0, 1], s) == trial_key(a.model_copy(deep=True), [60], [0, 1], s)
    assert len({trial_key(a, [60], [0, 1], s), trial_key(b, [60], [0, 1], s), trial_key(a, [61], [0, 1], s),
                trial_key(a, [60], [0, 2], s)}) == 4


def test_bad_input_is_a_one_line_error(tmp_path, capsys, real_small):
    path, _ = real_small
    code, _, err = run_cli(capsys, "calibrate", tmp_path / "missing.h5", "--fit", "drag", "--out", tmp_path / "o")
    assert_one_line_error(code, err, "missing.h5", "not found")
    code, _, err = run_cli(capsys, "calibrate", path, "--fit", "dragg", "--out", tmp_path / "o")
    assert_one_line_error(code, err, "unknown field 'dragg'")
    code, _, err = run_cli(capsys, "calibrate", path, "--fit", "drag", "--range", "drag=3:1", "--out", tmp_path / "o")
    assert_one_line_error(code, err, "physics.drag low 3")
    code, _, err = run_cli(capsys, "calibrate", path, "--fit", "drag", "--budget", "1", "--seeds", "2",
                           "--out", tmp_path / "o")
    assert_one_line_error(code, err, "--budget")


def test_failed_trials_are_recorded_not_raised(tmp_path, real_small):
    path, _ = real_small
    # run.max_overlap tiny: every simulation stops as a blow-up; split_min above split_mean 4: invalid
    base = load_config(preset="thesis", overrides={"run": {"max_overlap": 1e-6}})
    res = calibrate([path], "drag", tmp_path / "fail", base=base, budget=4, seeds=2, workers=2, progress=False)
    assert res.best is None and len(res.trials) == 2
    assert all(t["state"] == "fail" and "blow-up" in t["error"] for t in res.trials)
    trials = pd.read_csv(tmp_path / "fail" / "trials.csv")
    assert (trials["state"] == "FAIL").all() and np.isinf(trials["distance"]).all()
    # split_min above the thesis split_mean 4 is an invalid config: a failed trial, never simulated
    res = calibrate([path], "split_min", tmp_path / "invalid", base=preset_config("thesis"), budget=8, seeds=1,
                    workers=1, progress=False, ranges=["split_min=2.5:4.9"], predictive=0)
    bad = [t for t in res.trials if t["params"]["growth.split_min"] > 4.0]
    good = [t for t in res.trials if t["params"]["growth.split_min"] < 4.0]
    assert bad and good and res.simulated == len(good)
    assert all(t["state"] == "fail" and "split_mean" in t["error"] for t in bad)
    assert all(t["state"] == "ok" for t in good)
    # a range of invalid configs only is refused before anything is written
    with pytest.raises(InputError, match="no valid configuration in growth.split_min=4.2:4.9"):
        calibrate([path], "split_min", tmp_path / "none", base=preset_config("thesis"), budget=3, seeds=1,
                  workers=1, progress=False, ranges=["split_min=4.2:4.9"])
    assert not (tmp_path / "none").exists()


def test_a_second_run_resumes_from_the_trial_store(tmp_path, real_small):
    path, _ = real_small
    out = tmp_path / "resume"
    kw = dict(base=preset_config("thesis"), seeds=2, workers=2, progress=False, ranges=["drag=0.5:10"])
    first = calibrate([path], "drag", out, budget=8, **kw)
    assert first.simulated == 8 and first.reused == 0 and first.best is not None
    for name in ("best.toml", "trials.csv", "statistics.csv", "figures/distance.png", "figures/histograms.png"):
        assert (out / name).exists(), name
    second = calibrate([path], "drag", out, budget=8, **kw)
    assert second.simulated == 0 and second.reused == 4
    assert second.best["key"] == first.best["key"] and second.best["distance"] == first.best["distance"]
    # a larger budget adds only the new trials
    third = calibrate([path], "drag", out, budget=12, **kw)
    assert third.simulated == 4 and third.reused == 4 and len(list((out / "trials").glob("*.json"))) == 6
    # best.toml is a config sessile simulate accepts
    best = load_config(out / "best.toml")
    assert best.physics.drag == pytest.approx(third.best["params"]["physics.drag"])
    stats = pd.read_csv(out / "statistics.csv")
    assert set(stats["statistic"]) == set(statistic_names())


@pytest.mark.slow  # among the slowest of the suite: `pytest -m 'not slow'` skips them
def test_parameter_recovery_of_drag_and_split_mean(tmp_path):
    """Calibrate drag and split_mean at once on a colony grown at drag 3, split_mean 4.6.

    Tolerances from the seed-to-seed spread at N = 200 (6 seeds, measured): length_mean
    3.03 +- 0.035 with slope 0.65 per unit of split_mean, so one colony pins split_mean
    to about 0.05 (1 sigma) per length statistic; contacts_mean 3.66 +- 0.28 and
    heaviside_0.9_mean_size 5.2 +- 0.7 with slopes 1.6 and 4.8 per e-fold of drag, so
    ln(drag) to about 0.15 per statistic. The 'real' colony is a single draw, and the
    search is a 45-trial TPE, so we allow about 3 sigma: |split_mean - 4.6| < 0.25 and
    |ln(drag / 3)| < 0.5 (a factor 1.65).
    """
    path = tmp_path / "real200.h5"
    _grow(path, 200, 1000, TRUTH)
    res = calibrate([path], "drag,split_mean", tmp_path / "fit", base=preset_config("thesis"), budget=135,
                    seeds=3, workers=2, progress=False, ranges=["drag=0.3:30", "split_mean=3.5:6"], predictive=0)
    got = res.best["params"]
    print(f"recovered {got} at distance {res.best['distance']:.3g} (truth {TRUTH})")
    assert abs(got["growth.split_mean"] - 4.6) < 0.25, got
    assert abs(math.log(got["physics.drag"] / 3.0)) < 0.5, got


def test_internal_errors_are_not_stored_as_failed_trials(tmp_path, real_small, monkeypatch):
    """A worker that raises (a bug, a lost worker) is not the candidate's fault: the trial is
    not stored, so running the command again retries it instead of reusing a failure."""
    import contextlib
    from concurrent.futures import ThreadPoolExecutor

    import sessile.calibrate.search as search
    import sessile.study.executor as executor

    path, _ = real_small

    def broken(*args, **kwargs):
        raise AttributeError("simulated internal error")

    @contextlib.contextmanager
    def threads(workers=None, scheduler=None):
        with ThreadPoolExecutor(max_workers=1) as ex:
            yield ex

    monkeypatch.setattr(executor, "open_executor", threads)
    monkeypatch.setattr(search, "simulate_statistics", broken)
    out = tmp_path / "broken"
    res = calibrate([path], "drag", out, base=preset_config("thesis"), budget=2, seeds=1, workers=1, progress=False)
    assert res.best is None and all("simulated internal error" in t["error"] for t in res.trials)
    assert not list((out / "trials").glob("*.json"))


# --------------------------------------------------------------------------- hardening
# Cheap calibrations: the 60-cell colony of real_small, one seed per candidate, one worker.
CHEAP = dict(seeds=1, workers=1, progress=False, ranges=["drag=0.5:10"])


def _trial_files(out):
    return sorted(p.stem for p in (out / "trials").glob("*.json"))


def test_out_must_be_empty_new_or_a_calibration(tmp_path, capsys, real_small):
    path, _ = real_small
    cmd = ["calibrate", path, "--fit", "drag", "--range", "drag=0.5:10", "--budget", "2", "--seeds", "1",
           "--workers", "1"]
    other = tmp_path / "notes"
    other.mkdir()
    (other / "notes.txt").write_text("not a calibration")
    code, _, err = run_cli(capsys, *cmd, "--out", other)
    assert_one_line_error(code, err, "--out", str(other), "other than a sessile calibration")
    assert sorted(p.name for p in other.iterdir()) == ["notes.txt"]
    fake = tmp_path / "fake"
    fake.mkdir()
    (fake / "calibration.json").write_text('{"kind": "something else"}')
    code, _, err = run_cli(capsys, *cmd, "--out", fake)
    assert_one_line_error(code, err, "--out", str(fake))
    assert sorted(p.name for p in fake.iterdir()) == ["calibration.json"]
    code, _, err = run_cli(capsys, *cmd, "--out", "")
    assert_one_line_error(code, err, "--out", "empty path")
    # a new folder becomes a calibration; running again resumes it, simulating nothing
    out = tmp_path / "cal"
    code, stdout, err = run_cli(capsys, *cmd, "--out", out)
    assert code == 0, err
    assert "2 simulated now, 0 trials reused" in stdout
    assert (out / "calibration.json").is_file() and not (out / "calibration.json.lock").exists()
    code, stdout, err = run_cli(capsys, *cmd, "--out", out)
    assert code == 0, err
    assert "0 simulated now, 2 trials reused" in stdout
    # a calibration written before the marker existed (trials/ and trials.csv) resumes too
    (out / "calibration.json").unlink()
    code, stdout, err = run_cli(capsys, *cmd, "--out", out)
    assert code == 0 and "0 simulated now, 2 trials reused" in stdout, err
    # an empty folder is accepted
    empty = tmp_path / "empty"
    empty.mkdir()
    res = calibrate([path], "drag", empty, base=preset_config("thesis"), budget=1, write=False, **CHEAP)
    assert res.simulated == 1 and len(_trial_files(empty)) == 1


def test_a_second_driver_on_the_same_folder_is_refused(tmp_path, real_small):
    from sessile.io.safe import WriterLock

    path, _ = real_small
    out = tmp_path / "busy"
    out.mkdir()
    (out / "calibration.json").write_text('{"kind": "sessile calibration"}')
    with WriterLock(out / "calibration.json"):
        with pytest.raises(InputError, match="another sessile process"):
            calibrate([path], "drag", out, base=preset_config("thesis"), budget=1, **CHEAP)
    assert sorted(p.name for p in out.iterdir()) == ["calibration.json"]


def test_damaged_trial_records_are_reported_and_recomputed(tmp_path, real_small, caplog):
    """Valid JSON of the wrong shape is never a KeyError: it is reported, moved aside and its
    trial recomputed (the same candidate when its parameters survived); the top sampler seed
    2^32 - 1 is accepted."""
    import json
    import logging

    path, _ = real_small
    out = tmp_path / "damaged"
    kw = dict(base=preset_config("thesis"), budget=4, sampler_seed=2 ** 32 - 1, **CHEAP)
    first = calibrate([path], "drag", out, **kw)
    keys = [t["key"] for t in sorted(first.trials, key=lambda t: t["number"])]
    assert len(set(keys)) == 4 and _trial_files(out) == sorted(keys)
    records = {k: json.loads((out / "trials" / f"{k}.json").read_text()) for k in keys}
    # 1: a statistic missing (parameters intact); 2: a statistic that is a string;
    # 3: a list instead of a record; 4 stays intact
    bad = records[keys[0]]
    del bad["seeds_results"][0]["results"]["60"]["stats"]["length_mean"]
    (out / "trials" / f"{keys[0]}.json").write_text(json.dumps(bad))
    bad = records[keys[1]]
    bad["seeds_results"][0]["results"]["60"]["stats"]["contacts_mean"] = "3.1"
    (out / "trials" / f"{keys[1]}.json").write_text(json.dumps(bad))
    (out / "trials" / f"{keys[2]}.json").write_text("[]")
    with caplog.at_level(logging.WARNING, logger="sessile"):
        second = calibrate([path], "drag", out, **kw)
    warned = [r.getMessage() for r in caplog.records if "damaged trial record" in r.getMessage()]
    assert len(warned) == 3, warned
    for k, fragment in [(keys[0], "length_mean"), (keys[1], "contacts_mean"), (keys[2], "valid dictionary")]:
        assert any(k in w and fragment in w for w in warned), (k, warned)
        assert (out / "trials" / f"{k}.damaged").is_file()
    assert second.reused == 1 and second.simulated == 3
    got = [t["key"] for t in second.trials]
    assert len(got) == len(set(got)) == 4
    # the two records with readable parameters are recomputed as the same candidates
    assert {keys[0], keys[1], keys[3]} <= set(got)
    for k in (keys[0], keys[1]):
        again = next(t for t in second.trials if t["key"] == k)
        assert again["state"] == "ok" and again["params"] == records[k]["params"]
    trials = pd.read_csv(out / "trials.csv")
    assert len(trials) == 4 and trials["key"].is_unique


CHILD = r"""
import sys
from sessile.calibrate.search import calibrate
from sessile.config import preset_config
calibrate([sys.argv[1]], "drag", sys.argv[2], base=preset_config("thesis"), budget=int(sys.argv[3]), seeds=1,
          workers=1, progress=False, ranges=["drag=0.5:10"], sampler_seed=7)
"""


def test_a_killed_calibration_resumes_without_duplicates_and_as_if_uninterrupted(tmp_path, real_small):
    """SIGKILL the driver (and its worker) once two trials are stored, run it again: every
    trial key appears once in trials.csv, the full budget of distinct trials is there, and,
    with one candidate in flight (workers = seeds = 1), the candidates are those of an
    uninterrupted run: the same trial keys in the same order (two random start-up trials
    and two TPE ones after the kill)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    path, _ = real_small
    budget = 6
    out = tmp_path / "killed"
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(path), str(out), str(budget)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 240.0
    while time.monotonic() < deadline and child.poll() is None:
        if (out / "trials").is_dir() and len(_trial_files(out)) >= 2:
            break
        time.sleep(0.01)
    os.killpg(child.pid, signal.SIGKILL)
    _, err = child.communicate()
    assert child.returncode == -signal.SIGKILL, err
    stored = _trial_files(out)
    assert 2 <= len(stored) < budget, stored

    kw = dict(base=preset_config("thesis"), budget=budget, sampler_seed=7, **CHEAP)
    resumed = calibrate([path], "drag", out, **kw)
    assert resumed.reused == len(stored) and resumed.simulated == budget - len(stored)
    trials = pd.read_csv(out / "trials.csv")
    assert trials["key"].is_unique and len(trials) == budget
    assert sorted(trials["number"]) == list(range(budget))
    assert len(_trial_files(out)) == budget and not list((out / "trials").glob(".*.tmp"))

    whole = calibrate([path], "drag", tmp_path / "whole", **kw)
    order = lambda res: [t["key"] for t in sorted(res.trials, key=lambda t: t["number"])]  # noqa: E731
    assert order(resumed) == order(whole)
    assert resumed.best["key"] == whole.best["key"] and resumed.best["distance"] == whole.best["distance"]


def test_range_refusals_name_the_option_field_and_limit(tmp_path, capsys, real_small):
    path, _ = real_small
    cmd = ["calibrate", path, "--budget", "2", "--seeds", "1", "--workers", "1"]
    out = tmp_path / "o"
    for args, fragments in [
        (["--fit", "drag", "--range", "drag=0.5:2", "--range", "drag=1:3"],
         ["--range", "physics.drag is given twice", "drag=0.5:2", "drag=1:3"]),
        (["--fit", "drag", "--range", "drag=0.5:2,drag=0.5:2"], ["--range", "physics.drag is given twice"]),
        (["--fit", "fraction_min", "--range", "fraction_min=0.3:1.5"],
         ["--range", "growth.fraction_min high 1.5 must be < 1"]),
        (["--fit", "split_mean", "--range", "split_mean=0.1:3"],
         ["--range", "growth.split_mean low 0.1 must be >= 2.25"]),
        (["--fit", "split_mean,split_min", "--range", "split_mean=1:5"],
         ["--range", "growth.split_mean low 1 must be >= 2", "physics.diameter"]),
        (["--fit", "friction_cell", "--range", "friction_cell=-0.5:1"],
         ["--range", "physics.friction_cell low -0.5 must be >= 0"]),
        (["--fit", "drag", "--sampler-seed", "-1"], ["--sampler-seed", "-1", "2^32"]),
        (["--fit", "drag", "--sampler-seed", str(2 ** 32)], ["--sampler-seed", str(2 ** 32), "2^32"]),
    ]:
        code, _, err = run_cli(capsys, *cmd, *args, "--out", out)
        assert_one_line_error(code, err, *fragments)
        assert not out.exists(), args


def test_range_limits_are_the_config_fields_own():
    """Just outside each constrained field's bound, the config model refuses the value and so
    does --range; the default ranges lie inside every limit."""
    from sessile.config import GrowthConfig, PhysicsConfig

    fitted = parse_fit(",".join(DEFAULT_RANGES))
    assert [p.key for p in fitted] == list(DEFAULT_RANGES)
    cases = [("physics.drag", -0.01, "low", "drag=-0.01:1:lin", "drag=0:1:lin"),
             ("physics.friction_cell", -0.01, "low", "friction_cell=-0.01:1", "friction_cell=0:1"),
             ("physics.stiffness", 0.0, "low", "stiffness=0:10:lin", "stiffness=0.01:10:lin"),
             ("growth.fraction_max", 1.0, "high", "fraction_max=0.5:1", "fraction_max=0.5:0.99"),
             ("growth.fraction_min", 0.0, "low", "fraction_min=0:0.5", "fraction_min=0.01:0.5"),
             ("growth.rate", 0.0, "low", "rate=0:2", "rate=0.01:2")]
    models = {"physics": PhysicsConfig, "growth": GrowthConfig}
    for key, value, end, outside, inside in cases:
        section, _, name = key.partition(".")
        with pytest.raises(ValueError):
            models[section](**{name: value})
        with pytest.raises(InputError, match=f"{key} {end} {value:g} must be"):
            parse_fit(name, [outside])
        assert parse_fit(name, [inside])[0].key == key  # just inside the bound: accepted
