"""3D rods on the substrate z = 0 under gravity: rest, sliding friction mu_cw g, the top surface."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from sessile import Colony, InputError
from sessile.engine.cpu3d.backend import CPU3DBackend, substrate_walls
from sessile.physics import bodies

#: the fitted default physics (config.py), with mu_cw = 0.8 (MODEL-NOTES)
FITTED = dict(diameter=1.0, density=1.0, stiffness=2e6, damping_normal=155.0, damping_tangential=471.0,
              friction_cell=0.824, friction_wall=0.8, drag=2.79)


def _rod(x, u, v=(0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0), length=3.0, *, top=None, gravity=1.0, **physics):
    params = dict(FITTED)
    params.update(physics)
    backend = CPU3DBackend(SimpleNamespace(**params), skin=0.5, threads=1, gravity=gravity,
                           walls=substrate_walls(top))
    state = backend.allocate(4)
    u = np.asarray(u, float)
    col = Colony(x=[x], u=[u / np.linalg.norm(u)], length=[length], id=[0], parent=[-1], l_split=[1e9],
                 birth_time=[0.0], v=[v], omega=[w])
    backend.load(state, col)
    backend.rebuild(state)
    backend.compute_forces(state)
    return backend, state


def _sag(length, k=2e6, share=0.5):
    """Static overlap of an end sphere carrying ``share`` of the weight: k delta^(3/2) = share m g."""
    return (share * bodies.mass(length, 1.0, 1.0) / k) ** (2.0 / 3.0)


def test_a_rod_dropped_on_the_substrate_comes_to_rest_flat_at_half_a_diameter():
    backend, state = _rod([0.0, 0.0, 1.6], [math.cos(0.3), 0.0, math.sin(0.3)], w=(0.0, 0.5, 0.2))
    for _ in range(20000):  # the vertical ringing decays at ~beta/2 (contact damping is weak at 1e-4 d)
        rep = backend.step(state, 1e-3, 1.0)
        assert rep.finite and rep.max_overlap < 0.05
    a = backend.snapshot(state)
    assert np.abs(a["v"]).max() < 1e-6 and np.abs(a["omega"]).max() < 1e-6, (a["v"], a["omega"])
    assert abs(a["u"][0, 2]) < 1e-9  # flat: both end spheres on the plane
    # z = d/2 minus the Hertz sag of an end carrying half the weight
    assert a["x"][0, 2] == pytest.approx(0.5 - _sag(3.0), abs=1e-9)
    assert a["force"][0] == pytest.approx([0.0, 0.0, 0.0], abs=1e-6)  # weight balanced by the plane


def test_a_short_rod_that_is_a_sphere_rests_on_one_contact():
    backend, state = _rod([0.0, 0.0, 0.8], [1.0, 0.0, 0.0], length=1.0)
    for _ in range(20000):
        backend.step(state, 1e-3, 1.0)
    a = backend.snapshot(state)
    assert np.abs(a["v"]).max() < 1e-6
    assert a["x"][0, 2] == pytest.approx(0.5 - _sag(1.0, share=1.0), abs=1e-9)  # one sphere, counted once


def _slide(v0, drag, steps=1500, dt=1e-3):
    z0 = 0.5 - _sag(3.0)
    u = np.array([math.cos(0.4), math.sin(0.4), 0.0])
    backend, state = _rod([0.0, 0.0, z0], u, v=tuple(v0 * u), drag=drag, damping_normal=155.0)
    t, speed = [], []
    for k in range(steps):
        backend.step(state, dt, 1.0)
        a = backend.snapshot(state, ("v", "u"))
        t.append((k + 1) * dt)
        speed.append(a["v"][0] @ u)
        assert abs(a["v"][0] @ np.array([-u[1], u[0], 0.0])) < 1e-9  # stays on its line
    return np.array(t), np.array(speed)


def test_a_rod_sliding_along_its_axis_decelerates_at_mu_cw_g():
    mu = FITTED["friction_wall"]
    t, v = _slide(2.0, drag=0.0)
    sliding = (t > 0.1) & (v > 0.6)  # while F_t is at its Coulomb cap (v above ~mu g/(gamma_t delta^1/2))
    slope = np.polyfit(t[sliding], v[sliding], 1)[0]
    assert slope == pytest.approx(-mu * 1.0, rel=2e-3)
    # the distance while sliding agrees with v0 t - mu g t^2 / 2 (the pitching wobble averages out)
    assert np.abs(v[sliding] - (2.0 - mu * t[sliding])).max() < 5e-3


def test_sliding_with_stokes_drag_follows_the_analytic_decay():
    mu, beta = FITTED["friction_wall"], 0.5
    t, v = _slide(2.0, drag=beta)
    sliding = (t > 0.1) & (v > 0.6)
    # dv/dt = -mu g - beta v: v = (v0 + mu g / beta) exp(-beta t) - mu g / beta
    expected = (2.0 + mu / beta) * np.exp(-beta * t) - mu / beta
    assert np.abs(v[sliding] - expected[sliding]).max() < 5e-3


def test_the_top_surface_reflects_a_rod_and_the_substrate_supports_it():
    h = 2.0
    backend, state = _rod([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], v=(0.0, 0.0, 1.5), top=h, gravity=0.0, drag=0.0)
    zmax = 0.0
    for _ in range(800):  # up 0.5 d at 1.5 d/time, back down: under the top until t = 1
        rep = backend.step(state, 1e-3, 1.0)
        zmax = max(zmax, backend.snapshot(state, ("x",))["x"][0, 2])
    a = backend.snapshot(state)
    assert zmax < h - 0.5 + 0.01 and zmax > h - 0.5 - 0.01  # reached the overlay, barely pressed into it
    assert a["v"][0, 2] < -1.0  # bounced back down


def test_bad_walls_and_inputs_are_refused_with_the_field_named():
    with pytest.raises(InputError, match="walls.top"):
        substrate_walls(0.8)
    with pytest.raises(InputError, match="unit vector"):
        CPU3DBackend(SimpleNamespace(**FITTED), skin=0.5, threads=1, walls=[[0, 0, 0, 0, 0, 0, 2.0]])
    with pytest.raises(InputError, match="wall kind"):
        CPU3DBackend(SimpleNamespace(**FITTED), skin=0.5, threads=1, walls=[[3, 0, 0, 0, 0, 0, 1.0]])
    with pytest.raises(InputError, match="gravity"):
        CPU3DBackend(SimpleNamespace(**FITTED), skin=0.5, threads=1, gravity=-1.0)
    backend = CPU3DBackend(SimpleNamespace(**FITTED), skin=0.5, threads=1)
    flat = Colony(x=[[0.0, 0.0]], u=[[1.0, 0.0]], length=[3.0], id=[0], parent=[-1], l_split=[4.0],
                  birth_time=[0.0])
    with pytest.raises(InputError, match="3D colony"):
        backend.load(backend.allocate(2), flat)


def _energy(backend, state, k=2e6):
    """Kinetic (translation + rotation) + potential (weight) + Hertz elastic energy (2/5) k delta^(5/2)
    of the substrate contacts [rho d^4 g]."""
    a = backend.snapshot(state)
    r, n = state.rods, state.n
    m, ia, ip, h = r.mass[:n], r.inertia_axis[:n], r.inertia_perp[:n], r.half[:n]
    u, w, v, x = a["u"], a["omega"], a["v"], a["x"]
    L = ip[:, None] * w + ((ia - ip) * (u * w).sum(1))[:, None] * u
    e = 0.5 * (m * (v * v).sum(1)).sum() + 0.5 * (w * L).sum() + (m * x[:, 2]).sum()
    for sign in (-1.0, 1.0):
        e += (0.4 * k * np.maximum(0.0, 0.5 - (x[:, 2] + sign * h * u[:, 2])) ** 2.5).sum()
    return e


def test_an_elastic_tumbling_rod_on_the_substrate_conserves_energy_to_second_order():
    """No damping, friction or drag: a rod dropped tilted, sliding and spinning bounces on the plane
    for 10 time units. The energy error is the integrator's, O(dt^2) during the contacts (no drift
    from the end-sphere contacts switching on and off)."""
    errors = []
    for dt in (1e-3, 5e-4):
        backend, state = _rod([0.0, 0.0, 1.4], [math.cos(0.5), 0.0, math.sin(0.5)], v=(1.0, 0.3, 0.0),
                              w=(0.5, 1.0, 2.0), damping_normal=0.0, damping_tangential=0.0, friction_wall=0.0,
                              drag=0.0)
        e0 = _energy(backend, state)
        worst = 0.0
        bounces = 0
        touching = False
        for k in range(int(round(10.0 / dt))):
            rep = backend.step(state, dt, 1.0)
            if rep.max_overlap > 0 and not touching:
                bounces += 1
            touching = rep.max_overlap > 0
            if k % 5 == 0:
                worst = max(worst, abs(_energy(backend, state) - e0))
        assert bounces >= 5
        errors.append(worst / e0)
    assert errors[0] < 0.03, errors
    assert errors[1] < errors[0] / 3.0, errors  # second order: halving dt cuts it about fourfold


def test_friction_and_damping_only_take_energy_out():
    backend, state = _rod([0.0, 0.0, 1.4], [math.cos(0.5), 0.0, math.sin(0.5)], v=(1.0, 0.3, 0.0),
                          w=(0.5, 1.0, 2.0), damping_normal=220.0, damping_tangential=220.0, drag=0.04)
    e0 = _energy(backend, state)
    trace = []
    for k in range(6000):
        backend.step(state, 1e-3, 1.0)
        trace.append(_energy(backend, state))
    trace = np.array(trace)
    assert trace.max() < e0 + 1e-3 * e0  # never above the start (beyond the integrator's O(dt^2))
    rest = bodies.mass(3.0, 1.0, 1.0) * (0.5 - _sag(3.0))  # lying flat at rest
    assert trace[-1] - rest < 0.5 * (e0 - rest)  # and over half of the free energy is gone


def test_the_backend_takes_walls_and_gravity_from_the_engine_physics_and_refuses_the_rest():
    from sessile.physics.contact3d import wall_overlaps_3d

    physics = SimpleNamespace(**FITTED, dynamics="inertial", walls=SimpleNamespace(kind="substrate", top=4.0))
    backend = CPU3DBackend(physics, skin=0.5, threads=1)
    assert np.array_equal(backend.walls, substrate_walls(4.0)) and backend.field[0] == 1.0
    assert CPU3DBackend(SimpleNamespace(**FITTED, gravity=0.5), skin=0.5, threads=1).walls.shape == (0, 7)
    with pytest.raises(InputError, match="walls.kind = 'box'"):
        CPU3DBackend(SimpleNamespace(**FITTED, walls=SimpleNamespace(kind="box")), skin=0.5, threads=1)
    with pytest.raises(InputError, match="physics.dynamics = 'overdamped'"):
        CPU3DBackend(SimpleNamespace(**FITTED, dynamics="overdamped"), skin=0.5, threads=1)
    # the seed check's overlap: a flat rod at z = 0.4 reaches 0.1 d into the substrate, a tilted one more
    depth = wall_overlaps_3d([[0, 0, 0.4], [5, 0, 1.0]], [[1, 0, 0], [0.6, 0, 0.8]], [3.0, 3.0],
                             substrate_walls(4.0), 1.0)
    assert depth == pytest.approx([0.1, 0.5 - (1.0 - 0.8)])
