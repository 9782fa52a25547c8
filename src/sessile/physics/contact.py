"""The pair contact law of the Volfson model in 2D (thesis eqs 2.5-2.7, MODEL-NOTES).

Plain scalar Python; the engine compiles it with ``numba.njit(inline="always")``.

Each pair of rods interacts through one pair of virtual spheres of diameter d
placed at the closest points of the two axis segments. With r_ij the distance of
the sphere centres, the overlap is delta = d - r_ij and n_ij points from j to i:

    F_n = max(0, k_n delta^(3/2) - gamma_n M_e delta v_n)            (2.6, clamped)
    F_t = -gamma_t M_e delta^(1/2) v_t,   |F_t| <= mu F_n             (2.7, capped)
    F_ij = F_n n_ij + F_t                                              (2.5)

M_e = m_i m_j / (m_i + m_j). The relative velocity is taken at the contact point
c (the midpoint of the two sphere centres) and includes omega x r for both
bodies. The torques act about each centre of mass with the force applied at c,
so total force and total torque about any origin cancel exactly.
"""
from __future__ import annotations

import math

from .geometry import segment_parameters

__all__ = ["contact_law", "pair_contact_2d", "pair_force_2d"]


def contact_law(overlap, vn, vtx, vty, vtz, reduced_mass, stiffness, damping_normal, damping_tangential,
                friction):
    """The scalar contact law of one virtual-sphere contact (eqs 2.6-2.7, MODEL-NOTES).

    ``overlap`` delta > 0 [d]; ``vn`` the normal relative velocity v_ij·n_ij and
    ``(vtx, vty, vtz)`` the tangential relative velocity v_t [d / sqrt(d/g)] (vtz = 0
    in 2D); ``reduced_mass`` M_e [rho d^3] (m_i m_j/(m_i + m_j) for two cells, m_i
    against a wall of infinite mass); ``stiffness`` k_n [rho d^3 g / d^(3/2)], the
    dampings gamma_n, gamma_t [sqrt(g/d)] and the Coulomb coefficient ``friction``
    (mu_cc or mu_cw).

    Returns ``(fn, ftx, fty, ftz)``: the normal force F_n = max(0, k_n delta^(3/2)
    - gamma_n M_e delta v_n) (clamped, so damping never attracts) and the tangential
    force F_t = -gamma_t M_e delta^(1/2) v_t, scaled down to |F_t| = mu F_n when it
    exceeds the Coulomb cap [rho d^3 g]. Shared by :func:`pair_force_2d`, the 3D
    pair force and the wall contacts, so the law exists once.
    """
    root = math.sqrt(overlap)
    fn = stiffness * overlap * root - damping_normal * reduced_mass * overlap * vn
    if fn < 0.0:
        fn = 0.0
    coef = damping_tangential * reduced_mass * root
    ftx = -coef * vtx
    fty = -coef * vty
    ftz = -coef * vtz
    ft = math.sqrt(ftx * ftx + fty * fty + ftz * ftz)
    cap = friction * fn
    # a selected factor rather than a branch (whether a contact slides is random in a
    # colony); x 1.0 is exact, so the values are those of the branch
    scale = cap / ft if ft > cap else 1.0
    return fn, ftx * scale, fty * scale, ftz * scale


def pair_force_2d(i, j, pos, axis, half, vel, omega, mass, law):
    """Contact force on rod i from rod j, and the torques on both (2D).

    Arrays, indexed by rod: ``pos`` (N, 2) centres [d], ``axis`` (N, 2) unit axes,
    ``half`` (N,) axis half-lengths (l - d)/2, ``vel`` (N, 2) velocities, ``omega``
    (N,) angular velocities about z, ``mass`` (N,). ``law`` is the tuple
    ``(diameter, stiffness, damping_normal, damping_tangential, friction)``.

    Returns ``(fx, fy, torque_i, torque_j, overlap)``: the force on i (the force
    on j is its negative), the z-torques about each centre of mass, and the
    overlap delta (<= 0 when the rods do not touch, then all forces are zero).
    The law itself is :func:`pair_contact_2d`, on the two rods' values.
    """
    return pair_contact_2d(pos[i, 0], pos[i, 1], axis[i, 0], axis[i, 1], half[i], vel[i, 0], vel[i, 1], omega[i],
                           mass[i], pos[j, 0], pos[j, 1], axis[j, 0], axis[j, 1], half[j], vel[j, 0], vel[j, 1],
                           omega[j], mass[j], law)


def pair_contact_2d(xi, yi, uxi, uyi, hi, vxi, vyi, wi, mi, xj, yj, uxj, uyj, hj, vxj, vyj, wj, mj, law):
    """:func:`pair_force_2d` on the values of the two rods instead of arrays.

    Rod i: centre (xi, yi) [d], unit axis (uxi, uyi), axis half-length hi [d], velocity
    (vxi, vyi) [d / sqrt(d/g)], angular velocity wi [sqrt(g/d)], mass mi [rho d^3];
    the same for rod j. Returns what :func:`pair_force_2d` returns.

    Scalars in and out, so that the CPU force kernel can evaluate a block of pairs
    from contiguous copies in a loop that LLVM vectorises (docs/performance.md,
    "Vectorised pair blocks"): the early return and the two branches below compile to
    selects there.
    """
    diameter, stiffness, damping_normal, damping_tangential, friction = law
    rx = xi - xj
    ry = yi - yj
    b = uxi * uxj + uyi * uyj
    s, t = segment_parameters(b, uxi * rx + uyi * ry, uxj * rx + uyj * ry, hi, hj)
    # sphere centres and their separation (from j to i)
    pix = xi + s * uxi
    piy = yi + s * uyi
    pjx = xj + t * uxj
    pjy = yj + t * uyj
    dx = pix - pjx
    dy = piy - pjy
    dist = math.sqrt(dx * dx + dy * dy)
    overlap = diameter - dist
    if overlap <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, overlap
    if dist > 1e-12 * diameter:
        inv_dist = 1.0 / dist
        nx = dx * inv_dist
        ny = dy * inv_dist
    else:  # axes cross: any normal is as good; take the normal of rod i
        nx = -uyi
        ny = uxi
    # contact point and lever arms
    cx = 0.5 * (pix + pjx)
    cy = 0.5 * (piy + pjy)
    aix = cx - xi
    aiy = cy - yi
    ajx = cx - xj
    ajy = cy - yj
    # relative velocity at the contact point, omega x a = (-w a_y, w a_x)
    vrx = (vxi - wi * aiy) - (vxj - wj * ajy)
    vry = (vyi + wi * aix) - (vyj + wj * ajx)
    vn = vrx * nx + vry * ny
    vtx = vrx - vn * nx
    vty = vry - vn * ny
    reduced_mass = mi * mj / (mi + mj)
    fn, ftx, fty, ftz = contact_law(overlap, vn, vtx, vty, 0.0, reduced_mass, stiffness, damping_normal,
                                    damping_tangential, friction)
    fx = fn * nx + ftx
    fy = fn * ny + fty
    torque_i = aix * fy - aiy * fx
    torque_j = -(ajx * fy - ajy * fx)
    return fx, fy, torque_i, torque_j, overlap
