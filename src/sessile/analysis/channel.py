"""Alignment of a colony in a channel (Volfson et al. 2008): nematic order relative to the
channel axis, as profiles along and across the channel and in time.

The channel runs along x, centred on the origin, with walls at y = -w/2 and y = +w/2
(``[walls] kind = "channel"``, docs/model.md "Walls and channels"). With phi the angle of
a cell's axis to the channel axis (x), taken modulo pi (rods are head-tail symmetric),
and averages over the cells of a set (each cell counts once):

- ``S``: the 2D nematic order, the largest eigenvalue of the tensor Q = 2 <u u> - I,
  S = sqrt(<cos 2 phi>^2 + <sin 2 phi>^2) in [0, 1] (0: isotropic, 1: all parallel),
  whatever the common direction;
- ``S_axis`` = <cos 2 phi> in [-1, 1]: the order *relative to the channel axis*
  (+1: all along the channel, -1: all across it, 0: isotropic or at 45 degrees);
- ``director_deg``: the mean orientation, psi = (1/2) atan2(<sin 2 phi>, <cos 2 phi>), in
  degrees in (-90, 90] (0: along the channel);
- ``angle_deg``: the mean acute angle of the cells to the channel axis, <|phi|> with phi
  folded into [0, 90] degrees (45 for an isotropic set).

**3D colonies** (``run.dimensions = 3``, a channel on the substrate z = 0): positions and
axes are (N, 3), and every measure above is taken on the axes *projected onto the
substrate plane*, phi = atan2(u_y, u_x) the azimuth of the axis, so a 3D colony lying flat
gives exactly its 2D values. Why the projection and not the 3D nematic tensor
Q3 = (3 <u u> - I)/2: the channel's walls, the outflow along x and the alignment Volfson
et al. describe all act in the substrate plane, and S_axis must keep its meaning (+1 along,
-1 across, 0 in-plane isotropic); with Q3, S_axis = <P2(u_x)> of a flat in-plane isotropic
layer is 1/4, not 0, and a flat layer all across the channel gives -1/2, so tilt out of the
plane and in-plane order would be mixed in one number. How far the cells leave the plane is
reported on its own, ``tilt_deg`` = <asin |u_z|> (0 for a flat layer; only for 3D input);
the analysis module :mod:`sessile.analysis.measures.layers` counts cells out of the first
layer. A cell standing upright (u_x = u_y = 0) has no azimuth and counts as phi = 0; it has
measure zero in a colony on a substrate. Binning across the channel uses y, as in 2D; the
``fill`` of :func:`channel_alignment_in_time` is the cells' footprint area (a second layer
counts again), so it may exceed 1 in 3D.

Units: positions in cell diameters d, time in sqrt(d/g).
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

__all__ = ["orientation_order", "channel_profiles", "channel_alignment_in_time"]

_COLUMNS = ["n", "S", "S_axis", "director_deg", "angle_deg"]


def _planar(a):
    """Centres or axes as (N, 2) (x, y) and, for 3D input (N, 3), the z column (else None).
    A flat array is read as 2D pairs, or as one 3D vector when it has 3 entries."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 1:
        a = a.reshape(1, 3) if a.size == 3 else a.reshape(-1, 2)
    if a.ndim != 2 or a.shape[1] not in (2, 3):
        raise ValueError(f"expected (N, 2) or (N, 3) coordinates, got shape {a.shape}")
    return a[:, :2], (a[:, 2] if a.shape[1] == 3 else None)


def orientation_order(u) -> dict:
    """Nematic order of the unit axes ``u`` (N, 2), or (N, 3) projected onto the plane z = 0,
    relative to the x axis: a dict with n, S, S_axis, director_deg and angle_deg (module
    docstring), plus ``tilt_deg`` for 3D axes; NaN for an empty set."""
    uv, uz = _planar(u)
    n = len(uv)
    if n == 0:
        out = {"n": 0, "S": math.nan, "S_axis": math.nan, "director_deg": math.nan, "angle_deg": math.nan}
        if uz is not None:
            out["tilt_deg"] = math.nan
        return out
    phi = np.arctan2(uv[:, 1], uv[:, 0])
    c2 = float(np.mean(np.cos(2 * phi)))
    s2 = float(np.mean(np.sin(2 * phi)))
    acute = np.abs(np.arctan(np.divide(uv[:, 1], uv[:, 0], out=np.full(n, np.inf), where=uv[:, 0] != 0)))
    acute[(uv[:, 0] == 0) & (uv[:, 1] == 0)] = 0.0  # upright: azimuth 0 (module docstring)
    out = {"n": n, "S": math.hypot(c2, s2), "S_axis": c2, "director_deg": math.degrees(0.5 * math.atan2(s2, c2)),
           "angle_deg": float(np.degrees(acute).mean())}
    if uz is not None:
        out["tilt_deg"] = float(np.degrees(np.arcsin(np.clip(np.abs(uz), 0.0, 1.0))).mean())
    return out


def channel_profiles(colony, width: float, length: float | None = None, *, bins_along: int = 10,
                     bins_across: int = 5) -> pd.DataFrame:
    """Profiles of the order (:func:`orientation_order`) along and across the channel.

    ``colony``: a :class:`~sessile.colony.Colony` (or any object with ``x`` (N, 2) or
    (N, 3) centres [d] and ``u`` unit axes alike; 3D: projected, module docstring);
    ``width`` w [d]; ``length`` L [d] of the channel (its
    open ends at x = +-L/2; default: the extent of the cells, symmetric about x = 0).
    Along: ``bins_along`` equal bins of x over [-L/2, L/2]; across: ``bins_across`` equal
    bins of y over [-w/2, w/2]. Cells are binned by their centre.

    Returns a DataFrame with one row per bin: ``profile`` ("along" or "across"), ``lo``,
    ``hi``, ``centre`` (bin edges and middle, in d), then n, S, S_axis, director_deg,
    angle_deg (and tilt_deg for a 3D colony). Because the colony is symmetric about x = 0, ``|x|`` profiles follow by
    pooling mirror bins; they are not pooled here.
    """
    x, _ = _planar(colony.x)
    u = np.asarray(colony.u, dtype=np.float64)
    if not width > 0:
        raise ValueError(f"width must be positive, got {width}")
    half_l = 0.5 * float(length) if length is not None else float(np.abs(x[:, 0]).max(initial=0.0)) + 1e-9
    rows = []
    for profile, coord, half, bins in (("along", x[:, 0], half_l, bins_along), ("across", x[:, 1], 0.5 * width,
                                                                                  bins_across)):
        edges = np.linspace(-half, half, int(bins) + 1)
        which = np.clip(np.searchsorted(edges, coord, side="right") - 1, 0, int(bins) - 1)
        inside = np.abs(coord) <= half
        for b in range(int(bins)):
            sel = inside & (which == b)
            rows.append({"profile": profile, "lo": edges[b], "hi": edges[b + 1],
                         "centre": 0.5 * (edges[b] + edges[b + 1]), **orientation_order(u[sel])})
    columns = _COLUMNS + (["tilt_deg"] if u.ndim == 2 and u.shape[1] == 3 else [])
    return pd.DataFrame(rows, columns=["profile", "lo", "hi", "centre", *columns])


def channel_alignment_in_time(frames, width: float, length: float | None = None, *, diameter: float = 1.0,
                              core: float | None = None) -> pd.DataFrame:
    """The order of every frame of a channel run, in time.

    ``frames``: an iterable of colonies (a :class:`~sessile.io.trajectory.Trajectory`, or a
    list); ``width`` w and ``length`` L [d] as in :func:`channel_profiles`. ``core``: if
    given, a second set of columns (suffix ``_core``) over the cells with |x| < core [d]
    only, the middle of the channel where the colony started.

    Returns a DataFrame with one row per frame: ``t`` [sqrt(d/g)], ``n``, S, S_axis,
    director_deg, angle_deg (and tilt_deg for 3D frames; module docstring), ``extent`` (the
    largest |x| of a centre [d]) and ``fill``, the area of the cells over the area of the
    channel they span, sum(l d - (1 - pi/4) d^2)
    / (w * 2 extent) (the packing fraction of the occupied part; with L set, ``fill_channel``
    over w L as well).
    """
    rows = []
    for colony in frames:
        x, _ = _planar(colony.x)
        u = np.asarray(colony.u, dtype=np.float64)
        lengths = np.asarray(colony.length, dtype=np.float64)
        area = float(np.sum(lengths * diameter - (1 - math.pi / 4) * diameter ** 2))
        extent = float(np.abs(x[:, 0]).max(initial=0.0))
        row = {"t": float(colony.t), **orientation_order(u), "extent": extent,
               "fill": area / (width * max(2 * extent + diameter, diameter))}
        if length is not None:
            row["fill_channel"] = area / (width * float(length))
        if core is not None:
            sel = np.abs(x[:, 0]) < core
            row.update({f"{k}_core": v for k, v in orientation_order(u[sel]).items()})
        rows.append(row)
    return pd.DataFrame(rows)
