import numpy as np
import pytest

from reference.naive_measures import naive_enclosing_circle, naive_silhouette
from sessile.analysis.geometry import smallest_enclosing_circle
from sessile.analysis.measures.domains import (
    domain_sizes, enclosing_radius, silhouette,
)
from sessile.colony import Colony
from sessile.errors import InputError


def _check_circle(points, circle):
    cx, cy, r = naive_enclosing_circle(points)
    assert circle.radius == pytest.approx(r, rel=1e-9, abs=1e-9)
    assert np.hypot(circle.x - cx, circle.y - cy) <= 1e-6 * max(r, 1.0)
    dist = np.hypot(points[:, 0] - circle.x, points[:, 1] - circle.y)
    assert np.all(dist <= circle.radius * (1 + 1e-9) + 1e-9)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 7, 12])
def test_enclosing_circle_matches_brute_force_over_pairs_and_triples(n):
    rng = np.random.default_rng(n)
    for _ in range(15):
        pts = rng.normal(size=(n, 2)) * rng.uniform(0.1, 10)
        _check_circle(pts, smallest_enclosing_circle(pts))


def test_enclosing_circle_of_points_on_a_circle_and_lattice():
    phi = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    pts = np.column_stack([3 + 2 * np.cos(phi), -1 + 2 * np.sin(phi)])
    c = smallest_enclosing_circle(pts)
    assert (c.x, c.y, c.radius) == pytest.approx((3, -1, 2), abs=1e-9)
    grid = np.stack(np.meshgrid(np.arange(5.0), np.arange(5.0)), -1).reshape(-1, 2)
    c = smallest_enclosing_circle(grid)
    assert c.radius == pytest.approx(np.hypot(2, 2))


def test_enclosing_circle_robust_to_collinear_and_duplicate_points():
    line = np.column_stack([np.linspace(0, 10, 11), 2 * np.linspace(0, 10, 11)])
    c = smallest_enclosing_circle(np.vstack([line, line[::-1], line[3:5]]))
    assert c.radius == pytest.approx(0.5 * np.hypot(10, 20))
    assert (c.x, c.y) == pytest.approx((5, 10))
    same = np.ones((6, 2))
    c = smallest_enclosing_circle(same)
    assert (c.x, c.y, c.radius) == pytest.approx((1, 1, 0))
    dup = np.array([[0, 0], [0, 0], [1, 0], [1, 0], [0.5, 0.1]])
    _check_circle(dup, smallest_enclosing_circle(dup))


def test_enclosing_circle_does_not_depend_on_seed():
    pts = np.random.default_rng(3).uniform(size=(200, 2))
    radii = {round(smallest_enclosing_circle(pts, seed=s).radius, 12) for s in range(5)}
    assert len(radii) == 1


def test_enclosing_radius_per_domain_and_weighted_mean():
    rng = np.random.default_rng(5)
    pts = rng.uniform(0, 20, size=(60, 2))
    labels = rng.integers(0, 7, size=60) * 10 - 5
    res = enclosing_radius(pts, labels)
    assert list(res.labels) == sorted(set(labels))
    for lab, size, radius in zip(res.labels, res.sizes, res.radius):
        sel = pts[labels == lab]
        assert size == len(sel)
        assert radius == pytest.approx(naive_enclosing_circle(sel)[2], rel=1e-9, abs=1e-12)
    assert res.weighted == pytest.approx(np.sum(res.sizes * res.radius) / 60)
    colony = Colony(x=pts, u=np.tile([1.0, 0.0], (60, 1)), length=np.full(60, 2.0))
    assert enclosing_radius(colony, labels).weighted == pytest.approx(res.weighted)


def test_one_cell_domains_have_zero_radius():
    pts = np.array([[0.0, 0], [5, 5], [6, 5]])
    res = enclosing_radius(pts, [0, 1, 1])
    assert res.radius == pytest.approx([0.0, 0.5])
    assert res.weighted == pytest.approx(1.0 / 3)


def test_domain_sizes():
    res = domain_sizes([3, 3, 1, 7, 7, 7])
    assert list(res.labels) == [1, 3, 7]
    assert list(res.sizes) == [1, 2, 3]
    assert res.mean == pytest.approx(2.0)
    assert res.weighted_mean == pytest.approx(14 / 6)


def _random_case(rng, n, k, dim):
    u = rng.normal(size=(n, dim))
    u /= np.linalg.norm(u, axis=1)[:, None]
    labels = rng.integers(0, k, size=n)
    e = rng.integers(0, n, size=(3 * n, 2))
    e = e[e[:, 0] != e[:, 1]]
    return u, labels, e[:, 0], e[:, 1]


@pytest.mark.parametrize("dim,method", [(2, "prefix"), (2, "direct"), (3, "direct"), (2, "auto")])
def test_silhouette_matches_all_pairs_reference(dim, method):
    rng = np.random.default_rng(dim)
    for n, k in [(30, 4), (60, 12), (80, 40)]:
        u, labels, i, j = _random_case(rng, n, k, dim)
        ref_c, ref_s = naive_silhouette(u, labels, i, j)
        res = silhouette(u, labels, i, j, method=method)
        np.testing.assert_allclose(res.cell, ref_s, atol=1e-9)
        assert res.index == pytest.approx(ref_c, abs=1e-9)


@pytest.mark.parametrize("method", ["prefix", "direct"])
def test_silhouette_with_tied_angles_and_many_neighbours_matches_reference(method):
    """Axes on multiples of pi/8, so many cells sit exactly on the pi/2 edge of another's
    half-circle range, and cells visited in angle order share ties; one domain touches all."""
    rng = np.random.default_rng(11)
    n = 240
    theta = rng.integers(0, 8, n) * np.pi / 8
    u = np.column_stack([np.cos(theta), np.sin(theta)])
    labels = np.where(np.arange(n) < 120, 0, rng.integers(1, 40, n))
    e = np.column_stack([rng.integers(0, 120, 200), rng.integers(120, n, 200)])
    e = np.concatenate([e, rng.integers(0, n, (150, 2))])
    e = e[e[:, 0] != e[:, 1]]
    ref_c, ref_s = naive_silhouette(u, labels, e[:, 0], e[:, 1])
    res = silhouette(u, labels, e[:, 0], e[:, 1], method=method)
    np.testing.assert_allclose(res.cell, ref_s, rtol=0, atol=1e-9)
    assert res.index == pytest.approx(ref_c, abs=1e-9)


def test_silhouette_conventions_singletons_and_isolated_domains():
    u = np.array([[1.0, 0], [1, 0], [0, 1], [0, 1], [1, 1]])
    u /= np.linalg.norm(u, axis=1)[:, None]
    labels = np.array([0, 0, 1, 1, 2])
    # domains 0 and 1 touch; domain 2 (one cell) touches nobody
    res = silhouette(u, labels, [1], [2])
    assert res.cell[4] == -1.0
    assert res.cell[:4] == pytest.approx([1, 1, 1, 1])  # a = 0, b = 1
    assert res.index == pytest.approx((1 + 1 - 1) / 3)
    # no edges at all: no domain has a neighbour, so s = 0 except the singleton
    res = silhouette(u, labels, np.array([], dtype=int), np.array([], dtype=int))
    assert res.cell == pytest.approx([0, 0, 0, 0, -1])


def test_silhouette_of_planted_perpendicular_domains_is_high():
    rng = np.random.default_rng(0)
    theta = np.where(np.arange(200) < 100, 0.0, np.pi / 2) + rng.normal(0, 0.05, 200)
    u = np.column_stack([np.cos(theta), np.sin(theta)])
    labels = (np.arange(200) >= 100).astype(int)
    res = silhouette(u, labels, np.array([0, 99]), np.array([150, 100]))
    assert res.index > 0.9
    shuffled = silhouette(u, rng.permutation(labels), np.array([0, 99]), np.array([150, 100]))
    assert shuffled.index < 0.1


def test_silhouette_bad_input_names_the_problem():
    u = np.array([[1.0, 0], [0, 1]])
    with pytest.raises(InputError, match="labels"):
        silhouette(u, [0], [0], [1])
    with pytest.raises(InputError, match="edges"):
        silhouette(u, [0, 1], [0], [5])
    with pytest.raises(InputError, match="labels"):
        silhouette(u, [0.5, 1], [0], [1])
    with pytest.raises(InputError, match="method"):
        silhouette(u, [0, 1], [0], [1], method="fast")
    with pytest.raises(InputError, match="points"):
        smallest_enclosing_circle(np.array([[0.0, np.nan]]))
    with pytest.raises(InputError, match="at least one"):
        smallest_enclosing_circle(np.empty((0, 2)))
