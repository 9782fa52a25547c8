"""``sessile study``: the chapter-5 study in one command (see :mod:`sessile.study`)."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from ..errors import InputError


def register(app: typer.Typer) -> None:
    @app.command("study")
    def study(
        study_file: Optional[Path] = typer.Argument(
            None, help="study TOML; the embedded default study if left out (with --redraw: the study folder)"),
        out: Optional[Path] = typer.Option(None, "--out", "-o", help="study folder (tasks, tables, figures, report)"),
        quick: bool = typer.Option(False, "--quick", help="the small preset: 3 colonies to generation 9, coarse c_t"),
        workers: Optional[int] = typer.Option(None, "--workers", help="local worker processes (default: one per core)"),
        scheduler: Optional[str] = typer.Option(
            None, "--scheduler", help="dask scheduler address tcp://host:8786, or 'local' for a LocalCluster"),
        print_default: bool = typer.Option(False, "--print-default", help="print the default study as TOML and exit"),
        redraw: bool = typer.Option(False, "--redraw", help="redraw figures and report of a study folder from its tables"),
        no_pdf: bool = typer.Option(False, "--no-pdf", help="PNG figures only"),
        quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar"),
    ) -> None:
        """Grow an ensemble, analyse it over generations and c_t, compare with real colonies,
        and write tables, figures (Figs 5.1-5.16), claims.csv and report.html."""
        from ..study import Study
        from ..study.executor import check_scheduler, probe_scheduler
        from ..study.spec import default_study_toml, load_study

        if print_default:
            typer.echo(default_study_toml(quick=quick), nl=False)
            return
        if redraw:
            folder = out or study_file
            if folder is None:
                raise InputError("--redraw: give the study folder (sessile study DIR --redraw)")
            if not (Path(folder) / "study.toml").is_file():
                raise InputError(f"--redraw: {folder} is not a study folder (no study.toml)")
            # the tables are redrawn, nothing is run: the run-time checks (real files, backend) are not needed
            s = Study(load_study(Path(folder) / "study.toml", check=False))
            s.redraw(folder, pdf=not no_pdf)
            typer.echo(f"{folder}: figures and report redrawn from tables/")
            return
        if out is None:
            raise InputError("--out: give the study folder, e.g. --out study")
        if workers is not None and workers < 1:
            raise InputError(f"--workers: expected a positive number of worker processes, got {workers}")
        if scheduler is not None:
            check_scheduler(scheduler)
        # the whole study is checked, and the scheduler reached, before --out is made
        s = Study(load_study(study_file, quick=quick))
        if scheduler is not None:
            probe_scheduler(scheduler)
        result = s.run(out, workers=workers, scheduler=scheduler, progress=False if quiet else None,
                       pdf=not no_pdf)
        claims = s.results.get("claims")
        held = f"{int(claims['holds'].sum())} of {len(claims)} claims hold" if claims is not None else ""
        t = result.timings
        typer.echo(f"{out}: {len(result.computed)} task(s) computed, {len(result.cached)} reused"
                   f"{' (products reused)' if result.products_cached else ''}; {held}; "
                   f"{t.get('wall', 0):.1f} s. Report: {out / 'report.html'}")
        if result.failed:
            for name, msg in result.failed.items():
                key = result.keys.get(name)
                typer.echo(f"sessile: error: task {name}{f' (key {key})' if key else ''}: {msg}", err=True)
            typer.echo(f"sessile: error: {len(result.failed)} task(s) failed; the others were kept. "
                       f"Fix the cause and run the same command again to finish.", err=True)
            raise typer.Exit(1)
