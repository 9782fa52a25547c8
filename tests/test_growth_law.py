"""Pressure-limited growth (docs/model.md, "Pressure-limited growth"): the laws, the contact
pressure of every CPU backend against an O(N^2) reference, an analytic pair, resume with a law,
and a channel whose growth stalls."""
from __future__ import annotations

import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from sessile import Colony, load_config
from sessile.config import ConfigError
from sessile.engine.cpu.backend import CPUBackend
from sessile.engine.cpu3d.backend import CPU3DBackend
from sessile.io.trajectory import Trajectory
from sessile.physics import contact
from sessile.physics.contact3d import wall_overlaps_3d
from sessile.physics.growth import PRESSURE_LAWS, growth_factor, pressure_factor
from sessile.physics.walls import wall_overlaps
from sessile.simulation import Simulation
from sessile.writers import TrajectoryOutput

sys.path.insert(0, str(Path(__file__).parent))
from reference.naive_pressure import (closest_points, pressures, rod_area, rod_volume,  # noqa: E402
                                      static_pair_force)

PHYS = dict(diameter=1.0, density=1.0, stiffness=2e6, damping_normal=155.0, damping_tangential=471.0,
            friction_cell=0.824, friction_wall=0.8, drag=2.79)


def _law(name, p_stall=100.0, hill_n=2.0):
    return (float(PRESSURE_LAWS[name]), float(p_stall), float(hill_n))


def _colony(x, u, length, v=None, w=None):
    n, dim = x.shape
    return Colony(x=x, u=u, length=length, id=np.arange(n), parent=np.full(n, -1), l_split=np.full(n, 1e9),
                  birth_time=np.zeros(n), v=np.zeros((n, dim)) if v is None else v,
                  omega=np.zeros((n, 1 if dim == 2 else 3)) if w is None else w)


def _cpu(law, threads=2):
    return CPUBackend(SimpleNamespace(**PHYS, growth_law=law), skin=0.8, threads=threads)


def _loaded(backend, colony):
    s = backend.allocate(max(colony.n, 2))
    backend.load(s, colony)
    backend.rebuild(s, sort=False)
    return s


@pytest.mark.parametrize("name, x, expected", [
    ("none", 3.0, 1.0), ("linear", 0.25, 0.75), ("linear", 1.5, 0.0), ("linear", -2.0, 1.0),
    ("exponential", 0.5, math.exp(-0.5)), ("exponential", -1.0, 1.0),
    ("hill", 1.0, 0.5), ("hill", 2.0, 1.0 / 5.0), ("hill", 0.0, 1.0),
    ("power", 0.5, 0.75), ("power", 0.9, 1.0 - 0.81), ("power", 1.5, 0.0), ("power", -1.0, 1.0),
])
def test_the_laws_take_their_documented_values(name, x, expected):
    law = _law(name, p_stall=40.0)
    assert pressure_factor(40.0 * x, law) == pytest.approx(expected, rel=1e-15)
    assert growth_factor(1.002, 40.0 * x, law) == pytest.approx(1.0 + 0.002 * expected, rel=1e-15)


def test_without_a_law_the_growth_factor_is_the_step_factor_itself():
    assert growth_factor(1.0013862943611199, 1e9, _law("none")) == 1.0013862943611199


def test_two_overlapping_rods_have_the_analytic_pressure_and_growth():
    """Parallel rods side by side at rest, centres d - delta apart: F = k delta^(3/2) along the
    separation, W = F (d - delta) for both, p = W / (2 A); one step grows each by
    1 + alpha h (1 - p / p_stall) exactly."""
    delta, length = 0.02, 4.0
    x = np.array([[0.0, 0.0], [0.0, 1.0 - delta]])
    u = np.array([[1.0, 0.0], [1.0, 0.0]])
    k = PHYS["stiffness"]
    p_expected = k * delta ** 1.5 * (1.0 - delta) / (2.0 * ((length - 1.0) + math.pi / 4.0))
    p_stall = 1.6 * p_expected
    b = _cpu(_law("linear", p_stall), threads=1)
    s = _loaded(b, _colony(x, u, np.full(2, length)))
    b.compute_forces(s)
    p = b.snapshot(s, ["pressure"])["pressure"]
    np.testing.assert_allclose(p, p_expected, rtol=1e-12)
    h, alpha = 1e-6, 2 * math.log(2)
    b.step(s, h, 1.0 + alpha * h)
    grown = b.snapshot(s, ["length"])["length"]
    np.testing.assert_allclose(grown, length * (1.0 + alpha * h * (1.0 - p_expected / p_stall)), rtol=1e-15)
    # the same pair with the law off: no pressure computed, free growth
    b0 = _cpu(_law("none"), threads=1)
    s0 = _loaded(b0, _colony(x, u, np.full(2, length)))
    b0.compute_forces(s0)
    assert not b0.snapshot(s0, ["pressure"])["pressure"].any()
    assert s0.extra["force_buffer"].shape[2] == 3 and s.extra["force_buffer"].shape[2] == 4


def _dense_2d(rng, n, box):
    """n random rods in a box, overlapping but with axes at least 0.3 d apart (crossing axes have
    no contact normal)."""
    from reference.naive_engine import segment_distance_endpoints_2d

    x, u, length = [], [], []
    while len(x) < n:
        xi, th, li = rng.uniform(0, box, 2), rng.uniform(0, 2 * np.pi), rng.uniform(1.0, 5.0)
        ui = np.array([np.cos(th), np.sin(th)])
        if all(segment_distance_endpoints_2d(xi, ui, 0.5 * (li - 1), xj, uj, 0.5 * (lj - 1)) > 0.3
               for xj, uj, lj in zip(x, u, length)):
            x.append(xi)
            u.append(ui)
            length.append(li)
    return np.array(x), np.array(u), np.array(length)


def _engine_and_pair_pressures(backend, x, u, length):
    """The engine's pressures of the rods (x, u, length) at rest under ``backend``, and the NumPy
    reference's pair part (no walls) of the same: two (n,) arrays."""
    s = _loaded(backend, _colony(x, u, length))
    backend.compute_forces(s)
    got = backend.snapshot(s, ["pressure"])["pressure"]
    half = 0.5 * (length - 1.0)
    k = PHYS["stiffness"]
    pair = pressures(x, u, length, 1.0, lambda i, j: static_pair_force(x[i], u[i], half[i], x[j], u[j], half[j],
                                                                        1.0, k))
    return got, pair


def _engine_and_pair_pressures_3d(backend, x, u, length):
    """The 3D engine's snapshot (x, u, length, pressure; the rebuild re-sorts the slots) of the
    rods at rest, and the NumPy reference's pair pressures of the snapshot's rods."""
    s = backend.allocate(len(x))
    backend.load(s, _colony(x, u, length))
    backend.rebuild(s)
    backend.compute_forces(s)
    snap = backend.snapshot(s, ["x", "u", "length", "pressure"])
    xs, us, ls = snap["x"], snap["u"], snap["length"]
    hs = 0.5 * (ls - 1.0)
    pair = pressures(xs, us, ls, 1.0, lambda i, j: static_pair_force(xs[i], us[i], hs[i], xs[j], us[j], hs[j],
                                                                     1.0, PHYS["stiffness"]))
    return snap, pair


@pytest.mark.parametrize("threads", [1, 2])
def test_2d_pressure_at_rest_matches_an_independent_numpy_reference(threads):
    rng = np.random.default_rng(5)
    x, u, length = _dense_2d(rng, 150, 14.0)
    b = _cpu(_law("hill"), threads=threads)
    s = _loaded(b, _colony(x, u, length))
    b.compute_forces(s)
    got = b.snapshot(s, ["pressure"])["pressure"]
    half = 0.5 * (length - 1.0)
    ref = pressures(x, u, length, 1.0, lambda i, j: static_pair_force(x[i], u[i], half[i], x[j], u[j], half[j],
                                                                       1.0, PHYS["stiffness"]))
    assert (ref > 0).sum() > 100  # a dense pile: most rods are pressed
    np.testing.assert_allclose(got, ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())


def test_2d_pressure_of_moving_rods_includes_the_whole_pair_force():
    """With velocities the damping and the tangential force enter F_ij; the reference sums the
    plain-Python pair law (sessile.physics.contact) over every pair, without list or chunks."""
    rng = np.random.default_rng(8)
    x, u, length = _dense_2d(rng, 120, 12.0)
    v = rng.normal(0, 0.5, (120, 2))
    w = rng.normal(0, 0.5, (120, 1))
    b = _cpu(_law("exponential"), threads=2)
    s = _loaded(b, _colony(x, u, length, v, w))
    b.compute_forces(s)
    r = s.rods
    half, mass = r.half[:120].copy(), r.mass[:120].copy()

    def pair(i, j):
        fx, fy, *_ = contact.pair_force_2d(i, j, x, u, half, v, w[:, 0], mass, b.law)
        return np.array([fx, fy])

    ref = pressures(x, u, length, 1.0, pair)
    np.testing.assert_allclose(b.snapshot(s, ["pressure"])["pressure"], ref, rtol=1e-9,
                               atol=1e-12 * np.abs(ref).max())


def test_3d_pressure_at_rest_matches_an_independent_numpy_reference():
    rng = np.random.default_rng(3)
    n = 120
    x = np.column_stack([rng.uniform(0, 8, n), rng.uniform(0, 8, n), rng.uniform(0.3, 2.0, n)])
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    length = rng.uniform(1.0, 4.5, n)
    b = CPU3DBackend(SimpleNamespace(**PHYS, growth_law=_law("linear")), skin=0.5, threads=2, gravity=0.0,
                     walls=None)
    snap, ref = _engine_and_pair_pressures_3d(b, x, u, length)
    assert (ref > 0).sum() > 60
    np.testing.assert_allclose(snap["pressure"], ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())


def _static_wall_virial(x, u, length, diameter, walls):
    """The wall terms of the contact virial of rods at rest, O(N x walls), NumPy only: every end
    sphere c = x +- h u that a wall indents by delta > 0 feels F = k delta^(3/2) n (no velocity:
    no damping, no friction) at x_c = c - (d/2 - delta/2) n, and adds 2 F . (x - x_c), the pair
    term of the rod and its mirror image. ``walls``: (kind, geometry, stiffness) with kind
    "line" (point, normal), "disc" (a 2D well: centre, radius) or "pad" (height; normal -e_z)."""
    x, u = np.asarray(x, float), np.asarray(u, float)
    half = 0.5 * (np.asarray(length, float) - diameter)
    virial = np.zeros(len(x))
    for i in range(len(x)):
        for kind, geometry, k in walls:
            for c in {tuple(x[i] - half[i] * u[i]), tuple(x[i] + half[i] * u[i])}:
                c = np.array(c)
                if kind == "line":
                    point, normal = map(np.asarray, geometry)
                    depth = 0.5 * diameter - (c - point) @ normal
                elif kind == "disc":
                    centre, radius = np.asarray(geometry[0]), geometry[1]
                    depth = np.linalg.norm(c - centre) + 0.5 * diameter - radius
                    normal = (centre - c) / np.linalg.norm(c - centre)
                else:
                    normal = np.array([0.0, 0.0, -1.0])
                    depth = 0.5 * diameter - (geometry - c[2])
                if depth > 0.0:
                    force = k * depth ** 1.5 * normal
                    contact_point = c - (0.5 * diameter - 0.5 * depth) * normal
                    virial[i] += 2.0 * force @ (x[i] - contact_point)
    return virial


def _walled_cpu(law, walls, threads=1):
    return CPUBackend(SimpleNamespace(**PHYS, growth_law=law, walls=walls), skin=0.8, threads=threads)


def _cell_size(length, dim):
    return np.array([rod_area(l, 1.0) if dim == 2 else rod_volume(l, 1.0) for l in length])


@pytest.mark.parametrize("threads", [1, 2])
def test_2d_wall_contacts_add_the_mirror_image_virial_on_a_line_wall(threads):
    """A channel's lower wall y = -3: a flat rod pressed in with both ends, a tilted one with one
    end, a rod pressed in by a neighbour that the wall holds, and a free rod. p = (pair virials +
    wall virials) / (2 A), against the NumPy reference; the pressed rods' pressures are the
    wall's alone (no neighbour) where they have none."""
    x = np.array([[0.0, -2.52], [4.0, -2.0], [8.0, -2.51], [8.0, -1.53], [12.0, 1.0]])
    tilt = np.array([np.cos(0.4), -np.sin(0.4)])
    u = np.array([[1.0, 0.0], tilt, [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    length = np.array([3.0, 3.2, 2.6, 2.4, 2.0])
    x[1, 1] = -3.0 + 0.5 - 0.03 + 1.1 * np.sin(0.4)  # the lower end 0.03 d into the wall
    b = _walled_cpu(_law("hill"), SimpleNamespace(kind="channel", width=6.0, length=None), threads)
    got, pair = _engine_and_pair_pressures(b, x, u, length)
    k = PHYS["stiffness"]
    walls = [("line", ((0.0, -3.0), (0.0, 1.0)), k), ("line", ((0.0, 3.0), (0.0, -1.0)), k)]
    ref = pair + _static_wall_virial(x, u, length, 1.0, walls) / (2.0 * _cell_size(length, 2))
    assert (ref[:4] > 0).all() and ref[4] == 0.0
    assert pair[0] == 0.0 and pair[1] == 0.0  # rods 0 and 1 are pressed by the wall alone
    # the flat rod's two ends: 2 k delta^(3/2) each, arm d/2 - delta/2 along the normal
    delta = 0.02
    flat = 2 * 2 * k * delta ** 1.5 * (0.5 - 0.5 * delta) / (2 * rod_area(3.0, 1.0))
    assert ref[0] == pytest.approx(flat, rel=1e-12)
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())


def test_2d_wall_contacts_add_the_mirror_image_virial_in_a_well():
    """Random rods in a well of radius 5 pushed out against its rim: pair and wall virials
    against the NumPy reference (the wall's normal changes along the rim)."""
    rng = np.random.default_rng(11)
    x, u, length = _dense_2d(rng, 110, 11.0)
    x -= 5.5
    inside = np.linalg.norm(x, axis=1) < 4.8  # many of these reach past the rim
    x, u, length = x[inside], u[inside], length[inside]
    b = _walled_cpu(_law("linear", 1e9), SimpleNamespace(kind="well", radius=5.0), threads=2)
    got, pair = _engine_and_pair_pressures(b, x, u, length)
    k = PHYS["stiffness"]
    wall = _static_wall_virial(x, u, length, 1.0, [("disc", ((0.0, 0.0), 5.0), k)]) / (2.0 * _cell_size(length, 2))
    assert (wall > 0).sum() > 10 and wall.max() > 0.1 * pair.max()
    ref = pair + wall
    np.testing.assert_allclose(got, ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())


def test_3d_wall_contacts_add_the_mirror_image_virial_side_wall_substrate_and_pad():
    """Rods lying on the substrate z = 0, against a side wall y = -3, some under a pad at
    z = 0.97 (stiffness k_pad = k_n / 20): every wall kind adds 2 F . (x - x_c), against the
    NumPy reference."""
    from sessile.physics.contact3d import WALL_PAD, WALL_PLANE

    rng = np.random.default_rng(4)
    k = PHYS["stiffness"]
    k_pad = k / 20.0
    x, u, length = [], [], []
    while len(x) < 40:
        th = rng.uniform(0, 2 * np.pi)
        ui = np.array([np.cos(th), np.sin(th), rng.uniform(-0.05, 0.05)])
        ui /= np.linalg.norm(ui)
        li = rng.uniform(1.0, 3.5)
        xi = np.array([rng.uniform(0, 9), rng.uniform(-3.2, 0.0), rng.uniform(0.45, 0.52)])
        if all(np.linalg.norm(np.subtract(*closest_points(xi, ui, 0.5 * (li - 1), xj, uj, 0.5 * (lj - 1)))) > 0.3
               for xj, uj, lj in zip(x, u, length)):
            x.append(xi)
            u.append(ui)
            length.append(li)
    x, u, length = np.array(x), np.array(u), np.array(length)
    table = np.array([[WALL_PLANE, 0.0, -3.0, 0.0, 0.0, 1.0, 0.0], [WALL_PLANE, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
                      [WALL_PAD, 0.97, k_pad, 0.5, 0.0, 0.0, 0.0]])
    b = CPU3DBackend(SimpleNamespace(**PHYS, growth_law=_law("linear", 1e9)), skin=0.5, threads=2, gravity=0.0,
                     walls=table)
    snap, pair = _engine_and_pair_pressures_3d(b, x, u, length)
    xs, us, ls = snap["x"], snap["u"], snap["length"]
    walls = [("line", ((0.0, -3.0, 0.0), (0.0, 1.0, 0.0)), k), ("line", ((0.0, 0.0, 0.0), (0.0, 0.0, 1.0)), k),
             ("pad", 0.97, k_pad)]
    per_wall = [_static_wall_virial(xs, us, ls, 1.0, [w]) / (3.0 * _cell_size(ls, 3)) for w in walls]
    assert all((p > 0).sum() >= 3 for p in per_wall)  # each kind pressed on some rods
    ref = pair + sum(per_wall)
    np.testing.assert_allclose(snap["pressure"], ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())


@pytest.mark.parametrize("dynamics", ["inertial", "overdamped"])
def test_without_a_law_walls_leave_the_forces_and_pressure_untouched(dynamics):
    """Moving rods in a well: with a law the forces and torques are those without one bit for bit
    (the virial only fills its own column), and without one no pressure is computed."""
    rng = np.random.default_rng(9)
    x, u, length = _dense_2d(rng, 60, 10.0)
    x -= 5.0
    v = rng.normal(0, 0.5, (60, 2))
    w = rng.normal(0, 0.5, (60, 1))
    out = {}
    for name in ("none", "power"):
        b = CPUBackend(SimpleNamespace(**PHYS, growth_law=_law(name), dynamics=dynamics,
                                       walls=SimpleNamespace(kind="well", radius=5.0)), skin=0.8, threads=2)
        s = _loaded(b, _colony(x, u, length, v, w))
        b.compute_forces(s)
        out[name] = b.snapshot(s, ["pressure"])["pressure"], s.rods.force[:60].copy(), s.rods.torque[:60].copy()
    assert not out["none"][0].any() and out["power"][0].any()
    assert np.array_equal(out["none"][1], out["power"][1]) and np.array_equal(out["none"][2], out["power"][2])


def test_the_area_of_the_reference_is_the_engines():
    from sessile.physics.bodies import area, volume

    assert area(3.7, 1.0) == pytest.approx(rod_area(3.7, 1.0), rel=1e-15)
    assert volume(3.7, 0.8) == pytest.approx(rod_volume(3.7, 0.8), rel=1e-15)


@pytest.mark.parametrize("overrides, field", [
    ({"p_stall": 0.0}, "growth.p_stall"), ({"p_stall": -3.0}, "growth.p_stall"),
    ({"pressure_law": "sigmoid"}, "growth.pressure_law"), ({"hill_n": 0}, "growth.hill_n"),
])
def test_bad_growth_law_fields_are_one_line_errors(overrides, field):
    with pytest.raises(ConfigError) as err:
        load_config(None, {"growth": overrides})
    msg = str(err.value)
    assert field in msg and "\n" not in msg


@pytest.mark.parametrize("preset", ["thesis", "k12-lengths"])
def test_the_thesis_and_length_fit_presets_grow_without_a_law(preset):
    cfg = load_config(preset=preset)
    assert cfg.growth.pressure_law == "none"
    assert cfg.engine_physics().growth_law[0] == 0.0


def test_the_default_limits_growth_with_the_power_law():
    cfg = load_config()
    assert (cfg.growth.pressure_law, cfg.growth.p_stall, cfg.growth.hill_n) == ("power", 1.0e4, 4.0)
    assert cfg.engine_physics().growth_law == (PRESSURE_LAWS["power"], 1.0e4, 4.0)


def _run(cfg, path, steps):
    sim = Simulation(cfg)
    sim.attach(TrajectoryOutput(path, interval=0.05))
    sim.run(steps=steps, progress=False)
    return sim


@pytest.mark.parametrize("dims, walls", [(2, None), (2, {"kind": "well", "radius": 5.0}), (3, {"kind": "substrate"}),
                                         (3, {"kind": "well", "radius": 6.0})])
def test_resume_with_a_pressure_law_is_exact(tmp_path, dims, walls):
    """Resume mid-run reproduces the whole run bit for bit, with a law, open or walled (the wall
    virial in the pressure that the next step's growth reads)."""
    over = {"run": {"seed": 2, "threads": 2, "dimensions": dims},
            "growth": {"pressure_law": "linear", "p_stall": 300.0}}
    if walls is not None:
        over["walls"] = walls
    cfg = load_config(None, over)
    full = _run(cfg, tmp_path / "full.h5", 2200)
    _run(cfg, tmp_path / "part.h5", 1111)
    with Trajectory(tmp_path / "part.h5") as t:
        assert "pressure" in t.extra_names
    resumed = Simulation.from_trajectory(tmp_path / "part.h5")
    resumed.run(steps=2200 - 1111, progress=False)
    a = full.backend.snapshot(full.state)
    b = resumed.backend.snapshot(resumed.state)
    assert full.n >= 10 and np.abs(a["pressure"]).max() > 0.0
    if walls is not None:  # the walls were pressed on
        if dims == 2:
            depth = wall_overlaps(a["x"], a["u"], a["length"], full.backend.wall_table, 1.0)
        else:
            depth = wall_overlaps_3d(a["x"], a["u"], a["length"], full.backend.walls, 1.0)
        assert (depth > 0.0).sum() >= 3
    for name in a:
        assert np.array_equal(a[name], b[name]), name


def test_a_closed_channel_stalls_instead_of_blowing_up():
    """A channel without open ends, with the linear law: the cells in its middle stop growing
    (f(p) = 0 where p >= p_stall), the median pressure and the largest overlap level off, and
    the colony grows ever more slowly (its growing cells are the ones near the two fronts).
    Measured (seed 1): N 23 -> 106, median p 129 -> 379, overlap 0.0045 -> 0.0108 d."""
    p_stall = 300.0
    cfg = load_config(None, {"run": {"seed": 1, "threads": 2}, "walls": {"kind": "channel", "width": 3.0},
                             "growth": {"pressure_law": "linear", "p_stall": p_stall}})
    sim = Simulation(cfg)
    alpha = cfg.growth.rate
    record = []
    for _ in range(12):
        n0, t0 = sim.n, sim.t
        sim.run(steps=700, progress=False)
        snap = sim.backend.snapshot(sim.state, ["pressure"])
        record.append((sim.n, math.log(sim.n / n0) / (sim.t - t0), float(np.median(snap["pressure"])),
                       float(np.mean(snap["pressure"] >= p_stall)), sim.stepper.last_overlap))
    n, rate, pmed, stalled, overlap = map(np.array, zip(*record))
    assert n[-1] > 60
    assert rate[-1] < 0.5 * alpha  # exponential growth would keep rate = alpha
    assert stalled[-1] > 0.3  # a stalled core
    # levelled off: the median cell sits near the stall pressure, the overlaps far below run.max_overlap
    assert 0.7 * p_stall < pmed[-4:].min() and pmed[-4:].max() < 1.6 * p_stall
    assert overlap[-4:].max() < 0.05 and overlap[-4:].max() < 1.3 * overlap[-4:].min()
