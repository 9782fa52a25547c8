"""Engine behaviour: third law, neighbour list, collisions, growth, symmetry, blow-up."""
import math

import numpy as np
import pytest

from reference.naive_engine import brute_force_pairs, dense_random_rods
from sessile import BlowUpError, Colony, load_config
from sessile.physics.geometry import segment_distance_2d
from sessile.simulation import Simulation

STILL = {"growth": {"rate": 1e-12}}  # growth switched off (rate must be > 0)


def _sim(colony, **overrides):
    over = {k: dict(v) for k, v in STILL.items()}
    for section, values in overrides.items():
        over.setdefault(section, {}).update(values)
    return Simulation(load_config(preset="thesis", overrides=over), colony=colony)


def _kinetic(sim):
    s, n = sim.state.rods, sim.state.n
    return 0.5 * (s.mass[:n] * (s.vel[:n] ** 2).sum(1)).sum() + 0.5 * (s.inertia[:n] * s.omega[:n] ** 2).sum()


def _list_pairs(state):
    pairs = set()
    nl = state.nlist
    for i in range(state.n):
        for j in nl.nbr[i, : nl.count[i]]:
            pairs.add((min(i, int(j)), max(i, int(j))))
    return pairs


def _contacts(state):
    s, n = state.rods, state.n
    return brute_force_pairs(s.pos[:n], s.axis[:n], s.half[:n], 1.0)


def test_forces_obey_newtons_third_law():
    rng = np.random.default_rng(3)
    x, u, length = dense_random_rods(400, rng, density=0.3)
    v = rng.normal(0, 2, (400, 2))
    omega = rng.normal(0, 2, (400, 1))
    sim = _sim(Colony(x=x, u=u, length=length, v=v, omega=omega), physics={"drag": 0.0})
    max_overlap, _ = sim.backend.compute_forces(sim.state)
    assert max_overlap > 0.1  # plenty of contacts
    s, n = sim.state.rods, sim.state.n
    f, tq, pos = s.force[:n], s.torque[:n], s.pos[:n]
    scale = np.abs(f).max()
    assert np.abs(f.sum(axis=0)).max() < 1e-12 * scale * n
    total_torque = (pos[:, 0] * f[:, 1] - pos[:, 1] * f[:, 0]).sum() + tq.sum()
    assert abs(total_torque) < 1e-11 * scale * n * np.abs(pos).max()


def test_neighbour_list_equals_brute_force_on_dense_configuration():
    rng = np.random.default_rng(7)
    x, u, length = dense_random_rods(600, rng, density=0.45)
    sim = _sim(Colony(x=x, u=u, length=length))
    s, n = sim.state.rods, sim.state.n
    cutoff = 1.0 + sim.config.run.skin
    expected = brute_force_pairs(s.pos[:n], s.axis[:n], s.half[:n], cutoff)
    assert _list_pairs(sim.state) == expected
    assert len(expected) > 600


def test_verlet_list_never_misses_a_contact_while_growing_and_dividing():
    # a short, real growing run: after every step, every contact must be in the list
    cfg = load_config(preset="thesis", overrides={"run": {"seed": 5}})
    sim = Simulation(cfg)
    sim.run(until_cells=60, progress=False)
    rebuilds = sim.state.nlist.rebuilds
    for _ in range(400):
        sim._advance()
        assert _contacts(sim.state) <= _list_pairs(sim.state)
    assert sim.n > 60 and sim.state.nlist.rebuilds > rebuilds  # divisions and rebuilds happened


def _mechanical_energy(sim):
    """Kinetic energy plus the Hertz elastic energy (2/5) k delta^(5/2) of the one contact."""
    s = sim.state.rods
    d = segment_distance_2d(*s.pos[0], *s.axis[0], s.half[0], *s.pos[1], *s.axis[1], s.half[1])
    overlap = max(0.0, 1.0 - d)
    return _kinetic(sim) + 0.4 * sim.config.physics.stiffness * overlap ** 2.5


def _head_on(substeps):
    col = Colony(x=[[-2.6, 0], [2.6, 0]], u=[[1, 0], [1, 0]], length=[3, 3], v=[[5, 0], [-5, 0]])
    sim = _sim(col, run={"substeps": substeps})
    k0 = _kinetic(sim)
    ks, es = [], []
    for _ in range(300):
        sim._advance()
        ks.append(_kinetic(sim))
        es.append(_mechanical_energy(sim))
    return sim, k0, np.array(ks), np.array(es)


def test_head_on_collision_loses_kinetic_energy_and_never_gains_it():
    sim, k0, ks, es = _head_on(1)
    assert ks.min() < 0.1 * k0  # the rods did collide (energy went into the spring)
    assert ks.max() < k0
    assert ks[-1] < 0.99 * k0
    v = sim.state.rods.vel[:2]
    assert v[0, 0] < 0 < v[1, 0]  # they bounced back


def test_resolved_collision_never_gains_mechanical_energy():
    # At dt = 1e-3 a collision at relative speed 10 lasts only ~6 steps and the
    # Verlet energy error reaches ~2 % during contact; resolved with 16 sub-steps,
    # kinetic plus elastic energy decreases monotonically.
    sim, k0, ks, es = _head_on(16)
    assert np.all(np.diff(es) <= 1e-12 * k0)
    assert ks.min() < 0.1 * k0


def test_elastic_collision_conserves_energy_without_dissipation():
    col = Colony(x=[[-2.6, 0], [2.6, 0]], u=[[1, 0], [1, 0]], length=[3, 3], v=[[5, 0], [-5, 0]])
    sim = _sim(col, physics={"drag": 0.0, "damping_normal": 0.0, "damping_tangential": 0.0})
    k0 = _kinetic(sim)
    for _ in range(300):
        sim._advance()
    assert _kinetic(sim) == pytest.approx(k0, rel=2e-3)


def test_parallel_rods_pressed_together_separate():
    col = Colony(x=[[0, -0.4], [0.5, 0.4]], u=[[1, 0], [1, 0]], length=[3.5, 3.5], l_split=[5, 5])
    sim = _sim(col)
    for _ in range(500):
        sim._advance()
    c = sim.colony()
    assert abs(c.x[1, 1] - c.x[0, 1]) > 1.0  # no longer overlapping
    # still parallel to each other (point symmetry about the contact): no jump to a rod end
    assert abs(c.u[0] @ c.u[1]) == pytest.approx(1.0, abs=1e-12)
    assert c.v[0, 1] < 0 < c.v[1, 1]


def test_colony_grows_exponentially_at_rate_alpha():
    cfg = load_config(preset="thesis", overrides={"run": {"seed": 11}})
    sim = Simulation(cfg)
    times, counts = [], []
    while sim.n < 400:
        sim.run(steps=50, progress=False)
        times.append(sim.t)
        counts.append(sim.n)
    times, counts = np.array(times), np.array(counts)
    past_first = times > 1.0
    slope = np.polyfit(times[past_first], np.log(counts[past_first]), 1)[0]
    assert slope == pytest.approx(cfg.growth.rate, rel=0.03)


def test_rotating_the_initial_configuration_rotates_the_trajectory():
    grown = Simulation(load_config(preset="thesis", overrides={"run": {"seed": 4}}))
    grown.run(until_cells=12, progress=False)
    start = grown.colony()
    phi = 0.7
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    runs = []
    for rotate in (False, True):
        c = start
        if rotate:
            c = Colony(x=c.x @ rot.T, u=c.u @ rot.T, length=c.length, id=c.id, parent=c.parent,
                       l_split=c.l_split, v=c.v @ rot.T, omega=c.omega, birth_time=c.birth_time, t=c.t)
        sim = Simulation(load_config(preset="thesis", overrides={"run": {"seed": 8}}), colony=c)
        sim.run(steps=1000, progress=False)
        runs.append(sim.colony())
    a, b = runs
    assert a.n == b.n > 12
    ia, ib = np.argsort(a.id), np.argsort(b.id)
    np.testing.assert_allclose(a.x[ia] @ rot.T, b.x[ib], atol=1e-6)
    np.testing.assert_allclose(a.v[ia] @ rot.T, b.v[ib], atol=1e-5)
    # axes agree up to the sign of u (a rod has no head)
    dots = np.abs(((a.u[ia] @ rot.T) * b.u[ib]).sum(1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-9)


def test_blow_up_stops_with_a_clear_message():
    grown = Simulation(load_config(preset="thesis", overrides={"run": {"seed": 4}}))
    grown.run(until_cells=40, progress=False)
    # the literal scheme (one sub-step) at ten times the default step; "auto" survives it
    # (tests/test_simulation.py::test_auto_substeps_survive_a_large_time_step)
    sim = Simulation(load_config(preset="thesis", overrides={"run": {"seed": 4, "dt": 0.01, "substeps": 1}}),
                     colony=grown.colony())
    with pytest.raises(BlowUpError, match=r"run\.dt = 0\.01 is too large.*run\.substeps = 'auto'"):
        sim.run(steps=100, progress=False)


def test_run_is_reproducible_from_the_seed():
    out = []
    for _ in range(2):
        sim = Simulation(load_config(preset="thesis", overrides={"run": {"seed": 9}}))
        sim.run(until_cells=50, progress=False)
        out.append(sim.colony())
    np.testing.assert_array_equal(out[0].x, out[1].x)
    np.testing.assert_array_equal(out[0].id, out[1].id)


def test_auto_substeps_follow_the_stability_criterion():
    col = Colony(x=[[0, 0], [0.3, 0.6]], u=[[1, 0], [1, 0]], length=[3, 3])
    sim = _sim(col, run={"substeps": "auto"})
    assert sim.stepper.substeps() >= 2  # an overlap of 0.4 d is too stiff for one step of 1e-3
    sim.run(steps=200, progress=False)
    assert sim.stepper.substeps() == 1  # separated: back to one step


def test_free_rotation_keeps_the_axis_on_theta():
    # the axis is rotated incrementally (Taylor series for small turns); it must stay
    # a unit vector at angle theta, for slow and for fast spins
    col = Colony(x=[[0, 0], [50, 0]], u=[[1, 0], [0, 1]], length=[3, 2], omega=[[5.0], [80.0]])
    sim = _sim(col, physics={"drag": 0.0})
    for _ in range(3000):
        sim._advance()
    s = sim.state.rods
    th = s.theta[:2]
    np.testing.assert_allclose(th, [5.0 * 3.0, np.pi / 2 + 80.0 * 3.0], rtol=1e-12)
    np.testing.assert_allclose(s.axis[:2], np.column_stack([np.cos(th), np.sin(th)]), atol=1e-11)
    np.testing.assert_allclose(np.linalg.norm(s.axis[:2], axis=1), 1.0, atol=1e-15)


def test_serial_twins_do_not_share_a_cache_key_with_the_parallel_kernels():
    # numba's disk cache is keyed by qualified name: a shared one made the parallel
    # kernels load the serial build (a silent 2x slowdown on two cores)
    from sessile.engine.cpu import kernels, neighbours

    for module, name in ((kernels, "_drift_parallel"), (kernels, "_forces_parallel"),
                         (neighbours, "_build_parallel")):
        parallel, serial = getattr(module, name), getattr(module, name.replace("_parallel", "_serial"))
        assert parallel.targetoptions.get("parallel") is True
        assert not serial.targetoptions.get("parallel")
        assert parallel.py_func.__qualname__ != serial.py_func.__qualname__


def test_capacity_doubles_and_is_not_reallocated_every_division():
    from sessile.engine.state import EngineState

    s = EngineState.allocate(64)
    s.n = 10
    s.rods.pos[:10] = np.arange(20.0).reshape(10, 2)
    s.reserve(65)
    assert s.capacity == 128
    pos = s.rods.pos
    s.reserve(128)  # fits: no new allocation
    assert s.rods.pos is pos and s.capacity == 128
    s.reserve(300)
    assert s.capacity == 512
    np.testing.assert_array_equal(s.rods.pos[:10], np.arange(20.0).reshape(10, 2))  # live slots kept
    # a growing run reallocates only O(log N) times
    sim = Simulation(load_config(preset="thesis", overrides={"run": {"seed": 2}}))
    grown = []
    while sim.n < 300:
        cap = sim.state.capacity
        sim.run(steps=20, progress=False)
        grown.append(sim.state.capacity != cap)
    assert sum(grown) <= 3


def _assert_rows_symmetric_and_sorted(state):
    n = state.n
    rows = [state.nlist.nbr[i, : state.nlist.count[i]] for i in range(n)]
    for i, row in enumerate(rows):
        assert np.all(np.diff(row) > 0), f"row {i} not strictly ascending"
        for j in row:
            assert i in rows[j], f"pair ({i}, {j}) only in row {i}"


def test_row_refreshes_never_miss_a_contact(monkeypatch):
    # a dense packing expanding affinely, plus a few fast rods shot through it: the
    # skin is crossed by a handful of rods at a time, so rows are refreshed, not rebuilt
    from sessile.analysis.synthetic import planted_domains
    from sessile.engine.cpu import backend

    monkeypatch.setattr(backend, "REFRESH_MIN_CELLS", 0)  # refresh even this small colony
    c, _ = planted_domains(n_side=2, seed=1)
    v = 0.5 * np.log(4) * (c.x - c.x.mean(axis=0))
    v[:3] = [[60.0, 5.0], [-40.0, 30.0], [0.0, -50.0]]
    sim = _sim(Colony(x=c.x, u=c.u, length=c.length, v=v), run={"substeps": 2})
    nl = sim.state.nlist
    rebuilds, refreshes = nl.rebuilds, nl.refreshes
    for _ in range(195):  # up to the next re-sort (SORT_EVERY), so the dilation grows to ~1.15
        sim._advance()
        assert _contacts(sim.state) <= _list_pairs(sim.state)
    _assert_rows_symmetric_and_sorted(sim.state)
    assert nl.refreshes - refreshes > 10
    assert nl.rebuilds - rebuilds < nl.refreshes - refreshes


def _refreshed_rows_brute_force(state, flagged, lam, cutoff):
    """The rows refresh_rows must leave, from the engine's references before the call, by
    O(N^2) brute force with the end-point segment distance (not the engine's geometry).

    A flagged rod i links to every rod j whose reference, dilated by lam about the centre,
    comes within ``cutoff`` of i's current axis; of two flagged rods, the one refreshed
    later links with the earlier one's new reference (its current axis undilated), as
    refresh_rows processes them in order. Unflagged pairs keep their entries."""
    from reference.naive_engine import segment_distance_endpoints_2d

    n, r, nl = state.n, state.rods, state.nlist
    c = np.asarray(nl.centre)
    ends = nl.ref_ends[:n, :4].reshape(n, 2, 2).copy()
    order = {int(i): q for q, i in enumerate(flagged)}
    for i in flagged:  # the new references, undilated
        e = np.stack([r.pos[i] - r.half[i] * r.axis[i], r.pos[i] + r.half[i] * r.axis[i]])
        ends[i] = c + (e - c) / lam
    rows = {i: set(nl.nbr[i, : nl.count[i]].tolist()) for i in range(n)}
    for i in flagged:
        for j in rows[i]:
            rows[j].discard(i)
        rows[i] = set()
    for i in flagged:
        for j in range(n):
            if j == i or (j in order and order[j] > order[i]):
                continue  # a later flagged rod links with i's new reference from its own side
            a, b = c + lam * (ends[j] - c)
            mid, seg = 0.5 * (a + b), b - a
            h = 0.5 * np.linalg.norm(seg)
            u = seg / (2 * h) if h > 0 else np.array([1.0, 0.0])
            d = segment_distance_endpoints_2d(r.pos[i], r.axis[i], r.half[i], mid, u, h)
            assert abs(d - cutoff) > 1e-9, "a pair at the cutoff: the comparison would depend on rounding"
            if d < cutoff:
                rows[i].add(j)
                rows[j].add(int(i))
    return rows


def _reference_grid(state, width):
    """A cell list of side ``width`` [d] of the reference midpoints of slots < n_build, in the
    form of ``NeighbourList.grid`` (any width is valid for refresh_rows)."""
    from sessile.engine.cpu import neighbours

    nl = state.nlist
    mid = 0.5 * (nl.ref_ends[: nl.n_build, 0:2] + nl.ref_ends[: nl.n_build, 2:4])
    _, start, order, nx, ny, xmin, ymin = neighbours._grid(nl.n_build, mid, width)
    return (float(xmin), float(ymin), float(width), float(nx), float(ny)), start, order


def _check_refresh(state, flagged, lam, cutoff, grid):
    import copy

    from sessile.engine.cpu import neighbours

    state = copy.deepcopy(state)
    flagged = np.sort(np.asarray(flagged, dtype=np.int64))
    expected = _refreshed_rows_brute_force(state, flagged, lam, cutoff)
    sl = state.nlist
    assert neighbours.refresh_rows(state.n, flagged, lam, sl.centre, grid, sl.n_build, sl.stale, state.rods, cutoff,
                                   sl.arrays)
    for i in range(state.n):
        row = sl.nbr[i, : sl.count[i]]
        assert np.all(np.diff(row) > 0), f"row {i} not ascending"
        assert set(row.tolist()) == expected[i], f"row {i}, {len(flagged)} refreshed, bins of {grid[0][2]:.2f} d"
    return state


def test_refreshed_rows_equal_a_brute_force_search(monkeypatch):
    # the disc of bins that a refresh searches must find every rod that the skin test
    # could bring into contact, and the rows must hold exactly those: a dilated colony
    # with stale references and newborn rods; refreshes of the rods that moved most, of
    # all at once, on the engine's bins and on fine bins (0.4 d, where a disc too small
    # for the longest reference misses rods); then a pair that left the grid
    from sessile.analysis.synthetic import planted_domains
    from sessile.engine.cpu import backend

    monkeypatch.setattr(backend, "REFRESH_MIN_CELLS", 0)
    c, _ = planted_domains(n_side=2, patch_size=10.0, length=(1.2, 7.0), seed=3)  # long rods end to end with short
    v = 0.5 * np.log(4) * (c.x - c.x.mean(axis=0))
    v[:4] = [[60.0, 5.0], [-40.0, 30.0], [0.0, -50.0], [20.0, 20.0]]
    sim = _sim(Colony(x=c.x, u=c.u, length=c.length, v=v), run={"substeps": 2})
    for _ in range(120):
        sim._advance()
    s, b = sim.state, sim.backend
    nl = s.nlist
    mothers = np.array([5, 40, 70], dtype=np.int64)  # newborn rods: slots beyond n_build
    b.divide(s, mothers, np.full(3, 0.5), np.full(6, 9.0), np.arange(1000, 1006, dtype=np.int64), sim.t)
    assert s.n > nl.n_build and nl.stale[: s.n].any()  # born and refreshed since the last build
    lam = max(nl.lam_floor, 1.02)
    cutoff = b.body[0] + b.skin
    for grid in (nl.grid, _reference_grid(s, 0.4)):
        for flagged in (np.argsort(-nl.moves[: s.n])[:6], np.arange(s.n)):
            _check_refresh(s, flagged, lam, cutoff, grid)
    # two rods side by side, 30 d beyond the right edge of the grid: refresh one (its
    # reference is then outside the grid, binned into the clamped edge column), then the other
    pos, axis, half = s.rods.pos, s.rods.axis, s.rods.half
    a, bb = 0, 1
    right = nl.grid[0][0] + nl.grid[0][2] * nl.grid[0][3]
    pos[a] = [right + 30.0, 0.0]
    pos[bb] = [right + 30.0, 1.2]
    axis[a] = axis[bb] = [1.0, 0.0]
    first = _check_refresh(s, [bb], lam, cutoff, nl.grid)
    second = _check_refresh(first, [a], lam, cutoff, first.nlist.grid)
    assert bb in second.nlist.nbr[a, : second.nlist.count[a]]


def test_parallel_kernels_equal_their_serial_twins_bit_for_bit():
    # with the half kick (dt != 0): numba's parfors once dropped writes to arrays taken
    # from the grouped (tuple) arguments, which an evaluation with dt = 0 does not see
    from sessile.analysis.synthetic import planted_domains
    from sessile.engine.cpu import kernels, neighbours

    c, _ = planted_domains(n_side=11, seed=2)
    v = 0.5 * np.log(4) * (c.x - c.x.mean(axis=0))
    sim = _sim(Colony(x=c.x, u=c.u, length=c.length, v=v, omega=np.full((c.n, 1), 0.3)))
    s, b = sim.state, sim.backend
    assert s.n >= 2048 and b.nchunks >= 1

    def copied():
        return type(s.rods)(*(a.copy() for a in s.rods)), type(s.nlist.arrays)(*(a.copy() for a in s.nlist.arrays))

    results = []
    for drift, forces, build in ((kernels.drift, kernels.forces, neighbours.build_neighbours),
                                 (kernels.drift_serial, kernels.forces_serial, neighbours.build_neighbours_serial)):
        rods, lists = copied()
        moves = np.zeros(s.capacity)
        out = [drift(s.n, b.nchunks, 1e-3, 1.001, rods, b.body, lists.ref_ends, moves, (0.5, -0.5, 1.0))]
        out.append(forces(s.n, b.nchunks, rods, lists, b.law, b.drag, np.zeros((b.nchunks, s.capacity, 3)), 1e-3))
        out.append(build(s.n, rods, b.body[0], b.skin, lists))
        results.append((out, rods, lists, moves))
    (out_p, rods_p, lists_p, moves_p), (out_s, rods_s, lists_s, moves_s) = results
    assert out_p == out_s
    for name in rods_p._fields:
        np.testing.assert_array_equal(getattr(rods_p, name), getattr(rods_s, name), err_msg=name)
    for name in lists_p._fields:
        np.testing.assert_array_equal(getattr(lists_p, name), getattr(lists_s, name), err_msg=name)
    np.testing.assert_array_equal(moves_p, moves_s)
    assert not np.array_equal(rods_p.omega, s.rods.omega)  # the kick did change the copies


def test_the_driver_goes_through_the_backend_protocol():
    # simulation.py never indexes engine arrays: every access is a Backend method
    import inspect

    from sessile import simulation
    from sessile.engine.backend import Backend

    source = inspect.getsource(simulation)
    for name in ("pos", "vel", "axis", "nbr", "force", "rods", "lineage", "nlist"):
        assert f"state.{name}" not in source and f"s.{name}[" not in source
    for method in ("allocate", "load", "snapshot", "rebuild", "compute_forces", "step", "dividing", "divide"):
        assert hasattr(Backend, method)


def test_kernels_are_ready_before_the_timed_run(monkeypatch):
    # every kernel is loaded (or compiled, with one log line) when the Simulation is built,
    # so run() times no compilation; the line appears only when loading is slow
    import logging

    from sessile.engine.cpu import backend, division, kernels, neighbours

    messages = []
    handler = logging.Handler(logging.WARNING)
    handler.emit = lambda record: messages.append(record.getMessage())
    backend.log.addHandler(handler)  # the CLI tests may have stopped "sessile" propagating
    try:
        monkeypatch.setattr(backend, "_warm", False)
        monkeypatch.setattr(backend, "COMPILE_NOTICE_AFTER", 0.05)
        allocate = backend.CPUBackend.allocate

        def slow_allocate(self, capacity=64):  # as slow as a compilation, for the notice
            import time

            time.sleep(0.3)
            return allocate(self, capacity)

        monkeypatch.setattr(backend.CPUBackend, "allocate", slow_allocate)
        backend.warm_up()
        assert messages.count("compiling kernels (first run only)...") == 1
        for kernel in (kernels.drift, kernels.drift_serial, kernels.forces, kernels.forces_serial,
                       neighbours.build_neighbours, neighbours.build_neighbours_serial, neighbours.refresh_rows,
                       neighbours.locality_order, division.divide, division.dividing):
            assert kernel.signatures, kernel
        messages.clear()
        assert backend.warm_up() == 0.0  # once per process
        assert not messages
    finally:
        backend.log.removeHandler(handler)


def test_thread_governor_runs_on_the_free_cores(monkeypatch):
    from sessile.engine.cpu import threads

    clock = {"wall": 0.0, "busy": 0.0, "own": 0.0}
    monkeypatch.setattr(threads.time, "perf_counter", lambda: clock["wall"])
    monkeypatch.setattr(threads, "_cpu_busy", lambda: clock["busy"])
    monkeypatch.setattr(threads, "_own_cpu", lambda: clock["own"])
    monkeypatch.setattr(threads.os, "cpu_count", lambda: 2)
    monkeypatch.setattr(threads.numba, "set_num_threads", lambda k: None)
    gov = threads.ThreadGovernor(2)
    seen = []
    for others in (0.0, 1.0, 1.0, 0.1, 0.7):  # cores used by other processes in each interval
        clock["wall"] += 1.0
        clock["own"] += 1.5
        clock["busy"] += 1.5 + others
        seen.append(gov.tick())
    assert seen == [2, 1, 1, 2, 1]
    assert threads.ThreadGovernor(2, adaptive=False).tick() == 2


def test_results_do_not_depend_on_the_active_thread_count(monkeypatch):
    # the governor may change the threads at any step: the chunks, hence the bits, stay
    import numba

    from sessile.analysis.synthetic import planted_domains
    from sessile.engine.cpu import threads

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 threads")
    c, _ = planted_domains(n_side=11, seed=2)
    start = Colony(x=c.x, u=c.u, length=c.length, v=0.5 * np.log(4) * (c.x - c.x.mean(axis=0)))
    cfg = load_config(preset="thesis", overrides={"run": {"seed": 1, "threads": 2}})
    fixed = Simulation(cfg, colony=start)
    fixed.run(steps=40, progress=False)
    flip = iter(range(10**6))

    def alternate(self):
        self.threads = 1 + next(flip) % 2
        numba.set_num_threads(self.threads)
        return self.threads

    monkeypatch.setattr(threads.ThreadGovernor, "tick", alternate)
    varied = Simulation(cfg, colony=start)
    varied.backend.governor.adaptive = True
    varied.run(steps=40, progress=False)
    numba.set_num_threads(2)
    a, b = fixed.colony(), varied.colony()
    assert next(flip) > 40
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.v, b.v)


def test_an_explicit_thread_count_is_kept_after_the_warm_up(monkeypatch):
    import numba

    from sessile.engine.cpu import backend

    monkeypatch.setattr(backend, "_warm", False)  # warm up again inside this Simulation
    sim = Simulation(load_config(preset="thesis", overrides={"run": {"threads": 1}}))
    assert numba.get_num_threads() == 1 and sim.backend.nchunks == 1 and not sim.backend.governor.adaptive
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
