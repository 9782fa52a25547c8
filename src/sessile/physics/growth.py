"""Pressure-limited growth: each cell's contact pressure and the growth law it sets (docs/model.md,
"Pressure-limited growth").

Plain scalar Python, compiled for the CPU kernels with ``numba.njit(inline="always")`` and for
CUDA with ``cuda.jit(device=True)`` (:func:`sessile.jit.compile_functions`), so the law exists once.

**Pressure.** The contact virial of cell i, W_i = sum_j F_ij . r_ij over its cell-cell contacts,
with F_ij the whole pair force on i from j (normal and tangential, eq 2.5) [rho d^3 g] and
r_ij = x_i - x_j the separation of the two centres of mass [d]. F_ij . r_ij = F_ji . r_ji, so
both cells of a pair receive the same term. The pressure is

    p_i = W_i / (2 A_i)   in 2D, A_i the area of the rod's outline [rho d^2 g],
    p_i = W_i / (3 V_i)   in 3D, V_i the rod's volume [rho d g];

positive when the neighbours push the cell (compression). Wall contacts are not counted: p is
the pressure the other cells exert.

**Growth law.** dl/dt = alpha f(p / p_stall) l, one step l -> l (1 + alpha h f) (eq 3.11 with the
rate scaled), with x = max(p / p_stall, 0) (a cell under tension grows at the free rate) and

    "linear":       f = max(1 - x, 0)       (growth stops at p = p_stall)
    "exponential":  f = exp(-x)
    "hill":         f = 1 / (1 + x^n)       (f = 1/2 at p = p_stall)
    "power":        f = max(1 - x^n, 0)     (growth stops at p = p_stall; for n > 1 small pressures
                                             slow growth little, f ~ 1 - x^n; n = 1 is "linear")
    "none":         f = 1                   (the unlimited growth of the thesis)

``law`` in the functions below is the tuple ``(code, p_stall, hill_n)`` of floats: the code of
:data:`PRESSURE_LAWS` (as a float, so that the tuple is homogeneous, as numba's parallel kernels
need), p_stall [the pressure unit of the dimension] and the exponent n of "hill" and "power".
"""
from __future__ import annotations

import math

from .bodies import area, volume

__all__ = ["PRESSURE_LAWS", "NO_LAW", "stall_power", "pressure_factor", "growth_factor", "pressure_2d", "pressure_3d"]

#: name of a growth law (``growth.pressure_law``) -> its code in the kernels' ``law`` tuple
PRESSURE_LAWS = {"none": 0, "linear": 1, "exponential": 2, "hill": 3, "power": 4}

#: The ``law`` tuple of unlimited growth: kernels then grow every rod by the step's factor alone.
NO_LAW = (0.0, 1.0, 1.0)


def stall_power(x, n):
    """x^n for x >= 0; n = 1, 2, 4 by multiplication, since a general power is several times a
    multiply's cost and runs once per cell and step (the default's law has n = 4)."""
    if n == 4.0:
        y = x * x
        return y * y
    if n == 2.0:
        return x * x
    if n == 1.0:
        return x
    return x ** n


def pressure_factor(pressure, law):
    """f(p / p_stall) in [0, 1] of the law ``(code, p_stall, hill_n)`` (module docstring) for the
    pressure ``pressure`` of a cell; 1 for code 0 ("none")."""
    code, p_stall, hill_n = law
    x = pressure / p_stall
    if x < 0.0:
        x = 0.0
    if code == 1:
        return max(1.0 - x, 0.0)
    if code == 2:
        return math.exp(-x)
    if code == 3:
        return 1.0 / (1.0 + stall_power(x, hill_n))
    if code == 4:
        return max(1.0 - stall_power(x, hill_n), 0.0)
    return 1.0


def growth_factor(growth, pressure, law):
    """The factor l -> l g of one step for a cell at ``pressure``: ``growth`` = 1 + alpha h
    itself without a law (code 0, the same bits as unlimited growth), else
    1 + (growth - 1) f(p / p_stall)."""
    if law[0] == 0:
        return growth
    return 1.0 + (growth - 1.0) * pressure_factor(pressure, law)


def pressure_2d(virial, length, diameter):
    """p = W / (2 A) [rho d^2 g]: the 2D pressure of a rod of length l [d] whose contact virial
    is ``virial`` W [rho d^4 g]."""
    return virial / (2.0 * area(length, diameter))


def pressure_3d(virial, length, diameter):
    """p = W / (3 V) [rho d g]: the 3D pressure of a rod of length l [d] with contact virial W."""
    return virial / (3.0 * volume(length, diameter))
