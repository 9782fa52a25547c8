"""The starting colony of a run (``config.seed``) and the division lengths drawn for new cells.

Every draw comes from the run's generator in a fixed order, so a seed and a run are
reproduced exactly by run.seed.
"""
from __future__ import annotations

import math

import numpy as np

from .colony import Colony
from .config import Config, GrowthConfig, PhysicsConfig
from .errors import InputError
from .physics.geometry import segment_distance_2d
from .physics.walls import wall_overlaps, wall_table

__all__ = ["draw_split", "seed_colony", "resting_height"]


def draw_split(growth: GrowthConfig, rng: np.random.Generator, k: int) -> np.ndarray:
    """k division lengths [d], shape (k,), from N(split_mean, split_std) truncated to
    [split_min, split_max] (rejected draws are redrawn)."""
    g = growth
    out = rng.normal(g.split_mean, g.split_std, k)
    bad = (out < g.split_min) | (out > g.split_max)
    while bad.any():
        out[bad] = rng.normal(g.split_mean, g.split_std, int(bad.sum()))
        bad = (out < g.split_min) | (out > g.split_max)
    return out


def resting_height(physics: PhysicsConfig, length: float) -> float:
    """Centre height [d] at which a rod of ``length`` [d] lies at rest on the substrate:
    z = d/2 - (m g/2 k_n)^(2/3), each of its two end spheres carrying half its weight m g
    (m = :func:`sessile.physics.bodies.mass` [rho d^3], g = physics.gravity; docs/model.md,
    "3D dynamics"). Seeds placed at z = d/2 would ring by ~1e-4 d until drag damps them."""
    from .physics import bodies

    p = physics
    m = float(bodies.mass(np.array([float(length)]), p.diameter, p.density)[0])
    return 0.5 * p.diameter - (m * p.gravity / (2.0 * p.stiffness)) ** (2.0 / 3.0)


def seed_colony(config: Config, rng: np.random.Generator, dim: int) -> Colony:
    """The colony ``config.seed`` describes in ``dim`` = 2 or 3 dimensions: one cell, two cells
    at a random separation, or the last frame of ``seed.file``. Random seeds are placed inside
    side walls where the configuration has them (a seed that does not fit is left for the
    caller's wall check to refuse); in 3D they lie flat on the substrate."""
    seed = config.seed
    d = config.physics.diameter
    if seed.kind == "file":
        from .io.trajectory import read_colony

        col = read_colony(seed.file)
        if col.dim != dim:
            raise InputError(f"seed.file: {seed.file} holds a {col.dim}D colony; run.dimensions = {dim}")
        return col
    walls = config.walls
    # the side walls in the plane: in 3D the seeds lie flat on the substrate, where the 2D
    # lines and circle are the sections of the 3D side planes and cylinder
    table = wall_table(walls) if walls.kind in ("channel", "well") else None

    def clear(x, theta):  # the seeds fit inside the side walls (always, without any)
        if table is None:
            return True
        u = np.column_stack([np.cos(theta), np.sin(theta)])
        return bool(np.all(wall_overlaps(x, u, np.full(len(x), seed.length), table, d) <= 0.0))

    if seed.kind == "one":
        x = np.zeros((1, 2))
        for _ in range(10_000):
            theta = rng.uniform(0, 2 * np.pi, 1)
            if clear(x, theta):
                break
    else:
        half = 0.5 * (seed.length - d)
        for _ in range(10_000):
            theta = rng.uniform(0, 2 * np.pi, 2)
            r = rng.uniform(seed.separation_min, seed.separation_max)
            phi = rng.uniform(0, 2 * np.pi)
            x = 0.5 * r * np.array([[math.cos(phi), math.sin(phi)], [-math.cos(phi), -math.sin(phi)]])
            gap = segment_distance_2d(x[0, 0], x[0, 1], math.cos(theta[0]), math.sin(theta[0]), half,
                                      x[1, 0], x[1, 1], math.cos(theta[1]), math.sin(theta[1]), half)
            if gap >= d and clear(x, theta):
                break
        else:
            if walls.kind == "none":  # pragma: no cover - only for absurd seed settings
                raise InputError("seed: could not place two non-overlapping seed cells; widen separation_max")
    # seeds that cannot be placed inside the walls fail the wall check of the caller
    k = len(theta)
    u = np.column_stack([np.cos(theta), np.sin(theta)])
    length = np.full(k, seed.length)
    if dim == 3:  # the same draws, laid flat on the substrate (at z = 0 without one)
        x = np.column_stack([x, np.full(k, resting_height(config.physics, seed.length) if walls.kind != "none"
                                           else 0.0)])
        u = np.column_stack([u, np.zeros(k)])
    return Colony(x=x, u=u, length=length, id=np.arange(k), parent=np.full(k, -1),
                  l_split=draw_split(config.growth, rng, k), birth_time=np.zeros(k), diameter=d)
