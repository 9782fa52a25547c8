"""Layers of a 3D colony on a substrate: which cells have left the first layer.

A cell is **out of the first layer** when its whole axis segment lies above z = 1 d, the
extrusion criterion (a cell of the first layer lies flat at z ~ d/2, its axis
at height d/2; a cell resting on top of it has its axis at about 3d/2). The lowest point
of the axis of a rod with centre height z, axis u and length l is z - (l - d)/2 |u_z|.

Units are reduced: lengths in cell diameters d.
"""
from __future__ import annotations

import numpy as np

from ...errors import InputError

__all__ = ["EXTRUSION_HEIGHT", "axis_bottom", "out_of_first_layer", "layer_fraction", "layer_summary"]

#: A cell's axis must lie wholly above this height [d] to count as out of the first layer.
EXTRUSION_HEIGHT = 1.0


def _check(x, u, length):
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    length = np.asarray(length, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3 or u.shape != x.shape or length.shape != (len(x),):
        raise InputError(f"layers: a 3D colony is needed (centres and axes (N, 3), lengths (N,)), got x "
                         f"{x.shape}, u {u.shape}, length {length.shape}")
    return x, u, length


def axis_bottom(x, u, length, diameter: float = 1.0) -> np.ndarray:
    """Height [d] of the lowest point of each axis segment, (N,): z - (l - d)/2 |u_z|, from
    centres ``x`` (N, 3) [d], unit axes ``u`` (N, 3) and lengths ``length`` (N,) [d]."""
    x, u, length = _check(x, u, length)
    half = 0.5 * np.maximum(length - diameter, 0.0)
    return x[:, 2] - half * np.abs(u[:, 2])


def out_of_first_layer(x, u, length, diameter: float = 1.0, height: float = EXTRUSION_HEIGHT) -> np.ndarray:
    """(N,) bool: the cells whose axis lies wholly above z = ``height`` d (default 1 d)."""
    return axis_bottom(x, u, length, diameter) > height * diameter


def layer_fraction(colony, height: float = EXTRUSION_HEIGHT) -> float:
    """Fraction of the cells of a 3D :class:`~sessile.colony.Colony` out of the first layer
    (:func:`out_of_first_layer`), in [0, 1]; NaN for an empty colony."""
    if colony.dim != 3:
        raise InputError(f"layers: the layer measure needs a 3D colony, got a {colony.dim}D one")
    if colony.n == 0:
        return float("nan")
    return float(np.mean(out_of_first_layer(colony.x, colony.u, colony.length, colony.diameter, height)))


def layer_summary(colony, height: float = EXTRUSION_HEIGHT) -> dict:
    """``{"n_cells", "n_out_of_first_layer", "fraction_out_of_first_layer", "max_height"}`` of a
    3D colony: the counts, the fraction (:func:`layer_fraction`) and the highest centre [d]."""
    frac = layer_fraction(colony, height)
    n_out = int(np.sum(out_of_first_layer(colony.x, colony.u, colony.length, colony.diameter, height)))
    return {"n_cells": int(colony.n), "n_out_of_first_layer": n_out, "fraction_out_of_first_layer": frac,
            "max_height": float(np.max(colony.x[:, 2])) if colony.n else float("nan")}
