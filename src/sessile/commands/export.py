"""``sessile export run.h5 --format extxyz|vtp|csv [--frame K] --out PATH``."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from ..io.export import FORMATS, analysis_domains, export_trajectory

__all__ = ["register"]


def register(app: typer.Typer) -> None:
    @app.command("export")
    def export(
        path: Path = typer.Argument(..., help="sessile trajectory (.h5)"),
        fmt: str = typer.Option(..., "--format", "-f", help=f"one of {', '.join(FORMATS)}"),
        frame: Optional[int] = typer.Option(None, "--frame", help="only this frame (negative: from the end); default all"),
        out: Optional[Path] = typer.Option(None, "--out", "-o", help="output file (default: input name, format suffix)"),
        overwrite: bool = typer.Option(False, "--overwrite", help="replace existing output files"),
        domains: Optional[Path] = typer.Option(
            None, "--domains", help="analysis folder (sessile analyze --out): add its domain ids as a per-cell "
                                    "'domain' property of the analysed frame (-1 elsewhere; extxyz and vtp)"),
        domain_mapping: Optional[str] = typer.Option(None, "--domain-mapping",
                                                     help="mapping of --domains (default: its first)"),
        domain_ct: Optional[float] = typer.Option(None, "--domain-ct",
                                                  help="c_t of --domains (default: its representative c_t)"),
        domain_repeat: int = typer.Option(0, "--domain-repeat", help="repeat of --domains (default: 0)"),
    ) -> None:
        """Export frames for OVITO (extxyz), ParaView (vtp) or as CSV.

        extxyz (OVITO, ASE): species Rod, pos, orientation quaternion, aspherical_shape, theta mod pi,
        velo, omega, id, parent_id [, domain]; units in the header. In OVITO set the Particles visual
        element's shape to Spherocylinder. vtp (ParaView): one line segment per cell along its axis with
        a point 'radius' (Tube filter); binary, zlib-compressed. Several frames give one .vtp per frame
        and a .pvd time series (open the .pvd). CSV columns: frame, t, n_cells, id, parent_id, x, y, ux,
        uy, length (3D: z after y, uz after uy); n_cells is the frame's cell count, which `sessile import
        csv` checks. Lengths in d, times in sqrt(d/g).
        """
        chosen = analysis_domains(domains, domain_mapping, domain_ct, domain_repeat) if domains is not None else None
        for written in export_trajectory(path, fmt, out, frame, overwrite=overwrite, domains=chosen):
            typer.echo(str(written))
