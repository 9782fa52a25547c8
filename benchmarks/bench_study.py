"""Benchmark: the chapter-5 study from an empty folder, with its time by stage.

    python benchmarks/bench_study.py                 # the default study (target < 10 min on 2 cores)
    python benchmarks/bench_study.py --quick         # the --quick preset (target < 3 min)
    python benchmarks/bench_study.py --smoke         # a tiny study, for the test suite
    python benchmarks/bench_study.py --workers 2 --scheduler local   # on a dask LocalCluster

Prints the wall time of the tasks and of each product (aggregate, claims, figures,
report), the worker seconds summed by stage (simulation, detection, measures), and the
time of a second, fully cached run of the same study.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

SMOKE = """
[model.physics]
drag = 2.0
[ensemble]
colonies = 2
until_generation = 6.0
[frames]
generations = [6.0]
nmi_generation = 6.0
snapshots = [6.0]
series_from = 5.5
[sweep]
mappings = ["heaviside", "linear"]
ct = [0.5, 0.96]
repeats = 2
resamples = 0
[series]
mappings = ["linear"]
ct = [0.96]
repeats = 1
[[real]]
file = "bundled:k12"
frame = 88
"""


def main(argv=None) -> dict:
    from sessile.study import Study
    from sessile.study.spec import load_study

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--smoke", action="store_true")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--out", default=None, help="study folder (default: a new temporary folder)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out or Path(tmp) / "study")
        if args.smoke:
            path = Path(tmp) / "smoke.toml"
            path.write_text(SMOKE)
            spec = load_study(path)
        else:
            spec = load_study(None, quick=args.quick)
        t0 = time.perf_counter()
        run = Study(spec).run(out, workers=args.workers, scheduler=args.scheduler, progress=False,
                              pdf=not args.smoke)
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        again = Study(spec).run(out, workers=args.workers, scheduler=args.scheduler, progress=False,
                                pdf=not args.smoke)
        second = time.perf_counter() - t0
    t = run.timings
    name = "smoke" if args.smoke else "quick" if args.quick else "default"
    print(f"study {name}: {len(run.computed)} tasks, {spec.ensemble.colonies} colonies to g = "
          f"{spec.until_generation:g}; failed: {len(run.failed)}")
    print(f"  wall total          {first:8.1f} s")
    print(f"    tasks (wall)      {t.get('tasks_wall', 0):8.1f} s")
    for k in ("aggregate", "claims", "figures", "report"):
        print(f"    {k:17s} {t.get(k, 0):8.1f} s")
    print("  worker seconds by stage:")
    for k in ("simulation_worker_s", "detection_worker_s", "measures_worker_s"):
        print(f"    {k.removesuffix('_worker_s'):17s} {t.get(k, 0):8.1f} s")
    print(f"  second run (all cached): {second:.2f} s, {len(again.computed)} tasks computed")
    return {"first": first, "second": second, "timings": t, "computed_again": len(again.computed)}


if __name__ == "__main__":
    main()
