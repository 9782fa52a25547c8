"""pair_force_2d against hand-computed cases: Hertz force, normal damping and its clamp,
tangential damping, the friction cap, rotation at the contact point, reduced mass, torques
(thesis eqs 2.5-2.7). The third law and energy are tested elsewhere; these catch a wrong
exponent, a wrong cap or a wrong lever arm."""
import math

import numpy as np
import pytest

from sessile.physics.contact import pair_force_2d

K, GN, GT, MU, D = 100.0, 10.0, 1.0, 0.5, 1.0


def force(pos, axis=((1.0, 0.0), (1.0, 0.0)), half=(0.0, 0.0), vel=((0.0, 0.0), (0.0, 0.0)), omega=(0.0, 0.0),
          mass=(1.0, 1.0), law=(D, K, GN, GT, MU)):
    arr = [np.asarray(a, dtype=np.float64) for a in (pos, axis, half, vel, omega, mass)]
    return pair_force_2d(0, 1, *arr, law)


def test_no_force_without_overlap():
    assert force([[0, 0], [0, 1.2]])[:4] == (0.0, 0.0, 0.0, 0.0)
    assert force([[0, 0], [0, 1.2]])[4] == pytest.approx(-0.2)


def test_hertz_force_of_two_spheres():
    # i at the origin, j 0.9 d above: delta = 0.1, n from j to i = (0, -1), F_n = k delta^1.5
    fx, fy, ti, tj, overlap = force([[0, 0], [0, 0.9]])
    assert overlap == pytest.approx(0.1)
    assert fx == pytest.approx(0.0, abs=1e-15)
    assert fy == pytest.approx(-K * 0.1 ** 1.5)  # -3.16228
    assert ti == pytest.approx(0.0, abs=1e-15) and tj == pytest.approx(0.0, abs=1e-15)


def test_normal_damping_and_reduced_mass():
    # i moves away from j at 0.5 (v_n = +0.5); masses 1 and 3: M_e = 0.75
    fx, fy, *_ = force([[0, 0], [0, 0.9]], vel=[[0, -0.5], [0, 0]], mass=[1.0, 3.0])
    expected = K * 0.1 ** 1.5 - GN * 0.75 * 0.1 * 0.5   # 3.16228 - 0.375
    assert fy == pytest.approx(-expected)
    # approaching (v_n = -0.5) adds the damping force
    _, fy2, *_ = force([[0, 0], [0, 0.9]], vel=[[0, 0.5], [0, 0]], mass=[1.0, 3.0])
    assert fy2 == pytest.approx(-(K * 0.1 ** 1.5 + GN * 0.75 * 0.1 * 0.5))


def test_normal_force_is_clamped_at_zero_and_friction_with_it():
    # separating fast: k delta^1.5 - gamma_n M delta v_n < 0, so F_n = 0 and |F_t| <= mu F_n = 0
    fx, fy, ti, tj, _ = force([[0, 0], [0, 0.9]], vel=[[3.0, -20.0], [0, 0]])
    assert (fx, fy, ti, tj) == (0.0, 0.0, 0.0, 0.0)


def test_tangential_damping_below_the_cap():
    # i slides along +x at 1: v_t = (1, 0), F_t = -gamma_t M_e delta^0.5 v_t = -0.5 * sqrt(0.1)
    fx, fy, ti, tj, _ = force([[0, 0], [0, 0.9]], vel=[[1.0, 0], [0, 0]])
    ft = GT * 0.5 * math.sqrt(0.1)                     # 0.158114 < mu F_n = 1.58114
    assert fx == pytest.approx(-ft)
    assert fy == pytest.approx(-K * 0.1 ** 1.5)
    # the force acts at the contact point c = (0, 0.45): torque about each centre
    assert ti == pytest.approx(-0.45 * -ft)            # a_i x F = a_x F_y - a_y F_x
    assert tj == pytest.approx(0.45 * ft)              # -(a_j x F) with a_j = (0, -0.45)


def test_friction_cap():
    # gamma_t = 100: the damping force 15.8 exceeds mu F_n = 1.58114 and is cut to it
    law = (D, K, GN, 100.0, MU)
    fx, fy, ti, tj, _ = force([[0, 0], [0, 0.9]], vel=[[1.0, 0], [0, 0]], law=law)
    cap = MU * K * 0.1 ** 1.5
    assert fx == pytest.approx(-cap)                   # -1.58114
    assert fy == pytest.approx(-K * 0.1 ** 1.5)
    assert ti == pytest.approx(0.45 * cap)             # 0.711512
    assert tj == pytest.approx(0.45 * cap)
    # the cap scales the tangential force, keeping its direction
    fx2, fy2, *_ = force([[0, 0], [0, 0.9]], vel=[[-2.0, 0], [0, 0]], law=law)
    assert fx2 == pytest.approx(cap) and fy2 == pytest.approx(fy)


def test_rotation_enters_the_relative_velocity_at_the_contact_point():
    # omega_i = 2 about the centre of i; the contact point is 0.45 above it:
    # omega x a = (-omega a_y, omega a_x) = (-0.9, 0), so v_t = (-0.9, 0) and F_t = +0.9 gamma_t M_e sqrt(delta)
    fx, *_ = force([[0, 0], [0, 0.9]], omega=[2.0, 0.0])
    assert fx == pytest.approx(0.9 * GT * 0.5 * math.sqrt(0.1))
    # j spinning instead (omega_j = 2, contact 0.45 below j's centre): j's point moves at (+0.9, 0),
    # so i slides at (-0.9, 0) relative to it and F_t on i points along +x
    fx_j, *_ = force([[0, 0], [0, 0.9]], omega=[0.0, 2.0])
    assert fx_j == pytest.approx(0.9 * GT * 0.5 * math.sqrt(0.1))


def test_rod_and_sphere_closest_points_and_lever_arm():
    # i a rod along x (half-length 1) at the origin, j a sphere at (0.5, 0.8): the closest point
    # on i is (0.5, 0), delta = 0.2, n = (0, -1), contact at (0.5, 0.4)
    fx, fy, ti, tj, overlap = force([[0, 0], [0.5, 0.8]], half=[1.0, 0.0])
    fn = K * 0.2 ** 1.5                                # 8.94427
    assert overlap == pytest.approx(0.2)
    assert (fx, fy) == (pytest.approx(0.0, abs=1e-12), pytest.approx(-fn))
    assert ti == pytest.approx(0.5 * -fn)              # -4.47214: pushes i's right end down
    assert tj == pytest.approx(0.0, abs=1e-12)         # central force on the sphere
    # beyond the rod's end the closest point is the end: j at (1.6, 0.6) -> end (1, 0), dist sqrt(0.72)
    fx, fy, *_ = force([[0, 0], [1.6, 0.6]], half=[1.0, 0.0])
    dist = math.hypot(0.6, 0.6)
    fn = K * (1 - dist) ** 1.5
    assert (fx, fy) == (pytest.approx(-fn * 0.6 / dist), pytest.approx(-fn * 0.6 / dist))
