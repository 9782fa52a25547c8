"""The physics functions of :mod:`sessile.physics`, compiled for the CPU.

``physics/`` holds the model once, as plain scalar Python; :func:`sessile.jit.compile_functions`
compiles it here with ``numba.njit(inline="always", cache=True)``. A CUDA backend would
compile the same functions with ``cuda.jit(device=True)``: there is one copy of the model.
"""
from __future__ import annotations

import numba

from ...jit import compile_functions
from ...physics import bodies, contact, geometry, growth, nutrient, overdamped, walls

_compiled = compile_functions(
    [geometry.clamp, geometry.segment_parameters, contact.contact_law, contact.pair_contact_2d, contact.pair_force_2d,
     bodies.mass, bodies.inertia_perp,
     walls.sphere_wall_force_2d, walls._sphere_depth, walls.rod_wall_force_2d, overdamped.friction_translational,
     overdamped.friction_rotational, bodies.area, growth.stall_power, growth.pressure_factor, growth.growth_factor,
     growth.pressure_2d, nutrient.nutrient_growth_factor],
    numba.njit(inline="always", cache=True),
)

clamp = _compiled["clamp"]
segment_parameters = _compiled["segment_parameters"]
pair_force_2d = _compiled["pair_force_2d"]
pair_contact_2d = _compiled["pair_contact_2d"]
mass = _compiled["mass"]
inertia_perp = _compiled["inertia_perp"]
rod_wall_force_2d = _compiled["rod_wall_force_2d"]
friction_translational = _compiled["friction_translational"]
friction_rotational = _compiled["friction_rotational"]
growth_factor = _compiled["growth_factor"]
nutrient_growth_factor = _compiled["nutrient_growth_factor"]
pressure_2d = _compiled["pressure_2d"]
