"""3D engine: forces against an independent O(N^2) numpy law, never-miss list, division, 2D limit."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from sessile import Colony, load_config
from sessile.engine.cpu.backend import CPUBackend
from sessile.engine.cpu3d.backend import CPU3DBackend, substrate_walls
from sessile.physics import bodies
from sessile.simulation import Simulation

PHYS = dict(diameter=1.0, density=1.0, stiffness=2e6, damping_normal=155.0, damping_tangential=471.0,
            friction_cell=0.824, friction_wall=0.8, drag=2.79)


def _backend(*, walls=None, gravity=1.0, skin=0.5, **physics):
    params = dict(PHYS)
    params.update(physics)
    return CPU3DBackend(SimpleNamespace(**params), skin=skin, threads=1, gravity=gravity, walls=walls)


def _load(backend, x, u, length, v=None, w=None, l_split=None):
    n = len(x)
    state = backend.allocate(max(n, 2))
    col = Colony(x=x, u=u, length=length, id=np.arange(n), parent=np.full(n, -1),
                 l_split=np.full(n, 1e9) if l_split is None else l_split, birth_time=np.zeros(n),
                 v=np.zeros((n, 3)) if v is None else v, omega=np.zeros((n, 3)) if w is None else w)
    backend.load(state, col)
    backend.rebuild(state)
    return state


def _random_unit(rng, n):
    u = rng.normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1)[:, None]


# ---------------------------------------------------------------- independent reference
def _closest_parameters(r, ui, hi, uj, hj):
    """Closest points s, t of segments i and j (vectorised over rows), r = x_i - x_j (M, 3),
    by comparing the interior critical point with the four clamped edge minimisers. ``ui``
    (3,) or (M, 3), ``hi`` scalar or (M,); ``uj`` (M, 3), ``hj`` (M,)."""
    ui = np.broadcast_to(ui, r.shape)
    hi = np.broadcast_to(hi, r.shape[:1])
    b = np.einsum("ij,ij->i", uj, ui)
    e = np.einsum("ij,ij->i", r, ui)
    f = np.einsum("ij,ij->i", uj, r)
    cands = []
    for sign in (-1.0, 1.0):
        s = sign * hi
        cands.append((s, np.clip(f + s * b, -hj, hj)))
        t = sign * hj
        cands.append((np.clip(t * b - e, -hi, hi), t))
    denom = 1.0 - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s_in = (b * f - e) / denom
        t_in = (f - b * e) / denom
    inside = (denom > 0) & (np.abs(s_in) <= hi) & (np.abs(t_in) <= hj)
    cands.append((np.where(inside, s_in, 0.0), np.where(inside, t_in, 0.0)))
    best = None
    for k, (s, t) in enumerate(cands):
        dist = np.sqrt(((r + s[:, None] * ui - t[:, None] * uj) ** 2).sum(1))
        if k == len(cands) - 1:
            dist = np.where(inside, dist, np.inf)
        if best is None:
            best = (dist, s, t)
        else:
            better = dist < best[0]
            best = (np.where(better, dist, best[0]), np.where(better, s, best[1]), np.where(better, t, best[2]))
    return best


def brute_force_pairs(x, u, h, cutoff):
    """Every pair (i < j) whose axis segments come closer than ``cutoff``, over all N(N-1)/2 pairs
    (those whose centres are farther apart than h_i + h_j + cutoff cannot be, and are skipped)."""
    i, j = np.triu_indices(len(x), 1)
    near = ((x[i] - x[j]) ** 2).sum(1) < (h[i] + h[j] + cutoff) ** 2
    i, j = i[near], j[near]
    dist, _, _ = _closest_parameters(x[i] - x[j], u[i], h[i], u[j], h[j])
    hit = dist < cutoff
    return set(zip(i[hit].tolist(), j[hit].tolist()))


def _law(overlap, vn, vt, m_e, k, gn, gt, mu):
    fn = np.maximum(0.0, k * overlap ** 1.5 - gn * m_e * overlap * vn)
    ft = -(gt * m_e * np.sqrt(overlap))[:, None] * vt
    mag = np.linalg.norm(ft, axis=1)
    scale = np.where(mag > mu * fn, mu * fn / np.where(mag > 0, mag, 1.0), 1.0)
    return fn, ft * scale[:, None]


def reference_forces(x, u, h, v, w, m, ia, ip, p, walls, gravity):
    """Forces and torques of eqs 2.5-2.10 in 3D over all pairs and walls, in numpy."""
    n = len(x)
    F = np.zeros((n, 3))
    T = np.zeros((n, 3))
    d = p["diameter"]
    for i in range(n - 1):
        j = np.arange(i + 1, n)
        dist, s, t = _closest_parameters(x[i] - x[j], u[i], h[i], u[j], h[j])
        hit = dist < d
        if not hit.any():
            continue
        j, dist, s, t = j[hit], dist[hit], s[hit], t[hit]
        pi = x[i] + s[:, None] * u[i]
        pj = x[j] + t[:, None] * u[j]
        nrm = (pi - pj) / dist[:, None]
        c = 0.5 * (pi + pj)
        ai, aj = c - x[i], c - x[j]
        vr = (v[i] + np.cross(w[i], ai)) - (v[j] + np.cross(w[j], aj))
        vn = np.einsum("ij,ij->i", vr, nrm)
        m_e = m[i] * m[j] / (m[i] + m[j])
        fn, ft = _law(d - dist, vn, vr - vn[:, None] * nrm, m_e, p["stiffness"], p["damping_normal"],
                      p["damping_tangential"], p["friction_cell"])
        f = fn[:, None] * nrm + ft
        F[i] += f.sum(0)
        T[i] += np.cross(ai, f).sum(0)
        np.subtract.at(F, j, f)
        np.add.at(T, j, np.cross(aj, -f))
    for wall in walls:
        point, normal = wall[1:4], wall[4:7]
        for sign in (-1.0, 1.0):
            ends = x + sign * h[:, None] * u
            overlap = 0.5 * d - (ends - point) @ normal
            on = overlap > 0
            if sign > 0:
                on &= h > 0  # a sphere (h = 0) touches once
            if not on.any():
                continue
            idx = np.flatnonzero(on)
            a = ends[idx] - (0.5 * d - 0.5 * overlap[idx])[:, None] * normal - x[idx]
            vr = v[idx] + np.cross(w[idx], a)
            vn = vr @ normal
            fn, ft = _law(overlap[idx], vn, vr - vn[:, None] * normal, m[idx], p["stiffness"],
                          p["damping_normal"], p["damping_tangential"], p["friction_wall"])
            f = fn[:, None] * normal + ft
            F[idx] += f
            T[idx] += np.cross(a, f)
    F[:, 2] -= gravity * m
    F -= p["drag"] * m[:, None] * v
    L = ip[:, None] * w + ((ia - ip) * np.einsum("ij,ij->i", u, w))[:, None] * u
    T -= p["drag"] * L
    return F, T


def _dense_slab(rng, n, box, overlap_ok=True):
    x = np.column_stack([rng.uniform(0, box, n), rng.uniform(0, box, n), rng.uniform(0.3, 1.6, n)])
    u = _random_unit(rng, n)
    length = rng.uniform(1.0, 4.5, n)
    return x, u, length


# ---------------------------------------------------------------- tests
def test_forces_of_a_random_overlapping_configuration_match_an_independent_numpy_law():
    rng = np.random.default_rng(11)
    n = 120
    x, u, length = _dense_slab(rng, n, 9.0)
    length[:5] = 1.0  # some spheres
    v = rng.normal(0, 0.7, (n, 3))
    w = rng.normal(0, 1.5, (n, 3))
    walls = substrate_walls(top=1.9)
    backend = _backend(walls=walls, friction_cell=0.3, drag=0.4)
    state = _load(backend, x, u, length, v, w)
    max_overlap, _ = backend.compute_forces(state)
    a = backend.snapshot(state)
    ln = a["length"]
    params = dict(PHYS, friction_cell=0.3, drag=0.4)
    F, T = reference_forces(a["x"], a["u"], 0.5 * (ln - 1.0), a["v"], a["omega"], bodies.mass(ln, 1.0, 1.0),
                            bodies.inertia_axis(ln, 1.0, 1.0), bodies.inertia_perp(ln, 1.0, 1.0), params, walls, 1.0)
    assert max_overlap > 0.2
    pairs = brute_force_pairs(a["x"], a["u"], 0.5 * (a["length"] - 1.0), 1.0)
    assert len(pairs) > n // 2  # plenty of contacts, and wall contacts at both planes:
    assert (a["x"][:, 2] < 0.5).sum() > 5 and (a["x"][:, 2] > 1.4).sum() > 5
    scale = np.abs(F).max()
    assert np.abs(a["force"] - F).max() < 1e-9 * scale
    assert np.abs(a["torque"] - T).max() < 1e-9 * np.abs(T).max()


def test_pair_forces_obey_newtons_third_law_in_3d():
    rng = np.random.default_rng(5)
    n = 150
    x, u, length = _dense_slab(rng, n, 8.0)
    backend = _backend(gravity=0.0, drag=0.0)
    state = _load(backend, x, u, length, rng.normal(0, 1, (n, 3)), rng.normal(0, 2, (n, 3)))
    assert backend.compute_forces(state)[0] > 0.2
    a = backend.snapshot(state)
    f, tq = a["force"], a["torque"]
    scale = np.abs(f).max()
    assert np.abs(f.sum(0)).max() < 1e-12 * scale * n
    total = np.cross(a["x"], f).sum(0) + tq.sum(0)
    assert np.abs(total).max() < 1e-11 * scale * n * np.abs(a["x"]).max()


def _grow_and_count_misses(steps, *, rebuilds=True):
    """A loose slab of 60 rods without overlaps, thrown about (|v|, |omega| ~ 1.5) between the
    substrate and a top at 3 d, growing at alpha = 2 ln 2 with dt = 2e-3 and dividing; at every
    step the brute-force contacts are compared with the Verlet list. Returns (missed contacts,
    divisions, list rebuilds)."""
    rng = np.random.default_rng(2)
    n0 = 60
    x, u, length = np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
    while len(x) < n0:
        xi = np.array([[rng.uniform(0, 13), rng.uniform(0, 13), rng.uniform(0.5, 2.5)]])
        ui = _random_unit(rng, 1)
        li = rng.uniform(2.0, 3.5)
        if len(x):
            gap, _, _ = _closest_parameters(xi[0] - x, ui[0], 0.5 * (li - 1), u, 0.5 * (length - 1))
            if gap.min() < 1.0:
                continue
        x, u, length = np.vstack([x, xi]), np.vstack([u, ui]), np.append(length, li)
    backend = _backend(walls=substrate_walls(top=3.0), stiffness=2e4, skin=0.3)
    state = _load(backend, x, u, length, rng.normal(0, 1.5, (n0, 3)), rng.normal(0, 1.5, (n0, 3)),
                  l_split=rng.uniform(3.6, 4.4, n0))
    backend.compute_forces(state)
    if not rebuilds:  # the mutant: the list is never rebuilt (division still appends rows)
        backend.rebuild = lambda state, sort=True: None
    dt, growth = 2e-3, 1.0 + 2 * math.log(2) * 2e-3
    next_id = n0
    missed = divisions = 0
    rebuilds0 = state.nlist.rebuilds
    for step in range(steps):
        rep = backend.step(state, dt, growth)
        assert rep.finite
        mothers = backend.dividing(state)
        if len(mothers):
            k = len(mothers)
            backend.divide(state, mothers, rng.uniform(0.45, 0.55, k), rng.uniform(3.6, 4.4, 2 * k),
                           np.arange(next_id, next_id + 2 * k), step * dt)
            next_id += 2 * k
            divisions += k
        a = backend.snapshot(state, ("x", "u", "length"))
        contacts = brute_force_pairs(a["x"], a["u"], 0.5 * (a["length"] - 1.0), 1.0)
        nl = state.nlist
        rows = np.repeat(np.arange(state.n), nl.count[: state.n])
        cols = np.concatenate([nl.nbr[i, : nl.count[i]] for i in range(state.n)])
        listed = set(zip(rows[rows < cols].tolist(), cols[rows < cols].tolist()))
        missed += len(contacts - listed)
    return missed, divisions, state.nlist.rebuilds - rebuilds0


def test_the_verlet_list_never_misses_a_contact_while_rods_move_grow_and_divide():
    missed, divisions, rebuilds = _grow_and_count_misses(400)
    assert missed == 0
    assert divisions > 20 and rebuilds > 10, (divisions, rebuilds)  # the list was really exercised
    # and the comparison can fail: without rebuilds the same run misses contacts
    assert _grow_and_count_misses(400, rebuilds=False)[0] > 0


def _expanding_colony_misses(steps, *, rebuilds=True):
    """A dense colony of ~150 cells (grown by the 2D driver) laid on the substrate with mu_cw = 0.8,
    growing and dividing: the expansion the dilated skin test absorbs. Returns (missed,
    list rebuilds, largest dilation lam seen)."""
    colony, cfg = _colony_2d(150)
    n = colony.n
    m = bodies.mass(colony.length, 1.0, 1.0)
    z = 0.5 - (0.5 * m / cfg.physics.stiffness) ** (2.0 / 3.0)
    lifted = Colony(x=np.column_stack([colony.x, z]), u=np.column_stack([colony.u, np.zeros(n)]),
                    length=colony.length, id=colony.id, parent=colony.parent, l_split=colony.l_split,
                    v=np.column_stack([colony.v, np.zeros(n)]),
                    omega=np.column_stack([np.zeros((n, 2)), colony.omega[:, 0]]), birth_time=colony.birth_time)
    backend = CPU3DBackend(SimpleNamespace(**cfg.physics.model_dump()), skin=cfg.run.skin, threads=1,
                           walls=substrate_walls())
    state = backend.allocate(64)
    backend.load(state, lifted)
    backend.rebuild(state)
    backend.compute_forces(state)
    from sessile.engine.cpu3d import kernels

    lams = []
    drift = kernels.drift_serial

    def spy(*args):
        out = drift(*args)
        lams.append(out[1])
        return out

    kernels_drift, kernels.drift_serial = kernels.drift_serial, spy
    if not rebuilds:
        backend.rebuild = lambda state, sort=True: None
    rng = np.random.default_rng(8)
    next_id = 10**6
    missed = 0
    rebuilds0 = state.nlist.rebuilds
    growth = 1.0 + cfg.growth.rate * cfg.run.dt
    try:
        for step in range(steps):
            backend.step(state, cfg.run.dt, growth)
            mothers = backend.dividing(state)
            if len(mothers):
                k = len(mothers)
                backend.divide(state, mothers, rng.uniform(0.45, 0.55, k), rng.uniform(3.5, 4.5, 2 * k),
                               np.arange(next_id, next_id + 2 * k), 0.0)
                next_id += 2 * k
            if step % 3 == 0:
                a = backend.snapshot(state, ("x", "u", "length"))
                contacts = brute_force_pairs(a["x"], a["u"], 0.5 * (a["length"] - 1.0), 1.0)
                nl = state.nlist
                rows = np.repeat(np.arange(state.n), nl.count[: state.n])
                cols = np.concatenate([nl.nbr[i, : nl.count[i]] for i in range(state.n)])
                missed += len(contacts - set(zip(rows[rows < cols].tolist(), cols[rows < cols].tolist())))
    finally:
        kernels.drift_serial = kernels_drift
    return missed, state.nlist.rebuilds - rebuilds0, max(lams)


def test_the_dilated_skin_test_never_misses_in_an_expanding_colony_on_the_substrate():
    missed, rebuilds, lam = _expanding_colony_misses(450)
    assert missed == 0
    assert lam > 1.001 and rebuilds >= 2, (lam, rebuilds)  # the dilation was in use, and lists were rebuilt
    assert _expanding_colony_misses(450, rebuilds=False)[0] > 0  # the comparison can fail


def test_division_tiles_the_mother_and_keeps_momentum():
    backend = _backend(gravity=0.0, drag=0.0)
    u = np.array([[0.6, 0.0, 0.8]])
    w = np.array([[0.3, -0.2, 0.5]])
    v = np.array([[0.1, 0.2, -0.3]])
    state = _load(backend, np.array([[1.0, 2.0, 3.0]]), u, np.array([4.2]), v, w)
    q_mother = backend.snapshot(state, ("q",))["q"][0]
    backend.divide(state, np.array([0]), np.array([0.45]), np.array([4.0, 4.1]), np.array([7, 8]), 1.5)
    a = backend.snapshot(state)
    assert state.n == 2
    assert a["length"] == pytest.approx([0.45 * 4.2, 0.55 * 4.2])
    # the daughters' outer ends are the mother's ends, caps touching in between
    ends = [a["x"][k] + s * 0.5 * a["length"][k] * a["u"][k] for k in range(2) for s in (-1, 1)]
    assert np.allclose(ends[0], [1.0, 2.0, 3.0] - 2.1 * u[0]) and np.allclose(ends[3], [1.0, 2.0, 3.0] + 2.1 * u[0])
    assert np.allclose(ends[1], ends[2])
    assert np.allclose(a["q"], q_mother) and np.allclose(a["omega"], w)
    # rigid-body velocities of the new centres
    for k in range(2):
        assert np.allclose(a["v"][k], v[0] + np.cross(w[0], a["x"][k] - [1.0, 2.0, 3.0]))
    assert list(a["id"]) == [7, 8] and list(a["parent"]) == [0, 0] and list(a["birth_time"]) == [1.5, 1.5]
    assert list(a["l_split"]) == [4.0, 4.1]


def _colony_2d(cells):
    # a fixed model (the length fit), so that the tolerances below do not follow the default's values
    cfg = load_config(preset="k12-lengths", overrides={"run": {"seed": 3}})
    sim = Simulation(cfg)
    sim.run(until_cells=cells)
    return sim.colony(), cfg


def _run_2d(colony, cfg, steps, dt, perturb=0.0):
    backend = CPUBackend(cfg.physics, skin=cfg.run.skin, threads=1)
    state = backend.allocate(64)
    backend.load(state, colony)
    state.rods.pos[0, 0] += perturb
    backend.rebuild(state, sort=False)
    backend.compute_forces(state)
    return backend, state


def _planar_runs(*, substrate, steps=300):
    """The same 2D colony (40 -> ~70 cells, divisions included) stepped by the 2D backend, by the
    2D backend with one coordinate perturbed by 1e-12 d, and by the 3D backend in the plane.

    ``substrate``: gravity and the substrate with mu_cw = 0, each cell at its own resting
    height; otherwise no gravity and no walls, every cell at z = 1/2 (then z_i - z_j = 0, u_z = 0
    and omega_x = omega_y = 0 exactly, so every force lies in the plane by symmetry).
    """
    colony, cfg = _colony_2d(40)
    n = colony.n
    p = cfg.physics
    dt = cfg.run.dt
    growth = 1.0 + cfg.growth.rate * dt
    b2, s2 = _run_2d(colony, cfg, steps, dt)
    b2p, s2p = _run_2d(colony, cfg, steps, dt, perturb=1e-12)
    m = bodies.mass(colony.length, 1.0, 1.0)
    z = 0.5 - (0.5 * m / p.stiffness) ** (2.0 / 3.0) if substrate else np.full(n, 0.5)
    lifted = Colony(x=np.column_stack([colony.x, z]), u=np.column_stack([colony.u, np.zeros(n)]),
                    length=colony.length, id=colony.id, parent=colony.parent, l_split=colony.l_split,
                    v=np.column_stack([colony.v, np.zeros(n)]),
                    omega=np.column_stack([np.zeros((n, 2)), colony.omega[:, 0]]), birth_time=colony.birth_time)
    b3 = CPU3DBackend(SimpleNamespace(**{**p.model_dump(), "friction_wall": 0.0}), skin=cfg.run.skin, threads=1,
                      walls=substrate_walls() if substrate else None, gravity=1.0 if substrate else 0.0)
    s3 = b3.allocate(64)
    b3.load(s3, lifted)
    b3.rebuild(s3, sort=False)
    b3.compute_forces(s3)
    rng = np.random.default_rng(0)
    next_id = int(colony.id.max()) + 1
    divisions = 0
    for step in range(steps):
        for b, s in ((b2, s2), (b2p, s2p), (b3, s3)):
            b.step(s, dt, growth)
        mothers = b2.dividing(s2)
        assert np.array_equal(mothers, b3.dividing(s3)) and np.array_equal(mothers, b2p.dividing(s2p))
        if len(mothers):
            k = len(mothers)
            draws = (rng.uniform(0.45, 0.55, k), rng.uniform(3.5, 4.5, 2 * k), np.arange(next_id, next_id + 2 * k))
            next_id += 2 * k
            divisions += k
            for b, s in ((b2, s2), (b2p, s2p), (b3, s3)):
                b.divide(s, mothers, *draws, step * dt)
    a2, a2p, a3 = b2.snapshot(s2), b2p.snapshot(s2p), b3.snapshot(s3)
    assert divisions >= 3 and s3.n == s2.n
    out = {"own": max(np.abs(a2p["x"] - a2["x"]).max(), 1e-12),
           "dx": np.abs(a3["x"][:, :2] - a2["x"]).max(), "du": np.abs(a3["u"][:, :2] - a2["u"]).max(),
           "dv": np.abs(a3["v"][:, :2] - a2["v"]).max() / np.abs(a2["v"]).max(),
           "dw": np.abs(a3["omega"][:, 2] - a2["omega"]).max() / np.abs(a2["omega"]).max(),
           "z": np.abs(a3["x"][:, 2] - 0.5).max(), "uz": np.abs(a3["u"][:, 2]).max(),
           "sag": (0.5 * m.max() / p.stiffness) ** (2.0 / 3.0)}
    print(" ".join(f"{k}={v:.3g}" for k, v in out.items()))
    return out


def test_a_3d_colony_held_in_the_plane_by_symmetry_reproduces_the_2d_run_to_rounding():
    """No gravity, no walls, all cells at one height: the 3D forces lie in the plane exactly, so
    the runs differ only by rounding (the 3D axis comes from a quaternion, the 2D one from a
    rotated angle). Rounding differences are amplified by the colony's own sensitivity, which is
    measured by perturbing the 2D run by 1e-12 d; the 3D run must stay within 100 times that."""
    r = _planar_runs(substrate=False)
    assert r["z"] < 1e-12 and r["uz"] < 1e-12  # u_z of a quaternion is zero to rounding only
    assert r["dx"] < 100 * r["own"] and r["du"] < 100 * r["own"], r
    assert r["dv"] < 1e-9 and r["dw"] < 1e-9, r


def test_a_3d_colony_on_a_frictionless_substrate_stays_in_the_plane_and_follows_the_2d_run():
    """Gravity and the substrate (mu_cw = 0, so the substrate only carries the weight). The cells
    sag into the substrate by (m g/2k)^(2/3) ~ 1e-4 d, by amounts that differ with their mass
    (and newborn daughters ring vertically after division), so contact normals tilt out of the
    plane by ~1e-4 and the cells tilt by as much. Those out-of-plane deviations are the scale of
    the disagreement: positions and axes must agree with the 2D run to a tenth of the sag, and
    the cells stay in the plane to within twice the sag (height) and 1e-3 (axis tilt)."""
    r = _planar_runs(substrate=True)
    assert r["z"] < 2 * r["sag"] and r["uz"] < 1e-3, r
    assert r["dx"] < 0.1 * r["sag"] and r["du"] < 0.1 * r["sag"], r


def test_parallel_3d_kernels_equal_their_serial_twins_bit_for_bit():
    """Guards numba's parfors (writes to tuple-held arrays inside prange can vanish) and the
    fixed-chunk reduction: the same chunk count gives the same bits, serial or parallel."""
    import copy

    from sessile.engine.cpu3d import kernels, neighbours

    rng = np.random.default_rng(9)
    n = 200
    x, u, length = _dense_slab(rng, n, 14.0)
    backend = _backend(walls=substrate_walls(top=2.0), stiffness=2e4)
    state = _load(backend, x, u, length, rng.normal(0, 1, (n, 3)), rng.normal(0, 1, (n, 3)))
    backend.compute_forces(state)
    twin = copy.deepcopy(state)
    nchunks = 3
    runs = ((state, kernels.drift, kernels.forces, neighbours.build_neighbours),
            (twin, kernels.drift_serial, kernels.forces_serial, neighbours.build_neighbours_serial))
    for s, drift, forces, build in runs:
        buf = np.zeros((nchunks, s.capacity, 6))
        for _ in range(20):
            drift(s.n, nchunks, 1e-3, 1.001, s.rods, backend.body, s.nlist.ref_ends, s.nlist.moves,
                  (7.0, 7.0, 1.0))
            build(s.n, s.rods, 1.0, backend.skin, s.nlist.arrays)
            forces(s.n, nchunks, s.rods, s.nlist.arrays, backend.law, (backend.walls, backend.wall_law),
                   backend.field, buf, 1e-3)
    assert np.abs(state.rods.force[:n]).max() > 1.0  # contacts acted
    for a, b in zip((*state.rods, *state.nlist.arrays), (*twin.rods, *twin.nlist.arrays)):
        assert np.array_equal(a, b)


def test_a_3d_run_resumes_bit_for_bit_from_a_snapshot():
    """Snapshot (x, u, q, v, omega, force, torque, lineage) after 150 steps, load it into a fresh
    state and continue: the result equals the uninterrupted run exactly (rows are kept sorted and
    pairs out of contact add nothing, so forces do not depend on when the list was built)."""
    rng = np.random.default_rng(4)
    n = 80
    x, u, length = _dense_slab(rng, n, 12.0)
    x[:, 2] = rng.uniform(0.45, 0.9, n)
    backend = _backend(walls=substrate_walls(), stiffness=2e4)
    state = _load(backend, x, u, length, rng.normal(0, 0.5, (n, 3)), rng.normal(0, 0.5, (n, 3)),
                  l_split=rng.uniform(3.6, 4.4, n))
    backend.compute_forces(state)
    growth = 1.0 + 2 * math.log(2) * 1e-3

    def advance(s, steps, first_id):
        draws = np.random.default_rng(first_id)
        next_id = first_id
        for _ in range(steps):
            backend.step(s, 1e-3, growth)
            mothers = backend.dividing(s)
            if len(mothers):
                k = len(mothers)
                backend.divide(s, mothers, draws.uniform(0.45, 0.55, k), draws.uniform(3.6, 4.4, 2 * k),
                               np.arange(next_id, next_id + 2 * k), 0.0)
                next_id += 2 * k

    advance(state, 150, 1000)
    a = backend.snapshot(state)
    resumed = backend.allocate(8)
    col = Colony(x=a["x"], u=a["u"], length=a["length"], id=a["id"], parent=a["parent"], l_split=a["l_split"],
                 v=a["v"], omega=a["omega"], birth_time=a["birth_time"])
    backend.load(resumed, col, quaternion=a["q"], force=a["force"], torque=a["torque"])
    backend.rebuild(resumed, sort=False)
    advance(state, 150, 5000)
    advance(resumed, 150, 5000)
    end, end_resumed = backend.snapshot(state), backend.snapshot(resumed)
    assert state.n > n
    for name in end:
        assert np.array_equal(end[name], end_resumed[name]), name
