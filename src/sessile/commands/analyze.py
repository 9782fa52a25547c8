"""``sessile analyze``: the microdomain analysis of one frame, written to a folder.

``--ct`` takes a single value (``0.96``), a comma list (``0.8,0.9,0.96``), a sweep
``start:stop:step`` (``0.5:0.99:0.05`` gives 0.5, 0.55, ..., 0.95; stop is included when it
lands on the grid, e.g. ``0.5:1:0.25`` gives 0.5, 0.75, 1), or a comma list of both.
Values are rounded to 10 decimals (so a sweep gives 0.55, not 0.5500000000000002) and
repeated values are dropped (:func:`sessile.analysis.network.mappings.parse_ct`).
``--mapping`` takes a comma-separated list.

Settings come from the command's defaults, then the ``[analysis]`` table of ``--config``
(a sessile TOML file, e.g. the ``config.toml`` an earlier analysis wrote), then the flags
given. The one command default that differs from ``AnalysisConfig`` is ``--mapping``:
``linear``, as the issue's command line has it (a config file without ``mappings`` also
gets ``linear``).
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Optional

import typer
from pydantic import ValidationError

from ..config import AnalysisConfig, ConfigError, format_validation_error
from ..checks import load_config_checked
from ..errors import InputError

__all__ = ["parse_mappings", "parse_omegas", "resolve_config", "analyze_file", "analyze_temporal_file", "register"]

log = logging.getLogger(__name__)

#: ``sessile analyze`` without --mapping (and without mappings in --config).
DEFAULT_MAPPINGS = ["linear"]

def parse_mappings(text: str) -> list[str]:
    """Mapping names from ``--mapping`` (comma-separated), checked against the registry."""
    from ..analysis.network.mappings import MAPPINGS

    names = [s.strip().lower() for s in str(text).split(",")]
    if not all(names):
        raise InputError(f"--mapping: empty name in {text!r}")
    unknown = [n for n in names if n not in MAPPINGS]
    if unknown:
        raise InputError(f"--mapping: unknown mapping {unknown[0]!r}; valid names: {', '.join(sorted(MAPPINGS))}")
    return list(dict.fromkeys(names))


def resolve_config(config_path: Path | None = None, **flags) -> AnalysisConfig:
    """AnalysisConfig from the command defaults, the ``[analysis]`` table of ``config_path``
    and the given ``flags`` (AnalysisConfig field names; None means not given)."""
    data = {"mappings": list(DEFAULT_MAPPINGS)}
    if config_path is not None:
        from_file = load_config_checked(config_path).analysis
        data.update(from_file.model_dump(include=from_file.model_fields_set))
    data.update({k: v for k, v in flags.items() if v is not None})
    try:
        return AnalysisConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, "analysis options").replace("invalid configuration: ", "")) \
            from None


def _read(path: Path, frame: int):
    from ..io.trajectory import read_colony

    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: input file not found")
    try:
        return read_colony(path, frame)
    except InputError as exc:
        message = str(exc)
        if "not an HDF5 file" in message and path.suffix.lower() in (".csv", ".txt"):
            message += "; import a CSV first with `sessile import csv` or `sessile import cellprofiler`"
        raise InputError(message if str(path) in message else f"{path}: {message}") from None


def _growth_rate(path: Path) -> float | None:
    """The growth rate alpha of the simulation that wrote ``path`` (None for imported colonies)."""
    from ..analysis.growth import growth_rate

    return growth_rate(path)


def analyze_file(path, out_dir, *, frame: int = -1, config: AnalysisConfig | None = None, quiet: bool = False,
                 overwrite: bool = True, csv: bool = False, pdf: bool = False, figures: bool = True,
                 workers="auto"):
    """Analyse frame ``frame`` of the sessile file ``path`` and write everything to ``out_dir``.

    ``config`` defaults to ``AnalysisConfig()``. Prints one line (unless ``quiet``) and
    returns the :class:`~sessile.reporting.pipeline.AnalysisResult`. Bad input raises
    :class:`InputError` with a one-line message. A folder holding an earlier analysis is
    refused unless ``overwrite`` (the command line's ``--overwrite``); it is checked before
    the analysis starts. ``csv``, ``pdf``, ``figures``: as in
    :func:`sessile.viz.report.write_outputs` (domains.csv, PDF figures, any figures).
    ``workers``: as in :func:`~sessile.reporting.pipeline.analyze_colony` (default "auto":
    one process per CPU for sweeps of at least
    :data:`~sessile.reporting.pipeline.PARALLEL_MIN_WORK` cells x groups x repeats, this
    process only below; the partitions do not depend on it; docs/performance.md).
    """
    from ..reporting.pipeline import analyze_colony
    from ..reporting.report import check_analysis_folder
    from ..viz.report import write_outputs

    out = check_analysis_folder(out_dir, overwrite=overwrite, inputs=[path])
    colony = _read(Path(path), frame)
    result = analyze_colony(colony, config, progress=not quiet, workers=workers,
                            growth_rate=_growth_rate(Path(path)))  # generation next to N (MODEL-NOTES)
    result.source = {"input": str(path), "frame": int(frame), "t": colony.t, "step": colony.step}
    write_outputs(result, out, overwrite=overwrite, csv=csv, pdf=pdf, figures=figures)
    if not quiet:
        cfg = result.config
        written = ", ".join(["domains.h5", *(["domains.csv"] if csv else []), "summary.csv",
                             *(["figures/"] if figures else [])])
        typer.echo(f"{out}: {colony.n} cells (t = {colony.t:g}), {result.network.n_edges} contacts; "
                   f"{len(cfg.mappings)} mapping(s) x {len(cfg.ct)} c_t x {cfg.repeats} repeats; {written}"
                   + (_layer_text(colony) if colony.dim == 3 else ""))
    return result


def _layer_text(colony) -> str:
    """The 3D line's tail: the fraction of cells out of the first layer (axis wholly above z = 1 d)."""
    from ..analysis.measures.layers import layer_summary

    s = layer_summary(colony)
    return (f"; 3D: {s['n_out_of_first_layer']} of {s['n_cells']} cells out of the first layer "
            f"(fraction {s['fraction_out_of_first_layer']:.3g}; axis wholly above z = 1 d)")


def parse_omegas(text: str | None) -> list[float]:
    """omega values from ``--omega``: one number, or a comma list for a sweep (each finite, >= 0)."""
    from ..analysis.temporal import DEFAULT_OMEGA, check_omega

    if text is None:
        return [DEFAULT_OMEGA]
    items = [s.strip() for s in str(text).split(",")]
    if not all(items):
        raise InputError(f"--omega: empty entry in {text!r}")
    values = []
    for item in items:
        try:
            values.append(check_omega(float(item)))
        except (ValueError, InputError):
            raise InputError(f"--omega: expected a finite number >= 0, got {item!r}") from None
    return list(dict.fromkeys(values))


def analyze_temporal_file(path, out_dir, *, frames: str | None = None, omega: str | None = None,
                          config: AnalysisConfig | None = None, quiet: bool = False, overwrite: bool = False,
                          figures: bool = True):
    """Temporal domains of the frames ``frames`` (``a:b[:s]``, default all) of the sessile
    trajectory ``path``, written to ``out_dir`` (docs/temporal.md). ``omega``: one value, or a
    comma list, which is swept (``omega_sweep.csv``) and the recommended value used. One
    mapping and one c_t from ``config``. Returns the TemporalDomains result."""
    import numpy as np

    from ..analysis.temporal import frame_indices, omega_sweep, prepare_frames, recommend_omega, temporal_domains
    from ..io.trajectory import Trajectory
    from ..reporting.pipeline import build_mappings
    from ..viz.temporal import write_temporal_outputs

    cfg = config or AnalysisConfig(mappings=list(DEFAULT_MAPPINGS))
    if len(cfg.mappings) != 1:
        raise InputError(f"--mapping: --temporal takes one mapping, got {','.join(cfg.mappings)}")
    if len(cfg.ct) != 1:
        raise InputError(f"--ct: --temporal takes one c_t value, got {len(cfg.ct)}")
    omegas = parse_omegas(omega)
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: input file not found")
    with Trajectory(path) as traj:
        idx = frame_indices(frames, len(traj))
        colonies = [traj.frame(k) for k in idx]
        lineage = traj.lineage()
    mapping = next(iter(build_mappings(cfg).values()))
    data = prepare_frames(colonies, frames=idx, lineage=lineage, mapping=mapping, ct=cfg.ct[0],
                          contact_distance=cfg.contact_distance)
    sweep = chosen = None
    if len(omegas) > 1:
        sweep = omega_sweep(data, omegas, seed=cfg.seed)
        chosen = recommend_omega(sweep)
    result = temporal_domains(data, omega=omegas[0] if chosen is None else chosen, seed=cfg.seed)
    write_temporal_outputs(result, colonies, out_dir, sweep=sweep, recommended=chosen, figures=figures,
                           overwrite=overwrite)
    if not quiet:
        events = result.events()["event"].value_counts()
        typer.echo(f"{out_dir}: {len(idx)} frames ({idx[0]}..{idx[-1]}), omega = {result.omega:g}"
                   + (" (recommended by the sweep)" if chosen is not None else "")
                   + f"; {int(result.labels.max()) + 1} domains, persistence {float(np.nanmean(result.persistence)):.3f}; "
                   + ", ".join(f"{n} {e}" for e, n in events.items()))
    return result


def _workers(text: str | None):
    if text is None:
        return "auto"
    if text.strip().lower() == "auto":
        return "auto"
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise InputError(f"--workers: expected a positive integer or auto, got {text!r}")
    return value


def register(app: typer.Typer) -> None:
    @app.command("analyze")
    def analyze(
        input: Path = typer.Argument(..., help="sessile trajectory or imported colony (.h5)"),
        out: Path = typer.Option(..., "--out", "-o", help="output folder (created if missing)"),
        frame: int = typer.Option(-1, "--frame", help="frame to analyse; negative counts from the end"),
        mapping: Optional[str] = typer.Option(
            None, "--mapping", help="comma-separated mappings: heaviside, signum, linear, sigmoid (default: linear)"),
        ct: Optional[str] = typer.Option(
            None, "--ct", help="threshold contact angle(s): 0.96, a list 0.8,0.96 or a sweep 0.5:0.99:0.05 "
                               "(default: 0.96; a sweep includes stop when it lies on the grid)"),
        repeats: Optional[int] = typer.Option(None, "--repeats", help="repeats with seeds seed..seed+n-1 (default: 10)"),
        algorithm: Optional[str] = typer.Option(
            None, "--algorithm", help="optimiser for signed mappings: leiden or louvain (default: leiden)"),
        contact_distance: Optional[float] = typer.Option(
            None, "--contact-distance", help="contact threshold on the axis distance, in d (default: 1.2)"),
        seed: Optional[int] = typer.Option(None, "--seed", help="base seed (default: 0)"),
        resamples: Optional[int] = typer.Option(
            None, "--resamples", help="resampled-network test (§5.6): angle permutations per mapping and c_t "
                                      "(default: 0, off)"),
        config: Optional[Path] = typer.Option(None, "--config", help="TOML file whose 'analysis' table gives the settings (flags override it)"),
        quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar, no summary line"),
        overwrite: bool = typer.Option(False, "--overwrite",
                                       help="replace an earlier analysis in --out (only the files it wrote)"),
        csv: bool = typer.Option(False, "--csv", help="also write domains.csv (long form, one row per cell, "
                                                      "mapping, c_t and repeat; domains.h5 is always written)"),
        pdf: bool = typer.Option(False, "--pdf", help="also write every figure as PDF (default: PNG only)"),
        figures: bool = typer.Option(True, "--figures/--no-figures", help="draw the figures (default: yes)"),
        workers: Optional[str] = typer.Option(
            None, "--workers", help="processes for the (mapping, c_t) groups: a number, or auto (default: all "
                                    "CPUs for sweeps of 5e5 cells x groups x repeats or more, else 1); results "
                                    "do not depend on it"),
        temporal: bool = typer.Option(False, "--temporal", help="follow the domains through the frames of a "
                                                                "trajectory (docs/temporal.md); ignores --frame"),
        omega: Optional[str] = typer.Option(
            None, "--omega", help="--temporal: the coupling omega >= 0 between frames, or a comma list to sweep "
                                  "(the recommended value is then used; default: 0.0075)"),
        frames: Optional[str] = typer.Option(
            None, "--frames", help="--temporal: the frames a:b[:s] (b excluded, negative counts from the end; "
                                   "default: all)"),
    ) -> None:
        """Find the microdomains of one colony frame and write tables and figures to --out."""
        from ..analysis.network.mappings import parse_ct

        if algorithm is not None and algorithm.strip().lower() not in ("leiden", "louvain"):
            raise InputError(f"--algorithm: expected leiden or louvain, got {algorithm!r}")
        cfg = resolve_config(
            config,
            mappings=parse_mappings(mapping) if mapping is not None else None,
            ct=parse_ct(ct) if ct is not None else None,
            repeats=repeats,
            algorithm=algorithm.strip().lower() if algorithm is not None else None,
            contact_distance=contact_distance,
            seed=seed,
            resamples=resamples,
        )
        if temporal:
            analyze_temporal_file(input, out, frames=frames, omega=omega, config=cfg, quiet=quiet,
                                  overwrite=overwrite, figures=figures)
            return
        if omega is not None or frames is not None:
            raise InputError("--omega/--frames: only with --temporal")
        analyze_file(input, out, frame=frame, config=cfg, quiet=quiet, overwrite=overwrite, csv=csv, pdf=pdf,
                     figures=figures, workers=_workers(workers))
