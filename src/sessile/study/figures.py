"""The figures of thesis chapter 5 (Figs 5.1-5.16), drawn from a study's tidy tables.

:func:`draw_figures` writes ``out_dir/figures/fig5_NN_<name>.png`` (and ``.pdf``) for every
figure in :data:`FIGURES`. Every figure is drawn from the tables of
:mod:`sessile.study.tables` alone, except the colony drawings (5.1, 5.7, 5.15a), which read
the HDF5 files given in ``trajectories`` / ``real_colonies``, and the consensus matrices
(5.9). A figure whose data are missing is still written, with a "no data" note saying what
is missing; drawing never raises on missing or partial data.

Ensemble statistics (docs/analysis.md, "The study's figures and claims"): a curve or point
is the mean over the simulated colonies of each colony's value; bands and error bars are
the standard deviation across colonies (ddof = 0; zero for a single colony). Each colony
contributes its analysed frame nearest to the generation shown. Units: lengths in cell
diameters d, time in generations g = t alpha / ln 2 (always shown with N).

Figures are built without pyplot (matplotlib ``Figure`` objects, Agg canvas), so nothing
needs a screen and nothing accumulates in pyplot's global state.
"""
from __future__ import annotations

import logging
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from .claims import temporal_median_lifetimes, temporal_survival
from .claims import (
    ISOTROPIC_S_R, MissingData, at_nearest_generation, ensemble_series, matched_domain_sizes, nearest_ct,
    normalise_tables, required_table, simulated_rows,
)

__all__ = ["FIGURES", "TEMPORAL_FIGURES", "CAPTIONS", "PNG_DPI", "draw_figures", "figure_paths"]

log = logging.getLogger(__name__)

#: Resolution of the PNG files.
PNG_DPI = 120

#: c_t of the colony drawings of Fig 5.7 (the thesis's values; the nearest available are used).
DOMAIN_DRAWING_CT = (0.56, 0.86, 0.96)

#: At most this many generations are overlaid in one panel (Figs 5.3-5.5, 5.12).
MAX_CURVES = 7

_MAPPING_COLOURS = {"heaviside": "C0", "signum": "C1", "linear": "C2", "sigmoid": "C3"}

#: One caption per figure: the thesis's caption, paraphrased, and what is computed here.
CAPTIONS = {
    "temporal_omega_sweep": "Temporal domains ([temporal]): persistence (fraction of cells that keep their domain "
                            "between consecutive frames) and mean static normalised quality against the coupling "
                            "ω. Thin lines: colonies; thick: ensemble mean; dotted: the ω each colony's events "
                            "and lifetimes use (highest persistence within 1% of the quality at the smallest ω).",
    "temporal_lifetimes": "Temporal domains ([temporal]): Kaplan-Meier survival S(τ) = P(lifetime > τ) of the "
                          "domains born inside the analysed window, one curve per generation of birth "
                          "(crosses: domains still alive at the last frame, right-censored; dots: the median, "
                          "where S falls to 1/2). Reported, not tuned.",
    "fig5_01_colonies": "Fig 5.1. Growth of an unconstrained colony: simulated colony 0 at the sweep generations, "
                        "each cell drawn to scale and coloured by its orientation θ mod π.",
    "fig5_02_growth_synchrony": "Fig 5.2. Growth synchrony: relative difference (N − N_cont)/N_cont between the cell "
                                "count and a continuous exponential N_cont = A·2^g (A fitted per colony by least "
                                "squares on log N). Thin lines: colonies; line and band: ensemble mean ± std.",
    "fig5_03_packing_fraction": "Fig 5.3. Local packing fraction η(r) (eq 5.1, Voronoi cells of 10 points per cell, "
                                "shells 2 d wide about the centre of mass) at successive generations; ensemble "
                                "mean ± std across colonies.",
    "fig5_04_radial_order": "Fig 5.4. Radial nematic order S_r(r) = ⟨|u·r̂|⟩ (eq 5.2) at successive generations; "
                            "bulk cells orient randomly (S_r = 2/π, dashed), edge cells perpendicular to the radius "
                            "(S_r < 2/π). Ensemble mean ± std.",
    "fig5_05_contacts": "Fig 5.5. Time-resolved distribution of (a) the contact number N_c and (b) the contact angle "
                        "|u_i·u_j| of bulk cells, as box plots (median, quartiles, whiskers at 1.5 IQR within the "
                        "data range), pooled over the colonies from the histograms; outliers are not shown.",
    "fig5_06_radial_distribution": "Fig 5.6. Radial distribution function g(r) of the bulk (eq 4.9): (a) ensemble mean "
                                   "over the whole time range, (b) at one generation, mean ± std.",
    "fig5_07_domains": "Fig 5.7. Microdomains of colony 0 at two snapshots, linear mapping at c_t ≈ 0.56, 0.86, 0.96 "
                       "(best-quality repeat); adjacent domains have different colours. Low c_t gives large domains "
                       "of low order; domains shrink and order grows with c_t.",
    "fig5_08_nmi": "Fig 5.8. Normalised mutual information between partitions at the NMI generation, for each pair of "
                   "mappings (row: first mapping, column: second), over all pairs of repeats and colonies, "
                   "against c_t. Heaviside is deterministic (NMI = 1).",
    "fig5_09_consensus": "Fig 5.9. Consensus matrices (co-assignment fraction over the repeats, RCM order) of colony "
                         "snapshots for each mapping (rows) and sweep generation (columns) at the consensus c_t.",
    "fig5_10_nematic_order": "Fig 5.10. Domain nematic order S_σ (eq 4.11) against c_t at the NMI generation for each "
                             "mapping; ensemble mean, error bars: std across colonies.",
    "fig5_11_silhouette": "Fig 5.11. Silhouette index C (eq 4.18) against c_t at the NMI generation; the thesis finds "
                          "the maximum for linear and signum at c_t = 0.96. Ensemble mean ± std across colonies.",
    "fig5_12_c2": "Fig 5.12. (a) Polar pair correlation C2(r) (eq 4.19) at sequential generations, ensemble mean, with "
                  "the ensemble-mean first zero crossing (red dots). (b) The zero crossing against generation, "
                  "mean ± std, and its least-squares line (red).",
    "fig5_13_domain_size": "Fig 5.13. Mean domain number size N_σ = N/K and N-weighted enclosing radius r_σ (eq 4.20) "
                           "against generation for each mapping and series c_t; ensemble mean ± std.",
    "fig5_14_correlation": "Fig 5.14 (and A.2). Pearson r between the ensemble-averaged time series of the C2 zero "
                           "crossing, r_σ and N_σ of each mapping at the representative series c_t.",
    "fig5_15_size_distribution": "Fig 5.15. (a) The real colonies as imported, coloured by orientation; (b) probability "
                                 "density of domain sizes in the real colonies and in the simulated frames closest in "
                                 "N (pooled over colonies), linear mapping at c_t = 0.96.",
    "fig5_16_size_distributions_ct": "Fig 5.16. Domain-size distributions in simulation (dashed, frames closest in N, "
                                     "pooled) and experiment (solid) for several c_t, linear mapping; one panel per "
                                     "real colony.",
}


@dataclass
class _Context:
    tables: dict
    settings: dict
    trajectories: dict = field(default_factory=dict)
    real_colonies: dict = field(default_factory=dict)
    consensus: dict = field(default_factory=dict)

    def table(self, name: str, columns=()) -> pd.DataFrame:
        return required_table(self.tables, name, columns)

    @property
    def mappings(self) -> list[str]:
        return list(self.settings.get("mappings") or ["heaviside", "signum", "linear"])

    @property
    def representative_ct(self) -> float:
        return float(self.settings.get("representative_ct", 0.96))

    @property
    def nmi_generation(self) -> float:
        return float(self.settings.get("nmi_generation", 9))


# --------------------------------------------------------------------------- helpers
def _figure(w=5.0, h=3.6) -> Figure:
    return Figure(figsize=(w, h), layout="constrained")


def _no_data(ax, message: str) -> None:
    ax.text(0.5, 0.5, f"no data:\n{message}", ha="center", va="center", transform=ax.transAxes, fontsize=9,
            color="0.3", wrap=True)
    ax.set_xticks([])
    ax.set_yticks([])


def _no_data_figure(stem: str, message: str) -> Figure:
    fig = _figure()
    ax = fig.add_subplot()
    _no_data(ax, message)
    ax.set_title(stem.replace("_", " ", 1), fontsize=10)
    return fig


def _colour(mapping: str, k: int = 0) -> str:
    return _MAPPING_COLOURS.get(mapping, f"C{(k + 4) % 10}")


def _gcolours(n: int):
    import matplotlib

    cmap = matplotlib.colormaps["viridis"]
    return [cmap(x) for x in np.linspace(0.05, 0.9, max(n, 1))]


def _pick_generations(generations, k: int = MAX_CURVES) -> list[float]:
    """Up to ``k`` generations to overlay: the whole ones if any, evenly thinned."""
    g = np.unique(np.round(np.asarray(generations, dtype=float), 6))
    g = g[np.isfinite(g)]
    whole = g[np.isclose(g, np.round(g))]
    if whole.size >= 2:
        g = whole
    if g.size > k:
        g = g[np.unique(np.round(np.linspace(0, g.size - 1, k)).astype(int))]
    return [float(x) for x in g]


def _ensemble(rows: pd.DataFrame, by: str, column: str) -> pd.DataFrame:
    """Mean, std (ddof = 0) and count over colonies of ``column`` at each value of ``by``
    (rounded to 1e-6); each colony's own rows are averaged first."""
    t = rows[[by, "colony", column]].copy()
    t[by] = t[by].astype(float).round(6)
    t[column] = t[column].astype(float)
    per = t.groupby([by, "colony"])[column].mean().dropna()
    out = per.groupby(level=0).agg(["mean", lambda s: float(np.std(s, ddof=0)), "size"])
    out.columns = ["mean", "std", "n"]
    return out.sort_index()


def _band(ax, x, mean, std, **kw):
    line, = ax.plot(x, mean, **kw)
    ax.fill_between(x, np.asarray(mean) - np.asarray(std), np.asarray(mean) + np.asarray(std),
                    color=line.get_color(), alpha=0.2, lw=0)
    return line


def _profiles(ctx: _Context, quantity: str) -> pd.DataFrame:
    prof = simulated_rows(ctx.table("profiles", ("source", "colony", "generation", "N", "quantity", "r", "value")))
    prof = prof[prof["quantity"] == quantity]
    if prof.empty:
        raise MissingData(f"no {quantity!r} profiles")
    return prof


def _n_text(rows: pd.DataFrame) -> str:
    n = rows.groupby("colony")["N"].first().astype(float)
    return f"N ≈ {n.mean():.0f}" if n.size else "N = ?"


#: Radial shells with fewer cells than this in a colony are left out of Figs 5.3 and 5.4 (at the
#: colony edge a shell may hold one cell, whose S_r is 0 or 1).
MIN_SHELL_COUNT = 3


def _well_sampled(rows: pd.DataFrame) -> pd.DataFrame:
    """Shells with at least MIN_SHELL_COUNT cells, and only radii reached by at least half the
    colonies (beyond that the 'ensemble mean' is one colony's edge)."""
    if "count" in rows.columns:
        rows = rows[rows["count"].fillna(0) >= MIN_SHELL_COUNT]
    if rows.empty:
        return rows
    n_col = rows["colony"].nunique()
    per_r = rows.groupby(rows["r"].astype(float).round(6))["colony"].transform("nunique")
    return rows[per_r >= max(1, math.ceil(n_col / 2))]


def _profile_figure(ctx: _Context, quantity: str, ylabel: str, hline: float | None = None) -> Figure:
    prof = _profiles(ctx, quantity)
    gens = _pick_generations(prof["generation"])
    fig = _figure(5.4, 3.8)
    ax = fig.add_subplot()
    for g, colour in zip(gens, _gcolours(len(gens))):
        rows = at_nearest_generation(prof, g)
        ens = _ensemble(_well_sampled(rows), "r", "value")
        _band(ax, ens.index, ens["mean"], ens["std"], color=colour, marker=".", ms=3,
              label=f"g = {g:g} ({_n_text(rows)})")
    if hline is not None:
        ax.axhline(hline, color="0.4", lw=0.8, ls="--", label="2/π")
    ax.set_xlabel("distance from the centre of mass r [d]")
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=7)
    ax.set_title(f"{prof['colony'].nunique()} colonies, mean ± std", fontsize=10)
    return fig


def _open_colony(path, frame: int = -1):
    from ..io.trajectory import Trajectory

    with Trajectory(path) as traj:
        return traj.frame(frame)


def _lookup(mapping: dict, key):
    if not mapping:
        return None
    for k in (key, str(key)):
        if k in mapping:
            return mapping[k]
    try:
        return mapping.get(int(key))
    except (TypeError, ValueError):
        return None


def _frame_near(path, generation: float) -> tuple[int, float, int]:
    """(frame, generation, N) of the frame of the trajectory at ``path`` nearest ``generation``
    (g = t alpha / ln 2 with the trajectory's own growth rate)."""
    from ..analysis.growth import generation as generation_of, growth_rate
    from ..io.trajectory import Trajectory

    with Trajectory(path) as traj:
        rate, frames = growth_rate(traj), traj.frames_info()
    if rate is None or not frames:
        raise MissingData(f"{path}: no frames with a simulated time")
    gens = np.array([generation_of(f["t"], rate) for f in frames])
    k = int(np.argmin(np.abs(gens - generation)))
    return frames[k]["index"], float(gens[k]), frames[k]["n"]


# --------------------------------------------------------------------------- figures
def fig_colonies(ctx: _Context) -> Figure:
    """Fig 5.1: colony 0 at the sweep generations, coloured by orientation."""
    from ..viz.colony import plot_colony

    path = _lookup(ctx.trajectories, 0)
    if path is None:
        raise MissingData("no trajectory of colony 0 given")
    gens = list(ctx.settings.get("sweep_generations") or [])
    if not gens:
        raise MissingData("no sweep generations in the settings")
    fig = _figure(3.3 * len(gens) + 0.8, 3.6)
    axes = fig.subplots(1, len(gens), squeeze=False)[0]
    coll = None
    for ax, g in zip(axes, gens):
        try:
            frame, g_found, n = _frame_near(path, float(g))
            colony = _open_colony(path, frame)
        except Exception as exc:  # noqa: BLE001 - a missing frame or bad file is drawn as a note
            _no_data(ax, str(exc))
            continue
        plot_colony(colony, ax=ax, linewidth=0)
        coll = ax.collections[-1]
        ax.set_title(f"g = {g_found:g}, N = {colony.n}", fontsize=10)
    if coll is not None:
        cb = fig.colorbar(coll, ax=list(axes), shrink=0.8, ticks=[0, np.pi / 2, np.pi])
        cb.ax.set_yticklabels(["0", "π/2", "π"])
        cb.set_label("θ mod π")
    return fig


def growth_deviation(growth: pd.DataFrame) -> pd.DataFrame:
    """(N - N_cont) / N_cont per colony and frame, N_cont = A 2^g with ln A the least-squares
    fit of ln N - g ln 2 (Fig 5.2). Returns colony, generation, N, rel."""
    out = []
    for colony, rows in growth.groupby("colony"):
        rows = rows[rows["N"] > 0]
        if rows.empty:
            continue
        g = rows["generation"].to_numpy(float)
        n = rows["N"].to_numpy(float)
        log_a = float(np.mean(np.log(n) - g * math.log(2)))
        cont = np.exp(log_a) * 2.0 ** g
        out.append(pd.DataFrame({"colony": colony, "generation": g, "N": n, "rel": (n - cont) / cont}))
    if not out:
        raise MissingData("no growth rows with N > 0")
    return pd.concat(out, ignore_index=True)


def fig_growth_synchrony(ctx: _Context) -> Figure:
    """Fig 5.2: (N - N_cont)/N_cont against generation."""
    dev = growth_deviation(ctx.table("growth", ("colony", "generation", "N")))
    fig = _figure(5.4, 3.6)
    ax = fig.add_subplot()
    for _, rows in dev.groupby("colony"):
        ax.plot(rows["generation"], rows["rel"], color="0.6", lw=0.6)
    ens = _ensemble(dev, "generation", "rel")
    _band(ax, ens.index, ens["mean"], ens["std"], color="C3", lw=1.5, label="ensemble mean ± std")
    ax.axhline(0, color="0.3", lw=0.6, ls="--")
    ax.set_xlabel("generation g")
    ax.set_ylabel(r"$(N - N_{cont}) / N_{cont}$")
    ax.legend(fontsize=8)
    n_max = dev.groupby("colony")["N"].max().mean()
    ax.set_title(f"{dev['colony'].nunique()} colonies, g ≤ {dev['generation'].max():g}, N up to ≈ {n_max:.0f}",
                 fontsize=10)
    return fig


def fig_packing_fraction(ctx: _Context) -> Figure:
    """Fig 5.3: eta(r) per generation."""
    return _profile_figure(ctx, "eta", "local packing fraction η")


def fig_radial_order(ctx: _Context) -> Figure:
    """Fig 5.4: S_r(r) per generation, isotropic 2/pi dashed."""
    fig = _profile_figure(ctx, "S_r", r"radial nematic order $S_r$", hline=ISOTROPIC_S_R)
    fig.axes[0].set_ylim(0, 1)
    return fig


def histogram_box_stats(lo, hi, count, *, discrete: bool) -> dict | None:
    """Box-plot statistics (median, quartiles, 1.5 IQR whiskers clipped to the data) of the
    distribution given as a histogram. ``discrete``: bins hold one value each (their centre,
    e.g. contact numbers); otherwise the quantiles are interpolated inside the bins."""
    lo, hi, count = (np.asarray(a, dtype=float) for a in (lo, hi, count))
    order = np.argsort(lo)
    lo, hi, count = lo[order], hi[order], count[order]
    total = count.sum()
    if not total > 0:
        return None
    occupied = count > 0
    if discrete:
        value = 0.5 * (lo + hi)
        cum = np.cumsum(count) / total

        def q(p):
            return float(value[np.searchsorted(cum, p - 1e-12)])
        vmin, vmax = float(value[occupied].min()), float(value[occupied].max())
    else:
        edges = np.concatenate([lo[:1], hi])
        cdf = np.concatenate([[0.0], np.cumsum(count) / total])

        def q(p):
            return float(np.interp(p, cdf, edges))
        vmin, vmax = float(lo[occupied].min()), float(hi[occupied].max())
    q1, med, q3 = q(0.25), q(0.5), q(0.75)
    iqr = q3 - q1
    lo_fence, hi_fence = q1 - 1.5 * iqr, q3 + 1.5 * iqr
    if discrete:                    # whiskers end at the most extreme value inside the fences
        inside = value[occupied & (value >= lo_fence - 1e-12) & (value <= hi_fence + 1e-12)]
        whislo, whishi = (float(inside.min()), float(inside.max())) if inside.size else (q1, q3)
    else:
        whislo, whishi = max(vmin, lo_fence), min(vmax, hi_fence)
    return {"med": med, "q1": q1, "q3": q3, "whislo": whislo, "whishi": whishi, "fliers": []}


def fig_contacts(ctx: _Context) -> Figure:
    """Fig 5.5: box plots of contact number and contact angle per generation."""
    dist = simulated_rows(ctx.table("distributions", ("source", "colony", "generation", "N", "quantity", "lo", "hi", "count")))
    fig = _figure(8.4, 3.6)
    axes = fig.subplots(1, 2)
    for ax, quantity, label, discrete in ((axes[0], "contact_number", "contact number $N_c$", True),
                                          (axes[1], "contact_angle", r"contact angle $|\hat u_i\cdot\hat u_j|$",
                                           False)):
        rows = dist[dist["quantity"] == quantity]
        if rows.empty:
            _no_data(ax, f"no {quantity} histograms")
            continue
        gens = _pick_generations(rows["generation"], 10)
        stats, positions = [], []
        for g in gens:
            sel = at_nearest_generation(rows, g)
            pooled = sel.groupby(["lo", "hi"], as_index=False)["count"].sum()
            st = histogram_box_stats(pooled["lo"], pooled["hi"], pooled["count"], discrete=discrete)
            if st is not None:
                st["label"] = f"{g:g}"
                stats.append(st)
                positions.append(g)
        if not stats:
            _no_data(ax, f"empty {quantity} histograms")
            continue
        width = 0.6 * (np.min(np.diff(positions)) if len(positions) > 1 else 1.0)
        ax.bxp(stats, positions=positions, widths=width, showfliers=False, manage_ticks=False)
        ax.set_xlim(min(positions) - width, max(positions) + width)
        ax.set_xlabel("generation g")
        ax.set_ylabel(label)
    axes[1].set_ylim(0, 1)
    ns = dist.groupby("generation")["N"].mean()
    fig.suptitle(f"bulk cells of {dist['colony'].nunique()} colonies (pooled), N ≈ {ns.min():.0f}–{ns.max():.0f}",
                 fontsize=10)
    return fig


def fig_radial_distribution(ctx: _Context) -> Figure:
    """Fig 5.6: g(r) over time (heat map) and at one generation."""
    prof = _profiles(ctx, "g")
    prof = prof.assign(r=prof["r"].astype(float).round(6), generation=prof["generation"].astype(float).round(6))
    mean = prof.groupby(["generation", "r"])["value"].mean().unstack("r").sort_index()
    values = mean.to_numpy(float)
    if not np.isfinite(values).any():
        raise MissingData("g(r) is undefined at every frame (no bulk cells)")
    fig = _figure(9.0, 3.6)
    axes = fig.subplots(1, 2)
    r = mean.columns.to_numpy(float)
    g = mean.index.to_numpy(float)
    mesh = axes[0].pcolormesh(r, g, values, shading="nearest", cmap="magma",
                              vmin=0, vmax=max(2.0, float(np.nanmax(values))))
    fig.colorbar(mesh, ax=axes[0], label="g(r)")
    axes[0].set_xlabel("r [d]")
    axes[0].set_ylabel("generation g")
    axes[0].set_title("(a) ensemble mean", fontsize=10)
    rows = at_nearest_generation(prof, ctx.nmi_generation)
    ens = _ensemble(rows, "r", "value")
    _band(axes[1], ens.index, ens["mean"], ens["std"], color="C0")
    axes[1].axhline(1.0, color="0.5", lw=0.8, ls="--")
    axes[1].set_xlabel("r [d]")
    axes[1].set_ylabel("g(r)")
    axes[1].set_title(f"(b) g = {float(rows['generation'].iloc[0]):g}, {_n_text(rows)}, mean ± std", fontsize=10)
    return fig


def fig_domains(ctx: _Context) -> Figure:
    """Fig 5.7: colony 0 coloured by domain, linear, c_t in {0.56, 0.86, 0.96}, at the snapshot
    generations (``settings["snapshot_generations"]``; default the first and last in the table)."""
    from ..analysis.network.contacts import contact_network
    from ..viz.colony import plot_colony

    mem = ctx.table("memberships", ("colony", "frame", "generation", "mapping", "ct", "id", "domain"))
    mem = mem[(mem["colony"].astype(str) == "0") & (mem["mapping"] == "linear")]
    if mem.empty:
        raise MissingData("no linear memberships of colony 0")
    path = _lookup(ctx.trajectories, 0)
    if path is None:
        raise MissingData("no trajectory of colony 0 given")
    have = np.array(sorted(mem["generation"].astype(float).unique()))
    wanted = list(ctx.settings.get("snapshot_generations") or [])
    if wanted:                      # the study's snapshot generations, as present in the table
        gens = sorted({float(have[np.argmin(np.abs(have - float(g)))]) for g in wanted})
    else:
        gens = [float(have[0]), float(have[-1])] if have.size > 1 else [float(have[0])]
    cts = []
    for ct in DOMAIN_DRAWING_CT:
        near = nearest_ct(mem, ct)
        if near not in cts:
            cts.append(near)
    fig = _figure(3.0 * len(cts), 3.1 * len(gens))
    axes = fig.subplots(len(gens), len(cts), squeeze=False)
    for row, g in zip(axes, gens):
        at_g = mem[np.isclose(mem["generation"].astype(float), g)]
        frame = int(at_g["frame"].iloc[0])
        try:
            colony = _open_colony(path, frame)
        except Exception as exc:  # noqa: BLE001 - a bad file is drawn as a note
            for ax in row:
                _no_data(ax, f"frame {frame}: {exc}")
            continue
        net = contact_network(colony)
        for ax, ct in zip(row, cts):
            sel = at_g[np.isclose(at_g["ct"].astype(float), ct)]
            if sel.empty:
                _no_data(ax, f"no memberships at c_t = {ct:g}")
                continue
            lookup = pd.Series(sel["domain"].to_numpy(), index=sel["id"].to_numpy())
            labels = lookup.reindex(colony.id).fillna(-1).to_numpy(np.int64)
            plot_colony(colony, color_by="domain", labels=labels, edges=(net.i, net.j), ax=ax, linewidth=0)
            k = len(np.unique(labels[labels >= 0]))
            ax.set_title(f"g = {g:g}, N = {colony.n}\nlinear $c_t$ = {ct:g}: {k} domains", fontsize=9)
            ax.tick_params(labelsize=7)
    return fig


def fig_nmi(ctx: _Context) -> Figure:
    """Fig 5.8: NMI box plots per pair of mappings against c_t, at the NMI generation."""
    nmi = simulated_rows(ctx.table("nmi", ("source", "colony", "generation", "ct", "mapping_a", "mapping_b", "value")))
    nmi = at_nearest_generation(nmi, ctx.nmi_generation)
    order = {m: k for k, m in enumerate(ctx.mappings)}
    for m in sorted(set(nmi["mapping_a"]) | set(nmi["mapping_b"])):
        order.setdefault(m, len(order))
    present = [m for m in order if m in set(nmi["mapping_a"]) | set(nmi["mapping_b"])]
    n = len(present)
    fig = _figure(3.0 * n, 2.5 * n)
    axes = fig.subplots(n, n, squeeze=False, sharex=True, sharey=True)
    a = nmi["mapping_a"].map(order)
    b = nmi["mapping_b"].map(order)
    first = np.where(a <= b, nmi["mapping_a"], nmi["mapping_b"])
    second = np.where(a <= b, nmi["mapping_b"], nmi["mapping_a"])
    nmi = nmi.assign(first=first, second=second)
    cts = np.unique(nmi["ct"].astype(float))
    width = 0.6 * (np.min(np.diff(cts)) if cts.size > 1 else 0.1)
    for i, ma in enumerate(present):
        for j, mb in enumerate(present):
            ax = axes[i][j]
            if j < i:
                ax.set_axis_off()
                continue
            sel = nmi[(nmi["first"] == ma) & (nmi["second"] == mb)]
            if sel.empty:
                _no_data(ax, "no pairs")
                continue
            groups = [(ct, grp["value"].to_numpy(float)) for ct, grp in sel.groupby("ct")]
            ax.boxplot([v for _, v in groups], positions=[c for c, _ in groups], widths=width, manage_ticks=False,
                       flierprops={"markersize": 2}, medianprops={"color": _colour(mb, j)})
            ax.set_ylim(-0.05, 1.05)
            ax.set_xlim(cts.min() - width, cts.max() + width)
            if i == 0:
                ax.set_title(mb, fontsize=10)
            if j == i:
                ax.set_ylabel(f"{ma}\nNMI", fontsize=9)
            ax.set_xlabel("$c_t$", fontsize=9)
            ax.tick_params(labelsize=7)
    fig.suptitle(f"NMI of partitions at g = {ctx.nmi_generation:g} ({nmi['colony'].nunique()} colonies, "
                 f"{_n_text(nmi)})", fontsize=10)
    return fig


_CONSENSUS_KEY = re.compile(r"^(?P<mapping>.+)_g(?P<g>[-+0-9.eE]+)_ct(?P<ct>[-+0-9.eE]+)$")


def fig_consensus(ctx: _Context) -> Figure:
    """Fig 5.9: consensus matrices, mappings x generations, at the consensus c_t."""
    if not ctx.consensus:
        raise MissingData("no consensus matrices")
    parsed = []
    for key, matrix in ctx.consensus.items():
        m = _CONSENSUS_KEY.match(str(key))
        if m:
            parsed.append((m["mapping"], float(m["g"]), float(m["ct"]), matrix))
    if not parsed:
        raise MissingData("no consensus key of the form <mapping>_g<generation>_ct<ct>")
    target = float(ctx.settings.get("consensus_ct", 0.81))
    mappings = [m for m in ctx.mappings if any(p[0] == m for p in parsed)] + \
        sorted({p[0] for p in parsed} - set(ctx.mappings))
    gens = sorted({p[1] for p in parsed})
    fig = _figure(2.6 * len(gens) + 0.8, 2.5 * len(mappings))
    axes = fig.subplots(len(mappings), len(gens), squeeze=False)
    image = None
    for i, mapping in enumerate(mappings):
        for j, g in enumerate(gens):
            ax = axes[i][j]
            cands = [p for p in parsed if p[0] == mapping and p[1] == g]
            if not cands:
                _no_data(ax, "no matrix")
                continue
            _, _, ct, matrix = min(cands, key=lambda p: abs(p[2] - target))
            mat = np.asarray(matrix, dtype=float)
            image = ax.imshow(mat, cmap="viridis", vmin=0, vmax=1, interpolation="nearest")
            ax.set_title(f"{mapping}, g = {g:g}, $c_t$ = {ct:g}", fontsize=9)
            ax.set_xticks([])
            ax.set_yticks([])
    if image is not None:
        fig.colorbar(image, ax=axes.ravel().tolist(), shrink=0.7, label="co-assignment fraction")
    return fig


def _sweep_rows(ctx: _Context, column: str) -> pd.DataFrame:
    parts = simulated_rows(ctx.table("partitions", ("source", "colony", "generation", "analysis", "mapping", "ct", column)))
    sweep = parts[parts["analysis"] == "sweep"]
    if sweep.empty:
        raise MissingData("no 'sweep' rows in partitions")
    return at_nearest_generation(sweep, ctx.nmi_generation)


def _sweep_figure(ctx: _Context, column: str, ylabel: str, mark: float | None = None) -> Figure:
    rows = _sweep_rows(ctx, column)
    fig = _figure(5.4, 3.8)
    ax = fig.add_subplot()
    for k, (mapping, sel) in enumerate(sorted(rows.groupby("mapping"), key=lambda x: ctx.mappings.index(x[0])
                                              if x[0] in ctx.mappings else 99)):
        ens = _ensemble(sel, "ct", column)
        ax.errorbar(ens.index, ens["mean"], yerr=ens["std"], marker="o", ms=3, capsize=2, color=_colour(mapping, k),
                    label=mapping)
    if mark is not None:
        ax.axvline(mark, color="0.5", lw=0.8, ls=":", label=f"$c_t$ = {mark:g} (thesis)")
    ax.set_xlabel("threshold contact angle $c_t$")
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=8)
    g = float(rows["generation"].astype(float).mean())
    ax.set_title(f"g ≈ {g:g}, {_n_text(rows)}, {rows['colony'].nunique()} colonies, mean ± std", fontsize=10)
    return fig


def fig_nematic_order(ctx: _Context) -> Figure:
    """Fig 5.10: S_sigma against c_t per mapping."""
    return _sweep_figure(ctx, "S_sigma_mean", r"domain nematic order $S_\sigma$ (eq 4.11)")


def fig_silhouette(ctx: _Context) -> Figure:
    """Fig 5.11: silhouette against c_t per mapping."""
    return _sweep_figure(ctx, "silhouette_mean", "silhouette index C (eq 4.18)", mark=0.96)


def fig_c2(ctx: _Context) -> Figure:
    """Fig 5.12: C2(r) at sequential times with zero crossings, and their linear fit."""
    from scipy import stats

    prof = _profiles(ctx, "C2")
    frames = simulated_rows(ctx.table("frames", ("source", "colony", "generation", "C2_zero_crossing")))
    fig = _figure(9.4, 3.8)
    axes = fig.subplots(1, 2)
    gens = _pick_generations(prof["generation"])
    zero = _ensemble(frames, "generation", "C2_zero_crossing").dropna(subset=["mean"])
    for g, colour in zip(gens, _gcolours(len(gens))):
        rows = at_nearest_generation(prof, g)
        ens = _ensemble(rows, "r", "value")
        axes[0].plot(ens.index, ens["mean"], color=colour, lw=1, label=f"g = {g:g} ({_n_text(rows)})")
        if len(zero):
            near = zero.index[np.argmin(np.abs(zero.index - g))]
            if abs(near - g) < 0.26:
                axes[0].plot([zero.loc[near, "mean"]], [0.0], "o", color="red", ms=4)
    axes[0].axhline(0, color="0.5", lw=0.8, ls="--")
    axes[0].set_xlabel("r [d]")
    axes[0].set_ylabel("$C_2(r)$")
    axes[0].legend(fontsize=7)
    axes[0].set_title("(a) ensemble mean", fontsize=10)
    if len(zero) >= 2:
        x = zero.index.to_numpy(float)
        axes[1].errorbar(x, zero["mean"], yerr=zero["std"], fmt="o", color="red", ms=3, capsize=2,
                         label="first zero crossing")
        if len(zero) >= 3:
            fit = stats.linregress(x, zero["mean"].to_numpy(float))
            axes[1].plot(x, fit.intercept + fit.slope * x, color="red", lw=1,
                         label=f"fit: {fit.slope:.3g} d/generation, $r^2$ = {fit.rvalue ** 2:.2f}")
        axes[1].legend(fontsize=7)
    else:
        _no_data(axes[1], "fewer than two zero crossings")
    axes[1].set_xlabel("generation g")
    axes[1].set_ylabel("first zero crossing of $C_2$ [d]")
    ns = frames.groupby("generation")["N"].mean() if "N" in frames.columns else pd.Series(dtype=float)
    axes[1].set_title(f"(b) {frames['colony'].nunique()} colonies" +
                      (f", N ≈ {ns.min():.0f}–{ns.max():.0f}" if len(ns) else ""), fontsize=10)
    return fig


def _series_rows(ctx: _Context, columns=()) -> pd.DataFrame:
    parts = simulated_rows(ctx.table("partitions", ("source", "colony", "generation", "analysis", "mapping", "ct", *columns)))
    rows = parts[parts["analysis"] == "series"]
    if rows.empty:
        raise MissingData("no 'series' rows in partitions")
    return rows


def fig_domain_size(ctx: _Context) -> Figure:
    """Fig 5.13: N_sigma and r_sigma against generation per mapping (series analysis)."""
    rows = _series_rows(ctx, ("domain_size_mean", "r_sigma_mean"))
    mappings = [m for m in ctx.mappings if m in set(rows["mapping"])] + \
        sorted(set(rows["mapping"]) - set(ctx.mappings))
    fig = _figure(3.2 * len(mappings), 5.4)
    axes = fig.subplots(2, len(mappings), squeeze=False, sharex=True)
    cts = sorted(rows["ct"].astype(float).unique())
    colours = _gcolours(len(cts))
    for j, mapping in enumerate(mappings):
        sel = rows[rows["mapping"] == mapping]
        for i, (column, label) in enumerate((("domain_size_mean", r"$N_\sigma$ [cells]"),
                                             ("r_sigma_mean", r"$r_\sigma$ [d]"))):
            ax = axes[i][j]
            for ct, colour in zip(cts, colours):
                ens = _ensemble(sel[np.isclose(sel["ct"].astype(float), ct)], "generation", column)
                if len(ens):
                    _band(ax, ens.index, ens["mean"], ens["std"], color=colour, marker=".", ms=3,
                          label=f"$c_t$ = {ct:g}")
            ax.set_ylabel(label)
            if i == 0:
                ax.set_title(f"({'abcdefgh'[j]}) {mapping}", fontsize=10)
            else:
                ax.set_xlabel("generation g")
    axes[0][0].legend(fontsize=7)
    ns = rows.groupby("generation")["N"].mean() if "N" in rows.columns else pd.Series(dtype=float)
    if len(ns):
        fig.suptitle(f"{rows['colony'].nunique()} colonies, N ≈ {ns.min():.0f}–{ns.max():.0f}, mean ± std",
                     fontsize=10)
    return fig


def correlation_matrix(ctx: _Context) -> tuple[pd.DataFrame, float]:
    """Pearson r (eq 4.21) between ensemble-averaged time series (Fig 5.14): the C2 zero
    crossing, and r_sigma and N_sigma of each mapping at the series c_t nearest the
    representative one. Returns (matrix, c_t)."""
    from ..analysis.measures.correlation import pearson_correlation

    frames = simulated_rows(ctx.table("frames", ("source", "colony", "generation", "C2_zero_crossing")))
    rows = _series_rows(ctx, ("domain_size_mean", "r_sigma_mean"))
    ct = nearest_ct(rows, ctx.representative_ct)
    rows = rows[np.isclose(rows["ct"].astype(float), ct)]
    series = {"C2 zero crossing": ensemble_series(frames, "C2_zero_crossing")}
    mappings = [m for m in ctx.mappings if m in set(rows["mapping"])]
    for column, name in (("r_sigma_mean", "r_σ"), ("domain_size_mean", "N_σ")):
        for m in mappings:
            series[f"{name} {m}"] = ensemble_series(rows[rows["mapping"] == m], column)
    table = pd.concat(series, axis=1)
    names = list(table.columns)
    mat = pd.DataFrame(np.nan, index=names, columns=names)
    for a in names:
        for b in names:
            mat.loc[a, b] = pearson_correlation(table[a].to_numpy(float), table[b].to_numpy(float)).r
    return mat, ct


def fig_correlation(ctx: _Context) -> Figure:
    """Fig 5.14: correlation matrix of the ensemble-averaged time series."""
    mat, ct = correlation_matrix(ctx)
    n = len(mat)
    fig = _figure(1.0 + 0.75 * n, 0.6 + 0.7 * n)
    ax = fig.add_subplot()
    im = ax.imshow(mat.to_numpy(float), cmap="RdBu_r", vmin=-1, vmax=1)
    for i in range(n):
        for j in range(n):
            v = mat.iat[i, j]
            ax.text(j, i, "–" if not np.isfinite(v) else f"{v:.2f}", ha="center", va="center", fontsize=7,
                    color="white" if np.isfinite(v) and abs(v) > 0.6 else "black")
    ax.set_xticks(range(n), mat.columns, rotation=45, ha="right", fontsize=8)
    ax.set_yticks(range(n), mat.index, fontsize=8)
    fig.colorbar(im, ax=ax, shrink=0.8, label="Pearson r")
    ax.set_title(f"ensemble-averaged time series, series $c_t$ = {ct:g}", fontsize=10)
    return fig


def _log_bins(values: list[np.ndarray]) -> np.ndarray:
    """Log-spaced bin edges at half-integers, so each bin holds whole domain sizes."""
    top = max((float(np.max(v)) for v in values if v.size), default=1.0)
    return np.unique(np.concatenate([[0.0], np.floor(np.logspace(0, math.log10(max(top, 2.0) + 1.0), 14))])) + 0.5


def _pdf_line(ax, values: np.ndarray, bins: np.ndarray, **kw) -> None:
    dens, edges = np.histogram(values, bins=bins, density=True)
    centres = np.sqrt((edges[:-1] + 0.5) * (edges[1:] - 0.5))   # geometric mean of the sizes in the bin
    ok = dens > 0
    ax.plot(centres[ok], dens[ok], marker="o", ms=3, **kw)


def _real_labels(ctx: _Context) -> list[str]:
    labels = list(ctx.settings.get("real") or [])
    if not labels:
        ds = ctx.tables.get("domain_sizes")
        if ds is not None and len(ds) and "source" in ds.columns:
            labels = sorted(ds.loc[ds["source"] == "real", "colony"].astype(str).unique())
    return [str(x) for x in labels]


def fig_size_distribution(ctx: _Context) -> Figure:
    """Fig 5.15: real colony drawing(s) + pdf of domain sizes, real vs sim, linear c_t 0.96."""
    from ..viz.colony import plot_colony

    labels = _real_labels(ctx)
    drawn = [(lab, _lookup(ctx.real_colonies, lab)) for lab in labels]
    drawn = [(lab, p) for lab, p in drawn if p is not None]
    fig = _figure(3.4 * (len(drawn) + 1) + 0.3, 3.6)
    axes = fig.subplots(1, len(drawn) + 1, squeeze=False)[0]
    for k, (ax, (label, path)) in enumerate(zip(axes, drawn)):
        try:
            colony = _open_colony(path, 0)
            plot_colony(colony, ax=ax, linewidth=0)
            ax.set_title(f"({'abc'[k]}) {label}: N = {colony.n}, g ≈ {math.log2(max(colony.n, 2) / 2):.1f}",
                         fontsize=9)
            ax.tick_params(labelsize=7)
        except Exception as exc:  # noqa: BLE001 - a bad file is drawn as a note
            _no_data(ax, f"{label}: {exc}")
    ax = axes[-1]
    curves = []
    for label in labels:
        try:
            sim, real, sim_rows, real_rows = matched_domain_sizes(ctx.tables, label, ctx.representative_ct)
            curves.append((label, sim, real, sim_rows, real_rows))
        except MissingData as exc:
            log.info("fig 5.15: %s", exc)
    if not curves and not drawn:
        raise MissingData("no real colony file and no 'match' domain sizes")
    if not curves:
        _no_data(ax, "no 'match' domain sizes of real and simulated colonies")
        if not drawn:
            axes[0].set_title("no real colony file given", fontsize=9)
        return fig
    bins = _log_bins([c[1] for c in curves] + [c[2] for c in curves])
    for k, (label, sim, real, sim_rows, real_rows) in enumerate(curves):
        colour = f"C{k}"
        _pdf_line(ax, real, bins, color=colour, label=f"{label} (N = {int(real_rows['N'].iloc[0])})")
        _pdf_line(ax, sim, bins, color=colour, ls="--", mfc="none",
                  label=f"sim, N ≈ {sim_rows.groupby('colony')['N'].first().mean():.0f}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("domain size [cells]")
    ax.set_ylabel("probability density")
    ct = float(curves[0][4]["ct"].iloc[0])
    ax.set_title(f"({'abcd'[len(drawn)]}) linear, $c_t$ = {ct:g}", fontsize=9)
    ax.legend(fontsize=7)
    return fig


def fig_size_distributions_ct(ctx: _Context) -> Figure:
    """Fig 5.16: domain-size distributions, sim vs real, several c_t, one panel per real colony."""
    labels = _real_labels(ctx)
    if not labels:
        raise MissingData("no real colonies")
    ds = ctx.table("domain_sizes", ("analysis", "mapping", "ct"))
    match = ds[(ds["analysis"] == "match") & (ds["mapping"] == "linear")]
    if match.empty:
        raise MissingData("no linear 'match' rows in domain_sizes")
    cts = sorted(match["ct"].astype(float).unique())
    if len(cts) > 4:
        rep = nearest_ct(match, ctx.representative_ct)
        picks = [cts[int(round(x))] for x in np.linspace(0, len(cts) - 1, 4)]
        picks = sorted(set(picks[:3]) | {rep, cts[-1]})[-4:] if rep not in picks else picks
        cts = sorted(set(picks))
    fig = _figure(4.2 * len(labels), 3.8)
    axes = fig.subplots(1, len(labels), squeeze=False)[0]
    colours = _gcolours(len(cts))
    for k, (ax, label) in enumerate(zip(axes, labels)):
        got = []
        for ct in cts:
            try:
                got.append((ct, *matched_domain_sizes(ctx.tables, label, ct)))
            except MissingData:
                continue
        if not got:
            _no_data(ax, f"no match domain sizes of {label}")
            continue
        bins = _log_bins([g[1] for g in got] + [g[2] for g in got])
        for (ct, sim, real, sim_rows, real_rows), colour in zip(got, colours):
            _pdf_line(ax, real, bins, color=colour, label=f"$c_t$ = {ct:g}")
            _pdf_line(ax, sim, bins, color=colour, ls="--", mfc="none")
        n_real = int(got[0][4]["N"].iloc[0])
        n_sim = got[0][3].groupby("colony")["N"].first().mean()
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("domain size [cells]")
        ax.set_ylabel("probability density")
        ax.set_title(f"({'abcd'[k]}) {label}: N = {n_real} (g ≈ {math.log2(n_real / 2):.1f}); "
                     f"sim N ≈ {n_sim:.0f}", fontsize=9)
        ax.plot([], [], color="0.3", label="real (solid)")
        ax.plot([], [], color="0.3", ls="--", label="sim (dashed)")
        ax.legend(fontsize=7)
    return fig


#: (file stem, drawing function), in thesis order.
FIGURES: tuple[tuple[str, Callable[[_Context], Figure]], ...] = (
    ("fig5_01_colonies", fig_colonies),
    ("fig5_02_growth_synchrony", fig_growth_synchrony),
    ("fig5_03_packing_fraction", fig_packing_fraction),
    ("fig5_04_radial_order", fig_radial_order),
    ("fig5_05_contacts", fig_contacts),
    ("fig5_06_radial_distribution", fig_radial_distribution),
    ("fig5_07_domains", fig_domains),
    ("fig5_08_nmi", fig_nmi),
    ("fig5_09_consensus", fig_consensus),
    ("fig5_10_nematic_order", fig_nematic_order),
    ("fig5_11_silhouette", fig_silhouette),
    ("fig5_12_c2", fig_c2),
    ("fig5_13_domain_size", fig_domain_size),
    ("fig5_14_correlation", fig_correlation),
    ("fig5_15_size_distribution", fig_size_distribution),
    ("fig5_16_size_distributions_ct", fig_size_distributions_ct),
)


# --------------------------------------------------------------------------- temporal
def fig_temporal_omega_sweep(ctx: _Context) -> Figure:
    """Persistence and mean static quality against omega, per colony and ensemble mean."""
    sweep = ctx.table("temporal_sweep", ("colony", "omega", "persistence", "quality", "recommended"))
    fig = _figure(8.0, 3.4)
    axes = fig.subplots(1, 2)
    for ax, column, label in ((axes[0], "persistence", "persistence"),
                              (axes[1], "quality", "mean static quality Q / Σ|J|")):
        for _, rows in sweep.groupby("colony"):
            ax.plot(rows["omega"], rows[column], color="0.65", lw=0.7, marker=".", ms=3)
        ens = sweep.groupby("omega")[column].mean()
        ax.plot(ens.index, ens.to_numpy(), color="C0", lw=1.8, marker="o", ms=4, label="ensemble mean")
        for w in sweep.loc[sweep["recommended"].astype(bool), "omega"].unique():
            ax.axvline(float(w), color="C3", lw=0.8, ls=":")
        ax.set_xlabel("coupling ω")
        ax.set_ylabel(label)
    axes[0].legend(fontsize=8)
    t = ctx.settings.get("temporal") or {}
    fig.suptitle(f"{sweep['colony'].nunique()} colonies, {t.get('mapping', '')} c_t = {t.get('ct', '')}",
                 fontsize=10)
    return fig


def fig_temporal_lifetimes(ctx: _Context) -> Figure:
    """Kaplan-Meier lifetime survival curves [generations] per birth generation, the domains
    still alive at the last frame as right-censored marks and each median as a dot."""
    born, survival = temporal_survival(ctx.tables)
    medians = temporal_median_lifetimes(survival)
    fig = _figure(5.4, 3.6)
    ax = fig.add_subplot()
    for k, (g, km) in enumerate(survival.groupby("birth_generation")):
        colour = f"C{k % 10}"
        t = np.concatenate([[0.0], km["lifetime"].to_numpy(float)])
        s = np.concatenate([[1.0], km["survival"].to_numpy(float)])
        ax.step(t, s, where="post", color=colour, lw=1.3, label=f"g = {g:g} ({int(km['at_risk'].iloc[0])})")
        cens = km[km["censored"] > 0]
        ax.plot(cens["lifetime"], cens["survival"], "+", color=colour, ms=7)
        if np.isfinite(medians[g]):
            ax.plot([medians[g]], [0.5], "o", color=colour, ms=4)  # on the step where S falls past 1/2
    ax.axhline(0.5, color="0.6", lw=0.7, ls=":")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("domain lifetime τ [generations]")
    ax.set_ylabel("S(τ), Kaplan-Meier")
    ax.legend(fontsize=7, title="birth (domains)", title_fontsize=7)
    ax.set_title(f"{len(born)} domains born in the window, {int((~born['observed']).sum())} censored, "
                 f"{born['colony'].nunique()} colonies", fontsize=9)
    return fig


#: Figures of the optional ``[temporal]`` section (drawn only when the settings hold it).
TEMPORAL_FIGURES: tuple[tuple[str, Callable[[_Context], Figure]], ...] = (
    ("temporal_omega_sweep", fig_temporal_omega_sweep),
    ("temporal_lifetimes", fig_temporal_lifetimes),
)


def _figures_of(settings: dict | None) -> tuple:
    return FIGURES + (TEMPORAL_FIGURES if (settings or {}).get("temporal") else ())


def build_figure(stem: str, draw: Callable[[_Context], Figure], ctx: _Context) -> tuple[Figure, str | None]:
    """The Figure of ``stem`` (not yet rendered) and, when it is a "no data" figure, why."""
    try:
        return draw(ctx), None
    except MissingData as exc:
        log.info("%s: no data (%s)", stem, exc)
        return _no_data_figure(stem, str(exc)), str(exc)
    except Exception as exc:  # noqa: BLE001 - one broken figure must not stop the others
        log.warning("%s: drawing failed: %s: %s", stem, type(exc).__name__, exc, exc_info=True)
        note = f"drawing failed: {type(exc).__name__}: {exc}"
        return _no_data_figure(stem, note), note


def figure_paths(out_dir, pdf: bool = True, settings: dict | None = None) -> list[Path]:
    """The files :func:`draw_figures` writes, in order (PNG, then PDF, per figure); with
    ``settings`` holding ``temporal``, the :data:`TEMPORAL_FIGURES` too."""
    folder = Path(out_dir) / "figures"
    exts = (".png", ".pdf") if pdf else (".png",)
    return [folder / f"{stem}{ext}" for stem, _ in _figures_of(settings) for ext in exts]


def draw_figures(tables: dict, out_dir, settings: dict, *, trajectories: dict | None = None,
                 real_colonies: dict | None = None, consensus: dict | None = None, pdf: bool = True) -> list[Path]:
    """Draw every figure of thesis chapter 5 into ``out_dir/figures/``.

    Parameters
    ----------
    tables : {name: DataFrame} as in :mod:`sessile.study.tables` (missing tables allowed).
    out_dir : the study folder; figures go to ``out_dir/figures/<stem>.png`` (``PNG_DPI``)
        and ``.pdf``, stems as in :data:`FIGURES` (``fig5_01_colonies`` ... ``fig5_16_...``).
    settings : ``sweep_generations`` (Fig 5.1), ``nmi_generation`` (Figs 5.6b, 5.8, 5.10,
        5.11), ``representative_ct`` (5.14-5.16), ``consensus_ct`` (5.9), ``mappings``,
        ``real`` (labels, 5.15-5.16); ``temporal`` (only with a ``[temporal]`` section: the
        :data:`TEMPORAL_FIGURES` are drawn too).
    trajectories : {simulated colony index: HDF5 trajectory path} (colony 0: Figs 5.1, 5.7).
    real_colonies : {real label: one-frame HDF5 path} (Fig 5.15a).
    consensus : {"<mapping>_g<generation>_ct<ct>": 2D array} (Fig 5.9).
    pdf : also write PDFs.

    Returns the paths written, in thesis order. A figure without data shows a "no data" note.
    """
    folder = Path(out_dir) / "figures"
    folder.mkdir(parents=True, exist_ok=True)
    ctx = _Context(tables=normalise_tables(tables), settings=dict(settings or {}), trajectories=dict(trajectories or {}),
                   real_colonies=dict(real_colonies or {}), consensus=dict(consensus or {}))
    paths = []
    for stem, draw in _figures_of(ctx.settings):
        start = time.perf_counter()
        fig, _ = build_figure(stem, draw, ctx)
        png = folder / f"{stem}.png"
        fig.savefig(png, dpi=PNG_DPI)
        paths.append(png)
        if pdf:
            fig.set_layout_engine("none")        # keep the PNG's constrained layout: it is half the cost
            fig.savefig(folder / f"{stem}.pdf")
            paths.append(folder / f"{stem}.pdf")
        log.debug("%s: %.2f s", stem, time.perf_counter() - start)
    return paths
