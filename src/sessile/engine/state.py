"""The engine's dynamic state on the host: grouped slot arrays with spare capacity.

The state is three groups of per-slot arrays and one neighbour-list record, all owned
by :class:`EngineState`; a backend acts on it and keeps no state of its own.

- :class:`Rods` (a namedtuple, passed to the kernels as one argument): the mechanics
  of each rod. Shapes use ``cap`` for the allocated capacity; only the first ``n``
  slots are live. Units are reduced: lengths in d, masses in rho d^3, time in
  sqrt(d/g).

  ===========  ==========  ===============================================
  pos          (cap, 2)    centres [d]
  theta        (cap,)      unwrapped axis angle [rad]
  axis         (cap, 2)    unit axis u = (cos theta, sin theta)
  length       (cap,)      end-to-end length l [d]
  half         (cap,)      axis half-length (l - d)/2 [d]
  vel          (cap, 2)    centre velocity [d / sqrt(d/g)]
  omega        (cap,)      angular velocity [1 / sqrt(d/g)]
  force        (cap, 2)    force of the last evaluation [rho d^3 g]
  torque       (cap,)      torque of the last evaluation [rho d^4 g]
  mass         (cap,)      m (eq 2.1) [rho d^3]
  inertia      (cap,)      I_perp (eqs 2.2-2.3) [rho d^5]
  pressure     (cap,)      contact pressure of the last evaluation, W/(2A)
                           [rho d^2 g]; computed only with a pressure law
                           (:mod:`sessile.physics.growth`), else 0
  monod        (cap,)      Monod factor m = c / (K + c) of the nutrient field
                           at the last update (:mod:`sessile.engine.nutrient`);
                           exactly 1 without a field
  ===========  ==========  ===============================================

- :class:`Lineage` (namedtuple): ``l_split`` (cap,) division length [d], ``ids``
  and ``parent`` (cap,) int64, ``birth_time`` (cap,) [sqrt(d/g)].
- :class:`NeighbourList` (dataclass, jax-md style): the Verlet list and everything
  its skin test and row refreshes need (docs/model.md, "Neighbour search").

Capacity grows by doubling, so division does not reallocate every step.
"""
from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

__all__ = ["EngineState", "Rods", "Lineage", "NeighbourList", "ListArrays", "VerletRows", "ROD_ARRAYS",
           "LINEAGE_ARRAYS", "zero_arrays"]

#: per-slot mechanics: name -> (trailing shape, dtype)
ROD_ARRAYS = {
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
    "pressure": ((), np.float64),
    "monod": ((), np.float64),
}
#: per-slot division length, identity and birth time: name -> (trailing shape, dtype), in 2D and 3D
LINEAGE_ARRAYS = {
    "l_split": ((), np.float64),
    "ids": ((), np.int64),
    "parent": ((), np.int64),
    "birth_time": ((), np.float64),
}

Rods = namedtuple("Rods", list(ROD_ARRAYS))
Rods.__doc__ = "Per-slot mechanics of the rods (see the module docstring for shapes and units)."
Lineage = namedtuple("Lineage", list(LINEAGE_ARRAYS))
Lineage.__doc__ = "Per-slot division length, identity and birth time."
#: The arrays of the Verlet list that the kernels read and write: ``nbr`` (cap, max_neighbours)
#: int32 rows, ascending; ``count`` (cap,) int32 true row lengths (may exceed the row capacity
#: after a build, which then must grow); ``ref_ends`` (cap, 5): the axis end points a, b of
#: each rod at its last build or refresh, and 1/|b - a|^2 (0 for a sphere).
ListArrays = namedtuple("ListArrays", ["nbr", "count", "ref_ends"])


def zero_arrays(groups: dict, capacity: int) -> dict:
    """name -> zeroed array of shape (capacity,) + trailing shape, for a group of per-slot arrays
    given as name -> (trailing shape, dtype) (:data:`ROD_ARRAYS`, :data:`LINEAGE_ARRAYS`)."""
    return {name: np.zeros((capacity,) + shape, dtype=dtype) for name, (shape, dtype) in groups.items()}


def _grown(arr: np.ndarray, capacity: int, live: int) -> np.ndarray:
    out = np.zeros((capacity,) + arr.shape[1:], dtype=arr.dtype)
    out[:live] = arr[:live]
    return out


class VerletRows:
    """Capacity handling shared by the neighbour lists of every dimension: the per-slot arrays
    named in ``PER_SLOT`` grow with the state, and the rows ``nbr`` can be widened."""

    PER_SLOT: ClassVar[tuple] = ()

    def reserve(self, capacity: int, live: int) -> None:
        """Grow every per-slot array to ``capacity`` slots, keeping the first ``live``."""
        for name in self.PER_SLOT:
            setattr(self, name, _grown(getattr(self, name), capacity, live))

    def grow_rows(self, max_neighbours: int) -> None:
        """Reallocate the rows with ``max_neighbours`` columns (their contents are rebuilt)."""
        self.nbr = np.zeros((self.nbr.shape[0], max_neighbours), dtype=np.int32)


@dataclass
class NeighbourList(VerletRows):
    """The Verlet list with skin, and the state of its exact skin test.

    ``nbr``/``count``/``ref_ends`` as in :data:`ListArrays`. ``moves`` (cap,): distance
    of each rod's axis end from its dilated reference segment at the last step [d].
    ``centre`` (2,): centre of the dilation (centroid at the last full build) [d];
    ``lam_floor``: smallest admissible dilation, raised by row refreshes. ``grid``: the
    cell list of the reference midpoints at the last full build, ``(geometry, start,
    order)`` with ``geometry = (xmin, ymin, width, nx, ny)``, valid for slots below
    ``n_build`` whose reference is not ``stale`` (cap,) bool. ``rebuilds`` and
    ``refreshes`` count full builds and row refreshes.
    """

    nbr: np.ndarray
    count: np.ndarray
    ref_ends: np.ndarray
    moves: np.ndarray
    stale: np.ndarray
    centre: tuple = (0.0, 0.0)
    lam_floor: float = 1.0
    grid: tuple | None = None
    n_build: int = 0
    rebuilds: int = 0
    refreshes: int = 0

    @classmethod
    def allocate(cls, capacity: int, max_neighbours: int = 32) -> "NeighbourList":
        return cls(nbr=np.zeros((capacity, max_neighbours), dtype=np.int32),
                   count=np.zeros(capacity, dtype=np.int32), ref_ends=np.zeros((capacity, 5)),
                   moves=np.zeros(capacity), stale=np.zeros(capacity, dtype=np.bool_))

    PER_SLOT: ClassVar[tuple] = ("nbr", "count", "ref_ends", "moves", "stale")

    @property
    def arrays(self) -> ListArrays:
        return ListArrays(self.nbr, self.count, self.ref_ends)


@dataclass
class EngineState:
    """A 2D colony in the engine: ``n`` live slots of :class:`Rods` and :class:`Lineage`,
    and its :class:`NeighbourList`."""

    n: int
    rods: Rods
    lineage: Lineage
    nlist: NeighbourList
    extra: dict = field(default_factory=dict)  # backend scratch space (e.g. force buffers)

    @classmethod
    def allocate(cls, capacity: int, max_neighbours: int = 32) -> "EngineState":
        return cls(n=0, rods=Rods(**zero_arrays(ROD_ARRAYS, capacity)),
                   lineage=Lineage(**zero_arrays(LINEAGE_ARRAYS, capacity)),
                   nlist=NeighbourList.allocate(capacity, max_neighbours))

    @property
    def capacity(self) -> int:
        return self.rods.pos.shape[0]

    def reserve(self, needed: int) -> None:
        """Make room for ``needed`` live slots, doubling the capacity as often as required."""
        cap = self.capacity
        if needed <= cap:
            return
        while cap < needed:
            cap *= 2
        n = self.n
        self.rods = type(self.rods)(*(_grown(a, cap, n) for a in self.rods))
        self.lineage = type(self.lineage)(*(_grown(a, cap, n) for a in self.lineage))
        self.nlist.reserve(cap, n)

    def permute(self, order: np.ndarray) -> None:
        """Reorder the live slots (``order`` is a permutation of ``range(n)``); the list must be rebuilt."""
        n = self.n
        for arr in (*self.rods, *self.lineage):
            arr[:n] = arr[order]
