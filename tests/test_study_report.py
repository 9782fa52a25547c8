"""The study report (sessile.study.report): one self-contained HTML page with every figure,
every claim, the settings and the key tables."""
import matplotlib

matplotlib.use("Agg")

import base64  # noqa: E402
import html  # noqa: E402
import re  # noqa: E402

import pandas as pd  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

import study_synthetic as syn  # noqa: E402
import sessile  # noqa: E402
from sessile.study.claims import evaluate_claims  # noqa: E402
from sessile.study.figures import CAPTIONS, FIGURES  # noqa: E402
from sessile.study.report import key_tables, write_report  # noqa: E402

TOML = '[ensemble]\ncolonies = 2\nnote = "a < b & c"\n'


def _tiny_pngs(folder):
    """One small PNG (and an empty PDF) per figure stem: the report only embeds files."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for stem, _ in FIGURES:
        fig = Figure(figsize=(1, 1))
        fig.add_subplot().plot([0, 1], [0, 1])
        png = folder / f"{stem}.png"
        fig.savefig(png, dpi=20)
        (folder / f"{stem}.pdf").write_bytes(b"%PDF-1.4\n")
        paths += [png, folder / f"{stem}.pdf"]
    return paths


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    tables = syn.synthetic_tables()
    claims = evaluate_claims(tables, syn.settings())
    claims.loc[0, "holds"] = False                                 # one failing row for the colouring
    claims.loc[1, "detail"] = "<script>alert(1)</script>"
    figures = _tiny_pngs(out / "figures")
    path = write_report(out, tables, claims, figures, syn.settings(), study_toml=TOML,
                        timings={"simulation": 12.5, "detection": 7.5, "figures": 5.0})
    return path, path.read_text(encoding="utf-8"), claims, figures


def test_the_page_is_self_contained(report):
    path, text, _, _ = report
    assert path.name == "report.html" and text.startswith("<!DOCTYPE html>")
    srcs = re.findall(r'src="([^"]*)"', text)
    assert len(srcs) == len(FIGURES)
    assert all(s.startswith("data:image/png;base64,") for s in srcs)
    hrefs = re.findall(r'href="([^"]*)"', text)
    assert all(h.startswith("#") for h in hrefs), hrefs             # in-page anchors only
    for bad in ("<script", "<link", "url(", "http://", "https://", "<iframe"):
        assert bad not in text.lower()


def test_every_figure_is_embedded_with_its_caption(report):
    _, text, _, figures = report
    for stem, _ in FIGURES:
        assert f'id="{stem}"' in text
        assert html.escape(CAPTIONS[stem]) in text
    png = next(p for p in figures if p.suffix == ".png")
    assert base64.b64encode(png.read_bytes()).decode() in text
    assert "figures/fig5_11_silhouette.pdf" in text


def test_every_claim_is_listed_and_coloured(report):
    _, text, claims, _ = report
    for claim in claims["claim"]:
        assert html.escape(claim) in text
    assert text.count('<tr class="holds">') == int(claims["holds"].sum())
    assert text.count('<tr class="fails">') == int((~claims["holds"]).sum())
    assert f"{int(claims['holds'].sum())} of {len(claims)} claims hold" in text


def test_text_is_escaped_and_metadata_shown(report):
    _, text, _, _ = report
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in text
    assert html.escape(TOML) in text and 'a &lt; b &amp; c' in text
    assert f"sessile {sessile.__version__}" in text
    assert "Timings" in text and "simulation" in text and ">50<" in text      # 12.5 s of 25 s
    assert "nmi_generation" in text


def test_key_tables():
    tables = syn.synthetic_tables()
    keyed = dict(key_tables(tables, syn.settings()))
    assert any(t.startswith("Silhouette index") for t in keyed)
    per_gen = keyed["Colony-level measures: ensemble mean per generation (simulated colonies)"]
    f = tables["frames"][tables["frames"]["source"] == "sim"]
    assert per_gen.loc[9.0, "N"] == pytest.approx(f[f["generation"] == 9]["N"].mean())
    assert per_gen.loc[9.0, "colonies"] == 2


def test_missing_everything_still_writes_a_page(tmp_path):
    path = write_report(tmp_path / "empty", {}, None, [], {}, study_toml="")
    text = path.read_text()
    assert "No claims were evaluated" in text and "No figures were drawn" in text
    claims = evaluate_claims({"frames": pd.DataFrame()}, {})
    assert "0 of" in write_report(tmp_path, {}, claims, [tmp_path / "missing.png"], {}, study_toml="x").read_text()
