"""``sessile render run.h5 [--frame -1] --out colony.png [--movie out.gif --every K]``.

Cells are drawn as capsules to scale, coloured by orientation theta mod pi (thesis Fig 5.1),
by :func:`sessile.viz.colony.plot_colony`. A 3D colony is drawn in two panels: the top view
(xy projection) over the side view (xz projection), both coloured by the centre height z [d].
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Optional

import typer

from ..analysis.growth import generation as generation_of, growth_rate
from ..errors import InputError
from ..io.safe import atomic_path, check_output
from ..io.trajectory import Trajectory

__all__ = ["render_frame", "render_movie", "register"]

log = logging.getLogger(__name__)


def _figure(size: float, dim: int = 2):
    """A figure and its axes: one panel in 2D; in 3D the top view over the side view."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if dim == 3:
        fig = Figure(figsize=(size, 1.4 * size), layout="constrained")
        FigureCanvasAgg(fig)
        return fig, list(fig.subplots(2, 1, height_ratios=[3, 1]))
    fig = Figure(figsize=(size, size), layout="constrained")
    FigureCanvasAgg(fig)  # no screen: draw with Agg
    return fig, [fig.add_subplot()]


def _draw(axes, colony, limits=None, rate=None):
    """Draw ``colony`` into ``axes`` (one panel in 2D; top and side view in 3D); ``limits``:
    per panel (xlim, ylim) to keep."""
    from ..viz.colony import plot_colony

    views = ("top", "side") if colony.dim == 3 else ("top",)
    for k, (ax, view) in enumerate(zip(axes, views)):
        ax.clear()
        plot_colony(colony, color_by="height" if colony.dim == 3 else "orientation", ax=ax, view=view)
        if limits is not None:
            ax.set_xlim(*limits[k][0])
            ax.set_ylim(*limits[k][1])
    generation = f"   g = {generation_of(colony.t, rate):.2f}" if rate else ""  # g = t alpha / ln 2
    axes[0].set_title(f"t = {colony.t:.4g}{generation}   N = {colony.n}" + ("   (top view)" if colony.dim == 3 else ""))
    if colony.dim == 3:
        axes[1].set_title("side view (looking along +y)")


def _growth_rate(traj):
    """The simulation's growth rate alpha, or None for imported colonies."""
    return growth_rate(traj)


def _check_drawable(colony, path, frame) -> None:
    try:
        colony.validate_finite()
    except InputError as exc:
        raise InputError(f"{path}: frame {frame}: {exc}") from None


def image_formats() -> dict[str, str]:
    """Image formats matplotlib's Agg canvas writes: suffix (no dot) -> description."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    return FigureCanvasAgg(Figure()).get_supported_filetypes()


def _image_format(out) -> str:
    suffix = Path(out).suffix.lower().lstrip(".")
    formats = image_formats()
    if suffix not in formats:
        raise InputError(f"--out: {out}: unknown image format {('.' + suffix) if suffix else '(no suffix)'}; "
                         f"use one of {', '.join('.' + k for k in sorted(formats))}")
    return suffix


def render_frame(path, out, frame: int = -1, *, size: float = 6.0, dpi: int = 150) -> Path:
    """Draw frame ``frame`` of trajectory ``path`` to the image ``out`` (format from suffix;
    written under a temporary name and renamed when complete)."""
    fmt = _image_format(out)
    with Trajectory(path) as traj:
        colony = traj.frame(frame)
        rate = _growth_rate(traj)
    _check_drawable(colony, path, frame)
    fig, axes = _figure(size, colony.dim)
    _draw(axes, colony, rate=rate)
    coll = axes[0].collections[-1] if axes[0].collections else None
    if coll is not None and colony.n:
        cbar = fig.colorbar(coll, ax=axes, shrink=0.8)
        cbar.set_label("height z [d]" if colony.dim == 3 else "orientation theta mod pi [rad]")
    with atomic_path(out, keep_suffix=True) as tmp:
        fig.savefig(tmp, dpi=dpi, format=fmt)
    return Path(out)


def render_movie(path, out, *, every: int = 1, fps: int = 10, size: float = 6.0, dpi: int = 100) -> Path:
    """An animated GIF of every ``every``-th frame (and the last) of trajectory ``path``.

    All frames share the view of the last frame, so growth is seen at a fixed scale.
    """
    from matplotlib.animation import FuncAnimation, PillowWriter

    if every < 1:
        raise InputError(f"--every: must be at least 1, got {every}")
    with Trajectory(path) as traj:
        if len(traj) == 0:
            raise InputError(f"{path}: has no frames to render")
        indices = list(range(0, len(traj), every))
        if indices[-1] != len(traj) - 1:
            indices.append(len(traj) - 1)
        colonies = [traj.frame(k) for k in indices]
        rate = _growth_rate(traj)
    for k, colony in zip(indices, colonies):
        _check_drawable(colony, path, k)
    fig, axes = _figure(size, colonies[-1].dim)
    _draw(axes, colonies[-1], rate=rate)
    limits = [(ax.get_xlim(), ax.get_ylim()) for ax in axes]
    anim = FuncAnimation(fig, lambda i: _draw(axes, colonies[i], limits, rate), frames=len(colonies), blit=False)
    with atomic_path(out, keep_suffix=True) as tmp:
        anim.save(tmp, writer=PillowWriter(fps=fps), dpi=dpi)
    log.info("wrote %d frames to %s", len(colonies), out)
    return Path(out)


def register(app: typer.Typer) -> None:
    @app.command("render")
    def render(
        path: Path = typer.Argument(..., help="sessile trajectory (.h5)"),
        frame: int = typer.Option(-1, "--frame", help="frame to draw (negative: from the end)"),
        out: Optional[Path] = typer.Option(None, "--out", "-o", help="image file (default: <input>.png)"),
        movie: Optional[Path] = typer.Option(None, "--movie", help="also write an animated GIF of the frames"),
        every: int = typer.Option(1, "--every", help="movie: use every K-th frame"),
        fps: int = typer.Option(10, "--fps", help="movie: frames per second"),
        dpi: int = typer.Option(150, "--dpi", help="image resolution"),
        overwrite: bool = typer.Option(False, "--overwrite", help="replace existing image files"),
    ) -> None:
        """Draw the colony as capsules to scale, coloured by orientation (3D: a top and a side
        view, coloured by height)."""
        if movie is not None and movie.suffix.lower() != ".gif":
            raise InputError(f"--movie: {movie} must be a .gif file (Pillow GIF writer)")
        if out is None and movie is None:
            out = path.with_suffix(".png")
        if out is not None:
            check_output(out, overwrite=overwrite, inputs=[path])
            _image_format(out)
        if movie is not None:
            check_output(movie, overwrite=overwrite, inputs=[path], what="--movie")
        if out is not None:
            typer.echo(str(render_frame(path, out, frame, dpi=dpi)))
        if movie is not None:
            typer.echo(str(render_movie(path, movie, every=every, fps=fps)))
