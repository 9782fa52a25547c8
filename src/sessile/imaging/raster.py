"""The capsule rasteriser of :mod:`sessile.imaging.render`, compiled with numba.

Kept apart from the optics so that editing the optics does not change this file: numba's
disk cache of every sessile kernel is stamped with the kernel-bearing sources
(:mod:`sessile.jit`).
"""
from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["rasterise_capsules"]


@numba.njit(cache=True)
def _rasterise(cx, cy, ax, ay, half, slope, ztop, radius, scale, thick, label, top):  # pragma: no cover - compiled
    height, width = label.shape
    r2 = radius * radius
    for k in range(cx.shape[0]):
        ex = abs(half[k] * ax[k]) + radius
        ey = abs(half[k] * ay[k]) + radius
        c0 = max(0, int(math.ceil((cx[k] - ex + 0.5) * scale - 0.5)))
        c1 = min(width - 1, int(math.floor((cx[k] + ex + 0.5) * scale - 0.5)))
        q0 = max(0, int(math.ceil((cy[k] - ey + 0.5) * scale - 0.5)))
        q1 = min(height - 1, int(math.floor((cy[k] + ey + 0.5) * scale - 0.5)))
        for row in range(q0, q1 + 1):
            y = (row + 0.5) / scale - 0.5
            for col in range(c0, c1 + 1):
                x = (col + 0.5) / scale - 0.5
                t = (x - cx[k]) * ax[k] + (y - cy[k]) * ay[k]
                if t > half[k]:
                    t = half[k]
                elif t < -half[k]:
                    t = -half[k]
                dx = x - cx[k] - t * ax[k]
                dy = y - cy[k] - t * ay[k]
                d2 = dx * dx + dy * dy
                if d2 < r2:
                    h = math.sqrt(r2 - d2)
                    surface = ztop[k] + t * slope[k] + h
                    if surface > top[row, col]:
                        top[row, col] = surface
                        label[row, col] = k + 1
                        thick[row, col] = 2.0 * h


def rasterise_capsules(centre_px, axis_px, half_px, radius_px: float, shape, *, scale: int = 1,
                       z_px=None, slope=None):
    """Thickness and labels of capsules on a pixel grid ``scale`` times finer than the camera's.

    Parameters
    ----------
    centre_px : (N, 2) float
        Capsule centres (X, Y) in camera pixels.
    axis_px : (N, 2) float
        Unit axis (X, Y) of each capsule in the image plane.
    half_px : (N,) float
        Half-length of each projected axis segment [px].
    radius_px : float
        Capsule radius d/2 [px].
    shape : (int, int)
        Camera image shape (rows, columns); the grid has ``scale`` times as many of each.
    z_px, slope : (N,) float, optional
        3D only: height of each axis centre [px] and dz/ds of the axis along the projected
        axis; the highest surface wins a pixel. Default 0 (2D: the nearest axis wins).

    Returns
    -------
    thickness : (scale Y, scale X) float32, the winning capsule's chord [px];
    labels : (scale Y, scale X) uint32, 0 for background, else cell index + 1.
    Grid pixel (row, col) is centred at X = (col + 0.5) / scale - 0.5 camera pixels.
    """
    c = np.ascontiguousarray(centre_px, dtype=np.float64).reshape(-1, 2)
    a = np.ascontiguousarray(axis_px, dtype=np.float64).reshape(-1, 2)
    n = c.shape[0]
    half = np.ascontiguousarray(np.broadcast_to(np.asarray(half_px, dtype=np.float64), (n,)))
    z = np.zeros(n) if z_px is None else np.ascontiguousarray(z_px, dtype=np.float64)
    s = np.zeros(n) if slope is None else np.ascontiguousarray(slope, dtype=np.float64)
    grid = (int(shape[0]) * scale, int(shape[1]) * scale)
    thick = np.zeros(grid, dtype=np.float32)
    label = np.zeros(grid, dtype=np.uint32)
    top = np.full(grid, -np.inf)
    if n:
        _rasterise(np.ascontiguousarray(c[:, 0]), np.ascontiguousarray(c[:, 1]), np.ascontiguousarray(a[:, 0]),
                   np.ascontiguousarray(a[:, 1]), half, s, z, float(radius_px), float(scale), thick, label, top)
    return thick, label


