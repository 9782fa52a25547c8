import numpy as np
import pytest

from reference.naive_measures import raster_clipped_areas
from sessile.analysis.measures.packing import (
    _clipped_voronoi_areas, axis_points, packing_fraction, radial_packing_fraction,
)
from sessile.analysis.geometry import cell_area
from sessile.colony import Colony
from sessile.errors import InputError


def _rod_lattice(length, gap, spacing, nx, ny, theta=0.0):
    """Aligned rods end to end (cap tips ``gap`` apart) in rows ``spacing`` apart, rotated by theta."""
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    x = np.column_stack([i.ravel() * (length + gap), j.ravel() * spacing])
    x -= x.mean(axis=0)
    c, s = np.cos(theta), np.sin(theta)
    x = x @ np.array([[c, s], [-s, c]])
    u = np.tile([c, s], (len(x), 1))
    return Colony(x=x, u=u, length=np.full(len(x), length)), i.ravel(), j.ravel()


@pytest.mark.parametrize("length,gap,spacing,theta", [(4.0, 0.2, 1.1, 0.0), (3.0, 0.0, 1.0, 0.7), (2.5, 0.4, 1.2, 2.0)])
def test_bulk_of_a_rod_lattice_has_the_analytic_packing_fraction(length, gap, spacing, theta):
    col, i, j = _rod_lattice(length, gap, spacing, 9, 15, theta)
    eta = packing_fraction(col).eta
    inner = (i > 1) & (i < 7) & (j > 1) & (j < 13)
    expected = cell_area(length) / ((length + gap) * spacing)
    np.testing.assert_allclose(eta[inner], expected, rtol=1e-9)
    # cells at the edge see the clip (outline grown by d/2) and are less densely packed
    assert np.all(eta[~inner] < expected + 1e-9)
    assert eta[(i == 0) & (j == 0)][0] < 0.9 * expected


def test_isolated_cell_is_clipped_to_its_outline_grown_by_half_a_diameter():
    col = Colony(x=[[2.0, -1.0]], u=[[0.6, 0.8]], length=[4.0])
    res = packing_fraction(col)
    # union of 10 discs of radius d on a segment of length l - d, spacing s
    half, n, rho = 1.5, 10, 1.0
    s = 2 * half / (n - 1)
    lens = 2 * rho**2 * np.arccos(s / (2 * rho)) - (s / 2) * np.sqrt(4 * rho**2 - s**2)
    union = np.pi * rho**2 + (n - 1) * (np.pi * rho**2 - lens)
    assert res.voronoi_area[0] == pytest.approx(union, rel=1e-12)
    # ... which is the grown outline, a capsule of radius d, up to the scalloping
    assert res.voronoi_area[0] == pytest.approx(2 * half * 2 + np.pi, rel=0.01)
    assert res.eta[0] == pytest.approx(cell_area(4.0) / union)


def test_clipped_voronoi_areas_match_a_raster_assignment():
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 6, size=(40, 2))
    areas = _clipped_voronoi_areas(pts, 1.0)
    ref = raster_clipped_areas(pts, 1.0, spacing=0.005)
    np.testing.assert_allclose(areas, ref, atol=0.01, rtol=0.01)


def test_packing_fraction_of_a_random_colony_matches_raster_reference():
    rng = np.random.default_rng(1)
    n = 25
    col = Colony(x=rng.uniform(0, 10, size=(n, 2)), u=np.column_stack([np.cos(t := rng.uniform(0, np.pi, n)), np.sin(t)]),
                 length=rng.uniform(1.5, 4.5, n))
    pts, owner = axis_points(col)
    ref = np.bincount(owner, weights=raster_clipped_areas(pts, 1.0, spacing=0.005), minlength=n)
    res = packing_fraction(col)
    np.testing.assert_allclose(res.voronoi_area, ref, rtol=0.01)
    np.testing.assert_allclose(res.eta, (col.length - 1 + np.pi / 4) / ref, rtol=0.01)


def test_axis_points_are_evenly_spaced_between_cap_centres():
    col = Colony(x=[[1.0, 1.0], [0, 0]], u=[[0.0, 1.0], [1, 0]], length=[3.0, 1.0])
    pts, owner = axis_points(col, 5)
    np.testing.assert_allclose(pts[:5], np.column_stack([np.ones(5), np.linspace(0, 2, 5)]))
    assert np.all(owner[:5] == 0) and np.all(owner[5:] == 1)
    assert np.ptp(pts[5:, 0]) > 0  # a sphere still gets distinct points


def test_coincident_cells_share_their_area():
    one = Colony(x=[[0.0, 0]], u=[[1.0, 0]], length=[3.0])
    two = Colony(x=[[0.0, 0], [0, 0]], u=[[1.0, 0], [1, 0]], length=[3.0, 3.0])
    a1 = packing_fraction(one).voronoi_area
    a2 = packing_fraction(two).voronoi_area
    assert a2 == pytest.approx([a1[0] / 2, a1[0] / 2])


def test_radial_packing_profile_drops_at_the_edge():
    col, _, _ = _rod_lattice(3.0, 0.1, 1.05, 12, 36)
    prof = radial_packing_fraction(col, bins=np.arange(0, 30, 3.0))
    expected = cell_area(3.0) / (3.1 * 1.05)
    assert prof.value[0] == pytest.approx(expected, rel=1e-6)
    assert np.nanmin(prof.value) < 0.9 * expected
    eta = packing_fraction(col).eta
    again = radial_packing_fraction(col, bins=np.arange(0, 30, 3.0), eta=eta)
    np.testing.assert_allclose(again.value, prof.value)


def test_packing_bad_input():
    col = Colony(x=[[0.0, 0]], u=[[1.0, 0]], length=[3.0])
    with pytest.raises(InputError, match="points_per_cell"):
        packing_fraction(col, points_per_cell=0)
    with pytest.raises(InputError, match="clip_radius"):
        packing_fraction(col, clip_radius=-1.0)
    with pytest.raises(InputError, match="eta"):
        radial_packing_fraction(col, eta=[1.0, 2.0])


@pytest.mark.parametrize("seed", [0, 1])
def test_clip_method_equals_the_delaunay_tessellation(seed):
    """The half-plane clipping and the Qhull tessellation give the same clipped areas (1e-9 rel)."""
    from sessile.analysis.synthetic import planted_domains

    col, _ = planted_domains(n_side=3, patch_size=6.0, angle_noise=0.3, seed=seed)
    pts, _ = axis_points(col)
    rng = np.random.default_rng(seed)
    extra = np.vstack([pts[:7], rng.uniform(-30, 30, (50, 2)), [[1e4, -2e3]]])  # duplicates, loose points, a stray
    for points in (pts, np.vstack([pts, extra])):
        for radius in (1.0, 0.6, 2.5):
            clip = _clipped_voronoi_areas(points, radius)
            tess = _clipped_voronoi_areas(points, radius, method="delaunay")
            np.testing.assert_allclose(clip, tess, rtol=1e-9, atol=1e-12)
    a = packing_fraction(col)
    b = packing_fraction(col, method="delaunay")
    np.testing.assert_allclose(a.eta, b.eta, rtol=1e-9)


def test_clip_method_on_dense_coincident_and_collinear_points():
    """Many coincident points (scratch arrays grow) and a straight row of points."""
    pts = np.vstack([np.zeros((300, 2)), [[0.5, 0.0]], np.column_stack([np.linspace(3, 9, 200), np.full(200, 2.0)])])
    clip = _clipped_voronoi_areas(pts, 1.0)
    np.testing.assert_allclose(clip, _clipped_voronoi_areas(pts, 1.0, method="delaunay"), rtol=1e-9, atol=1e-12)
    # the union of all clipped cells of the row is a stadium-like union of discs: total area check
    row = clip[301:].sum()
    s = 6.0 / 199
    lens = 2 * np.arccos(s / 2) - (s / 2) * np.sqrt(4 - s**2)
    assert row == pytest.approx(np.pi + 199 * (np.pi - lens), rel=1e-9)


def test_packing_bad_method():
    col = Colony(x=[[0.0, 0]], u=[[1.0, 0]], length=[3.0])
    with pytest.raises(InputError, match="method"):
        packing_fraction(col, method="voronoi")


def test_clip_method_refuses_a_spread_beyond_its_grid():
    pts = np.array([[0.0, 0.0], [1e10, 0.0]])
    with pytest.raises(InputError, match="too wide"):
        _clipped_voronoi_areas(pts, 1.0)
