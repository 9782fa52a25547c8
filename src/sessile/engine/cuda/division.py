"""CUDA kernels of division: which rods divide, the daughters, and their list rows.

The same division as the CPU backend's (:func:`sessile.engine.cpu.division.divide`:
daughters tile the mother, rigid-body velocities, scaled accelerations), on the device,
one thread per mother. The random draws come from the driver's RNG.

The list rows are updated on the device without a rebuild, to the same rows as the
CPU's serial update: with ``dau[m]`` the new slot of mother m's second daughter (-1 for
rods that do not divide), the new row of a rod r < n is its old row, plus ``dau[j]``
for every j in it, plus ``dau[r]``; the row of a new daughter d of mother m is m's old
row, plus ``dau[j]`` for every j in it, plus m. Every thread writes its own row of a
second buffer from the old rows only (no races, no atomics), then sorts it.
"""
from __future__ import annotations

import numpy as np
from numba import cuda

from .device import derived, mul_rn
from .neighbours import sort_row

__all__ = ["flag_dividing", "take", "divide", "mark", "inherit_rows", "drop", "survivors"]


@cuda.jit(cache=True)
def flag_dividing(length, l_split, n, out, istats):
    """Append the slots with l >= l_split to ``out`` (in any order; the host sorts them) and
    count them in ``istats[0]`` (integer atomics: the set and the count are deterministic)."""
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        if length[i] >= l_split[i]:
            out[cuda.atomic.add(istats, 0, 1)] = i


@cuda.jit(cache=True)
def take(src, index, out):
    """out[q] = src[index[q]]."""
    for q in range(cuda.grid(1), index.shape[0], cuda.gridsize(1)):
        out[q] = src[index[q]]


@cuda.jit(cache=True)
def divide(mothers, draws, n, t, body, rods, lineage, ref_ends):
    """Divide the k rods in ``mothers`` (ascending slots): daughter 1 stays in slot m,
    daughter 2 takes slot n + q. ``draws = (fraction (k,), new_split (2k,) [d], new_ids
    (2k,))``; t the birth time [sqrt(d/g)]; ``body = (diameter, density)``. Capacity for
    n + k slots must be reserved. Daughter 2 inherits the mother's reference segment."""
    fraction, new_split, new_ids = draws
    diameter, density = body
    pos, theta, axis, length, half = rods.pos, rods.theta, rods.axis, rods.length, rods.half
    vel, omega, force, torque, mass_, inertia = rods.vel, rods.omega, rods.force, rods.torque, rods.mass, rods.inertia
    l_split, ids, parent, birth_time = lineage.l_split, lineage.ids, lineage.parent, lineage.birth_time
    for q in range(cuda.grid(1), mothers.shape[0], cuda.gridsize(1)):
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
        off2 = p * 0.5 * ll
        l2 = mul_rn(1.0 - p, ll)  # rounded, as stored (see device.derived)
        pos[d2, 0] = x + off2 * ux
        pos[d2, 1] = y + off2 * uy
        theta[d2] = theta[m]
        axis[d2, 0] = ux
        axis[d2, 1] = uy
        length[d2] = l2
        half[d2], mass_[d2], inertia[d2] = derived(l2, diameter, density)
        vel[d2, 0] = vel[m, 0] - w * off2 * uy
        vel[d2, 1] = vel[m, 1] + w * off2 * ux
        omega[d2] = w
        force[d2, 0] = force[m, 0] * mass_[d2] / m_mother
        force[d2, 1] = force[m, 1] * mass_[d2] / m_mother
        torque[d2] = torque[m] * inertia[d2] / i_mother
        rods.pressure[d2] = rods.pressure[m]  # intensive: the mother's, until the next evaluation
        rods.monod[d2] = rods.monod[m]  # the mother's, until the nutrient field's next update
        l_split[d2] = new_split[2 * q + 1]
        ids[d2] = new_ids[2 * q + 1]
        parent[d2] = mother_id
        birth_time[d2] = t
        for c in range(5):
            ref_ends[d2, c] = ref_ends[m, c]
        off1 = -(1.0 - p) * 0.5 * ll
        l1 = mul_rn(p, ll)
        pos[m, 0] = x + off1 * ux
        pos[m, 1] = y + off1 * uy
        length[m] = l1
        half[m], mass_[m], inertia[m] = derived(l1, diameter, density)
        vel[m, 0] = vel[m, 0] - w * off1 * uy
        vel[m, 1] = vel[m, 1] + w * off1 * ux
        force[m, 0] = force[m, 0] * mass_[m] / m_mother
        force[m, 1] = force[m, 1] * mass_[m] / m_mother
        torque[m] = torque[m] * inertia[m] / i_mother
        l_split[m] = new_split[2 * q]
        ids[m] = new_ids[2 * q]
        parent[m] = mother_id
        birth_time[m] = t


@cuda.jit(cache=True)
def mark(mothers, n, dau, value):
    """dau[mothers[q]] = n + q (value = 1) or -1 (value = 0)."""
    for q in range(cuda.grid(1), mothers.shape[0], cuda.gridsize(1)):
        dau[mothers[q]] = n + q if value else -1


@cuda.jit(cache=True)
def inherit_rows(old, mothers, dau, n, new, istats):
    """The rows after division (module docstring) into ``new = (nbr, count)`` from ``old``
    (the rows before); ``istats[0]`` = 1 when a row overflows (the caller rebuilds)."""
    nbr_old, count_old = old
    nbr_new, count_new = new
    capacity = nbr_new.shape[1]
    total = n + mothers.shape[0]
    for r in range(cuda.grid(1), total, cuda.gridsize(1)):
        src = r if r < n else mothers[r - n]
        k = 0
        c_old = count_old[src]
        if c_old > capacity:  # the old row was truncated: rebuild
            cuda.atomic.max(istats, 0, 1)
            c_old = capacity
        for a in range(c_old):
            if k < capacity:
                nbr_new[r, k] = nbr_old[src, a]
            k += 1
        for a in range(c_old):
            d = dau[nbr_old[src, a]]
            if d >= 0:
                if k < capacity:
                    nbr_new[r, k] = d
                k += 1
        extra = dau[r] if r < n else src
        if extra >= 0:
            if k < capacity:
                nbr_new[r, k] = extra
            k += 1
        count_new[r] = k
        if k > capacity:
            cuda.atomic.max(istats, 0, 1)
        else:
            sort_row(nbr_new, r, k)


@cuda.jit(cache=True)
def drop(slots, keep):
    """keep[slots[q]] = 0 (``keep``: 1 for every live slot before)."""
    for q in range(cuda.grid(1), slots.shape[0], cuda.gridsize(1)):
        keep[slots[q]] = 0


@cuda.jit(cache=True)
def survivors(keep, rank, n, order):
    """order[rank[i]] = i for every kept slot i < n (``rank``: exclusive scan of ``keep``):
    the survivors in their old order, for a gather."""
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        if keep[i]:
            order[rank[i]] = i
