"""The contact law of the Volfson model with 3D vectors: rod-rod and rod-wall (eqs 2.5-2.7).

Plain scalar Python; the 3D CPU engine compiles it with ``numba.njit(inline="always")``.
The law itself (clamped normal force, tangential damping under the Coulomb cap) is
:func:`sessile.physics.contact.contact_law`, the same function the 2D pair force
calls; this module only supplies the 3D geometry and kinematics.

Rod-rod: one pair of virtual spheres of diameter d at the closest points of the two
axis segments, overlap delta = d - r_ij, n_ij from j to i, reduced mass
m_i m_j/(m_i + m_j), friction mu_cc, force applied at the midpoint of the sphere
centres, relative velocity there including omega x a for both bodies.

Rod-wall (MODEL-NOTES, "3D, substrate, walls"): walls are rows of a (n_walls, 7) table
(:data:`WALL_COLUMNS_3D`), three kinds of primitive:

- ``WALL_PLANE`` = 0: columns 1-6 a point p (3) and the unit normal n (3); the cells
  live where (x - p)·n > 0.
- ``WALL_CYLINDER_INSIDE`` = 1: columns 1-3 a point p on the axis, columns 4-6 the
  vector a = R e, the unit axis direction e scaled by the radius R [d]; the cells live
  inside, closer than R to the axis.
- ``WALL_PAD`` = 2: a soft agarose pad lying on the colony, the horizontal plane z = h
  (column 1) with the normal -e_z, and its own Hertz stiffness k_pad [rho d^3 g / d^(3/2)]
  (column 2) and Coulomb coefficient mu_pad (column 3); columns 4-6 are 0. The other kinds
  use the law passed to :func:`sphere_wall_force` (the cells' k_n and mu_cw);
  :func:`sessile.physics.walls.pad_stiffness` derives k_pad from the pad's Young's modulus.

The 3D substrate, its top, a channel's side walls are planes; a well is the inside of
a vertical cylinder, a = (0, 0, R); a pad is a plane. For every kind the depth of a point of
the rod's axis segment is largest at an end of the segment: the height above a plane is linear
along the segment, and the distance from a cylinder's axis is the norm of an affine
function of the segment parameter, hence convex (the 2D argument for
:data:`sessile.physics.walls.CIRCLE_INSIDE`). So each end sphere of a rod is tested on
its own: a tilted rod touches with its deeper end, a rod lying flat with both, and the
two contacts fade out continuously as the rod tilts. The wall has infinite mass
(reduced mass m_i), is at rest, and uses mu_cw (a pad its own mu_pad). For the sphere centre c the overlap is
delta = d/2 - (c - p)·n (plane), d/2 - (h - c_z) (pad) or rho + d/2 - R (cylinder, rho = |c_perp| the distance
of c from the axis, c_perp = (c - p) - ((c - p)·e) e), with the normal n = -c_perp/rho
towards the axis; the force acts at the middle of the overlap, c - (d/2 - delta/2) n,
the same rule as the midpoint of two sphere centres.

Units are reduced: lengths d, masses rho d^3, time sqrt(d/g), forces rho d^3 g,
torques rho d^4 g.
"""
from __future__ import annotations

import math

from .contact import contact_law
from .geometry import segment_parameters

__all__ = ["WALL_PLANE", "WALL_CYLINDER_INSIDE", "WALL_PAD", "WALL_KINDS_3D", "WALL_COLUMNS_3D", "pair_force_3d",
           "sphere_wall_depth", "sphere_wall_force", "wall_overlaps_3d"]

#: Wall primitive kinds, column 0 of a wall row (see :func:`sphere_wall_force`).
WALL_PLANE = 0.0
#: The inside of a cylinder (a well in 3D): point on the axis, axis direction times the radius.
WALL_CYLINDER_INSIDE = 1.0
#: A soft pad on top of the colony: the plane z = h, normal -e_z, with its own stiffness and friction.
WALL_PAD = 2.0
#: Every kind of the 3D wall table.
WALL_KINDS_3D = (WALL_PLANE, WALL_CYLINDER_INSIDE, WALL_PAD)
#: Columns of a row of the 3D wall table: kind, point (3), unit normal (3).
WALL_COLUMNS_3D = 7


def pair_force_3d(i, j, pos, axis, half, vel, omega, mass, law):
    """Contact force on rod i from rod j, and the torques on both (3D).

    Arrays, indexed by rod: ``pos`` (N, 3) centres [d], ``axis`` (N, 3) unit axes,
    ``half`` (N,) axis half-lengths (l - d)/2 [d], ``vel`` (N, 3) [d/sqrt(d/g)],
    ``omega`` (N, 3) space-frame angular velocities [1/sqrt(d/g)], ``mass`` (N,)
    [rho d^3]. ``law = (diameter, stiffness, damping_normal, damping_tangential,
    friction)`` as in :func:`sessile.physics.contact.pair_force_2d`.

    Returns ``(fx, fy, fz, tix, tiy, tiz, tjx, tjy, tjz, overlap)``: the force on i
    (the force on j is its negative), the torques about each centre of mass, and the
    overlap delta (<= 0 when the rods do not touch; then all forces are zero).
    """
    diameter, stiffness, damping_normal, damping_tangential, friction = law
    xi = pos[i, 0]
    yi = pos[i, 1]
    zi = pos[i, 2]
    xj = pos[j, 0]
    yj = pos[j, 1]
    zj = pos[j, 2]
    uxi = axis[i, 0]
    uyi = axis[i, 1]
    uzi = axis[i, 2]
    uxj = axis[j, 0]
    uyj = axis[j, 1]
    uzj = axis[j, 2]
    rx = xi - xj
    ry = yi - yj
    rz = zi - zj
    b = uxi * uxj + uyi * uyj + uzi * uzj
    s, t = segment_parameters(b, uxi * rx + uyi * ry + uzi * rz, uxj * rx + uyj * ry + uzj * rz,
                              half[i], half[j])
    pix = xi + s * uxi
    piy = yi + s * uyi
    piz = zi + s * uzi
    pjx = xj + t * uxj
    pjy = yj + t * uyj
    pjz = zj + t * uzj
    dx = pix - pjx
    dy = piy - pjy
    dz = piz - pjz
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    overlap = diameter - dist
    if overlap <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, overlap
    if dist > 1e-12 * diameter:
        inv = 1.0 / dist
        nx = dx * inv
        ny = dy * inv
        nz = dz * inv
    else:
        # the axes cross: any normal to both is as good; u_i x u_j, or for parallel
        # axes a normal of u_i (u_i x e_z, or u_i x e_x when u_i is along z)
        nx = uyi * uzj - uzi * uyj
        ny = uzi * uxj - uxi * uzj
        nz = uxi * uyj - uyi * uxj
        norm = math.sqrt(nx * nx + ny * ny + nz * nz)
        if norm < 1e-6:
            nx = uyi
            ny = -uxi
            nz = 0.0
            norm = math.sqrt(nx * nx + ny * ny)
            if norm < 1e-6:
                nx = 0.0
                ny = uzi
                nz = -uyi
                norm = math.sqrt(ny * ny + nz * nz)
        nx /= norm
        ny /= norm
        nz /= norm
    cx = 0.5 * (pix + pjx)
    cy = 0.5 * (piy + pjy)
    cz = 0.5 * (piz + pjz)
    aix = cx - xi
    aiy = cy - yi
    aiz = cz - zi
    ajx = cx - xj
    ajy = cy - yj
    ajz = cz - zj
    wix = omega[i, 0]
    wiy = omega[i, 1]
    wiz = omega[i, 2]
    wjx = omega[j, 0]
    wjy = omega[j, 1]
    wjz = omega[j, 2]
    # relative velocity at the contact point: (v_i + w_i x a_i) - (v_j + w_j x a_j)
    vrx = (vel[i, 0] + wiy * aiz - wiz * aiy) - (vel[j, 0] + wjy * ajz - wjz * ajy)
    vry = (vel[i, 1] + wiz * aix - wix * aiz) - (vel[j, 1] + wjz * ajx - wjx * ajz)
    vrz = (vel[i, 2] + wix * aiy - wiy * aix) - (vel[j, 2] + wjx * ajy - wjy * ajx)
    vn = vrx * nx + vry * ny + vrz * nz
    reduced_mass = mass[i] * mass[j] / (mass[i] + mass[j])
    fn, ftx, fty, ftz = contact_law(overlap, vn, vrx - vn * nx, vry - vn * ny, vrz - vn * nz, reduced_mass,
                                    stiffness, damping_normal, damping_tangential, friction)
    fx = fn * nx + ftx
    fy = fn * ny + fty
    fz = fn * nz + ftz
    return (fx, fy, fz,
            aiy * fz - aiz * fy, aiz * fx - aix * fz, aix * fy - aiy * fx,
            -(ajy * fz - ajz * fy), -(ajz * fx - ajx * fz), -(ajx * fy - ajy * fx),
            overlap)


def sphere_wall_depth(cx, cy, cz, wall, radius):
    """Overlap delta [d] of the sphere of centre ``(cx, cy, cz)`` and radius ``radius`` (d/2)
    with one wall row (7,), and the wall's unit normal ``(nx, ny, nz)`` at the contact,
    pointing into the cells' side (module docstring). Returns ``(delta, nx, ny, nz)``;
    delta <= 0 out of contact. A sphere centre on a cylinder's axis is out of contact
    (R > d/2), with the normal (0, 0, 0)."""
    if wall[0] == WALL_CYLINDER_INSIDE:
        ax = wall[4]
        ay = wall[5]
        az = wall[6]
        big_r = math.sqrt(ax * ax + ay * ay + az * az)
        ex = ax / big_r
        ey = ay / big_r
        ez = az / big_r
        rx = cx - wall[1]
        ry = cy - wall[2]
        rz = cz - wall[3]
        along = rx * ex + ry * ey + rz * ez
        px = rx - along * ex
        py = ry - along * ey
        pz = rz - along * ez
        rho = math.sqrt(px * px + py * py + pz * pz)
        if rho > 0.0:
            return rho + radius - big_r, -px / rho, -py / rho, -pz / rho
        return radius - big_r, 0.0, 0.0, 0.0
    if wall[0] == WALL_PAD:
        return radius - (wall[1] - cz), 0.0, 0.0, -1.0
    nx = wall[4]
    ny = wall[5]
    nz = wall[6]
    height = (cx - wall[1]) * nx + (cy - wall[2]) * ny + (cz - wall[3]) * nz
    return radius - height, nx, ny, nz


def sphere_wall_force(cx, cy, cz, xx, xy, xz, vx, vy, vz, wx, wy, wz, mass, wall, law):
    """Contact force of one wall on one virtual sphere of a rod, and its torque about the rod's centre.

    ``(cx, cy, cz)`` the sphere centre (an axis end) [d]; ``(xx, xy, xz)``,
    ``(vx, vy, vz)``, ``(wx, wy, wz)`` the rod's centre, velocity and space-frame
    angular velocity; ``mass`` m [rho d^3] (the reduced mass against a wall of
    infinite mass). ``wall`` is one row of the wall table (7,): ``(kind, ...)`` with
    kind :data:`WALL_PLANE` ``(0, px, py, pz, nx, ny, nz)``, a point p on the plane and
    the unit normal n into the cells' side, or :data:`WALL_CYLINDER_INSIDE` ``(1, px,
    py, pz, R ex, R ey, R ez)``, a point on the axis and the axis direction times the
    radius (:func:`sphere_wall_depth`), or :data:`WALL_PAD` ``(2, h, k_pad, mu_pad, 0, 0,
    0)``. ``law = (diameter, stiffness, damping_normal, damping_tangential, friction)`` with
    friction mu_cw; a pad row replaces the stiffness and the friction with its own (the
    dampings stay the cells').

    Returns ``(fx, fy, fz, tx, ty, tz, overlap, virial)`` [rho d^3 g], [rho d^4 g], [d],
    [rho d^4 g] (zeros and overlap <= 0 out of contact): ``virial`` = 2 F . (x - x_c), x_c =
    c - (d/2 - delta/2) n the contact point, the pair virial F_ij . (x_i - x_j) of the rod and
    its mirror image across the wall (the contact pressure of pressure-limited growth).
    """
    diameter, stiffness, damping_normal, damping_tangential, friction = law
    overlap, nx, ny, nz = sphere_wall_depth(cx, cy, cz, wall, 0.5 * diameter)
    if overlap <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, overlap, 0.0
    if wall[0] == WALL_PAD:
        stiffness = wall[2]
        friction = wall[3]
    reach = 0.5 * diameter - 0.5 * overlap
    ax = cx - reach * nx - xx
    ay = cy - reach * ny - xy
    az = cz - reach * nz - xz
    vrx = vx + wy * az - wz * ay
    vry = vy + wz * ax - wx * az
    vrz = vz + wx * ay - wy * ax
    vn = vrx * nx + vry * ny + vrz * nz
    fn, ftx, fty, ftz = contact_law(overlap, vn, vrx - vn * nx, vry - vn * ny, vrz - vn * nz, mass,
                                    stiffness, damping_normal, damping_tangential, friction)
    fx = fn * nx + ftx
    fy = fn * ny + fty
    fz = fn * nz + ftz
    return (fx, fy, fz, ay * fz - az * fy, az * fx - ax * fz, ax * fy - ay * fx, overlap,
            -2.0 * (ax * fx + ay * fy + az * fz))


def wall_overlaps_3d(x, u, length, table, diameter):
    """Largest overlap [d] of each rod's end spheres with any wall, (N,), plain numpy (checks, tests).

    ``x`` (N, 3) centres, ``u`` (N, 3) unit axes, ``length`` (N,) [d]; ``table`` the
    (n_walls, 7) wall table (planes, cylinder insides, a pad). -inf when there are no walls.
    The 3D counterpart of :func:`sessile.physics.walls.wall_overlaps`, for the check that
    seeds clear the walls (an independent numpy transcription, not the kernel's function).
    """
    import numpy as np

    x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
    u = np.asarray(u, dtype=np.float64).reshape(-1, 3)
    h = 0.5 * (np.asarray(length, dtype=np.float64) - diameter)
    out = np.full(len(x), -np.inf)
    for wall in np.asarray(table, dtype=np.float64).reshape(-1, WALL_COLUMNS_3D):
        if wall[0] not in WALL_KINDS_3D:
            raise ValueError(f"unknown 3D wall kind {wall[0]!r}")
        for sign in (-1.0, 1.0):
            c = x + sign * h[:, None] * u
            if wall[0] == WALL_PLANE:
                depth = 0.5 * diameter - (c - wall[1:4]) @ wall[4:7]
            elif wall[0] == WALL_PAD:
                depth = 0.5 * diameter - (wall[1] - c[:, 2])
            else:
                e = wall[4:7] / np.linalg.norm(wall[4:7])
                r = c - wall[1:4]
                depth = np.linalg.norm(r - (r @ e)[:, None] * e, axis=1) + 0.5 * diameter - np.linalg.norm(wall[4:7])
            out = np.maximum(out, depth)
    return out
