"""Stamps of sessile's kernel-bearing source files, for numba's on-disk cache (:mod:`sessile.jit`).

numba stamps a cached kernel with the source of the one file that defines it, but sessile's
kernels inline physics from other files, so :mod:`sessile.jit` adds a digest of every
kernel-bearing file (:func:`kernel_sources_digest`) to the stamp. A digest of the files on disk
is only right for code compiled from those files: a process that imported ``physics/growth.py``
before it was edited, and compiles a kernel after, would file kernels built from the old law
under the new files' digest, and every later process would load them. So the stamp a process
uses (:func:`process_stamp`) is the digest only while the files are those it started with
(:func:`snapshot`, taken when ``sessile`` is first imported, before any physics); after an edit
it is a stamp of this process alone, which no other process loads.

Standard library only: ``import sessile`` takes the snapshot, and must stay light.
"""
from __future__ import annotations

import functools
import hashlib
import os
import stat
import time
from pathlib import Path

__all__ = ["kernel_sources_digest", "snapshot", "process_stamp"]

#: Text that marks a source file as kernel-bearing (compiled, or compiling others).
_KERNEL_MARKERS = (b"jit", b"compile_functions")

#: root -> the (path, mtime_ns, size) listing of its sources when this process first looked.
_SNAPSHOTS: dict[str, tuple] = {}


def _kernel_sources(root: str) -> tuple:
    """(relative path, mtime_ns, size) of the kernel-bearing candidates under ``root``: regular
    ``.py`` files, not hidden ones (an editor's lock file ``.#contact.py`` is a dangling link)."""
    out = []
    base = Path(root)
    for path in sorted(base.rglob("*.py")):
        rel = path.relative_to(base)
        if any(part.startswith(".") for part in rel.parts):
            continue
        try:
            st = path.stat()
        except OSError:
            continue
        if stat.S_ISREG(st.st_mode):
            out.append((rel.as_posix(), st.st_mtime_ns, st.st_size))
    return tuple(out)


def _kernel_bearing(rel: str, data: bytes) -> bool:
    return rel.startswith("physics/") or any(m in data for m in _KERNEL_MARKERS)


@functools.lru_cache(maxsize=None)
def _digest(root: str, listing: tuple) -> bytes:
    digest = hashlib.sha256()
    for rel, _, _ in listing:
        try:
            data = (Path(root) / rel).read_bytes()
        except OSError:  # gone since the listing: it cannot be inlined either
            continue
        if _kernel_bearing(rel, data):
            digest.update(rel.encode() + b"\0" + data + b"\0")
    return digest.digest()


def kernel_sources_digest(root: str) -> bytes:
    """sha256 over the relative paths and bytes of the kernel-bearing ``.py`` files under
    ``root`` (those that mention numba's jit or :func:`sessile.jit.compile_functions`, and all
    of ``physics/``), in sorted order, as they are on disk now."""
    return _digest(str(root), _kernel_sources(str(root)))


def snapshot(root: str) -> None:
    """Remember the listing of ``root``'s sources as this process first sees them (idempotent)."""
    root = str(root)
    if root not in _SNAPSHOTS:
        _SNAPSHOTS[root] = _kernel_sources(root)


def process_stamp(root: str) -> bytes:
    """The cache stamp of ``root``'s kernel sources for this process: :func:`kernel_sources_digest`
    while no kernel-bearing file has changed since :func:`snapshot`, else a stamp of this process
    alone (its modules may predate the files, so its kernels must not be filed under them)."""
    root = str(root)
    snapshot(root)
    now = _kernel_sources(root)
    before = _SNAPSHOTS[root]
    if now != before:
        old = {rel: (mtime, size) for rel, mtime, size in before}
        for rel, mtime, size in now:
            if old.get(rel) == (mtime, size):
                continue
            try:
                data = (Path(root) / rel).read_bytes()
            except OSError:
                continue
            if _kernel_bearing(rel, data):
                return b"edited while process %d ran, %d" % (os.getpid(), time.time_ns())
    return kernel_sources_digest(root)


snapshot(os.path.dirname(os.path.abspath(__file__)))
