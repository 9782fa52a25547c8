"""Segmentation label masks (Omnipose, Cellpose, DeLTA, SuperSegger, ...) as rod-shaped cells.

A label mask is an integer image: 0 is background, every other value one cell. This module
reads masks (:func:`iter_mask_frames`), cleans the labels that are not whole cells, and
measures each cell as a rod (:func:`measure_labels`). :mod:`sessile.io.tracking` links the
frames of a time-lapse; ``sessile import masks`` writes the result as a trajectory.

**Image coordinates.** Pixel (row r, column c) has its centre at X = c, Y = r [px]; X points
right, Y down, as in the CellProfiler importer (:mod:`sessile.io.cellprofiler`). The colony is
written with ``x = X / d``, ``y = -Y / d`` (y up, no mirror image) and the same axis rule.

**The rod measurement** (``docs/microscopy.md`` gives its measured bias):

- centre: the centroid of the label's pixels;
- axis: the major axis of the pixels' inertia ellipse. scikit-image's ``orientation`` is the
  angle theta from the *row* axis towards +X, so the axis is ``(sin theta, cos theta)`` in (X, Y);
- length L [px]: the Feret extent along that axis, ``max(s) - min(s) + 1`` with s the pixel
  centres' projections on the axis (the + 1 px is the pixel's own extent);
- width w [px]: the width of the capsule (stadium) with that length L and the label's area A,
  the root of ``A = w L - (1 - pi/4) w^2`` (:func:`capsule_width`). The pixel count is an
  unbiased estimate of the area, so this is more accurate than the distance transform's
  maximum (a maximum over a ragged medial ridge, biased upward) and needs no per-cell pass.

The major axis of the fitted ellipse is not used for the length: an ellipse with a rod's
second moments is longer than the rod (+0.30 d on a 12-px-wide colony).

**Labels that are not whole cells**, each with one rule (counted in :class:`LabelReport`):

- a label in several 8-connected pieces keeps its largest piece (the rest is debris);
- holes (background enclosed by the label) are filled before measuring;
- a label whose area (after the two rules above) is below ``min_area_px`` is dropped as a
  fragment; the default is a quarter of the median label area;
- a label touching the image border is dropped (its length is cut by the border), unless
  ``keep_border``.
"""
from __future__ import annotations

import logging
import os
import pickle
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from ..errors import InputError

__all__ = [
    "IMAGE_SUFFIXES", "FrameCells", "LabelReport", "iter_mask_frames", "measure_labels", "natural_key",
    "orientation_from_moments", "capsule_width", "import_masks", "MaskImport", "positive_number",
    "diameter_from_cells", "DEFAULT_FRAGMENT_FRACTION",
]

logger = logging.getLogger(__name__)

#: File name endings read as label images (a folder's other files are ignored).
IMAGE_SUFFIXES = (".png", ".tif", ".tiff")
#: Default fragment threshold as a fraction of the median label area.
DEFAULT_FRAGMENT_FRACTION = 0.25
#: The widest integer label type accepted (uint32 covers every segmenter's output).
_MAX_LABEL = np.iinfo(np.uint32).max


def natural_key(name: str):
    """Sort key putting ``frame2`` before ``frame10`` (digit runs compare as numbers)."""
    return [(0, int(part), "") if part.isdigit() else (1, 0, part.lower()) for part in re.split(r"(\d+)", name)]


# --------------------------------------------------------------------------- reading
def _check_labels(image: np.ndarray, where: str, rgb: bool = False) -> np.ndarray:
    """The (Y, X) label image, or InputError naming ``where`` and what is wrong with it."""
    image = np.asarray(image)
    if rgb or (image.ndim == 3 and image.shape[-1] in (3, 4)):
        raise InputError(f"{where}: an RGB(A) image of shape {image.shape}, not a label mask "
                         "(expected one integer label per pixel, 0 = background)")
    if image.ndim != 2:
        raise InputError(f"{where}: expected a 2D label image (Y, X), got shape {image.shape}")
    if image.dtype == np.bool_ or not np.issubdtype(image.dtype, np.integer):
        raise InputError(f"{where}: a {image.dtype} image, not integer labels (expected uint8, uint16 or "
                         "uint32 with 0 = background)")
    if image.size and np.issubdtype(image.dtype, np.signedinteger):
        lo = int(image.min())
        if lo < 0:
            raise InputError(f"{where}: label {lo} is negative (labels are >= 0, 0 = background)")
    if image.size and int(image.max()) > _MAX_LABEL:
        raise InputError(f"{where}: label {int(image.max())} exceeds {_MAX_LABEL} (uint32)")
    if image.size == 0 or not image.any():
        raise InputError(f"{where}: empty mask (every pixel is 0, no cell)")
    return image


def _read_tiff(path: str):
    """Yield (name, (Y, X) labels) for each page of a TIFF: one image, or a (T, Y, X) stack."""
    import tifffile

    try:
        with tifffile.TiffFile(path) as tif:
            series = tif.series[0]
            axes, shape = series.axes, series.shape
            if "S" in axes or tif.pages[0].samplesperpixel > 1:
                raise InputError(f"{path}: an RGB (multi-sample) TIFF of shape {tuple(shape)}, axes {axes}, not a "
                                 "label mask (a stack of 3 or 4 frames must be saved as separate pages, e.g. "
                                 "tifffile.imwrite(..., photometric='minisblack'))")
            if len(shape) < 2:
                raise InputError(f"{path}: expected (Y, X) or (T, Y, X) labels, got shape {tuple(shape)}")
            count = int(np.prod(shape[:-2], dtype=np.int64))
            if count == 1:
                yield path, np.asarray(series.asarray()).reshape(shape[-2:])
                return
            # every axis before (Y, X) counts as time; a stack is read page by page, so a
            # long time-lapse is never held in memory whole
            for k in range(count):
                yield f"{path}[{k}]", np.asarray(tif.asarray(series=0, key=k)).reshape(shape[-2:])
    except InputError:
        raise
    except Exception as exc:  # tifffile reports corrupt and truncated files with many exception types
        raise InputError(f"{path}: cannot read the TIFF ({_short(exc)})") from None


def _read_png(path: str) -> np.ndarray:
    import skimage.io

    try:
        return np.asarray(skimage.io.imread(path))
    except Exception as exc:  # imageio raises its own and PIL's exception types
        raise InputError(f"{path}: cannot read the image ({_short(exc)})") from None


class _ArrayUnpickler(pickle.Unpickler):
    """Unpickles NumPy arrays and plain Python values only, so a ``_seg.npy`` cannot run code:
    any other class or function named in the pickle is refused."""

    _ALLOWED = {
        ("numpy.core.multiarray", "_reconstruct"), ("numpy._core.multiarray", "_reconstruct"),
        ("numpy.core.multiarray", "scalar"), ("numpy._core.multiarray", "scalar"),
        ("numpy", "ndarray"), ("numpy", "dtype"), ("numpy.core.numeric", "_frombuffer"),
        ("numpy._core.numeric", "_frombuffer"), ("builtins", "complex"), ("builtins", "slice"),
        ("builtins", "set"), ("builtins", "frozenset"), ("builtins", "bytearray"),
    }

    def find_class(self, module, name):
        if (module, name) in self._ALLOWED:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"it names {module}.{name}, which is not an array or a plain value")


def _read_seg_npy(path: str) -> np.ndarray:
    """The ``masks`` array of a Cellpose/Omnipose ``_seg.npy``: a pickled dict stored as a 0-d
    object array, unpickled with :class:`_ArrayUnpickler` (arrays and plain values only)."""
    try:
        with open(path, "rb") as fh:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
            else:
                shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
            data = _ArrayUnpickler(fh).load() if dtype.hasobject else None
    except (OSError, ValueError, EOFError, pickle.UnpicklingError, AttributeError, TypeError,
            ImportError, IndexError, KeyError, MemoryError) as exc:
        raise InputError(f"{path}: not a Cellpose/Omnipose _seg.npy file ({_short(exc)})") from None
    if data is None:
        raise InputError(f"{path}: holds a plain {dtype} array of shape {shape}, not a Cellpose/Omnipose "
                         "_seg.npy dict with a 'masks' array")
    if isinstance(data, np.ndarray) and data.dtype == object and data.shape == ():
        data = data.item()
    if not isinstance(data, dict):
        raise InputError(f"{path}: holds a {type(data).__name__}, not a Cellpose/Omnipose _seg.npy dict with a "
                         "'masks' array")
    if "masks" not in data:
        raise InputError(f"{path}: the _seg.npy dict has no 'masks' entry (keys: {', '.join(map(str, data)) or 'none'})")
    masks = data["masks"]
    if not isinstance(masks, np.ndarray) or masks.dtype == np.bool_ or not np.issubdtype(masks.dtype, np.integer):
        what = f"a {masks.dtype} array" if isinstance(masks, np.ndarray) else f"a {type(masks).__name__}"
        raise InputError(f"{path}: 'masks' is {what}, expected an integer label array")
    return masks


def _frames_of_file(path: str):
    suffix = Path(path).suffix.lower()
    if suffix in (".tif", ".tiff"):
        yield from _read_tiff(path)
    elif suffix == ".npy":
        yield path, _read_seg_npy(path)
    elif suffix == ".png":
        yield path, _read_png(path)
    else:
        raise InputError(f"{path}: not a label image (expected .png, .tif, .tiff, a Cellpose/Omnipose _seg.npy "
                         "or a folder of mask images)")


def iter_mask_frames(paths):
    """Yield ``(name, labels)`` for every frame of ``paths`` (files or folders), in time order.

    Each path is a label image (PNG or TIFF, uint8/16/32, 0 = background), a multi-page TIFF
    (T, Y, X) (a time-lapse), a folder of such images (frames in natural name order:
    ``2.png`` before ``10.png``) or a Cellpose/Omnipose ``_seg.npy`` (only ``masks`` is read).
    Paths are taken in the order given. ``labels`` is a (Y, X) integer array; every frame
    must have the first one's shape. Anything else raises InputError naming the file and
    what is wrong with it. Frames are read one at a time, so a long time-lapse is never
    held in memory whole.
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    paths = [os.fspath(p) for p in paths]
    if not paths:
        raise InputError("PATH: give at least one mask file or folder")
    first = None
    for p in paths:
        if os.path.isdir(p):
            files = sorted((e.name for e in os.scandir(p) if e.is_file() and e.name.lower().endswith(IMAGE_SUFFIXES)),
                           key=natural_key)
            if not files:
                raise InputError(f"{p}: folder holds no mask images ({', '.join(IMAGE_SUFFIXES)})")
            sources = [os.path.join(p, f) for f in files]
        elif os.path.exists(p):
            sources = [p]
        else:
            raise InputError(f"{p}: file not found")
        for source in sources:
            for name, image in _frames_of_file(source):
                image = _check_labels(image, name)
                if first is None:
                    first = (name, image.shape)
                elif image.shape != first[1]:
                    raise InputError(f"{name}: frame of shape {image.shape} differs from the first frame's "
                                     f"{first[1]} ({first[0]}); every frame must have the same shape")
                yield name, image


# --------------------------------------------------------------------------- measuring
@dataclass
class LabelReport:
    """How many labels each rule of the module docstring touched (summed over frames)."""

    pieces: int = 0
    holes: int = 0
    fragments: int = 0
    border: int = 0
    border_kept: int = 0
    min_area_px: float = 0.0

    def add(self, other: "LabelReport") -> None:
        for name in ("pieces", "holes", "fragments", "border", "border_kept"):
            setattr(self, name, getattr(self, name) + getattr(other, name))
        self.min_area_px = max(self.min_area_px, other.min_area_px)

    def line(self) -> str:
        """One line for the user, e.g. ``labels: 2 in several pieces (largest kept), ...``."""
        border = (f"{self.border_kept} touching the border (kept)" if self.border_kept
                  else f"{self.border} touching the border (dropped)")
        return (f"labels: {self.fragments} fragments below {self.min_area_px:.3g} px dropped, {border}, "
                f"{self.pieces} in several pieces (largest piece kept), {self.holes} with holes (filled)")


@dataclass
class FrameCells:
    """The cells of one label frame, measured as rods, in pixels and image coordinates.

    Attributes
    ----------
    label : (N,) int64
        Label value of each cell in the frame.
    centre_px : (N, 2) float64
        Centroid (X, Y) [px].
    axis_px : (N, 2) float64
        Unit major-axis vector (X, Y), ``(sin theta, cos theta)``.
    length_px : (N,) float64
        Feret extent along the axis [px] (end to end).
    width_px : (N,) float64
        Width of the capsule with that length and the cell's area [px].
    area_px : (N,) int64
        Pixel count after the clean-up rules.
    cell_image : (Y, X) int32
        Cell index (0..N-1) of every pixel; -1 for background and dropped labels. This is
        what :mod:`sessile.io.tracking` overlaps consecutive frames with.
    report : LabelReport
        What the label rules did in this frame.
    """

    label: np.ndarray
    centre_px: np.ndarray
    axis_px: np.ndarray
    length_px: np.ndarray
    width_px: np.ndarray
    area_px: np.ndarray
    cell_image: np.ndarray
    report: LabelReport

    @property
    def n(self) -> int:
        """Number of cells N."""
        return int(self.label.shape[0])

    @property
    def half_length_px(self) -> np.ndarray:
        """(N,) half-length of each cell's axis segment, (L - w)/2 [px] (the cylinder part)."""
        return 0.5 * np.maximum(self.length_px - self.width_px, 0.0)


def orientation_from_moments(mu_rr, mu_cc, mu_rc):
    """scikit-image's ``regionprops`` orientation from central second moments.

    ``mu_rr``, ``mu_cc``, ``mu_rc`` are sums over a region's pixels of (r - r0)^2,
    (c - c0)^2 and (r - r0)(c - c0) (arrays of any shape). Returns theta [rad] in
    [-pi/2, pi/2], the angle from the row axis towards +column, exactly as
    ``skimage.measure.regionprops(...).orientation`` computes it from the inertia tensor
    ``[[mu_cc, -mu_rc], [-mu_rc, mu_rr]] / area`` (the area cancels).
    """
    a = np.asarray(mu_cc, dtype=np.float64)
    b = -np.asarray(mu_rc, dtype=np.float64)
    c = np.asarray(mu_rr, dtype=np.float64)
    round_ = (a - c) == 0
    theta = 0.5 * np.arctan2(-2.0 * b, c - a)
    return np.where(round_, np.where(b < 0, np.pi / 4.0, -np.pi / 4.0), theta)


def capsule_width(length, area):
    """Width w of the capsule (stadium) with end-to-end length ``length`` and area ``area``.

    Solves ``area = w * length - (1 - pi/4) * w**2`` for the root with w <= length (same
    length unit as the inputs, area in that unit squared; arrays broadcast). A shape
    fatter than any capsule of that length (``area > (pi/4) length^2``) gets w = length.
    """
    length = np.asarray(length, dtype=np.float64)
    area = np.asarray(area, dtype=np.float64)
    k = 1.0 - np.pi / 4.0
    disc = np.maximum(length * length - 4.0 * k * area, 0.0)
    return np.minimum((length - np.sqrt(disc)) / (2.0 * k), length)


def _compact(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Y, X) intp label image with values 0..L, and the (L+1,) original value of each."""
    top = int(labels.max())
    if top <= max(1 << 22, 2 * labels.size):
        return labels.astype(np.intp, copy=False), np.arange(top + 1, dtype=np.int64)
    # sparse label values (e.g. uint32 hashes): renumber by rank so lookup tables stay small
    values, inverse = np.unique(labels, return_inverse=True)
    if values[0] != 0:
        values = np.concatenate([[0], values])
        inverse = inverse + 1
    return inverse.reshape(labels.shape).astype(np.intp), values.astype(np.int64)


def _segment_reduce(ufunc, values, keys, n):
    """``ufunc.reduceat`` of ``values`` grouped by integer ``keys`` in [0, n); NaN for empty groups."""
    order = np.argsort(keys.astype(np.uint16) if n <= 1 << 16 else keys, kind="stable")
    k = keys[order]
    starts = np.flatnonzero(np.concatenate([[True], k[1:] != k[:-1]]))
    out = np.full(n, np.nan)
    if k.size:
        out[k[starts]] = ufunc.reduceat(values[order], starts)
    return out


def _fill_holes(lab: np.ndarray) -> tuple[np.ndarray, int]:
    """Fill background regions enclosed by a single label; returns the image and how many
    labels had a hole. Background is 4-connected (the dual of the labels' 8-connectivity);
    a pocket between several touching cells is not a hole and stays background."""
    back, n_back = ndimage.label(lab == 0)
    if n_back == 0:
        return lab, 0
    edge = np.concatenate([back[0], back[-1], back[:, 0], back[:, -1]])
    inside = np.ones(n_back + 1, dtype=bool)
    inside[0] = False
    inside[edge] = False
    if not inside.any():
        return lab, 0
    # every (pocket, neighbouring label) pair over the four pixel neighbours
    pairs = []
    for a, b in ((back[1:], lab[:-1]), (back[:-1], lab[1:]), (back[:, 1:], lab[:, :-1]), (back[:, :-1], lab[:, 1:])):
        m = inside[a] & (b > 0)
        pairs.append(np.stack([a[m], b[m]], axis=1))
    pairs = np.unique(np.concatenate(pairs), axis=0)
    pocket, counts = np.unique(pairs[:, 0], return_counts=True)
    single = pocket[counts == 1]
    if single.size == 0:
        return lab, 0
    owner = np.zeros(n_back + 1, dtype=lab.dtype)
    first = np.searchsorted(pairs[:, 0], single)
    owner[single] = pairs[first, 1]
    lab = np.where(owner[back] > 0, owner[back], lab)
    return lab, int(np.unique(owner[single]).size)


def measure_labels(labels: np.ndarray, *, min_area_px: float | None = None, keep_border: bool = False,
                   where: str = "mask") -> FrameCells:
    """Clean and measure the cells of one (Y, X) label image (see the module docstring).

    Parameters
    ----------
    labels : (Y, X) integer ndarray
        0 = background; every other value one cell.
    min_area_px : float, optional
        Labels smaller than this many pixels are dropped as fragments. Default: a quarter
        (:data:`DEFAULT_FRAGMENT_FRACTION`) of the median label area.
    keep_border : bool
        Keep labels that touch the image border (default: drop them).
    where : str
        Name of the frame, for messages.

    Every step is a whole-image NumPy/SciPy pass (no loop over cells), so a 2048 x 2048
    frame of 3,000 cells takes well under a second.
    """
    from skimage.measure import label as connected

    labels = np.asarray(labels)
    height, width = labels.shape
    lab, values = _compact(labels)
    n_lab = values.size
    report = LabelReport()
    # pieces: 8-connected regions of equal value; each label keeps its largest one
    comp = connected(lab, connectivity=2, background=0)
    n_comp = int(comp.max())
    owner = np.zeros(n_comp + 1, dtype=np.intp)
    owner[comp.ravel()] = lab.ravel()
    pieces = np.bincount(owner[1:], minlength=n_lab)
    if np.any(pieces > 1):
        size = np.bincount(comp.ravel(), minlength=n_comp + 1).astype(np.int64)
        size[0] = -1
        order = np.lexsort((size, owner))  # by owner, then size: the last of each owner is its largest
        last = np.flatnonzero(np.concatenate([owner[order][1:] != owner[order][:-1], [True]]))
        keep_comp = np.zeros(n_comp + 1, dtype=bool)
        keep_comp[order[last]] = True
        keep_comp[0] = False
        lab = np.where(keep_comp[comp], lab, 0)
        report.pieces = int(np.count_nonzero(pieces > 1))
    del comp
    lab, report.holes = _fill_holes(lab)
    area = np.bincount(lab.ravel(), minlength=n_lab)
    area[0] = 0
    present = area > 0
    if min_area_px is None:
        min_area_px = DEFAULT_FRAGMENT_FRACTION * float(np.median(area[present]))
    elif not (np.isfinite(min_area_px) and min_area_px >= 0):
        raise InputError(f"min_area_px: must be a number of pixels >= 0, got {min_area_px!r}")
    report.min_area_px = float(min_area_px)
    fragment = present & (area < min_area_px)
    touching = np.zeros(n_lab, dtype=bool)
    touching[np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]])] = True
    touching[0] = False
    report.fragments = int(fragment.sum())
    if keep_border:
        report.border_kept = int((touching & present & ~fragment).sum())
        kept = present & ~fragment
    else:
        report.border = int((touching & present & ~fragment).sum())
        kept = present & ~fragment & ~touching
    n = int(kept.sum())
    if n == 0:
        raise InputError(f"{where}: no cell left after the label rules ({report.line()})")
    index = np.full(n_lab, -1, dtype=np.int64)
    index[kept] = np.arange(n)
    # moments from the pixels of kept cells (flat indices: row = i // X, column = i % X)
    cell_img = index[lab]
    flat = np.flatnonzero(cell_img >= 0)
    cell = cell_img.ravel()[flat]
    rows = (flat // width).astype(np.float64)
    cols = (flat % width).astype(np.float64)
    count = np.bincount(cell, minlength=n).astype(np.float64)
    cy = np.bincount(cell, weights=rows, minlength=n) / count
    cx = np.bincount(cell, weights=cols, minlength=n) / count
    dr = rows - cy[cell]
    dc = cols - cx[cell]
    mu_rr = np.bincount(cell, weights=dr * dr, minlength=n)
    mu_cc = np.bincount(cell, weights=dc * dc, minlength=n)
    mu_rc = np.bincount(cell, weights=dr * dc, minlength=n)
    theta = orientation_from_moments(mu_rr, mu_cc, mu_rc)
    ax, ay = np.sin(theta), np.cos(theta)
    # the Feret extent along the axis is reached on the boundary, so only boundary pixels are sorted
    pad = np.pad(cell_img, 1, constant_values=-1)
    centre_img = pad[1:-1, 1:-1]
    edge = ((pad[:-2, 1:-1] != centre_img) | (pad[2:, 1:-1] != centre_img)
            | (pad[1:-1, :-2] != centre_img) | (pad[1:-1, 2:] != centre_img)).ravel()[flat]
    s = dc[edge] * ax[cell[edge]] + dr[edge] * ay[cell[edge]]
    s_max = _segment_reduce(np.maximum, s, cell[edge], n)
    s_min = _segment_reduce(np.minimum, s, cell[edge], n)
    length = s_max - s_min + 1.0
    return FrameCells(
        label=values[kept], centre_px=np.column_stack([cx, cy]), axis_px=np.column_stack([ax, ay]),
        length_px=length, width_px=capsule_width(length, count), area_px=count.astype(np.int64),
        cell_image=cell_img.astype(np.int32), report=report,
    )


def _short(exc, limit: int = 160) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


# --------------------------------------------------------------------------- time-lapse import
#: Above this ratio of the neighbour-axis spacing to the median mask width the cells are taken
#: not to touch (a sparse field), and d falls back to the median width.
SPARSE_SPACING_RATIO = 1.5


@dataclass
class MaskImport:
    """A label-mask time-lapse, measured, tracked and in cell diameters.

    Attributes
    ----------
    timelapse : sessile.io.tracking.Timelapse
        Colonies, lineage and division rows, growth rate.
    names : list of str
        The frames' sources.
    diameter_px : float
        Cell diameter d [px].
    diameter_from : str
        How d was found: ``"--diameter-px"``, ``"neighbour axis spacing"`` or ``"median mask width"``.
    report : LabelReport
        What the label rules did, summed over frames.
    frame_interval : float or None
        Time between frames [min]; None: the time unit is one frame.
    """

    timelapse: object
    names: list
    diameter_px: float
    diameter_from: str
    report: LabelReport
    frame_interval: float | None

    @property
    def n_frames(self) -> int:
        return len(self.names)


def diameter_from_cells(cells: FrameCells) -> tuple[float, str]:
    """Cell diameter d [px] of a frame and how it was found.

    The spacing of neighbouring axes (:func:`sessile.io.cellprofiler.estimate_diameter_px`)
    is used as the CellProfiler importer uses it: touching cells have their axes d apart
    however much the segmenter shrank the masks (a 1-px seam takes ~0.5 px off every mask
    width, not off the spacing). In a sparse field, where that spacing exceeds
    :data:`SPARSE_SPACING_RATIO` median mask widths, the cells do not touch and the
    median mask width is used instead.
    """
    from .cellprofiler import nearest_axis_distances

    width = float(np.median(cells.width_px))
    if cells.n < 2:
        return width, "median mask width"
    spacing = float(np.median(nearest_axis_distances(cells.centre_px, cells.axis_px, cells.half_length_px)))
    if spacing > SPARSE_SPACING_RATIO * width:
        logger.info("neighbour axes are %.3g px apart, %.3g mask widths: cells do not touch; d = median width",
                    spacing, spacing / width)
        return width, "median mask width"
    return spacing, "neighbour axis spacing"


def _to_colony(cells: FrameCells, d: float, ids, parents, birth, t: float, step: int, where: str):
    from ..checks import check_magnitudes, check_spread
    from ..colony import Colony

    x = np.column_stack([cells.centre_px[:, 0], -cells.centre_px[:, 1]]) / d
    length = (2.0 * cells.half_length_px + d) / d
    check_magnitudes(x, length, where, hint=f" with the cell diameter {d:.3g} px; give --diameter-px in pixels")
    check_spread(x, length, where)
    u = np.column_stack([cells.axis_px[:, 0], -cells.axis_px[:, 1]])
    return Colony(x=x, u=u, length=length, id=ids, parent=parents, birth_time=birth, t=t, step=step, diameter=1.0)


def import_masks(paths, *, diameter_px: float | None = None, frame_interval: float | None = None,
                 min_area_px: float | None = None, keep_border: bool = False) -> MaskImport:
    """Read, clean, measure and track label masks (see :func:`iter_mask_frames` for the inputs).

    Parameters
    ----------
    diameter_px : float, optional
        Cell diameter d [px]; default from the last frame (:func:`diameter_from_cells`),
        which in a growing colony holds the most, and most tightly packed, cells.
    frame_interval : float, optional
        Time between frames [min]: frame k is at t = k * frame_interval. Default: t = k
        (the time unit is one frame).
    min_area_px, keep_border
        The label rules of :func:`measure_labels`.

    Cells are linked frame to frame with :func:`sessile.io.tracking.link_frames`; ids,
    parents and divisions follow the simulation's convention. Nothing is written, and the
    growth rate is left to the caller (``timelapse.growth_rate``, see
    :class:`sessile.io.tracking.Timelapse`).
    """
    from .tracking import LineageBuilder, Timelapse, link_frames, overlap_matrix

    if diameter_px is not None:
        diameter_px = positive_number("diameter_px", diameter_px)
    if frame_interval is not None:
        frame_interval = positive_number("frame_interval", frame_interval)
    if min_area_px is not None and not (np.isfinite(min_area_px) and min_area_px >= 0):
        raise InputError(f"min_area_px: must be a number of pixels >= 0, got {min_area_px!r}")
    step = 1.0 if frame_interval is None else frame_interval
    builder = LineageBuilder()
    report = LabelReport()
    names, measured, lineage, divisions = [], [], [], []
    previous = None
    for k, (name, labels) in enumerate(iter_mask_frames(paths)):
        cells = measure_labels(labels, min_area_px=min_area_px, keep_border=keep_border, where=name)
        report.add(cells.report)
        if previous is None:
            builder.first(cells.n)
        else:
            overlap = overlap_matrix(previous.cell_image, cells.cell_image, previous.n, cells.n)
            builder.add(link_frames(overlap, previous.area_px, cells.area_px), k * step)
        lineage.append(builder.lineage_rows)
        divisions.append(builder.division_rows)
        measured.append((cells, builder.ids, builder.parents, builder.birth))
        names.append(name)
        previous = cells
        # only the last frame's pixels are needed (for the next overlap): drop the others
        if k:
            measured[-2][0].cell_image = None
    if diameter_px is None:
        d, how = diameter_from_cells(previous)
    else:
        d, how = diameter_px, "--diameter-px"
    previous.cell_image = None
    colonies = [_to_colony(c, d, ids, par, birth, k * step, k, names[k])
                for k, (c, ids, par, birth) in enumerate(measured)]
    timelapse = Timelapse(colonies=colonies, lineage=lineage, divisions=divisions)
    return MaskImport(timelapse=timelapse, names=names, diameter_px=float(d), diameter_from=how, report=report,
                      frame_interval=frame_interval)


def positive_number(name: str, value) -> float:
    """``value`` as a finite float > 0, or InputError naming ``name`` and the value."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a positive number, got {value!r}") from None
    if not (np.isfinite(v) and v > 0):
        raise InputError(f"{name}: must be a positive number, got {value!r}")
    return v
