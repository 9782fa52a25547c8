"""Nutrient-limited growth: the Monod factor of a cell and the growth factor it sets together
with the pressure law (docs/model.md, "Nutrient-limited growth").

Plain scalar Python, compiled for the CPU kernels with ``numba.njit(inline="always")`` and for
CUDA with ``cuda.jit(device=True)`` (:func:`sessile.jit.compile_functions`), as
:mod:`sessile.physics.growth` is: the law exists once.

**Monod factor.** A cell at nutrient concentration c (in units of the reservoir's c0) grows at
alpha(c) = alpha m(c), with

    m(c) = c / (K + c)      (K the half-saturation concentration [c0]; m(K) = 1/2),

c clipped at 0 (a round-off below zero is no concentration). The field c itself, its uptake
and its diffusion are :mod:`sessile.engine.nutrient`'s.

**Growth factor.** With both laws a step grows l -> l (1 + alpha h f(p / p_stall) m): the rate is
scaled by the product of the pressure law's f and the Monod factor. A cell without a nutrient
field carries m = 1 exactly (:data:`NO_NUTRIENT`), and then :func:`nutrient_growth_factor` is
the pressure law's :func:`~sessile.physics.growth.growth_factor` itself, bit for bit; with a
field m < 1 always (K > 0), so the two branches never mix.
"""
from __future__ import annotations

from .growth import growth_factor, pressure_factor

__all__ = ["NO_NUTRIENT", "monod_factor", "nutrient_growth_factor"]

#: The Monod factor of a cell when no nutrient field is on: growth is the pressure law's alone.
NO_NUTRIENT = 1.0


def monod_factor(concentration, half_saturation):
    """m = c / (K + c) in [0, 1) for a concentration c [c0] (clipped at 0) and the
    half-saturation K > 0 [c0]."""
    c = concentration
    if c < 0.0:
        c = 0.0
    return c / (half_saturation + c)


def nutrient_growth_factor(growth, pressure, law, monod):
    """The factor l -> l g of one step for a cell at contact ``pressure`` with Monod factor
    ``monod`` m: ``growth`` = 1 + alpha h and the pressure ``law`` (code, p_stall, hill_n) of
    :mod:`sessile.physics.growth`. m = 1 (no field): :func:`growth_factor` of the pressure law,
    the same bits; else 1 + (growth - 1) f(p / p_stall) m."""
    if monod == 1.0:
        return growth_factor(growth, pressure, law)
    return 1.0 + (growth - 1.0) * (pressure_factor(pressure, law) * monod)
