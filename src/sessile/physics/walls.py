"""Rod-wall contacts in 2D: walls as data, the Hertz law of the cells with mu_cw (MODEL-NOTES).

Plain scalar Python (the engine compiles it with ``numba.njit(inline="always")``), plus
:func:`wall_table`, which turns the ``[walls]`` section of the configuration into the
small array of primitives the force kernel loops over. No kernel knows what a channel
or a well is: it sees rows of the table.

**Primitives** (one row of the (n_walls, 6) float64 table each; reduced units, d):

====================  ============================================  =====================
kind (column 0)       columns 1-5                                   cells live
====================  ============================================  =====================
``LINE`` = 0          point (px, py), unit normal (nx, ny), 0       where (x - p)·n > 0
``CIRCLE_INSIDE`` = 1 centre (cx, cy), radius R, 0, 0               inside, |x - c| < R
``CIRCLE_OUTSIDE`` = 2 centre (cx, cy), radius R, 0, 0              outside (a pillar)
====================  ============================================  =====================

**Contact.** A wall is an immobile body of infinite mass: the reduced mass of the
contact is the rod's mass m_i, and the law is :func:`sessile.physics.contact.contact_law`
(thesis eqs 2.6-2.7) with the cell-wall friction mu_cw. The rod touches a wall through
the virtual sphere (diameter d) at the deepest point of its axis segment. For a line and
for the inside of a circle the depth is largest at an end of the segment (it is linear,
resp. convex, along the segment), so both end spheres are tested, each on its own: a
tilted rod touches with its deeper end, a rod lying flat with both (MODEL-NOTES: "for a
rod lying flat, use both ends"), and the second contact fades in continuously as the rod
turns flat. For a pillar (outside of a circle) the deepest point is the axis point
closest to the centre: one sphere. The overlap of a sphere of centre c is
delta = d/2 - (c - p)·n (line), |c - centre| + d/2 - R (inside), R + d/2 - |c - centre|
(outside); n is the wall's normal at the contact, pointing into the cells' side; the
force acts at the middle of the overlap, c - (d/2 - delta/2) n, as for two cells.
Each contact also returns its term of the contact pressure of pressure-limited growth,
2 F . (x - x_c): the pair term of the rod and its mirror image across the wall, so that a
cell pressed only by a wall is as pressed as one pressed by a cell.

**The soft pad (3D).** :func:`cell_modulus` and :func:`pad_stiffness` turn the Young's
modulus of an agarose pad into the Hertz stiffness of a cell's virtual sphere pressed into
it (docs/model.md, "The soft agarose pad"); the pad itself is a row of the 3D wall table
(:data:`sessile.physics.contact3d.WALL_PAD`).
"""
from __future__ import annotations

import math

import numpy as np

from .contact import contact_law

__all__ = ["LINE", "CIRCLE_INSIDE", "CIRCLE_OUTSIDE", "WALL_COLUMNS", "sphere_wall_force_2d",
           "rod_wall_force_2d", "wall_table", "wall_overlaps", "CELL_POISSON", "PAD_POISSON", "cell_modulus",
           "pad_stiffness"]

LINE = 0.0
CIRCLE_INSIDE = 1.0
CIRCLE_OUTSIDE = 2.0
#: Columns of a row of the wall table.
WALL_COLUMNS = 6
#: Poisson ratio nu_c of a cell, taken incompressible (its volume is water under turgor).
CELL_POISSON = 0.5
#: Poisson ratio nu_p of an agarose pad, taken incompressible (a water-swollen gel indented faster
#: than the water drains out of it).
PAD_POISSON = 0.5


def cell_modulus(stiffness, diameter):
    """Young's modulus E_c [rho d g] of the cells implied by their Hertz stiffness k_n.

    Two virtual spheres of radius R = d/2 touch with the effective radius R_eff = d/4 and the
    effective modulus E* = E_c / (2 (1 - nu_c^2)); Hertz's F = (4/3) E* R_eff^(1/2) delta^(3/2)
    is thesis eq 2.6 with k_n = (4/3) E* (d/4)^(1/2), hence E_c = 3 (1 - nu_c^2) k_n / d^(1/2).
    ``stiffness`` k_n [rho d^3 g / d^(3/2)], ``diameter`` d [d]; nu_c = :data:`CELL_POISSON`.
    """
    return 3.0 * (1.0 - CELL_POISSON ** 2) * stiffness / math.sqrt(diameter)


def pad_stiffness(modulus, stiffness, diameter):
    """Hertz stiffness k_pad [rho d^3 g / d^(3/2)] of a cell's virtual sphere (radius d/2)
    pressed into an elastic half-space of Young's modulus ``modulus`` E_p [rho d g].

    F = k_pad delta^(3/2) with k_pad = (4/3) E* (d/2)^(1/2) and 1/E* = (1 - nu_c^2)/E_c +
    (1 - nu_p^2)/E_p (Hertz, sphere on a half-space, both bodies elastic), E_c the cells'
    modulus from their k_n (:func:`cell_modulus`, ``stiffness`` k_n, ``diameter`` d [d]), nu_c
    = :data:`CELL_POISSON`, nu_p = :data:`PAD_POISSON`. A pad much softer than the cells gives
    k_pad ~ (4/3) E_p/(1 - nu_p^2) (d/2)^(1/2): the pad, not the cell, deforms.
    """
    compliance = (1.0 - CELL_POISSON ** 2) / cell_modulus(stiffness, diameter) + (1.0 - PAD_POISSON ** 2) / modulus
    return (4.0 / 3.0) * math.sqrt(0.5 * diameter) / compliance


def sphere_wall_force_2d(cx, cy, xx, xy, vx, vy, w, mass, nx, ny, overlap, law):
    """Force of a wall on one virtual sphere of a rod, and its torque about the rod's centre (2D).

    ``(cx, cy)`` the sphere centre [d]; ``(xx, xy)``, ``(vx, vy)`` and ``w`` the rod's
    centre, velocity [d/sqrt(d/g)] and angular velocity about z [1/sqrt(d/g)]; ``mass``
    m_i [rho d^3] (reduced mass against an infinite mass); ``(nx, ny)`` the wall's unit
    normal at the contact, towards the cell; ``overlap`` delta > 0 [d]. ``law =
    (diameter, stiffness, damping_normal, damping_tangential, mu_cw)``.

    Returns ``(fx, fy, torque, virial)`` [rho d^3 g], [rho d^4 g], [rho d^4 g]: F = F_n n + F_t
    (eqs 2.5-2.7, :func:`~sessile.physics.contact.contact_law`) applied at the contact point
    x_c = c - (d/2 - delta/2) n, with the velocity of that point of the rod, v + omega x a
    (a = x_c - x), as the relative velocity; ``virial`` = 2 F . (x - x_c), the pair virial
    F_ij . (x_i - x_j) of the rod and its mirror image across the wall, whose centre lies twice
    as far from x as the contact point (docs/model.md, "Pressure-limited growth").
    """
    diameter, stiffness, damping_normal, damping_tangential, friction = law
    reach = 0.5 * diameter - 0.5 * overlap
    ax = cx - reach * nx - xx
    ay = cy - reach * ny - xy
    vrx = vx - w * ay
    vry = vy + w * ax
    vn = vrx * nx + vry * ny
    fn, ftx, fty, ftz = contact_law(overlap, vn, vrx - vn * nx, vry - vn * ny, 0.0, mass, stiffness,
                                    damping_normal, damping_tangential, friction)
    fx = fn * nx + ftx
    fy = fn * ny + fty
    return fx, fy, ax * fy - ay * fx, -2.0 * (ax * fx + ay * fy)


def _sphere_depth(cx, cy, wall, radius):
    """Overlap delta [d] of the sphere at (cx, cy) with ``wall`` and the wall's unit normal there."""
    kind = wall[0]
    if kind == LINE:
        nx = wall[3]
        ny = wall[4]
        return radius - ((cx - wall[1]) * nx + (cy - wall[2]) * ny), nx, ny
    dx = cx - wall[1]
    dy = cy - wall[2]
    r = math.sqrt(dx * dx + dy * dy)
    if r > 0.0:
        ex = dx / r
        ey = dy / r
    else:  # at the centre: any direction
        ex = 1.0
        ey = 0.0
    if kind == CIRCLE_INSIDE:
        return r + radius - wall[3], -ex, -ey
    return wall[3] + radius - r, ex, ey


def rod_wall_force_2d(xx, xy, ux, uy, h, vx, vy, w, mass, wall, law):
    """Total contact force of one wall on one rod, and its torque about the rod's centre (2D).

    The rod: centre ``(xx, xy)`` [d], unit axis ``(ux, uy)``, axis half-length ``h`` =
    (l - d)/2 [d], velocity ``(vx, vy)``, angular velocity ``w``, mass ``mass``. ``wall``:
    one row (6,) of the wall table (module docstring); ``law``: as in
    :func:`sphere_wall_force_2d`, with mu_cw.

    Returns ``(fx, fy, torque, overlap, stiff, virial)``: the force and torque summed over the
    rod's spheres in contact (both ends for a line or a well, the closest axis point for a
    pillar; one sphere when h = 0), the largest overlap delta [d] (<= 0 when no sphere
    touches; then the force is zero), the sum over the contacts of delta^(1/2), for the
    sub-step bound (a flat rod on a wall has two contacts in parallel), and the wall's
    contact virial [rho d^4 g], summed over the same contacts (:func:`sphere_wall_force_2d`).
    """
    radius = 0.5 * law[0]
    fx = 0.0
    fy = 0.0
    tz = 0.0
    deepest = -math.inf
    stiff = 0.0
    virial = 0.0
    if wall[0] == CIRCLE_OUTSIDE:
        s = (wall[1] - xx) * ux + (wall[2] - xy) * uy
        if s > h:
            s = h
        elif s < -h:
            s = -h
        ends = 1
    else:
        s = -h
        ends = 2 if h > 0.0 else 1
    for e in range(ends):
        cx = xx + s * ux
        cy = xy + s * uy
        overlap, nx, ny = _sphere_depth(cx, cy, wall, radius)
        if overlap > deepest:
            deepest = overlap
        if overlap > 0.0:
            gx, gy, gt, gw = sphere_wall_force_2d(cx, cy, xx, xy, vx, vy, w, mass, nx, ny, overlap, law)
            fx += gx
            fy += gy
            tz += gt
            stiff += math.sqrt(overlap)
            virial += gw
        s = h
    return fx, fy, tz, deepest, stiff, virial


def wall_overlaps(x, u, length, table, diameter):
    """Largest overlap [d] of each rod with any wall, (N,), plain numpy (checks and tests).

    ``x`` (N, 2) centres, ``u`` (N, 2) unit axes, ``length`` (N,) [d]; ``table`` the
    (n_walls, 6) wall table. -inf when there are no walls.
    """
    x = np.asarray(x, dtype=np.float64).reshape(-1, 2)
    u = np.asarray(u, dtype=np.float64).reshape(-1, 2)
    h = 0.5 * (np.asarray(length, dtype=np.float64) - diameter)
    out = np.full(len(x), -np.inf)
    radius = 0.5 * diameter
    for wall in np.asarray(table, dtype=np.float64).reshape(-1, WALL_COLUMNS):
        if wall[0] == CIRCLE_OUTSIDE:
            s = np.clip(((wall[1:3] - x) * u).sum(axis=1), -h, h)
            points = [x + s[:, None] * u]
        else:
            points = [x - h[:, None] * u, x + h[:, None] * u]
        for c in points:
            if wall[0] == LINE:
                depth = radius - ((c - wall[1:3]) * wall[3:5]).sum(axis=1)
            else:
                r = np.hypot(c[:, 0] - wall[1], c[:, 1] - wall[2])
                depth = r + radius - wall[3] if wall[0] == CIRCLE_INSIDE else wall[3] + radius - r
            out = np.maximum(out, depth)
    return out


def wall_table(walls) -> np.ndarray:
    """The (n_walls, 6) primitive table of a ``[walls]`` section (``kind``, ``width``,
    ``radius``; :class:`sessile.config.WallsConfig` or any object with those attributes).

    - ``"none"``: no rows.
    - ``"channel"`` of width w along x, centred on the origin (where the seed cells are
      placed): two lines, y = -w/2 with normal +y and y = +w/2 with normal -y. Its open
      ends are not walls; cells leaving them are removed by the driver.
    - ``"well"`` of radius R: one ``CIRCLE_INSIDE`` centred on the origin.
    """
    kind = "none" if walls is None else walls.kind
    if kind == "none":
        return np.zeros((0, WALL_COLUMNS))
    if kind == "channel":
        half = 0.5 * float(walls.width)
        return np.array([[LINE, 0.0, -half, 0.0, 1.0, 0.0], [LINE, 0.0, half, 0.0, -1.0, 0.0]])
    if kind == "well":
        return np.array([[CIRCLE_INSIDE, 0.0, 0.0, float(walls.radius), 0.0, 0.0]])
    raise ValueError(f"walls.kind: no primitives for {kind!r}")
