"""``sessile import cellprofiler``, ``sessile import csv`` and ``sessile import masks``: experimental
or exported colonies (one frame, or a tracked time-lapse) to a sessile file that every other
command reads."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer



def _check_out(out: Path, source: Path, overwrite: bool) -> None:
    from ..io.safe import check_output

    check_output(out, overwrite=overwrite, inputs=[source])


def _write(out: Path, colony, source: dict, overwrite: bool) -> None:
    from ..io.trajectory import write_colony

    write_colony(out, colony, source=json.dumps(source), overwrite=overwrite)


def _fit_growth(timelapse) -> None:
    """Set ``timelapse.growth_rate`` to alpha fitted to ln N(t) (None with one frame)."""
    from ..analysis.growth import fitted_growth_rate

    t = [c.t for c in timelapse.colonies]
    if len(t) >= 2:
        timelapse.growth_rate = fitted_growth_rate(t, [c.n for c in timelapse.colonies])


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="Import an experimental (or exported) colony, or a time-lapse of one, as a sessile file.",
                        no_args_is_help=True)

    @group.command("cellprofiler")
    def cellprofiler(
        file: Path = typer.Argument(..., help="CellProfiler per-object CSV (lengths in pixels)."),
        out: Path = typer.Option(..., "--out", "-o", help="Output file (HDF5, one frame), e.g. colony.h5."),
        frame: Optional[int] = typer.Option(
            None, "--frame", help="ImageNumber to import; default the last (-1, -2, ... count from the end)."),
        diameter_px: Optional[float] = typer.Option(
            None, "--diameter-px", help="Cell diameter d in pixels; default: from the spacing of neighbouring axes."),
        frames: Optional[str] = typer.Option(
            None, "--frames", help="'all': every ImageNumber, as a time-lapse with the TrackObjects lineage."),
        frame_interval: Optional[float] = typer.Option(
            None, "--frame-interval", help="With --frames all: minutes between ImageNumbers (default: t in frames)."),
        overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing --out file"),
    ) -> None:
        """Import one frame (or, with --frames all, every frame) of CellProfiler output, in cell diameters."""
        from ..io.cellprofiler import read_cellprofiler_frame

        _check_out(out, file, overwrite)
        if frames is not None or frame_interval is not None:
            _cellprofiler_all(file, out, frames, frame, frame_interval, diameter_px, overwrite)
            return
        data = read_cellprofiler_frame(file, frame)
        estimated = diameter_px is None
        d = data.estimate_diameter_px() if estimated else diameter_px
        colony = data.to_colony(d)
        _write(out, colony, {
            "importer": "cellprofiler", "file": str(file), "ImageNumber": data.frame,
            "diameter_px": float(d), "diameter_from": "neighbour axis spacing" if estimated else "--diameter-px",
        }, overwrite)
        how = "estimated from neighbour spacing" if estimated else "given"
        typer.echo(f"{out}: {colony.n} cells from ImageNumber {data.frame} of {file}; "
                   f"cell diameter {float(d):.3f} px ({how})")

    def _cellprofiler_all(file, out, frames, frame, frame_interval, diameter_px, overwrite) -> None:
        from ..errors import InputError
        from ..io.cellprofiler import read_cellprofiler_timelapse
        from ..io.tracking import write_timelapse

        if frames != "all":
            raise InputError(f"--frames: expected 'all', got {frames!r}" if frames is not None
                             else "--frame-interval: needs --frames all")
        if frame is not None:
            raise InputError(f"--frame {frame}: give either --frame or --frames all, not both")
        tl, d, read = read_cellprofiler_timelapse(file, diameter_px=diameter_px, frame_interval=frame_interval)
        _fit_growth(tl)
        estimated = diameter_px is None
        numbers = [f.frame for f in read]
        write_timelapse(out, tl, source={
            "importer": "cellprofiler", "file": str(file), "ImageNumber": numbers, "diameter_px": d,
            "diameter_from": "neighbour axis spacing (last frame)" if estimated else "--diameter-px",
            "frame_interval_min": frame_interval, "time_unit": "min" if frame_interval is not None else "frame",
            "growth_rate": tl.growth_rate,
        }, overwrite=overwrite)
        how = "estimated from neighbour spacing in the last frame" if estimated else "given"
        typer.echo(f"{out}: {len(numbers)} frames (ImageNumber {numbers[0]}..{numbers[-1]}), "
                   f"{'/'.join(str(c.n) for c in tl.colonies[:6])}{'/...' if len(numbers) > 6 else ''} cells, "
                   f"{tl.n_divisions} divisions from TrackObjects; cell diameter {d:.3f} px ({how})")

    @group.command("csv")
    def csv(
        file: Path = typer.Argument(..., help="CSV with x, y, length and angle or ux, uy (in cell diameters)."),
        out: Path = typer.Option(..., "--out", "-o", help="Output file (HDF5, one frame), e.g. colony.h5."),
        frame: Optional[int] = typer.Option(
            None, "--frame", help="Value of the 'frame' column to import; default the last."),
        overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing --out file"),
    ) -> None:
        """Import one frame of a plain CSV colony (e.g. one written by `sessile export --format csv`)."""
        from ..io.experimental import read_csv_colony

        _check_out(out, file, overwrite)
        colony = read_csv_colony(file, frame)
        _write(out, colony, {"importer": "csv", "file": str(file), "frame": frame}, overwrite)
        typer.echo(f"{out}: {colony.n} cells ({colony.dim}D, t = {colony.t:g}) from {file}")

    @group.command("masks")
    def masks(
        paths: list[Path] = typer.Argument(
            ..., help="Label masks: PNG/TIFF images, a multi-page TIFF (T, Y, X), a folder of images "
                      "(natural name order) or a Cellpose/Omnipose _seg.npy; several are frames in the order given."),
        out: Path = typer.Option(..., "--out", "-o", help="Output trajectory (HDF5), e.g. colony.h5."),
        diameter_px: Optional[float] = typer.Option(
            None, "--diameter-px", help="Cell diameter d in pixels; default: from the spacing of neighbouring "
                                        "axes in the last frame (the median mask width in a sparse field)."),
        pixel_size: Optional[float] = typer.Option(
            None, "--pixel-size", help="Pixel size in micrometres (recorded with the file; lengths stay in d)."),
        frame_interval: Optional[float] = typer.Option(
            None, "--frame-interval", help="Minutes between frames; default: times are frame numbers."),
        min_area: Optional[float] = typer.Option(
            None, "--min-area", help="Labels below this many pixels are dropped as fragments; "
                                     "default: a quarter of the median label area."),
        keep_border: bool = typer.Option(
            False, "--keep-border/--drop-border", help="Keep cells touching the image border (default: drop them)."),
        overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing --out file"),
    ) -> None:
        """Import segmentation label masks (one image or a time-lapse) as a sessile trajectory, tracking the cells."""
        from ..io.masks import import_masks, positive_number
        from ..io.safe import check_output
        from ..io.tracking import write_timelapse

        check_output(out, overwrite=overwrite, inputs=paths)
        if pixel_size is not None:
            pixel_size = positive_number("--pixel-size", pixel_size)
        result = import_masks(paths, diameter_px=diameter_px, frame_interval=frame_interval, min_area_px=min_area,
                              keep_border=keep_border)
        d = result.diameter_px
        tl = result.timelapse
        _fit_growth(tl)
        source = {
            "importer": "masks", "files": [str(p) for p in paths], "frames": result.names,
            "diameter_px": d, "diameter_from": result.diameter_from,
            "pixel_size_um": pixel_size, "diameter_um": None if pixel_size is None else d * pixel_size,
            "frame_interval_min": result.frame_interval,
            "time_unit": "min" if result.frame_interval is not None else "frame",
            "y_axis": "up (y = -row / d)", "growth_rate": tl.growth_rate,
            "labels": result.report.line(),
        }
        write_timelapse(out, tl, source=source, overwrite=overwrite)
        unit = "min" if result.frame_interval is not None else "frame"
        rate = "" if tl.growth_rate is None else f"; growth rate {tl.growth_rate:.4g} per {unit} from N(t)"
        cells = "/".join(str(c.n) for c in tl.colonies) if len(tl.colonies) <= 6 else \
            f"{tl.colonies[0].n}..{tl.colonies[-1].n}"
        typer.echo(f"{out}: {result.n_frames} frame(s), {cells} cells, {tl.n_divisions} divisions; "
                   f"cell diameter {d:.3f} px ({result.diameter_from}){rate}")
        typer.echo(result.report.line())

    app.add_typer(group, name="import")
