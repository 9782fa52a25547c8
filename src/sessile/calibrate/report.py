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
- ``intervals.csv``: per fitted parameter: best (the best trial's value), low and high
  (the equal-tailed interval of probability ``level``), level, the posterior median, the
  range, the interval's fraction of the range (in the search scale) and whether the data
  determine the parameter (:mod:`.inference`).
- ``sensitivity.csv``: per real colony and statistic, for each parameter, d(statistic)/d u
  in seed spreads per whole range at the posterior median, and the parameter's share
  of the squared sensitivities (which statistics carry the information about it).
- ``corner.png``: the posterior (resampled draws) on the diagonal and each pair, over
  the trial cloud (grey), with the intervals and the best trial.
- ``ppc.csv``: per colony (fitted or held out) and statistic: the real value, the mean
  and spread of the posterior-predictive simulations, z = (real - mean)/spread, the
  fraction of simulations below the real value, and a verdict (|z| < 2: consistent,
  < 3: tension, else misfit). ``figures/ppc.png``: each statistic's predictive
  histogram with the real value(s).
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..config import dump_toml
from .statistics import HIST_BINS, HIST_DOMAINS, ensemble_summary, spread_floor

__all__ = ["write_outputs", "summary_text", "trials_rows", "statistics_rows", "interval_rows",
           "sensitivity_rows", "ppc_rows", "verdict"]

#: |z| thresholds of the posterior-predictive verdicts.
Z_TENSION = 2.0
Z_MISFIT = 3.0


def verdict(z: float) -> str:
    """consistent (|z| < 2), tension (< 3) or misfit: a real value against its predictive distribution."""
    if not math.isfinite(z):
        return "misfit"
    return "consistent" if abs(z) < Z_TENSION else ("tension" if abs(z) < Z_MISFIT else "misfit")


def interval_rows(result) -> list[dict]:
    post = result.posterior
    if post is None:
        return []
    rows = []
    for j, p in enumerate(result.parameters):
        best = result.best["params"][p.key] if result.best is not None else math.nan
        rows.append({"parameter": p.key, "best": best, "low": float(post.low[j]), "high": float(post.high[j]),
                     "level": post.level, "median": float(post.median[j]), "range_low": p.low,
                     "range_high": p.high, "scale": "log" if p.log else "linear",
                     "range_fraction": float(post.width[j]),
                     "determined": "yes" if post.determined[j] else "no"})
    return rows


def sensitivity_rows(result) -> list[dict]:
    post = result.posterior
    if post is None:
        return []
    rows = []
    for label, table in post.sensitivity.items():
        share = table ** 2 / np.maximum((table ** 2).sum(axis=0, keepdims=True), 1e-300)
        for s, name in enumerate(post.names):
            row = {"real": label, "statistic": name}
            for j, p in enumerate(result.parameters):
                row[f"d/d {p.key}"] = float(table[s, j])
            for j, p in enumerate(result.parameters):
                row[f"share {p.key}"] = float(share[s, j])
            rows.append(row)
    return rows


def _predictive_stats(result, n: int) -> list[dict]:
    return [r["seeds_results"][0]["results"][str(n)]["stats"] for r in result.predictive
            if r["state"] == "ok" and str(n) in r["seeds_results"][0]["results"]]


def ppc_rows(result) -> list[dict]:
    rows = []
    colonies = [("fit", *c) for c in result.reals] + [("holdout", *c) for c in result.holdouts]
    for role, label, n, real in colonies:
        sims = _predictive_stats(result, n)
        if len(sims) < 2:
            continue
        for name in result.names:
            x = np.array([s[name] for s in sims], dtype=np.float64)
            mean, sd = float(x.mean()), float(x.std(ddof=1))
            sigma = spread_floor(real[name], sd)
            z = (real[name] - mean) / sigma
            below = float((np.sum(x < real[name]) + 0.5 * np.sum(x == real[name])) / x.size)
            rows.append({"role": role, "real": label, "n": n, "statistic": name, "real_value": real[name],
                         "pred_mean": mean, "pred_sd": sd, "sigma": sigma, "z": z, "fraction_below": below,
                         "draws": int(x.size), "verdict": verdict(z)})
    return rows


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


def _corner_figure(result, path: Path) -> None:
    post = result.posterior
    params = result.parameters
    p = len(params)
    rng = np.random.default_rng(0)
    draws = post.draws(min(2000, max(200, post.u.shape[0] // 4)), rng)
    ok = [r for r in result.trials if r["state"] == "ok" and math.isfinite(r["distance"])]
    cloud = np.array([[r["params"][q.key] for q in params] for r in ok]) if ok else np.empty((0, p))
    fig = Figure(figsize=(2.6 * p + 1.0, 2.6 * p + 0.6), layout="constrained")
    axes = fig.subplots(p, p, squeeze=False)
    best = result.best

    def edges(q):
        if q.log:
            return np.geomspace(q.low, q.high, 31)
        return np.linspace(q.low, q.high, 31)

    for i, qi in enumerate(params):
        for j, qj in enumerate(params):
            ax = axes[i, j]
            if j > i:
                ax.set_visible(False)
                continue
            if i == j:
                ax.hist(draws[:, i], bins=edges(qi), color="tab:blue", alpha=0.6, density=True)
                ax.axvspan(post.low[i], post.high[i], color="tab:orange", alpha=0.2,
                           label=f"{post.level:.0%} interval")
                ax.axvline(post.median[i], color="tab:orange", lw=1.2)
                if best is not None:
                    ax.axvline(best["params"][qi.key], color="tab:red", ls="--", lw=1.2, label="best trial")
                ax.set_yticks([])
                ax.set_title(f"{qi.name}: {post.median[i]:.3g} [{post.low[i]:.3g}, {post.high[i]:.3g}]"
                             + ("" if post.determined[i] else "\nnot determined"), fontsize=8)
                if i == 0:
                    ax.legend(fontsize=6)
            else:
                if cloud.size:
                    ax.scatter(cloud[:, j], cloud[:, i], s=6, c="0.6", alpha=0.6, label="trials")
                ax.scatter(draws[:, j], draws[:, i], s=3, c="tab:blue", alpha=0.25, label="posterior")
                if best is not None:
                    ax.scatter([best["params"][qj.key]], [best["params"][qi.key]], s=60, marker="*",
                               c="tab:red", zorder=3)
                ax.set_ylim(qi.low, qi.high)
                if qi.log:
                    ax.set_yscale("log")
            ax.set_xlim(qj.low, qj.high)
            if qj.log:
                ax.set_xscale("log")
            if i == p - 1:
                ax.set_xlabel(qj.key)
            if j == 0 and i > 0:
                ax.set_ylabel(qi.key)
    fig.suptitle(f"posterior from {post.n_trials} trials (ESS {post.ess:.0f})", fontsize=9)
    fig.savefig(path, dpi=110)


def _ppc_figure(result, path: Path, rows: list[dict]) -> None:
    names = result.names
    ncol = min(6, len(names))
    nrow = -(-len(names) // ncol)
    fig = Figure(figsize=(2.7 * ncol, 2.1 * nrow), layout="constrained")
    axes = fig.subplots(nrow, ncol, squeeze=False).ravel()
    for ax in axes[len(names):]:
        ax.set_visible(False)
    by_n = {}
    for ax, name in zip(axes, names):
        for k, n in enumerate(sorted({r["n"] for r in rows})):
            sims = by_n.setdefault(n, _predictive_stats(result, n))
            ax.hist([s[name] for s in sims], bins=15, color=f"C{k}", alpha=0.35, label=f"predictive N={n}")
        for k, r in enumerate(r for r in rows if r["statistic"] == name):
            ax.axvline(r["real_value"], color="k" if r["role"] == "fit" else "tab:red",
                       ls="-" if r["role"] == "fit" else "--", lw=1.2,
                       label=f"{r['role']} {r['real']} z {r['z']:+.1f}")
        ax.set_title(name, fontsize=8)
        ax.tick_params(labelsize=6)
        ax.legend(fontsize=5)
    fig.suptitle(f"posterior-predictive check: {len(result.predictive)} simulations at posterior draws",
                 fontsize=9)
    fig.savefig(path, dpi=100)


def summary_text(result) -> str:
    """The one-screen summary of a calibration."""
    lines = [f"calibration: {len(result.reals)} real colon{'y' if len(result.reals) == 1 else 'ies'} "
             f"({', '.join(f'{lab} N={n}' for lab, n, _ in result.reals)}); fitted "
             f"{', '.join(p.key for p in result.parameters)}",
             f"budget {result.budget} simulations = {result.n_trials} trials x {len(result.seeds)} seeds + "
             f"{result.n_predictive} posterior-predictive; {result.simulated + result.predictive_simulated} "
             f"simulated now, {result.reused} trials reused; "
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
    lines += _inference_lines(result)
    return "\n".join(lines)


def _inference_lines(result) -> list[str]:
    post = result.posterior
    if post is None:
        return ["no intervals: fewer than 4 successful trials, or one seed per trial (no seed-to-seed spread)"]
    lines = [f"{post.level:.0%} intervals (emulated synthetic likelihood over {post.n_trials} trials, "
             f"ESS {post.ess:.0f}):"]
    for row in interval_rows(result):
        how = ("determined" if row["determined"] == "yes" else
               "NOT determined by the data") + f" ({row['range_fraction']:.0%} of the {row['scale']} range)"
        lines.append(f"  {row['parameter']:<26} median {row['median']:.4g}  [{row['low']:.4g}, {row['high']:.4g}]"
                     f"  best {row['best']:.4g}  {how}")
    sens = sensitivity_rows(result)
    first = result.reals[0][0]
    for p in result.parameters:
        rows = sorted((r for r in sens if r["real"] == first), key=lambda r: -r[f"share {p.key}"])[:3]
        lines.append(f"  {p.key} is informed by: "
                     + ", ".join(f"{r['statistic']} ({r[f'share {p.key}']:.0%}, {r[f'd/d {p.key}']:+.1f} "
                                 "spreads per range)" for r in rows))
    rows = ppc_rows(result)
    if result.n_predictive and not rows:
        lines.append("posterior-predictive check: fewer than 2 successful simulations")
    if rows:
        n_draws = rows[0]["draws"]
        lines.append(f"posterior-predictive check ({n_draws} simulations at posterior draws; "
                     "z = (real - predictive mean) / spread):")
        for r in rows:
            lines.append(f"  {r['role']:<7} {r['real']:<10} {r['statistic']:<24} real {r['real_value']:<8.4g} "
                         f"predictive {r['pred_mean']:.4g} +- {r['pred_sd']:.2g}  z {r['z']:+.1f}: {r['verdict']}")
    return lines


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
    for name in ("intervals.csv", "sensitivity.csv", "ppc.csv", "corner.png", "figures/ppc.png"):
        (out / name).unlink(missing_ok=True)  # none of an earlier run's outputs may outlive it
    if result.posterior is not None:
        _write_csv(out / "intervals.csv", interval_rows(result))
        _write_csv(out / "sensitivity.csv", sensitivity_rows(result))
        _corner_figure(result, out / "corner.png")
        written += [out / "intervals.csv", out / "sensitivity.csv", out / "corner.png"]
        rows = ppc_rows(result)
        if rows:
            _write_csv(out / "ppc.csv", rows)
            _ppc_figure(result, figs / "ppc.png", rows)
            written += [out / "ppc.csv", figs / "ppc.png"]
    (out / "summary.txt").write_text(summary_text(result) + "\n")
    return written
