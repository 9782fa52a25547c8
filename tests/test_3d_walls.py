"""3D channels and wells: the cylinder primitive and the side planes against an
independent numpy law and the analytic Hertz rest, confinement in a well, channel exits
(removal, lineage, the compacted Verlet list, exact resume), seeds, refusals, and the
downstream analysis and commands on a 3D channel run. Small colonies (< 60 cells)."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from cli_helpers import assert_simulate_refuses, run_cli
from io_helpers import FrameRecorder, assert_exits_at_the_open_ends, assert_same_engine_state
from sessile import Colony, load_config
from sessile.analysis.channel import channel_alignment_in_time, channel_profiles, orientation_order
from sessile.engine.cpu3d.backend import CPU3DBackend, channel_walls, walls_from_config, well_walls
from sessile.errors import InputError
from sessile.io.trajectory import Trajectory, write_colony
from sessile.physics.contact3d import WALL_CYLINDER_INSIDE, WALL_PLANE, wall_overlaps_3d
from sessile.simulation import Simulation

#: the fitted default physics (config.py), with mu_cw = 0.8
from sessile.writers import TrajectoryOutput
FITTED = dict(diameter=1.0, density=1.0, stiffness=2e6, damping_normal=155.0, damping_tangential=471.0,
              friction_cell=0.824, friction_wall=0.8, drag=2.79)

CHANNEL_3D = {"kind": "channel", "width": 5.0, "length": 24.0}


def _config(walls, preset="thesis", **run):
    return load_config(preset=preset, overrides={"walls": walls, "run": {"dimensions": 3, "threads": 1, **run}})


def _backend(walls, *, gravity=0.0, **physics):
    params = dict(FITTED)
    params.update(physics)
    return CPU3DBackend(SimpleNamespace(**params), skin=0.5, threads=1, gravity=gravity, walls=walls)


def _load(backend, x, u, length, v=None, w=None):
    n = len(x)
    state = backend.allocate(max(n, 2))
    col = Colony(x=x, u=u, length=length, id=np.arange(n), parent=np.full(n, -1), l_split=np.full(n, 1e9),
                 birth_time=np.zeros(n), v=np.zeros((n, 3)) if v is None else v,
                 omega=np.zeros((n, 3)) if w is None else w)
    backend.load(state, col)
    backend.rebuild(state)
    return state


# ---------------------------------------------------------------- independent reference
def _hertz(overlap, vn, vt, m, k, gn, gt, mu):
    """Eqs 2.6-2.7 for arrays: F_n = max(0, k d^1.5 - gn m d v_n), F_t = -gt m d^0.5 v_t capped at mu F_n."""
    fn = np.maximum(0.0, k * overlap ** 1.5 - gn * m * overlap * vn)
    ft = -(gt * m * np.sqrt(overlap))[:, None] * vt
    size = np.linalg.norm(ft, axis=1)
    cap = mu * fn
    ft = np.where((size > cap)[:, None], ft * (cap / np.where(size > 0, size, 1.0))[:, None], ft)
    return fn, ft


def _cylinder_reference(x, u, h, v, w, m, centre, axis, radius, p):
    """Force and torque of the inside of a cylinder (point ``centre`` on the axis, unit
    ``axis``, radius R) on every rod, the deepest overlap of each, and the number of contacts
    at the Coulomb cap, in numpy: both end spheres (one when h = 0), overlap rho + d/2 - R
    with rho the distance of the sphere centre from the axis, normal towards the axis, force
    at the middle of the overlap."""
    n = len(x)
    F = np.zeros((n, 3))
    T = np.zeros((n, 3))
    depth = np.full(n, -np.inf)
    capped = 0
    d = p["diameter"]
    for sign in (-1.0, 1.0):
        c = x + sign * h[:, None] * u
        rel = c - centre
        radial = rel - np.outer(rel @ axis, axis)
        rho = np.linalg.norm(radial, axis=1)
        overlap = rho + 0.5 * d - radius
        if sign > 0:
            overlap = np.where(h > 0, overlap, -np.inf)  # a sphere (h = 0) is one contact
        depth = np.maximum(depth, overlap)
        on = np.flatnonzero(overlap > 0)
        if not on.size:
            continue
        normal = -radial[on] / rho[on, None]
        arm = c[on] - (0.5 * d - 0.5 * overlap[on])[:, None] * normal - x[on]
        vr = v[on] + np.cross(w[on], arm)
        vn = np.einsum("ij,ij->i", vr, normal)
        fn, ft = _hertz(overlap[on], vn, vr - vn[:, None] * normal, m[on], p["stiffness"], p["damping_normal"],
                        p["damping_tangential"], p["friction_wall"])
        capped += int(np.sum(np.isclose(np.linalg.norm(ft, axis=1), p["friction_wall"] * fn, rtol=1e-12) & (fn > 0)))
        f = fn[:, None] * normal + ft
        F[on] += f
        T[on] += np.cross(arm, f)
    return F, T, depth, capped


@pytest.mark.parametrize("axis", [(0.0, 0.0, 1.0), (0.6, 0.0, 0.8)], ids=["vertical", "tilted"])
def test_rod_cylinder_forces_and_overlaps_equal_an_independent_numpy_reference(axis):
    """120 rods (spheres among them) with random tilts, velocities and spins, near and across
    the inside of a cylinder of radius 6: the kernel's forces and torques equal the numpy law to
    1e-9 relative, and the overlaps of wall_overlaps_3d equal the reference's. The rods are
    strung out along the cylinder's axis, 12 d apart, so no two of them touch (the wall
    contacts do not depend on the position along the axis)."""
    rng = np.random.default_rng(7)
    n, radius = 120, 6.0
    e = np.asarray(axis) / np.linalg.norm(axis)
    centre = np.array([0.3, -0.2, 0.1])
    # two unit vectors normal to the axis
    b1 = np.cross(e, [0.0, 1.0, 0.0])
    b1 /= np.linalg.norm(b1)
    b2 = np.cross(e, b1)
    length = np.where(rng.random(n) < 0.15, 1.0, rng.uniform(1.5, 5.0, n))
    phi = rng.uniform(0, 2 * np.pi, n)
    rho = rng.uniform(radius - 2.5, radius - 0.3, n)
    x = (centre + 12.0 * np.arange(n)[:, None] * e + (rho * np.cos(phi))[:, None] * b1
         + (rho * np.sin(phi))[:, None] * b2)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    v = rng.normal(0, 1.5, (n, 3))
    w = rng.normal(0, 1.5, (n, 3))
    table = np.array([[WALL_CYLINDER_INSIDE, *centre, *(radius * e)]])
    law = {**FITTED, "stiffness": 2e3}  # soft enough for some contacts to slide at the Coulomb cap
    backend = _backend(table, drag=0.0, stiffness=law["stiffness"])
    state = _load(backend, x, u, length, v, w)
    max_overlap, _ = backend.compute_forces(state)
    a = backend.snapshot(state)
    r = state.rods
    F, T, depth, capped = _cylinder_reference(a["x"], a["u"], r.half[:n], a["v"], a["omega"], r.mass[:n], centre, e,
                                              radius, law)
    touching = depth > 0
    assert 30 < touching.sum() < n - 30  # contacts and free rods
    scale = np.abs(F).max()
    np.testing.assert_allclose(a["force"], F, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(a["torque"], T, rtol=0, atol=1e-9 * np.abs(T).max())
    assert np.all(a["force"][~touching] == 0.0)
    assert max_overlap == pytest.approx(depth.max(), rel=1e-12)
    np.testing.assert_allclose(wall_overlaps_3d(a["x"], a["u"], a["length"], table, 1.0), depth, rtol=0, atol=1e-12)
    assert 0 < capped < touching.sum()  # some contacts slide at the Coulomb cap, some stick


@pytest.mark.parametrize("side, length, spheres", [(-1, 3.0, 2), (1, 3.0, 2), (-1, 1.0, 1)])
def test_a_rod_pushed_onto_a_channel_side_wall_rests_at_the_hertz_overlap(side, length, spheres):
    """A rod lying along x next to the side wall y = side w/2 of a 3D channel (the table of
    channel_walls, the substrate far below, no gravity), pushed onto the wall by a constant
    force F (kicks of F dt/2m before and after each of the engine's steps, the splitting of
    its own forces). At rest the wall carries
    F over the rod's contact spheres (both ends of a flat rod, one for l = d), each k_n
    delta^(3/2) = F/n_s, so delta = (F/(n_s k_n))^(2/3); the push is normal to the wall, so
    the rod neither tilts nor turns."""
    width, load, k, dt = 6.0, 1000.0, 2e6, 5e-5
    expected = (load / (spheres * k)) ** (2.0 / 3.0)
    backend = _backend(channel_walls(width), drag=0.0, damping_normal=2e4, stiffness=k)
    y0 = side * (0.5 * width - 0.52)
    state = _load(backend, np.array([[0.0, y0, 5.0]]), np.array([[1.0, 0.0, 0.0]]), np.array([length]))
    backend.compute_forces(state)
    r = state.rods
    kick = side * 0.5 * dt * load / r.mass[0]  # the push, split as the engine's own kicks
    for _ in range(12000):
        r.vel[0, 1] += kick
        backend.step(state, dt, 1.0)
        r.vel[0, 1] += kick
    overlap = 0.5 - (0.5 * width - side * r.pos[0, 1])
    assert overlap == pytest.approx(expected, rel=1e-4)
    assert abs(r.vel[0, 1]) < 1e-6 and abs(r.force[0, 1] + side * load) < 1e-3 * load
    assert abs(r.axis[0, 1]) < 1e-9 and abs(r.axis[0, 2]) < 1e-9 and r.pos[0, 2] == 5.0


def test_the_3d_wall_tables_are_data():
    np.testing.assert_array_equal(channel_walls(6.0, 3.0), [
        [WALL_PLANE, 0, 0, 0, 0, 0, 1], [WALL_PLANE, 0, 0, 3, 0, 0, -1],  # substrate, top
        [WALL_PLANE, 0, -3, 0, 0, 1, 0], [WALL_PLANE, 0, 3, 0, 0, -1, 0]])  # the side walls
    np.testing.assert_array_equal(well_walls(5.0), [[WALL_PLANE, 0, 0, 0, 0, 0, 1],
                                                    [WALL_CYLINDER_INSIDE, 0, 0, 0, 0, 0, 5]])
    cfg = _config({"kind": "well", "radius": 5.0, "top": 2.5})
    np.testing.assert_array_equal(walls_from_config(cfg.walls), well_walls(5.0, 2.5))
    with pytest.raises(InputError, match="radius"):
        _backend([[WALL_CYLINDER_INSIDE, 0, 0, 0, 0, 0, 0.4]])
    with pytest.raises(InputError, match="wall kind"):
        _backend([[9.0, 0, 0, 0, 0, 0, 1.0]])  # (kind 2 is a pad)


def test_a_colony_growing_in_a_3d_well_never_leaves_it():
    """Grow a colony on the substrate in a well of radius R = 6 d (thesis preset) to N > 25:
    no centre lies beyond R, no axis end beyond R - d/2 + 0.05 d (the Hertz overlaps of the
    contacts), and the wall is reached (else the test could not fail)."""
    radius, tol = 6.0, 0.05
    sim = Simulation(_config({"kind": "well", "radius": radius}))
    deepest = -np.inf
    for _ in range(40):
        sim.run(steps=50, progress=False)
        s = sim.backend.snapshot(sim.state)
        assert np.hypot(s["x"][:, 0], s["x"][:, 1]).max() < radius
        h = 0.5 * (s["length"] - 1.0)
        ends = np.concatenate([s["x"] + h[:, None] * s["u"], s["x"] - h[:, None] * s["u"]])
        reach = np.hypot(ends[:, 0], ends[:, 1]).max()
        deepest = max(deepest, reach)
        assert reach <= radius - 0.5 + tol, (sim.step, reach)
        assert s["x"][:, 2].min() > 0.45  # and on the substrate
    assert deepest > radius - 0.5 - 0.02
    assert sim.n > 25


def _list_misses(sim) -> int:
    """Contacts (brute force, axis distance < d) that the Verlet list lacks."""
    a = sim.backend.snapshot(sim.state, ("x", "u", "length"))
    n = sim.n
    h = 0.5 * (a["length"] - 1.0)
    nl = sim.state.nlist
    missed = 0
    for i in range(n):
        listed = set(nl.nbr[i, : nl.count[i]].tolist())
        assert all(0 <= j < n for j in listed)
        for j in range(i + 1, n):
            if _segment_distance(a["x"][i], a["u"][i], h[i], a["x"][j], a["u"][j], h[j]) < 1.0 and j not in listed:
                missed += 1
    return missed


def _segment_distance(xi, ui, hi, xj, uj, hj):
    """Closest distance of two segments, by dense sampling refined with the exact clamp (numpy)."""
    s = np.linspace(-hi, hi, 41) if hi > 0 else np.zeros(1)
    p = xi + s[:, None] * ui
    t = np.clip((p - xj) @ uj, -hj, hj)
    q = xj + t[:, None] * uj
    k = int(np.argmin(np.linalg.norm(p - q, axis=1)))
    # refine: alternate projections from the best sample
    si, tj = s[k], t[k]
    for _ in range(50):
        si = float(np.clip((xj + tj * uj - xi) @ ui, -hi, hi))
        tj = float(np.clip((xi + si * ui - xj) @ uj, -hj, hj))
    return float(np.linalg.norm(xi + si * ui - xj - tj * uj))


def test_a_3d_channel_removes_the_cells_leaving_its_ends_and_the_list_stays_valid():
    """Cells whose centre crosses |x| = L/2 go at the step they cross, recorded with that step's
    time; none is ever seen beyond the ends; after every removal the compacted Verlet list still
    holds every contact and only live slots."""
    cfg = _config({**CHANNEL_3D, "top": 2.0})
    sim = Simulation(cfg)
    rec = FrameRecorder(interval=cfg.run.dt)  # a frame after every step
    sim.attach(rec)
    half = 0.5 * CHANNEL_3D["length"]
    checked = 0
    for _ in range(50):
        before = sim.exited
        sim.run(steps=50, progress=False)
        if sim.exited > before:
            assert _list_misses(sim) == 0
            checked += 1
    assert checked >= 3
    assert len(rec.exits) == sim.exited > 10
    assert_exits_at_the_open_ends(rec, cfg.run.dt, half, 0.1, sim.step)
    for frame in rec.frames.values():
        assert all(abs(x) <= half and abs(y) < 2.5 for x, y, _ in frame.values())


def test_a_3d_channel_run_records_exits_and_accounts_for_every_cell(tmp_path):
    cfg = _config({**CHANNEL_3D, "top": 2.0})
    sim = Simulation(cfg)
    sim.attach(TrajectoryOutput(tmp_path / "ch3.h5", interval=0.1))
    sim.run(steps=2500, progress=False)
    with Trajectory(tmp_path / "ch3.h5") as traj:
        assert traj.dim == 3
        lin = traj.lineage().set_index("id")
        last = traj.frame(-1)
    exited = lin["exit_time"].notna()
    divided = lin["division_time"].notna()
    assert exited.sum() == sim.exited > 10
    # the cells in the last frame are those born (the two seeds and every daughter) that neither
    # divided nor left
    assert last.n == len(lin) - divided.sum() - exited.sum()
    assert sorted(lin.index[~divided & ~exited]) == sorted(last.id.tolist())
    assert not (divided & exited).any()
    assert (lin.loc[exited, "exit_time"] >= lin.loc[exited, "birth_time"]).all()
    assert (lin.loc[exited, "exit_time"] <= last.t).all()


def test_a_resumed_3d_channel_run_with_exits_equals_a_straight_one_bit_for_bit(tmp_path):
    cfg = _config({**CHANNEL_3D, "top": 2.0})
    total, first = 2800, 2233  # off the frame schedule; exits before and after the break
    full = Simulation(cfg)
    full.attach(TrajectoryOutput(tmp_path / "full.h5", interval=0.1))
    full.run(steps=total, progress=False)
    part = Simulation(cfg)
    part.attach(TrajectoryOutput(tmp_path / "part.h5", interval=0.1))
    part.run(steps=first, progress=False)
    assert part.exited > 0
    resumed = Simulation.resume(tmp_path / "part.h5")
    resumed.attach(TrajectoryOutput(tmp_path / "part.h5", interval=0.1, resume=True))
    resumed.run(steps=total - first, progress=False)
    assert resumed.exited > 0
    assert_same_engine_state(full, resumed)
    with Trajectory(tmp_path / "full.h5") as f1, Trajectory(tmp_path / "part.h5") as f2:
        l1, l2 = f1.lineage(), f2.lineage()
        assert l1["exit_time"].notna().sum() == full.exited
        assert l1.equals(l2)
        np.testing.assert_array_equal(f1.extra(-1, "q"), f2.extra(-1, "q"))


def test_the_seeds_are_laid_flat_between_the_side_walls_of_a_narrow_3d_channel():
    cfg = _config({"kind": "channel", "width": 1.6})
    sim = Simulation(cfg)
    s = sim.backend.snapshot(sim.state)
    assert np.all(np.abs(s["u"][:, 1]) < 0.3)  # along the channel, the only way they fit
    assert np.all(np.abs(s["u"][:, 2]) < 1e-15) and np.all(np.abs(s["x"][:, 2] - 0.5) < 1e-3)  # flat, resting
    sides = walls_from_config(cfg.walls)[1:]  # (the substrate carries them at its rest overlap)
    assert np.all(wall_overlaps_3d(s["x"], s["u"], s["length"], sides, 1.0) <= 0.0)


@pytest.mark.parametrize("toml, fragments", [
    ('[run]\ndimensions = 3\n[walls]\nkind = "channel"\nwidth = 1.0\n', ["walls.width = 1", "not wider than one cell"]),
    ('[run]\ndimensions = 3\n[walls]\nkind = "channel"\nwidth = 0.5\ntop = 3\n', ["walls.width = 0.5"]),
    ('[run]\ndimensions = 3\n[walls]\nkind = "well"\nradius = 1.5\n', ["walls.radius = 1.5", "intersects the seed"]),
    ('[run]\ndimensions = 3\n[walls]\nkind = "well"\nradius = 6\ntop = 0.8\n', ["walls.top = 0.8"]),
    ('[walls]\nkind = "channel"\nwidth = 6\ntop = 3\n', ["walls.top = 3", "run.dimensions = 3"]),
    ('[run]\ndimensions = 3\n[walls]\nkind = "none"\ntop = 3\n', ["walls", "top = 3 is for kind"]),
])
def test_bad_3d_walls_are_one_line_and_exit_2(tmp_path, capsys, toml, fragments):
    assert_simulate_refuses(tmp_path, capsys, toml, *fragments)


@pytest.mark.parametrize("walls, x, fragment", [
    ({"kind": "channel", "width": 4.0}, [0.0, 1.9, 0.5], "walls.width = 4: the channel's wall intersects"),
    ({"kind": "well", "radius": 4.0}, [3.0, 0.0, 0.5], "walls.radius = 4: the well's wall intersects"),
    ({"kind": "channel", "width": 4.0}, [0.0, 0.0, 0.2], "the substrate z = 0 cuts"),
    ({"kind": "well", "radius": 4.0, "top": 1.5}, [0.0, 0.0, 1.2], "walls.top = 1.5"),
])
def test_a_3d_seed_file_crossing_a_side_wall_is_refused(tmp_path, walls, x, fragment):
    seed = tmp_path / "seed.h5"
    write_colony(seed, Colony(x=[x], u=[[1.0, 0.0, 0.0]], length=[3.0]))
    cfg = load_config(preset="thesis", overrides={"walls": walls, "run": {"dimensions": 3},
                                                  "seed": {"kind": "file", "file": str(seed)}})
    with pytest.raises(InputError, match=fragment):
        Simulation(cfg)


def test_channel_measures_of_3d_frames_project_onto_the_substrate():
    """A flat 3D colony gives its 2D values exactly; a tilted cell counts by its azimuth, and
    its tilt is reported on its own."""
    rng = np.random.default_rng(1)
    theta = rng.uniform(0, np.pi, 40)
    u2 = np.column_stack([np.cos(theta), np.sin(theta)])
    x2 = np.column_stack([rng.uniform(-10, 10, 40), rng.uniform(-2, 2, 40)])
    flat = SimpleNamespace(x=np.column_stack([x2, np.full(40, 0.5)]), u=np.column_stack([u2, np.zeros(40)]),
                           length=np.full(40, 3.0), t=1.0)
    plane = SimpleNamespace(x=x2, u=u2, length=np.full(40, 3.0), t=1.0)
    o3, o2 = orientation_order(flat.u), orientation_order(plane.u)
    assert o3.pop("tilt_deg") == 0.0 and o3 == o2
    p3, p2 = channel_profiles(flat, 5.0, 20.0, bins_along=4, bins_across=2), channel_profiles(plane, 5.0, 20.0,
                                                                                              bins_along=4,
                                                                                              bins_across=2)
    assert p3.drop(columns="tilt_deg").equals(p2)
    t3, t2 = channel_alignment_in_time([flat], 5.0, 20.0), channel_alignment_in_time([plane], 5.0, 20.0)
    assert t3.drop(columns="tilt_deg").equals(t2)
    # cells along x tilted by 30 degrees out of the plane: along the channel, tilt 30
    tilted = np.tile([math.cos(math.radians(30)), 0.0, math.sin(math.radians(30))], (5, 1))
    o = orientation_order(tilted)
    assert o["S_axis"] == pytest.approx(1.0) and o["tilt_deg"] == pytest.approx(30.0)
    across = np.tile([0.0, math.cos(0.4), math.sin(0.4)], (5, 1))
    assert orientation_order(across)["S_axis"] == pytest.approx(-1.0)


def test_simulate_analyze_render_and_info_run_on_a_3d_channel(tmp_path, capsys):
    path = tmp_path / "c.toml"
    path.write_text('preset = "thesis"\n[run]\ndimensions = 3\nthreads = 1\nframe_interval = 0.5\n'
                    '[walls]\nkind = "channel"\nwidth = 5\nlength = 24\ntop = 2\n')
    out = tmp_path / "c.h5"
    code, text, err = run_cli(capsys, "simulate", path, "--out", out, "--steps", "2500", "-q")
    assert code == 0, err
    with Trajectory(out) as traj:
        left = int(traj.lineage()["exit_time"].notna().sum())
        frames = list(traj)
        profiles = channel_profiles(traj.frame(-1), 5.0, 24.0, bins_along=4, bins_across=2)
    assert left > 10 and f"; {left} cells left the channel" in text
    table = channel_alignment_in_time(frames, 5.0, 24.0)
    assert len(table) == len(frames) and table["S_axis"].between(-1, 1).all() and "tilt_deg" in table
    assert profiles["n"].sum() == 2 * frames[-1].n  # every cell in one bin along and one across
    code, _, err = run_cli(capsys, "analyze", out, "--out", tmp_path / "an", "--repeats", 1)
    assert code == 0, err
    code, _, err = run_cli(capsys, "render", out, "--out", tmp_path / "r.png")
    assert code == 0, err
    assert (tmp_path / "r.png").stat().st_size > 1000
    code, text, err = run_cli(capsys, "info", out)
    assert code == 0 and "3D" in text, err
