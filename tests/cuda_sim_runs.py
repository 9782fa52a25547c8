"""Runs for tests/test_cuda_backend.py, under the CUDA simulator (NUMBA_ENABLE_CUDASIM=1).

    NUMBA_ENABLE_CUDASIM=1 python tests/cuda_sim_runs.py OUTDIR CHECK [CHECK ...]

With SESSILE_CUDA_DEVICE_TESTS=1 and no simulator they run on a real GPU instead (the
tests do that when SESSILE_CUDA_DEVICE_TESTS=1 is set for pytest).

The simulator must be switched on before numba is imported, so these runs live in a
script of their own that the tests start in a subprocess. Each CHECK writes OUTDIR/CHECK.npz
(the CPU reference runs beside the CUDA ones, in the same process); the tests assert.
Sizes are tiny: every simulated GPU thread is a Python thread.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np


def _require_simulator():
    """The simulator, or (SESSILE_CUDA_DEVICE_TESTS=1) a real GPU: the same checks on hardware."""
    import os

    from numba import config

    if not config.ENABLE_CUDASIM and os.environ.get("SESSILE_CUDA_DEVICE_TESTS") != "1":
        raise SystemExit("cuda_sim_runs.py: set NUMBA_ENABLE_CUDASIM=1 before starting it "
                         "(or SESSILE_CUDA_DEVICE_TESTS=1 to run it on a GPU)")


def jammed_colony(n=48, seed=3):
    """Random rods in a box: dense, overlapping (a jammed, badly overlapping state), with
    random velocities and spins so that every term of the contact law is active."""
    from sessile.analysis.synthetic import random_rods
    from sessile.colony import Colony

    c = random_rods(n, box=9.0, length=(1.0, 3.5), seed=seed)
    rng = np.random.default_rng(seed)
    return Colony(x=c.x, u=c.u, length=c.length, v=rng.normal(0.0, 0.5, (n, 2)),
                  omega=rng.normal(0.0, 0.5, (n, 1)), l_split=np.full(n, 10.0), birth_time=np.zeros(n))


def dividing_colony(n_side=2, seed=0, fast=0, squeeze=False, split=(1.001, 1.2)):
    """Packed patches of touching rods (22 with the defaults), moving with the affine expansion of a
    growing colony, whose division lengths lie ``split`` (default 0.1-20 %) above their lengths (and at least 2.25 d > d/fraction_min, so that no daughter is shorter than one diameter): most divide
    within 200 steps of dt = 1e-3. ``fast`` rods get a speed of 30 d/sqrt(d/g) (0.03 d per
    step), so that the list must be rebuilt every dozen steps. ``squeeze``: the rods move
    inwards instead (v = -alpha (x - c)), which presses them into contact."""
    from sessile.analysis.synthetic import planted_domains
    from sessile.colony import Colony

    c, _ = planted_domains(n_side=n_side, patch_size=4.0, length=(2.3, 3.0), seed=seed)
    rng = np.random.default_rng(seed)
    v = (-2.0 if squeeze else 0.5) * 2 * np.log(2) * (c.x - c.x.mean(axis=0))
    if fast:
        pick = rng.choice(c.n, fast, replace=False)
        angle = rng.uniform(0, 2 * np.pi, fast)
        v[pick] = 30.0 * np.column_stack([np.cos(angle), np.sin(angle)])
    # rods cut short at a patch edge (>= 1.2 d) divide later: no daughter below one diameter
    split = np.maximum(c.length * rng.uniform(*split, c.n), 2.25)
    return Colony(x=c.x, u=c.u, length=c.length, v=v, l_split=split, birth_time=np.zeros(c.n))


def _config(backend, **run):
    from sessile import load_config

    over = {"run": {"backend": backend, **run}}
    if backend == "cpu":
        over["run"]["threads"] = 1
    return load_config(overrides=over)


def check_forces(out: Path) -> None:
    """Forces, torques and list of a jammed state on both backends (no integration), then
    the same after removing four rods."""
    from sessile.engine.backend import get_backend

    colony = jammed_colony()
    cfg = _config("cpu")
    res = {}
    for name in ("cpu", "cuda"):
        b = get_backend(name, physics=cfg.physics, skin=cfg.run.skin, threads=1 if name == "cpu" else None)
        s = b.allocate(16)  # grows on load: exercises the capacity growth
        b.load(s, colony)
        b.rebuild(s, sort=False)
        res[f"{name}_stats"] = np.array(b.compute_forces(s))
        snap = b.snapshot(s, ("force", "torque"))
        res[f"{name}_force"], res[f"{name}_torque"] = snap["force"], snap["torque"]
        nl = s.nlist
        nbr = nl.nbr if name == "cpu" else nl.nbr.copy_to_host()
        count = nl.count if name == "cpu" else nl.count.copy_to_host()
        rows = np.full((colony.n, 64), -1, dtype=np.int64)
        for i in range(colony.n):
            rows[i, : count[i]] = nbr[i, : count[i]]
        res[f"{name}_rows"] = rows
        res[f"{name}_capacity"] = np.array(s.capacity)
        # remove four rods (as a channel's open end would): the survivors keep their order
        res[f"{name}_removed"] = b.remove(s, np.array([0, 5, 17, 40]))
        res[f"{name}_leaving"] = b.leaving(s)
        b.compute_forces(s)
        for key, v in b.snapshot(s).items():
            res[f"{name}_after_{key}"] = v
        count = s.nlist.count if name == "cpu" else s.nlist.count.copy_to_host()
        res[f"{name}_after_count"] = count[: s.n].copy()
        res[f"{name}_extent"] = _extents(b, colony)
    np.savez(out / "forces.npz", **res)


def _extents(backend, colony) -> np.ndarray:
    """The blow-up check's (tip speed, distance) of ``colony`` on ``backend``, then with a NaN
    velocity, then with a NaN position as well (rows of a (3, 2) array)."""
    rows = []
    for bad in ((), ("v",), ("v", "x")):
        c = colony.subset(np.arange(colony.n))
        if "v" in bad:
            c.v[7, 1] = np.nan
        if "x" in bad:
            c.x[11, 0] = np.nan
        s = backend.allocate(16)
        backend.load(s, c)
        rows.append(backend.extent(s))
    return np.array(rows)


CHECKPOINTS = (1, 10, 50, 100, 200)


def _trajectory(backend, colony, steps=CHECKPOINTS):
    from sessile.simulation import Simulation

    sim = Simulation(_config(backend), colony=colony)
    rec = {}
    for k in steps:
        sim.run(steps=k - sim.step, progress=False)
        snap = sim.backend.snapshot(sim.state)
        order = np.argsort(snap["id"])
        for key in ("id", "x", "theta", "length", "v", "omega", "parent"):
            rec[f"{backend}_{k}_{key}"] = snap[key][order]
    rec[f"{backend}_substeps"] = np.array(sim.mean_substeps)
    rec[f"{backend}_rebuilds"] = np.array(sim.backend.counters(sim.state)["rebuilds"])
    return rec


def check_trajectory(out: Path) -> None:
    """200 steps of a growing, dividing colony on both backends, recorded at CHECKPOINTS."""
    colony = dividing_colony()
    rec = {}
    for backend in ("cpu", "cuda"):
        rec.update(_trajectory(backend, colony))
    np.savez(out / "trajectory.npz", **rec)


def check_nevermiss(out: Path) -> None:
    """A dividing colony with fast rods, 160 steps on the CUDA backend: after every step, every
    pair in contact (axes closer than d, O(N^2) brute force) must be in the list, and every
    row must be ascending and mirrored in the rows of its entries."""
    from sessile.physics.geometry import segment_distance_2d
    from sessile.simulation import Simulation

    sim = Simulation(_config("cuda"), colony=dividing_colony(fast=4, seed=1, squeeze=True))
    d = sim.config.physics.diameter
    missed, checked, asym, unsorted, ns = 0, 0, 0, 0, []
    for _ in range(160):
        sim.run(steps=1, progress=False)
        a = sim.backend.snapshot(sim.state, ("x", "u", "length"))
        n = sim.n
        nl = sim.state.nlist
        nbr, count = nl.nbr.copy_to_host()[:n], nl.count.copy_to_host()[:n]
        rows = [set(nbr[i, : count[i]].tolist()) for i in range(n)]
        for i in range(n):
            r = nbr[i, : count[i]]
            unsorted += int(np.any(np.diff(r) <= 0))
            asym += sum(1 for j in r if i not in rows[j])
        half = 0.5 * (a["length"] - d)
        # all pairs whose bounding circles overlap (numpy), then the exact axis distance
        sep = np.linalg.norm(a["x"][:, None, :] - a["x"][None, :, :], axis=-1)
        near = np.argwhere(np.triu(sep < half[:, None] + half[None, :] + d, 1))
        for i, j in near:
            gap = segment_distance_2d(a["x"][i, 0], a["x"][i, 1], a["u"][i, 0], a["u"][i, 1], half[i],
                                      a["x"][j, 0], a["x"][j, 1], a["u"][j, 0], a["u"][j, 1], half[j])
            if gap < d:
                checked += 1
                missed += int(j not in rows[i])
        ns.append(n)
    c = sim.backend.counters(sim.state)
    np.savez(out / "nevermiss.npz", missed=missed, checked=checked, asym=asym, unsorted=unsorted,
             n=np.array(ns), rebuilds=c["rebuilds"], steps=sim.step)


def check_resume(out: Path) -> None:
    """Run A: 2k steps straight; run B: k steps written to a trajectory, resumed from its last
    frame, k more. Both on the CUDA backend."""
    from sessile.simulation import Simulation
    from sessile.writers import TrajectoryOutput

    k = 30
    colony = dividing_colony(seed=2)
    a = Simulation(_config("cuda", frame_interval=0.05), colony=colony)
    a.run(steps=2 * k, progress=False)
    path = out / "resume.h5"
    b = Simulation(_config("cuda", frame_interval=0.05), colony=colony)
    b.attach(TrajectoryOutput(path, interval=0.05))
    b.run(steps=k, progress=False)
    n_mid = b.n
    del b
    c = Simulation.resume(path, backend="cuda")
    c.attach(TrajectoryOutput(path, interval=0.05, resume=True))
    c.run(steps=k, progress=False)
    sa, sc = a.backend.snapshot(a.state), c.backend.snapshot(c.state)
    np.savez(out / "resume.npz", n_mid=n_mid, n_start=colony.n, step_a=a.step, step_c=c.step,
             **{f"a_{key}": v for key, v in sa.items()}, **{f"c_{key}": v for key, v in sc.items()})


def check_determinism(out: Path, steps=(15, 80), reps=2) -> None:
    """The same run ``reps`` times in this process, snapshots after each of ``steps``: a
    dividing colony with fast rods (the list is rebuilt every dozen steps). The tests also
    run it once under another launch geometry (SESSILE_CUDA_THREADS/BLOCKS), 15 steps."""
    from sessile.engine.cuda import device
    from sessile.simulation import Simulation

    res = {"threads": device.THREADS, "blocks": device.MAX_BLOCKS}
    for rep in range(reps):
        sim = Simulation(_config("cuda"), colony=dividing_colony(fast=3, seed=4))
        for k in steps:
            sim.run(steps=k - sim.step, progress=False)
            for key, v in sim.backend.snapshot(sim.state).items():
                res[f"{rep}_{k}_{key}"] = v
        res[f"{rep}_rebuilds"] = sim.backend.counters(sim.state)["rebuilds"]
    np.savez(out / "determinism.npz", **res)


def check_geometry(out: Path) -> None:
    """:func:`check_determinism` once, 15 steps (run it with another launch geometry)."""
    from sessile.engine.cuda import device

    from sessile.engine.backend import get_backend

    check_determinism(out, steps=(15,), reps=1)
    (out / "determinism.npz").rename(out / f"geometry_{device.THREADS}x{device.MAX_BLOCKS}.npz")
    cfg = _config("cuda")
    np.save(out / f"extent_{device.THREADS}x{device.MAX_BLOCKS}.npy",
            _extents(get_backend("cuda", physics=cfg.physics, skin=cfg.run.skin), jammed_colony()))


def check_warmup(out: Path) -> None:
    """The GPU's kernel warm-up (skipped under the simulator unless forced) runs its tiny state."""
    from sessile.engine.cuda.backend import warm_up
    from sessile.engine.cuda.device import SIMULATOR

    if SIMULATOR:
        assert warm_up() == 0.0  # nothing to compile under the simulator
    spent = warm_up(force=True)
    np.savez(out / "warmup.npz", spent=spent, again=warm_up(force=True))


CHECKS = {"warmup": check_warmup, "forces": check_forces, "trajectory": check_trajectory, "nevermiss": check_nevermiss,
          "resume": check_resume, "determinism": check_determinism, "geometry": check_geometry}


def main(argv) -> None:
    _require_simulator()
    out = Path(argv[0])
    out.mkdir(parents=True, exist_ok=True)
    times = {}
    for name in argv[1:]:
        t0 = time.perf_counter()
        CHECKS[name](out)
        times[name] = round(time.perf_counter() - t0, 2)
    print(json.dumps({"seconds": times}))


if __name__ == "__main__":
    main(sys.argv[1:])
