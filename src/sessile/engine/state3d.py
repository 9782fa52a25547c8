"""The 3D engine's dynamic state on the host, after the pattern of :mod:`sessile.engine.state`.

- :class:`Rods3` (namedtuple, passed to the kernels as one argument): the mechanics of
  each rod. ``cap`` is the allocated capacity; only the first ``n`` slots are live.
  Units are reduced: lengths in d, masses in rho d^3, time in sqrt(d/g).

  ============  ==========  ================================================
  pos           (cap, 3)    centres [d]
  quat          (cap, 4)    unit orientation q = (q0, q1, q2, q3), body -> space
                            (:mod:`sessile.physics.rigid`; the body z axis is the rod axis)
  axis          (cap, 3)    unit axis u = R(q) e_z
  length        (cap,)      end-to-end length l [d]
  half          (cap,)      axis half-length (l - d)/2 [d]
  vel           (cap, 3)    centre velocity [d / sqrt(d/g)]
  omega         (cap, 3)    angular velocity in the **space** frame [1 / sqrt(d/g)]
  force         (cap, 3)    force of the last evaluation, gravity included [rho d^3 g]
  torque        (cap, 3)    torque about the centre, space frame [rho d^4 g]
  mass          (cap,)      m (eq 2.1) [rho d^3]
  inertia_axis  (cap,)      I_axis, about the symmetry axis (MODEL-NOTES) [rho d^5]
  inertia_perp  (cap,)      I_perp, about a normal through the centre [rho d^5]
  pressure      (cap,)      contact pressure of the last evaluation, W/(3V) [rho d g];
                            computed only with a pressure law, else 0
  monod         (cap,)      Monod factor of the nutrient field at the last update
                            (:mod:`sessile.engine.nutrient`); exactly 1 without one
  ============  ==========  ================================================

- :class:`~sessile.engine.state.Lineage` (shared with 2D): ``l_split``, ``ids``,
  ``parent``, ``birth_time``.
- :class:`NeighbourList3`: the Verlet list with skin and its reference segments.

Capacity grows by doubling, as in 2D.
"""
from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .state import LINEAGE_ARRAYS, EngineState, Lineage, VerletRows, zero_arrays

__all__ = ["EngineState3", "Rods3", "NeighbourList3", "ListArrays3"]

_ROD_ARRAYS_3D = {
    "pos": ((3,), np.float64),
    "quat": ((4,), np.float64),
    "axis": ((3,), np.float64),
    "length": ((), np.float64),
    "half": ((), np.float64),
    "vel": ((3,), np.float64),
    "omega": ((3,), np.float64),
    "force": ((3,), np.float64),
    "torque": ((3,), np.float64),
    "mass": ((), np.float64),
    "inertia_axis": ((), np.float64),
    "inertia_perp": ((), np.float64),
    "pressure": ((), np.float64),
    "monod": ((), np.float64),
}

Rods3 = namedtuple("Rods3", list(_ROD_ARRAYS_3D))
Rods3.__doc__ = "Per-slot mechanics of the 3D rods (see the module docstring for shapes and units)."
#: The arrays of the 3D Verlet list that the kernels read and write: ``nbr`` (cap,
#: max_neighbours) int32 rows, ascending; ``count`` (cap,) int32 true row lengths (may
#: exceed the row capacity after a build, which must then grow); ``ref_ends`` (cap, 7): the
#: axis end points a, b of each rod at the last build, and 1/|b - a|^2 (0 for a sphere).
ListArrays3 = namedtuple("ListArrays3", ["nbr", "count", "ref_ends"])


@dataclass
class NeighbourList3(VerletRows):
    """The 3D Verlet list with skin (docs/model.md, "3D dynamics").

    ``nbr``/``count``/``ref_ends`` as in :data:`ListArrays3`; ``moves`` (cap,): for
    each rod, the largest distance of its current axis ends from its reference segment
    dilated by the colony's expansion about ``centre`` (3,), the centroid at the last
    build [d], at the last step. ``rebuilds`` counts full builds.
    """

    nbr: np.ndarray
    count: np.ndarray
    ref_ends: np.ndarray
    moves: np.ndarray
    centre: tuple = (0.0, 0.0, 0.0)
    rebuilds: int = 0

    @classmethod
    def allocate(cls, capacity: int, max_neighbours: int = 32) -> "NeighbourList3":
        return cls(nbr=np.zeros((capacity, max_neighbours), dtype=np.int32),
                   count=np.zeros(capacity, dtype=np.int32), ref_ends=np.zeros((capacity, 7)),
                   moves=np.zeros(capacity))

    PER_SLOT: ClassVar[tuple] = ("nbr", "count", "ref_ends", "moves")

    @property
    def arrays(self) -> ListArrays3:
        return ListArrays3(self.nbr, self.count, self.ref_ends)


@dataclass
class EngineState3(EngineState):
    """A 3D colony in the engine: ``n`` live slots of :class:`Rods3` and
    :class:`~sessile.engine.state.Lineage`, and its :class:`NeighbourList3`; capacity,
    reserve and permute as in 2D."""

    rods: Rods3
    nlist: NeighbourList3
    dimensions: int = 3

    @classmethod
    def allocate(cls, capacity: int, max_neighbours: int = 32) -> "EngineState3":
        rods = Rods3(**zero_arrays(_ROD_ARRAYS_3D, capacity))
        rods.quat[:, 0] = 1.0  # identity in spare slots, so a stray read is a valid rotation
        return cls(n=0, rods=rods, lineage=Lineage(**zero_arrays(LINEAGE_ARRAYS, capacity)),
                   nlist=NeighbourList3.allocate(capacity, max_neighbours))
