"""``sessile info run.h5 [--json]``: what a trajectory holds (frames, cells, times, config)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import typer

from ..io.trajectory import Trajectory

__all__ = ["trajectory_info", "format_info", "register"]


def trajectory_info(path) -> dict:
    """A JSON-able summary of a trajectory: file attributes, ``frames`` ({index, step, t, n}
    per complete frame), extra arrays, lineage size and the resolved config."""
    with Trajectory(path) as traj:
        lineage = traj.lineage()
        return {
            "file": str(path), "format": traj.attrs["format"], "format_version": int(traj.attrs["format_version"]),
            "version": traj.version, "dim": traj.dim, "created": traj.attrs.get("created"),
            "source": traj.attrs.get("source"), "n_frames": len(traj), "frames": traj.frames_info(),
            "extra": traj.extra_names, "lineage_cells": int(len(lineage)),
            "divisions": int(lineage["division_time"].notna().sum()), "config": traj.config,
        }


def format_info(info: dict) -> str:
    """The human-readable text of ``sessile info``."""
    frames = info["frames"]
    lines = [f"{info['file']}: sessile trajectory (format {info['format_version']}), "
             f"written by sessile {info['version']}, {info['dim']}D, created {info['created']}"]
    if info.get("source"):
        lines.append(f"source: {info['source']}")
    if frames:
        ns = [f["n"] for f in frames]
        lines.append(f"frames: {len(frames)}  t = {frames[0]['t']:g} .. {frames[-1]['t']:g}  "
                     f"steps {frames[0]['step']} .. {frames[-1]['step']}  cells {min(ns)} .. {max(ns)}")
        rate = (info.get("config") or {}).get("growth", {}).get("rate")
        if rate:  # generation g = t alpha / ln 2 (MODEL-NOTES: always next to N)
            lines.append(f"{'index':>7} {'step':>10} {'t':>12} {'g':>8} {'n':>8}")
            lines += [f"{f['index']:>7} {f['step']:>10} {f['t']:>12.6g} {f['t'] * rate / math.log(2):>8.3f} "
                      f"{f['n']:>8}" for f in frames]
        else:
            lines.append(f"{'index':>7} {'step':>10} {'t':>12} {'n':>8}")
            lines += [f"{f['index']:>7} {f['step']:>10} {f['t']:>12.6g} {f['n']:>8}" for f in frames]
    else:
        lines.append("frames: 0")
    lines.append(f"extra arrays: {', '.join(info['extra']) or 'none'}")
    lines.append(f"lineage: {info['lineage_cells']} cells, {info['divisions']} divisions")
    lines.append("config:")
    lines.append(json.dumps(info["config"], indent=2))
    return "\n".join(lines)


def register(app: typer.Typer) -> None:
    @app.command("info")
    def info(
        path: Path = typer.Argument(..., help="sessile trajectory (.h5)"),
        as_json: bool = typer.Option(False, "--json", help="print one JSON object"),
    ) -> None:
        """Show the frames, cell counts, times and config of a trajectory."""
        summary = trajectory_info(path)
        typer.echo(json.dumps(summary) if as_json else format_info(summary))
