"""CUDA kernels of the 2D integration: drift and growth, the skin test, forces, the kick.

Each kernel loops over the rods with a grid stride (``i`` from ``cuda.grid(1)`` in steps
of ``cuda.gridsize(1)``), so any launch geometry gives the same result, and each
thread writes only its own rods. ``rods`` is a :class:`sessile.engine.state.Rods` of
device arrays (shapes and units there; ``cap`` slots, the first ``n`` live),
``lists`` a :class:`sessile.engine.state.ListArrays`.

``stats`` (4,) float64 on the device collects the step report: [0] largest skin move
[d], [1] largest overlap [d], [2] bound on the largest squared contact frequency
[g/d], [3] 1.0 if a position is not finite. Maxima are combined per block in shared
memory and across blocks with ``cuda.atomic.max``: a maximum is exact in any order,
so these are deterministic.

**Forces without float atomics.** The list is full (row i holds every neighbour of i,
ascending), and thread i sums the forces on its own rod i over its row, in the row's
order. A pair's force is evaluated as ``pair_contact_2d`` on the values of (lo, hi), lo < hi,
from both sides (the CPU backend's orientation), so the two rods receive exactly opposite forces
(Newton's third law holds bit for bit). Each pair is evaluated twice, once per rod: the
price of a fixed summation order, hence of bit-for-bit reproducible runs and exact
resume, independent of thread scheduling and launch geometry.
"""
from __future__ import annotations

import math

from numba import cuda, float64

from .device import SHARED, derived, distance_to_segment, mul_rn, nutrient_growth_factor, pair_contact_2d, pressure_2d
from .reduce import block_max

__all__ = ["reset_stats", "drift", "extent", "moves", "forces", "kick", "derive"]


@cuda.jit(cache=True)
def reset_stats(stats):
    """stats[:] = 0 (one thread; float or integer arrays)."""
    if cuda.grid(1) == 0:
        for k in range(stats.shape[0]):
            stats[k] = 0


@cuda.jit(cache=True)
def derive(rods, body, n):
    """half = (l - d)/2, mass and inertia from the length, by :func:`~.device.derived` as in
    :func:`drift` and division, so a loaded state equals a running one bit for bit.
    ``body = (d, rho)``."""
    diameter, density = body
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        rods.half[i], rods.mass[i], rods.inertia[i] = derived(rods.length[i], diameter, density)


@cuda.jit(cache=True)
def drift(rods, ref_ends, body, centre, dt, growth, n, partial, stats, pressure_law):
    """First half kick, drift, rotation and growth of each rod (eq 3.11), as on the CPU.

    v += dt/2 F/m, omega += dt/2 T/I, x += dt v, theta += dt omega (the axis rotated by
    dt omega with the CPU backend's series), l *= the rod's growth factor
    (:func:`sessile.physics.growth.growth_factor` of ``growth`` = 1 + alpha dt at its
    pressure of the last evaluation, ``pressure_law = (code, p_stall, hill_n)``, and its Monod
    factor ``rods.monod``, :func:`sessile.physics.nutrient.nutrient_growth_factor`); mass,
    inertia and half follow l.
    ``body = (diameter, density)``; ``centre`` (2,) the dilation centre [d]. Writes
    ``partial[i] = (|x_i - c|^2, |m_i - c|^2)`` with m_i the midpoint of the reference
    segment (summed by :func:`sessile.engine.cuda.reduce.sum_columns` for the dilation
    lam) and sets ``stats[3]`` when a position is not finite.
    """
    buf = cuda.shared.array(SHARED, float64)
    diameter, density = body
    cx = centre[0]
    cy = centre[1]
    pos, axis, vel = rods.pos, rods.axis, rods.vel
    bad = 0.0
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        m = rods.mass[i]
        vx = vel[i, 0] + 0.5 * dt * rods.force[i, 0] / m
        vy = vel[i, 1] + 0.5 * dt * rods.force[i, 1] / m
        w = rods.omega[i] + 0.5 * dt * rods.torque[i] / rods.inertia[i]
        vel[i, 0] = vx
        vel[i, 1] = vy
        rods.omega[i] = w
        x = pos[i, 0] + dt * vx
        y = pos[i, 1] + dt * vy
        turn = dt * w
        th = rods.theta[i] + turn
        pos[i, 0] = x
        pos[i, 1] = y
        rods.theta[i] = th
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
        # rounded: what is stored is what the rest is derived from
        ll = mul_rn(rods.length[i], nutrient_growth_factor(growth, rods.pressure[i], pressure_law, rods.monod[i]))
        rods.length[i] = ll
        rods.half[i], rods.mass[i], rods.inertia[i] = derived(ll, diameter, density)
        partial[i, 0] = (x - cx) ** 2 + (y - cy) ** 2
        partial[i, 1] = (0.5 * (ref_ends[i, 0] + ref_ends[i, 2]) - cx) ** 2 + \
            (0.5 * (ref_ends[i, 1] + ref_ends[i, 3]) - cy) ** 2
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
            bad = 1.0
    bad = block_max(buf, bad)
    if cuda.threadIdx.x == 0 and bad > 0.0:
        cuda.atomic.max(stats, 3, bad)


@cuda.jit(cache=True)
def extent(rods, sums, n, out):
    """:func:`sessile.engine.extent.state_extent` on the device: ``out[0]`` the fastest tip speed
    |v| + |omega| l/2 [d/sqrt(d/g)], ``out[1]`` the largest distance of a centre from the
    centroid ``sums[0] / n`` (``sums[0]``: the column sums of the centres) [d], ``out[2]``,
    ``out[3]`` > 0 where a tip speed or a distance is NaN (then the CPU returns NaN). ``out``
    must be zero on entry; maxima are exact in any order, so the blocks combine them with
    atomics."""
    buf = cuda.shared.array(SHARED, float64)
    cx = sums[0, 0] / n
    cy = sums[0, 1] / n
    pos, vel, omega, length = rods.pos, rods.vel, rods.omega, rods.length
    tip_max = 0.0
    dist_max = 0.0
    tip_nan = 0.0
    dist_nan = 0.0
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        w2 = omega[i] * omega[i]
        tip = math.sqrt(vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1]) + math.sqrt(w2) * 0.5 * length[i]
        dx = pos[i, 0] - cx
        dy = pos[i, 1] - cy
        dist = math.sqrt(dx * dx + dy * dy)
        if tip != tip:
            tip_nan = 1.0
        elif tip > tip_max:
            tip_max = tip
        if dist != dist:
            dist_nan = 1.0
        elif dist > dist_max:
            dist_max = dist
    tip_max = block_max(buf, tip_max)
    dist_max = block_max(buf, dist_max)
    tip_nan = block_max(buf, tip_nan)
    dist_nan = block_max(buf, dist_nan)
    if cuda.threadIdx.x == 0:
        cuda.atomic.max(out, 0, tip_max)
        cuda.atomic.max(out, 1, dist_max)
        cuda.atomic.max(out, 2, tip_nan)
        cuda.atomic.max(out, 3, dist_nan)


@cuda.jit(cache=True)
def moves(rods, ref_ends, centre, lam_floor, sums, n, moved, stats):
    """The exact skin test (docs/model.md, "Neighbour search"), as on the CPU.

    lam = max(lam_floor, sqrt(sum |x - c|^2 / sum |m - c|^2)) from ``sums[0]`` (every
    thread computes the same value); ``moved[i]`` = the largest distance of rod i's axis
    ends from its reference segment dilated by lam about ``centre`` [d]; ``stats[0]`` =
    its maximum.
    """
    buf = cuda.shared.array(SHARED, float64)
    cx = centre[0]
    cy = centre[1]
    sum_now = sums[0, 0]
    sum_ref = sums[0, 1]
    lam = lam_floor
    if sum_ref > 0.0 and sum_now > sum_ref * lam_floor * lam_floor:
        lam = math.sqrt(sum_now / sum_ref)
    inv_lam2 = 1.0 / (lam * lam)
    pos, axis, half = rods.pos, rods.axis, rods.half
    largest = 0.0
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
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
        move = max(distance_to_segment(e1x, e1y, a0, a1, ex, ey, inv_len2),
                   distance_to_segment(e2x, e2y, a0, a1, ex, ey, inv_len2))
        moved[i] = move
        largest = max(largest, move)
    largest = block_max(buf, largest)
    if cuda.threadIdx.x == 0:
        cuda.atomic.max(stats, 0, largest)


@cuda.jit(cache=True)
def forces(rods, lists, law, drag, n, stats, pressure_law):
    """Contact forces and torques (eqs 2.5-2.7) plus Stokes drag into ``rods.force``/``torque``;
    with a growth law (``pressure_law[0]`` > 0) also each rod's contact pressure W / (2 A)
    into ``rods.pressure`` [rho d^2 g] (:mod:`sessile.physics.growth`), its pair virials
    F_lo . (x_lo - x_hi), the same for both rods of a pair, summed over the row in order.

    ``law = (diameter, stiffness, damping_normal, damping_tangential, friction)``; drag
    F = -beta m v, T = -beta I omega. Thread i sums over its full row in ascending order
    (see the module docstring). ``stats[1]``, ``stats[2]``: the largest overlap [d] and
    the bound on the squared contact frequency 1.5 k delta^(1/2) (1/m_i + (h_i + d/2)^2/I_i
    + 1/m_j + (h_j + d/2)^2/I_j) [g/d] used for sub-stepping, as on the CPU.
    """
    buf = cuda.shared.array(SHARED, float64)
    diameter = law[0]
    stiffness = law[1]
    radius = 0.5 * diameter
    pos, axis, half, vel, omega = rods.pos, rods.axis, rods.half, rods.vel, rods.omega
    mass_, inertia = rods.mass, rods.inertia
    nbr, count = lists.nbr, lists.count
    virial = pressure_law[0] != 0
    max_overlap = 0.0
    max_rate2 = 0.0
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        # rod i's values once per row, in registers (read through the arrays per neighbour,
        # they were ~20 global loads a pair: the compiler cannot keep them across the
        # stores of the row)
        xi = pos[i, 0]
        yi = pos[i, 1]
        uxi = axis[i, 0]
        uyi = axis[i, 1]
        hi_ = half[i]
        vxi = vel[i, 0]
        vyi = vel[i, 1]
        wi = omega[i]
        mi = mass_[i]
        ii = inertia[i]
        fx = 0.0
        fy = 0.0
        tz = 0.0
        wsum = 0.0
        for q in range(count[i]):
            j = nbr[i, q]
            xj = pos[j, 0]
            yj = pos[j, 1]
            hj = half[j]
            rx = xi - xj  # +-(x_lo - x_hi): the same square
            ry = yi - yj
            reach = hi_ + hj + diameter  # a + b == b + a in IEEE arithmetic
            if rx * rx + ry * ry >= reach * reach:  # bounding circles apart: no contact
                continue
            uxj = axis[j, 0]
            uyj = axis[j, 1]
            vxj = vel[j, 0]
            vyj = vel[j, 1]
            wj = omega[j]
            mj = mass_[j]
            ij = inertia[j]
            first = i < j  # the pair is evaluated as (lo, hi) from both of its rods
            px, py, t_lo, t_hi, overlap = pair_contact_2d(
                xi if first else xj, yi if first else yj, uxi if first else uxj, uyi if first else uyj,
                hi_ if first else hj, vxi if first else vxj, vyi if first else vyj, wi if first else wj,
                mi if first else mj,
                xj if first else xi, yj if first else yi, uxj if first else uxi, uyj if first else uyi,
                hj if first else hi_, vxj if first else vxi, vyj if first else vyi, wj if first else wi,
                mj if first else mi, law)
            if overlap <= 0.0:
                continue
            if first:
                fx += px
                fy += py
                tz += t_lo
            else:
                fx -= px
                fy -= py
                tz += t_hi
            if virial:  # x_hi - x_lo is -(x_lo - x_hi) exactly
                wsum += px * (rx if first else -rx) + py * (ry if first else -ry)
            if overlap > max_overlap:
                max_overlap = overlap
            h_lo = hi_ if first else hj
            h_hi = hj if first else hi_
            m_lo = mi if first else mj
            m_hi = mj if first else mi
            i_lo = ii if first else ij
            i_hi = ij if first else ii
            arm_i = h_lo + radius
            arm_j = h_hi + radius
            inv_m = (1.0 / m_lo + arm_i * arm_i / i_lo
                     + 1.0 / m_hi + arm_j * arm_j / i_hi)
            rate2 = 1.5 * stiffness * math.sqrt(overlap) * inv_m
            if rate2 > max_rate2:
                max_rate2 = rate2
        fx -= drag * mi * vxi
        fy -= drag * mi * vyi
        tz -= drag * ii * wi
        rods.force[i, 0] = fx
        rods.force[i, 1] = fy
        rods.torque[i] = tz
        if virial:
            rods.pressure[i] = pressure_2d(wsum, rods.length[i], diameter)
    max_overlap = block_max(buf, max_overlap)
    max_rate2 = block_max(buf, max_rate2)
    if cuda.threadIdx.x == 0:
        cuda.atomic.max(stats, 1, max_overlap)
        cuda.atomic.max(stats, 2, max_rate2)


@cuda.jit(cache=True)
def kick(rods, dt, n):
    """Second half kick of velocity Verlet, v += dt/2 F/m, omega += dt/2 T/I. A kernel of its
    own: fused into :func:`forces` it would race with the threads that read these velocities."""
    vel, force = rods.vel, rods.force
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        vel[i, 0] += 0.5 * dt * force[i, 0] / rods.mass[i]
        vel[i, 1] += 0.5 * dt * force[i, 1] / rods.mass[i]
        rods.omega[i] += 0.5 * dt * rods.torque[i] / rods.inertia[i]
