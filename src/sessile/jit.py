"""Compiling the plain-Python physics for numba, without a second copy of it.

``sessile.physics`` holds the model once, as scalar Python functions that call each
other through their module globals. numba cannot call a plain Python function from a
compiled one, so each function is re-bound to a copy of its globals in which the
functions it calls are their compiled versions, and then compiled. The engine
(``numba.njit(inline="always")``) and the analysis (contact network) both use this;
a CUDA backend would pass ``cuda.jit(device=True)``.

It also keeps numba's on-disk cache honest (:func:`stamp_caches`). numba stamps a cached
kernel with the source of the one file that defines it, but our kernels inline the
physics of other files (``physics/``, the ``device`` modules, helpers in sibling
modules): after an edit of ``physics/contact.py`` alone, ``cache=True`` would silently
load kernels compiled from the old contact law. Importing this module registers cache
locators that add a digest of every kernel-bearing source file of a package to the stamp
(:mod:`sessile.sources`), so any such edit recompiles everything that might inline it, and
a process that was running during the edit files its kernels under a stamp of its own.
"""
from __future__ import annotations

import os
import types
import warnings
from pathlib import Path

from .sources import process_stamp, snapshot

__all__ = ["compile_functions", "stamp_caches"]

def _stamped_locator(base, root: str):
    """A subclass of numba's cache locator ``base`` for the files under ``root`` whose
    source stamp also carries :func:`sessile.sources.process_stamp` of ``root``."""
    prefix = os.path.join(str(Path(root).resolve()), "")

    class Stamped(base):
        @classmethod
        def from_function(cls, py_func, py_file):
            if not str(Path(py_file).resolve()).startswith(prefix):
                return None  # not ours: numba's own locators handle it
            return super().from_function(py_func, py_file)

        def get_source_stamp(self):
            return super().get_source_stamp(), process_stamp(root)

    Stamped.__name__ = Stamped.__qualname__ = f"Stamped{base.__name__}"
    return Stamped


def stamp_caches(root: str | Path, caching=None) -> None:
    """Make numba's cache of every function defined under ``root`` stale whenever a
    kernel-bearing source file under ``root`` changes (module docstring). ``caching``: the
    caching module whose ``CacheImpl`` to extend (default ``numba.core.caching``; the CUDA
    backend passes numba-cuda's own, ``numba.cuda.core.caching``). Idempotent; must run
    before the functions are decorated (this module calls it for sessile's CPU kernels on
    import, and the kernel modules import this module first)."""
    if caching is None:
        from numba.core import caching

    root = str(Path(root).resolve())
    snapshot(root)
    classes = caching.CacheImpl._locator_classes
    if any(getattr(c, "_sessile_root", None) == root for c in classes):
        return
    stamped = []
    # the locators numba itself tries, in its order: NUMBA_CACHE_DIR, next to the
    # source, the user-wide cache directory (for read-only installs); numba-cuda names
    # its copies with a leading underscore
    for name in ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator"):
        base = getattr(caching, name, None) or getattr(caching, "_" + name, None)
        if base is None:  # another numba layout: caching still works, unstamped
            warnings.warn(f"sessile.jit: {caching.__name__} has no {name}; numba's disk cache is not "
                          "stamped with the physics sources (clear __pycache__ after editing physics/)",
                          RuntimeWarning, stacklevel=2)
            return
        cls = _stamped_locator(base, root)
        cls._sessile_root = root
        stamped.append(cls)
    classes[:0] = stamped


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


stamp_caches(Path(__file__).resolve().parent)
