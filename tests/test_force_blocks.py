"""The CPU force kernel evaluates pairs in vectorised blocks (kernels._chunk_forces): it must
give the forces of the plain pair-by-pair sum bit for bit, walls included.

The reference below is plain Python: the physics functions of sessile.physics (not their
compiled copies), called pair by pair in list order, with each chunk's buffer summed in
chunk order as docs/model.md describes. Equality is exact (np.array_equal), because the
block kernel is meant to change nothing but the speed: a block flushed in a different order,
a wall contact added before its rod's row or a column mixed up in the staging changes the
last bits and fails here.
"""
import math

import numpy as np
import pytest

from reference.naive_engine import dense_random_rods
from sessile import Colony, load_config
from sessile.engine.cpu import kernels
from sessile.physics.contact import pair_force_2d
from sessile.physics.walls import rod_wall_force_2d
from sessile.simulation import Simulation


def _reference(n, nchunks, rods, nbr, count, law, table, wall_law, drag):
    """Forces (n, 2), torques (n,) and (max_overlap, max_rate2), pair by pair in plain Python."""
    pos, axis, half = rods.pos[:n], rods.axis[:n], rods.half[:n]
    vel, omega, mass, inertia = rods.vel[:n], rods.omega[:n], rods.mass[:n], rods.inertia[:n]
    stiffness, radius = law[1], 0.5 * law[0]
    buffers, tops = [], []
    max_overlap = max_rate2 = max_peak = 0.0
    arm = half + radius
    compliance = [1.0 / mass[k] + arm[k] * arm[k] / inertia[k] for k in range(n)]  # 1/m + (h + d/2)^2 / I
    for c in range(nchunks):
        lo, hi = c * n // nchunks, (c + 1) * n // nchunks
        buf = np.zeros((n, 3))
        top = hi
        for i in range(lo, hi):
            row = [int(j) for j in nbr[i, : count[i]]]
            if row:
                top = max(top, row[-1] + 1)
            for j in row:
                if j <= i:
                    continue
                fx, fy, ti, tj, overlap = pair_force_2d(i, j, pos, axis, half, vel, omega, mass, law)
                if overlap <= 0.0:
                    continue
                buf[i, 0] += fx
                buf[i, 1] += fy
                buf[i, 2] += ti
                buf[j, 0] -= fx
                buf[j, 1] -= fy
                buf[j, 2] += tj
                both = compliance[i] + compliance[j]
                max_overlap = max(max_overlap, overlap)
                # the bound 1.5 k_n delta^(1/2) (c_i + c_j), the root taken of the largest square
                max_peak = max(max_peak, overlap * both * both)
            for w in range(table.shape[0]):
                fx, fy, ti, overlap, stiff, _ = rod_wall_force_2d(pos[i, 0], pos[i, 1], axis[i, 0], axis[i, 1], half[i],
                                                               vel[i, 0], vel[i, 1], omega[i], mass[i], table[w],
                                                               wall_law)
                if overlap <= 0.0:
                    continue
                buf[i, 0] += fx
                buf[i, 1] += fy
                buf[i, 2] += ti
                arm_i = half[i] + radius
                max_overlap = max(max_overlap, overlap)
                max_rate2 = max(max_rate2, 1.5 * stiffness * stiff * (1.0 / mass[i] + arm_i * arm_i / inertia[i]))
        buffers.append(buf)
        tops.append(top)
    force, torque = np.zeros((n, 2)), np.zeros(n)
    for i in range(n):
        fx = fy = tz = 0.0
        for c in range(nchunks):
            if c * n // nchunks <= i < tops[c]:
                fx += buffers[c][i, 0]
                fy += buffers[c][i, 1]
                tz += buffers[c][i, 2]
        force[i] = (fx - drag * mass[i] * vel[i, 0], fy - drag * mass[i] * vel[i, 1])
        torque[i] = tz - drag * inertia[i] * omega[i]
    return force, torque, (max_overlap, max(max_rate2, 1.5 * stiffness * math.sqrt(max_peak)))


def _dense_random(n=700, seed=3):
    rng = np.random.default_rng(seed)
    x, u, length = dense_random_rods(n, rng, density=0.45)
    colony = Colony(x=x, u=u, length=length, v=rng.normal(0, 2, (n, 2)), omega=rng.normal(0, 2, (n, 1)))
    return Simulation(load_config(preset="thesis", overrides={"growth": {"rate": 1e-12}}), colony=colony)


def _grown_channel():
    # grown in a narrow open channel, so that most rods press on a side wall and most block
    # flushes fall inside the row of such a rod (the thesis preset: the fitted default
    # compresses past run.max_overlap in a channel at ~500 cells)
    cfg = load_config(preset="thesis", overrides={"walls": {"kind": "channel", "width": 8.0, "length": 200.0}})
    sim = Simulation(cfg)
    sim.run(until_cells=700, progress=False)
    return sim


@pytest.fixture(scope="module", params=["dense_random", "grown_channel"])
def state(request):
    sim = _dense_random() if request.param == "dense_random" else _grown_channel()
    return request.param, sim


@pytest.mark.parametrize("nchunks", [1, 3])
@pytest.mark.parametrize("parallel", [False, True])
def test_blocked_forces_equal_the_pair_by_pair_sum(state, nchunks, parallel):
    name, sim = state
    backend, s = sim.backend, sim.state
    n, rods, lists = s.n, s.rods, s.nlist.arrays
    table = backend.wall_table
    assert (table.shape[0] > 0) == (name == "grown_channel")
    # enough staged pairs per chunk for several full blocks (flushes in the middle of a row)
    staged_pairs = sum(int((lists.nbr[i, : lists.count[i]] > i).sum()) for i in range(n))
    assert staged_pairs > 2 * nchunks * kernels.BLOCK
    buffer = np.zeros((nchunks, s.capacity, 3))
    if table.shape[0]:
        kernel = kernels.forces_walls if parallel else kernels.forces_walls_serial
        stats = kernel(n, nchunks, rods, lists, backend.law, (table, backend.wall_law), backend.drag, buffer, 0.0)
    else:
        kernel = kernels.forces if parallel else kernels.forces_serial
        stats = kernel(n, nchunks, rods, lists, backend.law, backend.drag, buffer, 0.0)
    force, torque, ref_stats = _reference(n, nchunks, rods, lists.nbr, lists.count, backend.law, table,
                                          backend.wall_law, backend.drag)
    assert stats[0] > 0.0 and stats == pytest.approx(ref_stats, rel=0, abs=0)
    assert np.array_equal(rods.force[:n], force)
    assert np.array_equal(rods.torque[:n], torque)
    if table.shape[0]:  # the walls were pressed on, so their order was tested
        touching = [i for i in range(n) for w in range(table.shape[0])
                    if rod_wall_force_2d(*rods.pos[i], *rods.axis[i], rods.half[i], *rods.vel[i], rods.omega[i],
                                         rods.mass[i], table[w], backend.wall_law)[3] > 0.0]
        assert len(touching) > 20

