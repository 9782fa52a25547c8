"""The analysis pipeline: analyze_colony's tables against direct references, and write_outputs."""
from __future__ import annotations

import itertools
import json

import h5py
import numpy as np
import pandas as pd
import pytest

from reference.naive_measures import naive_enclosing_circle, naive_nematic_order, naive_silhouette
from sessile.reporting import pipeline
from sessile.analysis.detection.communities import detect_communities
from sessile.analysis.network.contacts import contact_network
from sessile.reporting.report import read_domains_h5
from sessile.reporting.pipeline import analyze_colony, representative_ct
from sessile.viz.report import write_outputs
from sessile.viz.report import consensus_image
from sessile.analysis.detection.similarity import consensus_matrix, consensus_order, nmi
from sessile.reporting.summary import mean_pairwise_nmi
from sessile.analysis.synthetic import planted_domains
from sessile.colony import Colony
from sessile.config import AnalysisConfig, load_config
from sessile.errors import InputError


@pytest.fixture(scope="module")
def small():
    """~90 cells in 3 x 3 small planted patches with orientation noise, analysed once."""
    colony, labels = planted_domains(n_side=3, patch_size=5.0, angle_noise=0.12, seed=3)
    config = AnalysisConfig(mappings=["heaviside", "signum", "linear"], ct=[0.9, 0.96], repeats=3, seed=5,
                            bulk_margin=4.0)
    return colony, labels, config, analyze_colony(colony, config)


def test_planted_domains_are_recovered_by_every_mapping():
    colony, labels = planted_domains(n_side=3, patch_size=8.0, angle_noise=0.02, seed=0)
    res = analyze_colony(colony, AnalysisConfig(mappings=["heaviside", "signum", "linear"], ct=[0.9], repeats=3))
    assert set(res.summary["mapping"]) == {"heaviside", "signum", "linear"}
    assert (res.summary["n_domains_mean"] == 9).all()
    assert (res.summary["S_sigma_mean"] > 0.99).all()
    assert (res.summary["nmi_mean"] == 1.0).all()
    for (_, _), parts in res.partitions.items():
        for p in parts:
            assert nmi(p.membership, labels) == pytest.approx(1.0)


def test_domains_table_is_long_form_with_every_cell_mapping_ct_and_repeat(small):
    colony, _, config, res = small
    d = res.domains
    assert list(d.columns[:6]) == ["mapping", "ct", "repeat", "seed", "id", "domain"]
    assert len(d) == colony.n * 3 * 2 * 3
    for (mapping, ct), parts in res.partitions.items():
        for p in parts:
            rows = d[(d["mapping"] == mapping) & (d["ct"] == ct) & (d["repeat"] == p.repeat)]
            np.testing.assert_array_equal(rows["id"].to_numpy(), colony.id)
            np.testing.assert_array_equal(rows["domain"].to_numpy(), p.membership)
            assert (rows["seed"] == config.seed + p.repeat).all()


def test_partitions_are_those_of_detect_communities_on_one_network(small):
    colony, _, config, res = small
    net = contact_network(colony, config.contact_distance)
    for (mapping, ct), parts in res.partitions.items():
        direct = detect_communities(net, mapping, ct, repeats=config.repeats, seed=config.seed)
        for a, b in zip(parts, direct):
            np.testing.assert_array_equal(a.membership, b.membership)
            assert a.quality == pytest.approx(b.quality)


def test_repeat_measures_match_naive_references(small):
    colony, _, _, res = small
    net = res.network
    assert len(res.repeats) == 3 * 2 * 3
    for row in res.repeats.itertuples():
        m = res.partitions[(row.mapping, row.ct)][row.repeat].membership
        doms = np.unique(m)
        sizes = np.array([np.sum(m == k) for k in doms])
        assert row.n_domains == len(doms)
        assert row.domain_size == pytest.approx(colony.n / len(doms))
        s_each = np.array([naive_nematic_order(colony.u[m == k]) for k in doms])
        assert row.S_sigma == pytest.approx(np.sum(sizes * s_each) / sizes.sum(), abs=1e-9)
        assert max(sizes) <= 40
        radii = np.array([naive_enclosing_circle(colony.x[m == k])[2] for k in doms])
        assert row.r_sigma == pytest.approx(np.sum(sizes * radii) / sizes.sum(), rel=1e-7)
        c, _ = naive_silhouette(colony.u, m, net.i, net.j)
        assert row.silhouette == pytest.approx(c, abs=1e-9)


def test_summary_aggregates_repeats_and_adds_colony_columns(small):
    colony, _, _, res = small
    s = res.summary
    assert len(s) == 6
    for row in s.itertuples():
        reps = res.repeats[(res.repeats["mapping"] == row.mapping) & (res.repeats["ct"] == row.ct)]
        for col in ("n_domains", "domain_size", "r_sigma", "S_sigma", "silhouette", "quality"):
            assert getattr(row, f"{col}_mean") == pytest.approx(reps[col].mean())
            assert getattr(row, f"{col}_std") == pytest.approx(reps[col].std(ddof=0), abs=1e-12)
        parts = res.partitions[(row.mapping, row.ct)]
        pairs = [nmi(a.membership, b.membership) for a, b in itertools.combinations(parts, 2)]
        assert row.nmi_mean == pytest.approx(np.mean(pairs))
    assert (s["N"] == colony.n).all()
    assert s["contact_number_mean"].iloc[0] == pytest.approx(2 * res.network.n_edges / colony.n)
    assert s["S"].iloc[0] == pytest.approx(naive_nematic_order(colony.u))
    assert (s["bulk_margin"] == 4.0).all() and s["n_bulk"].iloc[0] == res.measures.contacts.bulk.sum() > 0
    assert np.isfinite(s["C2_zero_crossing"].iloc[0])
    assert s["C2_zero_crossing"].iloc[0] == res.measures.pair_correlation.zero_crossing
    heav = s[s["mapping"] == "heaviside"]
    assert (heav["algorithm"] == "components").all() and (heav["n_domains_std"] == 0).all()


def test_mean_pairwise_nmi_equals_mean_of_similarity_nmi():
    rng = np.random.default_rng(0)
    n = 500
    parts = [rng.integers(0, 6, n), rng.integers(0, 300, n), np.zeros(n, int), np.zeros(n, int) + 7]
    base = rng.integers(0, 40, n)
    parts += [base, base.copy(), (base + 3) % 40, np.where(rng.random(n) < 0.1, 0, base)]
    expected = np.mean([nmi(a, b) for a, b in itertools.combinations(parts, 2)])
    assert mean_pairwise_nmi(parts) == pytest.approx(expected, rel=1e-12)
    assert mean_pairwise_nmi(parts[:1]) != mean_pairwise_nmi(parts[:1])  # NaN for one partition
    assert mean_pairwise_nmi([np.zeros(4, int), np.zeros(4, int)]) == 1.0


def test_network_is_built_once_per_colony(small, monkeypatch):
    colony, _, config, _ = small
    calls = []
    real = pipeline.contact_network

    def counting(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(pipeline, "contact_network", counting)
    analyze_colony(colony, config)
    assert len(calls) == 1


def test_consensus_image_is_the_ordered_matrix_or_its_block_means():
    rng = np.random.default_rng(1)
    parts = [rng.integers(0, 5, 37) for _ in range(4)]
    matrix = consensus_matrix(parts)
    order = consensus_order(matrix)
    dense = matrix.toarray()[np.ix_(order, order)]
    np.testing.assert_allclose(consensus_image(matrix, order, max_size=100), dense)
    image = consensus_image(matrix, order, max_size=5)
    block = np.arange(37) * 5 // 37
    expected = np.array([[dense[np.ix_(block == a, block == b)].mean() for b in range(5)] for a in range(5)])
    np.testing.assert_allclose(image, expected)


def test_representative_ct_prefers_096():
    assert representative_ct([0.5, 0.96, 0.99]) == 0.96
    assert representative_ct([0.7, 0.8]) == 0.8
    assert representative_ct([0.5, 0.55, 0.95]) == 0.95  # a sweep 0.5:0.99:0.05


def test_bad_input_raises_input_error():
    colony, _ = planted_domains(n_side=2, patch_size=4.0, seed=0)
    with pytest.raises(InputError, match="mapping: unknown mapping 'nope'"):
        analyze_colony(colony, AnalysisConfig(mappings=["nope"]))
    x = colony.x.copy()
    x[2, 1] = np.nan
    with pytest.raises(InputError, match=r"Colony.x: non-finite value at cell index 2"):
        analyze_colony(Colony(x=x, u=colony.u, length=colony.length))
    with pytest.raises(InputError, match="no cells"):
        analyze_colony(colony.subset(np.zeros(colony.n, bool)))
    with pytest.raises(InputError, match="config"):
        analyze_colony(colony, {"ct": [0.9]})


def test_isolated_cells_and_no_contacts_are_analysed():
    colony = Colony(x=[[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]], u=[[1, 0], [0, 1], [1, 1]], length=[3.0, 3.0, 2.0])
    res = analyze_colony(colony, AnalysisConfig(mappings=["linear", "heaviside"], ct=[0.9], repeats=2))
    assert res.network.n_edges == 0
    assert (res.summary["n_domains_mean"] == 3).all()
    assert (res.summary["silhouette_mean"] == -1).all()  # singleton domains (MODEL-NOTES)


def test_write_outputs_writes_tables_config_and_figures(small, tmp_path):
    colony, _, config, res = small
    paths = write_outputs(res, tmp_path / "out")
    out = tmp_path / "out"
    assert not (out / "domains.csv").exists()          # only on request
    with h5py.File(out / "domains.h5", "r") as f:      # (repeats, N) per (mapping, c_t), one line to read
        assert f["linear/0.96"][()].shape == (3, colony.n) and f["linear/0.96"].dtype == np.int32
        np.testing.assert_array_equal(f["id"][()], colony.id)
        for (name, ct), parts in res.partitions.items():
            np.testing.assert_array_equal(f[f"{name}/{ct:g}"][()], res.memberships(name, ct))
            assert list(f[f"{name}/{ct:g}"].attrs["seed"]) == [p.seed for p in parts]
    pd.testing.assert_frame_equal(read_domains_h5(out / "domains.h5"), res.domains.astype({"mapping": object}),
                                  check_dtype=False)
    summary = pd.read_csv(out / "summary.csv")
    pd.testing.assert_frame_equal(summary, res.summary.reset_index(drop=True), check_dtype=False,
                                  check_categorical=False)
    reread = load_config(out / "config.toml").analysis
    assert reread.mappings == ["heaviside", "signum", "linear"] and reread.ct == [0.9, 0.96]
    assert reread.repeats == 3 and reread.seed == 5 and reread.bulk_margin == 4.0
    figures = {p.name for p in paths if p.parent.name == "figures"}
    stems = ["colony_orientation", "g_r", "c2_r", "s_r", "eta_r", "contact_angle", "summary_S_sigma",
             "summary_silhouette", "summary_domain_size"]
    stems += [f"{kind}_{m}_ct0.96" for kind in ("colony_domains", "consensus")
              for m in ("heaviside", "signum", "linear")]
    for stem in stems:
        assert f"{stem}.png" in figures and f"{stem}.pdf" not in figures, stem
        assert (out / "figures" / f"{stem}.png").stat().st_size > 1000
    run = json.loads((out / "run.json").read_text())
    assert run["representative_ct"] == 0.96 and "detection" in run["timings_s"]


def test_write_outputs_csv_pdf_and_no_figures_on_request(small, tmp_path):
    colony, _, config, res = small
    config1 = res.config.model_copy(update={"mappings": ["linear"], "ct": [0.96]})
    one = analyze_colony(colony, config1)
    write_outputs(one, tmp_path / "a", csv=True, pdf=True)
    domains = pd.read_csv(tmp_path / "a" / "domains.csv")
    assert len(domains) == len(one.domains) and {"mapping", "ct", "repeat", "id", "domain"} <= set(domains)
    assert (tmp_path / "a" / "figures" / "g_r.pdf").read_bytes()[:4] == b"%PDF"
    paths = write_outputs(one, tmp_path / "b", figures=False)
    assert not (tmp_path / "b" / "figures").exists() and (tmp_path / "b" / "COMPLETE").is_file()
    assert {p.name for p in paths} == {"domains.h5", "repeats.csv", "summary.csv", "config.toml", "run.json"}


def test_figures_drawn_in_two_processes_equal_those_drawn_in_one(small, tmp_path):
    """The forked figure process writes the same files, byte for byte, as drawing them here."""
    _, _, _, res = small
    one = write_outputs(res, tmp_path / "one", processes=1)
    two = write_outputs(res, tmp_path / "two", processes=2)
    assert [p.relative_to(tmp_path / "one") for p in one] == [p.relative_to(tmp_path / "two") for p in two]
    pngs = [p for p in one if p.suffix == ".png"]
    assert len(pngs) >= 8
    for p in pngs:
        assert p.read_bytes() == (tmp_path / "two" / p.relative_to(tmp_path / "one")).read_bytes(), p.name
    assert not [p for p in (tmp_path / "two").rglob(".*tmp*")]
    with pytest.raises(InputError, match="processes"):
        write_outputs(res, tmp_path / "three", processes=0)


def test_a_failed_figure_process_is_redrawn_here(small, tmp_path, monkeypatch):
    from sessile.reporting import report

    _, _, _, res = small
    real = report._fork

    def failing(work):
        return real(lambda: (_ for _ in ()).throw(RuntimeError("child dies")))

    monkeypatch.setattr(report, "_fork", failing)
    paths = write_outputs(res, tmp_path / "out", processes=2)
    pngs = [p for p in paths if p.suffix == ".png"]
    assert len(pngs) >= 8 and all(p.stat().st_size > 1000 for p in pngs)
    assert (tmp_path / "out" / "COMPLETE").is_file()


def test_the_data_writer_draws_only_the_figures_it_is_given(small, tmp_path):
    """sessile.reporting.report draws nothing itself; sessile.write_outputs is the full writer."""
    import subprocess
    import sys

    import sessile
    from sessile.reporting import report
    from sessile.viz import report as viz_report

    _, _, _, res = small
    assert sessile.write_outputs is viz_report.write_outputs
    paths = report.write_outputs(res, tmp_path / "data")
    assert not [p for p in paths if p.suffix == ".png"] and (tmp_path / "data" / "COMPLETE").is_file()
    with pytest.raises(InputError, match="figures"):
        report.write_outputs(res, tmp_path / "x", figures=True)
    code = ("import sys, sessile.reporting.pipeline, sessile.reporting.report, sessile.analysis.measures.packing; "
            "print(sorted(m for m in sys.modules if m.startswith('sessile.viz')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_parallel_workers_give_the_same_partitions(small):
    colony, _, config, res = small
    par = analyze_colony(colony, res.config, workers=2)
    assert par.partitions.keys() == res.partitions.keys()
    for key, parts in res.partitions.items():
        for a, b in zip(parts, par.partitions[key]):
            np.testing.assert_array_equal(a.membership, b.membership)
    pd.testing.assert_frame_equal(par.summary, res.summary)
    with pytest.raises(InputError, match="workers"):
        analyze_colony(colony, res.config, workers=0)


def test_resampled_network_test_is_reported_per_mapping_and_ct():
    from sessile.analysis.network.contacts import contact_network
    from sessile.analysis.detection.resampling import resampled_network_test
    from sessile.analysis.synthetic import planted_domains
    from sessile.config import AnalysisConfig

    colony, _ = planted_domains(n_side=2, seed=3)
    cfg = AnalysisConfig(mappings=["linear"], ct=[0.9, 0.96], repeats=2, resamples=3, seed=5)
    result = analyze_colony(colony, cfg)
    summary = result.summary.set_index(["mapping", "ct"])
    direct = resampled_network_test(contact_network(colony), "linear", 0.96, n_resamples=3, repeats=1, seed=5)
    row = summary.loc[("linear", 0.96)]
    assert row["resamples"] == 3
    assert row["resample_observed_size_mean"] == pytest.approx(direct.observed_mean)
    assert row["resample_permuted_size_mean"] == pytest.approx(direct.resampled_mean)
    assert row["resample_p"] == pytest.approx(direct.pvalue, nan_ok=True)
    # planted patches are orientationally ordered: permuting the angles breaks the domains up
    assert row["resample_observed_size_mean"] > row["resample_permuted_size_mean"]


def test_domains_h5_names_close_ct_values_apart(tmp_path):
    colony, _ = planted_domains(n_side=2, patch_size=6.0, seed=1)
    res = analyze_colony(colony, AnalysisConfig(mappings=["heaviside"], ct=[0.9, 0.9000001], repeats=1))
    write_outputs(res, tmp_path / "out", figures=False)
    with h5py.File(tmp_path / "out" / "domains.h5", "r") as f:
        assert list(f.attrs["datasets"]) == ["heaviside/0.9", "heaviside/0.9000001"]
