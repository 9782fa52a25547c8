"""Mass and moments of inertia of a spherocylinder (thesis eqs 2.1-2.3, MODEL-NOTES).

The rod has diameter d, end-to-end length l (caps included) and uniform density rho.
Written with plain arithmetic so the functions work on floats, NumPy arrays, and
inside numba kernels.

Eqs (2.2)/(2.3) of the thesis use d as the radius and (gamma - 1) d as the
half-length of the cylinder, which is inconsistent with (2.1); MODEL-NOTES fixes
them to the standard formulas with radius r = d/2 and cylinder length L = l - d.
"""
from __future__ import annotations

import math

__all__ = ["mass", "inertia_axis", "inertia_perp", "area", "volume"]


def mass(length, diameter, density):
    """m = rho [(l - d) pi d^2 / 4 + pi d^3 / 6]  (eq 2.1) [rho d^3]."""
    return density * ((length - diameter) * math.pi * diameter * diameter / 4.0
                      + math.pi * diameter * diameter * diameter / 6.0)


def inertia_axis(length, diameter, density):
    """Moment of inertia about the symmetry axis, I = rho pi r^4 L / 2 + (8/15) rho pi r^5 [rho d^5]."""
    r = 0.5 * diameter
    cyl = length - diameter
    return density * math.pi * (r ** 4 * cyl / 2.0 + 8.0 / 15.0 * r ** 5)


def inertia_perp(length, diameter, density):
    """Moment of inertia about an axis through the centre, normal to the rod [rho d^5].

    I = rho pi r^2 L (L^2/12 + r^2/4) + (4/3) rho pi r^3 [(83/320) r^2 + (L/2 + 3r/8)^2],
    with r = d/2 and L = l - d (MODEL-NOTES form of eq 2.3). In 2D this is the
    only moment that matters (rotation about z).
    """
    r = 0.5 * diameter
    cyl = length - diameter
    return density * math.pi * (
        r * r * cyl * (cyl * cyl / 12.0 + r * r / 4.0)
        + 4.0 / 3.0 * r ** 3 * (83.0 / 320.0 * r * r + (cyl / 2.0 + 3.0 * r / 8.0) ** 2)
    )


def area(length, diameter):
    """Area of the rod's outline in the plane, A = (l - d) d + pi d^2 / 4 [d^2] (a rectangle
    and two half discs): the 2D cell area of the contact pressure (:mod:`sessile.physics.growth`)."""
    return (length - diameter) * diameter + math.pi * diameter * diameter / 4.0


def volume(length, diameter):
    """Volume of the spherocylinder, V = (l - d) pi d^2 / 4 + pi d^3 / 6 [d^3] (eq 2.1 without
    the density): the 3D cell volume of the contact pressure."""
    return (length - diameter) * math.pi * diameter * diameter / 4.0 + math.pi * diameter * diameter * diameter / 6.0
