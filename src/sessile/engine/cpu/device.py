"""The physics functions of :mod:`sessile.physics`, compiled for the CPU.

``physics/`` holds the model once, as plain scalar Python. Here each function is
re-bound so that the functions it calls resolve to their compiled versions, and
compiled with ``numba.njit(inline="always", cache=True)``. A CUDA backend would do
the same with ``cuda.jit(device=True)``: there is one copy of the model.
"""
from __future__ import annotations

import types

import numba

from ...physics import bodies, contact, geometry

_compiled: dict[str, object] = {}


def compile_physics(func):
    """``func`` compiled for the CPU, calling the already compiled physics functions."""
    namespace = dict(func.__globals__)
    namespace.update(_compiled)
    rebound = types.FunctionType(func.__code__, namespace, func.__name__, func.__defaults__, func.__closure__)
    rebound.__qualname__ = func.__qualname__
    rebound.__module__ = func.__module__
    jitted = numba.njit(inline="always", cache=True)(rebound)
    _compiled[func.__name__] = jitted
    return jitted


clamp = compile_physics(geometry.clamp)
segment_parameters = compile_physics(geometry.segment_parameters)
pair_force_2d = compile_physics(contact.pair_force_2d)
mass = compile_physics(bodies.mass)
inertia_perp = compile_physics(bodies.inertia_perp)
