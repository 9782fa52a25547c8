"""Benchmark: trajectory write/read/resume and the exporters, on dense synthetic colonies.

    python benchmarks/bench_trajectory.py            # N = 1e3, 1e4, 1e5 cells, 20 frames each
    python benchmarks/bench_trajectory.py --smoke    # tiny size, for the test suite

Each frame carries every Colony array plus the simulator's extras (force (N, 2), torque
(N, 1)) and a small state dict, like ``Simulation``'s writer. Timed: ``append_frame``
(write + two flushes + commit), ``Trajectory.frame`` (read one frame), a resume (which
rewrites the committed part of the file), and exporting the last frame to csv/extxyz/vtp.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from sessile.colony import Colony
from sessile.io.export import export_trajectory
from sessile.io.trajectory import Trajectory, TrajectoryWriter


def _colony(n: int, k: int) -> Colony:
    rng = np.random.default_rng(k)
    side = np.sqrt(n) * 2.0
    return Colony(x=rng.uniform(0, side, (n, 2)), u=rng.normal(size=(n, 2)), length=rng.uniform(2, 4, n),
                  id=np.arange(n), parent=np.arange(n) - 1, l_split=rng.uniform(3.5, 4.5, n),
                  v=rng.normal(size=(n, 2)), omega=rng.normal(size=(n, 1)), birth_time=rng.uniform(0, 1, n),
                  t=0.25 * k, step=250 * k)


def run(n: int, n_frames: int, folder: Path) -> dict:
    path = folder / f"bench_{n}.h5"
    colonies = [_colony(n, k) for k in range(min(n_frames, 3))]
    extra = {"force": np.ones((n, 2)), "torque": np.ones((n, 1))}
    state = {"rng": {"state": 2**120, "inc": 7}, "next_id": n}
    t0 = time.perf_counter()
    with TrajectoryWriter(path, config_json="{}", dim=2) as w:
        for k in range(n_frames):
            w.add_lineage(np.arange(10), np.full(10, -1), np.zeros(10))
            w.append_frame(colonies[k % len(colonies)], extra=extra, state=state)
    write = (time.perf_counter() - t0) / n_frames
    size_mb = path.stat().st_size / 1e6
    with Trajectory(path) as traj:
        t0 = time.perf_counter()
        for k in range(n_frames):
            traj.frame(k)
        read = (time.perf_counter() - t0) / n_frames
    t0 = time.perf_counter()
    TrajectoryWriter(path, config_json="{}", dim=2, resume=True).close()
    resume = time.perf_counter() - t0
    exports = {}
    for fmt in ("csv", "extxyz", "vtp"):
        t0 = time.perf_counter()
        export_trajectory(path, fmt, folder / f"last_{n}.{fmt}", frame=-1)
        exports[fmt] = time.perf_counter() - t0
    print(f"N = {n:>7}  frames = {n_frames}  file = {size_mb:8.1f} MB  append_frame = {1e3 * write:8.2f} ms  "
          f"frame() = {1e3 * read:7.2f} ms  resume = {resume:6.2f} s  "
          + "  ".join(f"{fmt} = {s:6.2f} s" for fmt, s in exports.items()))
    return {"n": n, "append_frame_s": write, "read_frame_s": read, "resume_s": resume, "size_mb": size_mb,
            **{f"export_{fmt}_s": s for fmt, s in exports.items()}}


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="tiny size for the test suite")
    parser.add_argument("--frames", type=int, default=20)
    args = parser.parse_args(argv)
    sizes, n_frames = ([100], 3) if args.smoke else ([1_000, 10_000, 100_000], args.frames)
    with tempfile.TemporaryDirectory() as folder:
        return [run(n, n_frames, Path(folder)) for n in sizes]


if __name__ == "__main__":
    main()
