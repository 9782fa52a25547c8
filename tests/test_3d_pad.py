"""The soft agarose pad (3D, ``walls.pad``): its Hertz stiffness from the Young's moduli against an
independent NumPy computation, the force on a rod pressed into it, no force on a flat cell of the
first layer, a lifted rod pushed back down, its own friction, a bit-exact resume under it, and the
bad inputs (one line, exit 2)."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from sessile import Colony
from sessile.config import PAD_MODULUS, load_config
from sessile.engine.cpu3d.backend import CPU3DBackend, pad_wall, substrate_walls, walls_from_config
from sessile.io.trajectory import write_colony
from sessile.physics import bodies
from sessile.physics.contact3d import WALL_PAD, wall_overlaps_3d
from sessile.physics.walls import CELL_POISSON, PAD_POISSON, cell_modulus, pad_stiffness
from sessile.simulation import Simulation
from sessile.writers import TrajectoryOutput

from cli_helpers import assert_simulate_refuses

#: the fitted default physics of config.py (drag 4.98, mu_cc 0.0297), mu_cw = 0.8
PHYSICS = dict(diameter=1.0, density=1.0, stiffness=2e6, damping_normal=44.6, damping_tangential=340.0,
               friction_cell=0.0297, friction_wall=0.8, drag=4.98)


def _hertz_sphere_on_half_space(e_cell, nu_cell, e_pad, nu_pad, radius):
    """Hertz's F / delta^(3/2) for an elastic sphere of radius R on an elastic half-space
    (Johnson, Contact Mechanics, eq 4.22): (4/3) E* R^(1/2), 1/E* = (1 - nu1^2)/E1 + (1 - nu2^2)/E2."""
    e_star = 1.0 / ((1.0 - nu_cell ** 2) / e_cell + (1.0 - nu_pad ** 2) / e_pad)
    return 4.0 / 3.0 * e_star * np.sqrt(radius)


def _hertz_two_spheres(e_cell, nu_cell, r1, r2):
    """Hertz's F / delta^(3/2) for two equal elastic spheres: (4/3) E* R_eff^(1/2), R_eff = R1 R2/(R1 + R2)."""
    e_star = 1.0 / (2.0 * (1.0 - nu_cell ** 2) / e_cell)
    return 4.0 / 3.0 * e_star * np.sqrt(r1 * r2 / (r1 + r2))


def _pad_rod(x, u, *, pad_height=1.0, modulus=PAD_MODULUS, friction=None, v=(0.0, 0.0, 0.0), gravity=0.0,
             length=3.0, **physics):
    params = dict(PHYSICS)
    params.update(physics)
    mu = params["friction_wall"] if friction is None else friction
    k_pad = pad_stiffness(modulus, params["stiffness"], params["diameter"])
    table = np.vstack([substrate_walls(), pad_wall(pad_height, k_pad, mu)])
    backend = CPU3DBackend(SimpleNamespace(**params), skin=0.5, threads=1, gravity=gravity, walls=table)
    state = backend.allocate(4)
    u = np.asarray(u, float)
    col = Colony(x=[x], u=[u / np.linalg.norm(u)], length=[length], id=[0], parent=[-1], l_split=[1e9],
                 birth_time=[0.0], v=[v], omega=[(0.0, 0.0, 0.0)])
    backend.load(state, col)
    backend.rebuild(state)
    backend.compute_forces(state)
    return backend, state, k_pad


# ----------------------------------------------------------------------------- the stiffness
def test_cell_modulus_gives_back_the_cells_k_n_in_a_two_sphere_hertz_contact():
    for k_n, d in ((2e6, 1.0), (3e4, 0.8)):
        e_cell = cell_modulus(k_n, d)
        assert _hertz_two_spheres(e_cell, CELL_POISSON, d / 2, d / 2) == pytest.approx(k_n, rel=1e-14)


@pytest.mark.parametrize("modulus", [1e2, PAD_MODULUS, 1e7, 1e12])
def test_pad_stiffness_is_hertz_of_a_sphere_on_a_half_space(modulus):
    e_cell = cell_modulus(2e6, 1.0)
    expected = _hertz_sphere_on_half_space(e_cell, CELL_POISSON, modulus, PAD_POISSON, 0.5)
    assert pad_stiffness(modulus, 2e6, 1.0) == pytest.approx(expected, rel=1e-14)
    # a pad much softer than the cells deforms alone: k_pad -> (4/3) E_p/(1 - nu_p^2) (d/2)^(1/2)
    soft = 4.0 / 3.0 * modulus / (1.0 - PAD_POISSON ** 2) * math.sqrt(0.5)
    if modulus <= 1e4:
        assert pad_stiffness(modulus, 2e6, 1.0) == pytest.approx(soft, rel=3e-3)
    assert pad_stiffness(modulus, 2e6, 1.0) < soft


def test_the_default_pad_row_follows_the_substrate_with_the_configs_stiffness_and_friction():
    cfg = load_config(overrides={"run": {"dimensions": 3}, "walls": {"kind": "well", "radius": 6.0, "pad": True},
                                 "physics": {"friction_wall": 0.3}})
    table = walls_from_config(cfg.walls, cfg.engine_physics())
    assert table.shape == (3, 7) and table[1, 0] == WALL_PAD and table[2, 0] != WALL_PAD
    assert table[1, 1] == 1.0  # one diameter: the pad lies on the monolayer
    assert table[1, 2] == pad_stiffness(cfg.walls.pad_modulus, 2e6, 1.0) and table[1, 3] == 0.3
    own = load_config(overrides={"run": {"dimensions": 3}, "walls": {"kind": "substrate", "pad": True,
                                                                     "pad_friction": 0.05, "pad_height": 1.5}})
    row = walls_from_config(own.walls, own.engine_physics())[1]
    assert row[1] == 1.5 and row[3] == 0.05
    backend = CPU3DBackend(own.engine_physics(), skin=0.5, threads=1)
    np.testing.assert_array_equal(backend.walls, walls_from_config(own.walls, own.engine_physics()))


# ----------------------------------------------------------------------------- the force
@pytest.mark.parametrize("delta", [1e-3, 0.05, 0.2])
def test_a_flat_rod_pressed_into_the_pad_feels_two_hertz_contacts(delta):
    """Clear of the substrate, at rest, no gravity: F = -2 k_pad delta^(3/2) e_z on both end spheres."""
    h_pad = 1.3
    z = h_pad - 0.5 + delta
    backend, state, _ = _pad_rod([0.4, -0.2, z], [math.cos(0.7), math.sin(0.7), 0.0], pad_height=h_pad)
    a = backend.snapshot(state)
    k_ref = _hertz_sphere_on_half_space(cell_modulus(2e6, 1.0), CELL_POISSON, PAD_MODULUS, PAD_POISSON, 0.5)
    np.testing.assert_allclose(a["force"][0], [0.0, 0.0, -2.0 * k_ref * delta ** 1.5], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a["torque"][0], 0.0, atol=1e-9 * k_ref * delta ** 1.5)
    # the pad's indentation is not a cell overlap: the blow-up test does not see it
    assert backend.compute_forces(state)[0] == 0.0


def test_a_tilted_rod_touches_the_pad_with_its_upper_end_and_is_turned_down():
    h_pad, theta, length = 1.75, 0.4, 3.0
    half = 0.5 * (length - 1.0)
    u = np.array([math.cos(theta), 0.0, math.sin(theta)])
    x = np.array([0.0, 0.0, 1.0])
    backend, state, _ = _pad_rod(x, u, pad_height=h_pad, length=length)
    a = backend.snapshot(state)
    top_end = x + half * u
    delta = 0.5 - (h_pad - top_end[2])
    assert 0.0 < delta < 0.2 and x[2] - half * u[2] > 0.5  # the lower end clears the substrate
    k_ref = _hertz_sphere_on_half_space(cell_modulus(2e6, 1.0), CELL_POISSON, PAD_MODULUS, PAD_POISSON, 0.5)
    f = np.array([0.0, 0.0, -k_ref * delta ** 1.5])
    arm = top_end + (0.5 - 0.5 * delta) * np.array([0.0, 0.0, 1.0]) - x  # the middle of the overlap
    np.testing.assert_allclose(a["force"][0], f, rtol=1e-12)
    np.testing.assert_allclose(a["torque"][0], np.cross(arm, f), rtol=1e-12, atol=1e-12)
    assert a["torque"][0][1] > 0.0  # about +y: the raised end is turned down
    depth = wall_overlaps_3d(x[None], u[None], [length], backend.walls[1], 1.0)
    assert depth[0] == pytest.approx(delta, rel=1e-12)


def test_a_rod_sliding_under_the_pad_feels_the_pads_own_coulomb_friction():
    delta, mu_pad = 0.05, 0.3
    v = (3.0, 0.0, 0.0)  # the tangential damping gamma_t m delta^(1/2) |v| exceeds the cap mu F_n
    backend, state, k_pad = _pad_rod([0.0, 0.0, 1.0 - 0.5 + delta], [0.0, 1.0, 0.0], friction=mu_pad, v=v,
                                     pad_height=1.0)
    a = backend.snapshot(state)
    fn = 2.0 * k_pad * delta ** 1.5
    drag = PHYSICS["drag"] * bodies.mass(3.0, 1.0, 1.0) * v[0]
    assert a["force"][0][0] == pytest.approx(-mu_pad * fn - drag, rel=1e-12)
    assert a["force"][0][2] == pytest.approx(-fn, rel=1e-12)  # v_n = 0: no normal damping


def test_a_flat_cell_of_the_first_layer_feels_no_pad():
    """At rest on the substrate (z = d/2 minus its Hertz sag) under the pad at one diameter: the
    forces are those without the pad, bit for bit."""
    sag = (0.5 * bodies.mass(3.0, 1.0, 1.0) / 2e6) ** (2.0 / 3.0)
    x, u = [1.0, 2.0, 0.5 - sag], [math.cos(1.1), math.sin(1.1), 0.0]
    with_pad, s1, _ = _pad_rod(x, u, gravity=1.0)
    bare = CPU3DBackend(SimpleNamespace(**PHYSICS), skin=0.5, threads=1, gravity=1.0, walls=substrate_walls())
    s2 = bare.allocate(4)
    bare.load(s2, Colony(x=[x], u=[u], length=[3.0], id=[0], parent=[-1], l_split=[1e9], birth_time=[0.0]))
    bare.rebuild(s2)
    bare.compute_forces(s2)
    a, b = with_pad.snapshot(s1), bare.snapshot(s2)
    assert np.array_equal(a["force"], b["force"]) and np.array_equal(a["torque"], b["torque"])
    assert np.abs(a["force"]).max() < 1e-6  # the weight is carried by the substrate
    assert wall_overlaps_3d(a["x"], a["u"], a["length"], with_pad.walls[1], 1.0)[0] == pytest.approx(-sag)


def test_a_rod_pushed_up_into_the_pad_comes_back_down_to_the_first_layer():
    """Lifted 0.3 d into the pad (its top at 1.3 d under the pad at 1 d), under gravity: the pad
    pushes it down, it comes to rest flat on the substrate, and the pad's force vanishes."""
    backend, state, _ = _pad_rod([0.0, 0.0, 0.8], [1.0, 0.0, 0.0], gravity=1.0)
    assert backend.snapshot(state)["force"][0][2] < -100.0  # the pad pushes down hard
    lowest = math.inf
    for _ in range(6000):
        rep = backend.step(state, 1e-3, 1.0)
        assert rep.finite
        lowest = min(lowest, float(backend.snapshot(state, ("x",))["x"][0, 2]))
    a = backend.snapshot(state)
    sag = (0.5 * bodies.mass(3.0, 1.0, 1.0) / 2e6) ** (2.0 / 3.0)
    assert a["x"][0, 2] == pytest.approx(0.5 - sag, abs=1e-6) and lowest > 0.45
    assert np.abs(a["v"]).max() < 1e-5 and abs(a["u"][0, 2]) < 1e-6
    assert wall_overlaps_3d(a["x"], a["u"], a["length"], backend.walls[1], 1.0)[0] < 0.0


# ----------------------------------------------------------------------------- runs
def test_a_run_under_the_pad_resumes_bit_exact(tmp_path):
    """A cell resting on two others presses into a pad at 1.8 d from the start; a resume from a
    middle frame equals the straight run bit for bit (the pad is config, stored with the run)."""
    z = 0.5 - 1e-4
    seed = Colony(x=[[0.0, -0.5, z], [0.0, 0.5, z], [0.0, 0.0, z + 0.87]], u=[[1.0, 0, 0]] * 3,
                  length=[3.0, 3.0, 3.0], l_split=[5.0, 5.2, 5.4])
    write_colony(tmp_path / "stack.h5", seed)
    cfg = load_config(overrides={
        "run": {"dimensions": 3, "seed": 1, "threads": 1},
        "walls": {"kind": "substrate", "pad": True, "pad_height": 1.8},
        "seed": {"kind": "file", "file": str(tmp_path / "stack.h5")}})
    path = tmp_path / "pad.h5"
    sim = Simulation(cfg)
    table = sim.backend.walls
    assert table[1, 0] == WALL_PAD and sim.backend.snapshot(sim.state)["force"][2][2] < 0.0  # pressed down
    sim.attach(TrajectoryOutput(path, interval=0.1))
    sim.run(steps=450, progress=False)
    resumed = Simulation.resume(path)
    assert resumed.config.walls.pad and np.array_equal(resumed.backend.walls, table)
    done = resumed.step
    resumed.run(steps=300, progress=False)
    straight = Simulation(cfg)
    straight.run(steps=done + 300, progress=False)
    a, b = resumed.colony(), straight.colony()
    assert a.n == b.n and done < resumed.step
    for f in ("x", "u", "v", "omega", "length", "id"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f


# ----------------------------------------------------------------------------- bad input
BAD = {
    "pad_2d": ('[walls]\nkind = "channel"\nwidth = 10.0\npad = true\n', "walls.pad = true needs run.dimensions = 3"),
    "modulus_zero": ('[run]\ndimensions = 3\n[walls]\nkind = "substrate"\npad = true\npad_modulus = 0.0\n',
                     "walls.pad_modulus"),
    "modulus_negative": ('[run]\ndimensions = 3\n[walls]\nkind = "substrate"\npad = true\npad_modulus = -5e3\n',
                         "walls.pad_modulus"),
    "kind_none": ('[run]\ndimensions = 3\n[physics]\ngravity = 0.0\n[walls]\npad = true\n',
                  "pad = true is for kind = 'substrate', 'channel' or 'well', not kind = 'none'"),
    "with_top": ('[run]\ndimensions = 3\n[walls]\nkind = "substrate"\npad = true\ntop = 3.0\n',
                 "pad = true with top = 3"),
    "low_pad": ('[run]\ndimensions = 3\n[walls]\nkind = "substrate"\npad = true\npad_height = 0.8\n',
                "walls.pad_height = 0.8"),
    "cuda": ('[run]\ndimensions = 3\nbackend = "cuda"\n[walls]\nkind = "substrate"\npad = true\n',
             "run.backend = 'cuda'"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_pad_input_is_one_line_exit_2(tmp_path, capsys, case):
    text, fragment = BAD[case]
    assert_simulate_refuses(tmp_path, capsys, text, fragment)


def test_the_extrusion_benchmark_runs_under_the_pad_and_the_pad_delays_the_extrusion():
    from bench_helpers import load_benchmark

    bench = load_benchmark("bench_extrusion")
    bare = bench.first_extrusion("default", 0.8, 1.0, None, None, 0, 1000, 1)
    padded = bench.first_extrusion("default", 0.8, 1.0, None, None, 0, 1000, 1, pad=True)
    # seed 0 (docs/model.md, "The soft agarose pad"): without the pad at N = 15, under it at a few hundred
    assert bare["n"] is not None and padded["n"] is not None and 100 < padded["n"] <= 500
    assert padded["n"] > 5 * bare["n"]
    (row,) = bench.main(["--smoke", "--pad", "--pad-modulus", "1e3"])
    assert row["pad"] is True and row["pad_modulus"] == 1e3 and row["friction_wall"] == 0.8


def test_a_seed_file_cell_above_the_pad_names_the_pad_height(tmp_path, capsys):
    z = 0.5 - 1e-4
    seed = Colony(x=[[0.0, 0.0, z], [0.0, 3.0, z + 0.3]], u=[[1.0, 0, 0]] * 2, length=[3.0, 3.0])
    write_colony(tmp_path / "seed.h5", seed)
    text = ('[run]\ndimensions = 3\n[walls]\nkind = "substrate"\npad = true\n'
            f'[seed]\nkind = "file"\nfile = "{tmp_path / "seed.h5"}"\n')
    assert_simulate_refuses(tmp_path, capsys, text, "walls.pad_height = 1", "overlap 0.3")
