"""Shape of a 3D colony on open agar: height, footprint radius, h/R and layer fractions against N,
with and without pressure-limited growth.

    python benchmarks/bench_dome.py                                   # no law, seed 0, to 2x10^4 cells
    python benchmarks/bench_dome.py --law linear --p-stall 300 1000 --seeds 0 1 2
    python benchmarks/bench_dome.py --law hill --p-stall 500 --friction-wall 0.4 0.8
    python benchmarks/bench_dome.py --law linear --p-stall 300 --checkpoints 500 1000 2000 5000 10000 20000 50000 100000
    python benchmarks/bench_dome.py --smoke                           # tiny sizes, seconds (run by the tests)

Each case grows two flat seed cells with the real driver (``run.dimensions = 3``, ``[walls] kind =
"substrate"``, no top and no pad: open agar; automatic sub-steps; the fitted default physics of
``preset_config("default")`` with only ``physics.friction_wall``, ``physics.gravity`` and the
``[growth]`` law changed) and records, at each checkpoint cell number N:

- **h** [d], the colony's height: the highest point of any cell, max_i (z_i + |u_z,i|(l_i - d)/2 +
  d/2), the apex of the dome (what a profilometer or an interferometer measures at the centre of a
  colony, as in Warren et al. 2019). ``h99``, the 99th percentile of the same tops, is given beside it:
  it is robust to one cell perched on top, but it lies below the apex of a dome, whose top few per
  cent of cells all sit near the centre.
- **R** [d], the footprint radius: the 95th percentile of the in-plane distance of the centres of
  the cells that touch the substrate (the lowest point of the axis below 0.6 d) from their
  centroid (0.97 of the radius for centres spread uniformly over a disc). An outline-area radius
  sqrt(A/pi) would be the 2D colony's R (docs/model.md), but on the substrate the touching cells
  cover only part of the footprint (``coverage`` = A/(pi R^2), 0.3-0.4 for the unlimited dome),
  so it is given beside it as ``R_area``, with ``R_max``, the farthest centre.
- ``h_mid`` [d], the highest top half-way out (centres 0.4-0.6 R from the centre): a dome has
  h_mid/h ~ 0.75-0.84 (a parabolic cap), a monolayer with a pile at its centre far less; and
  ``apex_r``, the distance of the highest cell from the centre in units of R (near 0 for a dome).
- **h/R** and ``h99/R``.
- **layer fractions**: a cell's layer is floor(z/d) + 1 from its centre height z, bins of one
  diameter (a flat cell of the first layer has z ~ d/2, one resting on it z ~ 3d/2); the
  fractions of the cells in layer 1, 2 and 3 or higher.
- the median and 99th percentile of the cells' contact pressure (``pressure``, rho d g, the virial
  of the pressure law; the kernels compute it only with a law on, so it is null for ``--law none``:
  ``--law linear --p-stall 1e12`` is the unlimited colony with its pressures), the simulated time t [sqrt(d/g)], the cumulated wall time [s] (numba
  compilation excluded: the kernels are loaded before any timer starts) and the process's peak
  RSS [MB] at that point.

Between consecutive checkpoints the growth speeds V_R = dR/dt and V_H = dh/dt are given, and their
ratio (Warren et al., eLife 8:e41093, 2019, Fig. 1H-I: V_H/V_R = 12.4/45.2 = 0.27 late in growth).
A case stops at its last checkpoint, at ``--max-wall`` seconds, or at a blow-up (the message's
first sentence is kept). One JSON row per checkpoint and one summary row per case.
"""
from __future__ import annotations

import argparse
import itertools
import json
import math
import resource
import time

import numpy as np

from sessile.config import preset_config
from sessile.engine.cpu3d.backend import warm_up
from sessile.errors import BlowUpError
from sessile.simulation import Simulation

CHECKPOINTS = (500, 1000, 2000, 5000, 10_000, 20_000)

#: Warren et al. 2019 (Fig. 1H-I): V_H / V_R = 12.4 / 45.2 um/h, the late colony's h/R.
WARREN_H_OVER_R = 12.4 / 45.2


def peak_rss_mb() -> float:
    """Peak resident set size of this process [MB] (Linux reports ru_maxrss in kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


#: A cell touches the substrate when the lowest point of its axis is below this height [d]: d/2
#: at contact, plus a tenth of a diameter for cells just lifted off by their neighbours.
TOUCH_HEIGHT = 0.6


def shape(x: np.ndarray, u: np.ndarray, length: np.ndarray, diameter: float = 1.0) -> dict:
    """Height, footprint radius and layer fractions of a 3D colony on the substrate z = 0.

    Parameters
    ----------
    x, u : (N, 3) arrays
        Centres [d] and unit axes.
    length : (N,) array
        Rod lengths l [d], caps included.
    diameter : float
        Cell diameter d [d].

    Returns
    -------
    dict
        ``h``, ``h99`` [d]: max and 99th percentile of the cells' tops z + |u_z|(l - d)/2 + d/2.
        ``h_mid`` [d]: the highest top of the cells whose centre lies 0.4-0.6 R from the centroid,
        the height half-way out (h_mid/h = 0.75-0.84 for a parabolic cap, d/h for a monolayer
        with a pile at its centre). ``apex_r``: the in-plane distance of the highest cell from
        the centroid, in units of R (near 0 for a dome).
        ``R`` [d]: 95th percentile of the in-plane distance of the centres of the cells touching
        the substrate (axis bottom below :data:`TOUCH_HEIGHT` d) from their centroid. ``R_max``
        [d]: the largest in-plane distance of any centre from that centroid. ``R_area`` [d]:
        sqrt(A/pi), A the touching cells' outlines projected on the substrate, (l - d) d
        sqrt(1 - u_z^2) + pi d^2/4 each, and ``coverage`` = A / (pi R^2), the share of the footprint
        that they cover. ``h_over_R``, ``h99_over_R``. ``layer1``, ``layer2``, ``layer3plus``: the
        fractions of the cells by centre-height bin floor(z/d) + 1; ``touching``: the fraction
        touching the substrate.
    """
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    length = np.asarray(length, dtype=np.float64)
    d = float(diameter)
    n = len(length)
    half = 0.5 * np.maximum(length - d, 0.0)
    top = x[:, 2] + half * np.abs(u[:, 2]) + 0.5 * d
    touch = x[:, 2] - half * np.abs(u[:, 2]) < TOUCH_HEIGHT * d
    if not touch.any():
        raise ValueError("shape: no cell touches the substrate (a colony lifted off z = 0?)")
    layer = np.floor(x[:, 2] / d).astype(np.int64) + 1
    centre = x[touch, :2].mean(axis=0)
    r = np.hypot(x[:, 0] - centre[0], x[:, 1] - centre[1])
    radius = float(np.percentile(r[touch], 95))
    in_plane = np.sqrt(np.clip(1.0 - u[touch, 2] ** 2, 0.0, 1.0))
    area = float(np.sum(2.0 * half[touch] * d * in_plane + 0.25 * math.pi * d * d))
    h = float(top.max())
    h99 = float(np.percentile(top, 99))
    ring = (r >= 0.4 * radius) & (r <= 0.6 * radius)
    h_mid = float(top[ring].max()) if ring.any() else float("nan")
    apex = int(np.argmax(top))
    return {"h": h, "h99": h99, "h_mid": h_mid, "apex_r": float(r[apex]) / radius, "R": radius, "R_max": float(r.max()), "R_area": math.sqrt(area / math.pi),
            "coverage": area / (math.pi * radius * radius), "h_over_R": h / radius, "h99_over_R": h99 / radius,
            "layer1": float(np.count_nonzero(layer <= 1)) / n, "layer2": float(np.count_nonzero(layer == 2)) / n,
            "layer3plus": float(np.count_nonzero(layer >= 3)) / n, "touching": float(np.count_nonzero(touch)) / n}


def case_config(law: str, p_stall: float | None, friction_wall: float, gravity: float, hill_n: float,
                seed: int, threads: int, max_overlap: float | None = None):
    """The run's Config: the fitted default, 3D on the substrate (no top, no pad), with the law."""
    growth = {"pressure_law": law}
    if law != "none":
        growth["p_stall"] = p_stall
        growth["hill_n"] = hill_n
    run = {"dimensions": 3, "seed": seed, "threads": threads}
    if max_overlap is not None:
        run["max_overlap"] = max_overlap
    return preset_config("default", {"run": run, "walls": {"kind": "substrate"}, "growth": growth,
                                     "physics": {"friction_wall": friction_wall, "gravity": gravity}})


def grow(law: str, p_stall: float | None, friction_wall: float, gravity: float, hill_n: float, seed: int,
         checkpoints, max_wall: float, threads: int = 1, max_overlap: float | None = None, emit=None) -> dict:
    """Grow one colony through ``checkpoints`` (cell numbers); a row per checkpoint reached
    (``shape`` plus pressure, t, wall, RSS, V_R, V_H), and the case's summary."""
    cfg = case_config(law, p_stall, friction_wall, gravity, hill_n, seed, threads, max_overlap)
    sim = Simulation(cfg)
    case = {"law": law, "p_stall": None if law == "none" else p_stall,
            "hill_n": hill_n if law == "hill" else None, "friction_wall": friction_wall, "gravity": gravity,
            "seed": seed}
    rows, stopped = [], None
    wall = 0.0
    last = None
    for target in sorted(checkpoints):
        t0 = time.perf_counter()
        try:
            # in slices, so a case that slows down stops near max_wall rather than far past it
            while sim.n < target and wall + time.perf_counter() - t0 < max_wall:
                sim.run(until_cells=min(target, max(sim.n + 1, int(sim.n * 1.05))), progress=False)
        except BlowUpError as exc:
            stopped = str(exc).split(". ", 1)[0]
        wall += time.perf_counter() - t0
        if sim.n < target:
            if stopped is None:
                stopped = f"max_wall {max_wall:g} s at N = {sim.n}"
            break
        a = sim.backend.snapshot(sim.state, ("x", "u", "length", "pressure"))
        row = dict(case, N=int(sim.n), t=round(sim.t, 4), **shape(a["x"], a["u"], a["length"],
                                                                  cfg.physics.diameter))
        # the kernels accumulate the virial only with a law on (pressure_law = "none" leaves it 0)
        p = a["pressure"] if law != "none" else None
        row.update(p_median=None if p is None else float(np.median(p)),
                   p99=None if p is None else float(np.percentile(p, 99)), wall_s=round(wall, 2),
                   peak_rss_mb=round(peak_rss_mb(), 1), mean_substeps=round(sim.mean_substeps, 3))
        if last is not None and row["t"] > last["t"]:
            dt = row["t"] - last["t"]
            row["V_R"] = (row["R"] - last["R"]) / dt
            row["V_H"] = (row["h"] - last["h"]) / dt
            row["VH_over_VR"] = row["V_H"] / row["V_R"] if row["V_R"] > 0 else float("nan")
        rows.append(row)
        last = row
        if emit is not None:
            emit(row)
    summary = dict(case, summary=True, N_reached=int(sim.n), t=round(sim.t, 4), wall_s=round(wall, 2),
                   peak_rss_mb=round(peak_rss_mb(), 1), stopped=stopped,
                   first_extrusion_n=None if sim.first_extrusion is None else int(sim.first_extrusion["n"]))
    return {"rows": rows, "summary": summary}


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--law", nargs="+", default=["none"], choices=["none", "linear", "exponential", "hill"])
    ap.add_argument("--p-stall", type=float, nargs="+", default=[1000.0], help="rho d g (unused with --law none)")
    ap.add_argument("--hill-n", type=float, default=2.0)
    ap.add_argument("--friction-wall", type=float, nargs="+", default=[0.8])
    ap.add_argument("--gravity", type=float, nargs="+", default=[1.0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--checkpoints", type=int, nargs="+", default=list(CHECKPOINTS))
    ap.add_argument("--max-wall", type=float, default=590.0, help="wall seconds per case")
    ap.add_argument("--max-overlap", type=float, default=None, help="run.max_overlap (default: the preset's)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--smoke", action="store_true")
    args = ap.parse_args(argv)
    if args.smoke:
        args.law, args.p_stall, args.seeds, args.checkpoints, args.max_wall = ["none", "linear"], [300.0], [0], \
            [60, 150], 60.0
    warm_up()
    out = []

    def emit(row):
        print(json.dumps(row), flush=True)

    for law, mu, g, seed in itertools.product(args.law, args.friction_wall, args.gravity, args.seeds):
        for p_stall in (args.p_stall if law != "none" else [None]):
            res = grow(law, p_stall, mu, g, args.hill_n, seed, args.checkpoints, args.max_wall, args.threads,
                       args.max_overlap, emit)
            emit(res["summary"])
            out.extend(res["rows"])
            out.append(res["summary"])
    return out


if __name__ == "__main__":
    main()
