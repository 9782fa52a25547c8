"""``sessile analyze``: the microdomain analysis of one frame, written to a folder.

``--ct`` takes a single value (``0.96``), a comma list (``0.8,0.9,0.96``), a sweep
``start:stop:step`` (``0.5:0.99:0.05`` gives 0.5, 0.55, ..., 0.95; stop is included when it
lands on the grid, e.g. ``0.5:1:0.25`` gives 0.5, 0.75, 1), or a comma list of both.
Values are rounded to 10 decimals (so a sweep gives 0.55, not 0.5500000000000002) and
repeated values are dropped. ``--mapping`` takes a comma-separated list.

Settings come from the command's defaults, then the ``[analysis]`` table of ``--config``
(a sessile TOML file, e.g. the ``config.toml`` an earlier analysis wrote), then the flags
given. The one command default that differs from ``AnalysisConfig`` is ``--mapping``:
``linear``, as the issue's command line has it (a config file without ``mappings`` also
gets ``linear``).
"""
from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Optional

import typer
from pydantic import ValidationError

from ..config import AnalysisConfig, ConfigError, format_validation_error
from ..checks import load_config_checked
from ..errors import InputError

__all__ = ["parse_ct", "parse_mappings", "resolve_config", "analyze_file", "register"]

log = logging.getLogger(__name__)

#: ``sessile analyze`` without --mapping (and without mappings in --config).
DEFAULT_MAPPINGS = ["linear"]

#: Most c_t values one ``--ct`` may give (each costs a full set of community detections).
MAX_CT_VALUES = 1000


def _number(text: str, what: str) -> float:
    from ..checks import finite_number

    return finite_number(text, "--ct", what)


def _in_unit_interval(value: float, item: str) -> float:
    if not 0.0 <= value <= 1.0:
        raise InputError(f"--ct: threshold contact angle {value:g} (from {item!r}) is outside [0, 1]")
    return value


def parse_ct(text: str) -> list[float]:
    """c_t values from ``--ct`` text: ``0.96``, ``0.8,0.9``, ``0.5:0.99:0.05`` or a mix.

    A sweep ``start:stop:step`` runs from start in steps of step up to stop, including stop
    when it lies on the grid (within 1e-9 steps). Every value must lie in [0, 1].
    """
    values: list[float] = []
    items = [s.strip() for s in str(text).split(",")]
    if not any(items):
        raise InputError(f"--ct: expected a value, a comma list or start:stop:step, got {text!r}")
    for item in items:
        if not item:
            raise InputError(f"--ct: empty entry in {text!r}")
        parts = item.split(":")
        if len(parts) == 1:
            values.append(_in_unit_interval(_number(item, "value"), item))
            continue
        if len(parts) != 3:
            raise InputError(f"--ct: a sweep is start:stop:step, got {item!r}")
        start, stop, step = (_number(p, w) for p, w in zip(parts, ("start", "stop", "step")))
        if step <= 0:
            raise InputError(f"--ct: sweep step must be positive, got {step:g} in {item!r}")
        if stop < start:
            raise InputError(f"--ct: sweep stop {stop:g} is below its start {start:g} in {item!r}")
        _in_unit_interval(start, item)
        _in_unit_interval(stop, item)
        count = int(math.floor((stop - start) / step + 1e-9)) + 1
        if count + len(values) > MAX_CT_VALUES:
            raise InputError(f"--ct: the sweep {item!r} gives {count} values; at most {MAX_CT_VALUES} are allowed "
                             "(use a larger step)")
        values.extend(min(round(start + k * step, 10), stop) for k in range(count))
    return list(dict.fromkeys(round(v, 10) for v in values))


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
    ) -> None:
        """Find the microdomains of one colony frame and write tables and figures to --out."""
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
        analyze_file(input, out, frame=frame, config=cfg, quiet=quiet, overwrite=overwrite, csv=csv, pdf=pdf,
                     figures=figures, workers=_workers(workers))
