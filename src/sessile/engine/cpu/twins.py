"""Serial twins of parallel numba kernels."""
from __future__ import annotations

import types

from numba import njit

__all__ = ["serial_twin"]


def serial_twin(kernel, name, replace=None):
    """A serial build of the numba ``kernel`` (prange runs as range), under its own name.

    Used for small colonies, where waking the thread pool costs more than the work;
    the loops and chunking are the same, so the results are bit-for-bit those of the
    parallel kernel. numba's on-disk cache is keyed by the function's qualified name,
    and a twin sharing it would overwrite the parallel build. ``replace`` maps global
    names to other functions (a wrapper's twin calls the twin of its parallel kernel).
    """
    func = kernel.py_func
    namespace = func.__globals__
    if replace:
        namespace = dict(namespace)
        namespace.update(replace)
    twin = types.FunctionType(func.__code__, namespace, name, func.__defaults__, func.__closure__)
    twin.__qualname__ = name
    twin.__doc__ = f"Serial twin of :func:`{func.__name__}`."
    return njit(cache=True)(twin)
