"""Orientation of a rigid symmetric top: unit quaternions and one integrator step (3D).

Plain scalar Python on floats, so that the same source is compiled for the CPU
(``numba.njit(inline="always")`` via :func:`sessile.jit.compile_functions`) and, later,
for CUDA. Units are reduced: lengths in d, masses in rho d^3, time in sqrt(d/g),
inertia in rho d^5, torque in rho d^4 g, angular velocity in 1/sqrt(d/g).

**Convention.** ``q = (q0, q1, q2, q3)`` (scalar first) is the rotation that takes
body-frame vectors to the space frame, ``v^s = q v^b q*``. Its matrix is the
transpose of the thesis's D(q) (eq 3.1), which maps space to body (eq 3.2), so the
rod axis is u = D^T (0, 0, 1)^T = R(q) e_z exactly as in the thesis (§3.1): the
body z axis is the symmetry axis. OVITO stores the same rotation as (x, y, z, w).

**Inertia.** A spherocylinder is a symmetric top: I = diag(I_perp, I_perp, I_axis)
in the body frame (MODEL-NOTES form of eqs 2.2-2.3). In the space frame
I = I_perp 1 + (I_axis - I_perp) u u^T, so L = I omega and omega = I^-1 L need
only the axis u:

    omega = L / I_perp + (1/I_axis - 1/I_perp) (u · L) u.

**Integrator** (docs/model.md, "3D dynamics"). A Strang splitting of the rigid-body
Hamiltonian into kicks and the free rotation (Dullweber, Leimkuhler & McLachlan
1997, J. Chem. Phys. 107:5840): half kick L += (dt/2) T, free rotation for dt, half
kick. For a symmetric top the kinetic energy L^2/(2 I_perp) + (1/I_axis -
1/I_perp) (L·u)^2 / 2 is a sum of two commuting pieces, each a rotation at constant
rate, so the free rotation is solved exactly (:func:`free_rotation`): the scheme is
symplectic, time-reversible, keeps |q| = 1 up to rounding, and integrates a
torque-free top exactly.
"""
from __future__ import annotations

import math

__all__ = ["quat_multiply", "quat_rotate", "quat_normalise", "quat_axis", "quat_from_axis",
           "angular_momentum", "angular_velocity", "kick", "free_rotation"]


def quat_multiply(a0, a1, a2, a3, b0, b1, b2, b3):
    """Hamilton product a b of two quaternions (scalar first); returns 4 floats.

    In matrix form this is Q(a) b with Q of the thesis's eq 3.7.
    """
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


def quat_rotate(q0, q1, q2, q3, vx, vy, vz):
    """The body-frame vector v in the space frame, q v q* = D(q)^T v (eqs 3.1-3.2), for unit q."""
    # v + 2 q_vec x (q_vec x v + q0 v)
    cx = q2 * vz - q3 * vy + q0 * vx
    cy = q3 * vx - q1 * vz + q0 * vy
    cz = q1 * vy - q2 * vx + q0 * vz
    return (vx + 2.0 * (q2 * cz - q3 * cy),
            vy + 2.0 * (q3 * cx - q1 * cz),
            vz + 2.0 * (q1 * cy - q2 * cx))


def quat_normalise(q0, q1, q2, q3):
    """q / |q|; raises nothing: a zero quaternion gives NaNs, which the blow-up check catches."""
    inv = 1.0 / math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    return q0 * inv, q1 * inv, q2 * inv, q3 * inv


def quat_axis(q0, q1, q2, q3):
    """The rod axis u = R(q) e_z: the third row of D(q) (eq 3.1), for unit q."""
    return (2.0 * (q1 * q3 + q0 * q2),
            2.0 * (q2 * q3 - q0 * q1),
            q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3)


def quat_from_axis(ux, uy, uz):
    """A unit quaternion with R(q) e_z = u (the shortest rotation from e_z; u need not be unit).

    The spin about the axis is not determined by u; this choice fixes it. For
    u = -e_z (the shortest rotation is not unique) it is the half turn about e_x.
    """
    norm = math.sqrt(ux * ux + uy * uy + uz * uz)
    ux /= norm
    uy /= norm
    uz /= norm
    # q = (1 + e_z·u, e_z x u) normalised; e_z x u = (-uy, ux, 0)
    w = 1.0 + uz
    if w < 1e-12:
        return 0.0, 1.0, 0.0, 0.0
    return quat_normalise(w, -uy, ux, 0.0)


def angular_momentum(ux, uy, uz, wx, wy, wz, i_axis, i_perp):
    """L = I omega in the space frame, I = I_perp 1 + (I_axis - I_perp) u u^T [rho d^5 / sqrt(d/g)]."""
    c = (i_axis - i_perp) * (ux * wx + uy * wy + uz * wz)
    return i_perp * wx + c * ux, i_perp * wy + c * uy, i_perp * wz + c * uz


def angular_velocity(ux, uy, uz, lx, ly, lz, i_axis, i_perp):
    """omega = I^-1 L in the space frame: L/I_perp + (1/I_axis - 1/I_perp)(u·L) u [1/sqrt(d/g)]."""
    inv_p = 1.0 / i_perp
    c = (1.0 / i_axis - inv_p) * (ux * lx + uy * ly + uz * lz)
    return inv_p * lx + c * ux, inv_p * ly + c * uy, inv_p * lz + c * uz


def kick(ux, uy, uz, wx, wy, wz, tx, ty, tz, i_axis, i_perp, h):
    """Angular velocity after a kick L += h T at fixed orientation: omega + h I^-1 T (eq 3.6 in the space frame)."""
    ax, ay, az = angular_velocity(ux, uy, uz, tx, ty, tz, i_axis, i_perp)
    return wx + h * ax, wy + h * ay, wz + h * az


def free_rotation(q0, q1, q2, q3, wx, wy, wz, i_axis, i_perp, dt):
    """Exact torque-free motion of a symmetric top for a time dt.

    ``q`` the unit orientation, ``(wx, wy, wz)`` the space-frame angular velocity
    [1/sqrt(d/g)], ``i_axis``, ``i_perp`` [rho d^5]. The angular momentum L = I omega
    is constant in space; the axis precesses about it at the rate |L|/I_perp, and
    the body spins about its own axis at (1/I_axis - 1/I_perp)(L·u) on top:

        q(dt) = p_L q p_z,  p_L = (cos(a/2), sin(a/2) L/|L|),  a = |L| dt / I_perp,
                            p_z = (cos(b/2), 0, 0, sin(b/2)),  b = (1/I_axis - 1/I_perp)(L·u) dt.

    Returns ``(q0, q1, q2, q3, ux, uy, uz, wx, wy, wz)``: the new orientation
    (renormalised), its axis, and omega = I^-1 L at the new orientation (L unchanged).
    """
    ux, uy, uz = quat_axis(q0, q1, q2, q3)
    lx, ly, lz = angular_momentum(ux, uy, uz, wx, wy, wz, i_axis, i_perp)
    lmag = math.sqrt(lx * lx + ly * ly + lz * lz)
    lu = lx * ux + ly * uy + lz * uz
    half_b = 0.5 * (1.0 / i_axis - 1.0 / i_perp) * lu * dt
    # body spin first (right factor), then the precession about L (left factor)
    cb = math.cos(half_b)
    sb = math.sin(half_b)
    r0, r1, r2, r3 = quat_multiply(q0, q1, q2, q3, cb, 0.0, 0.0, sb)
    if lmag > 0.0:
        half_a = 0.5 * lmag * dt / i_perp
        s = math.sin(half_a) / lmag
        r0, r1, r2, r3 = quat_multiply(math.cos(half_a), s * lx, s * ly, s * lz, r0, r1, r2, r3)
    r0, r1, r2, r3 = quat_normalise(r0, r1, r2, r3)
    ux, uy, uz = quat_axis(r0, r1, r2, r3)
    wx, wy, wz = angular_velocity(ux, uy, uz, lx, ly, lz, i_axis, i_perp)
    return r0, r1, r2, r3, ux, uy, uz, wx, wy, wz
