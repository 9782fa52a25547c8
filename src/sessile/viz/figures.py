"""Analysis figures (thesis chapter 5), written as PNG (and PDF on request) with :func:`save_figure`.

Every ``*_figure`` function takes plain arrays (so it works on results of any
origin, e.g. ``res.r, res.g`` of :func:`sessile.analysis.measures.structure.radial_distribution`),
draws into ``ax`` when given (to overlay several curves, e.g. successive times)
or into a new Figure, and returns the Figure. Figures are built without pyplot,
so nothing needs a screen and nothing accumulates in pyplot's global state.
"""
from __future__ import annotations


import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..reporting.report import PNG_DPI, save_figure  # noqa: F401 - re-exported (writing files is the outputs' job)
from ..errors import InputError
from .colony import plot_colony

__all__ = [
    "PNG_DPI", "save_figure", "colony_figure", "consensus_matrix_figure", "radial_distribution_figure",
    "pair_correlation_figure", "radial_order_figure", "packing_figure", "contact_angle_figure",
]


#: Fixed margins [inches] (left, bottom, right, top) of the analysis figures. A fixed
#: layout instead of matplotlib's constrained layout: laying out cost as much as drawing.
MARGINS = (0.8, 0.6, 0.2, 0.35)


def fixed_axes(figsize=(5, 3.6), margins=MARGINS) -> Axes:
    """Axes in a new Figure of ``figsize`` [in] with fixed ``margins`` [in] (left, bottom,
    right, top), room for tick labels, axis labels and a title."""
    w, h = figsize
    left, bottom, right, top = margins
    fig = Figure(figsize=figsize)
    return fig.add_axes((left / w, bottom / h, 1 - (left + right) / w, 1 - (bottom + top) / h))


def _axes(ax: Axes | None, figsize=(5, 3.6)) -> Axes:
    return fixed_axes(figsize) if ax is None else ax


def _curve(r, y, name: str) -> tuple[np.ndarray, np.ndarray]:
    r = np.asarray(r, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if r.ndim != 1 or r.shape != y.shape:
        raise InputError(f"{name}: r and values must be 1-D of equal length, got {r.shape} and {y.shape}")
    return r, y


def colony_figure(colony, *, color_by: str = "orientation", labels=None, edges=None, cmap=None,
                  title: str | None = None, colorbar: bool = True, **kwargs) -> Figure:
    """The colony as capsules (Fig 5.1 by orientation, Fig 5.7 by domain), with an
    orientation colour bar in radians when coloured by orientation."""
    bar = color_by == "orientation" and colorbar
    ax = fixed_axes((6.4, 6), (0.8, 0.6, 1.3 if bar else 0.25, 0.4))
    fig = ax.figure
    plot_colony(colony, color_by=color_by, labels=labels, edges=edges, ax=ax, cmap=cmap, **kwargs)
    if bar:
        cax = fig.add_axes((1 - 1.05 / 6.4, 0.6 / 6 + 0.1 * (5.0 / 6), 0.18 / 6.4, 0.8 * 5.0 / 6))
        cb = fig.colorbar(ax.collections[-1], cax=cax, ticks=[0, np.pi / 2, np.pi])
        cb.ax.set_yticklabels(["0", "π/2", "π"])
        cb.set_label("θ mod π")
    if title:
        ax.set_title(title)
    return fig


def consensus_matrix_figure(matrix, order=None, *, ax: Axes | None = None, cmap: str = "viridis") -> Figure:
    """Consensus matrix (co-assignment fraction over repeats, Fig 5.9).

    ``matrix`` (N, N) dense or scipy sparse, already ordered, or ordered here by
    ``order`` (N,) (e.g. reverse Cuthill-McKee).
    """
    if hasattr(matrix, "toarray"):
        matrix = matrix.toarray()
    m = np.asarray(matrix, dtype=np.float64)
    if m.ndim != 2 or m.shape[0] != m.shape[1]:
        raise InputError(f"matrix: the consensus matrix must be square, got shape {m.shape}")
    if order is not None:
        order = np.asarray(order, dtype=np.int64)
        if order.shape != (m.shape[0],) or not np.array_equal(np.sort(order), np.arange(m.shape[0])):
            raise InputError(f"order: expected a permutation of 0..{m.shape[0] - 1}")
        m = m[np.ix_(order, order)]
    ax = _axes(ax, (5.4, 4.6))
    im = ax.imshow(m, cmap=cmap, vmin=0.0, vmax=1.0, interpolation="nearest", origin="upper")
    ax.figure.colorbar(im, ax=ax, label="co-assignment fraction")
    ax.set_xlabel("cell (ordered)")
    ax.set_ylabel("cell (ordered)")
    return ax.figure


def radial_distribution_figure(r, g, *, label=None, ax: Axes | None = None) -> Figure:
    """g(r) of the bulk (Fig 5.6), with the ideal-gas level g = 1."""
    r, g = _curve(r, g, "g(r)")
    ax = _axes(ax)
    ax.plot(r, g, label=label)
    ax.axhline(1.0, color="0.5", lw=0.8, ls="--")
    ax.set_xlabel("r [d]")
    ax.set_ylabel("g(r)")
    if label is not None:
        ax.legend()
    return ax.figure


def pair_correlation_figure(r, c2, zero_crossing=None, *, label=None, ax: Axes | None = None) -> Figure:
    """C2(r) (Fig 5.12) with its first zero crossing marked by a red dot."""
    r, c2 = _curve(r, c2, "C2(r)")
    ax = _axes(ax)
    ax.plot(r, c2, label=label)
    ax.axhline(0.0, color="0.5", lw=0.8, ls="--")
    if zero_crossing is not None and np.isfinite(zero_crossing):
        ax.plot([zero_crossing], [0.0], "o", color="red", ms=5)
    ax.set_xlabel("r [d]")
    ax.set_ylabel("$C_2(r)$")
    if label is not None:
        ax.legend()
    return ax.figure


def radial_order_figure(r, s_r, *, label=None, ax: Axes | None = None) -> Figure:
    """Radial nematic order S_r(r) (Fig 5.4) with the isotropic value 2/pi."""
    r, s_r = _curve(r, s_r, "S_r(r)")
    ax = _axes(ax)
    ax.plot(r, s_r, marker=".", label=label)
    ax.axhline(2 / np.pi, color="0.5", lw=0.8, ls="--")
    ax.set_xlabel("distance from centre r [d]")
    ax.set_ylabel("$S_r(r)$")
    ax.set_ylim(0, 1)
    if label is not None:
        ax.legend()
    return ax.figure


def packing_figure(r, eta, *, label=None, ax: Axes | None = None) -> Figure:
    """Local packing fraction eta(r) against the distance from the colony centre (Fig 5.3)."""
    r, eta = _curve(r, eta, "eta(r)")
    ax = _axes(ax)
    ax.plot(r, eta, marker=".", label=label)
    ax.set_xlabel("distance from centre r [d]")
    ax.set_ylabel("local packing fraction η")
    if label is not None:
        ax.legend()
    return ax.figure


def contact_angle_figure(angle, *, bins=20, label=None, ax: Axes | None = None) -> Figure:
    """Probability density of the contact angle c = |u_i . u_j| on [0, 1] (Fig 5.5b)."""
    angle = np.asarray(angle, dtype=np.float64).ravel()
    ax = _axes(ax)
    ax.hist(angle, bins=bins, range=(0.0, 1.0), density=True, histtype="stepfilled", alpha=0.7, label=label)
    ax.set_xlabel(r"contact angle $|\hat u_i \cdot \hat u_j|$")
    ax.set_ylabel("probability density")
    ax.set_xlim(0, 1)
    if label is not None:
        ax.legend()
    return ax.figure
