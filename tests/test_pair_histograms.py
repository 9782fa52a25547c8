"""g(r) and C2(r) from the numba cell-grid pair loop equal the cKDTree computation they replaced."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from sessile.analysis.geometry import bulk_mask
from sessile.analysis.measures.correlation import polar_pair_correlation
from sessile.analysis.measures.density import radial_distribution
from sessile.analysis.synthetic import planted_domains, random_rods


def _reference_g(colony, res):
    x = colony.x[:, :2]
    bulk = bulk_mask(colony, res.margin)
    cum = cKDTree(x).count_neighbors(cKDTree(x[bulk]), res.edges, cumulative=True).astype(np.float64)
    return np.diff(cum) / (bulk.sum() * res.density * np.pi * np.diff(res.edges ** 2))


def _reference_c2(colony, res):
    x = colony.x[:, :2]
    idx = np.flatnonzero(bulk_mask(colony, res.margin))
    pairs = cKDTree(x[idx]).sparse_distance_matrix(cKDTree(x), res.edges[-1], output_type="ndarray")
    ci, cj, d = idx[pairs["i"]], pairs["j"].astype(np.int64), pairs["v"]
    keep = ci != cj
    ci, cj, d = ci[keep], cj[keep], d[keep]
    k = np.searchsorted(res.edges, d, side="left") - 1
    ok = (k >= 0) & (k < len(res.edges) - 1)
    dim = colony.dim
    cos = np.einsum("ij,ij->i", colony.u[ci[ok]], colony.u[cj[ok]])
    nb = len(res.edges) - 1
    total = np.bincount(k[ok], weights=(dim * cos ** 2 - 1) / (dim - 1), minlength=nb)
    count = np.bincount(k[ok], minlength=nb)
    return count, total


@pytest.mark.parametrize("make", [
    lambda: planted_domains(n_side=4, patch_size=8.0, angle_noise=0.2, seed=0)[0],
    lambda: random_rods(600, 40.0, seed=1),
    lambda: random_rods(400, 30.0, dim=3, seed=2),
])
@pytest.mark.parametrize("margin, bins", [(4.0, None), (6.0, 17), (3.0, [0.5, 1.0, 2.5, 3.0])])
def test_pair_histograms_equal_the_kdtree_counts(make, margin, bins):
    colony = make()
    g = radial_distribution(colony, bins=bins, margin=margin)
    np.testing.assert_allclose(g.g, _reference_g(colony, g), rtol=1e-12, atol=0)
    c2 = polar_pair_correlation(colony, bins=bins, margin=margin)
    count, total = _reference_c2(colony, c2)
    np.testing.assert_array_equal(c2.count, count)
    with np.errstate(invalid="ignore", divide="ignore"):
        np.testing.assert_allclose(c2.c2, np.where(count > 0, total / np.maximum(count, 1), np.nan), rtol=1e-10)
