"""Compiling the plain-Python physics for numba, without a second copy of it.

``sessile.physics`` holds the model once, as scalar Python functions that call each
other through their module globals. numba cannot call a plain Python function from a
compiled one, so each function is re-bound to a copy of its globals in which the
functions it calls are their compiled versions, and then compiled. The engine
(``numba.njit(inline="always")``) and the analysis (contact network) both use this;
a CUDA backend would pass ``cuda.jit(device=True)``.
"""
from __future__ import annotations

import types

__all__ = ["compile_functions"]


def compile_functions(functions, jit) -> dict:
    """Compile ``functions`` (callees first) with the decorator ``jit``; returns name -> compiled."""
    compiled: dict = {}
    for func in functions:
        namespace = dict(func.__globals__)
        namespace.update(compiled)
        rebound = types.FunctionType(func.__code__, namespace, func.__name__, func.__defaults__, func.__closure__)
        rebound.__qualname__ = func.__qualname__
        rebound.__module__ = func.__module__
        compiled[func.__name__] = jit(rebound)
    return compiled
