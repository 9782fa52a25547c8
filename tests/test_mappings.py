import numpy as np
import pytest
from scipy.special import expit

from sessile.analysis.network.mappings import (
    MAPPINGS, HeavisideMapping, LinearMapping, Mapping, SigmoidMapping, SignumMapping, get_mapping,
    register_mapping,
)
from sessile.errors import InputError

ANGLES = np.array([0.0, 0.3, 0.5, 0.96, 0.9600001, 1.0])


def test_heaviside_counts_the_threshold_as_cohesive():
    np.testing.assert_array_equal(HeavisideMapping()(ANGLES, 0.96), [0, 0, 0, 1, 1, 1])
    np.testing.assert_array_equal(HeavisideMapping()([0.0, 1.0], 0.0), [1, 1])


def test_signum_is_plus_minus_one():
    np.testing.assert_array_equal(SignumMapping()(ANGLES, 0.96), [-1, -1, -1, 1, 1, 1])


@pytest.mark.parametrize("n", [1.0, 2.0, 0.5])
def test_linear_is_the_polynomial_of_eq_4_5(n):
    ct = 0.7
    np.testing.assert_allclose(LinearMapping(n)(ANGLES, ct), ANGLES**n - ct**n)
    assert LinearMapping(n)([ct], ct)[0] == 0.0


def test_linear_default_exponent_is_one():
    np.testing.assert_allclose(get_mapping("linear")(ANGLES, 0.5), ANGLES - 0.5)


@pytest.mark.parametrize("a", [1.0, 50.0, 2000.0])
def test_sigmoid_is_the_logistic_of_eq_a2(a):
    ct = 0.8
    expected = expit(a * (ANGLES - ct)) - 0.5
    got = SigmoidMapping(a)(ANGLES, ct)
    np.testing.assert_allclose(got, expected, atol=1e-15)
    assert np.all(np.isfinite(got)) and np.all(np.abs(got) <= 0.5)


def test_registry_and_parameters():
    assert set(MAPPINGS) >= {"heaviside", "signum", "linear", "sigmoid"}
    m = get_mapping("Linear", exponent=3)
    assert isinstance(m, LinearMapping) and m.exponent == 3.0 and m.name == "linear"
    assert m.params == {"exponent": 3.0}
    assert get_mapping("sigmoid", steepness=10).steepness == 10.0
    assert get_mapping("signum").params == {}
    assert "exponent=3.0" in repr(m)


def test_unknown_names_and_parameters_list_the_valid_ones():
    with pytest.raises(InputError, match="bogus.*heaviside, linear, sigmoid, signum"):
        get_mapping("bogus")
    with pytest.raises(InputError, match="steepness"):
        get_mapping("linear", steepness=3)
    with pytest.raises(InputError, match="exponent.*-1"):
        get_mapping("linear", exponent=-1)


@pytest.mark.parametrize("ct", [-0.1, 1.5, float("nan"), "x"])
def test_ct_outside_unit_interval_is_rejected(ct):
    with pytest.raises(InputError, match="ct"):
        SignumMapping()(ANGLES, ct)


def test_angles_outside_unit_interval_are_rejected():
    with pytest.raises(InputError, match="angle.*1.5"):
        HeavisideMapping()([0.2, 1.5], 0.5)


def test_a_user_can_add_a_fifth_mapping():
    @register_mapping
    class CubeMapping(Mapping):
        name = "test-cube"

        def weights(self, angle, ct):
            return (angle - ct) ** 3

    try:
        np.testing.assert_allclose(get_mapping("test-cube")(ANGLES, 0.5), (ANGLES - 0.5) ** 3)
    finally:
        MAPPINGS.pop("test-cube")
