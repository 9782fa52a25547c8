import numpy as np
import pytest
from scipy.spatial.distance import pdist, squareform

from reference.naive_measures import naive_pair_histograms
from sessile.analysis.measures.structure import bulk_contact_statistics, contact_angle_distribution
from sessile.analysis.geometry import bulk_mask, cell_area, default_margin
from sessile.analysis.network.contacts import contact_numbers
from sessile.analysis.measures.correlation import first_zero_crossing, pearson_correlation, polar_pair_correlation
from sessile.analysis.measures.density import radial_distribution
from sessile.colony import Colony
from sessile.errors import InputError


def _disc_lattice(kind: str, radius: float) -> np.ndarray:
    k = np.arange(-int(radius) - 2, int(radius) + 3)
    a, b = np.meshgrid(k, k, indexing="ij")
    if kind == "triangular":
        pts = np.column_stack([a.ravel() + 0.5 * b.ravel(), np.sqrt(3) / 2 * b.ravel()])
    else:
        pts = np.column_stack([a.ravel(), b.ravel()]).astype(float)
    return pts[np.hypot(pts[:, 0], pts[:, 1]) <= radius]


def _colony(x, u=None, **kw):
    n = len(x)
    if u is None:
        u = np.tile([1.0, 0.0], (n, 1))
    return Colony(x=x, u=u, length=kw.pop("length", np.full(n, 2.0)), **kw)


def _axes(theta):
    return np.column_stack([np.cos(theta), np.sin(theta)])


def test_bulk_mask_selects_centres_margin_inside_the_enclosing_circle():
    pts = _disc_lattice("square", 15.0)
    col = _colony(pts)
    mask = bulk_mask(col, margin=5.0)
    np.testing.assert_array_equal(mask, np.hypot(pts[:, 0], pts[:, 1]) < 10.0)
    assert bulk_mask(col, margin=0.0).sum() == np.sum(np.hypot(pts[:, 0], pts[:, 1]) < 15)


def test_default_margin_is_twice_the_mean_division_length():
    pts = np.zeros((3, 2)) + [[0, 0], [1, 0], [2, 0]]
    assert default_margin(_colony(pts, l_split=[3.0, 4.0, 5.0])) == pytest.approx(8.0)
    assert default_margin(_colony(pts, l_split=[3.0, 3.0, np.nan])) == pytest.approx(6.0)
    assert default_margin(_colony(pts)) == pytest.approx(8.0)  # unknown l_split: default model


@pytest.mark.parametrize("kind,shells", [
    ("triangular", [(1.0, 6), (np.sqrt(3), 6), (2.0, 6), (np.sqrt(7), 12)]),
    ("square", [(1.0, 4), (np.sqrt(2), 4), (2.0, 4), (np.sqrt(5), 8), (np.sqrt(8), 4)]),
])
def test_lattice_g_has_peaks_at_the_shells_with_the_coordination_numbers(kind, shells):
    col = _colony(_disc_lattice(kind, 18.0))
    res = radial_distribution(col, bins=np.arange(0.01, 3.0, 0.02), margin=6.0)
    peaks = res.r[res.g > 0]
    assert len(peaks) == len(shells)
    density = res.density
    counts = res.g * res.n_bulk * density * np.pi * np.diff(res.edges ** 2) / res.n_bulk
    for (radius, coordination), peak, count in zip(shells, peaks, counts[res.g > 0]):
        assert abs(peak - radius) <= 0.011
        assert count == pytest.approx(coordination)
    # the density is N / (pi R^2) with R the enclosing radius
    assert density == pytest.approx(col.n / (np.pi * 18.0 ** 2), rel=0.02)


def test_g_of_uniform_points_is_one_and_matches_all_pairs_reference():
    rng = np.random.default_rng(0)
    r = 30 * np.sqrt(rng.uniform(size=4000))
    phi = rng.uniform(0, 2 * np.pi, 4000)
    col = _colony(np.column_stack([r * np.cos(phi), r * np.sin(phi)]))
    res = radial_distribution(col, bins=np.linspace(0, 8, 9), margin=8.0)
    np.testing.assert_allclose(res.g, 1.0, atol=0.08)
    small = col.subset(np.arange(400))
    edges = np.linspace(0.0, 4.0, 17)
    res = radial_distribution(small, bins=edges, margin=3.0)
    bulk = bulk_mask(small, 3.0)
    counts, _ = naive_pair_histograms(small.x, small.u, bulk, edges)
    expected = counts / (bulk.sum() * res.density * np.pi * np.diff(edges ** 2))
    np.testing.assert_allclose(res.g, expected, rtol=1e-12)


def test_g_without_bulk_cells_is_nan():
    col = _colony(np.array([[0.0, 0], [1, 0], [0, 1]]))
    res = radial_distribution(col, margin=8.0)
    assert res.n_bulk == 0 and np.all(np.isnan(res.g))


@pytest.mark.parametrize("dim", [2, 3])
def test_c2_matches_all_pairs_reference(dim):
    rng = np.random.default_rng(dim)
    n = 500
    x = rng.uniform(0, 25, size=(n, dim))
    if dim == 3:
        x[:, 2] *= 0.04
    u = rng.normal(size=(n, dim)) + np.eye(dim)[0] * 2.0
    u /= np.linalg.norm(u, axis=1)[:, None]
    col = _colony(x, u)
    edges = np.linspace(0, 5, 11)
    res = polar_pair_correlation(col, bins=edges, margin=4.0)
    counts, sums = naive_pair_histograms(x, col.u, bulk_mask(col, 4.0), edges)
    np.testing.assert_array_equal(res.count, counts)
    np.testing.assert_allclose(res.c2, sums / counts, atol=1e-12)


def test_c2_is_one_for_aligned_rods_and_cos2dtheta_in_2d():
    rng = np.random.default_rng(3)
    x = rng.uniform(0, 30, size=(1500, 2))
    aligned = polar_pair_correlation(_colony(x, _axes(np.full(1500, 0.4))), margin=5.0)
    np.testing.assert_allclose(aligned.c2, 1.0, atol=1e-12)
    assert np.isnan(aligned.zero_crossing)
    iso = polar_pair_correlation(_colony(x, _axes(rng.uniform(0, np.pi, 1500))), bins=[0, 5], margin=5.0)
    assert abs(iso.c2[0]) < 0.05


def test_c2_zero_crossing_of_a_smooth_orientation_field():
    # theta = k x: C2(r) = <cos(2 k r cos phi)> over directions phi = J0(2 k r)
    k = 0.1
    pts = _disc_lattice("triangular", 40.0)
    col = _colony(pts, _axes(k * pts[:, 0]))
    res = polar_pair_correlation(col, bins=np.arange(0, 20.01, 0.5), margin=20.0)
    # first zero of J0 at 2.4048
    assert res.zero_crossing == pytest.approx(2.404826 / (2 * k), rel=0.03)


def test_first_zero_crossing_interpolates_linearly():
    r = np.linspace(0, 10, 11)
    assert first_zero_crossing(r, 3.0 - 0.6 * r) == pytest.approx(5.0)
    assert first_zero_crossing(r, 1.0 - 0.25 * r) == pytest.approx(4.0)      # sample exactly 0
    assert first_zero_crossing(r, np.cos(r)) == pytest.approx(1 + np.cos(1) / (np.cos(1) - np.cos(2)))
    assert np.isnan(first_zero_crossing(r, np.ones(11)))
    y = 1.0 - 0.3 * r
    y[2] = np.nan
    assert first_zero_crossing(r, y) == pytest.approx(3 + 0.1 / 0.3)
    with pytest.raises(InputError, match="first_zero_crossing"):
        first_zero_crossing(r, r[:3])


def test_contact_numbers_and_bulk_statistics():
    rng = np.random.default_rng(4)
    x = rng.uniform(0, 30, size=(300, 2))
    u = _axes(rng.uniform(0, np.pi, 300))
    col = _colony(x, u)
    dist = squareform(pdist(x))
    i, j = np.nonzero(np.triu(dist < 1.5, 1))
    nc = contact_numbers(300, i, j)
    np.testing.assert_array_equal(nc, (dist < 1.5).sum(axis=1) - 1)
    stats = bulk_contact_statistics(col, i, j, margin=5.0)
    bulk = bulk_mask(col, 5.0)
    np.testing.assert_array_equal(stats.contact_number, nc[bulk])
    sel = bulk[i] | bulk[j]
    np.testing.assert_allclose(stats.angle, np.abs(np.sum(u[i[sel]] * u[j[sel]], axis=1)))


def test_contact_angle_distribution_is_a_density_on_unit_interval():
    angle = np.random.default_rng(5).uniform(0, 1, 100_000)
    hist = contact_angle_distribution(angle, bins=10)
    assert hist.counts.sum() == 100_000
    assert np.sum(hist.density * np.diff(hist.edges)) == pytest.approx(1.0)
    np.testing.assert_allclose(hist.density, 1.0, atol=0.05)
    assert contact_angle_distribution([1.0, 1.0]).counts[-1] == 2
    with pytest.raises(InputError, match="angle"):
        contact_angle_distribution([1.5])


def test_pearson_matches_numpy_and_skips_nan():
    rng = np.random.default_rng(6)
    x = rng.normal(size=50)
    y = 0.5 * x + rng.normal(size=50)
    res = pearson_correlation(x, y)
    assert res.r == pytest.approx(np.corrcoef(x, y)[0, 1])
    assert 0 <= res.pvalue <= 1 and res.n == 50
    y[3] = np.nan
    assert pearson_correlation(x, y).r == pytest.approx(np.corrcoef(np.delete(x, 3), np.delete(y, 3))[0, 1])
    assert pearson_correlation(x, 2 * x + 1).r == pytest.approx(1.0)
    assert np.isnan(pearson_correlation(x, np.ones(50)).r)
    with pytest.raises(InputError, match="pearson"):
        pearson_correlation(x, x[:3])


def test_cell_area_of_a_spherocylinder():
    assert cell_area(1.0) == pytest.approx(np.pi / 4)
    assert cell_area(4.0, 2.0) == pytest.approx(2 * 2 + np.pi)


def test_structure_bad_input_names_the_field():
    col = _colony(np.array([[0.0, 0], [1, 0]]))
    with pytest.raises(InputError, match="margin"):
        bulk_mask(col, margin=-1)
    with pytest.raises(InputError, match="colony"):
        radial_distribution(np.zeros((3, 2)))
    with pytest.raises(InputError, match="bins"):
        radial_distribution(col, bins=[1.0])
    bad = Colony(x=[[0.0, np.nan]], u=[[1.0, 0]], length=[2.0])
    with pytest.raises(InputError, match="Colony.x"):
        polar_pair_correlation(bad)


def test_pair_search_memory_does_not_grow_with_a_stray_cell():
    """A stray cell 9e5 d away (a file written through the API, not import) used to make the
    pair grid nx * ny cells large; the occupied-cells search keeps g(r) and C2(r) O(N) and
    equal to the compact colony's shells."""
    import time

    from sessile.analysis.synthetic import patches_for_cells, planted_domains
    from sessile.analysis.measures.correlation import polar_pair_correlation
    from sessile.analysis.measures.density import radial_distribution
    from sessile.colony import Colony

    col, _ = planted_domains(n_side=patches_for_cells(400), patch_size=8.0, angle_noise=0.2, seed=1)
    far = Colony(x=np.vstack([col.x, [[9e5, 9e5]]]), u=np.vstack([col.u, [[1.0, 0.0]]]),
                 length=np.append(col.length, 3.0), diameter=col.diameter)
    edges = np.arange(0.0, 8.25, 0.25)
    centres_margin = 0.0
    t0 = time.perf_counter()
    c2_far = polar_pair_correlation(far, bins=edges, margin=centres_margin)
    g_far = radial_distribution(far, bins=edges, margin=centres_margin)
    assert time.perf_counter() - t0 < 30
    # against a brute-force count over the same centres (O(N^2) NumPy)
    from sessile.analysis.geometry import bulk_mask

    centres = np.flatnonzero(bulk_mask(far, centres_margin))
    d = np.hypot(*(far.x[centres, None, :2] - far.x[None, :, :2]).transpose(2, 0, 1))
    d[np.arange(centres.size), centres] = -1.0  # no self pairs
    k = np.searchsorted(edges, d[d > 0], side="left") - 1
    want = np.bincount(k[(k >= 0) & (k < edges.size - 1)], minlength=edges.size - 1)
    np.testing.assert_array_equal(c2_far.count, want)
    assert np.isfinite(g_far.g).any()
