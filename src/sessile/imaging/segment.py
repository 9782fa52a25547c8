"""Segmenting a micrograph of rod-shaped cells into a label mask.

``classical`` (the default) needs nothing beyond scikit-image and SciPy; every step is a
whole-image pass:

1. **Background correction.** A first Otsu threshold separates the background from the cells
   (cells are dark in phase contrast, bright in fluorescence); a plane ``a + b X + c Y`` is
   fitted to the background pixels by least squares and the image divided by it, which
   removes an illumination gradient. The signal is ``1 - I / plane`` (phase contrast) or
   ``I / plane - 1`` (fluorescence): positive in cells.
2. **Threshold.** The signal, smoothed by a Gaussian of ``smoothing`` px (the camera noise),
   is thresholded with Otsu's method: the foreground. The bright seams of the phase-contrast
   halo between touching cells fall outside it.
3. **Rod-aware seeds.** A rod of diameter d has a core, the points farther than ``core`` x d/2
   from its outline, that is a thinner rod along its axis; cores of cells that touch side by
   side are separated by the seam, and cores of cells end to end by the pinch where their caps
   meet. Seeds are the connected components of that core (the Euclidean distance transform of
   the foreground at least ``core d / 2``) where the signal also exceeds its median over the
   foreground (the dark interior of a cell, not the grey junction of two).
4. **Watershed** of the negated distance transform from those seeds, within the foreground
   (:func:`skimage.segmentation.watershed`); labels under a quarter of a disc of diameter d
   are dropped as debris.

``omnipose`` and ``cellpose`` are called through their Python APIs with their bacterial
phase-contrast (or fluorescence) models when the optional extra is installed
(``pip install 'sessile[segment]'``); they are imported only when asked for.
"""
from __future__ import annotations

import json
import math

import numpy as np
from scipy import ndimage

from ..errors import InputError

__all__ = ["METHODS", "EXTRA_HINT", "segment_image", "segment_classical", "read_image", "ImageStack",
           "check_method"]

#: Segmentation methods of :func:`segment_image`.
METHODS = ("classical", "omnipose", "cellpose")
#: How to install the deep-learning segmenters.
EXTRA_HINT = "pip install 'sessile[segment]'"


class ImageStack:
    """A grayscale image or stack read by :func:`read_image`.

    frames : (T, Y, X) array (T = 1 for one image); metadata : the ``sessile synth``
    parameters stored in the TIFF description, or {}; path : the source.
    """

    def __init__(self, frames: np.ndarray, metadata: dict, path: str):
        self.frames = frames
        self.metadata = metadata
        self.path = path


def _check_grayscale(image: np.ndarray, where: str, samples: int = 1) -> np.ndarray:
    image = np.asarray(image)
    if samples > 1 or (image.ndim >= 3 and image.shape[-1] in (3, 4)):
        raise InputError(f"{where}: an RGB(A) image of shape {image.shape}, not grayscale (give one intensity "
                         "channel)")
    if image.ndim == 2:
        image = image[None]
    if image.ndim != 3:
        raise InputError(f"{where}: expected a grayscale image (Y, X) or a stack (T, Y, X), got shape {image.shape}")
    if image.dtype == np.bool_ or not (np.issubdtype(image.dtype, np.integer) or np.issubdtype(image.dtype, np.floating)):
        raise InputError(f"{where}: a {image.dtype} image, not grayscale intensities")
    if min(image.shape[1:]) < 8:
        raise InputError(f"{where}: an image of {image.shape[2]} x {image.shape[1]} px is too small to segment")
    if np.issubdtype(image.dtype, np.floating) and not np.all(np.isfinite(image)):
        raise InputError(f"{where}: the image holds NaN or infinite values")
    return image


def read_image(path) -> ImageStack:
    """A grayscale TIFF (one page or a (T, Y, X) stack) or PNG; an RGB image raises InputError."""
    import os

    path = os.fspath(path)
    if not os.path.exists(path):
        raise InputError(f"{path}: file not found")
    suffix = os.path.splitext(path)[1].lower()
    metadata: dict = {}
    if suffix in (".tif", ".tiff"):
        import tifffile

        try:
            with tifffile.TiffFile(path) as tif:
                page = tif.pages[0]
                samples = page.samplesperpixel
                description = page.description or ""
                data = tif.series[0].asarray()
        except Exception as exc:  # tifffile reports corrupt files with many exception types
            raise InputError(f"{path}: cannot read the TIFF ({' '.join(str(exc).split())[:160]})") from None
        try:
            parsed = json.loads(description) if description.startswith("{") else {}
            metadata = parsed.get("sessile_synth", {}) if isinstance(parsed, dict) else {}
        except ValueError:
            metadata = {}
        return ImageStack(_check_grayscale(data, path, samples), metadata, path)
    if suffix == ".png":
        import skimage.io

        try:
            data = np.asarray(skimage.io.imread(path))
        except Exception as exc:  # imageio raises its own and PIL's exception types
            raise InputError(f"{path}: cannot read the image ({' '.join(str(exc).split())[:160]})") from None
        if data.ndim == 3:
            raise InputError(f"{path}: an RGB(A) image of shape {data.shape}, not grayscale (give one intensity channel)")
        return ImageStack(_check_grayscale(data, path), metadata, path)
    raise InputError(f"{path}: not an image sessile segments (expected .tif, .tiff or .png)")


def _background_plane(image: np.ndarray, background: np.ndarray) -> np.ndarray:
    """Least-squares plane a + b X + c Y through ``image`` on the ``background`` pixels (a
    regular subsample of at most ~10^5 of them)."""
    rows, cols = image.shape
    step = max(1, int(math.sqrt(image.size / 1e5)))
    sub = background[::step, ::step]
    rr, cc = np.nonzero(sub)
    if rr.size < 3:
        return np.full(image.shape, float(np.median(image)), dtype=np.float32)
    values = image[::step, ::step][rr, cc]
    a = np.column_stack([np.ones(rr.size), cc * step, rr * step]).astype(np.float64)
    coef, *_ = np.linalg.lstsq(a, values, rcond=None)
    plane = (coef[0] + coef[1] * np.arange(cols)[None, :] + coef[2] * np.arange(rows)[:, None]).astype(np.float32)
    floor = max(1e-6, 0.01 * float(np.median(values)))
    return np.maximum(plane, floor)


def segment_classical(image, diameter_px: float, *, modality: str = "phase", smoothing: float = 1.0,
                      core: float = 0.5) -> np.ndarray:
    """(Y, X) int32 label mask of a grayscale (Y, X) micrograph (module docstring).

    Parameters
    ----------
    image : (Y, X) array
        Intensities (any numeric type).
    diameter_px : float
        Cell diameter d [px] (at least 3).
    modality : "phase" (dark cells) or "fluorescence" (bright cells).
    smoothing : float
        Gaussian sigma [px] against the camera noise.
    core : float
        Seeds are the points at least ``core`` x d/2 inside the foreground.
    """
    from skimage.filters import threshold_otsu
    from skimage.segmentation import watershed

    if modality not in ("phase", "fluorescence"):
        raise InputError(f"--modality: expected phase or fluorescence, got {modality!r}")
    d = float(diameter_px)
    if not (math.isfinite(d) and d >= 3.0):
        raise InputError(f"--diameter-px: cells must be at least 3 px wide to segment, got {diameter_px!r}")
    img = np.asarray(image, dtype=np.float32)
    if img.ndim != 2:
        raise InputError(f"image: expected a grayscale (Y, X) image, got shape {img.shape}")
    smooth = ndimage.gaussian_filter(img, smoothing) if smoothing > 0 else img
    if float(smooth.max()) == float(smooth.min()):
        return np.zeros(img.shape, dtype=np.int32)
    first = threshold_otsu(smooth)
    background = smooth > first if modality == "phase" else smooth < first
    plane = _background_plane(smooth, background)
    signal = 1.0 - smooth / plane if modality == "phase" else smooth / plane - 1.0
    level = threshold_otsu(signal)
    foreground = signal > level
    if not foreground.any():
        return np.zeros(img.shape, dtype=np.int32)
    distance = ndimage.distance_transform_edt(foreground).astype(np.float32)
    interior = signal > np.median(signal[foreground])
    seeds, n_seeds = ndimage.label((distance >= core * 0.5 * d) & interior)
    if n_seeds == 0:
        return np.zeros(img.shape, dtype=np.int32)
    labels = watershed(-distance, seeds, mask=foreground)
    area = np.bincount(labels.ravel())
    small = area < 0.25 * math.pi * (0.5 * d) ** 2
    small[0] = False
    if small.any():
        labels[small[labels]] = 0
    keep = np.flatnonzero(np.bincount(labels.ravel()) > 0)
    keep = keep[keep > 0]
    lookup = np.zeros(int(labels.max()) + 1, dtype=np.int32)
    lookup[keep] = np.arange(1, keep.size + 1, dtype=np.int32)
    return lookup[labels]


#: The module each deep-learning method imports, and its name for the user.
_PACKAGES = {"omnipose": ("cellpose_omni", "Omnipose"), "cellpose": ("cellpose", "Cellpose")}


def check_method(method: str) -> str:
    """``method`` normalised, or InputError: an unknown method, or a deep-learning one whose
    package is not installed (one line with the ``pip install`` that adds it). Nothing heavy
    is imported: the package is only looked up."""
    import importlib.util

    name = str(method).strip().lower()
    if name not in METHODS:
        raise InputError(f"--method: expected one of {', '.join(METHODS)}, got {method!r}")
    if name in _PACKAGES:
        module, label = _PACKAGES[name]
        if importlib.util.find_spec(module) is None:
            raise InputError(f"--method {name}: {label} is not installed; {EXTRA_HINT}")
    return name


def _deep(method: str, image: np.ndarray, diameter_px: float, modality: str, gpu: bool) -> np.ndarray:
    """Omnipose or Cellpose through its API (imported here: the optional extra)."""
    if method == "omnipose":
        try:
            from cellpose_omni import models
        except ImportError:
            raise InputError(f"--method omnipose: Omnipose is not installed; {EXTRA_HINT}") from None
        model = models.CellposeModel(gpu=gpu, model_type="bact_phase_omni" if modality == "phase" else "bact_fluor_omni")
        masks, *_ = model.eval(image, channels=[0, 0], omni=True, diameter=None)
    else:
        try:
            from cellpose import models
        except ImportError:
            raise InputError(f"--method cellpose: Cellpose is not installed; {EXTRA_HINT}") from None
        model = models.CellposeModel(gpu=gpu, model_type="bact_phase_cp3" if modality == "phase" else "bact_fluor_cp3")
        masks, *_ = model.eval(image, channels=[0, 0], diameter=float(diameter_px))
    return np.asarray(masks, dtype=np.int32)


def segment_image(image, diameter_px: float, *, method: str = "classical", modality: str = "phase",
                  gpu: bool = False) -> np.ndarray:
    """(Y, X) int32 label mask (0 = background) of one grayscale (Y, X) image by ``method``
    (``classical``, ``omnipose`` or ``cellpose``); ``diameter_px`` is d [px]."""
    method = check_method(method)
    if method == "classical":
        return segment_classical(image, diameter_px, modality=modality)
    return _deep(method, np.asarray(image), diameter_px, modality, gpu)
