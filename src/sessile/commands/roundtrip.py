"""``sessile roundtrip RUN.h5 --out DIR``: render a colony frame, segment it, import the
segmented and the true masks, and score what segmentation did to the cells, the contact
network and the microdomains (:mod:`sessile.imaging.roundtrip`)."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from .synth import (DIAMETER_UM, FRAME, GRADIENT, MODALITY, NA, OVERSAMPLE, PHOTONS, PIXEL_SIZE, PSF, READ_NOISE,
                    SEED, WAVELENGTH, check_synth_folder, imaging_params)

__all__ = ["register", "ROUNDTRIP_FILES"]

#: What ``sessile roundtrip`` writes into its output folder.
ROUNDTRIP_FILES = ("image.tif", "masks.tif", "synth.json", "segmented.tif", "truth_masks.h5", "recovered.h5",
                   "roundtrip.csv", "roundtrip.png")


def register(app: typer.Typer) -> None:
    @app.command("roundtrip")
    def roundtrip(
        input: Path = typer.Argument(..., help="sessile trajectory (.h5)"),
        out: Path = typer.Option(..., "--out", "-o", help="output folder"),
        frame: Optional[int] = FRAME,
        modality: str = MODALITY, pixel_size: float = PIXEL_SIZE, diameter_um: float = DIAMETER_UM,
        seed: int = SEED, wavelength: float = WAVELENGTH, na: float = NA, oversample: int = OVERSAMPLE,
        psf: str = PSF, photons: float = PHOTONS, read_noise: float = READ_NOISE,
        background_gradient: float = GRADIENT,
        method: str = typer.Option("classical", "--method", help="classical, omnipose or cellpose"),
        mapping: Optional[str] = typer.Option(
            None, "--mapping", help="comma-separated mappings: heaviside, signum, linear, sigmoid (default: linear)"),
        ct: Optional[str] = typer.Option(None, "--ct", help="threshold contact angle(s), as in analyze (default: 0.96)"),
        repeats: Optional[int] = typer.Option(None, "--repeats", help="community-detection repeats (default: 10)"),
        config: Optional[Path] = typer.Option(None, "--config", help="TOML file whose 'analysis' table gives the settings"),
        gpu: bool = typer.Option(False, "--gpu", help="omnipose/cellpose: run the network on the GPU"),
        figure: bool = typer.Option(True, "--figure/--no-figure", help="draw roundtrip.png (default: yes)"),
        overwrite: bool = typer.Option(False, "--overwrite", help="replace the files of an earlier round trip in --out"),
    ) -> None:
        """Render, segment and re-import a colony frame, and score detection, geometry, contacts and domains."""
        from ..analysis.network.mappings import parse_ct
        from ..imaging.roundtrip import run_roundtrip
        from ..imaging.segment import check_method
        from .analyze import parse_mappings, resolve_config

        params = imaging_params(modality=modality, pixel_size=pixel_size, diameter_um=diameter_um,
                                wavelength=wavelength, na=na, oversample=oversample, psf=psf, photons=photons,
                                read_noise=read_noise, background_gradient=background_gradient)
        method = check_method(method)
        cfg = resolve_config(config, mappings=parse_mappings(mapping) if mapping is not None else None,
                             ct=parse_ct(ct) if ct is not None else None, repeats=repeats)
        folder = check_synth_folder(out, ROUNDTRIP_FILES, overwrite)
        rt = run_roundtrip(input, folder, params, frame=frame, seed=seed, method=method, config=cfg, gpu=gpu)
        if figure:
            from ..viz.figures import save_figure
            from ..viz.roundtrip import roundtrip_figure

            mapping_shown = "linear" if any(m == "linear" for m, _ in rt.truth_result.partitions) \
                else next(iter(rt.truth_result.partitions))[0]
            save_figure(roundtrip_figure(rt, mapping_shown), folder / "roundtrip")
        table = rt.table
        ct_shown = rt.truth_result.representative_ct
        for source in dict.fromkeys(table["source"]):
            rows = table[(table["source"] == source) & (table["ct"] == ct_shown)]
            first = rows.iloc[0]
            nmis = ", ".join(f"{r.mapping} {r.domain_nmi:.3f}" for r in rows.itertuples())
            typer.echo(f"{source}: F1 {first.f1:.3f} (precision {first.precision:.3f}, recall {first.recall:.3f}); "
                       f"median errors: centre {first.centre_error_median:.3f} d, angle "
                       f"{first.angle_error_median_deg:.2f} deg, length {first.length_error_median:.3f} d; edges "
                       f"precision {first.edge_precision:.3f}, recall {first.edge_recall:.3f}; domain NMI at c_t "
                       f"{ct_shown:g}: {nmis}")
        typer.echo(f"{folder}: roundtrip.csv{', roundtrip.png' if figure else ''}, image.tif, masks.tif, "
                   "segmented.tif, truth_masks.h5, recovered.h5")
