import numpy as np
import pytest

from reference.naive_measures import naive_nematic_order, naive_radial_order
from sessile.analysis.measures.order import (
    ISOTROPIC_RADIAL_ORDER, domain_nematic_order, nematic_order, radial_nematic_order,
)
from sessile.analysis.geometry import centre_of_mass
from sessile.colony import Colony
from sessile.errors import InputError


def _axes(theta):
    return np.column_stack([np.cos(theta), np.sin(theta)])


def _random_3d(rng, n):
    u = rng.normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1)[:, None]


def test_aligned_set_has_order_one_whatever_the_signs():
    rng = np.random.default_rng(0)
    signs = rng.choice([-1.0, 1.0], size=50)[:, None]
    assert nematic_order(signs * _axes(np.full(50, 0.7))) == pytest.approx(1.0)
    assert nematic_order(signs * np.array([[0.0, 0.6, 0.8]])) == pytest.approx(1.0)
    assert nematic_order(np.array([[0.3, -0.2]])) == pytest.approx(1.0)  # one rod


def test_isotropic_orientations_have_vanishing_order():
    rng = np.random.default_rng(1)
    n = 200_000
    assert nematic_order(_axes(rng.uniform(0, 2 * np.pi, n))) < 5 / np.sqrt(n)
    assert nematic_order(_random_3d(rng, n)) < 10 / np.sqrt(n)


def test_analytic_cases_two_fans_and_crossed_rods():
    for phi in [0.0, 0.2, 0.5, np.pi / 4]:
        theta = np.array([phi, -phi, phi + np.pi, -phi])
        assert nematic_order(_axes(theta)) == pytest.approx(abs(np.cos(2 * phi)), abs=1e-12)
    # rods half along x, half along y: 2D isotropic (S = 0), 3D <uu> = diag(1/2, 1/2, 0), S = 1/4
    crossed = np.array([[1.0, 0, 0], [0, 1.0, 0]])
    assert nematic_order(crossed[:, :2]) == pytest.approx(0.0, abs=1e-12)
    assert nematic_order(crossed) == pytest.approx(0.25)


def test_nematic_order_matches_eigenvalue_reference():
    rng = np.random.default_rng(2)
    for n in [2, 5, 40]:
        u2 = _axes(rng.normal(0.3, 0.6, n))
        u3 = _random_3d(rng, n)
        assert nematic_order(u2) == pytest.approx(naive_nematic_order(u2), abs=1e-12)
        assert nematic_order(u3) == pytest.approx(naive_nematic_order(u3), abs=1e-12)


def test_in_plane_3d_tensor_relation_used_by_freud():
    # freud's Nematic is the 3D tensor: for in-plane axes lambda_max = (1 + 3 S) / 4
    u2 = _axes(np.random.default_rng(3).normal(0, 0.4, 30))
    u3 = np.column_stack([u2, np.zeros(30)])
    assert nematic_order(u3) == pytest.approx((1 + 3 * nematic_order(u2)) / 4)


@pytest.mark.parametrize("dim", [2, 3])
def test_domain_order_matches_per_domain_reference(dim):
    rng = np.random.default_rng(dim)
    n = 90
    u = _axes(rng.normal(0, 0.7, n)) if dim == 2 else _random_3d(rng, n)
    labels = rng.integers(0, 9, size=n) * 3 + 100
    labels[0] = 7  # a one-cell domain
    res = domain_nematic_order(u, labels)
    for lab, size, s in zip(res.labels, res.sizes, res.order):
        sel = u[labels == lab]
        assert size == len(sel)
        assert s == pytest.approx(naive_nematic_order(sel), abs=1e-12)
    assert res.order[list(res.labels).index(7)] == pytest.approx(1.0)
    assert res.weighted == pytest.approx(np.sum(res.sizes * res.order) / n)


def _colony(x, u, length=None):
    n = len(x)
    return Colony(x=x, u=u, length=np.full(n, 3.0) if length is None else length)


def test_radial_order_isotropic_radial_and_tangential():
    rng = np.random.default_rng(4)
    n = 40_000
    x = rng.uniform(-50, 50, size=(n, 2))
    iso = radial_nematic_order(_colony(x, _axes(rng.uniform(0, np.pi, n))), bins=[5, 20, 40])
    np.testing.assert_allclose(iso.value, ISOTROPIC_RADIAL_ORDER, atol=0.01)
    centred = x - x.mean(axis=0)
    radial = centred / np.linalg.norm(centred, axis=1)[:, None]
    col = _colony(x, radial)
    assert radial_nematic_order(col, bins=10).value == pytest.approx(np.ones(10), abs=1e-9)
    tangential = _colony(x, radial[:, ::-1] * [1, -1])
    assert np.nanmax(radial_nematic_order(tangential, bins=10).value) < 1e-9


def test_radial_order_matches_cell_by_cell_reference():
    rng = np.random.default_rng(5)
    n = 300
    x = rng.normal(0, 10, size=(n, 2))
    col = _colony(x, _axes(rng.uniform(0, np.pi, n)), rng.uniform(2, 5, n))
    edges = np.array([0.0, 3, 7, 12, 80])
    res = radial_nematic_order(col, edges)
    ref = naive_radial_order(col.x, col.u, centre_of_mass(col), edges)
    np.testing.assert_allclose(res.value, ref, atol=1e-12)
    assert res.count.sum() == n
    # centre of mass is area weighted: A = (l - 1) + pi/4
    w = col.length - 1 + np.pi / 4
    assert centre_of_mass(col) == pytest.approx((w[:, None] * x).sum(0) / w.sum())


def test_order_bad_input():
    with pytest.raises(InputError, match="u:"):
        nematic_order(np.ones((3, 4)))
    with pytest.raises(InputError, match="empty"):
        nematic_order(np.empty((0, 2)))
    with pytest.raises(InputError, match="u:"):
        nematic_order(np.array([[np.nan, 1.0]]))
    with pytest.raises(InputError, match="labels"):
        domain_nematic_order(np.ones((3, 2)), [0, 1])
    col = _colony(np.zeros((2, 2)) + [[0, 0], [1, 1]], np.ones((2, 2)))
    with pytest.raises(InputError, match="bins"):
        radial_nematic_order(col, bins=[3.0, 1.0])
