"""Outputs of a calibration: best.toml, trials.csv, statistics.csv, figures, and the
one-screen summary.

- ``best.toml``: the full config of the best candidate (``dump_toml``), with
  ``run.until_cells`` = the largest real N; ``sessile simulate best.toml`` accepts it.
- ``trials.csv``: one row per trial: number, key, state (COMPLETE / FAIL), distance
  (inf for FAIL), the fitted parameters, mean sub-steps, wall time [s], error, and the
  ensemble mean of every statistic (``stat`` for one real colony, ``stat@label`` for several).
- ``statistics.csv``: the best fit's statistics beside the real colonies': real, N,
  statistic, real value, simulated mean, spread across seeds (std, ddof = 1), the
  spread with its floor (sigma), and z = (mean - real)/sigma.
- ``figures/distance.png``: log10 distance over each fitted parameter (and over each
  pair of parameters, coloured); ``figures/histograms.png``: length, contact number,
  contact angle and linear (c_t = 0.9) domain-size histograms, best fit (all seeds
  pooled) against the real colonies.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..config import dump_toml
from .statistics import HIST_BINS, HIST_DOMAINS, ensemble_summary, spread_floor

__all__ = ["write_outputs", "summary_text", "trials_rows", "statistics_rows"]


def _label(result, label: str) -> str:
    return "" if len(result.reals) == 1 else f"@{label}"


def trials_rows(result) -> list[dict]:
    rows = []
    for rec in sorted(result.trials, key=lambda r: r.get("number", 0)):
        row = {"number": rec.get("number"), "key": rec["key"],
               "state": "COMPLETE" if rec["state"] == "ok" and math.isfinite(rec["distance"]) else "FAIL",
               "distance": rec["distance"]}
        for p in result.parameters:
            row[p.key] = rec["params"].get(p.key)
        row["substeps"] = rec.get("substeps")
        row["wall_s"] = rec.get("wall")
        row["error"] = rec.get("error", "")
        for label, n, _ in result.reals:
            if rec["state"] == "ok":
                mean, _ = ensemble_summary([s["results"][str(n)]["stats"] for s in rec["seeds_results"]])
            else:
                mean = {}
            for name in result.names:
                row[f"{name}{_label(result, label)}"] = mean.get(name)
        rows.append(row)
    return rows


def statistics_rows(result) -> list[dict]:
    rows = []
    if result.best is None:
        return rows
    for label, n, real in result.reals:
        per_seed = [s["results"][str(n)]["stats"] for s in result.best["seeds_results"]]
        mean, spread = ensemble_summary(per_seed)
        for name in result.names:
            sigma = spread_floor(real[name], spread[name])
            rows.append({"real": label, "n": n, "statistic": name, "real_value": real[name],
                         "sim_mean": mean[name], "sim_spread": spread[name], "sigma": sigma,
                         "z": (mean[name] - real[name]) / sigma})
    return rows


def _write_csv(path: Path, rows: list[dict]) -> None:
    if not rows:
        path.write_text("")
        return
    fields = list(rows[0])
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)


def _distance_figure(result, path: Path) -> None:
    params = result.parameters
    ok = [r for r in result.trials if r["state"] == "ok" and math.isfinite(r["distance"])]
    pairs = [(a, b) for i, a in enumerate(params) for b in params[i + 1:]]
    panels = len(params) + len(pairs)
    ncol = min(5, panels)
    nrow = -(-panels // ncol)
    fig = Figure(figsize=(3.6 * ncol, 3.1 * nrow), layout="constrained")
    axes = fig.subplots(nrow, ncol, squeeze=False).ravel()
    for ax in axes[panels:]:
        ax.set_visible(False)
    d = np.array([r["distance"] for r in ok])
    logd = np.log10(np.maximum(d, 1e-12)) if d.size else d
    best = result.best
    for ax, p in zip(axes, params):
        x = np.array([r["params"][p.key] for r in ok])
        ax.scatter(x, logd, s=12, c="tab:blue", alpha=0.7)
        if best is not None:
            ax.scatter([best["params"][p.key]], [math.log10(max(best["distance"], 1e-12))], s=60, marker="*",
                       c="tab:red", zorder=3, label="best")
            ax.legend(fontsize=8)
        if p.log:
            ax.set_xscale("log")
        ax.set_xlabel(p.key)
        ax.set_ylabel("log10 distance")
    for ax, (a, b) in zip(axes[len(params):], pairs):
        x = np.array([r["params"][a.key] for r in ok])
        y = np.array([r["params"][b.key] for r in ok])
        sc = ax.scatter(x, y, c=logd, s=14, cmap="viridis_r")
        if best is not None:
            ax.scatter([best["params"][a.key]], [best["params"][b.key]], s=80, marker="*", c="tab:red")
        if a.log:
            ax.set_xscale("log")
        if b.log:
            ax.set_yscale("log")
        ax.set_xlabel(a.key)
        ax.set_ylabel(b.key)
        fig.colorbar(sc, ax=ax, label="log10 D")
    fig.suptitle(f"{len(result.trials)} trials x {len(result.seeds)} seeds")
    fig.savefig(path, dpi=110)


_HIST_TITLES = {"length": "cell length l [d]", "contacts": "contact number N_c", "angle": "contact angle c",
                "domain_size": f"domain size ({HIST_DOMAINS[0]}, c_t = {HIST_DOMAINS[1]:g})"}


def _histogram_figure(result, path: Path) -> None:
    fig = Figure(figsize=(13, 3.3), layout="constrained")
    axes = fig.subplots(1, 4)
    for ax, key in zip(axes, HIST_BINS):
        edges = HIST_BINS[key]
        centres = 0.5 * (edges[1:] + edges[:-1])
        widths = np.diff(edges)
        for k, (label, n, _) in enumerate(result.reals):
            real = np.asarray(result.real_histograms[label][key], dtype=float)
            ax.step(edges[:-1], real / max(real.sum(), 1) / widths, where="post", lw=1.8,
                    label=f"real {label}", color=f"C{2 * k + 1}")
            if result.best is not None:
                sim = np.sum([s["results"][str(n)]["hist"][key] for s in result.best["seeds_results"]], axis=0)
                ax.bar(centres, sim / max(sim.sum(), 1) / widths, width=widths, alpha=0.35,
                       color=f"C{2 * k}", label=f"best fit, N = {n}")
        if key == "domain_size":
            ax.set_xscale("log")
            ax.set_yscale("log")
        ax.set_xlabel(_HIST_TITLES[key])
        ax.set_ylabel("density")
    axes[0].legend(fontsize=7)
    fig.savefig(path, dpi=110)


def summary_text(result) -> str:
    """The one-screen summary of a calibration."""
    lines = [f"calibration: {len(result.reals)} real colon{'y' if len(result.reals) == 1 else 'ies'} "
             f"({', '.join(f'{lab} N={n}' for lab, n, _ in result.reals)}); fitted "
             f"{', '.join(p.key for p in result.parameters)}",
             f"budget {result.budget} simulations = {result.budget // len(result.seeds)} trials x "
             f"{len(result.seeds)} seeds; {result.simulated} simulated now, {result.reused} trials reused; "
             f"{sum(1 for r in result.trials if r['state'] != 'ok')} failed; {result.wall:.1f} s"]
    if result.best is None:
        lines.append("no candidate succeeded")
        return "\n".join(lines)
    b = result.best
    lines.append(f"best trial {b.get('number')}: distance {b['distance']:.3g} "
                 f"(mean squared z over {len(result.names)} statistics)")
    for p in result.parameters:
        lines.append(f"  {p.key:<26} = {b['params'][p.key]:.4g}   (range {p.low:g}..{p.high:g}"
                     f"{', log' if p.log else ''})")
    rows = statistics_rows(result)
    worst = sorted(rows, key=lambda r: -abs(r["z"]))[:6]
    lines.append("largest deviations (z = (sim - real) / sigma):")
    for r in worst:
        lines.append(f"  {r['statistic']:<24}{('@' + r['real']) if len(result.reals) > 1 else '':<8} "
                     f"real {r['real_value']:.4g}  sim {r['sim_mean']:.4g} +- {r['sim_spread']:.2g}  z {r['z']:+.2f}")
    return "\n".join(lines)


def write_outputs(result, out_dir) -> list[Path]:
    """Write best.toml, trials.csv, statistics.csv and the figures under ``out_dir``."""
    out = Path(out_dir)
    figs = out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    written = []
    if result.best_config is not None:
        (out / "best.toml").write_text(dump_toml(result.best_config))
        written.append(out / "best.toml")
    _write_csv(out / "trials.csv", trials_rows(result))
    _write_csv(out / "statistics.csv", statistics_rows(result))
    written += [out / "trials.csv", out / "statistics.csv"]
    _distance_figure(result, figs / "distance.png")
    _histogram_figure(result, figs / "histograms.png")
    written += [figs / "distance.png", figs / "histograms.png"]
    (out / "summary.txt").write_text(summary_text(result) + "\n")
    return written
