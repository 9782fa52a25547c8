"""``sessile segment IMAGE --out masks.tif``: a micrograph (or a stack) to label masks
(:mod:`sessile.imaging.segment`) that ``sessile import masks`` reads."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

__all__ = ["register"]


def register(app: typer.Typer) -> None:
    @app.command("segment")
    def segment(
        image: Path = typer.Argument(..., help="grayscale TIFF (one image or a (T, Y, X) stack) or PNG"),
        out: Path = typer.Option(..., "--out", "-o", help="output label mask (TIFF), e.g. masks.tif"),
        method: str = typer.Option("classical", "--method",
                                   help="classical (scikit-image), omnipose or cellpose (pip install 'sessile[segment]')"),
        diameter_px: Optional[float] = typer.Option(
            None, "--diameter-px", help="cell diameter d in pixels (default: from a sessile synth image, else "
                                        "1 um at 0.065 um/px = 15.4 px)"),
        modality: Optional[str] = typer.Option(
            None, "--modality", help="phase (dark cells) or fluorescence (bright cells); default: from a sessile "
                                     "synth image, else phase"),
        gpu: bool = typer.Option(False, "--gpu", help="omnipose/cellpose: run the network on the GPU"),
        overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing --out file"),
    ) -> None:
        """Segment a phase-contrast or fluorescence micrograph of rod-shaped cells into a label mask."""
        import numpy as np

        from ..errors import InputError
        from ..imaging.render import write_tiff
        from ..imaging.segment import check_method, read_image, segment_image
        from ..io.masks import positive_number
        from ..io.safe import check_output

        method = check_method(method)
        check_output(out, overwrite=overwrite, inputs=[image])
        if Path(out).suffix.lower() not in (".tif", ".tiff"):
            raise InputError(f"--out: {out}: masks are written as TIFF; give a .tif name")
        stack = read_image(image)
        meta = stack.metadata
        d = positive_number("--diameter-px", diameter_px if diameter_px is not None
                            else meta.get("diameter_px", 1.0 / 0.065))
        if d < 3.0:
            raise InputError(f"--diameter-px: cells must be at least 3 px wide to segment, got {d:g}")
        mode = (modality if modality is not None else meta.get("modality", "phase")).strip().lower()
        if mode not in ("phase", "fluorescence"):
            raise InputError(f"--modality: expected phase or fluorescence, got {mode!r}")
        masks = [segment_image(f, d, method=method, modality=mode, gpu=gpu) for f in stack.frames]
        top = max(int(m.max()) for m in masks)
        data = np.stack(masks) if len(masks) > 1 else masks[0]
        write_tiff(out, data.astype(np.uint16 if top < 65535 else np.uint32))
        counts = "/".join(str(int(np.unique(m).size - (1 if (m == 0).any() else 0))) for m in masks[:6])
        typer.echo(f"{out}: {len(masks)} frame(s), {counts}{'/...' if len(masks) > 6 else ''} cells "
                   f"({method}, {mode}, d = {d:.3g} px)")
