"""``sessile info run.h5 [--json]``: what a trajectory holds (frames, cells, times, config)."""
from __future__ import annotations

import json
from pathlib import Path

import typer

from ..analysis.growth import generation, growth_rate
from ..errors import InputError, SessileError
from ..io.trajectory import Trajectory

__all__ = ["trajectory_info", "format_info", "check_trajectory", "format_check", "register"]


def trajectory_info(path) -> dict:
    """A JSON-able summary of a trajectory: file attributes, ``frames`` ({index, step, t, n}
    per complete frame), extra arrays, lineage size and the resolved config; for a 3D run also
    ``first_extrusion``: {step, t, n} when a cell first left the first layer (its axis wholly
    above z = 1 d; checked every 10 steps by the run), or None if none has yet."""
    with Trajectory(path) as traj:
        lineage = traj.lineage()
        extra = {}
        if traj.dim == 3 and len(traj):
            extra["first_extrusion"] = traj.state(-1).get("first_extrusion")
        return {**extra,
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
        # generation g = t alpha / ln 2 next to N (MODEL-NOTES), as analyze and render give it
        rate = None if info.get("source") else growth_rate(info.get("config") or {})
        if rate:
            lines.append(f"{'index':>7} {'step':>10} {'t':>12} {'g':>8} {'n':>8}")
            lines += [f"{f['index']:>7} {f['step']:>10} {f['t']:>12.6g} {generation(f['t'], rate):>8.3f} "
                      f"{f['n']:>8}" for f in frames]
        else:
            lines.append(f"{'index':>7} {'step':>10} {'t':>12} {'n':>8}")
            lines += [f"{f['index']:>7} {f['step']:>10} {f['t']:>12.6g} {f['n']:>8}" for f in frames]
    else:
        lines.append("frames: 0")
    lines.append(f"extra arrays: {', '.join(info['extra']) or 'none'}")
    lines.append(f"lineage: {info['lineage_cells']} cells, {info['divisions']} divisions")
    if "first_extrusion" in info:
        fe = info["first_extrusion"]
        lines.append("first extrusion (a cell's axis wholly above z = 1 d): "
                     + (f"N = {fe['n']} at t = {fe['t']:.4g} (step {fe['step']})" if fe else "none yet"))
    lines.append("config:")
    lines.append(json.dumps(info["config"], indent=2))
    return "\n".join(lines)


def _problem(exc, path) -> str:
    """The part of a reader error after ``FILE: `` (and "not a valid sessile trajectory")."""
    text = " ".join(str(exc).split())
    for prefix in (f"{path}: not a valid sessile trajectory (", f"{path}: "):
        if text.startswith(prefix):
            text = text[len(prefix):]
            if prefix.endswith("(") and text.endswith(")"):
                text = text[:-1]
            break
    return text if len(text) <= 300 else text[:297] + "..."


def _try(what, path):
    try:
        what()
        return None
    except SessileError as exc:
        return _problem(exc, path)


def check_trajectory(path) -> dict:
    """Read every committed frame of a trajectory (cells, extra arrays, state) and its lineage.

    Returns a JSON-able dict: ``frames`` (``{index, step, t, n, ok, problem}`` per frame),
    ``lineage`` (``{ok, problem}``), ``recoverable`` (indices of the intact frames), ``ok``
    (everything intact) and ``resumable`` (the last frame has all a resume needs). A file
    whose header, attributes or frame index is damaged raises :class:`InputError`
    ("FILE: not a valid sessile trajectory (...)"), as every command does.
    """
    with Trajectory(path) as traj:
        f = traj._file
        rows = {"cells": f["cells/id"].shape[0], "lineage": f["lineage/id"].shape[0],
                "divisions": f["divisions/id"].shape[0], "state": f["state/json"].shape[0]}
        frames = []
        for info in traj.frames_info():
            k = info["index"]
            idx = {name: int(v[k]) for name, v in traj._index.items()}
            problem = None
            bounds = (("cells", idx["cell_offset"] + idx["n"]), ("lineage", idx["lineage_rows"]),
                      ("divisions", idx["division_rows"]), ("state", idx["state_offset"] + idx["state_size"]))
            for group, end in bounds:
                if end > rows[group]:
                    problem = f"frame {k} points past the {group} data (row {end} of {rows[group]})"
                    break
            if problem is None:
                problem = _try(lambda: traj.frame(k), path)
            for name in traj.extra_names:
                problem = problem or _try(lambda: traj.extra(k, name), path)
            problem = problem or _try(lambda: traj.state(k), path)
            frames.append({**info, "ok": problem is None, "problem": problem})
        lineage_problem = _try(traj.lineage, path) if len(traj) else None
        last_ok = bool(frames) and frames[-1]["ok"]
        resumable = last_ok and {"force", "torque", "q" if traj.dim == 3 else "theta"} <= set(traj.extra_names)
    recoverable = [fr["index"] for fr in frames if fr["ok"]]
    return {"file": str(path), "n_frames": len(frames), "frames": frames,
            "lineage": {"ok": lineage_problem is None, "problem": lineage_problem},
            "recoverable": recoverable, "ok": len(recoverable) == len(frames) and lineage_problem is None,
            "resumable": bool(resumable)}


def _ranges(indices) -> str:
    from ..io.tables import format_frames

    return format_frames(indices) if indices else "none"


def format_check(report: dict) -> str:
    """The human-readable text of ``sessile info --check``."""
    name, frames = report["file"], report["frames"]
    lines = [f"{name}: frame {fr['index']}: {fr['problem']}" for fr in frames if not fr["ok"]]
    if not report["lineage"]["ok"]:
        lines.append(f"{name}: lineage: {report['lineage']['problem']}")
    damaged = [fr["index"] for fr in frames if not fr["ok"]]
    lines.append(f"{name}: {len(frames)} frame(s) checked; intact (recoverable): {_ranges(report['recoverable'])}; "
                 f"damaged: {_ranges(damaged)}; lineage {'intact' if report['lineage']['ok'] else 'damaged'}")
    if report["resumable"]:
        lines.append(f"{name}: the last frame holds what a resume needs (sessile simulate --resume)")
    return "\n".join(lines)


def _check_error(report: dict) -> InputError:
    damaged = [fr["index"] for fr in report["frames"] if not fr["ok"]]
    what = [f"{len(damaged)} of {report['n_frames']} frame(s) damaged: {_ranges(damaged)}"] if damaged else []
    if not report["lineage"]["ok"]:
        what.append("the lineage is damaged")
    return InputError(f"{report['file']}: not a valid sessile trajectory ({'; '.join(what)}); "
                      f"frames that can be recovered: {_ranges(report['recoverable'])} "
                      f"(e.g. sessile export --frame K)")


def register(app: typer.Typer) -> None:
    @app.command("info")
    def info(
        path: Path = typer.Argument(..., help="sessile trajectory (.h5)"),
        as_json: bool = typer.Option(False, "--json", help="print one JSON object"),
        check: bool = typer.Option(False, "--check",
                                   help="read every frame and say which are intact (recoverable); "
                                        "exit status 2 if any part is damaged"),
    ) -> None:
        """Show the frames, cell counts, times and config of a trajectory."""
        if check:
            report = check_trajectory(path)
            typer.echo(json.dumps(report) if as_json else format_check(report))
            if not report["ok"]:
                raise _check_error(report)
            return
        summary = trajectory_info(path)
        typer.echo(json.dumps(summary) if as_json else format_info(summary))
