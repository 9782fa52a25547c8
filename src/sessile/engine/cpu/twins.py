"""Serial twins of parallel numba kernels."""
from __future__ import annotations

import types

from numba import njit

__all__ = ["serial_twin"]


def serial_twin(kernel, name):
    """A serial build of the parallel ``kernel`` (prange runs as range), under its own name.

    Used for small colonies, where waking the thread pool costs more than the work;
    the loops and chunking are the same, so the results are bit-for-bit those of the
    parallel kernel. numba's on-disk cache is keyed by the function's qualified name,
    and a twin sharing it would overwrite the parallel build.
    """
    func = kernel.py_func
    twin = types.FunctionType(func.__code__, func.__globals__, name, func.__defaults__, func.__closure__)
    twin.__qualname__ = name
    twin.__doc__ = f"Serial twin of :func:`{func.__name__}`."
    return njit(cache=True)(twin)
