"""The chapter 5 figures (sessile.study.figures): every file is written from the synthetic
study; missing tables and files give "no data" figures, never an exception."""
import matplotlib

matplotlib.use("Agg")

import math  # noqa: E402

import matplotlib.image as mpimg  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

import study_synthetic as syn  # noqa: E402
from sessile.study import figures as figs  # noqa: E402
from sessile.study.figures import FIGURES, draw_figures, figure_paths  # noqa: E402

STEMS = ["fig5_01_colonies", "fig5_02_growth_synchrony", "fig5_03_packing_fraction", "fig5_04_radial_order",
         "fig5_05_contacts", "fig5_06_radial_distribution", "fig5_07_domains", "fig5_08_nmi", "fig5_09_consensus",
         "fig5_10_nematic_order", "fig5_11_silhouette", "fig5_12_c2", "fig5_13_domain_size", "fig5_14_correlation",
         "fig5_15_size_distribution", "fig5_16_size_distributions_ct"]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    folder = tmp_path_factory.mktemp("synthetic")
    return syn.synthetic_tables(), syn.synthetic_files(folder)


def _no_data_stems(caplog) -> set[str]:
    return {r.args[0] for r in caplog.records if r.name == "sessile.study.figures" and "no data" in r.msg}


@pytest.mark.slow  # among the slowest of the suite: `pytest -m 'not slow'` skips them
def test_every_figure_is_written_with_data(study, tmp_path, caplog):
    tables, files = study
    caplog.set_level("INFO", logger="sessile.study.figures")
    paths = draw_figures(tables, tmp_path, syn.settings(), **files)
    assert [s for s, _ in FIGURES] == STEMS
    assert paths == figure_paths(tmp_path)
    assert [p.name for p in paths] == [f"{s}.{e}" for s in STEMS for e in ("png", "pdf")]
    for p in paths:
        assert p.is_file() and p.stat().st_size > 1000, p
        if p.suffix == ".pdf":
            assert p.read_bytes().startswith(b"%PDF")
    img = mpimg.imread(paths[0])
    assert img.shape[0] > 200 and img.shape[1] > 600          # three colony panels side by side
    warnings = [r for r in caplog.records if r.levelname == "WARNING"]
    assert not warnings, [r.getMessage() for r in warnings]
    assert not _no_data_stems(caplog)
    # nor a panel: a figure drawn with data may still note "no data" in one of its axes
    ctx = figs._Context(tables=tables, settings=syn.settings(), **files)
    for stem, draw in FIGURES:
        fig, _ = figs.build_figure(stem, draw, ctx)
        notes = [t.get_text() for ax in fig.axes for t in ax.texts if t.get_text().startswith("no data")]
        assert not notes, (stem, notes)
        plt.close(fig)
    colonies, _ = figs.build_figure("fig5_01_colonies", figs.fig_colonies, ctx)
    assert [ax.get_title() for ax in colonies.axes[:3]] == [f"g = {g}, N = {syn.DRAWN_CELLS}" for g in (7, 9, 11)]


def test_no_tables_and_no_files_give_a_no_data_figure_each(tmp_path, caplog):
    caplog.set_level("INFO", logger="sessile.study.figures")
    paths = draw_figures({}, tmp_path, {}, pdf=False)
    assert len(paths) == 16 and all(p.suffix == ".png" and p.is_file() for p in paths)
    assert not list((tmp_path / "figures").glob("*.pdf"))
    assert _no_data_stems(caplog) == set(STEMS)
    assert not [r for r in caplog.records if r.levelname == "WARNING"]


def _blank(tables, files, caplog) -> set[str]:
    """Build (not render) every figure; the stems that came out as "no data" figures."""
    ctx = figs._Context(tables=tables, settings=syn.settings(), **files)
    blank = set()
    for stem, draw in FIGURES:
        _, note = figs.build_figure(stem, draw, ctx)
        if note is not None:
            blank.add(stem)
    assert not [r for r in caplog.records if r.levelname == "WARNING"], caplog.text
    return blank


BLANKED_BY = {"growth": {"fig5_02_growth_synchrony"},  # Fig 5.1 reads its frames from the trajectory
              "frames": {"fig5_12_c2", "fig5_14_correlation"},
              "partitions": {"fig5_10_nematic_order", "fig5_11_silhouette", "fig5_13_domain_size",
                             "fig5_14_correlation"},
              "profiles": {"fig5_03_packing_fraction", "fig5_04_radial_order", "fig5_06_radial_distribution",
                           "fig5_12_c2"},
              "distributions": {"fig5_05_contacts"}, "domain_sizes": {"fig5_16_size_distributions_ct"},
              "nmi": {"fig5_08_nmi"}, "memberships": {"fig5_07_domains"}, "matches": set()}


@pytest.mark.parametrize("drop", [("growth", "nmi", "memberships"), ("frames", "distributions"),
                                  ("partitions", "domain_sizes"), ("profiles", "matches")], ids=str)
def test_missing_tables_only_blank_their_figures(study, caplog, drop):
    tables, files = study
    partial = {k: v for k, v in tables.items() if k not in drop}
    partial["repeats"] = pd.DataFrame()                       # an empty table, as read_tables gives it
    assert _blank(partial, files, caplog) == set().union(*(BLANKED_BY[d] for d in drop))


def test_no_files_blank_the_drawings_only(study, caplog):
    tables, _ = study
    assert _blank(tables, {}, caplog) == {"fig5_01_colonies", "fig5_07_domains", "fig5_09_consensus"}


def test_bad_files_and_consensus_keys_do_not_raise(study, tmp_path, caplog):
    tables, _ = study
    files = {"trajectories": {0: tmp_path / "nope.h5"}, "real_colonies": {"k12_f88": tmp_path / "nope.h5"},
             "consensus": {"bad key": np.eye(3)}}
    # the colony panels carry the error; a consensus key that does not parse blanks Fig 5.9
    assert _blank(tables, files, caplog) == {"fig5_09_consensus"}
    fig, note = figs.build_figure("fig5_01_colonies", figs.fig_colonies,
                                  figs._Context(tables=tables, settings=syn.settings(), **files))
    assert note is None
    assert any("no data" in t.get_text() for ax in fig.axes for t in ax.texts)


def test_growth_deviation_against_a_direct_fit():
    g = np.arange(0, 6, 0.5)
    n = np.round(2 * 2 ** g * (1 + 0.1 * np.sin(2 * np.pi * g)))
    dev = figs.growth_deviation(pd.DataFrame({"colony": 0, "generation": g, "N": n}))
    a = math.exp(np.mean(np.log(n) - g * math.log(2)))
    np.testing.assert_allclose(dev["rel"], n / (a * 2 ** g) - 1)


def test_histogram_box_stats():
    st = figs.histogram_box_stats([-0.5, 0.5, 1.5, 2.5], [0.5, 1.5, 2.5, 3.5], [0, 1, 2, 1], discrete=True)
    values = np.array([1, 2, 2, 3])
    assert st["med"] == 2 and st["q1"] == 1 and st["q3"] == 2     # the values at the quartiles
    assert st["whislo"] == values.min() and st["whishi"] == values.max()
    st = figs.histogram_box_stats([0, 0.5], [0.5, 1.0], [1, 1], discrete=False)
    assert st["med"] == pytest.approx(0.5) and st["q1"] == pytest.approx(0.25) and st["q3"] == pytest.approx(0.75)
    assert figs.histogram_box_stats([0], [1], [0], discrete=True) is None


def test_correlation_matrix_is_pearson_of_ensemble_series(study):
    tables, _ = study
    ctx = figs._Context(tables=tables, settings=syn.settings())
    mat, ct = figs.correlation_matrix(ctx)
    assert ct == 0.96
    assert list(mat.index)[:2] == ["C2 zero crossing", "r_σ heaviside"]
    np.testing.assert_allclose(np.diag(mat.to_numpy(float)), 1.0)
    f = tables["frames"][tables["frames"]["source"] == "sim"]
    c2 = f.groupby("generation")["C2_zero_crossing"].mean()
    p = tables["partitions"]
    p = p[(p["analysis"] == "series") & (p["mapping"] == "linear") & (p["ct"] == 0.96)]
    rs = p.groupby("generation")["r_sigma_mean"].mean()
    assert mat.loc["C2 zero crossing", "r_σ linear"] == pytest.approx(np.corrcoef(c2, rs)[0, 1])


def test_box_whiskers_end_at_data_inside_the_fences():
    # values 0 (x4), 1 (x4), 5 (x1): q1 = 0, q3 = 1, upper fence 2.5 -> whisker at 1, not 2.5 or 5
    st = figs.histogram_box_stats(np.arange(6) - 0.5, np.arange(6) + 0.5, [4, 4, 0, 0, 0, 1], discrete=True)
    assert (st["q1"], st["q3"], st["whislo"], st["whishi"]) == (0, 1, 0, 1)


def test_sparse_edge_shells_are_left_out():
    # r = 5 is reached by one colony of three; colony 1's shell at r = 3 holds one cell
    rows = pd.DataFrame({"colony": ["0", "0", "0", "1", "1", "2", "2"], "r": [1, 3, 5, 1, 3, 1, 3],
                         "count": [10, 10, 10, 10, 1, 10, 10], "value": [0.6, 0.6, 1.0, 0.6, 0.0, 0.6, 0.6]})
    kept = figs._well_sampled(rows)
    assert sorted(zip(kept["colony"], kept["r"])) == [("0", 1), ("0", 3), ("1", 1), ("2", 1), ("2", 3)]
