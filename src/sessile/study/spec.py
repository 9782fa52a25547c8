"""The study file: what a chapter-5 study grows, analyses and compares (TOML -> pydantic).

A study names

- ``[model]``: the model config, a preset (``"default"``: fitted to K-12; ``"thesis"``:
  the literal §2.3 parameters), an optional sessile config file ``config = "my.toml"``,
  and ``[model.physics]`` / ``[model.growth]`` / ``[model.run]`` / ``[model.seed]`` /
  ``[model.walls]`` overrides on top (a 3D study: ``[model.run] dimensions = 3`` with
  ``[model.walls] kind = "substrate"``);
- ``[ensemble]``: the number of colonies, their base seed (colony s uses run.seed =
  seed + s) and the generation they are grown to;
- ``[frames]``: the generations of the sweep figures (thesis: 7, 9 and 11), the
  generation of the NMI figure, the snapshots drawn by domain, and the time series
  (every ``series_step`` generations from ``series_from``);
- ``[sweep]``: mappings, the c_t sweep, repeats and the resampled-network test at the
  sweep generations;
- ``[series]``: mappings, c_t and repeats analysed at every frame of the time series;
- ``[[real]]``: the real colonies to compare with (default: the bundled K-12 colony,
  frames 88 and 89);
- ``[analysis]``: contact distance, optimiser, bulk margin and base seed shared by all
  analyses;
- ``[temporal]`` (optional): temporal domains of every colony over a run of its frames
  (:mod:`sessile.analysis.temporal`): one mapping and c_t, the omega sweep, the events and
  the domain lifetimes;
- ``[imaging]`` (optional): every simulated frame is rendered as a micrograph, segmented and
  imported back (:mod:`sessile.imaging`, :mod:`sessile.io.masks`) before it is analysed.

A study without ``[temporal]`` or ``[imaging]`` is the study it was before these sections
existed: the same tasks with the same keys, the same tables and claims.

Generations are g = t alpha / ln 2 (MODEL-NOTES); trajectory frames are written every
half generation, so every generation in the file must be a multiple of 0.5, from 0 to
:data:`MAX_GENERATION`.

:func:`load_study` checks the whole study before anything runs, each problem one
:class:`~sessile.errors.InputError` line naming the field: the study's own fields, then
(:meth:`StudySpec.check`) every colony's model Config as its grow task builds it, with the
checks a run makes before its first step (:func:`sessile.preflight.check_startable`), the
analysis settings of every task, and every ``[[real]]`` file read with its importer.
``sessile study --print-default`` prints the default study; ``--quick`` replaces it by
:data:`QUICK` (3 colonies to generation 9, a coarse c_t sweep).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

import tomli_w
from pydantic import Field, PrivateAttr, ValidationError, field_validator, model_validator

from ..checks import MAX_COORDINATE
from ..config import (MAX_SEED, AnalysisConfig, Config, ConfigError, ConfigSection, clip_value,
                      format_validation_error, load_config, read_toml)
from ..errors import InputError

__all__ = ["StudySpec", "ModelSpec", "EnsembleSpec", "FramesSpec", "SweepSpec", "SeriesSpec", "RealSpec",
           "StudyAnalysisSpec", "TemporalSpec", "ImagingSpec", "QUICK", "load_study", "default_study_toml", "FRAME_STEP", "BUNDLED_K12",
           "MAX_CT_VALUES", "MAX_GENERATION", "STUDY_RUN_FIELDS", "auto_importer"]

#: Generations between trajectory frames (Figs 5.2 and 5.3 need every half generation).
FRAME_STEP = 0.5

#: File name that stands for the K-12 colony shipped with sessile.
BUNDLED_K12 = "bundled:k12"

#: Most c_t values in one sweep (a sweep of 1e-12 steps is refused before it starts).
MAX_CT_VALUES = 200

#: Latest generation a study may grow or analyse: 2^21 cells from two seeds.
MAX_GENERATION = 20.0

#: ``[model.run]`` fields the study sets itself for every colony (run.seed = ensemble.seed + s,
#: a frame every half generation, the stop at ensemble.until_generation): refused in
#: ``[model.run]``, where they would be ignored.
STUDY_RUN_FIELDS = {"seed": "ensemble.seed", "until_cells": "ensemble.until_generation",
                    "until_time": "ensemble.until_generation", "max_steps": "ensemble.until_generation",
                    "frame_interval": "frames (a frame every half generation)"}

#: File name endings that the ``auto`` importer reads as label masks (:mod:`sessile.io.masks`).
MASK_SUFFIXES = (".png", ".tif", ".tiff", ".npy")

_SWEEP_CT = [round(0.05 * k, 2) for k in range(1, 20)] + [0.96, 0.98]


def _half_generation(value: float) -> float:
    """``value`` [generations] on the half-generation grid, within [0, MAX_GENERATION]
    (ValueError otherwise; pydantic names the field)."""
    if not math.isfinite(value) or not 0.0 <= value <= MAX_GENERATION:
        raise ValueError(f"generation {value:g} is outside [0, {MAX_GENERATION:g}]")
    if abs(value / FRAME_STEP - round(value / FRAME_STEP)) > 1e-9:
        raise ValueError(f"generation {value:g} is not a multiple of {FRAME_STEP} "
                         "(frames are written every half generation)")
    return round(value / FRAME_STEP) * FRAME_STEP


def _parse_ct(value):
    """c_t list from a list or a ``"start:stop:step"`` string (stop included on the grid)."""
    if isinstance(value, str):
        from ..analysis.network.mappings import parse_ct

        try:
            return parse_ct(value)
        except InputError as exc:
            raise ValueError(str(exc).removeprefix("--ct: ")) from None
    return value


def _check_ct(values: list[float]) -> list[float]:
    if not values:
        raise ValueError("give at least one threshold contact angle")
    if len(values) > MAX_CT_VALUES:
        raise ValueError(f"{len(values)} c_t values; at most {MAX_CT_VALUES}")
    for c in values:
        if not 0.0 <= c <= 1.0:
            raise ValueError(f"c_t {c:g} is outside [0, 1]")
    return list(dict.fromkeys(round(float(c), 10) for c in values))


def _check_mappings(values: list[str]) -> list[str]:
    from ..analysis.network.mappings import get_mapping

    if not values:
        raise ValueError("give at least one contact-angle mapping")
    out = []
    for name in values:
        key = str(name).strip().lower()
        try:
            get_mapping(key)
        except (InputError, ValueError, KeyError):
            raise ValueError(f"unknown mapping {name!r} (heaviside, signum, linear, sigmoid)") from None
        out.append(key)
    return list(dict.fromkeys(out))


class ModelSpec(ConfigSection):
    """The model: a preset, an optional config file, and overrides on top."""

    preset: Literal["default", "k12-lengths", "thesis"] = Field(
        "default", description="'default' (fitted to the K-12 domains), 'k12-lengths' (to its lengths) or 'thesis' (§2.3)")
    config: str | None = Field(None, description="a sessile config TOML (relative to the study file)")
    physics: dict = Field(default_factory=dict, description="[physics] overrides")
    growth: dict = Field(default_factory=dict, description="[growth] overrides")
    run: dict = Field(default_factory=dict, description="[run] overrides (dt, substeps, skin, ...)")
    seed: dict = Field(default_factory=dict, description="[seed] overrides")
    walls: dict = Field(default_factory=dict, description="[walls] overrides (a channel or well; in 3D, "
                                                          "with run.dimensions = 3, the substrate)")

    @field_validator("run")
    @classmethod
    def _not_study_fields(cls, v):
        for key in v:
            if key in STUDY_RUN_FIELDS:
                raise ValueError(f"run.{key}: set by the study itself ({STUDY_RUN_FIELDS[key]}), "
                                 f"got {clip_value(repr(v[key]))}; remove it from [model.run]")
        return v


class EnsembleSpec(ConfigSection):
    """The ensemble of simulated colonies."""

    colonies: int = Field(8, ge=1, le=10_000, description="number of colonies")
    seed: int = Field(0, ge=0, le=MAX_SEED, description="base seed; colony s uses run.seed = seed + s")
    until_generation: float | None = Field(
        None, gt=0, le=MAX_GENERATION,
        description="grow every colony to this generation; default the largest analysed one")

    @field_validator("until_generation")
    @classmethod
    def _until(cls, v):
        if v is None:
            return v
        g = _half_generation(float(v))
        if g <= 0:
            raise ValueError(f"{v:g} rounds to generation 0; give at least {FRAME_STEP}")
        return g

    @model_validator(mode="after")
    def _seeds(self):
        if self.seed + self.colonies - 1 > MAX_SEED:
            raise ValueError(f"seed = {self.seed} with colonies = {self.colonies}: colony {self.colonies - 1} "
                             f"would use run.seed = {self.seed + self.colonies - 1}, beyond {MAX_SEED} (64-bit seeds)")
        return self


class FramesSpec(ConfigSection):
    """Which frames are analysed, in generations g = t alpha / ln 2."""

    generations: list[float] = Field([7.0, 9.0, 11.0], description="generations of the c_t sweep (Figs 5.8-5.11)")
    nmi_generation: float = Field(9.0, description="generation of the NMI figure (Fig 5.8); one of 'generations'")
    snapshots: list[float] = Field([9.0, 11.0], description="generations drawn by domain (Fig 5.7)")
    series_from: float = Field(5.0, ge=0, description="first generation of the time series")
    series_step: float = Field(0.5, gt=0, description="generations between analysed frames of the time series")

    @field_validator("generations", "snapshots")
    @classmethod
    def _gens(cls, v):
        if not v:
            raise ValueError("give at least one generation")
        return sorted(dict.fromkeys(_half_generation(float(g)) for g in v))

    @field_validator("nmi_generation", "series_from", "series_step")
    @classmethod
    def _gen(cls, v, info):
        g = _half_generation(float(v))
        if info.field_name == "series_step" and g <= 0:
            raise ValueError(f"{v:g} rounds to 0 generations; give a multiple of {FRAME_STEP} "
                             f"of at least {FRAME_STEP}")
        return g

    @model_validator(mode="after")
    def _nmi_in(self):
        if self.nmi_generation not in self.generations:
            raise ValueError(f"nmi_generation {self.nmi_generation:g} must be one of generations {self.generations}")
        return self


class _Detection(ConfigSection):
    """Mappings x c_t x repeats of one kind of analysis (validators shared by sweep and series)."""

    mappings: list[str] = Field(["heaviside", "signum", "linear"], description="contact-angle mappings")

    @field_validator("ct", "resample_ct", mode="before", check_fields=False)
    @classmethod
    def _parse(cls, v):
        return _parse_ct(v)

    @field_validator("ct", check_fields=False)
    @classmethod
    def _ct(cls, v):
        return _check_ct(v)

    @field_validator("resample_ct", check_fields=False)
    @classmethod
    def _rct(cls, v):
        return _check_ct(v) if v else []

    @field_validator("mappings")
    @classmethod
    def _maps(cls, v):
        return _check_mappings(v)


class SweepSpec(_Detection):
    """The c_t sweep at the sweep generations (Figs 5.8-5.11, 5.9, §5.6)."""

    ct: list[float] = Field(_SWEEP_CT, description="threshold contact angles, a list or 'start:stop:step'")
    repeats: int = Field(10, ge=1, le=1000, description="community-detection repeats per mapping and c_t")
    resamples: int = Field(10, ge=0, le=1000, description="angle permutations of the resampled-network test (§5.6)")
    resample_ct: list[float] = Field([0.81, 0.96], description="c_t values of the resampled-network test")
    consensus_ct: float = Field(0.81, ge=0, le=1, description="c_t of the consensus matrices (Fig 5.9)")


class SeriesSpec(_Detection):
    """The analysis of every frame of the time series (Figs 5.2-5.6, 5.12-5.14)."""

    ct: list[float] = Field([0.56, 0.81, 0.86, 0.96], description="threshold contact angles")
    repeats: int = Field(3, ge=1, le=1000, description="community-detection repeats")


class RealSpec(ConfigSection):
    """One real colony: a CellProfiler table (with its ImageNumber), a sessile file, or label masks."""

    file: str = Field(BUNDLED_K12, description=f"a CellProfiler CSV, a sessile .h5 file, label masks (an image, "
                                               f"a TIFF stack, a _seg.npy or a folder), or '{BUNDLED_K12}'")
    frame: int | None = Field(None, description="CellProfiler ImageNumber (or sessile / mask frame index); "
                                                "default the last")
    importer: Literal["auto", "cellprofiler", "sessile", "masks"] = Field(
        "auto", description="'cellprofiler' for CSV, 'sessile' for an .h5 colony, 'masks' for label masks; "
                            "'auto' from the suffix (a folder: masks)")
    diameter_px: float | None = Field(None, gt=0, description="cell diameter in pixels (CellProfiler, masks); "
                                                              "default estimated")
    label: str | None = Field(None, description="name in tables and figures; default from file and frame")

    def resolved_label(self) -> str:
        if self.label:
            return self.label
        stem = "k12" if self.file == BUNDLED_K12 else Path(self.file).stem
        return f"{stem}_f{self.frame}" if self.frame is not None else stem


class StudyAnalysisSpec(ConfigSection):
    """Settings shared by every analysis of the study."""

    contact_distance: float = Field(1.2, gt=0, description="contact threshold delta_t [d]")
    algorithm: Literal["leiden", "louvain"] = Field("leiden", description="optimiser for signed mappings")
    bulk_margin: float | None = Field(None, ge=0, description="bulk margin [d]; default 2 <l_split>")
    edge_width: float = Field(2.0, gt=0, description="cells within this distance of the edge form the edge [d]")
    seed: int = Field(0, ge=0, le=MAX_SEED, description="base seed of community detection")

    @field_validator("bulk_margin")
    @classmethod
    def _margin(cls, v):
        # g(r), C2(r) and the radial profiles are binned out to the margin in shells of a
        # fraction of d, and no colony reaches beyond MAX_COORDINATE: a larger margin only
        # asks for arrays that cannot be allocated
        if v is not None and v > MAX_COORDINATE:
            raise ValueError(f"{v:g} d is beyond any colony (at most {MAX_COORDINATE:g} d, "
                             "sessile.checks.MAX_COORDINATE)")
        return v


#: Most omega values in one temporal sweep (each is one multilayer optimisation per colony).
MAX_OMEGA_VALUES = 50


class TemporalSpec(ConfigSection):
    """Temporal domains of every colony (:mod:`sessile.analysis.temporal`): the frames from
    ``from_generation`` to ``until_generation`` every ``step`` generations become the layers
    of one supra-graph; each omega of ``omega`` is optimised, and the one that
    :func:`~sessile.analysis.temporal.recommend_omega` picks gives the events and lifetimes."""

    mapping: str = Field("linear", description="contact-angle mapping of the layers")
    ct: float = Field(0.96, ge=0, le=1, description="threshold contact angle of the layers")
    omega: list[float] = Field([0.0, 0.0025, 0.0075, 0.02, 0.05],
                               description="inter-layer couplings swept (units of the edge weights J, >= 0)")
    from_generation: float | None = Field(None, description="first frame [generations]; default frames.series_from")
    until_generation: float | None = Field(None, description="last frame [generations]; default the end of the run")
    step: float | None = Field(None, description="generations between frames; default frames.series_step")
    threshold: float = Field(0.3, gt=0, le=1, description="Jaccard threshold of a domain match between frames")

    @field_validator("mapping")
    @classmethod
    def _map(cls, v):
        return _check_mappings([v])[0]

    @field_validator("omega")
    @classmethod
    def _omegas(cls, v):
        if not v:
            raise ValueError("give at least one omega")
        if len(v) > MAX_OMEGA_VALUES:
            raise ValueError(f"{len(v)} omega values; at most {MAX_OMEGA_VALUES}")
        for w in v:
            if not math.isfinite(w) or w < 0:
                raise ValueError(f"omega {w!r} is not a finite number >= 0")
        return sorted(dict.fromkeys(float(w) for w in v))

    @field_validator("from_generation", "until_generation", "step")
    @classmethod
    def _gens(cls, v, info):
        if v is None:
            return v
        g = _half_generation(float(v))
        if info.field_name == "step" and g <= 0:
            raise ValueError(f"{v:g} rounds to 0 generations; give a multiple of {FRAME_STEP} of at least {FRAME_STEP}")
        return g


#: ``[imaging]`` fields that are :class:`sessile.imaging.render.ImagingParams` fields, with the
#: ``sessile synth`` option that names each in ImagingParams' messages.
IMAGING_OPTIONS = {"modality": "--modality", "wavelength_um": "--wavelength", "na": "--na",
                   "pixel_size_um": "--pixel-size", "diameter_um": "--diameter-um", "oversample": "--oversample",
                   "psf": "--psf", "psf_radius_um": "--psf-radius", "ring_radius": "--ring-radius",
                   "ring_width": "--ring-width", "ring_transmission": "--ring-transmission",
                   "index_difference": "--index-difference", "photons": "--photons",
                   "fluorescence_background": "--fluorescence-background", "gain": "--gain",
                   "read_noise": "--read-noise", "offset": "--offset",
                   "background_gradient": "--background-gradient"}


class ImagingSpec(ConfigSection):
    """Synthetic microscopy of the simulated colonies (:mod:`sessile.imaging`): every frame a
    task analyses is rendered (optics and camera as ``sessile synth``, defaults a 100x/1.45
    phase-contrast objective on 1 um cells), segmented with ``method`` and imported as label
    masks at d = diameter_um / pixel_size_um px. The fields other than method and seed are
    :class:`~sessile.imaging.render.ImagingParams` fields, with its defaults."""

    method: str = Field("classical", description="segmentation: classical, omnipose or cellpose")
    seed: int = Field(0, ge=0, le=MAX_SEED, description="base seed of the camera noise")
    modality: str = Field("phase", description="phase or fluorescence")
    wavelength_um: float = Field(0.65, description="wavelength [um]")
    na: float = Field(1.45, description="numerical aperture")
    pixel_size_um: float = Field(0.065, description="pixel size in the object plane [um]")
    diameter_um: float = Field(1.0, description="cell diameter [um]")
    oversample: int = Field(2, description="super-resolution factor of the rendering")
    psf: str = Field("airy", description="fluorescence PSF: airy or gaussian")
    psf_radius_um: float = Field(2.0, description="PSF kernel radius [um]")
    ring_radius: float = Field(0.6, description="phase ring outer radius (fraction of the pupil)")
    ring_width: float = Field(0.15, description="phase ring width (fraction of the pupil)")
    ring_transmission: float = Field(1.0, description="phase ring amplitude transmission")
    index_difference: float = Field(0.05, description="refractive index of cytoplasm minus medium")
    photons: float = Field(1000.0, description="expected photons per pixel (background or cell)")
    fluorescence_background: float = Field(0.1, description="fluorescence background (fraction of a cell)")
    gain: float = Field(1.0, description="counts per photon")
    read_noise: float = Field(3.0, description="read noise [counts rms]")
    offset: float = Field(100.0, description="camera offset [counts]")
    background_gradient: float = Field(0.0, description="linear illumination gradient across the image (fraction)")

    @field_validator("method")
    @classmethod
    def _method(cls, v):
        from ..imaging.segment import check_method

        try:
            return check_method(v)
        except InputError as exc:
            raise ValueError(str(exc).removeprefix("--method: ").replace("--method ", "")) from None

    def optics(self) -> dict:
        """The ImagingParams fields, as a plain dict (the tasks' ``params["imaging"]["optics"]``)."""
        return {k: getattr(self, k) for k in IMAGING_OPTIONS}

    def imaging_params(self):
        """The :class:`~sessile.imaging.render.ImagingParams` (ValueError naming the field as
        ``imaging.<field>``; :class:`StudySpec` checks it at load)."""
        from ..imaging.render import ImagingParams

        try:
            return ImagingParams(**self.optics())
        except InputError as exc:
            text = str(exc)
            for field_name, option in sorted(IMAGING_OPTIONS.items(), key=lambda kv: -len(kv[1])):
                if text.startswith(option + ":"):
                    text = f"imaging.{field_name}{text[len(option):]}"
                    break
            raise ValueError(text) from None

    def task_params(self) -> dict:
        """What an analysis task is given to image its colony (part of the task's key)."""
        return {"optics": self.optics(), "method": self.method, "seed": self.seed}


class StudySpec(ConfigSection):
    """A whole chapter-5 study."""

    model: ModelSpec = ModelSpec()
    ensemble: EnsembleSpec = EnsembleSpec()
    frames: FramesSpec = FramesSpec()
    sweep: SweepSpec = SweepSpec()
    series: SeriesSpec = SeriesSpec()
    real: list[RealSpec] = Field(default_factory=lambda: [RealSpec(frame=88), RealSpec(frame=89)])
    analysis: StudyAnalysisSpec = StudyAnalysisSpec()
    temporal: TemporalSpec | None = None
    imaging: ImagingSpec | None = None
    _base_dir: Path | None = PrivateAttr(None)

    @model_validator(mode="after")
    def _within_run(self):
        top = self.until_generation
        for name, gens in (("frames.generations", self.frames.generations),
                           ("frames.snapshots", self.frames.snapshots)):
            for g in gens:
                if g > top + 1e-9:
                    raise ValueError(f"{name}: generation {g:g} is beyond the run "
                                     f"(ensemble.until_generation = {top:g})")
        if self.frames.series_from > top + 1e-9:
            raise ValueError(f"frames.series_from: generation {self.frames.series_from:g} is beyond the run "
                             f"(ensemble.until_generation = {top:g})")
        for s in self.frames.snapshots:
            if s not in self.frames.generations and s not in self.series_generations:
                raise ValueError(f"frames.snapshots: generation {s:g} is neither a sweep generation nor "
                                 "in the time series")
        if self.temporal is not None:
            self._check_temporal(top)
        if self.imaging is not None:
            self.imaging.imaging_params()
        labels: dict = {}
        for i, r in enumerate(self.real):
            label = r.resolved_label()
            if label in labels:
                raise ValueError(f"real[{i}]: label {label!r} is also the label of real[{labels[label]}]; "
                                 "give each [[real]] its own label")
            labels[label] = i
        # community detection uses seeds seed .. seed + repeats - 1, the resampled-network
        # test also seed + k for permutation k < resamples
        offsets = {"sweep.repeats": self.sweep.repeats, "series.repeats": self.series.repeats,
                   "sweep.resamples": self.sweep.resamples}
        name, most = max(offsets.items(), key=lambda kv: kv[1])
        if self.analysis.seed + most - 1 > MAX_SEED:
            raise ValueError(f"analysis.seed = {self.analysis.seed} with {name} = {most} needs seeds up to "
                             f"{self.analysis.seed + most - 1}, beyond {MAX_SEED} (64-bit seeds)")
        return self

    def _check_temporal(self, top: float) -> None:
        first, last = self.temporal_range
        for name, g in (("temporal.from_generation", first), ("temporal.until_generation", last)):
            if g > top + 1e-9:
                raise ValueError(f"{name}: generation {g:g} is beyond the run (ensemble.until_generation = {top:g})")
        if len(self.temporal_generations) < 2:
            raise ValueError(f"temporal: from_generation = {first:g} to until_generation = {last:g} every "
                             f"{self.temporal_step:g} gives {len(self.temporal_generations)} frame(s); the temporal "
                             "analysis needs at least two")

    # -------------------------------------------------------------- derived
    @property
    def temporal_step(self) -> float:
        t = self.temporal
        return self.frames.series_step if t is None or t.step is None else t.step

    @property
    def temporal_range(self) -> tuple[float, float]:
        """(first, last) generation of the temporal frames."""
        t = self.temporal
        first = self.frames.series_from if t is None or t.from_generation is None else t.from_generation
        last = self.until_generation if t is None or t.until_generation is None else t.until_generation
        return first, last

    @property
    def temporal_generations(self) -> list[float]:
        """Generations of the frames of the temporal analysis (empty without ``[temporal]``)."""
        if self.temporal is None:
            return []
        first, last = self.temporal_range
        step = self.temporal_step
        n = int(math.floor((last - first) / step + 1e-9)) + 1
        return [round(first + k * step, 10) for k in range(max(n, 0))]

    @property
    def until_generation(self) -> float:
        if self.ensemble.until_generation is not None:
            return self.ensemble.until_generation
        return max(self.frames.generations + self.frames.snapshots)

    @property
    def series_generations(self) -> list[float]:
        f = self.frames
        n = int(math.floor((self.until_generation - f.series_from) / f.series_step + 1e-9)) + 1
        return [round(f.series_from + k * f.series_step, 10) for k in range(max(n, 0))]

    def model_config_for(self, base_dir: Path | None = None) -> Config:
        """The resolved model Config (the study's frame schedule and stop applied)."""
        m = self.model
        path = None
        if m.config is not None:
            path = Path(m.config)
            if base_dir is not None and not path.is_absolute():
                path = base_dir / path
        overrides = {k: dict(v) for k, v in (("physics", m.physics), ("growth", m.growth), ("run", m.run),
                                               ("seed", m.seed), ("walls", m.walls)) if v}
        try:
            cfg = load_config(path, overrides, preset=m.preset)
        except ConfigError as exc:
            raise InputError(f"model: {exc}") from None
        interval = FRAME_STEP * math.log(2) / cfg.growth.rate
        # run.seed: the base seed, so that config.toml records what colony 0 uses
        run = cfg.run.model_copy(update={"frame_interval": interval, "until_cells": None, "max_steps": None,
                                         "until_time": self.until_generation * math.log(2) / cfg.growth.rate,
                                         "seed": self.ensemble.seed})
        return cfg.model_copy(update={"run": run})

    # -------------------------------------------------------------- checks
    def check(self, base_dir: Path | None = None) -> None:
        """Everything the tasks will be given, checked before any runs (InputError, one line).

        - the model Config of colony s (run.seed = ensemble.seed + s), made and read back as
          the grow task reads it, with :func:`sessile.preflight.check_startable`: the physics,
          walls and dimensions, run.threads, the backend, and the starting colony (the seed
          file, or the random seeds inside the walls, drawn for every colony);
        - the AnalysisConfig of every kind of analysis task;
        - every ``[[real]]`` file read by the importer it names, at its frame, with its
          diameter_px (:func:`sessile.study.tasks.run_real`'s import);
        - with ``[imaging]``, its optics (:meth:`imaging_params`); a 3D colony is imaged as
          the top layer (phase contrast) or a sum over z with defocus (fluorescence).
        """
        from .. import preflight

        cfg = self.model_config_for(base_dir)
        seed_draws = cfg.walls.kind != "none" and cfg.seed.kind != "file"
        last = self.ensemble.colonies - 1
        start = None
        for s in range(self.ensemble.colonies):
            if s not in (0, last) and not seed_draws:
                continue  # colonies differ only in run.seed, which matters to the seeds' placement
            colony = self.colony_config(cfg, s)
            try:
                if s == 0:
                    preflight.check_startable(colony)
                start = preflight.check_seed_fits(colony)
            except InputError as exc:
                where = "model" if s == 0 else f"model (colony {s}, run.seed = {colony.run.seed})"
                raise InputError(f"{where}: {str(exc).removeprefix('config: ')}") from None
        self._check_margin(cfg, start.n)
        from .tasks import analysis_config

        common = self.common()
        sw, se = self.sweep, self.series
        every_ct = sorted(set(sw.ct) | {sw.consensus_ct} | set(sw.resample_ct))
        for kind, opts in (("series", {"mappings": se.mappings, "ct": se.ct, "repeats": se.repeats}),
                           ("sweep", {"mappings": sw.mappings, "ct": every_ct, "repeats": sw.repeats})):
            try:
                analysis_config(common, opts)
            except ValueError as exc:  # pydantic's ValidationError is one
                raise InputError(f"{kind} analysis: {' '.join(str(exc).split())}") from None
        for i, r in enumerate(self.real):
            self._check_real(i, r, base_dir)

    def _check_margin(self, cfg: Config, n_start: int) -> None:
        """A bulk margin no colony of the study can hold: beyond the blow-up spread bound
        (:func:`sessile.checks.frame_bounds`) of the largest grown colony, N = n_start
        2^until_generation, and beyond :data:`sessile.checks.MAX_SPREAD`, the spread bound of
        imported colonies. The shells of g(r) and C2(r) reach out to the margin, so such a
        margin costs memory in proportion (about 4 kB per d) for bulk sets that are empty."""
        from .. import checks

        m = self.analysis.bulk_margin
        if m is None:
            return
        n = int(min(n_start * 2.0 ** self.until_generation, 2.0**62))
        bound = max(checks.MAX_SPREAD, checks.frame_bounds(n, cfg)[1])
        if m > bound:
            raise InputError(f"analysis.bulk_margin = {m:g} d: no colony of this study reaches so far (colonies "
                             f"of up to N = {n} cells lie within {bound:.3g} d of their centre); every bulk would "
                             "be empty")

    def colony_config(self, cfg: Config, s: int) -> Config:
        """The Config colony ``s`` is grown with (``cfg``: :meth:`model_config_for`), as its grow
        task reads it back from JSON."""
        run = cfg.run.model_copy(update={"seed": self.ensemble.seed + s})
        try:
            return Config.from_json(cfg.model_copy(update={"run": run}).to_json())
        except ValidationError as exc:
            raise InputError(format_validation_error(exc, f"model (colony {s})")) from None

    def common(self) -> dict:
        """The analysis settings every analysis task gets (``params["common"]``)."""
        a = self.analysis
        return {"contact_distance": a.contact_distance, "algorithm": a.algorithm, "bulk_margin": a.bulk_margin,
                "seed": a.seed, "edge_width": a.edge_width}

    def real_file(self, r: RealSpec, base_dir: Path | None = None) -> Path:
        """The path of a ``[[real]]`` file (relative ones from ``base_dir``, the study file's folder)."""
        if r.file == BUNDLED_K12:
            from .tasks import bundled_k12

            return bundled_k12()
        f = Path(r.file)
        return f if f.is_absolute() or base_dir is None else base_dir / f

    def _check_real(self, i: int, r: RealSpec, base_dir: Path | None) -> None:
        from .tasks import import_real

        where = f"real[{i}] ({r.resolved_label()})"
        f = self.real_file(r, base_dir)
        if not f.exists():
            raise InputError(f"{where}: real.file: {r.file} not found")
        importer = auto_importer(f) if r.importer == "auto" else r.importer
        if importer == "sessile" and r.diameter_px is not None:
            raise InputError(f"{where}: diameter_px = {r.diameter_px:g} is for CellProfiler tables and masks; "
                             "a sessile file is in cell diameters already")
        if f.is_dir() and importer != "masks":
            raise InputError(f"{where}: real.file: {r.file} is a folder; a folder is read as label masks "
                             f"(importer = 'masks' or 'auto'), not with importer = {r.importer!r}")
        params = {"file": str(f), "frame": r.frame, "importer": importer, "diameter_px": r.diameter_px}
        try:
            colony = import_real(params)
        except InputError as exc:
            # the importers' messages name the command-line option; here it is the field
            text = str(exc).replace("--diameter-px", "diameter_px")
            if r.file not in text and f.name not in text:
                text = f"{r.file}: {text}"
            raise InputError(f"{where}: {text}") from None
        except Exception as exc:  # noqa: BLE001 - any importer failure on this file is a refusal of it
            text = clip_value(" ".join(str(exc).split()) or type(exc).__name__, 200)
            raise InputError(f"{where}: {r.file} is not readable with importer {importer!r} "
                             f"({type(exc).__name__}: {text})") from None
        if colony.n < 2:
            raise InputError(f"{where}: {r.file} frame {r.frame if r.frame is not None else 'last'} holds "
                             f"{colony.n} cell(s); a colony to analyse needs at least 2")

    def settings(self) -> dict:
        """The plain settings the figures, claims and report read."""
        from ..reporting.pipeline import representative_ct

        return {
            "sweep_generations": list(self.frames.generations),
            "nmi_generation": self.frames.nmi_generation,
            "snapshot_generations": list(self.frames.snapshots),
            "series_generations": self.series_generations,
            "representative_ct": representative_ct(self.sweep.ct),
            "consensus_ct": self.sweep.consensus_ct,
            "mappings": list(self.sweep.mappings),
            "series_mappings": list(self.series.mappings),
            "sweep_ct": list(self.sweep.ct),
            "series_ct": list(self.series.ct),
            "resample_ct": list(self.sweep.resample_ct),
            "real": [r.resolved_label() for r in self.real],
            "colonies": self.ensemble.colonies,
            "until_generation": self.until_generation,
            **self._optional_settings(),
        }

    def optional_tables(self) -> tuple:
        """Names of the tables the optional sections add (:mod:`sessile.study.tables`)."""
        from .tables import TEMPORAL_TABLES

        return TEMPORAL_TABLES if self.temporal is not None else ()

    def _optional_settings(self) -> dict:
        """Settings of the optional sections, present only with their section (so that a study
        without them hands the figures, claims and report the same settings as before)."""
        out = {}
        if self.temporal is not None:
            t = self.temporal
            out["temporal"] = {"mapping": t.mapping, "ct": t.ct, "omega": list(t.omega), "threshold": t.threshold,
                               "generations": self.temporal_generations}
        if self.imaging is not None:
            out["imaging"] = {"method": self.imaging.method, "modality": self.imaging.modality,
                              "pixel_size_um": self.imaging.pixel_size_um, "diameter_um": self.imaging.diameter_um}
        return out

    def to_toml(self) -> str:
        def clean(d):
            return {k: clean(v) if isinstance(v, dict) else ([clean(x) if isinstance(x, dict) else x for x in v]
                                                              if isinstance(v, list) else v)
                    for k, v in d.items() if v is not None}
        return tomli_w.dumps(clean(self.model_dump()))


#: The ``--quick`` preset: 3 colonies to generation 9, a coarse sweep, few repeats.
QUICK = {
    "ensemble": {"colonies": 3, "until_generation": 9.0},
    "frames": {"generations": [7.0, 9.0], "nmi_generation": 9.0, "snapshots": [7.0, 9.0], "series_from": 6.0,
               "series_step": 0.5},
    "sweep": {"ct": [0.1, 0.3, 0.5, 0.7, 0.81, 0.9, 0.96], "repeats": 3, "resamples": 3, "resample_ct": [0.96]},
    "series": {"ct": [0.81, 0.96], "repeats": 2},
}


def _merge(base: dict, top: dict) -> dict:
    out = dict(base)
    for k, v in top.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def load_study(path: str | Path | None = None, *, quick: bool = False, check: bool = True) -> StudySpec:
    """The study of a TOML file (None: the embedded default); ``quick`` starts from :data:`QUICK`
    (the file's own settings still win). Raises :class:`InputError` with one line naming the field.

    ``check``: also :meth:`StudySpec.check` everything the tasks will be given (every colony's
    Config, the analysis settings, the ``[[real]]`` files). False checks the file's fields and the
    model's TOML only, for a study that will not run (``--redraw``, ``--print-default``).
    """
    data: dict = {}
    source = "study"
    if path is not None:
        source = str(Path(path))
        data = read_toml(path, "study", InputError)
    if quick:
        data = _merge(QUICK, data)
    try:
        spec = StudySpec.model_validate(data)
    except ValidationError as exc:
        raise InputError(format_validation_error(exc, source).replace("invalid configuration", "invalid study")
                         .replace("Value error, ", "").replace("(top level): ", "")) from None
    base = Path(path).parent if path is not None else None
    if check:
        try:
            spec.check(base)
        except InputError as exc:
            raise InputError(f"{source}: {exc}") from None
    else:
        spec.model_config_for(base)
    spec._base_dir = base
    return spec


def auto_importer(file: Path) -> str:
    """The importer ``importer = "auto"`` picks for ``file``: ``"sessile"`` for .h5/.hdf5,
    ``"masks"`` for a folder or a label image (:data:`MASK_SUFFIXES`), else ``"cellprofiler"``."""
    file = Path(file)
    suffix = file.suffix.lower()
    if suffix in (".h5", ".hdf5"):
        return "sessile"
    if file.is_dir() or suffix in MASK_SUFFIXES:
        return "masks"
    return "cellprofiler"


def default_study_toml(quick: bool = False) -> str:
    """The embedded default study (or the quick one) as TOML, to edit."""
    head = ("# sessile study: the default chapter-5 study. Edit and run with\n"
            "#   sessile study THIS.toml --out DIR\n")
    return head + load_study(quick=quick, check=False).to_toml()
