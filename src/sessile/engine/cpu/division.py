"""numba CPU kernel of division: mothers split into two daughters that tile them.

``rods``, ``lineage`` and ``lists`` are :class:`sessile.engine.state.Rods`,
:class:`~sessile.engine.state.Lineage` and :class:`~sessile.engine.state.ListArrays`.
Which rods divide (l >= l_split) is chosen by :func:`dividing`; the random draws
(split fraction, daughters' division lengths, new ids) come from the driver's RNG,
so that a run is reproducible from its seed on every backend.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .device import inertia_perp, mass
from .neighbours import sort_row

__all__ = ["dividing", "divide", "leaving", "remove", "append_to_row"]


@njit(cache=True)
def dividing(n, length, l_split):
    """Slots (ascending, int64) of the live rods with l >= l_split."""
    count = 0
    for i in range(n):
        if length[i] >= l_split[i]:
            count += 1
    out = np.empty(count, dtype=np.int64)
    k = 0
    for i in range(n):
        if length[i] >= l_split[i]:
            out[k] = i
            k += 1
    return out


@njit(cache=True)
def append_to_row(nbr, nbr_count, row, value):
    """Append ``value`` to row ``row`` of the Verlet list (``nbr`` rows, ``nbr_count`` their
    lengths; 2D and 3D alike); returns False, and leaves the row as it was, when the row is full."""
    k = nbr_count[row]
    if k >= nbr.shape[1]:
        return False
    nbr[row, k] = value
    nbr_count[row] = k + 1
    return True


@njit(cache=True)
def divide(n, mothers, draws, t, body, rods, lineage, lists):
    """Divide the rods in ``mothers`` (slot indices, ascending); returns ``(n_new, list_ok)``.

    Mother m of length l, axis u, centre x splits at fraction p into daughters of
    lengths p l (kept in slot m, centre x - (1 - p)(l/2) u) and (1 - p) l (new slot,
    centre x + p (l/2) u) that tile the mother exactly, caps touching. Each takes
    the rigid-body velocity of its new centre, v + omega x (x_d - x), and the
    mother's omega; the first half-kick of the next step uses the mother's linear
    and angular acceleration (force scaled by m_d/m, torque by I_d/I), and the first
    growth after division the mother's pressure (an intensive quantity; the next force
    evaluation computes the daughters' own).
    ``draws = (fraction, new_split, new_ids)``: fraction (k,) in
    [fraction_min, fraction_max], new_split (2k,) the daughters' division lengths [d],
    new_ids (2k,) int64 their ids; t the birth time [sqrt(d/g)], ``body = (diameter,
    density)``. Capacity for n + k slots must be reserved. The Verlet list is updated in place: both daughters inherit the
    mother's row and each other (their axes lie on the mother's reference
    segment, so the skin criterion stays valid); the new slot is the largest
    index, so appending it keeps every row ascending. ``list_ok`` is False when a row
    overflowed; the caller must then rebuild the list.
    """
    pos, theta, axis, length, half = rods.pos, rods.theta, rods.axis, rods.length, rods.half
    vel, omega, force, torque, mass_, inertia = rods.vel, rods.omega, rods.force, rods.torque, rods.mass, rods.inertia
    l_split, ids, parent, birth_time = lineage.l_split, lineage.ids, lineage.parent, lineage.birth_time
    nbr, nbr_count, ref_ends = lists.nbr, lists.count, lists.ref_ends
    fraction, new_split, new_ids = draws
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
        rods.pressure[d2] = rods.pressure[m]
        rods.monod[d2] = rods.monod[m]  # the mother's, until the nutrient field's next update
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
            list_ok &= append_to_row(nbr, nbr_count, d2, other)
            list_ok &= append_to_row(nbr, nbr_count, other, d2)
        if append_to_row(nbr, nbr_count, d2, m):
            sort_row(nbr, d2, nbr_count[d2])
        else:
            list_ok = False
        list_ok &= append_to_row(nbr, nbr_count, m, d2)
        if nbr_count[m] > nbr.shape[1]:
            list_ok = False
    return n + k, list_ok




@njit(cache=True)
def leaving(n, pos, bound):
    """Slots (ascending, int64) of the live rods whose centre has |x| > ``bound`` [d]: those
    that left a channel along x through one of its open ends."""
    count = 0
    for i in range(n):
        if abs(pos[i, 0]) > bound:
            count += 1
    out = np.empty(count, dtype=np.int64)
    k = 0
    for i in range(n):
        if abs(pos[i, 0]) > bound:
            out[k] = i
            k += 1
    return out


@njit(cache=True)
def remove(n, slots, rods, lineage):
    """Remove the rods in ``slots`` (ascending, distinct): every later slot moves down over
    the gaps, so the survivors keep their relative order (and the forces, summed in slot
    order, stay reproducible). Returns the new count; the Verlet list must be rebuilt.
    ``rods`` and ``lineage``: :class:`~sessile.engine.state.Rods` and
    :class:`~sessile.engine.state.Lineage`."""
    k = slots.shape[0]
    if k == 0:
        return n
    write = slots[0]
    q = 0
    for read in range(slots[0], n):
        if q < k and slots[q] == read:
            q += 1
            continue
        for arr in (rods.pos, rods.axis, rods.vel, rods.force):
            arr[write, 0] = arr[read, 0]
            arr[write, 1] = arr[read, 1]
        for arr in (rods.theta, rods.length, rods.half, rods.omega, rods.torque, rods.mass, rods.inertia,
                    rods.pressure, rods.monod, lineage.l_split, lineage.birth_time):
            arr[write] = arr[read]
        lineage.ids[write] = lineage.ids[read]
        lineage.parent[write] = lineage.parent[read]
        write += 1
    return n - k
