"""``sessile calibrate``: fit physics/growth parameters to real colonies (docs/model.md "Calibration")."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from ..errors import InputError


def register(app: typer.Typer) -> None:
    @app.command("calibrate")
    def calibrate(
        real: List[Path] = typer.Argument(..., help="one-frame colony files written by `sessile import` (fit jointly)"),
        fit: str = typer.Option(..., "--fit", help="comma-separated fields to fit: drag, split_mean, split_std, "
                                                   "friction_cell, ... (or physics.drag)"),
        # a str, not a Path: Path("") would turn an empty --out into the current folder
        out: str = typer.Option(..., "--out", "-o", help="output folder (new, empty, or a calibration: "
                                                         "re-running with it resumes)"),
        budget: int = typer.Option(60, "--budget", help="total number of simulations (trials x seeds)"),
        range_: Optional[List[str]] = typer.Option(None, "--range", help="search range field=low:high[:log|:lin]; "
                                                                          "repeat or comma-separate"),
        seeds: int = typer.Option(3, "--seeds", help="colonies (distinct seeds) per candidate"),
        workers: Optional[int] = typer.Option(None, "--workers", help="local worker processes (default: cores)"),
        scheduler: Optional[str] = typer.Option(None, "--scheduler", help="dask scheduler: tcp://host:port or 'local'"),
        preset: str = typer.Option("default", "--preset", help="base config preset: default, k12-lengths or thesis"),
        config: Optional[Path] = typer.Option(None, "--config", help="base TOML config (over the preset)"),
        ct: str = typer.Option("0.8,0.9,0.96", "--ct", help="threshold contact angles of the domain statistics"),
        sampler_seed: int = typer.Option(0, "--sampler-seed", help="seed of the TPE sampler, 0 <= S < 2^32"),
        level: float = typer.Option(0.9, "--level", help="probability of the parameter intervals, in (0, 1)"),
        predictive: Optional[int] = typer.Option(None, "--predictive", help="simulations of the budget spent on "
                                                 "the posterior-predictive check (default: budget // 10 "
                                                 "when >= 10, else 0)"),
        holdout: Optional[List[Path]] = typer.Option(None, "--holdout", help="a colony file not fitted, set "
                                                     "against the predictive distribution (repeatable)"),
        statistics: Optional[str] = typer.Option(None, "--statistics", help="statistics of the distance and the "
                                                 "intervals: names or patterns, e.g. contacts_mean,*_mean_size "
                                                 "(default: all)"),
        quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar, no summary"),
    ) -> None:
        """Fit model parameters to real colonies (optuna TPE on seed-normalised summary statistics), with
        intervals, identifiability, sensitivities and a posterior-predictive check."""
        from ..calibrate.report import summary_text
        from ..calibrate.search import calibrate as run
        from ..config import load_config
        from ..analysis.network.mappings import parse_ct

        if workers is not None and scheduler is not None and scheduler != "local":
            raise InputError("--workers and --scheduler: give one (the cluster decides its workers)")
        base = load_config(config, preset=preset)
        result = run(real, fit, out, base=base, budget=budget, seeds=seeds, workers=workers, scheduler=scheduler,
                     sampler_seed=sampler_seed, cts=parse_ct(ct), progress=False if quiet else None,
                     ranges=range_ or (), level=level, predictive=predictive, holdout=holdout or (),
                     announce=None if quiet else typer.echo, statistics=statistics)
        if not quiet:
            typer.echo(summary_text(result))
            extra = ", intervals.csv, sensitivity.csv, corner.png" if result.posterior is not None else ""
            extra += ", ppc.csv" if (Path(out) / "ppc.csv").exists() else ""
            typer.echo(f"{Path(out)}: best.toml, trials.csv, statistics.csv{extra}, figures/")
        if result.best is None:
            raise InputError(f"calibrate: every one of {len(result.trials)} candidates failed; "
                             f"see {Path(out) / 'trials.csv'}")
