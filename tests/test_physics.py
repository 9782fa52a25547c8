"""Body properties and segment geometry against independent references."""
import math

import numpy as np
import pytest
from scipy import integrate

from reference.naive_engine import segment_distance_endpoints_2d, segment_distance_sampled
from sessile.physics import bodies
from sessile.physics.geometry import segment_distance_2d, segment_parameters


def _spherocylinder_moments(length, d):
    """Volume, I_axis and I_perp (rho = 1) by integration over the body in cylindrical coordinates."""
    r = d / 2
    L = length - d
    zmax = L / 2 + r

    def smax(z):
        z = abs(z)
        return r if z <= L / 2 else math.sqrt(max(r * r - (z - L / 2) ** 2, 0.0))

    opts = dict(epsabs=1e-12, epsrel=1e-10)
    vol = integrate.dblquad(lambda s, z: 2 * math.pi * s, -zmax, zmax, 0, smax, **opts)[0]
    i_axis = integrate.dblquad(lambda s, z: 2 * math.pi * s * s * s, -zmax, zmax, 0, smax, **opts)[0]
    # about an axis normal to the rod: x^2 + z^2 averaged over azimuth -> s^2/2 + z^2
    i_perp = integrate.dblquad(lambda s, z: 2 * math.pi * s * (s * s / 2 + z * z), -zmax, zmax, 0, smax, **opts)[0]
    return vol, i_axis, i_perp


@pytest.mark.parametrize("length", [1.0, 1.8, 3.0, 4.7])
def test_mass_and_inertia_match_numerical_integration(length):
    vol, i_axis, i_perp = _spherocylinder_moments(length, 1.0)
    assert bodies.mass(length, 1.0, 1.0) == pytest.approx(vol, rel=1e-7)
    assert bodies.inertia_axis(length, 1.0, 1.0) == pytest.approx(i_axis, rel=1e-7)
    assert bodies.inertia_perp(length, 1.0, 1.0) == pytest.approx(i_perp, rel=1e-7)


def test_mass_scales_with_density_and_diameter():
    # m scales as rho d^3 and I as rho d^5 at fixed aspect ratio
    assert bodies.mass(6.0, 2.0, 3.0) == pytest.approx(3 * 8 * bodies.mass(3.0, 1.0, 1.0))
    assert bodies.inertia_perp(6.0, 2.0, 3.0) == pytest.approx(3 * 32 * bodies.inertia_perp(3.0, 1.0, 1.0))


def test_segment_distance_matches_sampling_on_random_pairs():
    rng = np.random.default_rng(1)
    for _ in range(300):
        xi, xj = rng.uniform(-3, 3, (2, 2))
        ti, tj = rng.uniform(0, 2 * np.pi, 2)
        ui = np.array([np.cos(ti), np.sin(ti)])
        uj = np.array([np.cos(tj), np.sin(tj)])
        hi, hj = rng.uniform(0, 2.5, 2)
        got = segment_distance_2d(*xi, *ui, hi, *xj, *uj, hj)
        assert got == pytest.approx(segment_distance_endpoints_2d(xi, ui, hi, xj, uj, hj), abs=1e-12)
        assert got <= segment_distance_sampled(xi, ui, hi, xj, uj, hj) + 1e-12


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-7, 1e-4, np.pi, np.pi - 1e-9])
def test_nearly_parallel_side_by_side_rods(angle):
    # rod j lies beside rod i at lateral distance 0.9, shifted by 0.7 along the axis
    ui = np.array([1.0, 0.0])
    uj = np.array([np.cos(angle), np.sin(angle)])
    xi = np.array([0.0, 0.0])
    xj = np.array([0.7, 0.9])
    got = segment_distance_2d(*xi, *ui, 1.0, *xj, *uj, 1.0)
    assert got == pytest.approx(segment_distance_sampled(xi, ui, 1.0, xj, uj, 1.0), abs=1e-6)


def test_parallel_contact_point_is_midpoint_of_overlap():
    # exactly parallel: i spans [-1, 1], j spans [-0.3, 1.7] along x -> overlap [-0.3, 1], midpoint 0.35
    b, dr_i, dr_j = 1.0, -0.7, -0.7  # u_i . (x_i - x_j) with x_j = (0.7, 0.9)
    s, t = segment_parameters(b, dr_i, dr_j, 1.0, 1.0)
    assert s == pytest.approx(0.35)
    assert t == pytest.approx(0.35 - 0.7)
    # anti-parallel gives the same contact point
    s2, t2 = segment_parameters(-1.0, -0.7, 0.7, 1.0, 1.0)
    assert s2 == pytest.approx(0.35)
    assert t2 == pytest.approx(-(0.35 - 0.7))


def test_parallel_contact_point_is_continuous_in_the_shift():
    # sliding j along i moves the contact point smoothly (no jump between ends)
    shifts = np.linspace(-2.5, 2.5, 501)
    s = np.array([segment_parameters(1.0, -c, -c, 1.0, 1.0)[0] for c in shifts])
    assert np.max(np.abs(np.diff(s))) < 0.02
