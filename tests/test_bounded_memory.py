"""Analysis in bounded memory: the consensus matrix is built on at most CONSENSUS_CELLS cells
(the central window of a large colony), and a colony whose low-c_t domain spans it analyses
in far less than the N^2 memory of a full consensus."""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from sessile.analysis.detection.similarity import (
    CONSENSUS_CELLS, consensus_matrix, consensus_order, consensus_window,
)
from sessile.analysis.geometry import centre_of_mass
from sessile.analysis.synthetic import patches_for_cells, planted_domains
from sessile.config import AnalysisConfig
from sessile.errors import InputError
from sessile.reporting.pipeline import analyze_colony
from sessile.viz.report import analysis_figures


def _naive_consensus(memberships):
    """Dense O(R K^2) reference: the fraction of rows in which two columns carry equal labels."""
    m = np.asarray(memberships)
    return np.mean(m[:, :, None] == m[:, None, :], axis=0)


@pytest.fixture(scope="module")
def large():
    """~3,900 cells (above CONSENSUS_CELLS) at c_t = 0.05, where one domain spans the colony."""
    colony, _ = planted_domains(n_side=patches_for_cells(4000), patch_size=8.0, angle_noise=0.15, seed=0)
    assert colony.n > CONSENSUS_CELLS
    config = AnalysisConfig(mappings=["linear", "signum"], ct=[0.05], repeats=3, seed=2)
    return colony, analyze_colony(colony, config)


def test_consensus_of_a_large_colony_is_the_central_window_with_bounded_entries(large):
    colony, res = large
    k = CONSENSUS_CELLS
    cells = res.consensus_cells
    assert cells.shape == (k,) and cells.dtype == np.int64 and np.all(np.diff(cells) > 0)
    # the window is the k cells nearest the centre of mass: none outside is nearer than any inside
    d = np.hypot(*(colony.x[:, :2] - centre_of_mass(colony)).T)
    inside = np.zeros(colony.n, bool)
    inside[cells] = True
    assert d[inside].max() <= d[~inside].min()
    for name, (matrix, order) in res.consensus.items():
        assert matrix.shape == (k, k) and matrix.nnz <= k * k
        members = res.memberships(name, 0.05)[:, cells]
        np.testing.assert_allclose(matrix.toarray(), _naive_consensus(members), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(np.sort(order), np.arange(k))
    # at this c_t linear puts most window pairs together: the bound, not sparsity, holds the size
    assert res.consensus["linear"][0].nnz > 0.5 * k * k


def test_consensus_figure_says_it_shows_a_window(large):
    colony, res = large
    builders = dict(analysis_figures(res))
    fig = builders["consensus_linear_ct0.05"]()
    title = fig.axes[0].get_title()
    assert f"window of {CONSENSUS_CELLS} of {colony.n} cells" in title
    assert fig.axes[0].images[0].get_extent() == [0, CONSENSUS_CELLS, CONSENSUS_CELLS, 0]


def test_small_colonies_keep_the_full_consensus():
    colony, _ = planted_domains(n_side=3, patch_size=6.0, angle_noise=0.2, seed=1)
    res = analyze_colony(colony, AnalysisConfig(mappings=["linear", "heaviside"], ct=[0.3, 0.96], repeats=3))
    np.testing.assert_array_equal(res.consensus_cells, np.arange(colony.n))
    for name, (matrix, order) in res.consensus.items():
        full = consensus_matrix(res.partitions[(name, 0.96)])
        assert matrix.shape == (colony.n, colony.n)
        assert (matrix != full).nnz == 0
        np.testing.assert_array_equal(order, consensus_order(full))
        np.testing.assert_allclose(matrix.toarray(), _naive_consensus(res.memberships(name, 0.96)), atol=1e-12)


def test_consensus_on_cells_matches_the_reference_on_those_cells():
    rng = np.random.default_rng(3)
    memberships = rng.integers(0, 7, (5, 300))
    cells = np.sort(rng.choice(300, 80, replace=False))
    got = consensus_matrix(memberships, cells=cells)
    np.testing.assert_allclose(got.toarray(), _naive_consensus(memberships[:, cells]), rtol=0, atol=1e-12)
    # the same cells in another order give the same matrix in that order
    perm = rng.permutation(cells)
    np.testing.assert_allclose(consensus_matrix(memberships, cells=perm).toarray(),
                               _naive_consensus(memberships[:, perm]), atol=1e-12)
    assert consensus_matrix(memberships, cells=np.arange(300)).nnz == consensus_matrix(memberships).nnz
    with pytest.raises(InputError, match=r"cells: .*\[0, 300\)"):
        consensus_matrix(memberships, cells=[0, 300])
    with pytest.raises(InputError, match="cells: indices must be distinct"):
        consensus_matrix(memberships, cells=[1, 1])
    with pytest.raises(InputError, match="threshold"):
        consensus_order(got, threshold=-0.1)


def test_consensus_window_is_the_nearest_cells_with_ties_to_the_lower_index():
    x = np.array([[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [0.0, 5.0], [0.0, 1.0], [3.0, 0.0]])
    np.testing.assert_array_equal(consensus_window(x, 3, centre=[0.0, 0.0]), [0, 1, 2])  # 1, 2, 4 tie at 1 d
    np.testing.assert_array_equal(consensus_window(x, 10), np.arange(6))
    np.testing.assert_array_equal(consensus_window(np.c_[x, np.ones(6)], 2, centre=[3.0, 0.0]), [1, 5])
    with pytest.raises(InputError, match="size: .*0"):
        consensus_window(x, 0)
    with pytest.raises(InputError, match=r"points: .*shape \(6,\)"):
        consensus_window(x[:, 0], 3)


def test_study_consensus_follows_the_window_rule(large):
    from sessile.study.tasks import CONSENSUS_SIZE, analyse_snapshot, downsample_consensus

    colony, res = large
    out = analyse_snapshot(colony, {"source": "sim", "colony": 0, "frame": 0, "rate": 1.0},
                           {"contact_distance": 1.2, "algorithm": "leiden", "bulk_margin": None, "seed": 2},
                           {"analysis": "sweep", "mappings": ["linear"], "ct": [0.05], "repeats": 3,
                            "consensus_ct": 0.05})
    (key, image), = out["consensus"].items()
    assert key.startswith("linear_g") and image.shape == (CONSENSUS_SIZE, CONSENSUS_SIZE)
    matrix, order = res.consensus["linear"]
    np.testing.assert_allclose(image, downsample_consensus(matrix, order), atol=1e-6)


_MEMORY_SCRIPT = textwrap.dedent("""
    import json, sys, tracemalloc
    from sessile import analyze_colony
    from sessile.analysis.synthetic import patches_for_cells, planted_domains
    from sessile.config import AnalysisConfig
    small, _ = planted_domains(n_side=2, seed=1)
    analyze_colony(small, AnalysisConfig(mappings=["linear"], ct=[0.05], repeats=1))  # numba caches
    colony, _ = planted_domains(n_side=patches_for_cells(int(sys.argv[1])), patch_size=8.0,
                                angle_noise=0.15, seed=0)
    tracemalloc.start()
    res = analyze_colony(colony, AnalysisConfig(mappings=["linear"], ct=[0.05], repeats=1))
    _, peak = tracemalloc.get_traced_memory()
    print(json.dumps({"n": colony.n, "peak": peak, "mean_domain_size": float(res.summary["domain_size_mean"][0]),
                      "nnz": int(res.consensus["linear"][0].nnz)}))
""")


def test_a_colony_spanned_by_one_domain_analyses_in_far_less_than_n_squared_memory():
    """2x10^4 cells at linear c_t = 0.05: a full consensus would hold ~N^2 entries (3.2 GB as
    float64); the traced peak of the whole analysis stays below a tenth of that."""
    run = subprocess.run([sys.executable, "-c", _MEMORY_SCRIPT, "20000"], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    got = json.loads(run.stdout.strip().splitlines()[-1])
    n = got["n"]
    assert n > 15_000 and got["mean_domain_size"] > n / 10  # the low-c_t case that used to be O(N^2)
    assert got["nnz"] <= CONSENSUS_CELLS ** 2
    # the bounded consensus (9x10^6 entries, ~160 MB with its order) dominates the peak
    assert got["peak"] < 0.1 * n * n * 8, got


def _giant_and_satellites(n_giant: int, n_small: int, seed: int = 0):
    """Axes (N, 2), labels (N,) and contact edges of a partition near percolation: one chain
    domain of ``n_giant`` cells touched by ``n_small`` two-cell domains, one edge each, so
    the giant's n_giant cells each have n_small adjacent domains."""
    import numpy as np

    rng = np.random.default_rng(seed)
    n = n_giant + 2 * n_small
    theta = rng.uniform(0.0, np.pi, n)
    u = np.column_stack([np.cos(theta), np.sin(theta)])
    labels = np.concatenate([np.zeros(n_giant, np.int64), 1 + np.arange(2 * n_small) // 2])
    pair = n_giant + 2 * np.arange(n_small)
    i = np.concatenate([np.arange(n_giant - 1), pair, pair + 1])
    j = np.concatenate([np.arange(1, n_giant), pair + 1, rng.integers(0, n_giant, n_small)])
    return u, labels, i, j


_SILHOUETTE_MEMORY_SCRIPT = textwrap.dedent("""
    import json, resource, sys, tracemalloc
    import numpy as np
    from sessile.analysis.measures.domains import silhouette
    {builder}
    u, labels, i, j = _giant_and_satellites(int(sys.argv[1]), int(sys.argv[2]))
    for method in ("prefix", "direct"):
        silhouette(u[:50], labels[:50], i[:10], j[:10], method=method)  # numba caches
    out = {{}}
    for method in ("prefix", "direct"):
        rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        tracemalloc.start()
        res = silhouette(u, labels, i, j, method=method)
        out[method] = {{"peak": tracemalloc.get_traced_memory()[1],
                       "rss_growth": (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) * 1024,
                       "index": res.index, "cell": res.cell[:: max(1, len(u) // 997)].tolist()}}
        tracemalloc.stop()
    print(json.dumps(out))
""")


def test_silhouette_of_a_domain_touching_thousands_runs_in_linear_memory():
    """2x10^4 cells, one 10^4-cell domain touching 5x10^3 others: 5x10^7 (cell, adjacent domain)
    pairs, 400 MB for each (Q,) array of them, which the silhouette no longer stores; its traced
    peak and resident growth stay a few MB, and the 2D prefix sums agree with the direct sums."""
    import inspect

    n_giant, n_small = 10_000, 5_000
    script = _SILHOUETTE_MEMORY_SCRIPT.format(builder=inspect.getsource(_giant_and_satellites))
    run = subprocess.run([sys.executable, "-c", script, str(n_giant), str(n_small)], capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    got = json.loads(run.stdout.strip().splitlines()[-1])
    pairs = n_giant * n_small
    for method in ("prefix", "direct"):
        assert got[method]["peak"] < 0.02 * pairs * 8, got[method]["peak"]          # < 8 MB
        assert got[method]["rss_growth"] < 0.25 * pairs * 8, got[method]["rss_growth"]
    np.testing.assert_allclose(got["prefix"]["cell"], got["direct"]["cell"], rtol=0, atol=1e-9)
    assert got["prefix"]["index"] == pytest.approx(got["direct"]["index"], abs=1e-12)


def test_silhouette_of_a_domain_touching_many_matches_the_all_pairs_reference():
    from reference.naive_measures import naive_silhouette
    from sessile.analysis.measures.domains import silhouette

    u, labels, i, j = _giant_and_satellites(150, 120, seed=4)
    ref_c, ref_s = naive_silhouette(u, labels, i, j)
    for method in ("prefix", "direct"):
        res = silhouette(u, labels, i, j, method=method)
        np.testing.assert_allclose(res.cell, ref_s, rtol=0, atol=1e-9)
        assert res.index == pytest.approx(ref_c, abs=1e-9)
