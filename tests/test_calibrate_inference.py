"""sessile calibrate's intervals, identifiability, sensitivities and posterior-predictive check
(sessile.calibrate.inference): the pieces against scipy/numpy, the whole inference against
the analytic posterior of a linear-Gaussian model, the outputs and their resume, dimensionless
statistics (a scaled colony, a label-mask import), bad input, and a recovery test over
ten colonies grown at known parameters."""
import json
import shutil

import numpy as np
import pandas as pd
import pytest
import tifffile
from scipy.stats import multivariate_normal, norm

from cli_helpers import assert_one_line_error, run_cli
from reference.capsule_raster import rasterise
from sessile.calibrate import inference
from sessile.calibrate.inference import (from_unit, hartlap_inflation, infer, pooled_covariance, to_unit,
                                         weighted_quantile)
from sessile.calibrate.search import (FitParameter, calibrate, candidate_config, plan, plan_line,
                                     select_statistics)
from sessile.calibrate.statistics import colony_statistics, statistic_names
from sessile.colony import Colony
from sessile.config import Config
from sessile.errors import InputError
from sessile.simulation import Simulation
from sessile.writers import TrajectoryOutput

TRUTH = {"physics.drag": 3.0, "growth.split_mean": 4.6}
RANGES = ["drag=0.3:30", "split_mean=3.5:6"]


def _grow(path, n, seed, params=TRUTH):
    cfg = candidate_config(Config(), params)
    cfg.run.seed = seed
    sim = Simulation(cfg)
    sim.attach(TrajectoryOutput(path, interval=1e6))
    sim.run(until_cells=n, progress=False)
    return sim.colony()


@pytest.fixture(scope="module")
def colonies(tmp_path_factory):
    """Two 'real' colonies of 60 cells (default model at TRUTH; seeds 2000, 2001) and one of 12."""
    root = tmp_path_factory.mktemp("reals")
    out = {}
    for name, n, seed in (("a", 60, 2000), ("b", 60, 2001), ("tiny", 12, 2002)):
        out[name] = (root / f"{name}.h5", _grow(root / f"{name}.h5", n, seed))
    return out


# ---------------------------------------------------------------------------------------------
# the pieces against independent references

def test_unit_coordinates_round_trip_and_known_values():
    ps = [FitParameter("physics", "drag", 0.1, 10.0, True), FitParameter("growth", "split_mean", 3.0, 7.0)]
    values = np.array([[1.0, 5.0], [0.1, 3.0], [10.0, 7.0]])
    u = to_unit(ps, values)
    np.testing.assert_allclose(u, [[0.5, 0.5], [0.0, 0.0], [1.0, 1.0]], atol=1e-12)
    np.testing.assert_allclose(from_unit(ps, u), values, rtol=1e-12)


def test_weighted_quantile_matches_numpy():
    rng = np.random.default_rng(1)
    x = rng.normal(size=501)
    q = [0.05, 0.5, 0.95]
    # equal weights: the midpoint (Hazen) convention of numpy
    np.testing.assert_allclose(weighted_quantile(x, np.ones_like(x), q), np.quantile(x, q, method="hazen"))
    # integer weights: the same as repeating each sample
    w = rng.integers(1, 4, size=x.size)
    rep = np.repeat(x, w)
    np.testing.assert_allclose(weighted_quantile(x, w, q), np.quantile(rep, q, method="hazen"), atol=0.02)


def test_pooled_covariance_recovers_a_known_covariance():
    rng = np.random.default_rng(2)
    cov = np.array([[1.0, 0.6, 0.0, 0.2], [0.6, 2.0, 0.3, 0.0], [0.0, 0.3, 0.5, 0.1], [0.2, 0.0, 0.1, 1.5]])
    t, k = 600, 3
    means = rng.normal(size=(t, 1, 4)) * 5.0  # trial means differ wildly: only deviations count
    x = means + rng.multivariate_normal(np.zeros(4), cov, size=(t, k))
    est = pooled_covariance(x)
    # the plain pooled estimate with T (K - 1) degrees of freedom, written out
    dev = (x - x.mean(axis=1, keepdims=True)).reshape(-1, 4)
    plain = dev.T @ dev / (t * (k - 1))
    np.testing.assert_allclose(est, plain, atol=0.05)
    np.testing.assert_allclose(est, cov, atol=0.15)
    assert hartlap_inflation(120, 22) == pytest.approx(119 / 96)


class _StubEmulator:
    def __init__(self, mean, var):
        self.mean, self.var = mean, var

    def predict(self, u):
        return np.repeat(self.mean[None], u.shape[0], 0) + u[:, :1], np.repeat(self.var[None], u.shape[0], 0) * (
            1 + u[:, :1])


def test_log_likelihood_equals_scipy_multivariate_normal():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(3, 3))
    cov = a @ a.T + np.eye(3)
    y = rng.normal(size=3)
    mean, var = rng.normal(size=3), np.array([0.1, 0.2, 0.3])
    model = inference._RealModel("r", 10, y, cov, _StubEmulator(mean, var), np.sqrt(np.diag(cov)))
    u = rng.random((5, 2))
    got = inference._log_likelihood([model], u)
    ref = [multivariate_normal(mean + ui[0], cov + np.diag(var * (1 + ui[0]))).logpdf(y) for ui in u]
    np.testing.assert_allclose(got, ref, rtol=1e-10)


# ---------------------------------------------------------------------------------------------
# the whole inference on a linear-Gaussian model with an analytic posterior

_NAMES = ["length_mean", "contacts_mean", "angle_mean"]  # not sizes: inferred untransformed
_A = np.array([2.0, 1.0, -1.5])  # d statistic / d u of the first parameter; the second has no effect
_B = np.array([3.0, 3.0, 0.5])
_SD = np.array([0.2, 0.3, 0.25])
_CORR = np.array([[1.0, 0.3, 0.0], [0.3, 1.0, 0.0], [0.0, 0.0, 1.0]])


def _linear_trials(rng, params, t=80, k=4):
    cov = _CORR * np.outer(_SD, _SD)
    u = rng.random((t, 2))
    values = from_unit(params, u)
    trials = []
    for i in range(t):
        x = _B + _A * u[i, 0] + rng.multivariate_normal(np.zeros(3), cov, size=k)
        trials.append({"key": f"k{i}", "state": "ok", "params": {p.key: float(v) for p, v in zip(params, values[i])},
                       "distance": float(np.sum(((x.mean(0) - _B - _A * 0.4) / _SD) ** 2)),
                       "seeds_results": [{"results": {"50": {"stats": dict(zip(_NAMES, row.tolist()))}}} for row in x]})
    return trials, cov


def test_intervals_match_the_analytic_posterior_of_a_linear_gaussian_model():
    rng = np.random.default_rng(4)
    params = [FitParameter("physics", "drag", 0.1, 10.0, True), FitParameter("growth", "split_mean", 3.0, 7.0)]
    trials, cov = _linear_trials(rng, params)
    u_true = 0.4
    y = _B + _A * u_true + rng.multivariate_normal(np.zeros(3), cov)
    post = infer(trials, params, [("real", 50, dict(zip(_NAMES, y.tolist())))], _NAMES, level=0.9, seed=1)
    assert post is not None and post.ess > 1000
    # the reference: the covariance the code uses (40 best trials x 3 dof, Hartlap-scaled), the true
    # one otherwise; a Gaussian in u_1 truncated to [0, 1], uniform in u_2
    h = hartlap_inflation(40 * 3, 3)
    prec = np.linalg.inv(h * cov)
    lam = _A @ prec @ _A
    mu = _A @ prec @ (y - _B) / lam
    sd = lam ** -0.5
    lo_c, hi_c = norm.cdf((0 - mu) / sd), norm.cdf((1 - mu) / sd)
    ref_u = [mu + sd * norm.ppf(lo_c + q * (hi_c - lo_c)) for q in (0.05, 0.5, 0.95)]
    got_u = to_unit(params, np.array([[post.low[0], 0], [post.median[0], 0], [post.high[0], 0]]))[:, 0]
    np.testing.assert_allclose(got_u, ref_u, atol=0.03)
    # the second parameter is not determined: its interval is the prior's middle 90 %
    assert post.low[1] == pytest.approx(3.0 + 0.05 * 4, abs=0.15)
    assert post.high[1] == pytest.approx(3.0 + 0.95 * 4, abs=0.15)
    assert list(post.determined) == [True, False]
    # sensitivity: d m / d u_1 in spreads; the second parameter moves nothing
    sens = post.sensitivity["real"]
    np.testing.assert_allclose(sens[:, 0], _A / (np.sqrt(h) * _SD), rtol=0.15)
    assert np.all(np.abs(sens[:, 1]) < 0.5)
    # posterior draws: their mean is the weighted mean
    draws = post.draws(400, np.random.default_rng(0))
    assert to_unit(params, draws)[:, 0].mean() == pytest.approx(post.w @ post.u[:, 0], abs=0.01)


def test_no_posterior_from_too_few_trials_or_one_seed():
    rng = np.random.default_rng(5)
    params = [FitParameter("physics", "drag", 0.1, 10.0, True), FitParameter("growth", "split_mean", 3.0, 7.0)]
    trials, _ = _linear_trials(rng, params, t=3)
    real = [("real", 50, dict(zip(_NAMES, _B.tolist())))]
    assert infer(trials, params, real, _NAMES) is None
    trials, _ = _linear_trials(rng, params, t=20, k=1)
    assert infer(trials, params, real, _NAMES) is None
    with pytest.raises(InputError, match="--level"):
        infer(trials, params, real, _NAMES, level=1.0)


# ---------------------------------------------------------------------------------------------
# the budget, the outputs, the predictive check, the holdout, resume

def test_statistics_selection_by_name_and_pattern():
    names = statistic_names()
    assert select_statistics(names, None) == names
    assert select_statistics(names, "contacts_mean,heaviside_*_mean_size") == [
        "contacts_mean", "heaviside_0.8_mean_size", "heaviside_0.9_mean_size", "heaviside_0.96_mean_size"]
    assert select_statistics(names, ["linear_0.9_cell_size", "length_mean"]) == ["length_mean",
                                                                                 "linear_0.9_cell_size"]
    for bad in ("lenght_mean", "", "*_median"):
        with pytest.raises(InputError, match="--statistics"):
            select_statistics(names, bad)


def test_selected_statistics_make_the_distance(tmp_path, colonies):
    from sessile.calibrate.statistics import distance

    a, _ = colonies["a"]
    res = calibrate([a], "drag", tmp_path / "fit", budget=4, seeds=2, workers=2, progress=False,
                    ranges=["drag=1:10"], statistics="length_*")
    assert res.names == ["length_mean", "length_std", "length_q10", "length_q50", "length_q90"]
    real = res.reals[0][2]
    for t in res.trials:
        ens = [s["results"][str(res.reals[0][1])]["stats"] for s in t["seeds_results"]]
        assert len(ens[0]) == 22  # every statistic is stored
        assert t["distance"] == pytest.approx(distance([ens], [real], res.names))


def test_budget_plan_and_its_first_line():
    assert plan(600, 3) == (180, 60)
    assert plan(60, 3) == (20, 0)  # budget // 10 = 6 < 10 predictive: none
    assert plan(40, 3, 10) == (10, 10)
    assert plan_line(600, 3).startswith("calibrate: budget 600 simulations = 180 trials x 3 seeds + 60 "
                                        "posterior-predictive simulations x 1 seed")
    for bad, match in (((40, 3, 1), "--predictive: 1"), ((40, 3, 39), "--predictive: 39"),
                       ((40, 3, -2), "--predictive"), ((2, 3), "--budget")):
        with pytest.raises(InputError, match=match):
            plan(*bad)


def test_intervals_predictive_check_and_holdout_written_and_resumed(tmp_path, capsys, colonies):
    (a, _), (b, _) = colonies["a"], colonies["b"]
    out = tmp_path / "fit"
    args = ["calibrate", a, "--fit", "drag,split_mean", "--range", RANGES[0], "--range", RANGES[1], "--out", out,
            "--budget", "38", "--seeds", "2", "--predictive", "8", "--holdout", b, "--workers", "2"]
    code, stdout, err = run_cli(capsys, *args)
    assert code == 0, err
    assert stdout.splitlines()[0] == ("calibrate: budget 38 simulations = 15 trials x 2 seeds + 8 "
                                      "posterior-predictive simulations x 1 seed")
    iv = pd.read_csv(out / "intervals.csv")
    assert list(iv.columns[:5]) == ["parameter", "best", "low", "high", "level"]
    assert list(iv["parameter"]) == ["physics.drag", "growth.split_mean"] and (iv["level"] == 0.9).all()
    assert ((iv["low"] <= iv["median"]) & (iv["median"] <= iv["high"])).all()
    assert (iv["low"] >= [0.3, 3.5]).all() and (iv["high"] <= [30, 6]).all()
    trials = pd.read_csv(out / "trials.csv")
    best = trials.loc[trials["distance"].idxmin()]
    assert iv["best"].tolist() == pytest.approx([best["physics.drag"], best["growth.split_mean"]])
    sens = pd.read_csv(out / "sensitivity.csv")
    assert list(sens["statistic"]) == statistic_names()
    assert sens["share physics.drag"].sum() == pytest.approx(1.0)
    # the predictive check, recomputed from the stored simulations
    ppc = pd.read_csv(out / "ppc.csv")
    assert set(ppc["role"]) == {"fit", "holdout"} and set(ppc["real"]) == {"a", "b"}
    records = [json.loads(p.read_text()) for p in (out / "predictive").glob("*.json")]
    assert len(records) == 8 and all(len(r["seeds_results"]) == 1 for r in records)
    assert all(r["seeds_results"][0]["seed"] >= 100_000 for r in records)  # none of the fit's seeds
    for _, row in ppc.iterrows():
        x = np.array([r["seeds_results"][0]["results"][str(row["n"])]["stats"][row["statistic"]] for r in records
                      if r["state"] == "ok"])
        sigma = max(x.std(ddof=1), 0.02 * abs(row["real_value"]), 1e-3)
        assert row["z"] == pytest.approx((row["real_value"] - x.mean()) / sigma)
        assert row["verdict"] == ("consistent" if abs(row["z"]) < 2 else "tension" if abs(row["z"]) < 3 else "misfit")
    for name in ("corner.png", "figures/ppc.png", "summary.txt"):
        assert (out / name).stat().st_size > 0, name
    summary = (out / "summary.txt").read_text()
    assert "90% intervals" in summary and "is informed by" in summary and "holdout b" in summary
    # a re-run simulates nothing (trials and predictive draws reused) and writes the same intervals
    code, stdout, err = run_cli(capsys, *args)
    assert code == 0, err
    assert "0 simulated now, 15 trials reused" in stdout
    pd.testing.assert_frame_equal(pd.read_csv(out / "intervals.csv"), iv)
    # a run killed during the predictive check (3 draws not stored) resumes with those 3 only
    for p in sorted((out / "predictive").glob("*.json"))[:3]:
        p.unlink()
    code, stdout, err = run_cli(capsys, *args)
    assert code == 0, err
    assert "3 simulated now, 15 trials reused" in stdout
    pd.testing.assert_frame_equal(pd.read_csv(out / "intervals.csv"), iv)
    pd.testing.assert_frame_equal(pd.read_csv(out / "ppc.csv"), ppc)


# ---------------------------------------------------------------------------------------------
# dimensionless statistics

def test_statistics_do_not_depend_on_the_length_unit(colonies):
    _, col = colonies["a"]
    scale = 7.0  # the same colony measured in a unit of 1/7 d (say pixels)
    scaled = Colony(x=col.x * scale, u=col.u, length=col.length * scale, diameter=col.diameter * scale)
    s1, s2 = colony_statistics(col), colony_statistics(scaled)
    assert list(s1) == list(s2)
    for k in s1:
        assert s2[k] == pytest.approx(s1[k], rel=1e-9, abs=1e-12), k


def test_calibration_on_a_label_mask_import(tmp_path, capsys, colonies):
    """A simulated colony drawn as a label image (d = 12 px, 1 px seams), imported with
    `sessile import masks` and calibrated: its statistics are those of the simulated colony."""
    _, col = colonies["a"]
    d = 12.0
    centre = (col.x - col.x.min(axis=0)) * d + 3 * d
    shape = tuple(int(v) for v in np.ceil(centre.max(axis=0) + 3 * d))[::-1]
    labels = rasterise(shape, centre, np.arctan2(col.u[:, 1], col.u[:, 0]), col.length * d,
                       np.full(col.n, d), gap=1.0)
    tifffile.imwrite(tmp_path / "masks.tif", labels.astype(np.uint16))
    code, _, err = run_cli(capsys, "import", "masks", tmp_path / "masks.tif", "--out", tmp_path / "m.h5",
                           "--diameter-px", "12")
    assert code == 0, err
    out = tmp_path / "fit"
    res = calibrate([tmp_path / "m.h5"], "drag", out, budget=8, seeds=2, workers=2, progress=False,
                    ranges=["drag=1:10"])
    assert res.best is not None and res.posterior is not None
    real = res.reals[0][2]
    sim = colony_statistics(col)
    assert res.reals[0][1] == col.n
    assert real["length_mean"] == pytest.approx(sim["length_mean"], abs=0.15)
    assert real["angle_mean"] == pytest.approx(sim["angle_mean"], abs=0.03)
    assert real["contacts_mean"] == pytest.approx(sim["contacts_mean"], rel=0.2)
    assert (out / "intervals.csv").exists()


# ---------------------------------------------------------------------------------------------
# bad input: one line, exit 2, nothing written

def test_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, colonies):
    (a, _), (tiny, _) = colonies["a"], colonies["tiny"]
    copy = tmp_path / "copy_of_a.h5"
    shutil.copy(a, copy)
    base = ["--fit", "drag", "--budget", "6", "--seeds", "2", "--workers", "1"]
    cases = [
        ([a, *base, "--holdout", a], ["--holdout", "a.h5", "also a fit target"]),
        ([a, *base, "--holdout", copy], ["--holdout", "copy_of_a.h5", "also a fit target"]),
        ([tiny, *base], ["tiny.h5", "12 cells", "at least 20"]),
        ([a, *base, "--holdout", tiny], ["tiny.h5", "12 cells"]),
        ([a, *base, "--level", "0"], ["--level", "0.0", "(0, 1)"]),
        ([a, *base, "--level", "1"], ["--level", "1.0"]),
        ([a, *base, "--level", "1.5"], ["--level", "1.5"]),
        ([a, "--fit", "split_min", "--range", "split_min=6.5:7", "--budget", "4", "--seeds", "2"],
         ["--range", "no valid configuration", "growth.split_min=6.5:7", "split_mean"]),
        ([a, *base, "--predictive", "5"], ["--predictive: 5"]),
        ([a, *base, "--statistics", "contacts_mean,domains"], ["--statistics", "'domains'"]),
    ]
    for i, (args, fragments) in enumerate(cases):
        out = tmp_path / f"o{i}"
        code, stdout, err = run_cli(capsys, "calibrate", *args, "--out", out)
        assert_one_line_error(code, err, *fragments)
        assert not out.exists(), args
        assert "calibrate: budget" not in stdout  # refused before the plan is announced


# ---------------------------------------------------------------------------------------------
# recovery: the truth inside the 90 % interval

@pytest.mark.slow  # 40 s on 2 workers of a lightly loaded 2-core machine; ~170 s measured under heavy load
def test_truth_inside_the_90_percent_interval_in_8_of_10_colonies(tmp_path):
    """Ten colonies of 100 cells grown at drag 3, split_mean 4.6 (default model, seeds
    1000..1009, none a calibration seed), each calibrated on drag and split_mean with 40
    trials x 3 seeds in one folder (colonies of the same N share their trials through the
    store). A right 90 % interval holds the truth in 10 colonies 7 times or fewer with
    probability 0.07 (binomial), so fewer than 8 hits is the sign of overconfident
    intervals this guards against. The intervals must also say something: split_mean's
    spans less than half its range."""
    hits = {k: 0 for k in TRUTH}
    widths = []
    for k in range(10):
        path = tmp_path / f"real{k}.h5"
        _grow(path, 100, 1000 + k)
        res = calibrate([path], "drag,split_mean", tmp_path / "fit", budget=120, seeds=3, workers=3,
                        progress=False, ranges=RANGES, predictive=0, write=False)
        post = res.posterior
        for j, p in enumerate(res.parameters):
            hits[p.key] += bool(post.low[j] <= TRUTH[p.key] <= post.high[j])
        widths.append(post.width)
        print(k, res.reals[0][1], [(round(lo, 3), round(hi, 3)) for lo, hi in zip(post.low, post.high)])
    print("hits", hits)
    assert all(h >= 8 for h in hits.values()), hits
    assert np.median([w[1] for w in widths]) < 0.5
