"""``sessile import cellprofiler`` and ``sessile import csv``: one experimental or exported
frame to a one-frame sessile file that every other command reads."""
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


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="Import an experimental (or exported) colony as a one-frame sessile file.",
                        no_args_is_help=True)

    @group.command("cellprofiler")
    def cellprofiler(
        file: Path = typer.Argument(..., help="CellProfiler per-object CSV (lengths in pixels)."),
        out: Path = typer.Option(..., "--out", "-o", help="Output file (HDF5, one frame), e.g. colony.h5."),
        frame: Optional[int] = typer.Option(
            None, "--frame", help="ImageNumber to import; default the last (-1, -2, ... count from the end)."),
        diameter_px: Optional[float] = typer.Option(
            None, "--diameter-px", help="Cell diameter d in pixels; default: from the spacing of neighbouring axes."),
        overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing --out file"),
    ) -> None:
        """Import one frame of CellProfiler output, converting pixels to cell diameters."""
        from ..io.cellprofiler import read_cellprofiler_frame

        _check_out(out, file, overwrite)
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

    app.add_typer(group, name="import")
