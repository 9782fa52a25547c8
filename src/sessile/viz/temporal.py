"""Figures of temporal microdomains (:mod:`sessile.analysis.temporal`).

- :func:`domain_colours`: one colour per shared domain id for the whole time-lapse, so a
  domain keeps its colour from frame to frame; domains that touch in any frame get
  different colours (networkx greedy colouring of the domain graph of all frames).
- :func:`alluvial_figure`: the domain "river" plot. Each analysed frame is a column of
  stacked bars, one per domain, of height its fraction of the frame's cells; ribbons join
  each domain to the domains of the next frame that its cells' descendants belong to.
- :func:`colony_frames`: the colony in every analysed frame, cells coloured by domain.
- :func:`write_colony_movie`: those frames as an MP4 through matplotlib's ``FFMpegWriter``
  when ffmpeg is installed, as numbered PNG files otherwise.

Figures are built without pyplot, as in :mod:`sessile.viz.figures`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure

from ..colony import Colony
from ..errors import InputError
from .colony import domain_colors, plot_colony

__all__ = ["domain_colours", "alluvial_figure", "colony_frames", "write_colony_movie", "ffmpeg_available",
           "sweep_figure", "write_temporal_outputs"]


def domain_colours(result) -> np.ndarray:
    """(K, 4) RGBA colour of each shared domain id of ``result`` (a TemporalDomains)."""
    supra, labels = result.supra, result.labels
    node_colours = domain_colors(labels, edges=(supra.intra_i, supra.intra_j))
    k = int(labels.max()) + 1 if labels.size else 0
    out = np.zeros((k, 4))
    out[labels] = node_colours
    return out


def _flows(result, t: int):
    """(a, b, ancestors, cells) for the frame pair (t-1, t): the distinct ancestor cells of
    domain a in frame t-1 whose descendants are in domain b, and those descendants."""
    supra, labels = result.supra, result.labels
    lo, hi = supra.offsets[t], supra.offsets[t + 1]
    anc = supra.ancestor[lo:hi]
    has = anc >= 0
    a, b = labels[anc[has]], labels[lo:hi][has]
    pairs, cells = np.unique(np.column_stack([a, b]), axis=0, return_counts=True)
    anc_pairs = np.unique(np.column_stack([anc[has], b]), axis=0)
    _, ancestors = np.unique(np.column_stack([labels[anc_pairs[:, 0]], anc_pairs[:, 1]]), axis=0,
                                     return_counts=True)
    return pairs[:, 0], pairs[:, 1], ancestors, cells


def alluvial_figure(result, *, min_fraction: float = 0.0, figsize=(8, 4.5), bar_width: float = 0.3) -> Figure:
    """The domain river plot of a TemporalDomains ``result``.

    Columns sit at the analysed frames' times [sqrt(d/g)]; each domain's bar has the height
    of its fraction of the frame's cells and the domain's stable colour; domains are
    stacked in id order (ids count up in order of first appearance), so a domain keeps its
    place. Ribbons start with the width of the ancestors' fraction of frame t-1 and end with
    the descendants' fraction of frame t. Domains below ``min_fraction`` of every frame
    they appear in are drawn grey.
    """
    supra, data, labels = result.supra, result.data, result.labels
    times = data.times
    colours = domain_colours(result)
    k = colours.shape[0]
    counts = np.zeros((supra.n_frames, k))
    np.add.at(counts, (supra.frame_of, labels), 1)
    frac = counts / np.maximum(counts.sum(axis=1, keepdims=True), 1)
    small = frac.max(axis=0) < min_fraction
    colours[small] = (0.75, 0.75, 0.75, 1.0)
    top = np.cumsum(frac, axis=1)
    bottom = top - frac
    span = float(times[-1] - times[0]) or 1.0
    half = 0.5 * bar_width * span / max(supra.n_frames - 1, 1)
    fig = Figure(figsize=figsize)
    ax = fig.add_axes((0.09, 0.13, 0.88, 0.8))
    bars, bar_colours = [], []
    for t in range(supra.n_frames):
        for d in np.flatnonzero(frac[t] > 0):
            x0, x1 = times[t] - half, times[t] + half
            bars.append([(x0, bottom[t, d]), (x1, bottom[t, d]), (x1, top[t, d]), (x0, top[t, d])])
            bar_colours.append(colours[d])
    ribbons, ribbon_colours = [], []
    s = np.linspace(0.0, 1.0, 16)
    smooth = 3 * s ** 2 - 2 * s ** 3  # a smoothstep between the two bars
    for t in range(1, supra.n_frames):
        a, b, ancestors, cells = _flows(result, t)
        n_prev, n_cur = counts[t - 1].sum(), counts[t].sum()
        out_pos = bottom[t - 1].copy()
        in_pos = bottom[t].copy()
        order_out = np.lexsort((b, a))  # within a source bar, by target id
        y_out = np.zeros(a.size)
        for idx in order_out:
            y_out[idx] = out_pos[a[idx]]
            out_pos[a[idx]] += ancestors[idx] / n_prev
        y_in = np.zeros(a.size)
        for idx in np.lexsort((a, b)):  # within a target bar, by source id
            y_in[idx] = in_pos[b[idx]]
            in_pos[b[idx]] += cells[idx] / n_cur
        x = times[t - 1] + half + (times[t] - times[t - 1] - 2 * half) * s
        for idx in range(a.size):
            lo = y_out[idx] + (y_in[idx] - y_out[idx]) * smooth
            w0, w1 = ancestors[idx] / n_prev, cells[idx] / n_cur
            hi = lo + w0 + (w1 - w0) * smooth
            ribbons.append(np.concatenate([np.column_stack([x, lo]), np.column_stack([x[::-1], hi[::-1]])]))
            ribbon_colours.append((*colours[b[idx]][:3], 0.45))
    ax.add_collection(PolyCollection(ribbons, facecolors=ribbon_colours, edgecolors="none"))
    ax.add_collection(PolyCollection(bars, facecolors=bar_colours, edgecolors="none"))
    ax.set_xlim(times[0] - 2 * half, times[-1] + 2 * half)
    ax.set_ylim(0, 1)
    ax.set_xlabel("t [(d/g)^1/2]")
    ax.set_ylabel("fraction of cells")
    ax.set_title(f"temporal domains (omega = {result.omega:g}; {k} domains)", fontsize=10)
    return fig


def _frame_limits(colonies) -> tuple[np.ndarray, np.ndarray]:
    drawn = [c for c in colonies if c.n]
    if not drawn:
        return np.zeros(2), np.ones(2)
    lo = np.min([c.x[:, :2].min(axis=0) - 0.5 * c.length.max() for c in drawn], axis=0)
    hi = np.max([c.x[:, :2].max(axis=0) + 0.5 * c.length.max() for c in drawn], axis=0)
    return lo, hi


def _draw_frame(ax, result, colony, t: int, colours, limits) -> None:
    plot_colony(colony, color_by="orientation", ax=ax)
    coll = ax.collections[-1]
    coll.set_array(None)  # the capsules take their domain's colour instead of the angle
    cell_colours = colours[result.frame_labels(t)]
    if colony.dim == 3:
        # plot_colony draws 3D cells far to near (by z, stably); the colours follow that order
        cell_colours = cell_colours[np.argsort(colony.x[:, 2], kind="stable")]
    coll.set_facecolor(cell_colours)
    ax.set_xlim(limits[0][0], limits[1][0])
    ax.set_ylim(limits[0][1], limits[1][1])
    ax.set_title(f"frame {int(result.data.frames[t])}, t = {result.data.times[t]:.3g}", fontsize=10)


def _checked_colonies(result, colonies) -> list:
    colonies = list(colonies)
    if len(colonies) != result.supra.n_frames:
        raise InputError(f"colonies: expected {result.supra.n_frames} frames, got {len(colonies)}")
    for t, colony in enumerate(colonies):
        if not isinstance(colony, Colony) or colony.n != result.data.sizes[t]:
            raise InputError(f"colonies: item {t} is not the Colony of analysed frame {int(result.data.frames[t])}")
    return colonies


def colony_frames(result, colonies, *, figsize=(5, 5)):
    """Yield one Figure per analysed frame: the colony with cells in their domain's stable
    colour, all with the same axes limits (the union of the frames' extents)."""
    colonies = _checked_colonies(result, colonies)
    colours, limits = domain_colours(result), _frame_limits(colonies)
    for t, colony in enumerate(colonies):
        fig = Figure(figsize=figsize)
        _draw_frame(fig.add_axes((0.12, 0.1, 0.85, 0.82)), result, colony, t, colours, limits)
        yield fig


def ffmpeg_available() -> bool:
    """Whether matplotlib finds an ffmpeg executable for its ``FFMpegWriter``."""
    from matplotlib import animation

    return animation.writers.is_available("ffmpeg")


#: Size [inch] and resolution [dpi] of the movie's frames: 600 x 600 pixels, even on both
#: sides as the H.264 encoder's yuv420p format needs.
MOVIE_FIGSIZE, MOVIE_DPI = (5, 5), 120


def write_colony_movie(result, colonies, out_dir, *, fps: int = 5, movie: bool | None = None) -> list[Path]:
    """Write the colony over time to ``out_dir``: ``colony.mp4`` (``FFMpegWriter``, H.264,
    ``fps`` frames per second, one frame per analysed frame) when ffmpeg exists (or
    ``movie=True``), else ``colony_frames/frame_<k>.png`` with k the trajectory frame index.
    The movie is encoded under a temporary name and renamed into place, so a failed encoding
    leaves no truncated ``colony.mp4``. Returns the paths."""
    from ..reporting.report import save_figure

    out = Path(out_dir)
    if isinstance(fps, bool) or not isinstance(fps, (int, np.integer)) or fps < 1:
        raise InputError(f"fps: expected a whole number of frames per second >= 1, got {fps!r}")
    use_movie = ffmpeg_available() if movie is None else bool(movie)
    if use_movie and not ffmpeg_available():
        raise InputError("movie: an MP4 needs ffmpeg, which matplotlib does not find "
                         "(install it, or set rcParams['animation.ffmpeg_path'])")
    out.mkdir(parents=True, exist_ok=True)
    if not use_movie:
        paths = []
        for t, fig in enumerate(colony_frames(result, colonies)):
            paths += save_figure(fig, out / "colony_frames" / f"frame_{int(result.data.frames[t]):05d}")
        return paths
    from matplotlib.animation import FFMpegWriter

    colonies = _checked_colonies(result, colonies)
    colours, limits = domain_colours(result), _frame_limits(colonies)
    path = out / "colony.mp4"
    # ffmpeg picks the container from the extension, so the temporary name keeps ".mp4"
    tmp = out / ".colony.partial.mp4"
    fig = Figure(figsize=MOVIE_FIGSIZE)
    ax = fig.add_axes((0.12, 0.1, 0.85, 0.82))
    writer = FFMpegWriter(fps=int(fps))
    try:
        with writer.saving(fig, str(tmp), dpi=MOVIE_DPI):
            for t, colony in enumerate(colonies):
                ax.clear()  # one Figure is recorded; each frame is drawn into it afresh
                _draw_frame(ax, result, colony, t, colours, limits)
                writer.grab_frame()
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return [path]


def sweep_figure(sweep, recommended: float | None = None, figsize=(5, 3.6)) -> Figure:
    """Persistence and mean static quality against omega (the omega sweep), the recommended
    omega marked. omega = 0 is drawn at the left edge of the logarithmic axis."""
    omega = np.asarray(sweep["omega"], dtype=float)
    positive = omega[omega > 0]
    floor = positive.min() / 2 if positive.size else 1.0
    x = np.where(omega > 0, omega, floor)
    fig = Figure(figsize=figsize)
    ax = fig.add_axes((0.14, 0.15, 0.7, 0.75))
    ax.plot(x, sweep["persistence"], "o-", color="C0", label="persistence")
    ax.set_xscale("log")
    ax.set_xlabel("omega (0 drawn at the left edge)")
    ax.set_ylabel("persistence", color="C0")
    ax2 = ax.twinx()
    ax2.plot(x, sweep["quality"], "s--", color="C1", label="mean static Q")
    ax2.set_ylabel("mean static quality", color="C1")
    if recommended is not None:
        ax.axvline(recommended if recommended > 0 else floor, color="0.4", lw=0.8, ls=":")
    ax.set_title("omega sweep", fontsize=10)
    return fig


def write_temporal_outputs(result, colonies, out_dir, *, sweep=None, recommended: float | None = None,
                           figures: bool = True, overwrite: bool = False, movie: bool | None = None) -> list[Path]:
    """The tables (:func:`sessile.reporting.temporal.write_temporal_tables`) and, with
    ``figures``, ``figures/alluvial.png``, ``figures/omega_sweep.png`` (with a sweep) and the
    colony over time (:func:`write_colony_movie`, under ``figures/``). Returns the paths."""
    from ..reporting.report import save_figure
    from ..reporting.temporal import write_temporal_tables

    paths = write_temporal_tables(result, out_dir, sweep=sweep, overwrite=overwrite)
    if figures:
        fig_dir = Path(out_dir) / "figures"
        paths += save_figure(alluvial_figure(result), fig_dir / "alluvial")
        if sweep is not None:
            paths += save_figure(sweep_figure(sweep, recommended), fig_dir / "omega_sweep")
        paths += write_colony_movie(result, colonies, fig_dir, movie=movie)
    return paths
