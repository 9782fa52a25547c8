"""numba CPU kernels of the 2D integration: arrays in, arrays out, no I/O, no state.

Arrays are indexed by slot; only the first ``n`` slots are live. Shapes use
``cap`` for the allocated capacity:

``rods`` is a :class:`sessile.engine.state.Rods` (pos, theta, axis, length, half,
vel, omega, force, torque, mass, inertia: shapes and units there) and ``lists`` a
:class:`sessile.engine.state.ListArrays` (nbr, count, ref_ends). The list itself is
built in :mod:`sessile.engine.cpu.neighbours`; division is in
:mod:`sessile.engine.cpu.division`.

The force kernel evaluates each pair once (j > i) and scatters into one buffer per
chunk of rows, then sums the chunks in a fixed order: no atomics. Rows are kept
ascending and pairs out of contact add nothing, so the forces do not depend on when
the list was last rebuilt: a run is bit-for-bit reproducible for a given number of
chunks (threads), which is what makes resume exact.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ...physics.growth import NO_LAW
from .device import (friction_rotational, friction_translational, inertia_perp, mass, nutrient_growth_factor,
                     pair_contact_2d, pressure_2d, rod_wall_force_2d)
from .twins import serial_twin

__all__ = ["drift", "forces", "forces_walls", "drift_overdamped", "forces_overdamped", "drift_serial",
           "forces_serial", "forces_walls_serial", "drift_overdamped_serial", "forces_overdamped_serial", "chunk_sums"]


@njit(inline="always", cache=True)
def _distance_to_segment(px, py, ax, ay, ex, ey, inv_len2):
    """Distance of point p from the segment a + s e, s in [0, 1]; inv_len2 = 1/|e|^2 (0 if e = 0)."""
    s = ((px - ax) * ex + (py - ay) * ey) * inv_len2
    s = min(1.0, max(0.0, s))
    dx = px - (ax + s * ex)
    dy = py - (ay + s * ey)
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True)
def drift(n, nchunks, dt, growth, rods, body, ref_ends, moves, reference, pressure_law=NO_LAW):
    """First half of a velocity-Verlet step, then growth (eq 3.11): see :func:`_drift_parallel`.

    ``rods``: :class:`~sessile.engine.state.Rods`; ``body = (diameter, density)``;
    ``ref_ends`` (cap, 5) and ``moves`` (cap,) of the
    :class:`~sessile.engine.state.NeighbourList`; ``reference = (cx, cy, lam_floor)``,
    its dilation centre and floor; ``pressure_law = (code, p_stall, hill_n)`` the growth
    law of :mod:`sessile.physics.growth` (each rod grows by
    :func:`~sessile.physics.growth.growth_factor` of ``growth`` = 1 + alpha dt at its
    pressure of the last evaluation). Returns ``(max_move, lam, finite)``.
    """
    cx, cy, lam_floor = reference
    sum_now, sum_ref, finite = _drift_parallel(n, nchunks, dt, growth, pressure_law, rods.pos, rods.theta,
                                               rods.axis, rods.vel, rods.omega, rods.force, rods.torque, rods.mass,
                                               rods.inertia, rods.length, rods.half, rods.pressure, rods.monod,
                                               ref_ends, body, (cx, cy))
    largest, lam = _skin_moves(n, nchunks, sum_now, sum_ref, lam_floor, rods.pos, rods.axis, rods.half, ref_ends,
                               (cx, cy), moves)
    return largest, lam, finite


@njit(cache=True)
def drift_overdamped(n, nchunks, dt, growth, rods, body, lists, moves, reference, pressure_law=NO_LAW):
    """One overdamped (forward Euler) step of the positions, then growth: v = F/zeta_t(l),
    omega = T/zeta_r(l) with the forces of the last evaluation (docs/model.md, "Overdamped
    dynamics"); see :func:`_drift_overdamped_parallel`.

    ``body = (diameter, density, zeta)``, zeta the friction per unit length [rho d^2
    sqrt(g/d)]; ``lists`` the :class:`~sessile.engine.state.ListArrays` (its ref_ends);
    the rest as in :func:`drift`. Returns ``(max_move, lam, finite)``.
    """
    cx, cy, lam_floor = reference
    sum_now, sum_ref, finite = _drift_overdamped_parallel(n, nchunks, dt, growth, pressure_law, rods.pos,
                                                          rods.theta, rods.axis, rods.vel, rods.omega, rods.force,
                                                          rods.torque, rods.mass, rods.inertia, rods.length,
                                                          rods.half, rods.pressure, rods.monod, lists.ref_ends, body,
                                                          (cx, cy))
    largest, lam = _skin_moves(n, nchunks, sum_now, sum_ref, lam_floor, rods.pos, rods.axis, rods.half,
                               lists.ref_ends, (cx, cy), moves)
    return largest, lam, finite


@njit(inline="always", cache=True)
def _expansion_terms(i, x, y, ref_ends, cx, cy):
    """Rod i's terms of the expansion measure: squared distances from the dilation centre of
    its centre (x, y) now and of its reference midpoint."""
    now = (x - cx) ** 2 + (y - cy) ** 2
    ref = (0.5 * (ref_ends[i, 0] + ref_ends[i, 2]) - cx) ** 2 + (0.5 * (ref_ends[i, 1] + ref_ends[i, 3]) - cy) ** 2
    return now, ref


@njit(inline="always", cache=True)
def chunk_sums(sums, nchunks):
    """(sum_now, sum_ref, finite) of a drift's per-chunk (r2_now, r2_ref, bad) rows, ``sums``
    (nchunks, 3), summed in chunk order so that the result does not depend on the threads
    (the 2D and 3D drifts alike)."""
    sum_now = 0.0
    sum_ref = 0.0
    finite = True
    for c in range(nchunks):
        sum_now += sums[c, 0]
        sum_ref += sums[c, 1]
        if sums[c, 2] > 0.0:
            finite = False
    return sum_now, sum_ref, finite


@njit(inline="always", cache=True)
def _move_rod(i, vx, vy, w, dt, growth, pos, theta, axis, vel, omega, length, half, mass_, inertia, pressure,
              monod, diameter, density):
    """Set rod i's velocities to (vx, vy, w), move it by dt, rotate its axis by dt w and grow
    it, l *= the factor of ``growth = (1 + alpha dt, pressure_law)`` at its ``pressure`` and
    Monod factor ``monod`` (:func:`~sessile.physics.nutrient.nutrient_growth_factor`; mass,
    inertia and half-length follow l).
    Returns (x, y, theta)."""
    vel[i, 0] = vx
    vel[i, 1] = vy
    omega[i] = w
    x = pos[i, 0] + dt * vx
    y = pos[i, 1] + dt * vy
    turn = dt * w
    th = theta[i] + turn
    pos[i, 0] = x
    pos[i, 1] = y
    theta[i] = th
    # rotate the axis by the small angle `turn` instead of evaluating cos and
    # sin of theta (half the cost of this kernel): Taylor series to 1e-18 for
    # |turn| <= 0.02, exact beyond; one Newton step keeps |u| = 1
    t2 = turn * turn
    if t2 <= 4e-4:
        cos_t = 1.0 - 0.5 * t2 * (1.0 - t2 / 12.0 * (1.0 - t2 / 30.0))
        sin_t = turn * (1.0 - t2 / 6.0 * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0)))
    else:
        cos_t = math.cos(turn)
        sin_t = math.sin(turn)
    ux = axis[i, 0] * cos_t - axis[i, 1] * sin_t
    uy = axis[i, 0] * sin_t + axis[i, 1] * cos_t
    fix = 1.5 - 0.5 * (ux * ux + uy * uy)
    axis[i, 0] = ux * fix
    axis[i, 1] = uy * fix
    ll = length[i] * nutrient_growth_factor(growth[0], pressure[i], growth[1], monod[i])
    length[i] = ll
    half[i] = 0.5 * (ll - diameter)
    mass_[i] = mass(ll, diameter, density)
    inertia[i] = inertia_perp(ll, diameter, density)
    return x, y, th


@njit(parallel=True, cache=True)
def _drift_parallel(n, nchunks, dt, growth, pressure_law, pos, theta, axis, vel, omega, force, torque, mass_, inertia, length, half,
                    pressure, monod, ref_ends, body, centre):
    """First half of a velocity-Verlet step, then growth (eq 3.11).

    v += dt/2 F/m, omega += dt/2 T/I, x += dt v, theta += dt omega (the axis u is
    rotated by dt omega), l *= the rod's growth factor, and mass, inertia and half-length
    follow l. ``growth`` = 1 + alpha dt and ``pressure_law`` give each rod's factor at its
    ``pressure`` (cap,) of the last evaluation and its Monod factor ``monod`` (cap,) (:func:`_move_rod`);
    ``body = (diameter, density)``.

    Returns ``(sum_now, sum_ref, finite)`` for :func:`_skin_moves`: the sums over the rods
    of the squared distance of the centres from ``centre`` now and of the reference
    midpoints, and whether all positions are finite.
    """
    diameter = body[0]
    density = body[1]
    cx, cy = centre
    sums = np.zeros((nchunks, 3))
    for c in prange(nchunks):
        r2_now = 0.0
        r2_ref = 0.0
        bad = 0.0
        for i in range(c * n // nchunks, (c + 1) * n // nchunks):
            vx = vel[i, 0] + 0.5 * dt * force[i, 0] / mass_[i]
            vy = vel[i, 1] + 0.5 * dt * force[i, 1] / mass_[i]
            w = omega[i] + 0.5 * dt * torque[i] / inertia[i]
            x, y, th = _move_rod(i, vx, vy, w, dt, (growth, pressure_law), pos, theta, axis, vel, omega, length, half, mass_,
                                 inertia, pressure, monod, diameter, density)
            now, ref = _expansion_terms(i, x, y, ref_ends, cx, cy)
            r2_now += now
            r2_ref += ref
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
                bad = 1.0
        sums[c, 0] = r2_now
        sums[c, 1] = r2_ref
        sums[c, 2] = bad
    return chunk_sums(sums, nchunks)


@njit(parallel=True, cache=True)
def _drift_overdamped_parallel(n, nchunks, dt, growth, pressure_law, pos, theta, axis, vel, omega, force, torque, mass_, inertia,
                               length, half, pressure, monod, ref_ends, body, centre):
    """Overdamped step: v = F / zeta_t(l), omega = T / zeta_r(l) (zeta_t = zeta l,
    zeta_r = zeta l^3 / 12, :mod:`sessile.physics.overdamped`) with the forces and the
    length of the last evaluation, then x += dt v, theta += dt omega and growth as in
    :func:`_drift_parallel`. ``body = (diameter, density, zeta)``. Returns what
    :func:`_drift_parallel` returns."""
    diameter = body[0]
    density = body[1]
    zeta = body[2]
    cx, cy = centre
    sums = np.zeros((nchunks, 3))
    for c in prange(nchunks):
        r2_now = 0.0
        r2_ref = 0.0
        bad = 0.0
        for i in range(c * n // nchunks, (c + 1) * n // nchunks):
            zt = friction_translational(length[i], zeta)
            zr = friction_rotational(length[i], zeta)
            x, y, th = _move_rod(i, force[i, 0] / zt, force[i, 1] / zt, torque[i] / zr, dt, (growth, pressure_law),
                                 pos, theta, axis, vel, omega, length, half, mass_, inertia, pressure, monod,
                                 diameter, density)
            now, ref = _expansion_terms(i, x, y, ref_ends, cx, cy)
            r2_now += now
            r2_ref += ref
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
                bad = 1.0
        sums[c, 0] = r2_now
        sums[c, 1] = r2_ref
        sums[c, 2] = bad
    return chunk_sums(sums, nchunks)


@njit(parallel=True, cache=True)
def _skin_moves(n, nchunks, sum_now, sum_ref, lam_floor, pos, axis, half, ref_ends, centre, moves):
    """The skin test after a drift: returns ``(max_move, lam)`` and fills ``moves`` (cap,).

    ``moves[i]`` is the largest distance of rod i's axis end from its reference segment
    dilated by lam about ``centre``; it is exact, because the distance to a segment is
    convex along a segment. lam is the measured expansion since the last full
    build (rms distance of the centres from ``centre``, now over then: ``sum_now`` and
    ``sum_ref`` from the drift), but at least ``lam_floor`` >= 1 (raised by row
    refreshes, see :func:`sessile.engine.cpu.neighbours.refresh_rows`). Any common lam >=
    the floor is valid for the Verlet criterion, since a dilation only moves rods
    apart; a growing colony expands almost affinely, so measuring motion against
    the dilated reference spares most rebuilds.
    """
    cx, cy = centre
    lam = lam_floor
    if sum_ref > 0.0 and sum_now > sum_ref * lam_floor * lam_floor:
        lam = math.sqrt(sum_now / sum_ref)
    inv_lam2 = 1.0 / (lam * lam)
    largest_move = np.zeros(nchunks)
    for c in prange(nchunks):
        largest = 0.0
        for i in range(c * n // nchunks, (c + 1) * n // nchunks):
            h = half[i]
            e1x = pos[i, 0] - h * axis[i, 0]
            e1y = pos[i, 1] - h * axis[i, 1]
            e2x = pos[i, 0] + h * axis[i, 0]
            e2y = pos[i, 1] + h * axis[i, 1]
            a0 = cx + lam * (ref_ends[i, 0] - cx)
            a1 = cy + lam * (ref_ends[i, 1] - cy)
            inv_len2 = ref_ends[i, 4] * inv_lam2
            ex = lam * (ref_ends[i, 2] - ref_ends[i, 0])
            ey = lam * (ref_ends[i, 3] - ref_ends[i, 1])
            move = max(_distance_to_segment(e1x, e1y, a0, a1, ex, ey, inv_len2),
                       _distance_to_segment(e2x, e2y, a0, a1, ex, ey, inv_len2))
            moves[i] = move
            largest = max(largest, move)
        largest_move[c] = largest
    return largest_move.max(), lam


@njit(cache=True)
def forces(n, nchunks, rods, lists, law, drag, buffer, dt, pressure_law=NO_LAW):
    """Contact forces and torques plus drag, then the second half kick: see :func:`_forces_parallel`.

    ``rods``: :class:`~sessile.engine.state.Rods`; ``lists``:
    :class:`~sessile.engine.state.ListArrays`; ``law = (diameter, stiffness,
    damping_normal, damping_tangential, friction)``; ``drag`` beta [sqrt(g/d)];
    ``buffer`` (nchunks, cap, 3) scratch, (nchunks, cap, 4) with a pressure law;
    ``dt = 0`` only evaluates; ``pressure_law`` as in :func:`drift`: with a law (code
    > 0) the contact pressure of every rod is computed into ``rods.pressure``. No walls
    (see :func:`forces_walls`). Returns ``(max_overlap, max_rate2)``.
    """
    return _forces_parallel(n, nchunks, rods.pos, rods.axis, rods.half, rods.vel, rods.omega, rods.mass,
                            rods.inertia, lists.nbr, lists.count, law, np.zeros((0, 6)), law, drag, buffer,
                            rods.force, rods.torque, dt, pressure_law[0] != 0, rods.length, rods.pressure)


@njit(cache=True)
def forces_walls(n, nchunks, rods, lists, law, walls, drag, buffer, dt, pressure_law=NO_LAW):
    """:func:`forces` with walls: ``walls = (table, wall_law)``, the (n_walls, 6) primitive
    table of :mod:`sessile.physics.walls` and the law with mu_cw in place of mu_cc (with a
    pressure law a wall contact adds its mirror-image virial to the rod's pressure, as a cell
    would). The rest as in :func:`forces`."""
    table, wall_law = walls
    return _forces_parallel(n, nchunks, rods.pos, rods.axis, rods.half, rods.vel, rods.omega, rods.mass,
                            rods.inertia, lists.nbr, lists.count, law, table, wall_law, drag, buffer,
                            rods.force, rods.torque, dt, pressure_law[0] != 0, rods.length, rods.pressure)


@njit(cache=True)
def forces_overdamped(n, nchunks, rods, lists, law, walls, zeta, buffer, friction, pressure_law=NO_LAW):
    """Contact forces and torques of the overdamped model (no kick, no drag): see
    :func:`_forces_parallel`, called with the frictions zeta_t(l) = zeta l and
    zeta_r(l) = zeta l^3/12 in place of m and I.

    ``law`` and ``walls`` as in :func:`forces_walls`, but with zero dampings (the
    backend drops them: velocities are not state), so the masses enter nothing but the
    rate bound; ``zeta`` the friction per unit length [rho d^2 sqrt(g/d)]; ``friction``
    (2, cap) scratch that receives zeta_t and zeta_r of each rod; ``pressure_law`` as in
    :func:`forces`.

    Returns ``(max_overlap, max_rate)``: here the bound is on the largest *rate* (not its
    square) of the linearised overlap relaxation, lambda = 1.5 k_n delta^(1/2) sum over
    the bodies of (1/zeta_t + (h + d/2)^2/zeta_r) [sqrt(g/d)]; forward Euler is monotone
    for dt lambda < 1 (docs/model.md, "Overdamped dynamics").
    """
    table, wall_law = walls
    zt = friction[0]
    zr = friction[1]
    for i in range(n):
        zt[i] = friction_translational(rods.length[i], zeta)
        zr[i] = friction_rotational(rods.length[i], zeta)
    return _forces_parallel(n, nchunks, rods.pos, rods.axis, rods.half, rods.vel, rods.omega, zt, zr,
                            lists.nbr, lists.count, law, table, wall_law, 0.0, buffer, rods.force, rods.torque, 0.0,
                            pressure_law[0] != 0, rods.length, rods.pressure)


#: Pairs per block of the force kernel (see :func:`_forces_parallel`). The staged copies of a
#: block, (18 + 5) x 8 B x BLOCK = 23 KB per chunk, fit the core's L1 cache; at 512 pairs
#: (rows 4 KB apart, which alias in the cache) the kernel ran 2x slower.
BLOCK = 128

#: Rows of a block's staged copies: rod i's then rod j's x, y, u_x, u_y, h, v_x, v_y, omega, m.
_STAGED = 18


@njit(error_model="numpy", cache=True)
def _pair_block(m, staged, out, law):
    """Forces of the ``m`` staged pairs of a block (:func:`~sessile.physics.contact.pair_contact_2d`):
    ``out[:, k]`` = (fx, fy, torque_i, torque_j, overlap) of pair k.

    A loop over contiguous rows with no stores but its own, which LLVM vectorises (4 pairs
    per AVX2 instruction here); the branches of the contact law become selects. The
    numpy error model drops the division-by-zero checks that would stop that (the
    divisions the law selects away may see 0; those it keeps never do).
    """
    x0 = staged[0]
    y0 = staged[1]
    ux0 = staged[2]
    uy0 = staged[3]
    h0 = staged[4]
    vx0 = staged[5]
    vy0 = staged[6]
    w0 = staged[7]
    m0 = staged[8]
    x1 = staged[9]
    y1 = staged[10]
    ux1 = staged[11]
    uy1 = staged[12]
    h1 = staged[13]
    vx1 = staged[14]
    vy1 = staged[15]
    w1 = staged[16]
    m1 = staged[17]
    fx_ = out[0]
    fy_ = out[1]
    ti_ = out[2]
    tj_ = out[3]
    ov_ = out[4]
    for k in range(m):
        fx, fy, ti, tj, overlap = pair_contact_2d(x0[k], y0[k], ux0[k], uy0[k], h0[k], vx0[k], vy0[k], w0[k], m0[k],
                                                  x1[k], y1[k], ux1[k], uy1[k], h1[k], vx1[k], vy1[k], w1[k], m1[k],
                                                  law)
        fx_[k] = fx
        fy_[k] = fy
        ti_[k] = ti
        tj_[k] = tj
        ov_[k] = overlap


@njit(inline="always", cache=True)
def _flush(m, staged, out, pairs, law, buf, compliance, max_overlap, max_peak, virial):
    """Evaluate the ``m`` staged pairs and add them into ``buf`` in staging order (the order
    of the list); returns the running (max_overlap, max_peak), the latter the largest
    delta (c_i + c_j)^2 of the pairs in contact, c = ``compliance`` (see
    :func:`_chunk_forces`), from which the chunk takes its frequency bound.

    Pairs out of contact are added too, without a branch: their forces and torques are
    +0.0 exactly, x + 0.0 and x - 0.0 are x (and a sum that starts at +0.0 never becomes
    -0.0), and their overlap (<= 0) and peak (<= 0) never raise the maxima, which start at
    0. So the sums are those of adding the contacts alone, bit for bit; in a grown colony
    most staged pairs touch (2.5 contacts of 3.2 staged pairs per cell), and the branch
    mispredicted (force kernel on a grown 2.5x10^4-cell colony, one thread, 4 alternations:
    252-274 -> 229-240 ns per cell; the packed bench's state 180-184 -> 175-187).

    With ``virial`` the pair's F_ij . (x_i - x_j), the same for both rods, is added into
    column 3 of both (the contact virial of :mod:`sessile.physics.growth`; +0.0 out of
    contact, as the forces)."""
    _pair_block(m, staged, out, law)
    for k in range(m):
        overlap = out[4, k]
        i = pairs[0, k]
        j = pairs[1, k]
        fx = out[0, k]
        fy = out[1, k]
        buf[i, 0] += fx
        buf[i, 1] += fy
        buf[i, 2] += out[2, k]
        buf[j, 0] -= fx
        buf[j, 1] -= fy
        buf[j, 2] += out[3, k]
        if virial:
            w = fx * (staged[0, k] - staged[9, k]) + fy * (staged[1, k] - staged[10, k])
            buf[i, 3] += w
            buf[j, 3] += w
        if overlap > max_overlap:
            max_overlap = overlap
        both = compliance[i] + compliance[j]
        peak = overlap * both * both
        if peak > max_peak:
            max_peak = peak
    return max_overlap, max_peak


@njit(inline="always", cache=True)
def _stage(m, i, j, rod_i, pos, axis, half, vel, omega, mass_, staged, pairs):
    """Copy the values of rods i and j into column m of the block; ``rod_i`` holds rod i's
    (x, y, u_x, u_y, h, v_x, v_y, omega, m), read once per row (LLVM cannot keep them in
    registers across the stores, which might alias the rod arrays as far as it knows)."""
    x, y, ux, uy, h, vx, vy, w, mi = rod_i
    staged[0, m] = x
    staged[1, m] = y
    staged[2, m] = ux
    staged[3, m] = uy
    staged[4, m] = h
    staged[5, m] = vx
    staged[6, m] = vy
    staged[7, m] = w
    staged[8, m] = mi
    staged[9, m] = pos[j, 0]
    staged[10, m] = pos[j, 1]
    staged[11, m] = axis[j, 0]
    staged[12, m] = axis[j, 1]
    staged[13, m] = half[j]
    staged[14, m] = vel[j, 0]
    staged[15, m] = vel[j, 1]
    staged[16, m] = omega[j]
    staged[17, m] = mass_[j]
    pairs[0, m] = i
    pairs[1, m] = j


@njit(cache=True)
def _wall_rows(first, last, pos, axis, half, vel, omega, mass_, inertia, table, wall_law, stiffness, radius, buf,
               max_overlap, max_rate2, virial):
    """Add the wall contacts of rods first..last-1 into ``buf``; returns the running maxima.
    With ``virial`` each contact's mirror-image virial 2 F_w . (x_i - x_c)
    (:func:`~sessile.physics.walls.rod_wall_force_2d`) is added into column 3, after the rod's
    pairs, so a rod's virial is summed in the same order as its forces.

    A call, not inlined: it runs once per block, and inlining the wall law at its two call
    sites made numba's inlining pass over :func:`_chunk_forces` take 5-6 s of the first
    run's compilation (0.3 s without)."""
    for i in range(first, last):
        for w in range(table.shape[0]):
            fx, fy, ti, overlap, stiff, wv = rod_wall_force_2d(pos[i, 0], pos[i, 1], axis[i, 0], axis[i, 1],
                                                               half[i], vel[i, 0], vel[i, 1], omega[i], mass_[i],
                                                               table[w], wall_law)
            if overlap <= 0.0:
                continue
            buf[i, 0] += fx
            buf[i, 1] += fy
            buf[i, 2] += ti
            if virial:
                buf[i, 3] += wv
            if overlap > max_overlap:
                max_overlap = overlap
            arm_i = half[i] + radius
            rate2 = 1.5 * stiffness * stiff * (1.0 / mass_[i] + arm_i * arm_i / inertia[i])
            if rate2 > max_rate2:
                max_rate2 = rate2
    return max_overlap, max_rate2


@njit(cache=True)
def _chunk_forces(lo, hi, pos, axis, half, vel, omega, mass_, inertia, nbr, nbr_count, law, table, wall_law, buf,
                  staged, out, pairs, compliance, virial):
    """The contact forces of rows lo..hi-1 into ``buf`` (one chunk of :func:`_forces_parallel`),
    with ``staged`` (18, BLOCK), ``out`` (5, BLOCK) and ``pairs`` (2, BLOCK) its block and
    ``compliance`` (cap,) scratch; with ``virial`` also the contact virials of the pairs and
    the walls, into column 3.

    Rows are ascending, so the last entry of a row is its largest neighbour: only rows
    lo..top-1 of ``buf`` are written, and only those are zeroed. Returns ``(top,
    max_overlap, max_rate2)``. A function of its own (not the body of the prange loop),
    because numba's parfor lowering of that body made it ~10 % slower.

    The frequency bound of a pair is 1.5 k_n delta^(1/2) (c_i + c_j) with c = 1/m + (h +
    d/2)^2/I, the rod's compliance: c is computed once per rod of rows lo..top-1 here, and
    the pairs keep the largest delta (c_i + c_j)^2, whose root is taken once (per pair that
    was four divisions and a root, a third of the scatter's time).
    """
    diameter = law[0]
    stiffness = law[1]
    radius = 0.5 * diameter
    has_walls = table.shape[0] > 0
    top = hi
    for i in range(lo, hi):
        if nbr_count[i] > 0:
            top = max(top, nbr[i, nbr_count[i] - 1] + 1)
    for k in range(lo, top):
        buf[k, 0] = 0.0
        buf[k, 1] = 0.0
        buf[k, 2] = 0.0
        if virial:
            buf[k, 3] = 0.0
        arm = half[k] + radius
        compliance[k] = 1.0 / mass_[k] + arm * arm / inertia[k]
    max_overlap = 0.0
    max_peak = 0.0  # the pairs' largest delta (c_i + c_j)^2
    max_rate2 = 0.0  # the walls' bound
    # np.int64, not the literal 0: typed Literal[int](0) on type inference's first pass, it made
    # numba compile _pair_block a second time, for that literal (~1.5 s of a first run)
    m = np.int64(0)
    walls_from = lo  # the first rod whose wall contacts are still to add
    for i in range(lo, hi):
        xi = pos[i, 0]
        yi = pos[i, 1]
        hi_ = half[i]
        uxi = axis[i, 0]
        uyi = axis[i, 1]
        rod_i = (xi, yi, uxi, uyi, hi_, vel[i, 0], vel[i, 1], omega[i], mass_[i])
        for q in range(nbr_count[i]):
            j = nbr[i, q]
            if j <= i:
                continue
            rx = xi - pos[j, 0]
            ry = yi - pos[j, 1]
            hj = half[j]
            reach = hi_ + hj + diameter
            if rx * rx + ry * ry >= reach * reach:  # bounding circles apart: no contact
                continue
            _stage(m, i, j, rod_i, pos, axis, half, vel, omega, mass_, staged, pairs)
            m += 1
            if m == BLOCK:
                max_overlap, max_peak = _flush(m, staged, out, pairs, law, buf, compliance, max_overlap, max_peak,
                                               virial)
                m = np.int64(0)
                if has_walls:  # rows before i are complete now
                    max_overlap, max_rate2 = _wall_rows(walls_from, i, pos, axis, half, vel, omega, mass_, inertia,
                                                        table, wall_law, stiffness, radius, buf, max_overlap,
                                                        max_rate2, virial)
                    walls_from = i
    max_overlap, max_peak = _flush(m, staged, out, pairs, law, buf, compliance, max_overlap, max_peak, virial)
    if has_walls:
        max_overlap, max_rate2 = _wall_rows(walls_from, hi, pos, axis, half, vel, omega, mass_, inertia, table,
                                            wall_law, stiffness, radius, buf, max_overlap, max_rate2, virial)
    return top, max_overlap, max(max_rate2, 1.5 * stiffness * math.sqrt(max_peak))


@njit(parallel=True, cache=True)
def _forces_parallel(n, nchunks, pos, axis, half, vel, omega, mass_, inertia, nbr, nbr_count, law, table,
                     wall_law, drag, buffer, force, torque, dt, virial, length, pressure_out):
    """Contact forces and torques (eqs 2.5-2.7) plus Stokes drag, into ``force``/``torque``,
    then the second half kick of velocity Verlet, v += dt/2 F/m and omega += dt/2 T/I
    (fused here to spare a pass over the rods; ``dt = 0`` only evaluates).

    ``law = (diameter, stiffness, damping_normal, damping_tangential, friction)``;
    ``table`` the (n_walls, 6) wall primitives (:mod:`sessile.physics.walls`; n_walls may
    be 0) and ``wall_law`` the law with mu_cw: every rod is tested against every wall
    (:func:`~sessile.physics.walls.rod_wall_force_2d`), after its pairs, in its own chunk;
    drag: F = -beta m v and T = -beta I omega (the rotational term is our choice,
    MODEL-NOTES). ``buffer`` is (nchunks, cap, 3) scratch space.

    Each chunk walks its rows and copies every pair whose bounding circles meet into a
    block of ``BLOCK`` pairs (:func:`_stage`); a full block is evaluated in vectorised
    loop (:func:`_pair_block`) and added into the chunk's buffer in
    list order (:func:`_flush`). A rod's wall contacts are added once its row has been
    flushed: nothing else adds to rod i after its own row, so every sum is taken in the
    same order as pair by pair, and the forces are the same bit for bit.

    Returns ``(max_overlap, max_rate2)``: the largest overlap [d] and an upper
    bound on the largest squared contact frequency omega^2 = k_eff / m_eff, with
    k_eff = 1.5 k_n delta^(1/2) the Hertz stiffness and 1/m_eff = sum over the
    two rods of 1/m + (h + d/2)^2 / I (lever arm bounded by the half-length plus
    the cap). A wall contact counts the rod alone (the wall is immobile) and sums
    1.5 k_n delta^(1/2) over the rod's spheres on that wall (a flat rod touches with two
    in parallel). The driver uses the latter for automatic sub-stepping.

    When ``virial`` is true, ``pressure_out`` (cap,) receives each rod's contact pressure
    W / (2 A(l)) [rho d^2 g], its pair and wall virials summed over the chunks in chunk order
    (:func:`sessile.physics.growth.pressure_2d`; ``length`` (cap,) the rods' lengths).
    """
    diameter = law[0]
    stats = np.zeros((nchunks, 2))
    tops = np.empty(nchunks, dtype=np.int64)
    staging = np.empty((nchunks, _STAGED, BLOCK))
    outputs = np.empty((nchunks, 5, BLOCK))
    pair_slots = np.empty((nchunks, 2, BLOCK), dtype=np.int64)
    compliances = np.empty((nchunks, n))
    firsts = np.empty(nchunks, dtype=np.int64)  # the chunks' first rows (no division per rod below)
    for c in range(nchunks):
        firsts[c] = c * n // nchunks
    for c in prange(nchunks):
        top, max_overlap, max_rate2 = _chunk_forces(c * n // nchunks, (c + 1) * n // nchunks, pos, axis, half, vel,
                                                    omega, mass_, inertia, nbr, nbr_count, law, table, wall_law,
                                                    buffer[c], staging[c], outputs[c], pair_slots[c],
                                                    compliances[c], virial)
        tops[c] = top
        stats[c, 0] = max_overlap
        stats[c, 1] = max_rate2
    for i in prange(n):
        fx = 0.0
        fy = 0.0
        tz = 0.0
        for c in range(nchunks):
            if firsts[c] <= i < tops[c]:
                fx += buffer[c, i, 0]
                fy += buffer[c, i, 1]
                tz += buffer[c, i, 2]
        if virial:
            w = 0.0
            for c in range(nchunks):
                if firsts[c] <= i < tops[c]:
                    w += buffer[c, i, 3]
            pressure_out[i] = pressure_2d(w, length[i], diameter)
        fx -= drag * mass_[i] * vel[i, 0]
        fy -= drag * mass_[i] * vel[i, 1]
        tz -= drag * inertia[i] * omega[i]
        force[i, 0] = fx
        force[i, 1] = fy
        torque[i] = tz
        if dt != 0.0:
            vel[i, 0] += 0.5 * dt * fx / mass_[i]
            vel[i, 1] += 0.5 * dt * fy / mass_[i]
            omega[i] += 0.5 * dt * tz / inertia[i]
    max_overlap = 0.0
    max_rate2 = 0.0
    for c in range(nchunks):
        max_overlap = max(max_overlap, stats[c, 0])
        max_rate2 = max(max_rate2, stats[c, 1])
    return max_overlap, max_rate2


# The parallel kernels take the arrays one by one: numba's parfors lose writes to an array
# taken from a tuple argument inside a prange loop (numba 0.68), so the public kernels
# (at most 9 arguments) unpack the grouped arrays and call them.
_drift_serial = serial_twin(_drift_parallel, "_drift_serial")
_drift_overdamped_serial = serial_twin(_drift_overdamped_parallel, "_drift_overdamped_serial")
_skin_moves_serial = serial_twin(_skin_moves, "_skin_moves_serial")
_forces_serial = serial_twin(_forces_parallel, "_forces_serial")
drift_serial = serial_twin(drift, "drift_serial", replace={"_drift_parallel": _drift_serial,
                                                          "_skin_moves": _skin_moves_serial})
drift_overdamped_serial = serial_twin(drift_overdamped, "drift_overdamped_serial",
                                      replace={"_drift_overdamped_parallel": _drift_overdamped_serial,
                                               "_skin_moves": _skin_moves_serial})
forces_serial = serial_twin(forces, "forces_serial", replace={"_forces_parallel": _forces_serial})
forces_walls_serial = serial_twin(forces_walls, "forces_walls_serial", replace={"_forces_parallel": _forces_serial})
forces_overdamped_serial = serial_twin(forces_overdamped, "forces_overdamped_serial",
                                       replace={"_forces_parallel": _forces_serial})
