"""Synthetic microscopy: a colony rendered as a phase-contrast or fluorescence micrograph.

The optics follow the published physics of SyMBac (Hardo et al. 2022, *Nat. Methods*); no
code of SyMBac (GPL-2.0) is used. For one colony frame:

1. **Object, at super-resolution.** Every cell is a capsule of diameter d; at each pixel of a
   grid ``oversample`` times finer than the camera's, the capsule's thickness along the
   optical axis is ``t = 2 sqrt(r^2 - s^2)`` [um] (r = d/2, s the distance from the pixel to the
   cell's axis segment). Phase contrast images the optical path difference as a phase
   ``phi = 2 pi dn t / lambda`` [rad]; fluorescence images the fluorophore density, taken
   proportional to t (uniformly labelled cytoplasm).
2. **Point-spread function, by FFT** (:func:`scipy.signal.fftconvolve`):

   - fluorescence: the Airy pattern ``I(r) = [2 J1(v) / v]^2``, ``v = 2 pi NA r / lambda``
     (first zero at r = 0.61 lambda / NA), or its Gaussian approximation, sigma = 0.21 lambda / NA;
   - phase contrast: the amplitude PSF of the objective pupil (a disc of radius NA / lambda in
     the back focal plane: the "amplitude Airy" ``2 pi rho^2 J1(2 pi rho r) / (2 pi rho r)``)
     minus the term of the phase ring that sits on the image of the condenser annulus (an
     annulus of radii ``(ring_radius - ring_width, ring_radius) x NA / lambda``). Light
     diffracted into the ring is shifted like the direct light and gives no contrast, which
     is what produces the bright halo round each cell. In the weak-phase approximation
     (``exp(i phi) - 1 ~ i phi``) the intensity relative to the background is
     ``(1 - (phi * h) / tau)^2``, tau the ring's amplitude transmission; cells are dark.

   Every kernel is normalised to sum 1 (its response to a uniform object).
3. **Camera.** The super-resolved image is averaged over blocks of ``oversample^2`` pixels
   (each camera pixel integrates its area), multiplied by an optional linear background
   gradient, and turned into counts: ``gain * Poisson(photons * I) + Normal(0, read_noise)
   + offset``, rounded and clipped to uint16. A given seed gives the same image.

**Ground truth.** The label mask is rasterised at the camera's pixel centres: a pixel
belongs to the cell whose surface is highest there (in 2D, whose axis is nearest), with
label = cell index + 1 in the colony's arrays.

**Image coordinates** are those of :mod:`sessile.io.masks`: pixel (row r, column c) is
centred at X = c, Y = r [px]; a cell at (x, y) [d] is at ``X = (x - x0) d_px``,
``Y = (y0 - y) d_px``, with ``(x0, y0)`` the image's top-left corner in colony coordinates
(:attr:`Frame.origin`), so ``sessile import masks`` recovers ``x - x0`` and ``y - y0``.

**3D colonies.** The label mask is the top layer: a cell's projection on the image plane
is the capsule of its projected axis, and a pixel belongs to the cell whose upper surface
(the height of its axis under the pixel plus the half-chord, taken as a horizontal cell's:
exact for cells lying flat) is highest there, so cells hidden under others are not in the
mask. Phase contrast images that top layer's thickness. Fluorescence images every cell, as a
sum over z with defocus (:func:`defocus_layers`): the cells are sorted into layers
``LAYER_THICKNESS_D`` (d/4) thick, centred on the focal plane (``focus_um`` above the
substrate z = 0; default d/2, the mid-plane of the first layer of cells) and on its
multiples of d/4 above and below; each cell is a thin sheet at its layer's height (its own
depth and tilt are not resolved). Each layer's density is rendered as a 2D colony's and
blurred by the defocused PSF of its distance dz from the focal plane: in geometrical optics
a point dz out of focus spreads into a uniform disc of radius ``R = |dz| tan(asin(NA / n))``
(n = 1.515, index-matched oil immersion: no spherical aberration; Born & Wolf, *Principles
of Optics*, sec. 8.8, the geometrical limit of the defocused pupil), and the defocused PSF
is that disc convolved with the in-focus PSF (:func:`defocus_psf`; it sums to 1 and its
second moment is ``sigma0^2 + R^2 / 4`` per axis). The disc is applied in the frequency
domain by its transfer function ``2 J1(2 pi f R) / (2 pi f R)`` (tabulated, interpolated
to 3e-6). Layers whose disc has a radius over 2 camera pixels are rasterised and transformed at the camera's resolution (their
detail beyond its Nyquist frequency is blurred away); the in-focus layer at the
super-resolution of a 2D image, so a 3D colony lying in the focal plane renders exactly as
the 2D colony.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import InputError
from .raster import rasterise_capsules

__all__ = [
    "ImagingParams", "Frame", "MODALITIES", "PSF_SHAPES", "MIN_DIAMETER_PX",
    "airy_intensity", "airy_psf", "gaussian_psf", "phase_contrast_psf", "psf_kernel",
    "rasterise_capsules", "camera_noise", "render_frame", "image_geometry", "defocus_radius_um",
    "defocus_psf", "defocus_layers", "focus_height_um",
]

#: Imaging modes of :func:`render_frame`.
MODALITIES = ("phase", "fluorescence")
#: PSF shapes for fluorescence (phase contrast always uses the phase-ring kernel).
PSF_SHAPES = ("airy", "gaussian")
#: Narrowest cell the renderer and the segmenter accept [px].
MIN_DIAMETER_PX = 3.0
#: First zero of J1: the Airy pattern's first dark ring lies at v = this, r = 0.61 lambda / NA.
J1_FIRST_ZERO = 3.8317059702075125
#: Gaussian approximation of the Airy disc: sigma = this x lambda / NA (Zhang et al. 2007).
GAUSSIAN_SIGMA_FACTOR = 0.21
#: Thickness of the z layers of a 3D fluorescence image [d].
LAYER_THICKNESS_D = 0.25
#: Refractive index of the immersion oil and (index-matched) specimen of the defocus model.
IMMERSION_INDEX = 1.515
#: Layers whose defocus disc is wider than this radius [camera px] are rendered at the camera's resolution.
COARSE_BLUR_PX = 2.0


def _positive(option: str, value, *, integer: bool = False, allow_zero: bool = False) -> float:
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    v = float(value) if ok else math.nan
    if not ok or not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero) or (integer and v != int(v)):
        what = "a positive integer" if integer else ("a number >= 0" if allow_zero else "a positive number")
        raise InputError(f"{option}: expected {what}, got {value!r}")
    return int(v) if integer else v


@dataclass(frozen=True)
class ImagingParams:
    """Optics and camera of :func:`render_frame`; the defaults are a 100x/1.45 phase-contrast
    objective on E. coli. Field names map to ``sessile synth`` options (``--pixel-size``, ...).

    modality : "phase" or "fluorescence".
    wavelength_um : lambda [um] (illumination, or emission for fluorescence).
    na : numerical aperture of the objective.
    pixel_size_um : camera pixel size in the object plane [um].
    diameter_um : cell diameter d [um]; d_px = diameter_um / pixel_size_um.
    oversample : super-resolution factor of the object and the convolution (integer >= 1).
    psf : fluorescence PSF shape, "airy" or "gaussian".
    psf_radius_um : the kernel is cut at this radius [um].
    ring_radius, ring_width : the phase ring's outer radius and width, as fractions of the
        objective pupil radius NA / lambda.
    ring_transmission : tau, the ring's amplitude transmission of the direct light.
    index_difference : refractive index of the cytoplasm minus that of the medium.
    photons : expected photons per pixel on the background (phase) or at a cell's thickest
        point (fluorescence).
    fluorescence_background : fluorescence background, relative to a cell's thickest point.
    gain : counts per photon; read_noise : Gaussian read noise [counts rms]; offset : camera
        offset [counts].
    background_gradient : the illumination varies linearly by this fraction across the
        image (along the diagonal); 0 = flat.

    The focal plane of a 3D fluorescence image is an argument of :func:`render_frame`
    (``focus_um``), not an optics field.
    """

    modality: str = "phase"
    wavelength_um: float = 0.65
    na: float = 1.45
    pixel_size_um: float = 0.065
    diameter_um: float = 1.0
    oversample: int = 2
    psf: str = "airy"
    psf_radius_um: float = 2.0
    ring_radius: float = 0.6
    ring_width: float = 0.15
    ring_transmission: float = 1.0
    index_difference: float = 0.05
    photons: float = 1000.0
    fluorescence_background: float = 0.1
    gain: float = 1.0
    read_noise: float = 3.0
    offset: float = 100.0
    background_gradient: float = 0.0

    def __post_init__(self):
        if self.modality not in MODALITIES:
            raise InputError(f"--modality: expected one of {', '.join(MODALITIES)}, got {self.modality!r}")
        if self.psf not in PSF_SHAPES:
            raise InputError(f"--psf: expected one of {', '.join(PSF_SHAPES)}, got {self.psf!r}")
        for option, name in (("--wavelength", "wavelength_um"), ("--na", "na"), ("--pixel-size", "pixel_size_um"),
                             ("--diameter-um", "diameter_um"), ("--psf-radius", "psf_radius_um"),
                             ("--ring-radius", "ring_radius"), ("--ring-width", "ring_width"),
                             ("--ring-transmission", "ring_transmission"), ("--index-difference", "index_difference"),
                             ("--photons", "photons"), ("--gain", "gain")):
            object.__setattr__(self, name, _positive(option, getattr(self, name)))
        for option, name in (("--read-noise", "read_noise"), ("--offset", "offset"),
                             ("--background-gradient", "background_gradient"),
                             ("--fluorescence-background", "fluorescence_background")):
            object.__setattr__(self, name, _positive(option, getattr(self, name), allow_zero=True))
        object.__setattr__(self, "oversample", _positive("--oversample", self.oversample, integer=True))
        if self.oversample > 8:
            raise InputError(f"--oversample: at most 8, got {self.oversample}")
        if self.na > 1.7:
            raise InputError(f"--na: {self.na} exceeds any immersion medium (at most 1.7)")
        if self.ring_width > self.ring_radius or self.ring_radius > 1.0:
            raise InputError(f"--ring-width: the ring ({self.ring_radius - self.ring_width:g} to "
                             f"{self.ring_radius:g} of the pupil) must lie inside the pupil (0 to 1)")
        if self.background_gradient >= 1.0:
            raise InputError(f"--background-gradient: must be below 1 (a fraction of the illumination), "
                             f"got {self.background_gradient}")
        if self.diameter_px < MIN_DIAMETER_PX:
            raise InputError(f"--pixel-size: {self.pixel_size_um:g} um makes cells of {self.diameter_um:g} um "
                             f"{self.diameter_px:.3g} px wide; at least {MIN_DIAMETER_PX:g} px are needed")

    @property
    def diameter_px(self) -> float:
        """Cell diameter d in camera pixels."""
        return self.diameter_um / self.pixel_size_um

    def as_dict(self) -> dict:
        return {**asdict(self), "diameter_px": self.diameter_px}


# --------------------------------------------------------------------------- PSFs
def airy_intensity(r_um, wavelength_um: float, na: float) -> np.ndarray:
    """Airy pattern ``[2 J1(v) / v]^2``, ``v = 2 pi NA r / lambda`` (1 at r = 0); r [um], any shape."""
    from scipy.special import j1

    v = 2.0 * np.pi * na * np.asarray(r_um, dtype=np.float64) / wavelength_um
    safe = np.where(v == 0, 1.0, v)
    return np.where(v == 0, 1.0, (2.0 * j1(safe) / safe) ** 2)


def _disc_transform(r_um, rho: float) -> np.ndarray:
    """2D Fourier transform of a disc of radius ``rho`` [1/um] at radius r [um]:
    ``rho J1(2 pi rho r) / r`` [1/um^2] (pi rho^2 at r = 0, integral over the plane 1)."""
    from scipy.special import j1

    x = 2.0 * np.pi * rho * r_um
    safe = np.where(x == 0, 1.0, x)
    return 2.0 * np.pi * rho * rho * np.where(x == 0, 0.5, j1(safe) / safe)


def _radius_grid(pixel_um: float, radius_um: float) -> np.ndarray:
    k = max(1, int(math.ceil(radius_um / pixel_um)))
    c = np.arange(-k, k + 1, dtype=np.float64) * pixel_um
    return np.hypot(c[None, :], c[:, None])


def airy_psf(pixel_um: float, wavelength_um: float, na: float, radius_um: float = 2.0) -> np.ndarray:
    """(2K+1, 2K+1) Airy intensity kernel on pixels of ``pixel_um`` [um], cut at ``radius_um``
    (K = ceil(radius / pixel)), normalised to sum 1."""
    k = airy_intensity(_radius_grid(pixel_um, radius_um), wavelength_um, na)
    return k / k.sum()


def gaussian_psf(pixel_um: float, wavelength_um: float, na: float, radius_um: float = 2.0) -> np.ndarray:
    """(2K+1, 2K+1) Gaussian kernel, sigma = 0.21 lambda / NA [um], normalised to sum 1."""
    sigma = GAUSSIAN_SIGMA_FACTOR * wavelength_um / na
    r = _radius_grid(pixel_um, radius_um)
    k = np.exp(-0.5 * (r / sigma) ** 2)
    return k / k.sum()


def phase_contrast_psf(pixel_um: float, wavelength_um: float, na: float, radius_um: float = 2.0, *,
                       ring_radius: float = 0.6, ring_width: float = 0.15) -> np.ndarray:
    """(2K+1, 2K+1) phase-contrast kernel h: pupil amplitude PSF minus the phase-ring term
    (module docstring), normalised to sum 1. ``ring_radius``, ``ring_width``: fractions of the
    pupil radius NA / lambda."""
    r = _radius_grid(pixel_um, radius_um)
    pupil = na / wavelength_um
    outer, inner = ring_radius * pupil, (ring_radius - ring_width) * pupil
    ring = _disc_transform(r, outer) - _disc_transform(r, inner)
    k = _disc_transform(r, pupil) - ring
    return k / k.sum()


def psf_kernel(params: ImagingParams, pixel_um: float | None = None) -> np.ndarray:
    """The kernel :func:`render_frame` convolves with, on pixels of ``pixel_um`` [um] (default
    the super-resolution grid, pixel_size / oversample)."""
    p = params.pixel_size_um / params.oversample if pixel_um is None else pixel_um
    if params.modality == "phase":
        return phase_contrast_psf(p, params.wavelength_um, params.na, params.psf_radius_um,
                                  ring_radius=params.ring_radius, ring_width=params.ring_width)
    shape = airy_psf if params.psf == "airy" else gaussian_psf
    return shape(p, params.wavelength_um, params.na, params.psf_radius_um)


def defocus_radius_um(dz_um, na: float, index: float = IMMERSION_INDEX) -> np.ndarray:
    """Radius of the geometrical defocus disc, ``|dz| tan(asin(NA / n))`` [um], for a point
    ``dz_um`` [um] (any shape) from the focal plane, in a medium of refractive index n."""
    if not na < index:
        raise InputError(f"--na: {na:g} is not below the immersion index {index:g}, which the defocus "
                         "model of a 3D fluorescence image needs")
    return np.abs(np.asarray(dz_um, dtype=np.float64)) * math.tan(math.asin(na / index))


def _disc_kernel(pixel_um: float, radius_um: float, sub: int = 8) -> np.ndarray:
    """(2D+1, 2D+1) uniform disc of radius ``radius_um`` [um] on pixels of ``pixel_um``: the
    fraction of each pixel inside it (``sub`` x ``sub`` samples a pixel), normalised to sum 1;
    (1, 1) [[1]] for a disc under half a pixel."""
    k = int(math.ceil(radius_um / pixel_um + 0.5))
    if radius_um < 0.5 * pixel_um:
        return np.ones((1, 1))
    c = (np.arange(-k * sub, (k + 1) * sub) + 0.5) / sub - 0.5  # sample offsets [px]
    inside = (np.hypot(c[None, :], c[:, None]) * pixel_um <= radius_um).astype(np.float64)
    w = 2 * k + 1
    disc = inside.reshape(w, sub, w, sub).sum(axis=(1, 3))
    return disc / disc.sum()


def defocus_psf(pixel_um: float, wavelength_um: float, na: float, dz_um: float, radius_um: float = 2.0,
                shape: str = "airy") -> np.ndarray:
    """Defocused fluorescence PSF on pixels of ``pixel_um`` [um]: the in-focus kernel (``shape``
    "airy" or "gaussian", cut at ``radius_um``) convolved with the geometrical defocus disc of
    radius :func:`defocus_radius_um` ``(dz_um)``; (2K+1, 2K+1), K = the in-focus kernel's radius
    plus the disc's [px], normalised to sum 1. At dz = 0 it is the in-focus kernel."""
    from scipy.signal import fftconvolve

    focused = (airy_psf if shape == "airy" else gaussian_psf)(pixel_um, wavelength_um, na, radius_um)
    disc = _disc_kernel(pixel_um, float(defocus_radius_um(dz_um, na)))
    if disc.shape == (1, 1):
        return focused
    k = np.clip(fftconvolve(focused, disc, mode="full"), 0.0, None)
    return k / k.sum()


def _disc_transfer(f_um: np.ndarray, radius_um: float) -> np.ndarray:
    """Transfer function of the uniform disc of radius ``radius_um`` [um] at spatial frequency
    ``f_um`` [1/um] (any shape): ``2 J1(2 pi f R) / (2 pi f R)``, 1 at f = 0."""
    from scipy.special import j1

    x = 2.0 * np.pi * np.asarray(f_um, dtype=np.float64) * radius_um
    safe = np.where(x == 0, 1.0, x)
    return np.where(x == 0, 1.0, 2.0 * j1(safe) / safe)


# --------------------------------------------------------------------------- camera
def camera_noise(expected, params: ImagingParams, rng) -> np.ndarray:
    """Counts of a camera for the relative intensity ``expected`` (any shape, >= 0):
    ``gain * Poisson(photons * expected) + Normal(0, read_noise) + offset``, rounded and
    clipped to [0, 65535], as uint16. Mean ``gain photons expected + offset``, variance
    ``gain^2 photons expected + read_noise^2`` (before rounding)."""
    lam = params.photons * np.clip(np.asarray(expected, dtype=np.float64), 0.0, None)
    counts = params.gain * rng.poisson(lam).astype(np.float64)
    if params.read_noise:
        counts += rng.normal(0.0, params.read_noise, size=counts.shape)
    counts += params.offset
    return np.clip(np.rint(counts), 0, np.iinfo(np.uint16).max).astype(np.uint16)


def block_mean(a: np.ndarray, s: int) -> np.ndarray:
    """(Y, X) means of the s x s blocks of a (s Y, s X) array (a camera pixel integrating the
    super-resolved pixels over its area)."""
    if s == 1:
        return np.asarray(a, dtype=np.float32)
    h, w = a.shape[0] // s, a.shape[1] // s
    return a[:h * s, :w * s].reshape(h, s, w, s).mean(axis=(1, 3), dtype=np.float32)


def _kernel_spectrum(kernel: np.ndarray, rows: np.ndarray, cols: np.ndarray, size: tuple) -> np.ndarray:
    """DFT of the centred ``kernel`` (2R+1, 2R+1) at integer frequencies ``rows`` x ``cols`` of a
    grid of ``size``: sum_m,n k[m, n] exp(-2 pi i (f_r (m - R) / S_r + f_c (n - R) / S_c)),
    separably (two small matrix products instead of a transform of the whole grid)."""
    r = kernel.shape[0] // 2
    m = np.arange(kernel.shape[0]) - r
    er = np.exp(-2j * np.pi * np.outer(rows, m) / size[0])
    ec = np.exp(-2j * np.pi * np.outer(cols, m) / size[1])
    return (er @ kernel.astype(np.complex128) @ ec.T).astype(np.complex64)


def _block_factor(freq: np.ndarray, s: int, size: int) -> np.ndarray:
    """Transfer of the s-pixel block mean that starts at each sample: (1/s) sum_j exp(2 pi i f j / S)."""
    j = np.arange(s)
    return np.exp(2j * np.pi * np.outer(freq, j) / size).mean(axis=1).astype(np.complex64)


def convolve_downsample(obj: np.ndarray, kernel: np.ndarray, s: int) -> np.ndarray:
    """``block_mean(fftconvolve(obj, kernel, mode="same"), s)`` without the full-size inverse.

    ``obj`` (s Y, s X) float, ``kernel`` (2R+1, 2R+1) on the same grid. The object is padded
    by the kernel radius (no wrap-around) and transformed once (scipy.fft, all CPUs); the
    spectrum is multiplied by the kernel's and the block mean's transfer functions and only
    the band of the camera grid (|f| below its Nyquist frequency) is transformed back, at
    the camera's size. This is exact for a kernel band-limited below the camera's Nyquist
    frequency, as every PSF here is (the Airy pattern's cut-off is 2 NA / lambda, 4.5 /um at
    the defaults, against 7.7 /um for 0.065 um pixels); with s = 1 it is an ordinary FFT
    convolution. Returns (Y, X) float32.
    """
    obj = np.asarray(obj, dtype=np.float32)
    ny, nx = obj.shape[0] // s, obj.shape[1] // s
    pad = -(-(kernel.shape[0] // 2) // s)
    grid = _fft_grid(ny, nx, pad)
    low = _low_band(obj, s, grid, pad)
    low *= _transfer(kernel, s, grid)
    return _back(low, grid, pad, ny, nx)


def _fft_grid(ny: int, nx: int, pad: int) -> tuple[int, int]:
    """Even fast FFT sizes of a (ny, nx) camera image padded by ``pad`` px on every side."""
    import scipy.fft

    m_r = scipy.fft.next_fast_len(ny + 2 * pad, real=True)
    m_c = scipy.fft.next_fast_len(nx + 2 * pad, real=True)
    return m_r + m_r % 2, m_c + m_c % 2


def _band(m: int) -> np.ndarray:
    """Integer frequencies of the camera band of an m-point grid, in FFT order."""
    return np.concatenate([np.arange(m // 2), np.arange(-(m // 2), 0)])


def _low_band(obj: np.ndarray, s: int, grid: tuple, pad: int) -> np.ndarray:
    """The camera band (m_r, m_c / 2 + 1) of the spectrum of the (s Y, s X) object ``obj`` placed
    ``s pad`` super-resolved pixels from the corner of a (s m_r, s m_c) grid, complex64."""
    import scipy.fft

    m_r, m_c = grid
    ny, nx = obj.shape[0] // s, obj.shape[1] // s
    size = (s * m_r, s * m_c)
    padded = np.zeros(size, dtype=np.float32)
    padded[s * pad:s * pad + s * ny, s * pad:s * pad + s * nx] = obj[:s * ny, :s * nx]
    with scipy.fft.set_workers(-1):
        spectrum = scipy.fft.rfft2(padded)
    del padded
    if s == 1:
        return spectrum
    return spectrum[np.mod(_band(m_r), size[0])][:, :m_c // 2 + 1]


def _transfer(kernel: np.ndarray, s: int, grid: tuple) -> np.ndarray:
    """(m_r, m_c / 2 + 1) complex64 factor of a :func:`_low_band` spectrum on the super-resolved
    grid of factor s: the transfer functions of ``kernel`` and of the s x s block mean, over s^2
    (the forward transform has s^2 times the inverse's points), so that the inverse real
    transform at (m_r, m_c) of their product is the convolved, pixel-averaged image."""
    m_r, m_c = grid
    size = (s * m_r, s * m_c)
    rows, cols = _band(m_r), np.arange(m_c // 2 + 1)
    t = _kernel_spectrum(kernel, rows, cols, size)
    t *= _block_factor(rows, s, size[0])[:, None]
    t *= _block_factor(cols, s, size[1])[None, :]
    t /= np.float32(s * s)
    return t


def _back(low: np.ndarray, grid: tuple, pad: int, ny: int, nx: int) -> np.ndarray:
    """(ny, nx) float32 image of a camera-band spectrum of :func:`_low_band` (the padding cut off)."""
    import scipy.fft

    with scipy.fft.set_workers(-1):
        out = scipy.fft.irfft2(low, s=grid)
    return np.ascontiguousarray(out[pad:pad + ny, pad:pad + nx], dtype=np.float32)


# --------------------------------------------------------------------------- frames
@dataclass
class Frame:
    """One rendered frame.

    image : (Y, X) uint16 camera counts; labels : (Y, X) uint16 or uint32 ground truth
    (cell index + 1, 0 = background); origin : (x0, y0) [d], the colony coordinates of pixel
    (0, 0)'s centre; visible : (N,) bool, the cells that own at least one pixel of the mask.
    """

    image: np.ndarray | None
    labels: np.ndarray
    origin: tuple
    visible: np.ndarray


#: Empty space round the colony [d]: room for the halo, and no cell touches the border.
MARGIN_D = 3.0
#: Largest camera image [px]: at oversample 2 its super-resolved grids take ~9 GB.
MAX_PIXELS = 12000 * 12000


def image_geometry(colonies, diameter_px: float, margin: float = MARGIN_D) -> tuple[tuple, tuple]:
    """((x0, y0) [d], (rows, columns)) of an image holding every colony of ``colonies`` with
    ``margin`` [d] round their capsules (the same frame for a whole stack)."""
    lo = np.array([np.inf, np.inf])
    hi = -lo
    for c in colonies:
        if c.n == 0:
            continue
        p0, p1 = c.endpoints()
        ends = np.concatenate([p0[:, :2], p1[:, :2]])
        lo = np.minimum(lo, ends.min(axis=0) - 0.5 * c.diameter)
        hi = np.maximum(hi, ends.max(axis=0) + 0.5 * c.diameter)
    if not np.all(np.isfinite(lo)):
        raise InputError("colony: no cells to image")
    x0, y0 = float(lo[0] - margin), float(hi[1] + margin)
    shape = (int(math.ceil((hi[1] + margin - (lo[1] - margin)) * diameter_px)) + 1,
             int(math.ceil((hi[0] + margin - (lo[0] - margin)) * diameter_px)) + 1)
    if shape[0] * shape[1] > MAX_PIXELS:
        raise InputError(f"colony: the image would be {shape[1]} x {shape[0]} px, over {MAX_PIXELS:.3g} px; "
                         "use a larger --pixel-size")
    return (x0, y0), shape


def _projected(colony, origin, d_px: float):
    """Image-plane geometry of each cell: centre (X, Y) [px], unit axis (X, Y), projected
    half-length [px], centre height [px] and dz/ds (3D)."""
    x0, y0 = origin
    centre = np.column_stack([(colony.x[:, 0] - x0) * d_px, (y0 - colony.x[:, 1]) * d_px])
    u = colony.u
    planar = np.hypot(u[:, 0], u[:, 1])
    flat = planar > 1e-9
    axis = np.where(flat[:, None], np.column_stack([u[:, 0], -u[:, 1]]) / np.where(flat, planar, 1.0)[:, None],
                    np.array([1.0, 0.0]))
    cyl = np.maximum(colony.length - colony.diameter, 0.0)
    half = 0.5 * cyl * planar * d_px
    if colony.dim == 3:
        z = colony.x[:, 2] * d_px
        slope = np.where(flat, u[:, 2] / np.where(flat, planar, 1.0), 0.0)
        # the axis direction in the image is (u_x, -u_y): its z rises by u_z per unit of u
        return centre, axis, half, z, slope
    return centre, axis, half, None, None


def focus_height_um(params: ImagingParams, focus_um=None) -> float:
    """Height of the focal plane above the substrate z = 0 [um]: ``focus_um`` (>= 0), or by
    default half a cell diameter, the mid-plane of the first layer of cells."""
    return 0.5 * params.diameter_um if focus_um is None else _positive("--focus-um", focus_um, allow_zero=True)


def defocus_layers(colony, params: ImagingParams, origin, shape, *, focus_um=None, separate: bool = False):
    """Fluorescence of a 3D colony as a sum over z layers with defocus (module docstring).

    Parameters
    ----------
    colony : Colony
        3D (x, u, length in d; z = height above the substrate [d]).
    params : ImagingParams
        Optics; ``psf`` shapes the in-focus kernel.
    origin, shape
        (x0, y0) [d] and (rows, columns) of the image (:func:`image_geometry`).
    focus_um : float, optional
        Height of the focal plane above the substrate [um] (:func:`focus_height_um`).
    separate : bool
        True: each layer's image instead of their sum.

    Returns
    -------
    (Y, X) float32: the defocus-blurred, pixel-averaged chord through the cells [um] (the
    fluorophore density of :func:`render_frame`, summed over the layers); or, with
    ``separate``, a list of (dz [um], cells (M,) int indices, (Y, X) float32 image), one per
    occupied layer from the lowest up.
    """
    d_px = params.diameter_px
    pixel = params.pixel_size_um
    centre, axis, half, _, _ = _projected(colony, origin, d_px)
    radius = 0.5 * colony.diameter * d_px
    # each cell lies in the layer nearest its centre; layer 0 is centred on the focal plane
    focus_d = focus_height_um(params, focus_um) / params.diameter_um
    layer = np.rint((colony.x[:, 2] - focus_d) / LAYER_THICKNESS_D).astype(np.int64)
    occupied = np.unique(layer)
    dz_um = occupied * LAYER_THICKNESS_D * params.diameter_um
    blur_um = defocus_radius_um(dz_um, params.na)
    ny, nx = int(shape[0]), int(shape[1])
    # light spread beyond the image must not wrap round: pad by the widest kernel
    s = params.oversample
    kernel = psf_kernel(params)
    pad = -(-(kernel.shape[0] // 2) // s) + int(math.ceil(float(blur_um.max()) / pixel))
    grid = _fft_grid(ny, nx, pad)
    fine = _transfer(kernel, s, grid)
    coarse = fine if s == 1 else _transfer(psf_kernel(params, pixel_um=pixel), 1, grid)
    f_um = np.hypot((_band(grid[0]) / (grid[0] * pixel))[:, None],
                    (np.arange(grid[1] // 2 + 1) / (grid[1] * pixel))[None, :]).astype(np.float32)
    # the disc's transfer depends on f R only: tabulate it once, every 0.01 in 2 pi f R, and
    # interpolate linearly (error below 0.01^2 / 32 = 3e-6, |d2/dx2 2 J1(x) / x| <= 1/4)
    step = 0.01
    x_table = np.arange(int(math.ceil(2.0 * np.pi * float(f_um.max()) * float(blur_um.max()) / step)) + 2) * step
    g_table = _disc_transfer(x_table / (2.0 * np.pi), 1.0).astype(np.float32)
    g_slope = np.append(np.diff(g_table), np.float32(0.0))
    total, layers = None, []
    for k, dz, blur in zip(occupied, dz_um, blur_um):
        cells = np.flatnonzero(layer == k)
        scale = s if blur <= COARSE_BLUR_PX * pixel else 1
        thick, _ = rasterise_capsules(centre[cells], axis[cells], half[cells], radius, shape, scale=scale)
        thick *= np.float32(pixel)  # chord [px] -> [um]
        low = _low_band(thick, scale, grid, pad)
        del thick
        low *= fine if scale == s else coarse
        if blur > 0:
            u = f_um * np.float32(2.0 * np.pi * blur / step)
            i = u.astype(np.int32)
            u -= i
            u *= g_slope[i]
            u += g_table[i]
            low *= u
        if separate:
            layers.append((float(dz), cells, _back(low, grid, pad, ny, nx)))
        elif total is None:
            total = low
        else:
            total += low
    return layers if separate else _back(total, grid, pad, ny, nx)


def render_frame(colony, params: ImagingParams | None = None, *, seed: int = 0, origin=None, shape=None,
                 with_image: bool = True, focus_um=None) -> Frame:
    """Render one colony (lengths in d) as a micrograph with its ground-truth labels.

    Parameters
    ----------
    colony : Colony
        2D, or 3D: phase contrast images the top layer, fluorescence the sum over z with
        defocus (module docstring).
    params : ImagingParams
        Optics and camera (default: 100x phase contrast).
    seed : int
        Seed of the camera noise (numpy's default_rng): the same seed, the same image.
    origin, shape : optional
        (x0, y0) [d] and (rows, columns) of the image; default :func:`image_geometry`.
    with_image : bool
        False: the labels only (no optics, no noise).
    focus_um : float, optional
        3D fluorescence: height of the focal plane above the substrate [um] (default d/2).

    Returns
    -------
    Frame
    """
    params = ImagingParams() if params is None else params
    focus = focus_height_um(params, focus_um)
    if colony.n == 0:
        raise InputError("colony: no cells to image")
    colony.validate_finite()
    d_px = params.diameter_px
    if origin is None or shape is None:
        origin, shape = image_geometry([colony], d_px)
    centre, axis, half, z, slope = _projected(colony, origin, d_px)
    radius = 0.5 * colony.diameter * d_px
    _, labels = rasterise_capsules(centre, axis, half, radius, shape, scale=1, z_px=z, slope=slope)
    n = colony.n
    visible = np.zeros(n, dtype=bool)
    present = np.unique(labels)
    visible[present[present > 0].astype(np.int64) - 1] = True
    labels = labels.astype(np.uint16 if n < np.iinfo(np.uint16).max else np.uint32)
    if not with_image:
        return Frame(image=None, labels=labels, origin=tuple(origin), visible=visible)
    s = params.oversample
    if params.modality == "fluorescence" and colony.dim == 3:
        blurred = defocus_layers(colony, params, origin, shape, focus_um=focus)
        rel = params.fluorescence_background + blurred / np.float32(params.diameter_um)
    else:
        thick, _ = rasterise_capsules(centre, axis, half, radius, shape, scale=s, z_px=z, slope=slope)
        thick *= np.float32(params.pixel_size_um)  # chord [px] -> [um]
        kernel = psf_kernel(params)
        if params.modality == "phase":
            phase = thick * np.float32(2.0 * np.pi * params.index_difference / params.wavelength_um)
            blurred = convolve_downsample(phase, kernel, s)
            rel = (1.0 - blurred / np.float32(params.ring_transmission)) ** 2
        else:
            blurred = convolve_downsample(thick, kernel, s)
            rel = params.fluorescence_background + blurred / np.float32(params.diameter_um)
    if params.background_gradient:
        rows, cols = shape
        ramp = (np.arange(rows)[:, None] / max(rows - 1, 1) + np.arange(cols)[None, :] / max(cols - 1, 1)) / 2.0
        rel = rel * (1.0 + params.background_gradient * (ramp - 0.5)).astype(np.float32)
    rng = np.random.default_rng(seed)
    image = camera_noise(rel, params, rng)
    return Frame(image=image, labels=labels, origin=tuple(origin), visible=visible)


# --------------------------------------------------------------------------- files
#: What ``sessile synth`` writes into its output folder.
SYNTH_FILES = ("image.tif", "masks.tif", "synth.json")


def frame_list(n_frames: int, frame: int | None = None, frames: str | None = None) -> list[int]:
    """Trajectory frame indices of ``--frame K`` (default the last) or ``--frames a:b[:s]``
    (Python slice rules: b excluded, negative values count from the end)."""
    n = int(n_frames)
    have = f"the file has {n} frame{'s' if n != 1 else ''}" + (f": 0..{n - 1}" if n else "")
    if frame is not None and frames is not None:
        raise InputError(f"--frames {frames}: give either --frame or --frames, not both")
    if frames is None:
        k = -1 if frame is None else int(frame)
        if not -n <= k < n:
            raise InputError(f"--frame: frame {k} does not exist ({have})")
        return [k % n]
    parts = str(frames).strip().split(":")
    if len(parts) not in (2, 3):
        raise InputError(f"--frames: expected a:b or a:b:s, got {frames!r}")
    try:
        a, b, *s = (int(p) if p.strip() else None for p in parts)
    except ValueError:
        raise InputError(f"--frames: expected integers in a:b[:s], got {frames!r}") from None
    step = s[0] if s and s[0] is not None else 1
    if step <= 0:
        raise InputError(f"--frames: the step must be a positive integer, got {step} in {frames!r}")
    idx = list(range(*slice(a, b, step).indices(n)))
    if not idx:
        raise InputError(f"--frames: {frames!r} selects no frame ({have})")
    return idx


def write_tiff(path, data: np.ndarray, description: dict | None = None) -> None:
    """Write a (Y, X) image or a (T, Y, X) stack as a grayscale TIFF (one page per frame),
    atomically, with ``description`` as JSON in the ImageDescription tag."""
    import json

    import tifffile

    from ..io.safe import atomic_path

    with atomic_path(path, keep_suffix=True) as tmp:
        tifffile.imwrite(tmp, data, photometric="minisblack", metadata=None,
                         description=json.dumps(description) if description is not None else None)


def synthesise(path, out_dir, params: ImagingParams | None = None, *, frame: int | None = None,
               frames: str | None = None, seed: int = 0, focus_um=None) -> dict:
    """Render frames of the trajectory ``path`` into ``out_dir``: ``image.tif`` (uint16),
    ``masks.tif`` (ground-truth labels, cell index + 1) and ``synth.json`` (every parameter,
    ``diameter_px``, the seed, the frames and the image's origin [d]); a stack of several
    frames when ``frames`` selects several. Frame k of a stack is seeded with (seed, k).
    ``focus_um``: the focal plane of a 3D fluorescence image [um] above the substrate
    (default d/2; recorded as ``focus_um``). Returns the synth.json record."""
    import json
    from pathlib import Path

    from .. import __version__
    from ..io.safe import atomic_path
    from ..io.trajectory import Trajectory

    params = ImagingParams() if params is None else params
    seed = _seed(seed)
    focus = focus_height_um(params, focus_um)
    with Trajectory(path) as traj:
        idx = frame_list(traj.n_frames, frame, frames)
        colonies = [traj.frame(k) for k in idx]
    origin, shape = image_geometry(colonies, params.diameter_px)
    rendered = [render_frame(c, params, seed=seed if len(idx) == 1 else [seed, k], origin=origin, shape=shape,
                             focus_um=focus) for k, c in enumerate(colonies)]
    record = {
        "sessile_version": __version__, "source": str(path), "frames": idx,
        "t": [c.t for c in colonies], "n_cells": [c.n for c in colonies],
        "n_visible": [int(f.visible.sum()) for f in rendered], "dim": colonies[0].dim,
        "seed": seed, **params.as_dict(), "focus_um": focus,
        "origin_d": list(origin), "shape": list(shape),
        "labels": "cell index + 1 in the frame's arrays, 0 = background",
        "coordinates": "pixel (row r, column c) centred at x = x0 + c / diameter_px, y = y0 - r / diameter_px [d]",
    }
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stack = len(idx) > 1
    image = np.stack([f.image for f in rendered]) if stack else rendered[0].image
    labels = np.stack([f.labels for f in rendered]) if stack else rendered[0].labels
    if labels.dtype != np.uint32 and any(f.labels.dtype == np.uint32 for f in rendered):
        labels = labels.astype(np.uint32)
    tag = {"sessile_synth": {k: record[k] for k in ("modality", "diameter_px", "pixel_size_um", "seed", "frames")}}
    write_tiff(out / "image.tif", image, tag)
    write_tiff(out / "masks.tif", labels, tag)
    with atomic_path(out / "synth.json") as tmp:
        tmp.write_text(json.dumps(record, indent=2))
    return record


def _seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) < 2 ** 63:
        raise InputError(f"--seed: expected an integer in [0, 2^63), got {seed!r}")
    return int(seed)
