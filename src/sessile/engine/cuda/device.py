"""The physics of :mod:`sessile.physics`, compiled for CUDA, and the launch geometry.

``physics/`` holds the model once, as plain scalar Python; :func:`sessile.jit.compile_functions`
compiles the same functions here with ``cuda.jit(device=True)`` (the CPU backend compiles
them with ``numba.njit``): there is no second copy of the contact law.

Importing this module imports ``numba.cuda``; only the CUDA backend does, so ``import
sessile`` and the CPU path never pay for it.
"""
from __future__ import annotations

import math
import os
import warnings
from pathlib import Path

from numba import config, cuda

from ...jit import compile_functions, stamp_caches

try:  # numba-cuda keeps its own copy of numba's caching: stamp it too (sessile.jit)
    from numba.cuda.core import caching as _cuda_caching
except ImportError:  # pragma: no cover - an older numba-cuda without it
    _cuda_caching = None
if _cuda_caching is not None and hasattr(_cuda_caching, "CacheImpl"):
    stamp_caches(Path(__file__).resolve().parents[2], _cuda_caching)
from ...physics import bodies, contact, geometry, growth, nutrient

__all__ = ["SIMULATOR", "THREADS", "launch", "pair_contact_2d", "mass", "inertia_perp",
           "segment_parameters", "distance_to_segment", "mul_rn", "derived", "growth_factor", "nutrient_growth_factor",
           "pressure_2d"]

#: True under the CUDA simulator (``NUMBA_ENABLE_CUDASIM=1``), where every GPU thread is a
#: Python thread and every ``syncthreads`` a round of polling: launches then default to one
#: thread in one block, which loops over the rods.
SIMULATOR = bool(config.ENABLE_CUDASIM)


#: Size of the shared-memory buffers of the block reductions: the most threads a block may
#: have. The reductions read the block size at run time (``cuda.blockDim.x``), never
#: :data:`THREADS`, so a kernel from numba's disk cache is right for any launch geometry.
SHARED = 1024


# the one-thread launches (resetting the step report, the last stage of a sum) are meant
# (numba-cuda's NumbaPerformanceWarning, its own class: matched by the message)
warnings.filterwarnings("ignore", message=r"Grid size \d+ will likely result in GPU under-utilization")


#: Most threads per block a launch may ask for. Not the device's 1024: ptxas gives the
#: kernels up to 104 registers per thread (sm_90: drift 68, list build 79, division 94,
#: forces 104), and a block of 1024 such threads needs more than the 65,536 registers of a
#: multiprocessor, so its launch would fail (CUDA_ERROR_LAUNCH_OUT_OF_RESOURCES; the
#: simulator has no register file and runs it). 512 threads of 128 registers fit.
MAX_THREADS = 512

#: Most blocks of a grid (SESSILE_CUDA_BLOCKS): the largest power of two below the grid
#: limit 2^31 - 1 in x.
MAX_GRID = 2 ** 30


def _geometry(name: str, default: int, limit: int) -> int:
    raw = os.environ.get(name, str(default))
    try:
        value = int(raw)
    except ValueError:
        value = 0
    if value < 1 or value & (value - 1) or value > limit:
        from ...errors import InputError

        raise InputError(f"{name} = {raw!r}: must be a power of two >= 1 and at most {limit}")
    return value


#: Threads per block (a power of two <= MAX_THREADS <= SHARED: the shared-memory reductions
#: assume a power of two). The
#: environment variable SESSILE_CUDA_THREADS overrides it (the tests run other geometries
#: to check that no result depends on it).
THREADS = _geometry("SESSILE_CUDA_THREADS", 1 if SIMULATOR else 256, MAX_THREADS)
#: Largest grid (SESSILE_CUDA_BLOCKS): kernels loop over their items with a grid stride,
#: so any grid is correct.
MAX_BLOCKS = _geometry("SESSILE_CUDA_BLOCKS", 1 if SIMULATOR else 65536, MAX_GRID)

_compiled = compile_functions(
    [geometry.clamp, geometry.segment_parameters, contact.contact_law, contact.pair_contact_2d,
     bodies.mass, bodies.inertia_perp, bodies.area, growth.stall_power, growth.pressure_factor, growth.growth_factor,
     growth.pressure_2d, nutrient.nutrient_growth_factor],
    cuda.jit(device=True),
)
growth_factor = _compiled["growth_factor"]
nutrient_growth_factor = _compiled["nutrient_growth_factor"]
pressure_2d = _compiled["pressure_2d"]

clamp = _compiled["clamp"]
segment_parameters = _compiled["segment_parameters"]
pair_contact_2d = _compiled["pair_contact_2d"]
mass = _compiled["mass"]
inertia_perp = _compiled["inertia_perp"]


if SIMULATOR:
    @cuda.jit(device=True)
    def mul_rn(a, b):
        """a * b, rounded (the simulator's Python floats never fuse)."""
        return a * b
else:
    from numba.cuda import libdevice

    @cuda.jit(device=True)
    def mul_rn(a, b):
        """a * b rounded to nearest: ``mul.rn.f64``, which NVVM never contracts into a fused
        multiply-add (it does contract a plain product that feeds an addition, by default)."""
        return libdevice.dmul_rn(a, b)


@cuda.jit(device=True)
def derived(length, diameter, density):
    """(half-length (l - d)/2 [d], mass [rho d^3], I_perp [rho d^5]) of a rod of length l.

    The one place these are computed from a length, in every kernel (load, drift, division):
    with the length itself a rounded value (:func:`mul_rn`), a loaded state and a running one
    hold the same bits whatever the compiler fuses, so resume is exact on a device too."""
    return (0.5 * (length - diameter), mass(length, diameter, density),
            inertia_perp(length, diameter, density))


def launch(items: int) -> tuple[int, int]:
    """(blocks, threads per block) for a grid-stride loop over ``items`` (>= 1 block)."""
    blocks = min(max(1, (items + THREADS - 1) // THREADS), MAX_BLOCKS)
    return blocks, THREADS


@cuda.jit(device=True)
def distance_to_segment(px, py, ax, ay, ex, ey, inv_len2):
    """Distance of point p from the segment a + s e, s in [0, 1]; inv_len2 = 1/|e|^2 (0 if e = 0) [d].

    The list's skin test (the same formula as the CPU backend's)."""
    s = ((px - ax) * ex + (py - ay) * ey) * inv_len2
    s = min(1.0, max(0.0, s))
    dx = px - (ax + s * ex)
    dy = py - (ay + s * ey)
    return math.sqrt(dx * dx + dy * dy)
