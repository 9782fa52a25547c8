"""numba CPU kernels of 3D division (mothers split along their axis into two daughters) and of
the removal of rods that left a channel.

The conventions are those of :mod:`sessile.engine.cpu.division`: which rods divide is
:func:`sessile.engine.cpu.division.dividing` (l >= l_split, shared), and the random draws
(split fraction, the daughters' division lengths, new ids) come from the driver's RNG.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ..cpu.division import append_to_row
from ..cpu.neighbours import sort_row
from .device import inertia_axis, inertia_perp, mass

__all__ = ["divide", "remove"]


@njit(cache=True)
def divide(n, mothers, draws, t, body, rods, lineage, lists):
    """Divide the rods in ``mothers`` (slots, ascending); returns ``(n_new, list_ok)``.

    Mother m of length l, axis u, centre x, quaternion q splits at fraction p into
    daughters of lengths p l (slot m, centre x - (1 - p)(l/2) u) and (1 - p) l (new slot
    n + k, centre x + p (l/2) u), tiling the mother, caps touching. Both take the
    mother's q (so the same axis) and omega, and the rigid-body velocity of their
    centre, v + omega x (x_d - x). The next step's first half kick uses the mother's
    accelerations: force scaled by m_d/m, the torque's axial part by I_axis,d/I_axis
    and its normal part by I_perp,d/I_perp (so I^-1 T is the mother's).
    ``draws = (fraction (k,), new_split (2k,) [d], new_ids (2k,) int64)``; t the birth
    time [sqrt(d/g)]; ``body = (diameter, density)``. Capacity for n + k slots must be
    reserved. Both daughters inherit the mother's list row and reference segment (their
    axes lie on the mother's, so the never-miss bound stays valid) and each other; the
    new slot is the largest index, so appending keeps rows ascending. ``list_ok`` is
    False when a row overflowed; the caller must then rebuild.
    """
    pos, quat, axis, length, half = rods.pos, rods.quat, rods.axis, rods.length, rods.half
    vel, omega, force, torque, mass_ = rods.vel, rods.omega, rods.force, rods.torque, rods.mass
    i_axis, i_perp = rods.inertia_axis, rods.inertia_perp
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
        uz = axis[m, 2]
        wx = omega[m, 0]
        wy = omega[m, 1]
        wz = omega[m, 2]
        m_mother = mass_[m]
        ia_mother = i_axis[m]
        ip_mother = i_perp[m]
        # axial and normal parts of the mother's torque
        tu = torque[m, 0] * ux + torque[m, 1] * uy + torque[m, 2] * uz
        tax = tu * ux
        tay = tu * uy
        taz = tu * uz
        tnx = torque[m, 0] - tax
        tny = torque[m, 1] - tay
        tnz = torque[m, 2] - taz
        mother_id = ids[m]
        for side in range(2):
            if side == 0:
                slot = d2
                off = p * 0.5 * ll
                ld = (1.0 - p) * ll
                split = new_split[2 * q + 1]
                new_id = new_ids[2 * q + 1]
            else:
                slot = m
                off = -(1.0 - p) * 0.5 * ll
                ld = p * ll
                split = new_split[2 * q]
                new_id = new_ids[2 * q]
            ox = off * ux
            oy = off * uy
            oz = off * uz
            pos[slot, 0] = pos[m, 0] + ox
            pos[slot, 1] = pos[m, 1] + oy
            pos[slot, 2] = pos[m, 2] + oz
            vel[slot, 0] = vel[m, 0] + wy * oz - wz * oy
            vel[slot, 1] = vel[m, 1] + wz * ox - wx * oz
            vel[slot, 2] = vel[m, 2] + wx * oy - wy * ox
            for c in range(4):
                quat[slot, c] = quat[m, c]
            axis[slot, 0] = ux
            axis[slot, 1] = uy
            axis[slot, 2] = uz
            omega[slot, 0] = wx
            omega[slot, 1] = wy
            omega[slot, 2] = wz
            length[slot] = ld
            half[slot] = 0.5 * (ld - diameter)
            md = mass(ld, diameter, density)
            iad = inertia_axis(ld, diameter, density)
            ipd = inertia_perp(ld, diameter, density)
            mass_[slot] = md
            i_axis[slot] = iad
            i_perp[slot] = ipd
            fm = md / m_mother
            force[slot, 0] = force[m, 0] * fm
            force[slot, 1] = force[m, 1] * fm
            force[slot, 2] = force[m, 2] * fm
            fa = iad / ia_mother
            fp = ipd / ip_mother
            torque[slot, 0] = tax * fa + tnx * fp
            torque[slot, 1] = tay * fa + tny * fp
            torque[slot, 2] = taz * fa + tnz * fp
            # the mother's pressure, intensive, for the first growth after division
            rods.pressure[slot] = rods.pressure[m]
            rods.monod[slot] = rods.monod[m]  # the mother's, until the nutrient field's next update
            l_split[slot] = split
            ids[slot] = new_id
            parent[slot] = mother_id
            birth_time[slot] = t
            if side == 0:
                for c in range(7):
                    ref_ends[d2, c] = ref_ends[m, c]
        # neighbour rows: daughter 2 inherits the mother's row, and the two see each other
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
def remove(n, slots, rods, lineage, lists, moves):
    """Remove the rods in ``slots`` (ascending, distinct, < n); returns the new count n - k.

    Every later slot moves down over the gaps, so the survivors keep their relative order
    (the forces, summed in slot order, stay reproducible), as in 2D
    (:func:`sessile.engine.cpu.division.remove`). The Verlet list moves with them:
    ``lists`` (:class:`~sessile.engine.state3d.ListArrays3`) rows and ``ref_ends`` and the
    per-slot ``moves`` (cap,) are compacted, and every surviving row drops the removed
    rods and is renumbered by the (increasing) slot map, so rows stay ascending and hold
    every pair they held (docs/model.md, "3D dynamics": removing rods keeps the never-miss
    bound). The row counts must not exceed the row capacity (true after a build or a
    division that the caller did not have to follow by a rebuild). ``rods``:
    :class:`~sessile.engine.state3d.Rods3`; ``lineage``: :class:`~sessile.engine.state.Lineage`.
    """
    k = slots.shape[0]
    if k == 0:
        return n
    nbr, count, ref_ends = lists.nbr, lists.count, lists.ref_ends
    capacity = nbr.shape[1]
    new_index = np.empty(n, dtype=np.int64)
    q = 0
    write = 0
    for read in range(n):
        if q < k and slots[q] == read:
            new_index[read] = -1
            q += 1
        else:
            new_index[read] = write
            write += 1
    for read in range(n):
        w = new_index[read]
        if w < 0:
            continue
        # the row: read before write within a row (w <= read), and a row w < read was moved already
        m = 0
        for e in range(min(count[read], capacity)):
            j = new_index[nbr[read, e]]
            if j >= 0:
                nbr[w, m] = j
                m += 1
        count[w] = m
        if w == read:
            continue
        for arr in (rods.pos, rods.axis, rods.vel, rods.omega, rods.force, rods.torque):
            for c in range(3):
                arr[w, c] = arr[read, c]
        for c in range(4):
            rods.quat[w, c] = rods.quat[read, c]
        for c in range(7):
            ref_ends[w, c] = ref_ends[read, c]
        for arr1 in (rods.length, rods.half, rods.mass, rods.inertia_axis, rods.inertia_perp, rods.pressure,
                     rods.monod, lineage.l_split, lineage.birth_time, moves):
            arr1[w] = arr1[read]
        lineage.ids[w] = lineage.ids[read]
        lineage.parent[w] = lineage.parent[read]
    return n - k
