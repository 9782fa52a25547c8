"""The claims table (sessile.study.claims): every claim holds on the synthetic study, flips
when its data say otherwise, equals a direct computation on tiny hand-made tables, and
missing data give NaN / False with a reason instead of an exception."""
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

import study_synthetic as syn
from sessile.study.claims import CLAIM_COLUMNS, evaluate_claims


@pytest.fixture(scope="module")
def base():
    return syn.synthetic_tables()


def _copy(tables):
    return {k: v.copy() for k, v in tables.items()}


def _claim(claims: pd.DataFrame, start: str) -> pd.Series:
    hit = claims[claims["claim"].str.startswith(start)]
    assert len(hit) == 1, (start, list(claims["claim"]))
    return hit.iloc[0]


def test_every_claim_holds_on_the_synthetic_study(base):
    claims = evaluate_claims(base, syn.settings())
    assert tuple(claims.columns) == CLAIM_COLUMNS
    assert len(claims) == 14                     # 12 claims + one KS row per real colony
    assert claims["holds"].all(), claims.loc[~claims["holds"], ["claim", "detail"]].to_string()
    assert claims["holds"].dtype == bool
    assert np.isfinite(claims["value"]).all()


def _where(t, name, **eq):
    table = t[name]
    mask = np.ones(len(table), dtype=bool)
    for col, val in eq.items():
        mask &= (table[col] == val).to_numpy()
    return mask


def _bulk(t):
    t["frames"]["bulk_S_r"] += 0.1


def _edge(t):
    t["frames"]["edge_S_r"] = 0.7


def _parallel(t):
    t["frames"]["parallel_fraction"] = 0.45


def _nmi_linear(t):
    p = t["partitions"]
    p.loc[(p["mapping"] == "linear") & (p["ct"] <= 0.2), "nmi_mean"] = 0.7


def _nmi_heaviside(t):
    p = t["partitions"]
    p.loc[p.index[(p["mapping"] == "heaviside") & (p["analysis"] == "sweep") & (p["generation"] == 9)][0],
          "nmi_mean"] = 0.9


def _silhouette(mapping):
    def mutate(t):
        p = t["partitions"]
        p.loc[(p["mapping"] == mapping) & (p["ct"] == 0.56), "silhouette_mean"] = 2.0
    return mutate


def _c2(t):
    f = t["frames"]
    f["C2_zero_crossing"] = 10.0 - 0.5 * f["generation"]


def _pearson(t):
    p = t["partitions"]
    sel = (p["analysis"] == "series") & (p["mapping"] == "linear")
    p.loc[sel, "r_sigma_mean"] = 20.0 - p.loc[sel, "generation"]


def _resample_rep(t):
    p = t["partitions"]
    p.loc[(p["mapping"] == "linear") & (p["ct"] == 0.96), "resample_p"] = 0.5


def _resample_all(t):
    p = t["partitions"]
    p.loc[p.index[(p["analysis"] == "sweep") & (p["mapping"] == "signum")][0], "resample_permuted_size_mean"] = 1e3


def _ks(label):
    def mutate(t):
        d = t["domain_sizes"]
        d.loc[(d["source"] == "real") & (d["colony"] == label), "size"] *= 5
    return mutate


def _exponential(t):
    d = t["domain_sizes"]
    sel = d["analysis"] == "series"
    d.loc[sel, "area"] = 3.0 + (np.arange(sel.sum()) % 2) * 5.0   # two values: not exponential


FLIPS = [
    ("bulk S_r", _bulk), ("edge S_r", _edge), ("contact angles", _parallel), ("NMI = 1 for linear", _nmi_linear),
    ("Heaviside", _nmi_heaviside), ("silhouette maximum at c_t = 0.96, linear", _silhouette("linear")),
    ("silhouette maximum at c_t = 0.96, signum", _silhouette("signum")), ("first zero crossing", _c2),
    ("r_sigma correlates", _pearson), ("domains larger than in resampled networks, linear", _resample_rep),
    ("domains larger than in resampled networks, all", _resample_all),
    ("simulated and real (k12_f88)", _ks("k12_f88")), ("simulated and real (k12_f89)", _ks("k12_f89")),
    ("domain areas", _exponential),
]


@pytest.mark.parametrize("start,mutate", FLIPS, ids=[f[0] for f in FLIPS])
def test_a_claim_flips_when_its_data_say_otherwise(base, start, mutate):
    t = _copy(base)
    mutate(t)
    claims = evaluate_claims(t, syn.settings())
    row = _claim(claims, start)
    assert not row["holds"], row.to_dict()
    assert np.isfinite(row["value"])
    others = claims[claims["claim"] != row["claim"]]
    # the mutation touches this claim's data only (the resample rows share partitions: the
    # "all settings" claim also sees the linear c_t = 0.96 change)
    assert others["holds"].sum() >= len(others) - 1


# --------------------------------------------------------------------------- hand-made tables
def _tiny():
    frames = pd.DataFrame({
        "source": ["sim"] * 6 + ["real"], "colony": [0, 0, 0, 1, 1, 1, "r1"], "frame": [0, 1, 2, 0, 1, 2, 0],
        "t": [2.5, 3, 3.5] * 2 + [math.nan], "generation": [5.0, 6.0, 7.0] * 2 + [7.5], "N": [64, 128, 256] * 2 + [10],
        "bulk_S_r": [0.5, 0.5, 0.62, 0.5, 0.5, 0.66, 0.1], "edge_S_r": [0.3, 0.3, 0.40, 0.3, 0.3, 0.50, 0.9],
        "parallel_fraction": [0.6, 0.7, 0.8, 0.55, 0.65, 0.75, 0.1],
        "C2_zero_crossing": [2.0, 3.0, 4.0, 2.2, 3.2, 4.4, 99.0],
    })
    key = dict(source="sim", t=math.nan, N=100)
    parts = []
    for colony, sil in ((0, [0.1, 0.3, 0.5, 0.4]), (1, [0.1, 0.3, 0.4, 0.45])):
        for ct, s in zip((0.8, 0.9, 0.96, 0.99), sil):
            parts.append({**key, "colony": colony, "frame": 4, "generation": 9.0, "analysis": "sweep",
                          "mapping": "linear", "ct": ct, "silhouette_mean": s, "nmi_mean": 0.9,
                          "resample_observed_size_mean": 5.0, "resample_permuted_size_mean": 2.0,
                          "resample_p": 0.01 if colony == 0 else 0.02})
        # the g = 7 sweep must be ignored by the g = 9 claims
        parts.append({**key, "colony": colony, "frame": 2, "generation": 7.0, "analysis": "sweep", "mapping": "linear",
                      "ct": 0.9, "silhouette_mean": 9.0, "nmi_mean": 0.9, "resample_observed_size_mean": 5.0,
                      "resample_permuted_size_mean": 2.0, "resample_p": 0.03})
        for g, r in zip((5.0, 6.0, 7.0), ((1.0, 1.5, 1.7) if colony == 0 else (1.2, 1.4, 2.1))):
            parts.append({**key, "colony": colony, "frame": int(g) - 5, "generation": g, "analysis": "series",
                          "mapping": "linear", "ct": 0.95, "r_sigma_mean": r})
    parts = pd.DataFrame(parts)

    def ds(source, colony, frame, n, generation, analysis, sizes, areas=None):
        return pd.DataFrame({"source": source, "colony": colony, "frame": frame, "t": math.nan,
                             "generation": generation, "N": n, "analysis": analysis, "mapping": "linear", "ct": 0.96,
                             "domain": range(len(sizes)), "size": sizes,
                             "area": areas if areas is not None else np.array(sizes) * 2.9, "radius": 1.0})
    domain_sizes = pd.concat([
        ds("real", "r1", 0, 10, 2.3, "match", [1, 2, 3, 4]),
        ds("sim", 0, 3, 9, 2.2, "match", [1, 1, 2, 5]),
        ds("sim", 0, 4, 20, 3.3, "match", [10, 10]),               # farther from N = 10: ignored
        ds("sim", 1, 3, 12, 2.6, "match", [3, 3, 6]),
        ds("sim", 0, 2, 256, 7.0, "series", [1] * 5, [2.6, 3.0, 4.1, 6.5, 12.0]),
        ds("sim", 1, 2, 256, 7.0, "series", [1] * 3, [2.8, 5.0, 9.0]),
        ds("sim", 0, 1, 128, 6.0, "series", [1] * 2, [100.0, 200.0]),   # not the last generation: ignored
    ], ignore_index=True)
    return {"frames": frames, "partitions": parts, "domain_sizes": domain_sizes}


TINY_SETTINGS = {"nmi_generation": 9, "representative_ct": 0.96, "real": ["r1"]}


def test_values_equal_a_direct_computation_on_tiny_tables():
    claims = evaluate_claims(_tiny(), TINY_SETTINGS)
    bulk = _claim(claims, "bulk S_r")
    assert bulk["value"] == pytest.approx(0.64)
    assert bulk["holds"]                             # |0.64 - 2/pi| = 0.003 <= max(2 SE = 0.04, 0.03)
    assert "tolerance = 0.04" in bulk["detail"]
    edge = _claim(claims, "edge S_r")
    assert edge["value"] == pytest.approx(0.45)
    assert edge["holds"]                             # 0.45 + 2 * 0.05 < 2/pi
    par = _claim(claims, "contact angles")
    assert par["value"] == pytest.approx(np.mean([0.7, 0.65]))
    series = np.array([2.1, 3.1, 4.2])
    fit = stats.linregress([5, 6, 7], series)
    c2 = _claim(claims, "first zero crossing")
    assert c2["value"] == pytest.approx(fit.slope)
    assert f"r^2 = {fit.rvalue ** 2:.3g}" in c2["detail"]
    assert c2["holds"] == (fit.pvalue < 0.05)
    r = np.corrcoef(series, [1.1, 1.45, 1.9])[0, 1]
    pr = _claim(claims, "r_sigma correlates")
    assert pr["value"] == pytest.approx(r)
    assert "c_t = 0.95" in pr["detail"]              # the series c_t nearest 0.96
    sil = _claim(claims, "silhouette maximum at c_t = 0.96, linear")
    assert sil["value"] == 0.96                      # mean over colonies (0.3, 0.45, 0.425), the g = 7 row ignored
    assert sil["holds"]
    assert np.isnan(_claim(claims, "silhouette maximum at c_t = 0.96, signum")["value"])
    res = _claim(claims, "domains larger than in resampled networks, linear")
    assert res["value"] == pytest.approx(0.02)       # max p over the frames at c_t 0.96 (the g = 7 rows are at 0.9)
    assert res["holds"]
    ks = _claim(claims, "simulated and real (r1)")
    expect = stats.ks_2samp([1, 1, 2, 5, 3, 3, 6], [1, 2, 3, 4])
    assert ks["value"] == pytest.approx(expect.pvalue)
    assert f"KS D = {expect.statistic:.3g}" in ks["detail"]
    areas = np.array([2.6, 3.0, 4.1, 6.5, 12.0, 2.8, 5.0, 9.0])
    expo = stats.kstest(areas, "expon", args=(areas.min(), areas.mean() - areas.min()))
    ex = _claim(claims, "domain areas")
    assert ex["value"] == pytest.approx(expo.pvalue)
    assert ex["holds"] == (expo.pvalue > 0.05)


def test_silhouette_within_one_sweep_step():
    t = _tiny()
    p = t["partitions"]
    at9 = p["generation"] == 9
    p.loc[at9 & (p["ct"] == 0.99), "silhouette_mean"] = 1.0      # argmax at 0.99, one step from 0.96
    row = _claim(evaluate_claims(t, TINY_SETTINGS), "silhouette maximum at c_t = 0.96, linear")
    assert row["value"] == 0.99 and row["holds"]
    p.loc[at9 & (p["ct"] == 0.8), "silhouette_mean"] = 2.0       # argmax at 0.8, two steps from 0.96
    row = _claim(evaluate_claims(t, TINY_SETTINGS), "silhouette maximum at c_t = 0.96, linear")
    assert row["value"] == 0.8 and not row["holds"]
    # the claim is about the thesis's 0.96, whatever the representative c_t
    row = _claim(evaluate_claims(t, {**TINY_SETTINGS, "representative_ct": 0.8}), "silhouette maximum at c_t = 0.96, l")
    assert not row["holds"]


@pytest.mark.parametrize("drop", ["frames", "partitions", "domain_sizes", "all"])
def test_missing_tables_give_nan_and_a_reason(base, drop):
    t = {} if drop == "all" else {k: v for k, v in base.items() if k != drop}
    claims = evaluate_claims(t, syn.settings())
    assert len(claims) == 14
    missing = claims[claims["detail"].str.startswith("no data")]
    assert len(missing) > 0
    assert missing["value"].isna().all() and not missing["holds"].any()
    assert (claims["expected"].str.len() > 0).all()


def test_missing_columns_and_nan_values_do_not_raise(base):
    t = _copy(base)
    t["frames"] = t["frames"].drop(columns=["parallel_fraction"])
    t["frames"]["bulk_S_r"] = np.nan
    t["partitions"] = t["partitions"].drop(columns=["resample_p"])
    claims = evaluate_claims(t, syn.settings())
    for start in ("bulk S_r", "contact angles", "domains larger than in resampled networks, all"):
        row = _claim(claims, start)
        assert np.isnan(row["value"]) and not row["holds"] and row["detail"].startswith("no data")


def test_mixed_colony_types_are_one_colony(base):
    """pandas can read 0 and "0" into one CSV column (mixed types across chunks)."""
    t = _copy(base)
    f = t["frames"]
    f["colony"] = [int(c) if (c == "0" and k % 2) else c for k, c in enumerate(f["colony"].astype(str))]
    row = _claim(evaluate_claims(t, syn.settings()), "bulk S_r")
    assert row["detail"].startswith("n = 2 colonies")
