"""numba CPU kernels of the 3D integration: arrays in, arrays out, no I/O, no state.

``rods`` is a :class:`sessile.engine.state3d.Rods3` and ``lists`` a
:class:`sessile.engine.state3d.ListArrays3`; shapes and units are documented there.
The step is the splitting of docs/model.md, "3D dynamics":

1. :func:`drift`: half kick v += dt/2 F/m, omega += dt/2 I^-1 T; drift x += dt v;
   exact free rotation of the symmetric top for dt (:func:`sessile.physics.rigid.free_rotation`);
   growth l *= growth (eq 3.11) with m, I_axis, I_perp following l (omega is kept, as in 2D);
   the skin test against the reference axes dilated by the colony's expansion (as in 2D).
2. :func:`forces`: contacts (rod-rod and rod-wall), gravity and drag at the half-step
   velocities, then the second half kick with the grown m and I.

As in 2D, each pair is evaluated once (j > i) and scattered into one buffer per chunk of
rows, the chunks are summed in a fixed order, and rows are kept ascending, so a run is
bit-for-bit reproducible for a given chunk count. Wall contacts are per rod (no scatter).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..cpu.kernels import chunk_sums
from ..cpu.twins import serial_twin
from ...physics.contact3d import WALL_PAD
from ...physics.growth import NO_LAW
from .device import (free_rotation, inertia_axis, inertia_perp, kick, mass, nutrient_growth_factor, pair_force_3d,
                     pressure_3d, sphere_wall_force)

__all__ = ["drift", "forces", "drift_serial", "forces_serial", "distance_to_segment"]


@njit(inline="always", cache=True)
def distance_to_segment(px, py, pz, ax, ay, az, ex, ey, ez, inv_len2):
    """Distance of point p from the segment a + s e, s in [0, 1]; inv_len2 = 1/|e|^2 (0 if e = 0) [d]."""
    s = ((px - ax) * ex + (py - ay) * ey + (pz - az) * ez) * inv_len2
    s = min(1.0, max(0.0, s))
    dx = px - (ax + s * ex)
    dy = py - (ay + s * ey)
    dz = pz - (az + s * ez)
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True)
def drift(n, nchunks, dt, growth, rods, body, ref_ends, moves, centre, pressure_law=NO_LAW):
    """First half of a step, then growth and the skin test: see :func:`_drift_parallel`.
    ``body = (diameter, density)``; ``ref_ends`` (cap, 7) and ``moves`` (cap,) of the
    :class:`~sessile.engine.state3d.NeighbourList3`, ``centre`` (cx, cy, cz) its dilation
    centre; ``pressure_law = (code, p_stall, hill_n)`` (:mod:`sessile.physics.growth`):
    each rod grows by :func:`~sessile.physics.growth.growth_factor` of ``growth`` = 1 +
    alpha dt at its pressure of the last evaluation. Returns ``(max_move, lam, finite)``."""
    return _drift_parallel(n, nchunks, dt, growth, pressure_law, rods.pos, rods.quat, rods.axis, rods.vel,
                           rods.omega, rods.force, rods.torque, rods.mass, rods.inertia_axis, rods.inertia_perp,
                           rods.length, rods.half, rods.pressure, rods.monod, ref_ends, body, centre, moves)


@njit(cache=True)
def _chunk_drift(lo, hi, dt, growth, pos, quat, axis, vel, omega, force, torque, mass_, i_axis, i_perp, length, half,
                 pressure, monod, ref_ends, body, centre):
    """The kick, drift, rotation and growth of rods lo..hi-1 (one chunk of
    :func:`_drift_parallel`); returns the chunk's ``(r2_now, r2_ref, flag)``: the sums of
    the squared distances of the centres from ``centre`` now and of the reference
    midpoints, and 1.0 when a position or quaternion is not finite (else 0.0).

    A function of its own for the reason given at :func:`_chunk_forces`.
    """
    diameter, density = body
    cx, cy, cz = centre
    h = 0.5 * dt
    r2_now = 0.0
    r2_ref = 0.0
    flag = 0.0
    for i in range(lo, hi):
        m = mass_[i]
        vx = vel[i, 0] + h * force[i, 0] / m
        vy = vel[i, 1] + h * force[i, 1] / m
        vz = vel[i, 2] + h * force[i, 2] / m
        wx, wy, wz = kick(axis[i, 0], axis[i, 1], axis[i, 2], omega[i, 0], omega[i, 1], omega[i, 2],
                          torque[i, 0], torque[i, 1], torque[i, 2], i_axis[i], i_perp[i], h)
        vel[i, 0] = vx
        vel[i, 1] = vy
        vel[i, 2] = vz
        x = pos[i, 0] + dt * vx
        y = pos[i, 1] + dt * vy
        z = pos[i, 2] + dt * vz
        pos[i, 0] = x
        pos[i, 1] = y
        pos[i, 2] = z
        q0, q1, q2, q3, ux, uy, uz, wx, wy, wz = free_rotation(quat[i, 0], quat[i, 1], quat[i, 2], quat[i, 3],
                                                               wx, wy, wz, i_axis[i], i_perp[i], dt)
        quat[i, 0] = q0
        quat[i, 1] = q1
        quat[i, 2] = q2
        quat[i, 3] = q3
        axis[i, 0] = ux
        axis[i, 1] = uy
        axis[i, 2] = uz
        omega[i, 0] = wx
        omega[i, 1] = wy
        omega[i, 2] = wz
        ll = length[i] * nutrient_growth_factor(growth[0], pressure[i], growth[1], monod[i])
        length[i] = ll
        half[i] = 0.5 * (ll - diameter)
        mass_[i] = mass(ll, diameter, density)
        i_axis[i] = inertia_axis(ll, diameter, density)
        i_perp[i] = inertia_perp(ll, diameter, density)
        r2_now += (x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2
        r2_ref += ((0.5 * (ref_ends[i, 0] + ref_ends[i, 3]) - cx) ** 2
                   + (0.5 * (ref_ends[i, 1] + ref_ends[i, 4]) - cy) ** 2
                   + (0.5 * (ref_ends[i, 2] + ref_ends[i, 5]) - cz) ** 2)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and math.isfinite(q0)
                and math.isfinite(q1) and math.isfinite(q2) and math.isfinite(q3)):
            flag = 1.0
    return r2_now, r2_ref, flag


@njit(parallel=True, cache=True)
def _drift_parallel(n, nchunks, dt, growth, pressure_law, pos, quat, axis, vel, omega, force, torque, mass_, i_axis, i_perp,
                    length, half, pressure, monod, ref_ends, body, centre, moves):
    """Half kick, drift, exact free rotation, growth, and the skin test (3D).

    v += dt/2 F/m; omega += dt/2 I^-1 T (I at the current orientation and length);
    x += dt v; (q, u, omega) <- the torque-free symmetric top after dt (angular
    momentum L = I omega conserved, omega re-evaluated at the new orientation);
    l *= the rod's growth factor, and half-length, m, I_axis, I_perp follow l (``growth`` =
    1 + alpha dt and ``pressure_law`` at each rod's ``pressure`` (cap,) of the last evaluation and
    its Monod factor ``monod`` (cap,), :func:`~sessile.physics.nutrient.nutrient_growth_factor`).

    ``moves[i]`` is the largest distance of rod i's current axis ends from its
    reference segment (the axis at the last build) **dilated by lam about
    ``centre``**. Every point of the current axis is then within moves[i] of the
    dilated reference axis (the distance to a segment is convex along a segment). lam
    is the colony's measured expansion since the build (rms distance of the centres
    from ``centre``, now over then), at least 1: a dilation by lam >= 1 only moves the
    references apart, so any such lam keeps the never-miss bound of
    :mod:`sessile.engine.cpu3d.neighbours`, and a growing colony, which expands almost
    affinely, triggers far fewer rebuilds. Returns ``(max_move, lam, finite)``, finite
    False when a position or quaternion is not finite.
    """
    cx, cy, cz = centre
    sums = np.zeros((nchunks, 3))
    for c in prange(nchunks):
        r2_now, r2_ref, flag = _chunk_drift(c * n // nchunks, (c + 1) * n // nchunks, dt, (growth, pressure_law),
                                            pos, quat, axis, vel, omega, force, torque, mass_, i_axis, i_perp,
                                            length, half, pressure, monod, ref_ends, body, centre)
        sums[c, 0] = r2_now
        sums[c, 1] = r2_ref
        sums[c, 2] = flag
    sum_now, sum_ref, finite = chunk_sums(sums, nchunks)
    lam = 1.0
    if sum_ref > 0.0 and sum_now > sum_ref:
        lam = math.sqrt(sum_now / sum_ref)
    inv_lam2 = 1.0 / (lam * lam)
    largest = np.zeros(nchunks)
    for c in prange(nchunks):
        top = 0.0
        for i in range(c * n // nchunks, (c + 1) * n // nchunks):
            hh = half[i]
            x = pos[i, 0]
            y = pos[i, 1]
            z = pos[i, 2]
            ux = axis[i, 0]
            uy = axis[i, 1]
            uz = axis[i, 2]
            ax = cx + lam * (ref_ends[i, 0] - cx)
            ay = cy + lam * (ref_ends[i, 1] - cy)
            az = cz + lam * (ref_ends[i, 2] - cz)
            ex = lam * (ref_ends[i, 3] - ref_ends[i, 0])
            ey = lam * (ref_ends[i, 4] - ref_ends[i, 1])
            ez = lam * (ref_ends[i, 5] - ref_ends[i, 2])
            inv_len2 = ref_ends[i, 6] * inv_lam2
            move = max(distance_to_segment(x - hh * ux, y - hh * uy, z - hh * uz, ax, ay, az, ex, ey, ez, inv_len2),
                       distance_to_segment(x + hh * ux, y + hh * uy, z + hh * uz, ax, ay, az, ex, ey, ez, inv_len2))
            moves[i] = move
            top = max(top, move)
        largest[c] = top
    return largest.max(), lam, finite


@njit(cache=True)
def forces(n, nchunks, rods, lists, law, walls, field, buffer, dt, pressure_law=NO_LAW):
    """Contacts, walls, gravity and drag, then the second half kick: see :func:`_forces_parallel`.

    ``law = (diameter, stiffness, damping_normal, damping_tangential, mu_cc)``;
    ``walls = (wall_table, wall_law)``: the (nwalls, 7) wall table of planes and cylinder
    insides (:mod:`sessile.physics.contact3d`) and the law with mu_cw;
    ``field = (gravity, drag)``: g along -z [g] and beta [sqrt(g/d)]; ``buffer``
    (nchunks, cap, 6) scratch, (nchunks, cap, 7) with a pressure law; ``dt = 0`` only
    evaluates; ``pressure_law`` as in :func:`drift`: with a law (code > 0) each rod's contact
    pressure is computed into ``rods.pressure``. Returns ``(max_overlap, max_rate2)``.
    """
    table, wall_law = walls
    gravity, drag = field
    return _forces_parallel(n, nchunks, rods.pos, rods.axis, rods.half, rods.vel, rods.omega, rods.mass,
                            rods.inertia_axis, rods.inertia_perp, lists.nbr, lists.count, law, table, wall_law,
                            gravity, drag, buffer, rods.force, rods.torque, dt, pressure_law[0] != 0, rods.length,
                            rods.pressure)


@njit(cache=True)
def _chunk_forces(lo, hi, pos, axis, half, vel, omega, mass_, i_perp, nbr, nbr_count, law, table, wall_law, buf,
                  virial):
    """The contacts of rows lo..hi-1 (one chunk of :func:`_forces_parallel`) into ``buf``
    (cap, 6): rod-rod pairs j > i from the list, then each rod's wall contacts. Rows are
    ascending, so only rows lo..top-1 are written (and zeroed). With ``virial`` each pair's
    F_ij . (x_i - x_j) is added into column 6 of both rods (``buf`` (cap, 7)), and each wall
    contact's mirror-image virial 2 F_w . (x_i - x_c) into column 6 of its rod, after the rod's
    pairs: side walls, the substrate and a pad all press the cell
    (:func:`~sessile.physics.contact3d.sphere_wall_force`). Returns ``(top, max_overlap, max_rate2)``.

    A function of its own rather than the body of the prange loop: the serial and the
    parallel kernel share one compilation of it, and numba's parfor lowering of the large
    body was the slowest step of the first run's compilation (10.4 s, and 4.4 s of
    fusion); the operations, hence the results, are the same.
    """
    diameter = law[0]
    stiffness = law[1]
    radius = 0.5 * diameter
    nwalls = table.shape[0]
    top = hi
    for i in range(lo, hi):
        if nbr_count[i] > 0:
            top = max(top, nbr[i, nbr_count[i] - 1] + 1)
    columns = 7 if virial else 6
    for k in range(lo, top):
        for e in range(columns):
            buf[k, e] = 0.0
    max_overlap = 0.0
    max_rate2 = 0.0
    for i in range(lo, hi):
        xi = pos[i, 0]
        yi = pos[i, 1]
        zi = pos[i, 2]
        arm_i = half[i] + radius
        inv_i = 1.0 / mass_[i] + arm_i * arm_i / i_perp[i]
        for q in range(nbr_count[i]):
            j = nbr[i, q]
            if j <= i:
                continue
            rx = xi - pos[j, 0]
            ry = yi - pos[j, 1]
            rz = zi - pos[j, 2]
            reach = half[i] + half[j] + diameter
            if rx * rx + ry * ry + rz * rz >= reach * reach:  # bounding spheres apart
                continue
            fx, fy, fz, tix, tiy, tiz, tjx, tjy, tjz, overlap = pair_force_3d(i, j, pos, axis, half, vel,
                                                                               omega, mass_, law)
            if overlap <= 0.0:
                continue
            buf[i, 0] += fx
            buf[i, 1] += fy
            buf[i, 2] += fz
            buf[i, 3] += tix
            buf[i, 4] += tiy
            buf[i, 5] += tiz
            buf[j, 0] -= fx
            buf[j, 1] -= fy
            buf[j, 2] -= fz
            buf[j, 3] += tjx
            buf[j, 4] += tjy
            buf[j, 5] += tjz
            if virial:
                w = fx * rx + fy * ry + fz * rz
                buf[i, 6] += w
                buf[j, 6] += w
            if overlap > max_overlap:
                max_overlap = overlap
            arm_j = half[j] + radius
            rate2 = 1.5 * stiffness * math.sqrt(overlap) * (inv_i + 1.0 / mass_[j] + arm_j * arm_j / i_perp[j])
            if rate2 > max_rate2:
                max_rate2 = rate2
        # walls: both end spheres (one for a sphere), rows of this chunk only
        hh = half[i]
        ends = 2 if hh > 0.0 else 1
        for w in range(nwalls):
            for e in range(ends):
                sign = -1.0 if e == 0 else 1.0
                fx, fy, fz, tx, ty, tz, overlap, wv = sphere_wall_force(
                    xi + sign * hh * axis[i, 0], yi + sign * hh * axis[i, 1], zi + sign * hh * axis[i, 2],
                    xi, yi, zi, vel[i, 0], vel[i, 1], vel[i, 2], omega[i, 0], omega[i, 1], omega[i, 2],
                    mass_[i], table[w], wall_law)
                if overlap <= 0.0:
                    continue
                buf[i, 0] += fx
                buf[i, 1] += fy
                buf[i, 2] += fz
                buf[i, 3] += tx
                buf[i, 4] += ty
                buf[i, 5] += tz
                if virial:
                    buf[i, 6] += wv
                kw = stiffness
                if table[w, 0] == WALL_PAD:
                    # a soft pad's indentation is the gel's deformation, not an overlap of the
                    # cells, so it is left out of the blow-up test; its own stiffness bounds the step
                    kw = table[w, 2]
                elif overlap > max_overlap:
                    max_overlap = overlap
                rate2 = 1.5 * kw * math.sqrt(overlap) * inv_i
                if rate2 > max_rate2:
                    max_rate2 = rate2
    return top, max_overlap, max_rate2


@njit(parallel=True, cache=True)
def _forces_parallel(n, nchunks, pos, axis, half, vel, omega, mass_, i_axis, i_perp, nbr, nbr_count, law, table,
                     wall_law, gravity, drag, buffer, force, torque, dt, virial, length, pressure_out):
    """Forces and torques (eqs 2.5-2.10 in 3D) into ``force``/``torque``, then v += dt/2 F/m
    and omega += dt/2 I^-1 T (``dt = 0`` only evaluates).

    Rod-rod contacts (mu_cc) from the Verlet list, rod-wall contacts of both end
    spheres against every row of ``table``, whatever its kind (mu_cw; one sphere for a rod
    with h = 0: for a plane and for the inside of a cylinder the deepest point of the axis is
    an end),
    weight -m g e_z, Stokes drag F = -beta m v and T = -beta I omega (= -beta L, the
    3D form of the 2D -beta I_perp omega).

    Returns ``(max_overlap, max_rate2)``: the largest overlap [d] of any contact but a pad's
    (a soft gel's indentation is not an overlap of cells), and a bound on the largest squared
    contact frequency, 1.5 k delta^(1/2) times sum(1/m + (h + d/2)^2 / I_perp) over the bodies
    in contact, k = k_n, or k_pad for a pad (a wall, of infinite mass, adds no term of its own;
    a curved wall is no stiffer than a plane at the same overlap).

    When ``virial`` is true, ``pressure_out`` (cap,) receives each rod's contact pressure
    W / (3 V(l)) [rho d g], its pair and wall virials summed over the chunks in chunk order
    (:func:`sessile.physics.growth.pressure_3d`; ``length`` (cap,) the rods' lengths).
    """
    diameter = law[0]
    stats = np.zeros((nchunks, 2))
    tops = np.empty(nchunks, dtype=np.int64)
    for c in prange(nchunks):
        top, max_overlap, max_rate2 = _chunk_forces(c * n // nchunks, (c + 1) * n // nchunks, pos, axis, half, vel,
                                                    omega, mass_, i_perp, nbr, nbr_count, law, table, wall_law,
                                                    buffer[c], virial)
        tops[c] = top
        stats[c, 0] = max_overlap
        stats[c, 1] = max_rate2
    for i in prange(n):
        fx = 0.0
        fy = 0.0
        fz = 0.0
        tx = 0.0
        ty = 0.0
        tz = 0.0
        for c in range(nchunks):
            if c * n // nchunks <= i < tops[c]:
                fx += buffer[c, i, 0]
                fy += buffer[c, i, 1]
                fz += buffer[c, i, 2]
                tx += buffer[c, i, 3]
                ty += buffer[c, i, 4]
                tz += buffer[c, i, 5]
        if virial:
            w = 0.0
            for c in range(nchunks):
                if c * n // nchunks <= i < tops[c]:
                    w += buffer[c, i, 6]
            pressure_out[i] = pressure_3d(w, length[i], diameter)
        m = mass_[i]
        ia = i_axis[i]
        ip = i_perp[i]
        ux = axis[i, 0]
        uy = axis[i, 1]
        uz = axis[i, 2]
        wx = omega[i, 0]
        wy = omega[i, 1]
        wz = omega[i, 2]
        fx -= drag * m * vel[i, 0]
        fy -= drag * m * vel[i, 1]
        fz -= drag * m * vel[i, 2] + gravity * m
        # T_drag = -beta L, L = I_perp w + (I_axis - I_perp)(u.w) u
        cw = (ia - ip) * (ux * wx + uy * wy + uz * wz)
        tx -= drag * (ip * wx + cw * ux)
        ty -= drag * (ip * wy + cw * uy)
        tz -= drag * (ip * wz + cw * uz)
        force[i, 0] = fx
        force[i, 1] = fy
        force[i, 2] = fz
        torque[i, 0] = tx
        torque[i, 1] = ty
        torque[i, 2] = tz
        if dt != 0.0:
            h = 0.5 * dt
            vel[i, 0] += h * fx / m
            vel[i, 1] += h * fy / m
            vel[i, 2] += h * fz / m
            wx, wy, wz = kick(ux, uy, uz, wx, wy, wz, tx, ty, tz, ia, ip, h)
            omega[i, 0] = wx
            omega[i, 1] = wy
            omega[i, 2] = wz
    max_overlap = 0.0
    max_rate2 = 0.0
    for c in range(nchunks):
        max_overlap = max(max_overlap, stats[c, 0])
        max_rate2 = max(max_rate2, stats[c, 1])
    return max_overlap, max_rate2


# as in 2D, the parallel kernels take the arrays one by one (numba 0.68 parfors lose writes to
# arrays taken from a tuple argument inside prange); the public wrappers unpack the groups
_drift_serial = serial_twin(_drift_parallel, "_drift3_serial")
_forces_serial = serial_twin(_forces_parallel, "_forces3_serial")
drift_serial = serial_twin(drift, "drift3_serial", replace={"_drift_parallel": _drift_serial})
forces_serial = serial_twin(forces, "forces3_serial", replace={"_forces_parallel": _forces_serial})
