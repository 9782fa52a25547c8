"""The Colony snapshot keeps what it is given."""
import numpy as np
import pytest

from sessile import Colony


def test_unit_axes_are_kept_bit_for_bit():
    rng = np.random.default_rng(0)
    th = rng.uniform(0, 2 * np.pi, 10_000)
    u = np.column_stack([np.cos(th), np.sin(th)])
    c = Colony(x=np.zeros((10_000, 2)), u=u, length=np.full(10_000, 3.0))
    np.testing.assert_array_equal(c.u, u)


def test_non_unit_axes_are_normalised_and_bad_ones_rejected():
    c = Colony(x=[[0, 0], [1, 1]], u=[[2, 0], [3, 4]], length=[3, 3])
    np.testing.assert_allclose(c.u, [[1, 0], [0.6, 0.8]])
    with pytest.raises(ValueError, match="Colony.u"):
        Colony(x=[[0, 0]], u=[[0, 0]], length=[3])
    with pytest.raises(ValueError, match="Colony.x"):
        Colony(x=[[0, 0, 0, 0]], u=[[1, 0]], length=[3])


def test_validate_finite_names_the_field():
    c = Colony(x=[[0, np.nan]], u=[[1, 0]], length=[3])
    with pytest.raises(ValueError, match=r"Colony\.x"):
        c.validate_finite()
