"""``sessile synth RUN.h5 --out DIR``: a colony frame (or a stack of frames) as a synthetic
micrograph with its ground-truth label mask (:mod:`sessile.imaging.render`)."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

__all__ = ["register", "imaging_params", "check_synth_folder"]

# Options shared with ``sessile roundtrip``.
FRAME = typer.Option(None, "--frame", help="frame to render; negative counts from the end (default: the last)")
MODALITY = typer.Option("phase", "--modality", help="phase (phase contrast, dark cells) or fluorescence; a 3D "
                                                     "colony: phase images the top layer, fluorescence sums layers "
                                                     "d/4 thick over z with defocus blur")
PIXEL_SIZE = typer.Option(0.065, "--pixel-size", help="camera pixel size in the object plane, in um")
DIAMETER_UM = typer.Option(1.0, "--diameter-um", help="cell diameter d in um (E. coli: 1.0)")
SEED = typer.Option(0, "--seed", help="seed of the camera noise (the same seed gives the same image)")
WAVELENGTH = typer.Option(0.65, "--wavelength", help="wavelength lambda in um (emission for fluorescence)")
NA = typer.Option(1.45, "--na", help="numerical aperture of the objective")
OVERSAMPLE = typer.Option(2, "--oversample", help="super-resolution factor of the object and the PSF")
PSF = typer.Option("airy", "--psf", help="fluorescence PSF: airy or gaussian (phase contrast: the phase-ring kernel)")
PHOTONS = typer.Option(1000.0, "--photons", help="expected photons per pixel on the background (phase) or at a "
                                                  "cell's thickest point (fluorescence)")
READ_NOISE = typer.Option(3.0, "--read-noise", help="Gaussian camera read noise, counts rms")
FOCUS = typer.Option(None, "--focus-um", help="3D fluorescence: height of the focal plane above the substrate, "
                                             "in um (default: half a cell diameter)")
GRADIENT = typer.Option(0.0, "--background-gradient", help="illumination varies by this fraction across the image")


def imaging_params(*, modality, pixel_size, diameter_um, wavelength, na, oversample, psf, photons, read_noise,
                   background_gradient):
    """The :class:`~sessile.imaging.render.ImagingParams` of the command-line options."""
    from ..imaging.render import ImagingParams

    return ImagingParams(modality=str(modality).strip().lower(), pixel_size_um=pixel_size, diameter_um=diameter_um,
                         wavelength_um=wavelength, na=na, oversample=oversample, psf=str(psf).strip().lower(),
                         photons=photons, read_noise=read_noise, background_gradient=background_gradient)


def check_synth_folder(out: Path, names, overwrite: bool) -> Path:
    """``out`` as an output folder (created later) where none of ``names`` exists unless ``overwrite``."""
    from ..errors import InputError
    from ..io.safe import check_output_folder

    out = check_output_folder(out)
    if not overwrite:
        existing = [n for n in names if (out / n).exists()]
        if existing:
            raise InputError(f"--out: {out / existing[0]} exists; give --overwrite to replace it")
    return out


def register(app: typer.Typer) -> None:
    @app.command("synth")
    def synth(
        input: Path = typer.Argument(..., help="sessile trajectory (.h5)"),
        out: Path = typer.Option(..., "--out", "-o", help="output folder: image.tif, masks.tif, synth.json"),
        frame: Optional[int] = FRAME,
        frames: Optional[str] = typer.Option(
            None, "--frames", help="a stack of frames a:b[:s] (b excluded, negative counts from the end)"),
        modality: str = MODALITY, pixel_size: float = PIXEL_SIZE, diameter_um: float = DIAMETER_UM,
        seed: int = SEED, wavelength: float = WAVELENGTH, na: float = NA, oversample: int = OVERSAMPLE,
        psf: str = PSF, photons: float = PHOTONS, read_noise: float = READ_NOISE,
        background_gradient: float = GRADIENT, focus_um: Optional[float] = FOCUS,
        overwrite: bool = typer.Option(False, "--overwrite", help="replace image.tif, masks.tif and synth.json in --out"),
    ) -> None:
        """Render a colony frame (or a stack) as a phase-contrast or fluorescence micrograph with its true masks.

        A 3D colony: phase contrast images the top layer; fluorescence is a sum over z layers (d/4 thick) of
        defocus-blurred images (a geometrical defocus disc convolved with the in-focus PSF), focused at
        --focus-um above the substrate. The masks are the top layer in both."""
        from ..imaging.render import SYNTH_FILES, focus_height_um, synthesise

        params = imaging_params(modality=modality, pixel_size=pixel_size, diameter_um=diameter_um,
                                wavelength=wavelength, na=na, oversample=oversample, psf=psf, photons=photons,
                                read_noise=read_noise, background_gradient=background_gradient)
        focus_height_um(params, focus_um)  # a bad --focus-um is refused before the trajectory is read
        folder = check_synth_folder(out, SYNTH_FILES, overwrite)
        record = synthesise(input, folder, params, frame=frame, frames=frames, seed=seed, focus_um=focus_um)
        n = len(record["frames"])
        what = f"frame {record['frames'][0]}" if n == 1 else f"{n} frames ({record['frames'][0]}..{record['frames'][-1]})"
        rows, cols = record["shape"]
        typer.echo(f"{folder}: {what} of {input}, {cols} x {rows} px, {record['modality']}, "
                   f"{'/'.join(map(str, record['n_visible']))} cells in view; cell diameter "
                   f"{record['diameter_px']:.3f} px; image.tif, masks.tif, synth.json")
