"""The study's report: one self-contained HTML page (``DIR/report.html``).

Everything is inside the file: the PNG figures as base64 ``data:`` URIs, the CSS inline, no
script and no external resource, so the page can be mailed to a colleague and opened
anywhere. It holds the title, date and package version, the study file (TOML), the claims
table (rows that hold in green, the others in red), every figure with its caption (the
thesis's caption paraphrased, and what was computed), key tables, and the timings.
"""
from __future__ import annotations

import base64
import datetime
import html
import logging
import math
import os
from pathlib import Path

import numpy as np
import pandas as pd

from .. import __version__
from .claims import at_nearest_generation, normalise_tables
from .figures import CAPTIONS

__all__ = ["write_report", "key_tables"]

log = logging.getLogger(__name__)

_CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 2em auto; max-width: 1100px;
       color: #222; line-height: 1.45; padding: 0 1em; }
h1 { font-size: 1.7em; margin-bottom: 0.2em; } h2 { border-bottom: 1px solid #ccc; margin-top: 2em; }
.meta { color: #555; } pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; font-size: 0.85em; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.6em 0; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.55em; text-align: right; vertical-align: top; }
th { background: #eee; } td.text, th.text { text-align: left; }
tr.holds td.verdict { background: #d9f2d9; color: #135e13; font-weight: bold; }
tr.fails td.verdict { background: #f8d7d7; color: #8a1111; font-weight: bold; }
figure { margin: 1.5em 0; page-break-inside: avoid; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #333; margin-top: 0.3em; } .small { font-size: 0.8em; color: #666; }
nav a { margin-right: 0.8em; }
"""

#: Columns of the per-generation table of colony-level measures.
_FRAME_SUMMARY = ("N", "contact_number_mean", "bulk_contact_number_mean", "contact_angle_mean", "parallel_fraction",
                  "S", "C2_zero_crossing", "packing_fraction_mean", "bulk_packing_fraction_mean", "bulk_S_r",
                  "edge_S_r", "colony_radius")


def _e(text) -> str:
    return html.escape(str(text), quote=True)


def _fmt(value) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    try:
        x = float(value)
    except (TypeError, ValueError):
        return str(value)
    if math.isnan(x):
        return "NaN"
    return f"{x:.4g}"


def _claims_html(claims: pd.DataFrame | None) -> str:
    if claims is None or len(claims) == 0:
        return "<p>No claims were evaluated.</p>"
    n_hold = int(claims["holds"].astype(bool).sum())
    from .claims import REPORTED

    n_reported = int(claims["expected"].astype(str).str.startswith(REPORTED).sum()) if "expected" in claims else 0
    # reported rows (the optional sections') are no thesis claims: say how many are counted
    reported = (f" Of the {len(claims)}, {n_reported} are reported, not tuned (their <i>expected</i> says so): "
                "measured, with no parameter fitted to them." if n_reported else "")
    rows = []
    for _, c in claims.iterrows():
        holds = bool(c.get("holds", False))
        rows.append(f'<tr class="{"holds" if holds else "fails"}"><td class="text">{_e(c.get("claim", ""))}</td>'
                    f'<td>{_e(_fmt(c.get("value")))}</td><td class="text">{_e(c.get("expected", ""))}</td>'
                    f'<td class="verdict">{"holds" if holds else "does not hold"}</td>'
                    f'<td class="text small">{_e(c.get("detail", ""))}</td></tr>')
    return (f"<p>{n_hold} of {len(claims)} claims hold. <code>holds</code> is computed from the tables by the "
            f"rule in <i>expected</i>; a claim without data does not hold, and <i>detail</i> says why.{reported}</p>"
            '<table><tr><th class="text">claim</th><th>value</th><th class="text">expected</th><th>holds</th>'
            f'<th class="text">detail</th></tr>{"".join(rows)}</table>')


def _figures_html(figures) -> str:
    pngs = [Path(p) for p in (figures or []) if Path(p).suffix.lower() == ".png"]
    if not pngs:
        return "<p>No figures were drawn.</p>"
    parts = []
    for path in pngs:
        stem = path.stem
        try:
            data = base64.b64encode(path.read_bytes()).decode("ascii")
        except OSError as exc:
            parts.append(f"<p>{_e(stem)}: could not be read ({_e(exc)}).</p>")
            continue
        caption = CAPTIONS.get(stem, stem)
        pdf = path.with_suffix(".pdf")
        also = f" PDF: <code>figures/{_e(pdf.name)}</code>." if pdf.is_file() else ""
        parts.append(f'<figure id="{_e(stem)}"><img alt="{_e(stem)}" src="data:image/png;base64,{data}">'
                     f"<figcaption><b>{_e(stem)}</b>. {_e(caption)}{also}</figcaption></figure>")
    return "".join(parts)


def key_tables(tables: dict, settings: dict) -> list[tuple[str, pd.DataFrame]]:
    """(title, DataFrame) of the report's key tables, from what is present: per-generation
    ensemble means of the colony-level measures, silhouette and S_sigma against c_t at the NMI
    generation, mean domain sizes of the real colonies and of their simulated matches, the
    colonies, real colonies and matches."""
    out = []
    tables = normalise_tables(tables)
    frames = tables.get("frames")
    if frames is not None and len(frames) and {"source", "generation"} <= set(frames.columns):
        sim = frames[frames["source"] == "sim"]
        cols = [c for c in _FRAME_SUMMARY if c in sim.columns]
        if len(sim) and cols:
            g = sim["generation"].astype(float).round(3)
            summary = sim.groupby(g)[cols].mean()
            summary.insert(0, "colonies", sim.groupby(g)["colony"].nunique())
            out.append(("Colony-level measures: ensemble mean per generation (simulated colonies)", summary))
        real = frames[frames["source"] != "sim"]
        if len(real):
            out.append(("Colony-level measures of the real colonies",
                        real[[c for c in ("colony", "generation", *cols) if c in real.columns]].set_index("colony")))
    parts = tables.get("partitions")
    g9 = float(settings.get("nmi_generation", 9))
    if parts is not None and len(parts) and {"analysis", "mapping", "ct", "generation"} <= set(parts.columns):
        sweep = parts[(parts["analysis"] == "sweep") & (parts.get("source", "sim") == "sim")]
        if len(sweep):
            at = at_nearest_generation(sweep, g9)
            for col, title in (("silhouette_mean", "Silhouette index C"),
                               ("S_sigma_mean", "Domain nematic order S_σ"),
                               ("domain_size_mean", "Mean domain size N_σ [cells]")):
                if col in at.columns:
                    pivot = at.pivot_table(index="ct", columns="mapping", values=col, aggfunc="mean")
                    out.append((f"{title} against c_t at generation ≈ {g9:g} (sweep, ensemble mean)", pivot))
    ds = tables.get("domain_sizes")
    if ds is not None and len(ds) and {"analysis", "source", "ct", "size"} <= set(ds.columns):
        match = ds[ds["analysis"] == "match"]
        if len(match):
            who = np.where(match["source"] == "sim", "sim", match["colony"].astype(str))
            pivot = match.assign(colony_=who).pivot_table(index="ct", columns="colony_", values="size",
                                                          aggfunc="mean")
            pivot.columns.name = None
            out.append(("Mean domain size [cells] of the real colonies and their simulated matches ('match', linear)",
                        pivot))
    for name, title in (("colonies", "Simulated colonies"), ("reals", "Real colonies"),
                        ("matches", "Simulated frames matched to the real colonies")):
        t = tables.get(name)
        if t is not None and len(t):
            out.append((title, t))
    return out


def _table_html(df: pd.DataFrame) -> str:
    return df.to_html(float_format=lambda x: f"{x:.4g}", na_rep="NaN", border=0, escape=True, max_rows=60)


def _timings_html(timings: dict | None) -> str:
    if not timings:
        return ""
    items = []
    for key, value in timings.items():
        try:
            items.append((str(key), float(value)))
        except (TypeError, ValueError):
            items.append((str(key), math.nan))
    total = sum(v for _, v in items if math.isfinite(v))
    rows = "".join(f'<tr><td class="text">{_e(k)}</td><td>{_fmt(v)}</td>'
                   f'<td>{_fmt(100 * v / total) if total > 0 and math.isfinite(v) else ""}</td></tr>' for k, v in items)
    return ('<h2 id="timings">Timings</h2><table><tr><th class="text">step</th><th>seconds</th><th>% of the listed '
            f"total</th></tr>{rows}</table>")


def write_report(out_dir, tables: dict, claims: pd.DataFrame | None, figures, settings: dict, *, study_toml: str,
                 timings: dict | None = None) -> Path:
    """Write ``out_dir/report.html`` and return its path.

    Parameters
    ----------
    out_dir : the study folder (created if missing).
    tables : {name: DataFrame} of :mod:`sessile.study.tables` (for the key tables).
    claims : the table of :func:`sessile.study.claims.evaluate_claims`.
    figures : paths from :func:`sessile.study.figures.draw_figures`; the PNGs are embedded
        (base64), PDFs are named in the captions.
    settings : the study's settings (shown as a table; ``nmi_generation`` picks the sweep).
    study_toml : the study file as TOML, shown verbatim.
    timings : {step: seconds}, shown as a breakdown when given.

    The page is written atomically (a temporary file renamed over the old page).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    settings = dict(settings or {})
    settings_rows = "".join(f'<tr><td class="text">{_e(k)}</td><td class="text">{_e(v)}</td></tr>'
                            for k, v in settings.items())
    tables_html = "".join(f"<h3>{_e(title)}</h3>{_table_html(df)}" for title, df in key_tables(tables, settings))
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>sessile study: microdomains of growing E. coli colonies (thesis chapter 5)</title>
<style>{_CSS}</style></head>
<body>
<h1>sessile study: thesis chapter 5 from one command</h1>
<p class="meta">{_e(now)} · sessile {_e(__version__)} · folder <code>{_e(out.resolve().name)}</code></p>
<nav><a href="#claims">Claims</a><a href="#figures">Figures</a><a href="#tables">Tables</a>
<a href="#settings">Settings</a>{'<a href="#timings">Timings</a>' if timings else ''}</nav>
<p>Ensembles of simulated colonies are grown and analysed at every half generation; their microdomains are
found by signed community detection on the contact network, and compared with the real colonies. Lengths are in
cell diameters d, time in generations g = tα/ln 2 (doubling times). Figures show the ensemble mean, with the
standard deviation across colonies as bands or error bars. The tables behind every figure are in
<code>tables/</code>; <code>sessile study DIR --redraw</code> redraws this page from them.</p>
<h2 id="claims">Claims</h2>{_claims_html(claims)}
<h2 id="figures">Figures</h2>{_figures_html(figures)}
<h2 id="tables">Tables</h2>{tables_html or "<p>No tables.</p>"}
<h2 id="settings">Settings</h2><table>{settings_rows}</table>
<h3>Study file</h3><pre>{_e(study_toml or "")}</pre>
{_timings_html(timings)}
</body></html>
"""
    path = out / "report.html"
    tmp = out / f".report.html.{os.getpid()}.tmp"
    tmp.write_text(page, encoding="utf-8")
    os.replace(tmp, path)
    log.info("wrote %s (%.1f MB)", path, path.stat().st_size / 1e6)
    return path
