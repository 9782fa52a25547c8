"""numba CPU kernels of the 2D engine: arrays in, arrays out, no I/O, no state.

Arrays are indexed by slot; only the first ``n`` slots are live. Shapes use
``cap`` for the allocated capacity:

pos (cap, 2) centres [d]; theta (cap,) axis angle [rad]; axis (cap, 2) unit axes;
length (cap,) end-to-end length [d]; half (cap,) axis half-length (l - d)/2;
vel (cap, 2); omega (cap,); force (cap, 2); torque (cap,); mass (cap,);
inertia (cap,) I_perp; ref_ends (cap, 5) axis end points at the last neighbour
list build and 1/|b - a|^2 of that segment; nbr (cap, max_neighbours) int32 neighbour rows; nbr_count (cap,) int32.

The neighbour list is a full (symmetric) Verlet list: each row holds every rod
whose axis came within d + skin of the row's rod when the list was built. The
force kernel evaluates each pair once (j > i) and scatters into one buffer per
chunk of rows, then sums the chunks in a fixed order: no atomics, and the result
is bit-for-bit reproducible for a given number of chunks (threads).
"""
from __future__ import annotations

import math
import types

import numpy as np
from numba import njit, prange

from .device import inertia_perp, mass, pair_force_2d, segment_parameters

__all__ = [
    "drift", "forces", "kick", "build_neighbours", "locality_order", "divide",
]


@njit(inline="always", cache=True)
def _distance_to_segment(px, py, ax, ay, ex, ey, inv_len2):
    """Distance of point p from the segment a + s e, s in [0, 1]; inv_len2 = 1/|e|^2 (0 if e = 0)."""
    s = ((px - ax) * ex + (py - ay) * ey) * inv_len2
    s = min(1.0, max(0.0, s))
    dx = px - (ax + s * ex)
    dy = py - (ay + s * ey)
    return math.sqrt(dx * dx + dy * dy)


@njit(parallel=True, cache=True)
def drift(n, nchunks, dt, growth, pos, theta, axis, vel, omega, force, torque, mass_, inertia, length, half,
          ref_ends, body, centre):
    """First half of a velocity-Verlet step, then growth (eq 3.11).

    v += dt/2 F/m, omega += dt/2 T/I, x += dt v, theta += dt omega (the axis u is
    rotated by dt omega), l *= growth, and mass, inertia and half-length follow l.
    ``body = (diameter, density)``.

    Returns ``(max_move, finite)``. ``max_move`` is the largest distance of a
    rod's axis end from its reference segment, the segment at the last list
    build dilated by lam about ``centre``; it is exact, because the distance to
    a segment is convex along a segment. lam >= 1 is the measured expansion since
    the build (rms distance of the centres from ``centre``, now over then, and 1
    if the colony shrank). Any common lam >= 1 is valid for the Verlet criterion,
    since a dilation only moves rods apart; a growing colony expands almost
    affinely, so measuring motion against the dilated reference spares most
    rebuilds.
    ``finite`` says whether all positions are finite.
    """
    diameter, density = body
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
            ll = length[i] * growth
            length[i] = ll
            half[i] = 0.5 * (ll - diameter)
            mass_[i] = mass(ll, diameter, density)
            inertia[i] = inertia_perp(ll, diameter, density)
            r2_now += (x - cx) ** 2 + (y - cy) ** 2
            r2_ref += (0.5 * (ref_ends[i, 0] + ref_ends[i, 2]) - cx) ** 2 + \
                (0.5 * (ref_ends[i, 1] + ref_ends[i, 3]) - cy) ** 2
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
                bad = 1.0
        sums[c, 0] = r2_now
        sums[c, 1] = r2_ref
        sums[c, 2] = bad
    sum_now = 0.0
    sum_ref = 0.0
    finite = True
    for c in range(nchunks):
        sum_now += sums[c, 0]
        sum_ref += sums[c, 1]
        if sums[c, 2] > 0.0:
            finite = False
    lam = 1.0
    if sum_ref > 0.0 and sum_now > sum_ref:
        lam = math.sqrt(sum_now / sum_ref)
    inv_lam2 = 1.0 / (lam * lam)
    moves = np.zeros(nchunks)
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
            largest = max(largest, _distance_to_segment(e1x, e1y, a0, a1, ex, ey, inv_len2),
                          _distance_to_segment(e2x, e2y, a0, a1, ex, ey, inv_len2))
        moves[c] = largest
    return moves.max(), finite


@njit(parallel=True, cache=True)
def forces(n, nchunks, pos, axis, half, vel, omega, mass_, inertia, nbr, nbr_count, law, drag,
           buffer, force, torque):
    """Contact forces and torques (eqs 2.5-2.7) plus Stokes drag, into ``force``/``torque``.

    ``law = (diameter, stiffness, damping_normal, damping_tangential, friction)``;
    drag: F = -beta m v and T = -beta I omega (the rotational term is our choice,
    MODEL-NOTES). ``buffer`` is (nchunks, cap, 3) scratch space.

    Returns ``(max_overlap, max_rate2)``: the largest overlap [d] and an upper
    bound on the largest squared contact frequency omega^2 = k_eff / m_eff, with
    k_eff = 1.5 k_n delta^(1/2) the Hertz stiffness and 1/m_eff = sum over the
    two rods of 1/m + (h + d/2)^2 / I (lever arm bounded by the half-length plus
    the cap). The driver uses the latter for automatic sub-stepping.
    """
    diameter = law[0]
    stiffness = law[1]
    radius = 0.5 * diameter
    stats = np.zeros((nchunks, 2))
    tops = np.empty(nchunks, dtype=np.int64)
    for c in prange(nchunks):
        lo = c * n // nchunks
        hi = (c + 1) * n // nchunks
        # this chunk writes rows lo..top-1 only (rows are ascending, so the last
        # entry of a row is its largest neighbour): zero just those
        top = hi
        for i in range(lo, hi):
            if nbr_count[i] > 0:
                top = max(top, nbr[i, nbr_count[i] - 1] + 1)
        tops[c] = top
        buf = buffer[c]
        for k in range(lo, top):
            buf[k, 0] = 0.0
            buf[k, 1] = 0.0
            buf[k, 2] = 0.0
        max_overlap = 0.0
        max_rate2 = 0.0
        for i in range(lo, hi):
            xi = pos[i, 0]
            yi = pos[i, 1]
            for q in range(nbr_count[i]):
                j = nbr[i, q]
                if j <= i:
                    continue
                rx = xi - pos[j, 0]
                ry = yi - pos[j, 1]
                reach = half[i] + half[j] + diameter
                if rx * rx + ry * ry >= reach * reach:  # bounding circles apart: no contact
                    continue
                fx, fy, ti, tj, overlap = pair_force_2d(i, j, pos, axis, half, vel, omega, mass_, law)
                if overlap <= 0.0:
                    continue
                buf[i, 0] += fx
                buf[i, 1] += fy
                buf[i, 2] += ti
                buf[j, 0] -= fx
                buf[j, 1] -= fy
                buf[j, 2] += tj
                if overlap > max_overlap:
                    max_overlap = overlap
                arm_i = half[i] + radius
                arm_j = half[j] + radius
                inv_m = (1.0 / mass_[i] + arm_i * arm_i / inertia[i]
                         + 1.0 / mass_[j] + arm_j * arm_j / inertia[j])
                rate2 = 1.5 * stiffness * math.sqrt(overlap) * inv_m
                if rate2 > max_rate2:
                    max_rate2 = rate2
        stats[c, 0] = max_overlap
        stats[c, 1] = max_rate2
    for i in prange(n):
        fx = 0.0
        fy = 0.0
        tz = 0.0
        for c in range(nchunks):
            if c * n // nchunks <= i < tops[c]:
                fx += buffer[c, i, 0]
                fy += buffer[c, i, 1]
                tz += buffer[c, i, 2]
        force[i, 0] = fx - drag * mass_[i] * vel[i, 0]
        force[i, 1] = fy - drag * mass_[i] * vel[i, 1]
        torque[i] = tz - drag * inertia[i] * omega[i]
    max_overlap = 0.0
    max_rate2 = 0.0
    for c in range(nchunks):
        max_overlap = max(max_overlap, stats[c, 0])
        max_rate2 = max(max_rate2, stats[c, 1])
    return max_overlap, max_rate2


@njit(parallel=True, cache=True)
def kick(n, dt, vel, omega, force, torque, mass_, inertia):
    """Second half of a velocity-Verlet step: v += dt/2 F/m, omega += dt/2 T/I."""
    for i in prange(n):
        vel[i, 0] += 0.5 * dt * force[i, 0] / mass_[i]
        vel[i, 1] += 0.5 * dt * force[i, 1] / mass_[i]
        omega[i] += 0.5 * dt * torque[i] / inertia[i]


@njit(cache=True)
def _grid(n, pos, width):
    """Cell-list binning of the centres: (cell of each rod, first index per cell, order, nx, ny, origin)."""
    xmin = pos[0, 0]
    ymin = pos[0, 1]
    xmax = xmin
    ymax = ymin
    for i in range(n):
        xmin = min(xmin, pos[i, 0])
        xmax = max(xmax, pos[i, 0])
        ymin = min(ymin, pos[i, 1])
        ymax = max(ymax, pos[i, 1])
    nx = int((xmax - xmin) / width) + 1
    ny = int((ymax - ymin) / width) + 1
    cell = np.empty(n, dtype=np.int64)
    counts = np.zeros(nx * ny + 1, dtype=np.int64)
    for i in range(n):
        cx = min(int((pos[i, 0] - xmin) / width), nx - 1)
        cy = min(int((pos[i, 1] - ymin) / width), ny - 1)
        cell[i] = cx * ny + cy
        counts[cell[i] + 1] += 1
    for c in range(nx * ny):
        counts[c + 1] += counts[c]
    start = counts.copy()
    order = np.empty(n, dtype=np.int64)
    fill = counts[:-1].copy()
    for i in range(n):
        order[fill[cell[i]]] = i
        fill[cell[i]] += 1
    return cell, start, order, nx, ny, xmin, ymin


@njit(cache=True)
def locality_order(n, pos, width):
    """A permutation of the rods that sorts them by cell-list bin (for memory locality)."""
    cell, start, order, nx, ny, xmin, ymin = _grid(n, pos, width)
    return order


@njit(inline="always", cache=True)
def _sort_row(nbr, i, count):
    """Insertion sort of row i (rows are short): rows are kept ascending, so the
    order in which forces are summed does not depend on when the list was built."""
    for a in range(1, count):
        v = nbr[i, a]
        b = a - 1
        while b >= 0 and nbr[i, b] > v:
            nbr[i, b + 1] = nbr[i, b]
            b -= 1
        nbr[i, b + 1] = v


@njit(parallel=True, cache=True)
def build_neighbours(n, pos, axis, half, diameter, skin, nbr, nbr_count, ref_ends):
    """Fill the Verlet list from a cell list; record the reference axis segments.

    A pair enters the list when the closest-approach distance of the two axis
    segments is below d + skin. Bins have side (2 max(h) + d + skin)/2, so every
    such pair lies within two bins of each other. Each pair is tested once
    (j > i, in parallel over i), then a serial pass copies it into row j, and
    every row is sorted. Rows that would exceed the capacity of ``nbr`` are
    truncated, but ``nbr_count`` holds the true count; the function returns the
    largest count, and the caller must grow ``nbr`` and rebuild when it exceeds
    ``nbr.shape[1]``.
    """
    hmax = 0.0
    for i in range(n):
        hmax = max(hmax, half[i])
    cutoff = diameter + skin
    width = 0.5 * (2.0 * hmax + cutoff)  # half-width bins, 5 x 5 stencil: ~30 % fewer candidates than 3 x 3
    cell, start, order, nx, ny, xmin, ymin = _grid(n, pos, width)
    capacity = nbr.shape[1]
    upper = np.empty(n, dtype=np.int64)
    for i in prange(n):
        ci = cell[i] // ny
        cj = cell[i] % ny
        count = 0
        xi = pos[i, 0]
        yi = pos[i, 1]
        for gx in range(max(ci - 2, 0), min(ci + 3, nx)):
            for gy in range(max(cj - 2, 0), min(cj + 3, ny)):
                g = gx * ny + gy
                for q in range(start[g], start[g + 1]):
                    j = order[q]
                    if j <= i:
                        continue
                    rx = xi - pos[j, 0]
                    ry = yi - pos[j, 1]
                    reach = half[i] + half[j] + cutoff
                    if rx * rx + ry * ry >= reach * reach:
                        continue
                    b = axis[i, 0] * axis[j, 0] + axis[i, 1] * axis[j, 1]
                    s, t = segment_parameters(b, axis[i, 0] * rx + axis[i, 1] * ry,
                                              axis[j, 0] * rx + axis[j, 1] * ry, half[i], half[j])
                    dx = rx + s * axis[i, 0] - t * axis[j, 0]
                    dy = ry + s * axis[i, 1] - t * axis[j, 1]
                    if dx * dx + dy * dy < cutoff * cutoff:
                        if count < capacity:
                            nbr[i, count] = j
                        count += 1
        upper[i] = count
        h = half[i]
        ref_ends[i, 0] = xi - h * axis[i, 0]
        ref_ends[i, 1] = yi - h * axis[i, 1]
        ref_ends[i, 2] = xi + h * axis[i, 0]
        ref_ends[i, 3] = yi + h * axis[i, 1]
        ref_ends[i, 4] = 1.0 / (4.0 * h * h) if h > 0.0 else 0.0
    # mirror: i joins row j for every j in the upper part of row i (reads only
    # positions < upper[i], which the appends never touch)
    for i in range(n):
        nbr_count[i] = upper[i]
    for i in range(n):
        for q in range(min(upper[i], capacity)):
            j = nbr[i, q]
            k = nbr_count[j]
            if k < capacity:
                nbr[j, k] = i
            nbr_count[j] = k + 1
    largest = 0
    for i in prange(n):
        _sort_row(nbr, i, min(nbr_count[i], capacity))
    for i in range(n):
        largest = max(largest, nbr_count[i])
    return largest


@njit(cache=True)
def _append(nbr, nbr_count, row, value):
    k = nbr_count[row]
    if k >= nbr.shape[1]:
        return False
    nbr[row, k] = value
    nbr_count[row] = k + 1
    return True


@njit(cache=True)
def divide(n, mothers, fraction, new_split, new_ids, t, body,
           pos, theta, axis, length, half, vel, omega, force, torque, mass_, inertia,
           l_split, ids, parent, birth_time, ref_ends, nbr, nbr_count):
    """Divide the rods in ``mothers`` (slot indices, ascending); returns ``(n_new, list_ok)``.

    Mother m of length l, axis u, centre x splits at fraction p into daughters of
    lengths p l (kept in slot m, centre x - (1 - p)(l/2) u) and (1 - p) l (new slot,
    centre x + p (l/2) u) that tile the mother exactly, caps touching. Each takes
    the rigid-body velocity of its new centre, v + omega x (x_d - x), and the
    mother's omega; the first half-kick of the next step uses the mother's linear
    and angular acceleration (force scaled by m_d/m, torque by I_d/I).
    ``new_split`` (2k,) holds the daughters' division lengths, ``new_ids`` (2k,)
    their ids. The Verlet list is updated in place: both daughters inherit the
    mother's row and each other (their axes lie on the mother's reference
    segment, so the skin criterion stays valid); the new slot is the largest
    index, so appending it keeps every row ascending. ``list_ok`` is False when a row
    overflowed; the caller must then rebuild the list.
    """
    diameter, density = body
    list_ok = True
    k = mothers.shape[0]
    for q in range(k):
        m = mothers[q]
        d2 = n + q
        p = fraction[q]
        ll = length[m]
        ux = axis[m, 0]
        uy = axis[m, 1]
        x = pos[m, 0]
        y = pos[m, 1]
        w = omega[m]
        m_mother = mass_[m]
        i_mother = inertia[m]
        mother_id = ids[m]
        # daughter 2 (new slot) first, from the mother's state
        off2 = p * 0.5 * ll
        l2 = (1.0 - p) * ll
        pos[d2, 0] = x + off2 * ux
        pos[d2, 1] = y + off2 * uy
        theta[d2] = theta[m]
        axis[d2, 0] = ux
        axis[d2, 1] = uy
        length[d2] = l2
        half[d2] = 0.5 * (l2 - diameter)
        vel[d2, 0] = vel[m, 0] - w * off2 * uy
        vel[d2, 1] = vel[m, 1] + w * off2 * ux
        omega[d2] = w
        mass_[d2] = mass(l2, diameter, density)
        inertia[d2] = inertia_perp(l2, diameter, density)
        force[d2, 0] = force[m, 0] * mass_[d2] / m_mother
        force[d2, 1] = force[m, 1] * mass_[d2] / m_mother
        torque[d2] = torque[m] * inertia[d2] / i_mother
        l_split[d2] = new_split[2 * q + 1]
        ids[d2] = new_ids[2 * q + 1]
        parent[d2] = mother_id
        birth_time[d2] = t
        for c in range(5):
            ref_ends[d2, c] = ref_ends[m, c]
        # daughter 1 replaces the mother in slot m
        off1 = -(1.0 - p) * 0.5 * ll
        l1 = p * ll
        pos[m, 0] = x + off1 * ux
        pos[m, 1] = y + off1 * uy
        length[m] = l1
        half[m] = 0.5 * (l1 - diameter)
        vel[m, 0] = vel[m, 0] - w * off1 * uy
        vel[m, 1] = vel[m, 1] + w * off1 * ux
        mass_[m] = mass(l1, diameter, density)
        inertia[m] = inertia_perp(l1, diameter, density)
        force[m, 0] = force[m, 0] * mass_[m] / m_mother
        force[m, 1] = force[m, 1] * mass_[m] / m_mother
        torque[m] = torque[m] * inertia[m] / i_mother
        l_split[m] = new_split[2 * q]
        ids[m] = new_ids[2 * q]
        parent[m] = mother_id
        birth_time[m] = t
        # neighbour rows
        count = min(nbr_count[m], nbr.shape[1])
        nbr_count[d2] = 0
        for r in range(count):
            other = nbr[m, r]
            list_ok &= _append(nbr, nbr_count, d2, other)
            list_ok &= _append(nbr, nbr_count, other, d2)
        if _append(nbr, nbr_count, d2, m):
            _sort_row(nbr, d2, nbr_count[d2])
        else:
            list_ok = False
        list_ok &= _append(nbr, nbr_count, m, d2)
        if nbr_count[m] > nbr.shape[1]:
            list_ok = False
    return n + k, list_ok


# Serial twins of the parallel kernels, for small colonies where waking the thread
# pool costs more than the work. They run the same loops (prange becomes range) with
# the same chunking, so their results are bit-for-bit those of the parallel kernels.
# Each twin gets its own name: numba's on-disk cache is keyed by the function's
# qualified name, and a twin sharing it would overwrite the parallel build.
def _serial_twin(kernel, name):
    func = kernel.py_func
    twin = types.FunctionType(func.__code__, func.__globals__, name, func.__defaults__, func.__closure__)
    twin.__qualname__ = name
    twin.__doc__ = f"Serial twin of :func:`{func.__name__}`."
    return njit(cache=True)(twin)


drift_serial = _serial_twin(drift, "drift_serial")
forces_serial = _serial_twin(forces, "forces_serial")
kick_serial = _serial_twin(kick, "kick_serial")
build_neighbours_serial = _serial_twin(build_neighbours, "build_neighbours_serial")
