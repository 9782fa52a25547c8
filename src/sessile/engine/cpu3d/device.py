"""The physics functions of :mod:`sessile.physics` that the 3D CPU engine needs, compiled.

As in :mod:`sessile.engine.cpu.device`: the model exists once, as plain scalar Python
(bodies, geometry, the shared contact law, the 3D contacts, the rigid-body rotation),
and :func:`sessile.jit.compile_functions` compiles it with
``numba.njit(inline="always", cache=True)``, callees first.
"""
from __future__ import annotations

import numba

from ...jit import compile_functions
from ...physics import bodies, contact, contact3d, geometry, growth, nutrient, rigid

_compiled = compile_functions(
    [geometry.clamp, geometry.segment_parameters, contact.contact_law, contact3d.pair_force_3d,
     contact3d.sphere_wall_depth, contact3d.sphere_wall_force, bodies.mass, bodies.inertia_axis,
     bodies.inertia_perp, rigid.quat_multiply, rigid.quat_normalise, rigid.quat_axis, rigid.angular_momentum,
     rigid.angular_velocity, rigid.kick, rigid.free_rotation, bodies.volume, growth.stall_power, growth.pressure_factor,
     growth.growth_factor, growth.pressure_3d, nutrient.nutrient_growth_factor],
    numba.njit(inline="always", cache=True),
)

segment_parameters = _compiled["segment_parameters"]
pair_force_3d = _compiled["pair_force_3d"]
sphere_wall_force = _compiled["sphere_wall_force"]
mass = _compiled["mass"]
inertia_axis = _compiled["inertia_axis"]
inertia_perp = _compiled["inertia_perp"]
kick = _compiled["kick"]
free_rotation = _compiled["free_rotation"]
angular_velocity = _compiled["angular_velocity"]
growth_factor = _compiled["growth_factor"]
nutrient_growth_factor = _compiled["nutrient_growth_factor"]
pressure_3d = _compiled["pressure_3d"]
