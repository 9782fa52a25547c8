"""The engine's dynamic state: preallocated slot arrays with spare capacity.

Capacity grows by doubling, so division does not reallocate every step. Only
the first ``n`` slots are live. See :mod:`sessile.engine.cpu.kernels` for the
meaning and units of each array.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

__all__ = ["EngineState"]

# per-slot arrays: name -> (trailing shape, dtype)
_SLOT_ARRAYS = {
    "pos": ((2,), np.float64),
    "theta": ((), np.float64),
    "axis": ((2,), np.float64),
    "length": ((), np.float64),
    "half": ((), np.float64),
    "vel": ((2,), np.float64),
    "omega": ((), np.float64),
    "force": ((2,), np.float64),
    "torque": ((), np.float64),
    "mass": ((), np.float64),
    "inertia": ((), np.float64),
    "l_split": ((), np.float64),
    "ids": ((), np.int64),
    "parent": ((), np.int64),
    "birth_time": ((), np.float64),
    "ref_ends": ((5,), np.float64),
    "nbr_count": ((), np.int32),
}


@dataclass
class EngineState:
    """Slot arrays of a 2D colony plus the Verlet list (``nbr``, ``nbr_count``)."""

    n: int
    pos: np.ndarray
    theta: np.ndarray
    axis: np.ndarray
    length: np.ndarray
    half: np.ndarray
    vel: np.ndarray
    omega: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    l_split: np.ndarray
    ids: np.ndarray
    parent: np.ndarray
    birth_time: np.ndarray
    ref_ends: np.ndarray
    nbr_count: np.ndarray
    nbr: np.ndarray

    @classmethod
    def allocate(cls, capacity: int, max_neighbours: int = 32) -> "EngineState":
        arrays = {name: np.zeros((capacity,) + shape, dtype=dtype) for name, (shape, dtype) in _SLOT_ARRAYS.items()}
        return cls(n=0, nbr=np.zeros((capacity, max_neighbours), dtype=np.int32), **arrays)

    @property
    def capacity(self) -> int:
        return self.pos.shape[0]

    def slot_arrays(self):
        """(name, array) of every per-slot array, the neighbour rows included."""
        for f in fields(self):
            if f.name != "n":
                yield f.name, getattr(self, f.name)

    def reserve(self, needed: int) -> None:
        """Make room for ``needed`` live slots, doubling the capacity as often as required."""
        cap = self.capacity
        if needed <= cap:
            return
        while cap < needed:
            cap *= 2
        for name, arr in self.slot_arrays():
            grown = np.zeros((cap,) + arr.shape[1:], dtype=arr.dtype)
            grown[: self.n] = arr[: self.n]
            setattr(self, name, grown)

    def grow_neighbour_rows(self, max_neighbours: int) -> None:
        """Reallocate the neighbour rows with ``max_neighbours`` columns (contents are rebuilt)."""
        self.nbr = np.zeros((self.capacity, max_neighbours), dtype=np.int32)

    def permute(self, order: np.ndarray) -> None:
        """Reorder the live slots (``order`` is a permutation of ``range(n)``); the list must be rebuilt."""
        n = self.n
        for name, arr in self.slot_arrays():
            if name in ("nbr", "nbr_count"):
                continue
            arr[:n] = arr[order]
