"""One snapshot of a colony as plain NumPy arrays (structure of arrays).

Every analysis takes a :class:`Colony`, so simulated and experimental colonies go
through the same code. All quantities are in reduced units: lengths in cell
diameters d, time in sqrt(d/g), mass in rho d^3.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .errors import InputError

__all__ = ["Colony"]


def _as_float(name: str, a, shape: tuple) -> np.ndarray:
    arr = np.ascontiguousarray(a, dtype=np.float64)
    if arr.shape != shape:
        raise InputError(f"Colony.{name}: expected shape {shape}, got {arr.shape}")
    return arr


@dataclass(frozen=True, eq=False)
class Colony:
    """A snapshot of N rod-shaped cells in ``dim`` dimensions.

    Attributes
    ----------
    id : (N,) int64
        Stable cell identifier, never reused. Daughters get new ids.
    parent : (N,) int64
        Id of the mother cell, -1 for seeds or when unknown.
    x : (N, dim) float64
        Centres of mass [d].
    u : (N, dim) float64
        Unit axis vectors (the sign carries no meaning for a rod).
    length : (N,) float64
        End-to-end length l, caps included [d]. The cylinder part is l - d.
    l_split : (N,) float64
        Length at which the cell will divide [d]; NaN where unknown (experiments).
    v : (N, dim) float64
        Centre-of-mass velocity [d / sqrt(d/g)]; zeros where unknown.
    omega : (N, 1) in 2D or (N, 3) in 3D, float64
        Angular velocity [1 / sqrt(d/g)]; zeros where unknown.
    birth_time : (N,) float64
        Simulated time of birth; NaN where unknown.
    t : float
        Simulated time of the snapshot [sqrt(d/g)].
    step : int
        Integration step of the snapshot (0 for experimental colonies).
    diameter : float
        Cell diameter d; 1.0 in reduced units.
    """

    x: np.ndarray
    u: np.ndarray
    length: np.ndarray
    id: np.ndarray | None = None
    parent: np.ndarray | None = None
    l_split: np.ndarray | None = None
    v: np.ndarray | None = None
    omega: np.ndarray | None = None
    birth_time: np.ndarray | None = None
    t: float = 0.0
    step: int = 0
    diameter: float = 1.0
    dim: int = field(init=False)

    def __post_init__(self):
        x = np.ascontiguousarray(self.x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] not in (2, 3):
            raise InputError(f"Colony.x: expected shape (N, 2) or (N, 3), got {x.shape}")
        n, dim = x.shape
        set_ = lambda k, val: object.__setattr__(self, k, val)  # noqa: E731 (frozen dataclass)
        set_("x", x)
        set_("dim", dim)
        u = _as_float("u", self.u, (n, dim))
        norm = np.linalg.norm(u, axis=1)
        if n and (not np.all(np.isfinite(norm)) or np.any(norm == 0)):
            raise InputError("Colony.u: axis vectors must be finite and non-zero")
        # normalise only what is not already a unit vector: dividing a unit vector by
        # its computed norm can change its last bit, and snapshots must be bit-exact
        off = np.abs(norm - 1.0) > 1e-12
        if off.any():
            u = u.copy()
            u[off] /= norm[off, None]
        set_("u", u)
        set_("length", _as_float("length", self.length, (n,)))
        ids = np.arange(n, dtype=np.int64) if self.id is None else np.asarray(self.id, dtype=np.int64)
        if ids.shape != (n,):
            raise InputError(f"Colony.id: expected shape ({n},), got {ids.shape}")
        set_("id", np.ascontiguousarray(ids))
        par = np.full(n, -1, dtype=np.int64) if self.parent is None else np.asarray(self.parent, dtype=np.int64)
        if par.shape != (n,):
            raise InputError(f"Colony.parent: expected shape ({n},), got {par.shape}")
        set_("parent", np.ascontiguousarray(par))
        nan = np.full(n, np.nan)
        set_("l_split", nan.copy() if self.l_split is None else _as_float("l_split", self.l_split, (n,)))
        set_("birth_time", nan.copy() if self.birth_time is None else _as_float("birth_time", self.birth_time, (n,)))
        set_("v", np.zeros((n, dim)) if self.v is None else _as_float("v", self.v, (n, dim)))
        wdim = 1 if dim == 2 else 3
        set_("omega", np.zeros((n, wdim)) if self.omega is None else _as_float("omega", self.omega, (n, wdim)))
        set_("t", float(self.t))
        set_("step", int(self.step))
        set_("diameter", float(self.diameter))

    # ------------------------------------------------------------------ helpers
    @property
    def n(self) -> int:
        """Number of cells N."""
        return self.x.shape[0]

    def __len__(self) -> int:
        return self.n

    @property
    def theta(self) -> np.ndarray:
        """(N,) in-plane orientation angle atan2(u_y, u_x) in radians (2D only)."""
        return np.arctan2(self.u[:, 1], self.u[:, 0])

    def endpoints(self) -> tuple[np.ndarray, np.ndarray]:
        """The two ends of each axis segment, ``x ± (l - d)/2 · u``.

        Returns two (N, dim) arrays. The axis segment is the cylinder part of the
        spherocylinder; the caps of radius d/2 extend beyond it.
        """
        half = 0.5 * np.maximum(self.length - self.diameter, 0.0)[:, None] * self.u
        return self.x - half, self.x + half

    def subset(self, index) -> "Colony":
        """A new Colony with the cells selected by ``index`` (mask or integer array)."""
        return replace(
            self,
            x=self.x[index], u=self.u[index], length=self.length[index], id=self.id[index],
            parent=self.parent[index], l_split=self.l_split[index], v=self.v[index],
            omega=self.omega[index], birth_time=self.birth_time[index],
        )

    def validate_finite(self) -> None:
        """Raise InputError (a ValueError) naming the field when positions, axes or lengths are not finite."""
        for name in ("x", "u", "length"):
            a = getattr(self, name)
            if not np.all(np.isfinite(a)):
                bad = int(np.flatnonzero(~np.isfinite(a).reshape(len(a), -1).all(axis=1))[0])
                raise InputError(f"Colony.{name}: non-finite value at cell index {bad} (id {self.id[bad]})")
        if np.any(self.length <= 0):
            bad = int(np.flatnonzero(self.length <= 0)[0])
            raise InputError(f"Colony.length: must be positive, got {self.length[bad]} at cell index {bad}")
