"""The nutrient field of Monod growth: a grid, the cells' uptake on it, explicit diffusion, and
each cell's Monod factor (docs/model.md, "Nutrient-limited growth").

The field is host-side for every backend: every ``nutrient.every`` steps the driver hands
:meth:`NutrientField.update` the cells' centres, axes and lengths (a snapshot; from a CUDA
device a copy of x, u and l, 5 doubles per cell) and gets back each cell's Monod factor m (n,),
which the backend stores in its per-cell ``monod`` array (to a device: 1 double per cell).

**Grid.** Nodes (i, j), i, j = 0..M, at (x0 + j h, x0 + i h) [d] with x0 = -M h / 2 and
M = ceil(L / h) (``nutrient.box`` L rounded up to whole spacings); ``c`` (M + 1, M + 1) in
units of the reservoir's c0, row index i along y. The edge nodes are the reservoir, c = 1.

**Uptake.** Each rod is cut into k = ceil(2 a / h) + 1 equal pieces along its axis (2 a its
axis length; k = 1 for a sphere), and each piece deposits area / k (2D: the rod's outline area
[d^2]; 3D: its volume [d^3], into the column below it) onto the four nodes around its centre
with bilinear (cloud-in-cell) weights, which sum to 1: the deposit conserves the cells' total
area (volume) exactly. phi = deposit / h^2 is the area fraction of a node (3D: volume per area [d]).

**Diffusion.** dc/dt = D lap c - q phi c / (K + c) on the interior nodes, in explicit steps of
tau: the 5-point Laplacian (FTCS) and the uptake semi-implicit,

    c' = (c + tau D lap_h c) / (1 + tau q phi / (K + c)),

which keeps c >= 0 for any uptake; the diffusion part is stable for tau <= h^2 / (4 D), which
:func:`diffusion_steps` enforces (an explicit ``nutrient.substeps`` beyond it is refused).

**Monod factor.** m_i = c(x_i) / (K + c(x_i)), c bilinearly interpolated at the cell's centre
(:func:`sessile.physics.nutrient.monod_factor`, the shared physics function).
"""
from __future__ import annotations

import base64
import math

import numba
import numpy as np
from numba import njit, prange

from ..errors import InputError
from ..jit import compile_functions
from ..physics import bodies, nutrient as nutrient_physics

__all__ = ["NutrientField", "diffusion_steps", "deposit", "diffuse", "sample", "STATE_KEY"]

#: The key of the field in a frame's resume state (:meth:`NutrientField.to_state`).
STATE_KEY = "nutrient"

_compiled = compile_functions([bodies.area, bodies.volume, nutrient_physics.monod_factor],
                              numba.njit(inline="always", cache=True))
_area = _compiled["area"]
_volume = _compiled["volume"]
_monod = _compiled["monod_factor"]


def diffusion_steps(config, dt: float) -> int:
    """FTCS steps per update of ``config`` (a :class:`~sessile.config.NutrientConfig`) for run.dt
    ``dt``: the explicit ``substeps``, or ("auto") the fewest with tau = every dt / steps <=
    h^2 / (4 D). :class:`InputError` naming ``nutrient.substeps`` when an explicit count is unstable."""
    span = config.every * float(dt)
    limit = config.spacing ** 2 / (4.0 * config.diffusion)
    if config.substeps == "auto":
        return max(1, math.ceil(span / limit * (1.0 - 1e-12)))
    tau = span / config.substeps
    if tau > limit:
        need = math.ceil(span / limit * (1.0 - 1e-12))
        raise InputError(f"nutrient.substeps = {config.substeps}: the diffusion step every * run.dt / substeps = "
                         f"{tau:.3g} exceeds the FTCS stability limit h^2 / (4 D) = {limit:.3g} (spacing = "
                         f"{config.spacing:g}, diffusion = {config.diffusion:g}); use substeps >= {need} or 'auto'")
    return int(config.substeps)


@njit(cache=True)
def deposit(n, pos, axis, length, diameter, dim, origin, h, phi):
    """Add the cells' area (``dim`` 2; 3D: volume) per node area h^2 to ``phi`` (M + 1, M + 1),
    piece by piece along each axis with bilinear weights (module docstring). ``pos``, ``axis``
    (cap, dim) [d], ``length`` (cap,) [d], ``origin`` x0 [d]. Returns the number of pieces whose
    centre lies outside the interior cells of the grid (0 when the colony fits)."""
    size = phi.shape[0]
    outside = 0
    inv_h = 1.0 / h
    for i in range(n):
        a = 0.5 * (length[i] - diameter)
        k = int(math.ceil(2.0 * a * inv_h)) + 1 if a > 0.0 else 1
        amount = (_area(length[i], diameter) if dim == 2 else _volume(length[i], diameter)) / k * inv_h * inv_h
        for p in range(k):
            s = -a + (2.0 * p + 1.0) * a / k
            gx = (pos[i, 0] + s * axis[i, 0] - origin) * inv_h
            gy = (pos[i, 1] + s * axis[i, 1] - origin) * inv_h
            jx = int(math.floor(gx))
            iy = int(math.floor(gy))
            if jx < 0 or iy < 0 or jx >= size - 1 or iy >= size - 1:
                outside += 1
                continue
            fx = gx - jx
            fy = gy - iy
            phi[iy, jx] += amount * (1.0 - fx) * (1.0 - fy)
            phi[iy, jx + 1] += amount * fx * (1.0 - fy)
            phi[iy + 1, jx] += amount * (1.0 - fx) * fy
            phi[iy + 1, jx + 1] += amount * fx * fy
    return outside


@njit(parallel=True, cache=True)
def _ftcs_step(src, dst, r, tau, phi, uptake, half_saturation):
    """One step of :func:`diffuse` from ``src`` into the interior of ``dst`` (each node from
    ``src`` alone, so the result does not depend on the thread count)."""
    size = src.shape[0]
    for i in prange(1, size - 1):
        for j in range(1, size - 1):
            v = src[i, j]
            lap = src[i - 1, j] + src[i + 1, j] + src[i, j - 1] + src[i, j + 1] - 4.0 * v
            cc = v if v > 0.0 else 0.0
            dst[i, j] = (v + r * lap) / (1.0 + tau * uptake * phi[i, j] / (half_saturation + cc))


@njit(cache=True)
def diffuse(c, phi, steps, tau, diffusion, h, uptake, half_saturation, scratch):
    """``steps`` explicit steps of length tau [sqrt(d/g)] of dc/dt = D lap c - q phi c / (K + c)
    on the interior of ``c`` (M + 1, M + 1) [c0], the edge held at its values (module docstring);
    ``scratch`` like ``c``."""
    size = c.shape[0]
    r = tau * diffusion / (h * h)
    for i in range(size):
        scratch[0, i] = c[0, i]
        scratch[size - 1, i] = c[size - 1, i]
        scratch[i, 0] = c[i, 0]
        scratch[i, size - 1] = c[i, size - 1]
    for s in range(steps):
        if s % 2 == 0:
            _ftcs_step(c, scratch, r, tau, phi, uptake, half_saturation)
        else:
            _ftcs_step(scratch, c, r, tau, phi, uptake, half_saturation)
    if steps % 2 == 1:
        c[:, :] = scratch


@njit(cache=True)
def sample(n, pos, origin, h, c, half_saturation, out):
    """out[i] = m(c(x_i)) for the live cells: c bilinearly interpolated at the centre ``pos[i]``
    (its first two coordinates) [d], then :func:`sessile.physics.nutrient.monod_factor`. A centre
    off the grid takes the nearest edge value (the reservoir)."""
    size = c.shape[0]
    inv_h = 1.0 / h
    for i in range(n):
        gx = min(max((pos[i, 0] - origin) * inv_h, 0.0), size - 1.0)
        gy = min(max((pos[i, 1] - origin) * inv_h, 0.0), size - 1.0)
        jx = min(int(math.floor(gx)), size - 2)
        iy = min(int(math.floor(gy)), size - 2)
        fx = gx - jx
        fy = gy - iy
        value = ((1.0 - fx) * (1.0 - fy) * c[iy, jx] + fx * (1.0 - fy) * c[iy, jx + 1]
                 + (1.0 - fx) * fy * c[iy + 1, jx] + fx * fy * c[iy + 1, jx + 1])
        out[i] = _monod(value, half_saturation)


class NutrientField:
    """The field c of a run with ``nutrient.kind = "monod"`` and the rule that advances it.

    ``config``: the run's :class:`~sessile.config.Config`. ``c`` (M + 1, M + 1) [c0] starts at
    the reservoir's 1 everywhere (or is restored by :meth:`from_state`). :meth:`update` advances it
    by ``every`` steps of run.dt with the cells' uptake and returns their Monod factors;
    :meth:`factors` evaluates them without advancing.
    """

    def __init__(self, config):
        nc = config.nutrient
        self.config = nc
        self.dim = int(config.run.dimensions)
        self.diameter = float(config.physics.diameter)
        self.h = float(nc.spacing)
        self.cells = int(math.ceil(nc.box / self.h * (1.0 - 1e-12)))
        self.origin = -0.5 * self.cells * self.h
        self.steps = diffusion_steps(nc, config.run.dt)
        #: time one update advances the field [sqrt(d/g)], and one diffusion step of it
        self.span = nc.every * float(config.run.dt)
        self.tau = self.span / self.steps
        self.c = np.ones((self.cells + 1, self.cells + 1))
        self._scratch = np.empty_like(self.c)

    @property
    def half_width(self) -> float:
        """Half the side of the grid, M h / 2 [d]."""
        return -self.origin

    def uptake_density(self, x, u, length) -> np.ndarray:
        """phi (M + 1, M + 1): the cells' area fraction at each node (3D: volume per area [d]);
        :class:`InputError` naming ``nutrient.box`` when a piece of a cell lies off the grid."""
        phi = np.zeros_like(self.c)
        n = len(length)
        outside = deposit(n, np.ascontiguousarray(x), np.ascontiguousarray(u), np.ascontiguousarray(length),
                          self.diameter, self.dim, self.origin, self.h, phi)
        if outside:
            far = float(np.max(np.abs(np.asarray(x)[:, :2]))) if n else 0.0
            raise InputError(f"nutrient.box = {self.config.box:g}: the colony (N = {n}, a centre at |x| or |y| = "
                             f"{far:.4g} d) reached the reservoir edge at {self.half_width:.4g} d; enlarge "
                             "nutrient.box")
        return phi

    def factors(self, x) -> np.ndarray:
        """m (n,) of the cells with centres ``x`` (n, dim) [d] in the current field."""
        out = np.empty(len(x))
        sample(len(x), np.ascontiguousarray(x), self.origin, self.h, self.c, float(self.config.half_saturation), out)
        return out

    def update(self, x, u, length) -> np.ndarray:
        """Advance the field by ``every`` steps of run.dt with the uptake of the cells (centres
        ``x`` and axes ``u`` (n, dim) [d], lengths (n,) [d]) held fixed, and return their Monod
        factors m (n,) in the new field."""
        nc = self.config
        phi = self.uptake_density(x, u, length)
        diffuse(self.c, phi, self.steps, self.tau, float(nc.diffusion), self.h, float(nc.uptake),
                float(nc.half_saturation), self._scratch)
        return self.factors(x)

    # ------------------------------------------------------------------ resume
    def to_state(self) -> dict:
        """The field as JSON-able data for a frame's resume state: its shape and the bytes of c
        (float64, little-endian, base64), so a resume restores it bit for bit."""
        data = np.ascontiguousarray(self.c, dtype="<f8").tobytes()
        return {"shape": list(self.c.shape), "c": base64.b64encode(data).decode("ascii")}

    def load_state(self, stored, where: str) -> None:
        """Restore c from :meth:`to_state`'s dict ``stored``; :class:`InputError` naming ``where``
        when it is missing or does not fit this grid."""
        shape = tuple(self.c.shape)
        try:
            got = tuple(int(s) for s in stored["shape"])
            c = np.frombuffer(base64.b64decode(stored["c"]), dtype="<f8")
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{where}: no readable nutrient field in the frame's state ({exc})") from None
        if got != shape or c.size != shape[0] * shape[1]:
            raise InputError(f"{where}: the stored nutrient field is {got}, the configured grid {shape}")
        self.c = c.reshape(shape).astype(np.float64)
        self._scratch = np.empty_like(self.c)


def field_of(state: dict) -> np.ndarray | None:
    """The nutrient field c (M + 1, M + 1) [c0] stored in a frame's resume state (a
    :meth:`sessile.io.trajectory.Trajectory.state` dict), or None for a run without one."""
    stored = state.get(STATE_KEY)
    if stored is None:
        return None
    return np.frombuffer(base64.b64decode(stored["c"]), dtype="<f8").reshape(stored["shape"]).copy()
