"""``sessile simulate``: grow a colony and write its trajectory."""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Optional

import typer

from ..checks import load_config_checked
from ..errors import InputError

log = logging.getLogger(__name__)


def _int_option(name: str, value: str) -> int:
    try:
        return int(value)
    except ValueError:
        raise InputError(f"{name}: expected an integer or 'auto', got {value!r}") from None


def _given(ctx: typer.Context, name: str) -> bool:
    """Whether the option ``name`` was given on the command line (not left at its default).
    By the source's name: typer may vendor its own click, whose ParameterSource is another enum."""
    source = ctx.get_parameter_source(name)
    return source is not None and source.name == "COMMANDLINE"


def _extrusion_text(first) -> str:
    """The 3D report: the cell number at the first extrusion (a cell's axis wholly above z = 1 d)."""
    if first is None:
        return "; no cell out of the first layer yet"
    return f"; first extrusion at N = {first['n']} (t = {first['t']:.4g}, step {first['step']})"


def register(app: typer.Typer) -> None:
    @app.command("simulate")
    def simulate(
        ctx: typer.Context,
        config: Optional[Path] = typer.Argument(None, help="TOML configuration; the preset's values if left out"),
        preset: Optional[str] = typer.Option(
            None, "--preset", help="parameter preset under the config file: 'default' (fitted to the K-12 "
                                   "colony's domains), 'k12-lengths' (fitted to its lengths) or 'thesis' (literal "
                                   "§2.3); default: the file's preset, else 'default'"),
        out: Path = typer.Option(Path("run.h5"), "--out", "-o", help="trajectory file to write"),
        until_cells: Optional[int] = typer.Option(None, "--until-cells", help="stop at this many cells"),
        until_time: Optional[float] = typer.Option(None, "--until-time", help="stop at this simulated time"),
        steps: Optional[int] = typer.Option(None, "--steps", help="stop after this many steps"),
        seed: Optional[int] = typer.Option(None, "--seed", help="random seed (run.seed)"),
        frame_interval: Optional[float] = typer.Option(None, "--frame-interval",
                                                       help="simulated time between frames"),
        threads: Optional[int] = typer.Option(None, "--threads", help="numba threads"),
        backend: Optional[str] = typer.Option(None, "--backend", help="compute backend: cpu, cuda or auto (run.backend)"),
        substeps: Optional[str] = typer.Option(None, "--substeps",
                                               help="sub-steps per step: an integer, or 'auto' (run.substeps)"),
        resume: Optional[Path] = typer.Option(None, "--resume", help="continue this trajectory from its last frame"),
        analyze: Optional[Path] = typer.Option(None, "--analyze",
                                               help="also analyse the last frame's microdomains into this folder"),
        quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar"),
        overwrite: bool = typer.Option(False, "--overwrite",
                                       help="replace an existing --out file (and an earlier analysis in "
                                            "--analyze); the old file stays until the run has written a frame"),
    ) -> None:
        """Grow a colony with the Volfson model and write an HDF5 trajectory (walls and the
        overdamped mode: [walls] and physics.dynamics in the config; 3D on a substrate:
        run.dimensions = 3 with [walls] kind = "substrate")."""
        from ..reporting.report import check_analysis_folder
        from ..io.safe import WriterLock, check_output
        from ..simulation import Simulation, check_mappings, check_threads, stored_config
        from ..writers import TrajectoryOutput

        if resume is not None:
            if (config is not None or seed is not None or frame_interval is not None or substeps is not None
                    or preset is not None):
                raise InputError("--resume continues with the run's stored config; "
                                 "do not pass a config file, --preset, --seed, --frame-interval or --substeps")
            if _given(ctx, "out") and Path(out).resolve() != Path(resume).resolve():
                raise InputError(f"--out {out}: --resume {resume} extends that file in place and writes no other; "
                                 "leave out --out (or copy the file first and resume the copy)")
            if analyze is not None:
                check_analysis_folder(analyze, overwrite=overwrite, inputs=[resume], what="--analyze")
            with WriterLock(resume):  # a file being written: say so before reading it
                pass
            stored = stored_config(resume)
            if threads is not None:
                check_threads(threads, "--threads")
            else:
                check_threads(stored.run.threads, f"{resume}: run.threads (stored; give --threads to change it)")
            sim = Simulation.from_trajectory(resume, threads=threads, backend=backend)
            path = resume
            run = sim.config.run
            sim.attach(TrajectoryOutput(path, interval=run.frame_interval, resume=True))
        else:
            overrides: dict = {"run": {}}
            if seed is not None:
                overrides["run"]["seed"] = seed
            if frame_interval is not None:
                overrides["run"]["frame_interval"] = frame_interval
            if threads is not None:
                overrides["run"]["threads"] = threads
            if backend is not None:
                overrides["run"]["backend"] = backend
            if substeps is not None:
                overrides["run"]["substeps"] = substeps if substeps == "auto" else _int_option("--substeps", substeps)
            if until_cells is not None or until_time is not None or steps is not None:
                overrides["run"].update(until_cells=until_cells, until_time=until_time, max_steps=steps)
            cfg = load_config_checked(config, overrides, preset=preset)
            check_threads(cfg.run.threads, "--threads" if threads is not None else "run.threads")
            seed_file = cfg.seed.file if cfg.seed.kind == "file" else None
            check_output(out, overwrite=overwrite, inputs=[config, seed_file])
            if analyze is not None:
                check_analysis_folder(analyze, overwrite=overwrite, inputs=[out], what="--analyze")
            check_mappings(cfg)
            if seed_file is not None and Path(seed_file).is_file():
                from ..checks import check_start_spread
                from ..io.trajectory import read_colony

                check_start_spread(read_colony(seed_file), cfg, f"seed.file {seed_file}")
            sim = Simulation(cfg)
            path = out
            run = cfg.run
            sim.attach(TrajectoryOutput(path, interval=run.frame_interval, overwrite=overwrite))
        target = dict(until_cells=until_cells, until_time=until_time, steps=steps)
        if all(v is None for v in target.values()):
            target = dict(until_cells=run.until_cells, until_time=run.until_time, steps=run.max_steps)
        if all(v is None for v in target.values()):
            raise InputError("no stopping condition: give --until-cells, --until-time or --steps "
                             "(or run.until_cells / run.until_time / run.max_steps in the config)")
        sim.run(**target, progress=False if quiet else None)
        typer.echo(f"{path}: N = {sim.n} cells at t = {sim.t:.4g} (step {sim.step}, "
                   f"{sim.mean_substeps:.2f} sub-steps per step); "
                   f"{sim.particle_steps / max(sim.wall_time, 1e-9):.3g} particle-steps/s"
                   + (f"; {sim.exited} cells left the channel" if sim.exited else "")
                   + (_extrusion_text(sim.first_extrusion) if sim.dim == 3 else ""))
        if sim.interrupted:
            from ..interrupts import interrupt_reported

            # the one line about the Ctrl-C (the run logs its own note below WARNING)
            typer.echo(f"sessile: interrupted at step {sim.step} (t = {sim.t:.4g}); the file is intact. "
                       f"Continue with: sessile simulate --resume {path}", err=True)
            interrupt_reported()
            raise typer.Exit(130)
        if analyze is not None:
            from .analyze import analyze_file

            analyze_file(path, analyze, frame=-1, config=sim.config.analysis, quiet=quiet, overwrite=overwrite)
