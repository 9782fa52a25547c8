"""The claims table of a study: each checkable result of thesis chapter 5, our number beside
the thesis's statement, and whether it holds.

:func:`evaluate_claims` reads the tidy tables of :mod:`sessile.study.tables` and returns one
row per claim with columns ``claim, value, expected, holds, detail``. ``holds`` is always
computed from the data by the rule stated in ``expected``; a claim whose data are missing
gets ``value = NaN``, ``holds = False`` and the reason in ``detail`` (never an exception).

Conventions (docs/analysis.md, "The study's figures and claims"):

- "Ensemble mean" is the mean over simulated colonies of each colony's value; its standard
  error is SE = std(ddof=1) / sqrt(n) over the n colonies (0 for one colony).
- "At generation g" means, for each colony, its analysed frame whose generation is nearest
  to g (frames are analysed every half generation, so at most 0.25 off).
- Time series are averaged over the colonies at each generation (rounded to 1e-6) before a
  fit or a correlation (Figs 5.12, 5.14).
- c_t values are matched to the nearest value present in the table.

Lengths are in cell diameters d, areas in d^2, time in generations g = t alpha / ln 2.
"""
from __future__ import annotations

import logging
import math
from typing import Callable

import numpy as np
import pandas as pd
from scipy import stats

from ..analysis.measures.correlation import pearson_correlation

__all__ = ["CLAIM_COLUMNS", "THESIS_CT", "normalise_tables", "ISOTROPIC_S_R", "S_R_TOLERANCE", "PEARSON_THRESHOLD",
           "ALPHA", "REPORTED", "evaluate_claims", "temporal_born_lifetimes", "temporal_survival", "MissingData", "required_table", "simulated_rows", "at_nearest_generation", "nearest_ct"]

log = logging.getLogger(__name__)

#: Columns of the claims table.
CLAIM_COLUMNS = ("claim", "value", "expected", "holds", "detail")

#: S_r of isotropically oriented cells, <|cos|> = 2/pi (thesis Fig 5.4, eq 5.2).
ISOTROPIC_S_R = 2.0 / math.pi

#: Smallest tolerance on |<bulk S_r> - 2/pi|. The standard deviation of |u . r_hat| for
#: isotropic orientations is sqrt(1/2 - 4/pi^2) = 0.31, so a bulk of ~100 cells has a
#: sampling error of 0.03 on S_r even when the orientations are perfectly isotropic.
S_R_TOLERANCE = 0.03

#: Pearson r between r_sigma and the C2 zero crossing above which Fig 5.14's "strong
#: correlation (r ~ 0.7)" counts as reproduced.
PEARSON_THRESHOLD = 0.5

#: The thesis's best threshold (silhouette maximum, Fig 5.11; the c_t of Figs 5.14-5.16). Claim
#: names quote it; the data used are at the analysed c_t nearest ``settings["representative_ct"]``,
#: and ``detail`` gives that value.
THESIS_CT = 0.96

#: Significance level of the tests (C2 slope, resampling ANOVA, KS tests).
ALPHA = 0.05

#: NMI at or above which partitions count as identical (NMI = 1 up to rounding).
NMI_ONE = 0.99


# --------------------------------------------------------------------------- helpers
def _colony_text(value) -> str:
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)) and float(value).is_integer():
        return str(int(value))
    return str(value)


def normalise_tables(tables: dict | None) -> dict:
    """Shallow copies of the tables with the ``colony`` column as text ("0", "1", ...,
    "k12_f88"). A CSV read back by pandas can hold 0 and "0" in one column (mixed types
    across read chunks); as text every colony has one key."""
    out = {}
    for name, table in (tables or {}).items():
        if isinstance(table, pd.DataFrame) and "colony" in table.columns:
            table = table.copy()
            col = table["colony"]
            text = {v: _colony_text(v) for v in pd.unique(col)}
            table["colony"] = col.map(text).astype(object)
        out[name] = table
    return out


class MissingData(Exception):
    """The data a claim (or a figure of :mod:`sessile.study.figures`) needs are absent; the
    message says which. Claims and figures catch it and report the claim or figure as skipped."""


def required_table(tables: dict, name: str, columns=()) -> pd.DataFrame:
    """The tidy table ``tables[name]``; :class:`MissingData` when it is absent or empty, or
    lacks any of ``columns``."""
    table = tables.get(name) if tables else None
    if table is None or len(table) == 0:
        raise MissingData(f"table {name!r} is missing or empty")
    lacking = [c for c in columns if c not in table.columns]
    if lacking:
        raise MissingData(f"table {name!r} lacks column(s) {', '.join(lacking)}")
    return table


def simulated_rows(table: pd.DataFrame) -> pd.DataFrame:
    """The rows of simulated colonies (``source == "sim"``); all rows when there is no ``source``."""
    return table[table["source"] == "sim"] if "source" in table.columns else table


def at_nearest_generation(table: pd.DataFrame, generation: float) -> pd.DataFrame:
    """Per (source, colony), the rows of the analysed frame whose generation is nearest."""
    if table.empty:
        return table
    dist = (table["generation"].astype(float) - float(generation)).abs()
    keys = [k for k in ("source", "colony") if k in table.columns]
    best = dist.groupby([table[k] for k in keys]).transform("min")
    return table[np.isclose(dist, best, rtol=0, atol=1e-9)]


def nearest_ct(table: pd.DataFrame, ct: float) -> float:
    """The c_t value (dimensionless) of ``table["ct"]`` closest to ``ct``; :class:`MissingData`
    when the table has none."""
    values = np.unique(table["ct"].astype(float))
    if values.size == 0:
        raise MissingData("no c_t values")
    return float(values[np.argmin(np.abs(values - ct))])


def _at_ct(table: pd.DataFrame, ct: float) -> pd.DataFrame:
    return table[np.isclose(table["ct"].astype(float), ct, rtol=0, atol=1e-9)]


def _mean_se(values) -> tuple[float, float, int]:
    """Mean, standard error (ddof = 1; 0 for one value) and count of the finite values."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan, math.nan, 0
    se = float(np.std(v, ddof=1) / math.sqrt(v.size)) if v.size > 1 else 0.0
    return float(np.mean(v)), se, int(v.size)


def _colony_means(table: pd.DataFrame, column: str) -> pd.Series:
    """One value per colony: the mean of ``column`` over that colony's rows."""
    return table.groupby("colony")[column].mean()


def ensemble_series(table: pd.DataFrame, column: str) -> pd.Series:
    """Ensemble-averaged time series: mean of ``column`` over colonies at each generation
    (generation rounded to 1e-6), indexed by generation, NaN values left out."""
    t = table[["generation", column]].astype(float).dropna()
    return t.groupby(t["generation"].round(6))[column].mean().sort_index()


def _generation_text(table: pd.DataFrame) -> str:
    g = np.unique(table["generation"].astype(float).round(2))
    return "g = " + ", ".join(f"{x:g}" for x in g)


def _fmt(x: float, digits: int = 3) -> str:
    return "nan" if x is None or not np.isfinite(x) else f"{x:.{digits}g}"


def _row(claim: str, expected: str, value: float, holds: bool, detail: str) -> dict:
    value = float(value) if value is not None else math.nan
    return {"claim": claim, "value": value, "expected": expected,
            "holds": bool(holds) and np.isfinite(value), "detail": detail}


# --------------------------------------------------------------------------- claims
def _last_series_frames(tables) -> pd.DataFrame:
    frames = simulated_rows(required_table(tables, "frames", ("source", "colony", "generation")))
    if frames.empty:
        raise MissingData("no simulated frames")
    last = frames.groupby("colony")["generation"].transform("max")
    return frames[np.isclose(frames["generation"], last)]


def claim_bulk_s_r(tables, settings, meta) -> dict:
    """Fig 5.4: the bulk's S_r equals the isotropic 2/pi. Ensemble mean of frames.bulk_S_r at
    each colony's last analysed generation; holds if |mean - 2/pi| <= max(2 SE, 0.03)."""
    claim = "bulk S_r equals 2/pi (Fig 5.4)"
    expected = f"{ISOTROPIC_S_R:.3f} (2/pi), |mean - 2/pi| <= max(2 SE, {S_R_TOLERANCE})"
    meta.update(claim=claim, expected=expected)
    rows = _last_series_frames(tables)
    mean, se, n = _mean_se(_colony_means(rows, "bulk_S_r"))
    if n == 0:
        raise MissingData("bulk_S_r is NaN in every colony (no bulk cells)")
    tol = max(2 * se, S_R_TOLERANCE)
    detail = f"n = {n} colonies at {_generation_text(rows)}; SE = {_fmt(se)}; tolerance = {_fmt(tol)}"
    return _row(claim, expected, mean, abs(mean - ISOTROPIC_S_R) <= tol, detail)


def claim_edge_s_r(tables, settings, meta) -> dict:
    """Fig 5.4: edge cells orient perpendicular to the radius, S_r^edge < 2/pi. Ensemble mean
    of frames.edge_S_r at the last generation; holds if mean + 2 SE < 2/pi and the edge
    value lies below the bulk value."""
    claim = "edge S_r below 2/pi (Fig 5.4)"
    expected = f"< {ISOTROPIC_S_R:.3f} (2/pi) and < bulk S_r, by more than 2 SE"
    meta.update(claim=claim, expected=expected)
    rows = _last_series_frames(tables)
    mean, se, n = _mean_se(_colony_means(rows, "edge_S_r"))
    if n == 0:
        raise MissingData("edge_S_r is NaN in every colony")
    bulk, _, _ = _mean_se(_colony_means(rows, "bulk_S_r"))
    below_bulk = not np.isfinite(bulk) or mean + 2 * se < bulk
    detail = f"n = {n} colonies at {_generation_text(rows)}; SE = {_fmt(se)}; bulk S_r = {_fmt(bulk)}"
    return _row(claim, expected, mean, mean + 2 * se < ISOTROPIC_S_R and below_bulk, detail)


def claim_parallel_contacts(tables, settings, meta) -> dict:
    """Fig 5.5: the contact-angle distribution is skewed towards parallel. frames.parallel_fraction
    (fraction of bulk contacts with c > 1/sqrt 2; 0.5 for isotropic orientations), averaged over
    each colony's analysed frames, then over colonies; holds if mean - 2 SE > 0.5."""
    claim = "contact angles skewed towards parallel (Fig 5.5)"
    expected = "> 0.5 (isotropic), fraction of bulk contacts with c > 1/sqrt(2), by more than 2 SE"
    meta.update(claim=claim, expected=expected)
    frames = simulated_rows(required_table(tables, "frames", ("source", "colony", "parallel_fraction")))
    mean, se, n = _mean_se(_colony_means(frames, "parallel_fraction"))
    if n == 0:
        raise MissingData("parallel_fraction is NaN in every frame")
    detail = f"n = {n} colonies, {len(frames)} frames; SE = {_fmt(se)}"
    return _row(claim, expected, mean, mean - 2 * se > 0.5, detail)


def _sweep(tables, settings, generation=None) -> pd.DataFrame:
    parts = simulated_rows(required_table(tables, "partitions", ("source", "colony", "generation", "analysis", "mapping", "ct")))
    sweep = parts[parts["analysis"] == "sweep"]
    if sweep.empty:
        raise MissingData("no 'sweep' rows in partitions")
    if generation is None:
        return sweep
    return at_nearest_generation(sweep, generation)


def claim_nmi_linear_low_ct(tables, settings, meta) -> dict:
    """Fig 5.8: at c_t <= 0.2 the linear mapping puts every connected cell into one community
    in every repeat, NMI = 1. Mean of partitions.nmi_mean (linear, sweep, NMI generation,
    c_t <= 0.2) over colonies and c_t; holds if it is >= 0.99."""
    claim = "NMI = 1 for linear at c_t <= 0.2 (Fig 5.8)"
    expected = f"1 (>= {NMI_ONE})"
    meta.update(claim=claim, expected=expected)
    g = settings.get("nmi_generation", 9)
    rows = _sweep(tables, settings, g)
    rows = rows[(rows["mapping"] == "linear") & (rows["ct"].astype(float) <= 0.2 + 1e-9)]
    if "nmi_mean" not in rows.columns:
        raise MissingData("partitions lacks nmi_mean")
    values = rows["nmi_mean"].astype(float).dropna()
    if values.empty:
        raise MissingData(f"no linear sweep rows with c_t <= 0.2 and an NMI at generation {g}")
    cts = ", ".join(f"{c:g}" for c in sorted(rows["ct"].unique()))
    detail = f"{values.size} (colony, c_t) rows at {_generation_text(rows)}, c_t = {cts}; min = {_fmt(values.min(), 4)}"
    return _row(claim, expected, values.mean(), values.mean() >= NMI_ONE, detail)


def claim_heaviside_deterministic(tables, settings, meta) -> dict:
    """Fig 5.8: Heaviside detection is deterministic (connected components), NMI = 1 at every
    c_t. Smallest partitions.nmi_mean of heaviside (sweep, NMI generation); holds if >= 0.99."""
    claim = "Heaviside partitions are deterministic, NMI = 1 at every c_t (Fig 5.8)"
    expected = f"1 (min over c_t >= {NMI_ONE})"
    meta.update(claim=claim, expected=expected)
    g = settings.get("nmi_generation", 9)
    rows = _sweep(tables, settings, g)
    rows = rows[rows["mapping"] == "heaviside"]
    if "nmi_mean" not in rows.columns:
        raise MissingData("partitions lacks nmi_mean")
    values = rows["nmi_mean"].astype(float).dropna()
    if values.empty:
        raise MissingData(f"no heaviside sweep rows with an NMI at generation {g} (one repeat gives NaN)")
    detail = f"{values.size} (colony, c_t) rows at {_generation_text(rows)}"
    return _row(claim, expected, values.min(), values.min() >= NMI_ONE, detail)


def _silhouette_claim(mapping: str) -> Callable:
    def claim_silhouette(tables, settings, meta) -> dict:
        target = THESIS_CT
        claim = f"silhouette maximum at c_t = 0.96, {mapping} (Fig 5.11)"
        expected = f"{target:g} (within one sweep step)"
        meta.update(claim=claim, expected=expected)
        g = settings.get("nmi_generation", 9)
        rows = _sweep(tables, settings, g)
        rows = rows[rows["mapping"] == mapping]
        if "silhouette_mean" not in rows.columns:
            raise MissingData("partitions lacks silhouette_mean")
        curve = rows.groupby("ct")["silhouette_mean"].mean().dropna().sort_index()
        if curve.empty:
            raise MissingData(f"no {mapping} sweep rows at generation {g}")
        grid = curve.index.to_numpy(dtype=float)
        best = float(grid[int(np.argmax(curve.to_numpy()))])
        near = int(np.argmin(np.abs(grid - target)))
        steps = abs(int(np.searchsorted(grid, best)) - near)
        n_col = rows["colony"].nunique()
        detail = (f"ensemble mean of silhouette over {n_col} colonies at {_generation_text(rows)}; "
                  f"C_max = {_fmt(curve.max())}; {steps} grid step(s) from {grid[near]:g} "
                  f"(sweep {grid[0]:g}..{grid[-1]:g}, {grid.size} values)")
        return _row(claim, expected, best, steps <= 1, detail)

    claim_silhouette.__doc__ = (f"Fig 5.11: the silhouette index of {mapping} peaks at c_t = 0.96. Argmax over c_t "
                                "of the ensemble-mean silhouette_mean (sweep, generation 9); holds if it lies "
                                "within one grid step of the sweep value nearest 0.96.")
    return claim_silhouette


def _c2_series(tables) -> pd.Series:
    frames = simulated_rows(required_table(tables, "frames", ("source", "colony", "generation", "C2_zero_crossing")))
    series = ensemble_series(frames, "C2_zero_crossing")
    if series.size < 3:
        raise MissingData(f"C2 zero crossing known at {series.size} generation(s), 3 needed")
    return series


def claim_c2_growth(tables, settings, meta) -> dict:
    """Fig 5.12: the first zero crossing of C2 grows in time. Least-squares line through the
    ensemble-mean frames.C2_zero_crossing [d] against generation; value = slope [d per
    generation]; holds if slope > 0 and its p < 0.05 (scipy.stats.linregress)."""
    claim = "first zero crossing of C2 grows in time (Fig 5.12), slope [d/generation]"
    expected = f"> 0, p < {ALPHA}"
    meta.update(claim=claim, expected=expected)
    series = _c2_series(tables)
    fit = stats.linregress(series.index.to_numpy(float), series.to_numpy(float))
    detail = (f"r^2 = {_fmt(fit.rvalue ** 2)}, p = {_fmt(fit.pvalue)}, n = {series.size} generations "
              f"({series.index.min():g}..{series.index.max():g}); intercept = {_fmt(fit.intercept)} d")
    return _row(claim, expected, fit.slope, fit.slope > 0 and fit.pvalue < ALPHA, detail)


def claim_pearson_r_sigma_c2(tables, settings, meta) -> dict:
    """Fig 5.14: Pearson r between the ensemble-averaged time series of r_sigma (linear, series
    analysis, the series c_t nearest the representative 0.96) and of the C2 zero crossing;
    thesis r ~ 0.7; holds if r >= 0.5."""
    claim = "r_sigma correlates with the C2 zero crossing, linear (Fig 5.14), Pearson r"
    expected = f">= {PEARSON_THRESHOLD} (thesis: about 0.7)"
    meta.update(claim=claim, expected=expected)
    c2 = _c2_series(tables)
    parts = simulated_rows(required_table(tables, "partitions", ("source", "analysis", "mapping", "ct", "generation", "r_sigma_mean")))
    rows = parts[(parts["analysis"] == "series") & (parts["mapping"] == "linear")]
    if rows.empty:
        raise MissingData("no linear 'series' rows in partitions")
    ct = nearest_ct(rows, float(settings.get("representative_ct", 0.96)))
    r_sigma = ensemble_series(_at_ct(rows, ct), "r_sigma_mean")
    both = pd.concat([c2.rename("c2"), r_sigma.rename("r_sigma")], axis=1, join="inner")
    res = pearson_correlation(both["c2"].to_numpy(), both["r_sigma"].to_numpy())
    if not np.isfinite(res.r):
        raise MissingData(f"Pearson r undefined ({res.n} common generations, or a constant series)")
    detail = f"c_t = {ct:g}, n = {res.n} generations, p = {_fmt(res.pvalue)}"
    return _row(claim, expected, res.r, res.r >= PEARSON_THRESHOLD, detail)


_RESAMPLE = ("resample_observed_size_mean", "resample_permuted_size_mean", "resample_p")


def _resampled(tables, settings) -> pd.DataFrame:
    rows = _sweep(tables, settings)
    if not all(c in rows.columns for c in _RESAMPLE):
        raise MissingData("partitions has no resample columns (run with resamples > 0)")
    rows = rows.dropna(subset=list(_RESAMPLE))
    if rows.empty:
        raise MissingData("no sweep rows with a resampled-network test")
    return rows


def _significant(rows: pd.DataFrame) -> np.ndarray:
    return ((rows["resample_observed_size_mean"] > rows["resample_permuted_size_mean"])
            & (rows["resample_p"] < ALPHA)).to_numpy()


def claim_resampling_representative(tables, settings, meta) -> dict:
    """§5.6: domains are larger than in resampled networks (same topology, permuted contact
    angles), linear at the representative c_t. value = largest one-way ANOVA p over the
    analysed frames; holds if every frame has observed > permuted mean size and p < 0.05."""
    target = float(settings.get("representative_ct", 0.96))
    claim = f"domains larger than in resampled networks, linear c_t = 0.96 (§5.6), max ANOVA p"
    expected = f"< {ALPHA} with observed > permuted size in every frame (thesis: p << 1)"
    meta.update(claim=claim, expected=expected)
    rows = _resampled(tables, settings)
    rows = rows[rows["mapping"] == "linear"]
    if rows.empty:
        raise MissingData("no linear sweep rows with a resampled-network test")
    ct = nearest_ct(rows, target)
    rows = _at_ct(rows, ct)
    ok = _significant(rows)
    detail = (f"c_t = {ct:g}; {int(ok.sum())}/{ok.size} frames significant at {_generation_text(rows)}; "
              f"mean size observed {_fmt(rows['resample_observed_size_mean'].mean())} vs permuted "
              f"{_fmt(rows['resample_permuted_size_mean'].mean())} cells")
    return _row(claim, expected, rows["resample_p"].max(), bool(ok.all()), detail)


def claim_resampling_all(tables, settings, meta) -> dict:
    """§5.6: "significantly larger (p << 1) for all times, methods and thresholds". value =
    fraction of (frame, mapping, c_t) sweep settings with observed > permuted and p < 0.05;
    holds if the fraction is 1."""
    claim = "domains larger than in resampled networks, all mappings and c_t (§5.6), fraction significant"
    expected = f"1 (p < {ALPHA} and observed > permuted everywhere)"
    meta.update(claim=claim, expected=expected)
    rows = _resampled(tables, settings)
    ok = _significant(rows)
    worst = rows.loc[rows["resample_p"].idxmax()]
    fails = rows[~ok].groupby("mapping")["ct"].apply(lambda s: ",".join(f"{c:g}" for c in sorted(set(s))))
    detail = (f"{int(ok.sum())}/{ok.size} settings; max p = {_fmt(worst['resample_p'])} "
              f"({worst['mapping']}, c_t = {float(worst['ct']):g})")
    if len(fails):
        detail += "; not significant: " + "; ".join(f"{m} c_t {c}" for m, c in fails.items())
    return _row(claim, expected, ok.mean(), bool(ok.all()), detail)


def matched_domain_sizes(tables, label: str, ct: float) -> tuple[np.ndarray, np.ndarray, pd.DataFrame, pd.DataFrame]:
    """Domain sizes [cells] of real colony ``label`` and of the simulated frames matched to it
    ("match" analyses, linear, c_t nearest ``ct``): the frames of table ``matches`` for this
    label, or without that table, for each simulated colony its "match" frame whose N is
    closest to the real N. Returns (sim sizes pooled, real sizes, sim rows, real rows)."""
    ds = required_table(tables, "domain_sizes", ("source", "colony", "frame", "N", "analysis", "mapping", "ct", "size"))
    match = ds[(ds["analysis"] == "match") & (ds["mapping"] == "linear")]
    if match.empty:
        raise MissingData("no linear 'match' rows in domain_sizes")
    ct = nearest_ct(match, ct)
    match = _at_ct(match, ct)
    real = match[(match["source"] == "real") & (match["colony"].astype(str) == str(label))]
    if real.empty:
        raise MissingData(f"no domain sizes of real colony {label!r} at c_t = {ct:g}")
    n_real = float(real["N"].iloc[0])
    sim = match[match["source"] == "sim"]
    if sim.empty:
        raise MissingData("no simulated 'match' domain sizes")
    matches = tables.get("matches")
    if matches is not None and len(matches) and {"real", "colony", "frame"} <= set(matches.columns):
        mine = matches[matches["real"].astype(str) == str(label)]
        wanted = set(zip(mine["colony"].astype(str), mine["frame"].astype(int)))
        sim = sim[[(str(c), int(f)) in wanted for c, f in zip(sim["colony"], sim["frame"])]]
        if sim.empty:
            raise MissingData(f"no domain sizes of the simulated frames matched to {label!r} (table matches)")
    else:                                 # no matches table: each colony's match frame nearest in N
        dist = (sim["N"].astype(float) - n_real).abs()
        sim = sim[np.isclose(dist, dist.groupby(sim["colony"]).transform("min"))]
    return sim["size"].to_numpy(float), real["size"].to_numpy(float), sim, real


def _ks_claim(label: str) -> Callable:
    def claim_ks(tables, settings, meta) -> dict:
        target = float(settings.get("representative_ct", 0.96))
        claim = f"simulated and real ({label}) domain sizes agree, linear c_t = 0.96 (Figs 5.15, 5.16), KS p"
        expected = f"> {ALPHA} (thesis: reasonable agreement)"
        meta.update(claim=claim, expected=expected)
        sim, real, sim_rows, real_rows = matched_domain_sizes(tables, label, target)
        res = stats.ks_2samp(sim, real)
        n_sim = ", ".join(str(int(n)) for n in sorted(sim_rows["N"].unique()))
        detail = (f"c_t = {float(real_rows['ct'].iloc[0]):g}; KS D = {_fmt(res.statistic)}; "
                  f"{real.size} real domains (N = {int(real_rows['N'].iloc[0])}) vs {sim.size} simulated "
                  f"(N = {n_sim}, {sim_rows['colony'].nunique()} colonies)")
        return _row(claim, expected, res.pvalue, res.pvalue > ALPHA, detail)

    claim_ks.__doc__ = (f"Figs 5.15/5.16: domain sizes [cells] of real colony {label} and of the simulated "
                        "frames closest in N (pooled over colonies), linear at c_t 0.96: two-sample KS "
                        "(scipy.stats.ks_2samp); value = p; holds if p > 0.05.")
    return claim_ks


def domain_areas(tables, settings) -> tuple[np.ndarray, pd.DataFrame]:
    """Domain areas [d^2] for the exponential fit: simulated, linear, the c_t nearest the
    representative one, at each colony's last analysed generation (a "series" analysis, else
    a "match" one), pooled over colonies."""
    ds = simulated_rows(required_table(tables, "domain_sizes", ("source", "colony", "generation", "analysis", "mapping", "ct", "area")))
    ds = ds[ds["mapping"] == "linear"]
    for analysis in ("series", "match"):
        rows = ds[ds["analysis"] == analysis]
        if rows.empty:
            continue
        rows = _at_ct(rows, nearest_ct(rows, float(settings.get("representative_ct", 0.96))))
        last = rows.groupby("colony")["generation"].transform("max")
        rows = rows[np.isclose(rows["generation"], last)]
        areas = rows["area"].to_numpy(float)
        areas = areas[np.isfinite(areas)]
        if areas.size >= 2:
            return areas, rows
    raise MissingData("fewer than two linear simulated domain areas")


def claim_exponential_areas(tables, settings, meta) -> dict:
    """You et al. 2018: domain areas are exponentially distributed. Shifted exponential fitted
    by maximum likelihood (loc = smallest area, since no domain is smaller than one cell;
    scale = mean - loc, [d^2]); one-sample KS against the fit (scipy.stats.kstest); value = p;
    holds if p > 0.05. The p ignores that the parameters were fitted (Lilliefors), so it is
    lenient."""
    claim = f"domain areas are exponentially distributed, linear c_t = 0.96 (You et al. 2018), KS p"
    expected = f"> {ALPHA}"
    meta.update(claim=claim, expected=expected)
    areas, rows = domain_areas(tables, settings)
    loc = float(areas.min())
    scale = float(areas.mean() - loc)
    if not scale > 0:
        raise MissingData("all domain areas are equal")
    res = stats.kstest(areas, "expon", args=(loc, scale))
    detail = (f"{rows['analysis'].iloc[0]} analysis, c_t = {float(rows['ct'].iloc[0]):g}, {areas.size} domains of "
              f"{rows['colony'].nunique()} colonies at {_generation_text(rows)}; loc = {_fmt(loc)} d^2, "
              f"scale = {_fmt(scale)} d^2; KS D = {_fmt(res.statistic)}")
    return _row(claim, expected, res.pvalue, res.pvalue > ALPHA, detail)


def temporal_born_lifetimes(tables: dict) -> pd.DataFrame:
    """The rows of ``temporal_lifetimes`` of the domains born inside the analysed window (not
    left-censored: the birth of a domain present in the first frame is unknown), with
    ``birth_generation``, the generation of the first appearance rounded to the
    half-generation grid, and ``observed`` (False where the domain outlived the window, so
    its lifetime is a lower bound). :class:`MissingData` if no domain was born inside."""
    from ..analysis.temporal_events import censoring_flags

    life = required_table(tables, "temporal_lifetimes", ("lifetime", "generation_first", "left_censored",
                                                         "right_censored"))
    left, right = censoring_flags(life)
    born = life[~left].copy()
    if born.empty:
        raise MissingData("no temporal domain was born inside the analysed window")
    born["birth_generation"] = np.round(born["generation_first"].astype(float) * 2.0) / 2.0
    born["observed"] = ~right[~left]
    return born


def temporal_survival(tables: dict) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(born, survival): :func:`temporal_born_lifetimes` and its Kaplan-Meier lifetime
    distribution [generations] per ``birth_generation``
    (:func:`sessile.analysis.temporal_events.lifetime_survival`)."""
    from ..analysis.temporal_events import lifetime_survival

    born = temporal_born_lifetimes(tables)
    return born, lifetime_survival(born, by="birth_generation")


def temporal_median_lifetimes(survival: pd.DataFrame) -> pd.Series:
    """Kaplan-Meier median lifetime [generations] per birth generation (NaN where more than
    half the domains of a generation outlived the window)."""
    from ..analysis.temporal_events import median_lifetime

    return survival.groupby("birth_generation").apply(median_lifetime, include_groups=False).astype(float)


#: How the ``expected`` column of a reported row begins: the temporal rows measure something
#: the thesis does not state, with no parameter fitted to them; ``holds`` says whether the
#: statement in the claim is true of the data, by the rule that follows.
REPORTED = "reported, not tuned:"


def _temporal_text(settings) -> str:
    t = settings.get("temporal") or {}
    return f"{t.get('mapping', 'linear')} c_t = {float(t.get('ct', 0.96)):g}"


def claim_lifetime_grows(tables, settings, meta) -> dict:
    """Reported: the Spearman rho between the birth generation and the Kaplan-Meier median
    lifetime [generations] of the domains born at it, over the birth generations (every
    colony's domains born inside the window pooled); holds if rho > 0. Domains still alive
    at the last frame enter the estimate as lower bounds (right-censored), so late-born
    domains are not cut short by the window's end; a generation whose median is not
    estimable (more than half outlived the window) is listed and left out of rho."""
    claim = f"[reported] median domain lifetime grows with generation (temporal, {_temporal_text(settings)}), Spearman rho"
    expected = f"{REPORTED} rho > 0 (Kaplan-Meier median per birth generation)"
    meta.update(claim=claim, expected=expected)
    born, survival = temporal_survival(tables)
    medians = temporal_median_lifetimes(survival)
    finite = medians[np.isfinite(medians.to_numpy())]
    if len(finite) < 2:
        raise MissingData("the Kaplan-Meier median lifetime is estimable at fewer than two birth generations")
    rho = stats.spearmanr(finite.index.to_numpy(float), finite.to_numpy(float)).statistic
    follow = born.groupby("birth_generation")["lifetime"].max()
    per_gen = ", ".join(f"g {g:g}: {_fmt(m)}" if np.isfinite(m) else f"g {g:g}: > {_fmt(follow[g])}"
                        for g, m in medians.items())
    detail = (f"{len(born)} domains born inside the window ({int((~born['observed']).sum())} outlived it, "
              f"right-censored), {born['colony'].nunique()} colonies; Kaplan-Meier median lifetime by birth "
              f"generation: {per_gen}")
    return _row(claim, expected, rho, rho > 0, detail)


def claim_persistence_grows(tables, settings, meta) -> dict:
    """Reported: the Spearman rho between omega and the ensemble-mean persistence of the omega
    sweep; holds if rho > 0 (a stronger coupling keeps more cells in their domain)."""
    claim = f"[reported] persistence grows with omega (temporal, {_temporal_text(settings)}), Spearman rho"
    expected = f"{REPORTED} rho > 0"
    meta.update(claim=claim, expected=expected)
    sweep = required_table(tables, "temporal_sweep", ("colony", "omega", "persistence", "recommended"))
    ens = sweep.groupby("omega")["persistence"].mean()
    if len(ens) < 2:
        raise MissingData("the omega sweep has one omega")
    rho = stats.spearmanr(ens.index.to_numpy(float), ens.to_numpy(float)).statistic
    chosen = sweep.loc[sweep["recommended"].astype(str).str.lower().eq("true"), "omega"].astype(float)
    detail = (f"{sweep['colony'].nunique()} colonies; mean persistence " +
              ", ".join(f"ω {w:g}: {_fmt(v)}" for w, v in ens.items()) +
              f"; recommended ω per colony: {', '.join(f'{w:g}' for w in chosen) or 'none'}")
    return _row(claim, expected, rho, rho > 0, detail)


def _claims(settings) -> list[tuple[str, Callable]]:
    real = list(settings.get("real") or [])
    out = [
        ("bulk S_r equals 2/pi (Fig 5.4)", claim_bulk_s_r),
        ("edge S_r below 2/pi (Fig 5.4)", claim_edge_s_r),
        ("contact angles skewed towards parallel (Fig 5.5)", claim_parallel_contacts),
        ("NMI = 1 for linear at c_t <= 0.2 (Fig 5.8)", claim_nmi_linear_low_ct),
        ("Heaviside partitions are deterministic, NMI = 1 at every c_t (Fig 5.8)", claim_heaviside_deterministic),
    ]
    for mapping in ("linear", "signum"):
        out.append((f"silhouette maximum at c_t = 0.96, {mapping} (Fig 5.11)", _silhouette_claim(mapping)))
    out += [
        ("first zero crossing of C2 grows in time (Fig 5.12), slope [d/generation]", claim_c2_growth),
        ("r_sigma correlates with the C2 zero crossing, linear (Fig 5.14), Pearson r", claim_pearson_r_sigma_c2),
        (f"domains larger than in resampled networks, linear c_t = 0.96 (§5.6), max ANOVA p",
         claim_resampling_representative),
        ("domains larger than in resampled networks, all mappings and c_t (§5.6), fraction significant",
         claim_resampling_all),
    ]
    for label in real:
        out.append((f"simulated and real ({label}) domain sizes agree, linear c_t = 0.96 (Figs 5.15, 5.16), "
                    "KS p", _ks_claim(label)))
    out.append((f"domain areas are exponentially distributed, linear c_t = 0.96 (You et al. 2018), KS p",
                claim_exponential_areas))
    if settings.get("temporal"):
        out += [("[reported] median domain lifetime grows with generation (temporal)", claim_lifetime_grows),
                ("[reported] persistence grows with omega (temporal)", claim_persistence_grows)]
    return out


def evaluate_claims(tables: dict[str, pd.DataFrame], settings: dict) -> pd.DataFrame:
    """The claims table: one row per checkable result of thesis chapter 5.

    Parameters
    ----------
    tables : {name: DataFrame} as in :mod:`sessile.study.tables` (missing tables allowed).
    settings : the study's settings: ``nmi_generation`` (9; also the generation of the
        silhouette claim, as in Figs 5.10 and 5.11), ``representative_ct`` (0.96), ``real``
        (labels of the real colonies; one KS row each), ``temporal`` (only with a
        ``[temporal]`` section: the reported rows, whose ``expected`` begins with
        :data:`REPORTED`); other keys are ignored.

    Returns
    -------
    DataFrame with columns :data:`CLAIM_COLUMNS`. ``holds`` is computed from the data by the
    rule in ``expected``; a claim without data gets value NaN, holds False and the reason in
    ``detail``.
    """
    settings = dict(settings or {})
    tables = normalise_tables(tables)
    rows = []
    for name, fn in _claims(settings):
        meta = {"claim": name, "expected": ""}
        try:
            rows.append(fn(tables, settings, meta))
        except MissingData as exc:
            rows.append(_row(meta["claim"], meta["expected"], math.nan, False, f"no data: {exc}"))
        except Exception as exc:  # a claim must never stop the report
            log.warning("claim %r failed: %s", name, exc, exc_info=True)
            rows.append(_row(meta["claim"], meta["expected"], math.nan, False,
                             f"error: {type(exc).__name__}: {exc}"))
    return pd.DataFrame(rows, columns=list(CLAIM_COLUMNS))
