"""Draw a colony to scale: every cell as its capsule outline, in one PolyCollection.

Coloured by orientation (theta mod pi on a cyclic colormap, thesis Fig 5.1) or by
microdomain, with adjacent domains in distinct colours: the domains are aggregated
into a graph (two domains are adjacent when a contact edge joins them) and
coloured with networkx's greedy colouring (thesis §4.5.1, Fig 5.7).

One collection holds all cells, so 1e5 cells draw in a few seconds (larger
colonies are rasterised inside PDFs). Axes are in
units of the cell diameter d with equal aspect. 3D colonies are drawn in their xy
projection (``view="top"``, the upper cells drawn last, over the lower ones) or their xz
projection (``view="side"``, looking along +y, the nearer cells drawn last); the projection
of a spherocylinder is the capsule of its projected axis. ``color_by="height"`` colours a
3D cell by its centre height z [d].
"""
from __future__ import annotations

import logging

import matplotlib
import networkx as nx
import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import PolyCollection
from matplotlib.colors import Colormap, ListedColormap, Normalize
from matplotlib.figure import Figure

from ..colony import Colony
from ..errors import InputError

__all__ = ["RASTERIZE_ABOVE", "VIEWS", "capsule_outlines", "domain_colors", "plot_colony"]

#: Projections of :func:`plot_colony`: name -> (the two coordinate indices drawn, axis labels).
VIEWS = {"top": ((0, 1), ("x [d]", "y [d]")), "side": ((0, 2), ("x [d]", "z [d]"))}

log = logging.getLogger(__name__)

#: Colonies with more cells than this are rasterised inside PDF output by default.
RASTERIZE_ABOVE = 20_000


def capsule_outlines(colony: Colony, n_arc: int = 8, plane: tuple[int, int] = (0, 1)) -> np.ndarray:
    """(N, 2 n_arc, 2) outline vertices [d] of each cell's capsule projected on the plane of
    the coordinates ``plane`` ((0, 1): xy; (0, 2): xz, 3D only).

    Each cap is a half circle of radius d/2 about an end of the projected axis segment,
    sampled at ``n_arc`` points.
    """
    a, b = plane
    if max(plane) >= colony.dim:
        raise InputError(f"view: a {colony.dim}D colony has no coordinate {max(plane)} (the side view is 3D only)")
    p0, p1 = colony.endpoints()
    p0 = p0[:, [a, b]]
    p1 = p1[:, [a, b]]
    axis = p1 - p0
    phi = np.arctan2(axis[:, 1], axis[:, 0])
    short = np.hypot(axis[:, 0], axis[:, 1]) < 1e-12
    phi[short] = np.arctan2(colony.u[short, b], colony.u[short, a])
    half = np.linspace(-np.pi / 2, np.pi / 2, n_arc)
    ang1 = phi[:, None] + half[None, :]            # cap about p1, facing +axis
    ang0 = ang1 + np.pi                            # cap about p0, facing -axis
    r = 0.5 * colony.diameter
    cap1 = p1[:, None, :] + r * np.stack([np.cos(ang1), np.sin(ang1)], axis=-1)
    cap0 = p0[:, None, :] + r * np.stack([np.cos(ang0), np.sin(ang0)], axis=-1)
    return np.concatenate([cap1, cap0], axis=1)


def _cmap(cmap, default: str) -> Colormap:
    if cmap is None:
        cmap = default
    if isinstance(cmap, Colormap):
        return cmap
    try:
        return matplotlib.colormaps[cmap]
    except KeyError:
        raise InputError(f"cmap: unknown matplotlib colormap {cmap!r}") from None


def domain_colors(labels, edges=None, cmap=None) -> np.ndarray:
    """(N, 4) RGBA colour of each cell such that adjacent domains differ.

    ``labels`` (N,) domain labels, ``edges`` (i, j) contact edges. The domain graph is
    coloured greedily (networkx ``greedy_color``, largest-first); the colour classes
    are drawn from ``cmap`` (default tab10, tab20 or hsv, by how many are needed).
    Without edges, domains get the palette in label order and adjacency is not checked.
    """
    lab = np.asarray(labels)
    if lab.ndim != 1:
        raise InputError(f"labels: expected an (N,) array of domain labels, got shape {lab.shape}")
    uniq, inv = np.unique(lab, return_inverse=True)
    inv = inv.reshape(-1)
    k = len(uniq)
    if edges is None:
        log.warning("domain colours without contact edges: adjacent domains may share a colour")
        klass = np.arange(k)
    else:
        i, j = (np.asarray(e, dtype=np.int64) for e in edges)
        if i.shape != j.shape or (i.size and (min(i.min(), j.min()) < 0 or max(i.max(), j.max()) >= len(lab))):
            raise InputError(f"edges: expected two equal-length arrays of cell indices in [0, {len(lab)})")
        a, b = inv[i], inv[j]
        cross = a != b
        pairs = np.unique(np.sort(np.column_stack([a[cross], b[cross]]), axis=1), axis=0)
        graph = nx.Graph()
        graph.add_nodes_from(range(k))
        graph.add_edges_from(map(tuple, pairs.tolist()))
        colouring = nx.greedy_color(graph, strategy="largest_first")
        klass = np.array([colouring[d] for d in range(k)], dtype=np.int64)
    m = int(klass.max()) + 1 if k else 1
    if cmap is None:
        cmap = "tab10" if m <= 10 else "tab20" if m <= 20 else "hsv"
    cm = _cmap(cmap, "tab10")
    if isinstance(cm, ListedColormap) and cm.N >= m:
        palette = np.asarray(cm(np.arange(m)))
    else:
        palette = np.asarray(cm(np.arange(m) / m))
    return palette[klass[inv]]


def plot_colony(colony: Colony, *, color_by: str = "orientation", labels=None, edges=None,
                ax: Axes | None = None, cmap=None, edgecolor="none", linewidth: float = 0.3,
                n_arc: int = 8, rasterized: bool | None = None, view: str = "top") -> Axes:
    """Draw ``colony`` as capsules to scale and return the Axes.

    Parameters
    ----------
    color_by : "orientation" (theta mod pi on ``cmap``, default the cyclic "twilight";
        the collection carries the angle, so ``fig.colorbar(ax.collections[-1])`` works)
        or "domain" (needs ``labels`` (N,); ``edges`` = (i, j) contact edges make
        adjacent domains differ) or "height" (3D: the centre height z [d] on ``cmap``, default
        "viridis"; the collection carries it, for a colorbar).
    view : "top" (the xy projection, the default) or "side" (3D: the xz projection); see
        :data:`VIEWS`. In 3D the cells are drawn from the far side to the near one (top: by
        z, side: by -y), so nearer cells cover those behind them.
    ax : Axes to draw into; default a new Figure (not registered with pyplot).
    edgecolor, linewidth : outline of the capsules ("none" for no outline).
    rasterized : draw the cells as an image inside vector output (PDF); default: when
        the colony has more than ``RASTERIZE_ABOVE`` cells, which keeps PDFs of large
        colonies small and fast to write.
    """
    if not isinstance(colony, Colony):
        raise InputError(f"colony: expected a Colony, got {type(colony).__name__}")
    if color_by not in ("orientation", "domain", "height"):
        raise InputError(f"color_by: expected 'orientation', 'domain' or 'height', got {color_by!r}")
    if view not in VIEWS:
        raise InputError(f"view: expected 'top' or 'side', got {view!r}")
    if color_by == "height" and colony.dim != 3:
        raise InputError(f"color_by: 'height' needs a 3D colony, got a {colony.dim}D one")
    plane, (xlabel, ylabel) = VIEWS[view]
    if ax is None:
        ax = Figure(figsize=(6, 6)).add_subplot()
    order = np.arange(colony.n)
    if colony.dim == 3:  # painter's order: far cells first
        order = np.argsort(colony.x[:, 2] if view == "top" else -colony.x[:, 1], kind="stable")
    verts = capsule_outlines(colony, n_arc, plane)[order]
    coll = PolyCollection(verts, edgecolors=edgecolor, linewidths=linewidth)
    coll.set_rasterized(colony.n > RASTERIZE_ABOVE if rasterized is None else bool(rasterized))
    if color_by == "orientation":
        theta = np.mod(np.arctan2(colony.u[:, 1], colony.u[:, 0]), np.pi)
        coll.set_array(theta[order])
        coll.set_cmap(_cmap(cmap, "twilight"))
        coll.set_norm(Normalize(0.0, np.pi))
    elif color_by == "height":
        z = colony.x[:, 2]
        coll.set_array(z[order])
        coll.set_cmap(_cmap(cmap, "viridis"))
        top = float(np.max(z)) if colony.n else 1.0
        coll.set_norm(Normalize(0.0, max(top, 1.5 * colony.diameter)))
    else:
        if labels is None:
            raise InputError("labels: color_by='domain' needs the domain label of every cell")
        if np.shape(labels) != (colony.n,):
            raise InputError(f"labels: expected shape ({colony.n},), got {np.shape(labels)}")
        coll.set_facecolor(domain_colors(labels, edges, cmap)[order])
    ax.add_collection(coll)
    if colony.n:
        lo = verts.reshape(-1, 2).min(axis=0)
        hi = verts.reshape(-1, 2).max(axis=0)
        pad = 0.02 * max(float(np.max(hi - lo)), 1.0)
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    return ax
