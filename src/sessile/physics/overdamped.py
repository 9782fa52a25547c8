"""Friction coefficients of the overdamped rod (MODEL-NOTES "Overdamped"; docs/model.md).

In the overdamped limit the velocity is the force over a friction coefficient,
v = F / zeta_t(l) and omega = T / zeta_r(l), with the usual mobilities of a rod with a
friction zeta per unit length (resistive-force form used by the overdamped colony models,
e.g. Farrell et al. 2013 PRL 111:168101, You et al. 2018 PRX 8:031065):

    zeta_t(l) = zeta l,        zeta_r(l) = zeta l^3 / 12.

Plain scalar Python, compiled by :func:`sessile.jit.compile_functions` for the engine.
"""
from __future__ import annotations

import math

__all__ = ["friction_translational", "friction_rotational", "default_friction_per_length"]


def friction_translational(length, zeta):
    """zeta_t = zeta l [rho d^3 sqrt(g/d)]: ``length`` l [d], ``zeta`` per unit length [rho d^2 sqrt(g/d)]."""
    return zeta * length


def friction_rotational(length, zeta):
    """zeta_r = zeta l^3 / 12 [rho d^5 sqrt(g/d)] (rotation about z through the centre)."""
    return zeta * length * length * length / 12.0


def default_friction_per_length(drag, density, diameter):
    """zeta = beta rho pi d^2 / 4: the Stokes drag of the inertial model (eq 2.8, F = -beta m v)
    per unit length of the cylinder, so that a long rod has the same terminal velocity under
    a given force in both modes (F / (beta m) -> F / (zeta l) as l >> d)."""
    return drag * density * math.pi * diameter * diameter / 4.0
