"""The Verlet-list build (windows over bin-ordered copies) against brute force.

The build meets each pair from the first of its two rods in bin order only, within that
rod's window, and evaluates the distance with the lower slot first; these tests cover what
that could get wrong: pairs in the same bin, in bins before and after in every direction,
at the grid's edges, parallel axes (the midpoint rule), spheres (h = 0), and one long rod
among short ones (every window reaches by the longest rod, over bins narrower than it).
"""
import numpy as np
import pytest

from reference.naive_engine import brute_force_pairs
from sessile.engine.cpu import neighbours


def _build(kernel, x, u, h, skin):
    n = len(h)
    capacity = n  # rows never overflow here (overflow is the caller's rebuild, tested elsewhere)
    nbr = np.zeros((n, capacity), np.int32)
    count = np.zeros(n, np.int32)
    ref = np.zeros((n, 5))
    largest = kernel(n, x, u, h, 1.0, skin, nbr, count, ref)
    assert largest <= capacity
    rows = [nbr[i, : count[i]] for i in range(n)]
    return rows, ref


def _pairs(rows):
    return {(min(i, int(j)), max(i, int(j))) for i, row in enumerate(rows) for j in row}


def _configurations():
    rng = np.random.default_rng(11)
    for case in range(24):
        n = int(rng.integers(2, 300))
        side = float(rng.uniform(3.0, 40.0))
        x = rng.uniform(0.0, side, (n, 2))
        theta = rng.uniform(0.0, np.pi, n)
        if case % 4 == 0:
            theta[:] = theta[0]  # all parallel
        u = np.column_stack([np.cos(theta), np.sin(theta)])
        h = rng.uniform(0.0, 2.5, n)
        h[rng.random(n) < 0.15] = 0.0  # spheres
        if case % 5 == 0:
            h[0] = 8.0  # one long rod widens every bin
        yield case, x, u, h, float(rng.uniform(0.1, 1.5))


@pytest.mark.parametrize("kernel", ["_build_parallel", "_build_serial"])
def test_build_equals_brute_force_pairs(kernel):
    build = getattr(neighbours, kernel)
    for case, x, u, h, skin in _configurations():
        rows, ref = _build(build, x, u, h, skin)
        expected = brute_force_pairs(x, u, h, 1.0 + skin)
        assert _pairs(rows) == expected, f"case {case}"
        for i, row in enumerate(rows):  # rows are symmetric, ascending and without duplicates
            assert np.all(np.diff(row) > 0), f"case {case}, row {i}"
            assert i not in row
        np.testing.assert_allclose(ref[:, :2], x - h[:, None] * u)
        np.testing.assert_allclose(ref[:, 2:4], x + h[:, None] * u)


def test_the_list_does_not_depend_on_the_slot_order():
    # rows of a permuted colony are the permuted rows: the pair test is evaluated the same
    # way whichever of the two slots meets the pair first
    rng = np.random.default_rng(5)
    for case, x, u, h, skin in _configurations():
        perm = rng.permutation(len(h))
        rows, _ = _build(neighbours._build_parallel, x, u, h, skin)
        prow, _ = _build(neighbours._build_parallel, x[perm], u[perm], h[perm], skin)
        mapped = {(min(perm[i], perm[int(j)]), max(perm[i], perm[int(j)])) for i, r in enumerate(prow) for j in r}
        assert mapped == _pairs(rows), f"case {case}"


@pytest.mark.parametrize("dim", [2, 3])
def test_centroid_equals_numpy_mean(dim):
    from sessile.engine.extent import centroid

    pos = np.random.default_rng(dim).normal(50.0, 20.0, (300, dim))
    np.testing.assert_allclose(centroid(250, pos), pos[:250].mean(axis=0), rtol=1e-13)
