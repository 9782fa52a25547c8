"""Overdamped dynamics (physics.dynamics = "overdamped"): terminal motion under a constant
force and torque, the relaxation of an overlap against the analytic solution of the
overdamped Hertz ODE, the stability bound of the sub-steps, and a growing colony."""
import math

import numpy as np
import pytest

from sessile import Colony, load_config
from sessile.engine.cpu import kernels
from sessile.simulation import Simulation


def _config(**sections):
    over = {"physics": {"dynamics": "overdamped", "friction_length": 1.0, "stiffness": 1e4},
            "growth": {"rate": 1e-12}, "run": {"threads": 1}}
    for section, values in sections.items():
        over.setdefault(section, {}).update(values)
    return load_config(preset="thesis", overrides=over)


def test_a_lone_growing_rod_moves_at_the_terminal_velocity_of_its_friction():
    """Constant force F and torque T on one rod of length l(t) = l0 e^(alpha t) (growing).

    Overdamped: v = F / (zeta l), omega = T / (zeta l^3 / 12), so
    x(t) = F / (zeta l0 alpha) (1 - e^(-alpha t)) and
    theta(t) = 12 T / (3 zeta l0^3 alpha) (1 - e^(-3 alpha t)). The drift kernel is
    forward Euler in the positions with exact growth, so the error is O(dt).
    """
    zeta, alpha, l0 = 0.7, 2 * math.log(2), 3.0
    cfg = _config(physics={"friction_length": zeta}, growth={"rate": alpha})
    sim = Simulation(cfg, colony=Colony(x=np.zeros((1, 2)), u=np.array([[1.0, 0.0]]), length=np.array([l0])))
    s, b = sim.state, sim.backend
    force, torque = np.array([2.0, -1.0]), 0.5
    dt, steps = 1e-4, 5000
    growth = 1.0 + alpha * dt
    for _ in range(steps):
        s.rods.force[0] = force
        s.rods.torque[0] = torque
        kernels.drift_overdamped_serial(s.n, b.nchunks, dt, growth, s.rods, b.body + (b.zeta,), s.nlist.arrays,
                                        s.nlist.moves, (0.0, 0.0, 1.0))
    t = steps * dt
    rate = math.log(growth) / dt  # the growth the kernel applies, l0 (1 + alpha dt)^k
    x = force / (zeta * l0 * rate) * (1 - math.exp(-rate * t))
    theta = 12 * torque / (3 * zeta * l0 ** 3 * rate) * (1 - math.exp(-3 * rate * t))
    np.testing.assert_allclose(s.rods.pos[0], x, rtol=2e-4)
    assert s.rods.theta[0] == pytest.approx(theta, rel=5e-4)
    # the velocities stored are those of the last move, F / (zeta l) at its length
    l_last = l0 * growth ** (steps - 1)
    np.testing.assert_allclose(s.rods.vel[0], force / (zeta * l_last), rtol=1e-12)
    assert s.rods.omega[0] == pytest.approx(12 * torque / (zeta * l_last ** 3), rel=1e-12)


def _head_on(substeps, delta0=0.2, length=3.0):
    cfg = _config(run={"substeps": substeps, "dt": 1e-3})
    h = 0.5 * (length - 1.0)
    gap = 2 * h + 1.0 - delta0  # centre distance: tips overlap by delta0
    colony = Colony(x=np.array([[-gap / 2, 0.0], [gap / 2, 0.0]]), u=np.array([[1.0, 0.0], [1.0, 0.0]]),
                    length=np.full(2, length))
    return Simulation(cfg, colony=colony), cfg


def test_an_overlap_of_two_rods_relaxes_as_the_overdamped_hertz_ode():
    """Two equal rods (length l, friction zeta l each) on one line, their tips overlapping by
    delta. The only force is the Hertz repulsion F = k_n delta^(3/2) along the line (no
    damping terms in the overdamped model, no lever arm: no torque), so each tip moves at
    F / (zeta l) and

        d delta / dt = -2 k_n delta^(3/2) / (zeta l).

    With y = delta^(-1/2): dy/dt = -(1/2) delta^(-3/2) d delta/dt = k_n / (zeta l), hence

        delta(t) = (delta0^(-1/2) + k_n t / (zeta l))^(-2).

    Forward Euler converges at first order: the error halves with the sub-step.
    """
    errors = []
    for substeps in (80, 160):
        sim, cfg = _head_on(substeps)
        k, zeta, length, d0 = cfg.physics.stiffness, cfg.physics.friction_length, 3.0, 0.2
        times, measured = [], []
        for _ in range(20):
            sim.run(steps=2, progress=False)
            x = sim.backend.snapshot(sim.state, ("x",))["x"]
            measured.append(1.0 - (abs(x[1, 0] - x[0, 0]) - (length - 1.0)))
            times.append(sim.t)
        times, measured = np.array(times), np.array(measured)
        exact = (d0 ** -0.5 + k * times / (zeta * length)) ** -2
        assert measured[-1] < 0.1 * d0  # it did relax
        errors.append(np.max(np.abs(measured - exact) / exact))
        assert np.abs(sim.backend.snapshot(sim.state, ("x",))["x"][:, 1]).max() == 0.0
    assert errors[0] < 0.025
    assert errors[1] == pytest.approx(errors[0] / 2, rel=0.15)  # first order in the sub-step


def test_the_sub_steps_keep_dt_lambda_below_one():
    sim, cfg = _head_on("auto", delta0=0.3)
    rate = sim.backend.compute_forces(sim.state)[1]
    # the bound: 1.5 k delta^(1/2) (1/zeta_t + arm^2/zeta_r) for each rod, arm = h + d/2 = l/2
    zeta, length, k = 1.0, 3.0, cfg.physics.stiffness
    expected = 1.5 * k * math.sqrt(0.3) * 2 * (1 / (zeta * length) + (length / 2) ** 2 / (zeta * length ** 3 / 12))
    assert rate == pytest.approx(expected, rel=1e-12)
    n = sim.stepper.substeps()
    assert n == math.ceil(cfg.run.dt * expected / 1.0)
    assert cfg.run.dt / n * expected <= 1.0 < cfg.run.dt / (n - 1) * expected


def test_an_overdamped_colony_grows_and_never_overshoots():
    """A soft overdamped colony grows to 60 cells; its overlaps stay small and positive forces
    only push (no velocity-dependent terms)."""
    cfg = load_config(preset="thesis", overrides={
        "physics": {"dynamics": "overdamped", "stiffness": 2e4, "friction_length": 1.0}, "run": {"threads": 1}})
    sim = Simulation(cfg)
    sim.run(until_cells=60, progress=False)
    assert sim.n >= 60
    max_overlap, _ = sim.backend.compute_forces(sim.state)
    assert 0 < max_overlap < 0.2
    assert sim.mean_substeps >= 1.0


def test_overdamped_runs_in_a_channel_with_walls():
    cfg = load_config(preset="thesis", overrides={
        "physics": {"dynamics": "overdamped", "stiffness": 2e4, "friction_length": 1.0},
        "walls": {"kind": "channel", "width": 4.0, "length": 20.0}, "run": {"threads": 1}})
    sim = Simulation(cfg)
    sim.run(until_time=2.5, progress=False)
    x = sim.backend.snapshot(sim.state, ("x",))["x"]
    assert np.abs(x[:, 1]).max() < 1.5 + 0.1 and np.abs(x[:, 0]).max() <= 10.0
    assert sim.next_id > sim.n + 10  # cells were born and left


def test_every_overdamped_move_respects_the_bound():
    """With run.substeps = "auto" every sub-step h of an overdamped run satisfies
    h lambda <= 1 for the bound lambda of the forces it moves with, including the first
    move after a contact appears (the rest of a step is re-split)."""
    cfg = load_config(preset="thesis", overrides={
        "physics": {"dynamics": "overdamped", "stiffness": 2e4, "friction_length": 1.0}, "run": {"threads": 1}})
    sim = Simulation(cfg)
    products = []
    step = sim.backend.step

    def recording(state, h, growth):
        products.append(h * sim.stepper.rate2)
        assert growth == 1.0 + cfg.growth.rate * h
        return step(state, h, growth)

    sim.backend.step = recording
    sim.run(until_cells=40, progress=False)
    assert max(products) <= 1.0 + 1e-12
    assert max(products) > 0.5 and len(products) > 2 * sim.step  # the bound binds, sub-steps were taken


def test_the_speed_bound_of_an_overdamped_run_is_its_response_to_the_largest_overlap():
    from sessile.checks import contact_speed

    cfg = _config(physics={"friction_length": 2.0, "stiffness": 1e5})
    length = max(cfg.growth.fraction_min * cfg.growth.split_min, 1.0)
    force = 1e5 * cfg.run.max_overlap ** 1.5
    expected = force * (1 / (2.0 * length) + (length / 2) ** 2 / (2.0 * length ** 3 / 12))
    assert contact_speed(cfg) == pytest.approx(expected, rel=1e-12)
    inertial = load_config(preset="thesis", overrides={"physics": {"stiffness": 1e5}})
    assert contact_speed(inertial) < contact_speed(cfg)


def test_a_resumed_overdamped_run_equals_a_straight_one_bit_for_bit(tmp_path):
    from sessile.writers import TrajectoryOutput

    cfg = load_config(preset="thesis", overrides={
        "physics": {"dynamics": "overdamped", "stiffness": 2e4, "friction_length": 1.0},
        "walls": {"kind": "channel", "width": 4.0, "length": 16.0}, "run": {"threads": 1}})
    full = Simulation(cfg)
    full.run(steps=1800, progress=False)
    part = Simulation(cfg)
    part.attach(TrajectoryOutput(tmp_path / "od.h5", interval=0.1))
    part.run(steps=977, progress=False)
    resumed = Simulation.resume(tmp_path / "od.h5")
    resumed.run(steps=1800 - 977, progress=False)
    a, b = full.backend.snapshot(full.state), resumed.backend.snapshot(resumed.state)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert full.exited > 0 and full.mean_substeps > 1
