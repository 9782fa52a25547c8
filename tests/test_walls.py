"""Walls in the 2D engine: the rod-wall law against analytic cases and an O(N) numpy reference,
wall primitives as data, a colony confined by a well, the never-miss list in a channel."""
import math

import numpy as np
import pytest

from reference.naive_engine import brute_force_pairs
from sessile import Colony, load_config
from sessile.physics import walls as W
from sessile.simulation import Simulation

STILL = {"growth": {"rate": 1e-12}}  # growth switched off (rate must be > 0)


def _sim(colony, walls, **sections):
    over = {"growth": dict(STILL["growth"]), "walls": walls, "run": {"threads": 1}}
    for section, values in sections.items():
        over.setdefault(section, {}).update(values)
    return Simulation(load_config(preset="thesis", overrides=over), colony=colony)


def _integrate(sim, external, dt, steps, record=None):
    """Velocity Verlet of the rods under the engine's forces (walls included, via
    ``backend.compute_forces``) plus a constant ``external`` force (N, 2), in numpy: the test
    supplies the load the engine has no field for. ``record(step)`` is called after each step."""
    s, b = sim.state, sim.backend
    n = s.n
    r = s.rods
    b.compute_forces(s)
    for k in range(steps):
        r.vel[:n] += 0.5 * dt * (r.force[:n] + external) / r.mass[:n, None]
        r.omega[:n] += 0.5 * dt * r.torque[:n] / r.inertia[:n]
        r.pos[:n] += dt * r.vel[:n]
        r.theta[:n] += dt * r.omega[:n]
        r.axis[:n] = np.column_stack([np.cos(r.theta[:n]), np.sin(r.theta[:n])])
        b.compute_forces(s)
        r.vel[:n] += 0.5 * dt * (r.force[:n] + external) / r.mass[:n, None]
        r.omega[:n] += 0.5 * dt * r.torque[:n] / r.inertia[:n]
        if record is not None:
            record(k)


def _rod(x, y, theta, length, v=(0.0, 0.0)):
    return Colony(x=np.array([[x, y]]), u=np.array([[math.cos(theta), math.sin(theta)]]),
                  length=np.array([length]), v=np.array([v], dtype=float))


@pytest.mark.parametrize("length, spheres", [(1.0, 1), (3.0, 2)])
def test_a_rod_pressed_against_a_wall_comes_to_rest_at_the_hertz_overlap(length, spheres):
    """A rod lying flat on the wall y = -w/2 of a channel, pushed onto it by a constant force F.

    At rest the wall carries F, split over the rod's contact spheres (one for a sphere,
    l = d; both ends for a flat rod): each holds F/n_s = k_n delta^(3/2) (eq 2.6 with
    v_n = 0), so delta = (F / (n_s k_n))^(2/3). The damping gamma_n m delta v_n removes the
    approach's energy; the test needs no knowledge of it beyond that the rod settles.
    """
    width, load, k = 6.0, 1000.0, 2e6
    expected = (load / (spheres * k)) ** (2.0 / 3.0)
    # released at rest 0.02 d above the wall; a strong normal damping (amplitude decay time
    # 2 / (gamma_n delta) ~ 0.016) lets it settle within the run
    sim = _sim(_rod(0.0, -width / 2 + 0.52, 0.0, length), {"kind": "channel", "width": width},
               physics={"drag": 0.0, "damping_normal": 2e4, "stiffness": k})
    _integrate(sim, np.array([[0.0, -load]]), 5e-5, 12000)
    r = sim.state.rods
    overlap = 0.5 - (r.pos[0, 1] + width / 2)  # the lowest axis point is the centre: the rod is flat
    assert overlap == pytest.approx(expected, rel=1e-4)
    assert abs(r.vel[0, 1]) < 1e-6 and abs(r.force[0, 1] - load) < 1e-3 * load
    assert abs(r.theta[0]) < 1e-9  # symmetric: no tilt


def test_a_rod_sliding_along_a_wall_decelerates_at_the_friction_cap():
    """A flat rod (l = 3) pressed onto the wall y = -w/2 by F_n slides along it at speed v.

    While the tangential damping gamma_t m delta^(1/2) v exceeds the Coulomb cap, the wall's
    tangential force is exactly mu_cw times the normal force on each sphere, and the normal
    forces add up to F_n once the approach has settled (no motion across the wall): the rod
    decelerates at a = mu_cw F_n / m (drag off). Measured between v = 60 and v = 30, well
    inside the capped regime (the cap binds above v ~ 14 here).
    """
    width, load, mu = 6.0, 1000.0, 0.8
    k = 2e6
    delta = (load / (2 * k)) ** (2.0 / 3.0)
    # a strong normal damping keeps the rod from bouncing on its two contacts (the thesis's
    # gamma_n lets the pitching that friction excites ring for the whole run, and the normal
    # force averaged over a few periods then differs from F_n by ~5 %)
    sim = _sim(_rod(0.0, -width / 2 + 0.5 - delta, 0.0, 3.0, v=(80.0, 0.0)), {"kind": "channel", "width": width},
               physics={"drag": 0.0, "friction_wall": mu, "damping_normal": 2e4})
    m = float(sim.state.rods.mass[0])
    times, speeds = [], []
    dt = 2e-5
    _integrate(sim, np.array([[0.0, -load]]), dt, 7000,
               record=lambda k: (times.append((k + 1) * dt), speeds.append(sim.state.rods.vel[0, 0])))
    times, speeds = np.array(times), np.array(speeds)
    window = (speeds < 60.0) & (speeds > 30.0)
    assert window.sum() > 500
    slope = np.polyfit(times[window], speeds[window], 1)[0]
    assert slope == pytest.approx(-mu * load / m, rel=2e-3)
    assert sim.state.rods.vel[0, 0] < 30.0  # it did slow down through the window
    # friction off: no deceleration at all (the test can tell the cap from nothing)
    sim0 = _sim(_rod(0.0, -width / 2 + 0.5 - delta, 0.0, 3.0, v=(80.0, 0.0)), {"kind": "channel", "width": width},
                physics={"drag": 0.0, "friction_wall": 0.0, "damping_normal": 2e4})
    _integrate(sim0, np.array([[0.0, -load]]), dt, 500)
    assert sim0.state.rods.vel[0, 0] == pytest.approx(80.0, rel=1e-9)


def _reference_wall_forces(x, u, length, v, omega, mass, table, law):
    """O(N) numpy reference of the rod-wall law, written from docs/model.md ("Walls and
    channels") and thesis eqs 2.5-2.7 without the engine's scalar code: for each wall and
    each contact sphere (both axis ends for lines and the inside of circles, the axis point
    nearest the centre for a pillar) the overlap, the normal towards the cell, the contact
    point c - (d/2 - delta/2) n, its velocity v + omega x a, the clamped Hertz force with
    normal damping, tangential damping capped at mu_cw F_n. Returns (force (N, 2), torque (N,))."""
    d, kn, gn, gt, mu = law
    h = 0.5 * (length - d)
    force = np.zeros((len(x), 2))
    torque = np.zeros(len(x))
    for wall in table:
        kind = wall[0]
        if kind == W.CIRCLE_OUTSIDE:
            s = np.clip(((wall[1:3] - x) * u).sum(1), -h, h)
            spheres = [x + s[:, None] * u]
        else:
            # both ends; a sphere (h = 0) has one
            spheres = [x - h[:, None] * u, np.where((h > 0)[:, None], x + h[:, None] * u, np.nan)]
        for c in spheres:
            if kind == W.LINE:
                nrm = np.broadcast_to(wall[3:5], c.shape)
                delta = d / 2 - ((c - wall[1:3]) * nrm).sum(1)
            else:
                rel = c - wall[1:3]
                dist = np.hypot(rel[:, 0], rel[:, 1])
                e = rel / dist[:, None]
                if kind == W.CIRCLE_INSIDE:
                    nrm, delta = -e, dist + d / 2 - wall[3]
                else:
                    nrm, delta = e, wall[3] + d / 2 - dist
            on = np.nan_to_num(delta, nan=-1.0) > 0
            if not on.any():
                continue
            dl, nn, cc = delta[on], nrm[on], c[on]
            a = cc - (d / 2 - dl / 2)[:, None] * nn - x[on]
            w = omega[on]
            vel = v[on] + np.column_stack([-w * a[:, 1], w * a[:, 0]])
            vn = (vel * nn).sum(1)
            vt = vel - vn[:, None] * nn
            fn = np.maximum(kn * dl ** 1.5 - gn * mass[on] * dl * vn, 0.0)
            ft = -gt * mass[on, None] * np.sqrt(dl)[:, None] * vt
            mag = np.hypot(ft[:, 0], ft[:, 1])
            cap = mu * fn
            scale = np.where(mag > cap, cap / np.where(mag > 0, mag, 1.0), 1.0)
            f = fn[:, None] * nn + ft * scale[:, None]
            np.add.at(force, np.flatnonzero(on), f)
            np.add.at(torque, np.flatnonzero(on), a[:, 0] * f[:, 1] - a[:, 1] * f[:, 0])
    return force, torque


def _engine_forces(cfg, colony, table=None):
    """Forces and torques of the CPU backend on ``colony`` (slots in colony order)."""
    from sessile.engine.cpu.backend import CPUBackend

    b = CPUBackend(cfg.engine_physics(), skin=cfg.run.skin, threads=1)
    if table is not None:  # walls are data: any mix of primitives
        b.wall_table = np.ascontiguousarray(table, dtype=np.float64)
        b.mode = "walls"
    s = b.allocate(64)
    b.load(s, colony)
    b.rebuild(s, sort=False)
    b.compute_forces(s)
    return s, b


MIXED = np.array([
    [W.LINE, 0.0, -6.0, 0.0, 1.0, 0.0],
    [W.LINE, 5.0, 0.0, -math.sqrt(0.5), -math.sqrt(0.5), 0.0],
    [W.CIRCLE_INSIDE, 0.5, 0.0, 8.0, 0.0, 0.0],
    [W.CIRCLE_OUTSIDE, -2.0, 1.0, 1.5, 0.0, 0.0],
])


@pytest.mark.parametrize("walls", [{"kind": "channel", "width": 9.0}, {"kind": "well", "radius": 7.0}, "mixed"])
def test_wall_forces_equal_an_independent_numpy_reference(walls):
    rng = np.random.default_rng(11)
    n = 300
    # rods spread over the walls: many touch them, some cross them
    x = rng.uniform(-7.5, 7.5, (n, 2))
    theta = rng.uniform(0, 2 * np.pi, n)
    u = np.column_stack([np.cos(theta), np.sin(theta)])
    length = rng.uniform(1.0, 4.0, n)
    v = rng.normal(0, 3, (n, 2))
    omega = rng.normal(0, 3, (n, 1))
    colony = Colony(x=x, u=u, length=length, v=v, omega=omega)
    wall_cfg = walls if isinstance(walls, dict) else {"kind": "channel", "width": 9.0}
    cfg = load_config(preset="thesis", overrides={"walls": wall_cfg, "run": {"threads": 1}})
    bare = load_config(preset="thesis", overrides={"run": {"threads": 1}})
    s, b = _engine_forces(cfg, colony, None if isinstance(walls, dict) else MIXED)
    s0, _ = _engine_forces(bare, colony)
    f_wall = s.rods.force[:n] - s0.rods.force[:n]  # pairs and drag cancel (up to rounding)
    t_wall = s.rods.torque[:n] - s0.rods.torque[:n]
    p = cfg.physics
    law = (p.diameter, p.stiffness, p.damping_normal, p.damping_tangential, p.friction_wall)
    r = s.rods
    f_ref, t_ref = _reference_wall_forces(r.pos[:n], r.axis[:n], r.length[:n], r.vel[:n], r.omega[:n], r.mass[:n],
                                          b.wall_table, law)
    scale = np.abs(s0.rods.force[:n]).max() + np.abs(f_ref).max()
    touching = np.abs(f_ref).sum(1) > 0
    assert touching.sum() > 40 and (~touching).sum() > 40  # both cases present
    np.testing.assert_allclose(f_wall, f_ref, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(t_wall, t_ref, rtol=0, atol=1e-9 * scale)
    depth = W.wall_overlaps(r.pos[:n], r.axis[:n], r.length[:n], b.wall_table, p.diameter)
    assert np.array_equal(depth > 0, touching)


def test_walls_are_a_table_of_primitives():
    from types import SimpleNamespace

    t = W.wall_table(SimpleNamespace(kind="channel", width=4.0))
    np.testing.assert_array_equal(t, [[W.LINE, 0, -2, 0, 1, 0], [W.LINE, 0, 2, 0, -1, 0]])
    t = W.wall_table(SimpleNamespace(kind="well", radius=5.0))
    np.testing.assert_array_equal(t, [[W.CIRCLE_INSIDE, 0, 0, 5, 0, 0]])
    assert W.wall_table(SimpleNamespace(kind="none")).shape == (0, W.WALL_COLUMNS)


def test_a_colony_in_a_well_never_leaves_it():
    """Grow a colony in a well of radius R = 6 d until it fills it (N ~ 30 at t = 1.9): no
    axis end may lie further than R - d/2 + tol from the centre (tol = 0.05 d, the Hertz
    overlaps of the contacts so far), and the wall must be reached (else the test could
    not fail). A closed well keeps compressing the colony as it grows: beyond t ~ 2.3 the
    overlaps pass run.max_overlap and the run stops as a blow-up (docs/model.md)."""
    cfg = load_config(preset="thesis", overrides={"walls": {"kind": "well", "radius": 6.0}, "run": {"threads": 1}})
    sim = Simulation(cfg)
    radius, tol = 6.0, 0.05
    deepest = -np.inf
    for _ in range(38):
        sim.run(steps=50, progress=False)
        s = sim.backend.snapshot(sim.state)
        h = 0.5 * (s["length"] - 1.0)
        ends = np.concatenate([s["x"] + h[:, None] * s["u"], s["x"] - h[:, None] * s["u"]])
        reach = np.hypot(ends[:, 0], ends[:, 1]).max()
        deepest = max(deepest, reach)
        assert reach <= radius - 0.5 + tol, (sim.step, reach)
    assert deepest > radius - 0.5 - 0.02  # the colony presses on the wall
    assert sim.n > 25


def test_the_neighbour_list_never_misses_a_contact_in_a_channel():
    cfg = load_config(preset="thesis", overrides={"walls": {"kind": "channel", "width": 5.0, "length": 40.0},
                                                  "run": {"threads": 1}})
    sim = Simulation(cfg)
    checked = 0
    for _ in range(40):
        sim.run(steps=75, progress=False)
        s, n = sim.state, sim.state.n
        contacts = brute_force_pairs(s.rods.pos[:n], s.rods.axis[:n], s.rods.half[:n], 1.0)
        listed = {(min(i, int(j)), max(i, int(j))) for i in range(n)
                  for j in s.nlist.nbr[i, : s.nlist.count[i]]}
        assert contacts <= listed
        checked += len(contacts)
        assert np.abs(s.rods.pos[:n, 1]).max() < 2.5 + 0.05  # between the walls
    assert checked > 200 and sim.n > 20
