"""3D rigid-body rotation: quaternion helpers and the torque-free symmetric top (analytic cases)."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from sessile import Colony
from sessile.engine.cpu3d.backend import CPU3DBackend
from sessile.physics import bodies, rigid
from types import SimpleNamespace

FREE = SimpleNamespace(diameter=1.0, density=1.0, stiffness=2e6, damping_normal=155.0, damping_tangential=471.0,
                       friction_cell=0.8, friction_wall=0.8, drag=0.0)


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def test_quaternion_helpers_agree_with_scipy_rotation():
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = _unit(rng.normal(size=4))
        rot = Rotation.from_quat([q[1], q[2], q[3], q[0]])  # scipy: scalar last
        v = rng.normal(size=3)
        assert np.allclose(rigid.quat_rotate(*q, *v), rot.apply(v), atol=1e-14)
        assert np.allclose(rigid.quat_axis(*q), rot.apply([0.0, 0.0, 1.0]), atol=1e-14)
        p = _unit(rng.normal(size=4))
        rp = Rotation.from_quat([p[1], p[2], p[3], p[0]])
        pq = rigid.quat_multiply(*p, *q)
        assert np.allclose((rp * rot).apply(v), rigid.quat_rotate(*pq, *v), atol=1e-13)
        u = rng.normal(size=3)
        assert np.allclose(rigid.quat_axis(*rigid.quat_from_axis(*u)), _unit(u), atol=1e-14)
    # the thesis's D(q) (eq 3.1) maps space to body: D^T e_z is the axis
    q0, q1, q2, q3 = _unit([0.3, -0.5, 0.7, 0.2])
    D = np.array([[q0**2 + q1**2 - q2**2 - q3**2, 2 * (q1 * q2 + q0 * q3), 2 * (q1 * q3 - q0 * q2)],
                  [2 * (q1 * q2 - q0 * q3), q0**2 - q1**2 + q2**2 - q3**2, 2 * (q2 * q3 + q0 * q1)],
                  [2 * (q1 * q3 + q0 * q2), 2 * (q2 * q3 - q0 * q1), q0**2 - q1**2 - q2**2 + q3**2]])
    assert np.allclose(D.T @ [0, 0, 1], rigid.quat_axis(q0, q1, q2, q3), atol=1e-15)
    assert np.allclose(rigid.quat_axis(*rigid.quat_from_axis(0.0, 0.0, -1.0)), [0, 0, -1], atol=1e-15)


def test_inertia_conversions_are_inverse():
    u = _unit([0.2, -0.4, 0.9])
    w = np.array([0.3, 1.1, -0.7])
    ia, ip = 0.11, 0.93
    L = rigid.angular_momentum(*u, *w, ia, ip)
    tensor = ip * np.eye(3) + (ia - ip) * np.outer(u, u)
    assert np.allclose(L, tensor @ w, atol=1e-15)
    assert np.allclose(rigid.angular_velocity(*u, *L, ia, ip), w, atol=1e-14)


def _engine_top(length, u0, w0, dt, steps):
    """A lone rod in free space (no gravity, walls or drag) stepped by the 3D engine."""
    backend = CPU3DBackend(FREE, skin=0.5, threads=1, gravity=0.0)
    state = backend.allocate(4)
    col = Colony(x=[[0.0, 0.0, 0.0]], u=[u0], length=[length], id=[0], parent=[-1], l_split=[1e9],
                 birth_time=[0.0], v=np.zeros((1, 3)), omega=[w0])
    backend.load(state, col)
    backend.rebuild(state)
    backend.compute_forces(state)
    out = []
    for k in range(steps):
        backend.step(state, dt, 1.0)
        out.append(backend.snapshot(state, ("q", "u", "omega")))
    return out


def test_torque_free_symmetric_top_precesses_at_the_analytic_rates():
    length = 3.0
    ia = bodies.inertia_axis(length, 1.0, 1.0)
    ip = bodies.inertia_perp(length, 1.0, 1.0)
    u0 = _unit([1.0, 0.2, 0.4])
    w0 = np.array([0.4, -1.3, 2.1])  # spin about the axis and a tumble
    L = ip * w0 + (ia - ip) * (u0 @ w0) * u0
    Lmag = np.linalg.norm(L)
    energy0 = 0.5 * w0 @ L
    w3 = u0 @ w0  # spin about the symmetry axis (body frame), constant
    precession = Lmag / ip  # space frame: u turns about L at this rate
    body_rate = (ia / ip - 1.0) * w3  # body frame: omega_perp turns about e_z at this rate
    dt = 1e-3
    period = 2 * math.pi / precession
    steps = int(20 * period / dt)  # 20 precession periods
    traj = _engine_top(length, u0, w0, dt, steps)
    e_L = L / Lmag
    worst_u = worst_body = worst_E = worst_L = worst_w3 = 0.0
    first_body = None
    for k in (steps // 7, steps // 3, steps - 1):
        t = (k + 1) * dt
        snap = traj[k]
        q, u, w = snap["q"][0], snap["u"][0], snap["omega"][0]
        # space frame: Rodrigues rotation of u0 about L
        a = precession * t
        expected = (u0 * math.cos(a) + np.cross(e_L, u0) * math.sin(a) + e_L * (e_L @ u0) * (1 - math.cos(a)))
        worst_u = max(worst_u, np.abs(u - expected).max())
        # body frame: omega_b = q* omega q; its normal part turns at body_rate about e_z
        wb = Rotation.from_quat([q[1], q[2], q[3], q[0]]).inv().apply(w)
        wb0 = Rotation.from_quat(np.r_[rigid.quat_from_axis(*u0)[1:], rigid.quat_from_axis(*u0)[0]]).inv().apply(w0)
        angle = math.atan2(wb[1], wb[0]) - math.atan2(wb0[1], wb0[0])
        worst_body = max(worst_body, abs(math.remainder(angle - body_rate * t, 2 * math.pi)))
        worst_w3 = max(worst_w3, abs(wb[2] - w3) / abs(w3))
        Lk = ip * w + (ia - ip) * (u @ w) * u
        worst_E = max(worst_E, abs(0.5 * w @ Lk - energy0) / energy0)
        worst_L = max(worst_L, np.abs(Lk - L).max() / Lmag)
    assert steps * dt > 20 * period * 0.99
    # The splitting is exact for a symmetric top: what is left is rounding. |L| random-walks
    # (and L.u) by ~1e-11 relative over the 5e4 steps, which shifts the phase by ~1e-10 rad over 20
    # periods. A merely second-order scheme at this dt would be off by ~(dt |w|)^2 |w| t ~ 1e-4.
    assert worst_u < 1e-8 and worst_body < 1e-8, (worst_u, worst_body)
    assert worst_E < 1e-10 and worst_L < 1e-10 and worst_w3 < 1e-10, (worst_E, worst_L, worst_w3)


def test_free_rotation_agrees_with_eulers_equations_integrated_independently():
    """Thesis eqs 3.5-3.6 (quaternion ODE with Euler's equations in the body frame) by RK45."""
    ia, ip = 0.2, 1.7
    q0 = np.array(rigid.quat_from_axis(0.3, -0.8, 0.5))
    w_space = np.array([1.2, 0.4, -0.9])
    wb0 = Rotation.from_quat(np.r_[q0[1:], q0[0]]).inv().apply(w_space)
    inertia = np.array([ip, ip, ia])

    def rhs(t, y):
        q, wb = y[:4], y[4:]
        dq = 0.5 * np.array(rigid.quat_multiply(*q, 0.0, *wb))
        dw = np.array([(inertia[1] - inertia[2]) * wb[1] * wb[2],
                       (inertia[2] - inertia[0]) * wb[2] * wb[0],
                       (inertia[0] - inertia[1]) * wb[0] * wb[1]]) / inertia
        return np.r_[dq, dw]

    T = 7.3
    sol = solve_ivp(rhs, (0, T), np.r_[q0, wb0], rtol=1e-12, atol=1e-13, method="DOP853")
    q_ref = _unit(sol.y[:4, -1])
    w_ref = Rotation.from_quat(np.r_[q_ref[1:], q_ref[0]]).apply(sol.y[4:, -1])
    # one exact step of length T, and 1000 steps of T/1000: both equal the reference
    for nsteps in (1, 1000):
        q = tuple(q0)
        w = tuple(w_space)
        for _ in range(nsteps):
            out = rigid.free_rotation(*q, *w, ia, ip, T / nsteps)
            q, w = out[:4], out[7:]
        sign = 1.0 if np.dot(q, q_ref) > 0 else -1.0
        assert np.allclose(np.array(q) * sign, q_ref, atol=1e-9), (nsteps, q, q_ref)
        assert np.allclose(w, w_ref, atol=1e-9)


def test_kicks_and_drift_are_second_order_under_a_torque():
    """Under the torque T = k u x e of the potential V = -k u.e (a top in a field), halving dt
    cuts the error about fourfold: the kick / free rotation / kick splitting is second order."""
    ia, ip, k = 0.3, 1.4, 2.0
    e = np.array([0.0, 0.0, 1.0])

    def run(dt, T=2.0):
        q = rigid.quat_from_axis(1.0, 0.0, 0.2)
        w = (0.1, 0.7, 0.5)
        u = rigid.quat_axis(*q)
        for _ in range(int(round(T / dt))):
            tq = k * np.cross(u, e)
            w = rigid.kick(*u, *w, *tq, ia, ip, 0.5 * dt)
            out = rigid.free_rotation(*q, *w, ia, ip, dt)
            q, u, w = out[:4], out[4:7], out[7:]
            tq = k * np.cross(u, e)
            w = rigid.kick(*u, *w, *tq, ia, ip, 0.5 * dt)
        return np.array(u)

    ref = run(1e-4)
    e1 = np.abs(run(0.02) - ref).max()
    e2 = np.abs(run(0.01) - ref).max()
    assert e1 > 1e-8  # the test can see an error at all
    assert 3.0 < e1 / e2 < 5.0, (e1, e2)
