"""``sessile export run.h5 --format extxyz|vtp|csv [--frame K] --out PATH``."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from ..io.export import FORMATS, export_trajectory

__all__ = ["register"]


def register(app: typer.Typer) -> None:
    @app.command("export")
    def export(
        path: Path = typer.Argument(..., help="sessile trajectory (.h5)"),
        fmt: str = typer.Option(..., "--format", "-f", help=f"one of {', '.join(FORMATS)}"),
        frame: Optional[int] = typer.Option(None, "--frame", help="only this frame (negative: from the end); default all"),
        out: Optional[Path] = typer.Option(None, "--out", "-o", help="output file (default: input name, format suffix)"),
        overwrite: bool = typer.Option(False, "--overwrite", help="replace existing output files"),
    ) -> None:
        """Export frames for OVITO (extxyz), ParaView (vtp, one file per frame) or as CSV.

        CSV columns: frame, t, n_cells, id, parent_id, x, y, ux, uy, length (3D: z after y, uz after uy);
        n_cells is the frame's cell count, which `sessile import csv` checks.
        """
        for written in export_trajectory(path, fmt, out, frame, overwrite=overwrite):
            typer.echo(str(written))
