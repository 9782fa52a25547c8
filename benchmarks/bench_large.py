"""One large 2D colony, 2 -> N cells: wall time, peak memory, overlap and front speed at every doubling.

    python benchmarks/bench_large.py                                   # 2 -> 10^6 cells, the default model, CPU
    python benchmarks/bench_large.py --cells 1000000 --threads 2 --json large.json
    python benchmarks/bench_large.py --pressure-law hill --p-stall 2000 --hill-n 4 --limit 3600
    python benchmarks/bench_large.py --backend cuda --cells 1000000 --json large_gpu.json
    python benchmarks/bench_large.py --smoke                           # 2 -> 256 cells, seconds (run by the tests)

The colony is grown by the real driver (:class:`sessile.simulation.Simulation`, two seed
cells, automatic sub-steps, no output file, no progress bar) with ``load_config(preset=...)``
and the command line's overrides (``run.seed``, ``run.threads``, ``run.backend``,
``run.max_overlap``, ``growth.pressure_law``, ``growth.p_stall``, ``growth.hill_n``). It
advances one step of run.dt per ``Simulation.run(steps=1)`` call, so that the largest overlap
of every step is seen (``sim.stepper.last_overlap``, the largest overlap of the step's last
evaluation [d]).

A row is recorded each time N reaches a power of two (4, 8, ..., the first N at or above it)
and at the end:

- ``cells``, ``t`` (simulated time [sqrt(d/g)]), ``steps``;
- ``wall_s``: wall time of the steps alone (the sum of ``sim.wall_time``; the kernels are
  loaded, and on a first run compiled, when the Simulation is built, which ``setup_s``
  reports apart), and ``wall_s_with_python`` (also the benchmark's own sampling);
- ``max_overlap``: the largest overlap [d] seen since the start (the run stops at
  run.max_overlap);
- ``mean_substeps`` since the start and ``recent_substeps`` since the previous row;
- ``peak_rss_mb`` (``resource.getrusage(RUSAGE_SELF).ru_maxrss``, the whole process,
  compiler included) and ``state_mb``, the bytes of the state's own arrays (host or device,
  allocated capacity, :func:`state_bytes`);
- ``radius`` R = sqrt(sum_i A_i / pi) [d], A = (l - d) d + pi d^2 / 4 the rod's area, and
  ``front_speed`` v = dR/dt [d / sqrt(d/g)] and ``dlnR_dt`` [1 / sqrt(d/g)], the least-squares
  slopes of R and ln R over the last time unit (``fit_window``: the span of that fit, shorter
  early in the run); R is sampled every ``--sample-every`` steps outside the timed steps.
  A uniformly growing colony has d ln R/dt = alpha / 2; a front that moves at a constant speed
  has a d ln R/dt that falls as 1/R.

A blow-up (:class:`~sessile.errors.BlowUpError`) ends the run with a last row whose
``stopped`` is the error's first line; ``--limit`` seconds of step wall time end it with
``stopped = "wall-time limit ..."``. The table is printed, and with ``--json OUT`` the
rows and the run's settings are written as {"meta": ..., "rows": [...]}.
"""
from __future__ import annotations

import argparse
import json
import math
import platform
import resource
import sys
import time
import typing
from collections import deque
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_engine  # noqa: E402  (device_line: the GPU or the simulator that CUDA figures come from)
import bench_modes  # noqa: E402  (_merge: nested overrides)

from sessile import load_config  # noqa: E402
from sessile.config import ConfigError, GrowthConfig  # noqa: E402
from sessile.errors import BlowUpError, SessileError  # noqa: E402
from sessile.simulation import Simulation  # noqa: E402

#: the pressure laws the config accepts (growth.pressure_law)
PRESSURE_LAWS = typing.get_args(GrowthConfig.model_fields["pressure_law"].annotation)
#: columns of the printed table: (row key, header, format)
COLUMNS = [("cells", "N", "9d"), ("t", "t", "8.3f"), ("wall_s", "wall_s", "9.2f"),
           ("max_overlap", "overlap", "8.4f"), ("mean_substeps", "sub", "6.2f"),
           ("recent_substeps", "sub_now", "7.2f"), ("peak_rss_mb", "rss_MB", "8.1f"),
           ("state_mb", "state_MB", "8.2f"), ("radius", "R", "8.2f"), ("front_speed", "dR/dt", "7.3f"),
           ("dlnR_dt", "dlnR/dt", "7.4f")]


def rod_area(length: np.ndarray, diameter: float) -> np.ndarray:
    """Area of 2D spherocylinders of end-to-end length ``length`` (n,) [d] and diameter d:
    (l - d) d + pi d^2 / 4 [d^2], shape (n,)."""
    return (np.asarray(length, dtype=np.float64) - diameter) * diameter + 0.25 * math.pi * diameter ** 2


def colony_radius(length: np.ndarray, diameter: float) -> float:
    """R = sqrt(sum_i A_i / pi) [d]: the radius of a disc with the colony's cell area."""
    return math.sqrt(float(np.sum(rod_area(length, diameter))) / math.pi)


def front_speed(times, radii, window: float = 1.0) -> tuple[float | None, float | None, float]:
    """(dR/dt, d ln R/dt, span): least-squares slopes of R (d / sqrt(d/g)) and of ln R
    (1 / sqrt(d/g)) against t over the samples with t >= t_last - ``window`` [sqrt(d/g)], and
    the time span of those samples; (None, None, span) with fewer than two distinct times."""
    t = np.asarray(times, dtype=np.float64)
    r = np.asarray(radii, dtype=np.float64)
    keep = t >= t[-1] - window - 1e-12 if t.size else np.zeros(0, dtype=bool)
    t, r = t[keep], r[keep]
    span = float(t[-1] - t[0]) if t.size else 0.0
    if t.size < 2 or span <= 0.0:
        return None, None, span
    v = float(np.polyfit(t, r, 1)[0])
    k = float(np.polyfit(t, np.log(r), 1)[0])
    return v, k, span


def state_bytes(state) -> int:
    """Bytes of the arrays the engine state holds (numpy arrays on the CPU, device arrays on
    CUDA): the rods, lineage and neighbour-list arrays and the backend's scratch in
    ``state.extra``, each at its allocated capacity; an array is counted once however often
    it is referenced (a numpy view counts its base)."""
    seen: set[int] = set()
    total = 0

    def visit(obj, depth: int) -> None:
        nonlocal total
        if depth > 4 or obj is None or isinstance(obj, (str, bytes, int, float, bool)):
            return
        if hasattr(obj, "nbytes") and hasattr(obj, "shape"):
            base = obj
            while isinstance(base, np.ndarray) and isinstance(base.base, np.ndarray):
                base = base.base
            if id(base) not in seen:
                seen.add(id(base))
                total += int(base.nbytes)
            return
        if isinstance(obj, dict):
            for v in obj.values():
                visit(v, depth + 1)
        elif isinstance(obj, (tuple, list)):
            for v in obj:
                visit(v, depth + 1)
        elif hasattr(obj, "__dict__"):
            for v in vars(obj).values():
                visit(v, depth + 1)

    for part in ("rods", "lineage", "nlist", "extra"):
        visit(getattr(state, part, None), 0)
    return total


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far [MB] (ru_maxrss: KiB on Linux, bytes on macOS)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 1e6 if sys.platform == "darwin" else peak * 1024 / 1e6


def build_config(preset: str, seed: int, threads: int | None, backend: str, pressure_law: str | None,
                 p_stall: float | None, hill_n: float | None, max_overlap: float | None):
    """The preset's config with the benchmark's run and growth overrides."""
    run = {"seed": seed, "backend": backend}
    if threads and backend != "cuda":  # the CUDA backend refuses a thread setting
        run["threads"] = threads
    if max_overlap is not None:
        run["max_overlap"] = max_overlap
    growth = {k: v for k, v in (("pressure_law", pressure_law), ("p_stall", p_stall), ("hill_n", hill_n))
              if v is not None}
    return load_config(preset=preset, overrides=bench_modes._merge({"run": run}, {"growth": growth} if growth else {}))


def grow_large(config, cells: int, limit: float | None = None, sample_every: int = 10,
               window: float = 1.0, on_row=None) -> tuple[list[dict], dict]:
    """Grow ``config``'s seed colony to ``cells`` cells one step per ``run(steps=1)``; returns
    (rows, setup) with a row at every power of two of N and at the end (fields in the module
    docstring) and the set-up figures (``setup_s``: building the Simulation, kernel loading
    and compilation included). ``on_row(row)``, if given, is called with each row as it is
    recorded (a long run's progress)."""
    d = float(config.physics.diameter)
    t_setup = time.perf_counter()
    sim = Simulation(config)
    setup = {"setup_s": round(time.perf_counter() - t_setup, 3), "backend": sim.backend.name,
             "threads": bench_engine._threads(config.run.backend)}
    times: deque = deque()
    radii: deque = deque()

    def sample() -> None:
        times.append(sim.t)
        radii.append(colony_radius(sim.backend.snapshot(sim.state, ("length",))["length"], d))
        while times and times[0] < sim.t - window - 1e-12:  # only the last time unit is fitted
            times.popleft()
            radii.popleft()

    rows: list[dict] = []
    elapsed = 0.0
    overlap = float(sim.stepper.last_overlap)
    last_sub = last_steps = 0
    next_mark = 2 * max(1, sim.n)
    mark_steps = sample_every

    def record(stopped: str | None = None) -> None:
        nonlocal last_sub, last_steps
        if not times or times[-1] != sim.t:
            sample()
        v, k, span = front_speed(times, radii, window)
        st = sim.stepper
        recent = (st.substeps_taken - last_sub) / max(st.steps_taken - last_steps, 1)
        last_sub, last_steps = st.substeps_taken, st.steps_taken
        row = {"cells": sim.n, "t": round(sim.t, 4), "steps": sim.step, "wall_s": round(elapsed, 3),
               "wall_s_with_python": round(time.perf_counter() - t0, 3), "max_overlap": round(overlap, 5),
               "mean_substeps": round(sim.mean_substeps, 3), "recent_substeps": round(recent, 3),
               "peak_rss_mb": round(peak_rss_mb(), 1), "state_mb": round(state_bytes(sim.state) / 1e6, 3),
               "radius": round(radii[-1], 4), "front_speed": None if v is None else round(v, 5),
               "dlnR_dt": None if k is None else round(k, 5), "fit_window": round(span, 4)}
        if stopped:
            row["stopped"] = stopped
        rows.append(row)
        if on_row is not None:
            on_row(row)

    sample()
    t0 = time.perf_counter()
    stopped = None
    try:
        while sim.n < cells:
            try:
                sim.run(steps=1, progress=False)
            finally:  # run() records the time of a step that blew up too (in its finally)
                elapsed += sim.wall_time
            overlap = max(overlap, float(sim.stepper.last_overlap))
            if sim.step % mark_steps == 0:
                sample()
            if sim.n >= next_mark and sim.n < cells:
                record()
                while next_mark <= sim.n:
                    next_mark *= 2
            if limit is not None and elapsed > limit and sim.n < cells:
                stopped = f"wall-time limit {limit:g} s"
                break
    except BlowUpError as exc:
        stopped = str(exc).splitlines()[0]
        overlap = max(overlap, float(sim.stepper.last_overlap))
    record(stopped)
    return rows, setup


def table(rows: list[dict]) -> str:
    """The rows as a fixed-width table, a blow-up or a limit named under its row."""
    head = "# " + " ".join(f"{h:>{fmt[:-1].split('.')[0]}s}" for _, h, fmt in COLUMNS)
    lines = [head]
    for r in rows:
        cells = []
        for key, _, fmt in COLUMNS:
            width = fmt[:-1].split(".")[0]
            cells.append(f"{r[key]:{fmt}}" if r.get(key) is not None else f"{'-':>{width}s}")
        lines.append("  " + " ".join(cells))
        if r.get("stopped"):
            lines.append(f"  (stopped: {r['stopped']})")
    return "\n".join(lines)


def _progress(row: dict) -> None:
    print(f"# N = {row['cells']}, t = {row['t']:.3f}, steps {row['wall_s']:.1f} s, largest overlap "
          f"{row['max_overlap']:.3f} d, peak RSS {row['peak_rss_mb']:.0f} MB", file=sys.stderr, flush=True)


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cells", type=int, default=1_000_000, help="target N (default 10^6)")
    ap.add_argument("--threads", type=int, default=None, help="run.threads (CPU; default: the engine's setting)")
    ap.add_argument("--seed", type=int, default=0, help="run.seed")
    ap.add_argument("--preset", default="default", help="config preset (default: the fitted default model)")
    ap.add_argument("--backend", default="cpu", choices=["cpu", "cuda"])
    ap.add_argument("--pressure-law", default=None, choices=PRESSURE_LAWS,
                    help="growth.pressure_law (default: the preset's)")
    ap.add_argument("--p-stall", type=float, default=None, help="growth.p_stall [rho d^2 g]")
    ap.add_argument("--hill-n", type=float, default=None, help="growth.hill_n (the 'hill' and 'power' laws)")
    ap.add_argument("--max-overlap", type=float, default=None, help="run.max_overlap [d] (default: the preset's)")
    ap.add_argument("--limit", type=float, default=None, help="stop after this many seconds of step wall time")
    ap.add_argument("--sample-every", type=int, default=10, help="steps between samples of R (default 10)")
    ap.add_argument("--json", default=None, metavar="OUT", help="write the settings and rows to this file")
    ap.add_argument("--smoke", action="store_true", help="2 -> 256 cells (seconds)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.cells = 256
    if args.cells < 3:
        ap.error(f"--cells must be at least 3 (the seed has 2), got {args.cells}")
    if args.sample_every < 1:
        ap.error(f"--sample-every must be at least 1, got {args.sample_every}")
    try:
        config = build_config(args.preset, args.seed, args.threads, args.backend, args.pressure_law, args.p_stall,
                              args.hill_n, args.max_overlap)
    except (ConfigError, SessileError) as exc:  # a bad setting: its one line, no traceback
        print(f"bench_large.py: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    g = config.growth
    law = "none" if g.pressure_law == "none" else f"{g.pressure_law} (p_stall {g.p_stall:g}, n {g.hill_n:g})"
    print(f"# {platform.processor() or platform.machine()}, {numba.config.NUMBA_NUM_THREADS} hardware threads, "
          f"numba {numba.__version__}, backend {args.backend}{bench_engine.device_line(args.backend)}; "
          f"preset {args.preset}, pressure law {law}, 2 -> {args.cells} cells, seed {args.seed}", flush=True)
    try:
        rows, setup = grow_large(config, args.cells, args.limit, args.sample_every, on_row=_progress)
    except SessileError as exc:  # refused when the run is set up (threads, backend, seed): one line
        print(f"bench_large.py: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    print(f"# set-up (kernel loading, compilation on a first run) {setup['setup_s']:.2f} s, "
          f"threads {setup['threads']}", flush=True)
    print(table(rows), flush=True)
    if args.json:
        meta = {"preset": args.preset, "backend": args.backend, "target": args.cells, "seed": args.seed,
                "device": bench_engine.device_line(args.backend).lstrip("; ") or platform.machine(),
                "numba": numba.__version__, "growth": g.model_dump(), "dt": config.run.dt,
                "max_overlap_limit": config.run.max_overlap, **setup}
        Path(args.json).write_text(json.dumps({"meta": meta, "rows": rows}, indent=1) + "\n")
    return rows


if __name__ == "__main__":
    main()
