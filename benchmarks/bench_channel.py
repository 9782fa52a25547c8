"""Benchmark: Volfson's alignment of a colony growing in an open channel (docs/model.md, "Walls and channels").

    python benchmarks/bench_channel.py                 # widths 4, 8, 16, 32 d, L = 60 d, t <= 8, 3 seeds
    python benchmarks/bench_channel.py --smoke         # tiny, for a quick check
    python benchmarks/bench_channel.py --dimensions 3 --top 2   # 3D: on the substrate, under a top at z = 2 d

A colony (default, fitted model; ``--preset thesis`` for §2.3) grows from two seed cells in a
channel of width w along x, open at both ends x = +-L/2 (cells whose centre leaves are
removed). For each width it reports, in time, the nematic order S_axis = <cos 2 phi> relative
to the channel axis (:func:`sessile.analysis.channel.channel_alignment_in_time`) and the fill
of the channel, and, in the late (filled, steady) state, the profiles of S_axis along and
across the channel (:func:`sessile.analysis.channel.channel_profiles`), averaged over the
last frames and the seeds. It prints the tables that docs/model.md quotes.

``--dimensions 3``: the same channel in 3D, on the substrate z = 0 under gravity (side walls
y = -+w/2, the seeds laid flat), optionally under a top plane z = h (``--top``); the order is
measured on the axes projected onto the substrate (docs of :mod:`sessile.analysis.channel`),
and the late state also reports the mean tilt out of the plane and the fraction of cells out
of the first layer.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import pandas as pd

from sessile import load_config
from sessile.analysis.channel import channel_alignment_in_time, channel_profiles, orientation_order
from sessile.simulation import Simulation
from sessile.writers import WriterBase


class _Frames(WriterBase):
    """A writer that keeps the colony of every frame in memory (no file)."""

    def __init__(self, interval):
        super().__init__(interval)
        self.colonies = []

    def write(self, sim):
        self.colonies.append(sim.colony())


def run_channel(width, length, until, seed, preset, interval=0.25, threads=None, dimensions=2, top=None,
                friction_wall=None):
    walls = {"kind": "channel", "width": width, "length": length}
    if top is not None:
        walls["top"] = top
    overrides = {"walls": walls,
                 "run": {"seed": seed, "threads": threads, "until_cells": None, "dimensions": dimensions}}
    if friction_wall is not None:
        overrides["physics"] = {"friction_wall": friction_wall}
    cfg = load_config(preset=preset, overrides=overrides)
    sim = Simulation(cfg)
    frames = _Frames(interval)
    sim.attach(frames)
    t0 = time.perf_counter()
    sim.run(until_time=until, progress=False)
    return frames.colonies, time.perf_counter() - t0, sim


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--widths", type=float, nargs="+", default=[4.0, 8.0, 16.0, 32.0])
    ap.add_argument("--length", type=float, default=60.0)
    ap.add_argument("--until", type=float, default=8.0)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--preset", default="default")
    ap.add_argument("--late", type=float, default=2.0, help="average the profiles over the last LATE time units")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--dimensions", type=int, choices=(2, 3), default=2)
    ap.add_argument("--top", type=float, default=None, help="3D: a top plane at z = TOP [d] (default: none)")
    ap.add_argument("--friction-wall", type=float, default=None,
                    help="mu_cw of every wall (substrate and top included in 3D); default the preset's")
    ap.add_argument("--smoke", action="store_true")
    args = ap.parse_args(argv)
    if args.smoke:
        args.widths, args.length, args.until, args.seeds, args.late = [4.0, 8.0], 20.0, 2.5, 1, 0.5
    series, profiles, summary = [], [], []
    for width in args.widths:
        for seed in range(args.seeds):
            colonies, wall, sim = run_channel(width, args.length, args.until, seed, args.preset,
                                              threads=args.threads, dimensions=args.dimensions, top=args.top,
                                              friction_wall=args.friction_wall)
            table = channel_alignment_in_time(colonies, width, args.length, core=width / 2)
            table["width"], table["seed"] = width, seed
            series.append(table)
            late = [c for c in colonies if c.t >= args.until - args.late]
            for c in late:
                p = channel_profiles(c, width, args.length, bins_along=6, bins_across=4)
                p["width"], p["seed"], p["t"] = width, seed, c.t
                profiles.append(p)
            pooled = orientation_order(np.concatenate([c.u for c in late]))
            row = {"width": width, "seed": seed, "N_final": sim.n, "exited": sim.exited,
                   "S_axis_late": pooled["S_axis"], "angle_late": pooled["angle_deg"], "wall_s": wall}
            extra = ""
            if args.dimensions == 3:
                from sessile.analysis.measures.layers import out_of_first_layer

                row["tilt_late"] = pooled["tilt_deg"]
                row["out_of_layer_late"] = float(np.mean(np.concatenate(
                    [out_of_first_layer(c.x, c.u, c.length, c.diameter) for c in late])))
                extra = f", tilt {row['tilt_late']:.1f} deg, {100 * row['out_of_layer_late']:.0f} % out of layer 1"
            summary.append(row)
            print(f"w = {width:5.1f}  seed {seed}: N = {sim.n:4d}, t = {sim.t:.2f}, exited {sim.exited}, "
                  f"late S_axis = {pooled['S_axis']:.3f}, <|phi|> = {pooled['angle_deg']:.1f} deg{extra}, {wall:.1f} s",
                  flush=True)
    series = pd.concat(series, ignore_index=True)
    profiles = pd.concat(profiles, ignore_index=True)
    summary = pd.DataFrame(summary)
    pd.set_option("display.width", 200)
    print("\n## Late-state alignment by width (mean +- std over seeds)")
    columns = dict(N=("N_final", "mean"), S_axis=("S_axis_late", "mean"), S_axis_sd=("S_axis_late", "std"),
                   angle=("angle_late", "mean"))
    if args.dimensions == 3:
        columns.update(tilt=("tilt_late", "mean"), out_of_layer=("out_of_layer_late", "mean"))
    agg = summary.groupby("width").agg(**columns)
    print(agg.round(3).to_string())
    print("\n## S_axis in time while the channel fills (mean over seeds; fill = packing of the occupied part)")
    series["t_bin"] = (series["t"] * 2).round() / 2
    pivot = series.groupby(["width", "t_bin"]).agg(n=("n", "mean"), S_axis=("S_axis", "mean"),
                                                   S=("S", "mean"), extent=("extent", "mean"),
                                                   fill_channel=("fill_channel", "mean"))
    print(pivot.round(3).to_string())
    print("\n## Late-state profiles of S_axis (mean over frames and seeds)")
    prof = profiles.groupby(["width", "profile", "centre"]).agg(n=("n", "mean"), S_axis=("S_axis", "mean"))
    print(prof.round(3).to_string())
    return summary, series, profiles


if __name__ == "__main__":
    main()
