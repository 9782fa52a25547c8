"""Configuration: pydantic models for physics, growth, seeding, run and analysis.

Every parameter of the model has a default and can be set from a TOML file. Unknown
keys are rejected, and every error names the offending field.

**Presets** (:data:`PRESETS`, MODEL-NOTES "The default model is fitted to real data"):

- ``"default"``: the field defaults below. The physics and growth defaults are the
  model fitted to the bundled *E. coli* K-12 colony by ``sessile calibrate``
  (:data:`FITTED_PROVENANCE` says on what data, with which statistics and budget).
- ``"thesis"``: the literal §2.3 parameters (MODEL-NOTES "Units and default
  parameters"): drag 0.04, ⟨l_split⟩ = 4, σ_l = 0.3 truncated to [3, 5], ...

A preset is applied *under* a TOML file and overrides: ``load_config(path,
overrides, preset)`` starts from the preset, then the file, then the overrides. A TOML
file may name its preset at the top level, ``preset = "thesis"``.
"""
from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path
from typing import Literal

import tomli_w
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

__all__ = [
    "PhysicsConfig", "WallsConfig", "GrowthConfig", "NutrientConfig", "SeedConfig", "RunConfig", "AnalysisConfig", "Config",
    "ConfigError", "ConfigSection", "load_config", "dump_toml", "format_validation_error", "clip_value",
    "PRESETS", "THESIS_PHYSICS", "THESIS_GROWTH", "K12_LENGTHS_PHYSICS", "K12_LENGTHS_GROWTH", "FITTED_PROVENANCE", "preset_config", "preset_overrides",
]

#: The literal thesis §2.3 physics (MODEL-NOTES "Units and default parameters").
THESIS_PHYSICS: dict = {
    "diameter": 1.0, "density": 1.0, "stiffness": 2e6, "damping_normal": 2.2e2, "damping_tangential": 2.2e2,
    "friction_cell": 0.1, "friction_wall": 0.8, "drag": 0.04,
    "dynamics": "inertial", "friction_length": None,  # the thesis integrates Newton's equations
    "gravity": 1.0,  # the g of the reduced units (3D runs)
}
#: The literal thesis §2.3 growth and division model.
THESIS_GROWTH: dict = {
    "rate": 2 * math.log(2), "split_mean": 4.0, "split_std": 0.3, "split_min": 3.0, "split_max": 5.0,
    "fraction_min": 0.45, "fraction_max": 0.55,
    # the thesis grows without limit: no pressure law (its p_stall and n then act on nothing)
    "pressure_law": "none", "p_stall": 1.0e4, "hill_n": 2.0,
}

#: The length fit (the default until the domain fit replaced it): fitted to the same K-12 frames
#: with all 22 statistics, it matches the lengths better and makes 1.3-1.5 times the real
#: colony's domains (docs/model.md, "Fitting the domains"). Preset ``"k12-lengths"``.
K12_LENGTHS_PHYSICS: dict = {"drag": 2.79, "friction_cell": 0.824, "damping_normal": 155.0, "damping_tangential": 471.0}
K12_LENGTHS_GROWTH: dict = {"split_mean": 6.10, "split_std": 1.11, "split_min": 2.77, "split_max": 9.43,
                            "pressure_law": "none"}

#: Where the fitted default comes from (also in docs/model.md, "Calibration").
FITTED_PROVENANCE = (
    "Fitted on 2026-12-24 with `sessile calibrate` to the bundled E. coli K-12 colony "
    "(src/sessile/data/k12_cellprofiler_frames_86_89.csv, frames 88 and 89 imported with "
    "`sessile import cellprofiler`, N = 356 and 409, d from neighbour spacing), jointly; "
    "fitted: physics.drag, physics.friction_cell, physics.damping_normal, physics.damping_tangential, "
    "growth.split_mean, growth.split_std (split_min/max = max(mean - 3 std, 2.25), mean + 3 std); "
    "statistics: the heaviside and linear mean domain size N/K at c_t 0.8, 0.9, 0.96 (`--statistics "
    "'*_mean_size'`, the domain counts), each normalised by its spread over 3 seeds; optuna TPE "
    "(sampler seed 0), budget 1260 simulations (378 trials x 3 seeds + 126 predictive); chosen: the "
    "trial whose largest error over the 12 domain statistics of both frames was least (1.25x), "
    "values rounded to 3 significant figures; checked on 12 fresh seeds with `sessile simulate` + "
    "`sessile analyze`: every domain count within 0.94-1.17x of frame 89's (0.89-1.21x with the default's "
    "pressure law, growth.pressure_law = 'power', p_stall 1e4, n 4, chosen after the fit). The earlier length fit "
    "(all 22 statistics) is preset 'k12-lengths'. See docs/model.md, 'Calibration'."
)

#: name -> nested overrides applied under a file and explicit overrides.
PRESETS: dict[str, dict] = {
    "default": {},
    "thesis": {"physics": dict(THESIS_PHYSICS), "growth": dict(THESIS_GROWTH)},
    "k12-lengths": {"physics": dict(K12_LENGTHS_PHYSICS), "growth": dict(K12_LENGTHS_GROWTH)},
}


#: Largest seed (run.seed, analysis.seed + repeats - 1): seeds are stored as 64-bit integers.
MAX_SEED = 2**63 - 1


class ConfigError(ValueError):
    """A configuration problem, with a one-line message that names the field or file."""


def _is_numeric(annotation) -> bool:
    """Whether a field's type is (or contains) int or float: ``float``, ``int | None``,
    ``int | Literal["auto"]``, ``list[float]``."""
    if annotation in (int, float):
        return True
    return any(_is_numeric(a) for a in getattr(annotation, "__args__", ()) if a is not type(None))


def _holds_bool(value) -> bool:
    return isinstance(value, bool) or (isinstance(value, (list, tuple)) and any(isinstance(v, bool) for v in value))


class ConfigSection(BaseModel):
    """Base of every TOML table model (of sessile configs and of study files): unknown keys,
    infinities and NaN are errors, assignments are validated, and a boolean is never
    accepted for a numeric field."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False, allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _no_bools_for_numbers(cls, value, info):
        """Strict numbers: TOML's ``true``/``false`` is not 1.0/0.0 (``stiffness = true`` is an
        error naming the field); integers are still accepted for float fields."""
        field = cls.model_fields.get(info.field_name)
        if field is not None and _holds_bool(value) and _is_numeric(field.annotation):
            raise ValueError("expected a number, not a boolean")
        return value


class PhysicsConfig(ConfigSection):
    """Contact law, drag and body properties (thesis eqs 2.1-2.8), reduced units.

    Defaults: drag, friction_cell and the two dampings are **fitted** to the K-12 colony
    (:data:`FITTED_PROVENANCE`); the rest are the §2.3 values. The literal §2.3 values
    are :data:`THESIS_PHYSICS` (preset ``"thesis"``).
    """

    diameter: float = Field(1.0, gt=0, description="cell diameter d [d]")
    density: float = Field(1.0, gt=0, description="mass density rho [rho d^3 / d^3]")
    stiffness: float = Field(2e6, gt=0, description="Hertz stiffness k_n [M g / d^(3/2)] (eq 2.6)")
    damping_normal: float = Field(44.6, ge=0,
        description="normal damping gamma_n [(g/d)^(1/2)] (eq 2.6); fitted to K-12 (thesis: 220)")
    damping_tangential: float = Field(340.0, ge=0,
        description="tangential damping gamma_t [(g/d)^(1/2)] (eq 2.7); fitted to K-12 (thesis: 220)")
    friction_cell: float = Field(0.0297, ge=0,
        description="Coulomb friction coefficient mu_cc, cell-cell; fitted to K-12 (thesis: 0.1)")
    friction_wall: float = Field(
        0.8, ge=0,
        description="Coulomb friction coefficient mu_cw, cell-wall contacts ([walls]; unused without walls)",
    )
    drag: float = Field(4.98, ge=0,
        description="Stokes drag factor beta [(g/d)^(1/2)] (eq 2.8); fitted to K-12 (thesis: 0.04)")
    dynamics: Literal["inertial", "overdamped"] = Field(
        "inertial", description="'inertial': Newton's equations, velocity Verlet (thesis); 'overdamped': "
                                "v = F/(zeta l), omega = T/(zeta l^3/12), no contact damping (docs/model.md)")
    friction_length: float | None = Field(
        None, gt=0, description="overdamped friction per unit length zeta [rho d^2 (g/d)^(1/2)]; default "
                                "drag * density * pi d^2 / 4 (the inertial drag per length of a long rod)")
    gravity: float = Field(
        1.0, ge=0, description="weight factor g_eff [g]: gravity -g_eff m e_z presses 3D cells onto the substrate "
                               "(1 in reduced units; less for buoyancy, 0 for none); unused in 2D")


#: Default Young's modulus of the soft pad, walls.pad_modulus [rho d g] (docs/model.md, "The soft agarose pad").
PAD_MODULUS = 3.0e3


class WallsConfig(ConfigSection):
    """Walls (docs/model.md, "Walls and channels", "3D dynamics"): none, a channel or a well
    (2D and 3D), or a substrate (3D, ``run.dimensions = 3``).

    The walls are centred on the origin, where the seed cells are placed. In 3D every kind
    but "none" lies on the substrate z = 0 (cells pressed onto it by ``physics.gravity``):
    a channel adds the side planes y = -+w/2, a well the inside of the vertical cylinder of
    radius R; ``top`` (3D only) adds the confining plane z = h to any of the three.
    Cell-wall contacts use the Hertz law of the cells with mu_cw = ``physics.friction_wall``.
    ``pad`` (3D only, instead of ``top``) lays a soft agarose pad on the colony: its lower
    surface is the plane z = ``pad_height``, pressing on cells pushed into it with the Hertz
    stiffness of a sphere on an elastic half-space of Young's modulus ``pad_modulus``
    (docs/model.md, "The soft agarose pad").
    """

    kind: Literal["none", "channel", "well", "substrate"] = Field(
        "none", description="'none'; 'channel': walls y = -width/2 and y = +width/2, open at both ends along x; "
                            "'well': a circular wall of the given radius; 'substrate' (3D): the plane z = 0, "
                            "cells pressed onto it by physics.gravity")
    width: float | None = Field(None, gt=0, description="channel width w [d] (kind = 'channel')")
    length: float | None = Field(
        None, gt=0, description="channel length L [d]: cells whose centre leaves |x| > L/2 are removed and "
                                "their exit time recorded; default: endless (kind = 'channel')")
    radius: float | None = Field(None, gt=0, description="well radius R [d] (kind = 'well')")
    top: float | None = Field(
        None, gt=0, description="height h [d] of a confining top plane z = h (an agar overlay; a Hertzian wall "
                                "with the cells' stiffness), above one diameter (3D: kind = 'substrate', "
                                "'channel' or 'well')")
    pad: bool = Field(
        False, description="lay a soft agarose pad on the colony: a restoring Hertz force on cells pushed above "
                           "the first layer (3D: kind = 'substrate', 'channel' or 'well'; not with top)")
    pad_modulus: float = Field(
        PAD_MODULUS, gt=0, description="Young's modulus E_p of the pad [rho d g] (reduced pressure; 1 rho d g = "
                                       "9.81 mPa for d = 1 um, rho = 1000 kg/m^3 and the real g); docs/model.md, "
                                       "'The soft agarose pad'")
    pad_height: float = Field(
        1.0, gt=0, description="height h [d] of the pad's lower surface z = h: one diameter, the pad lies on the "
                               "monolayer (at least physics.diameter)")
    pad_friction: float | None = Field(
        None, ge=0, description="Coulomb coefficient of cell-pad contacts; default physics.friction_wall (mu_cw)")

    @model_validator(mode="after")
    def _fields(self):
        if self.kind == "channel" and self.width is None:
            raise ValueError("kind = 'channel' needs width = w (the distance of the two walls, in d)")
        if self.kind == "well" and self.radius is None:
            raise ValueError("kind = 'well' needs radius = R (in d)")
        for name, kinds in (("width", ("channel",)), ("length", ("channel",)), ("radius", ("well",)),
                            ("top", ("substrate", "channel", "well"))):
            if getattr(self, name) is not None and self.kind not in kinds:
                allowed = " or ".join(f"'{k}'" for k in kinds)
                raise ValueError(f"{name} = {getattr(self, name):g} is for kind = {allowed}, not "
                                 f"kind = '{self.kind}'")
        if self.pad and self.kind == "none":
            raise ValueError("pad = true is for kind = 'substrate', 'channel' or 'well', not kind = 'none' (the pad "
                             "lies on a colony on the substrate)")
        if self.pad and self.top is not None:
            raise ValueError(f"pad = true with top = {self.top:g}: the pad is the colony's top surface; set one "
                             "of them (pad_height for the pad's height)")
        return self


class GrowthConfig(ConfigSection):
    """Exponential elongation and division (thesis eq 2.4, §2.1).

    Defaults: split_mean and split_std are **fitted** to the K-12 colony, with the
    truncation [split_min, split_max] = [mean - 3 std, mean + 3 std]
    (:data:`FITTED_PROVENANCE`); the rate and daughter fractions are the §2.3 values
    (:data:`THESIS_GROWTH`, preset ``"thesis"``: 4, 0.3, [3, 5]). Growth is limited by
    pressure (``pressure_law = "power"``, f = 1 - (p/p_stall)^4, p_stall = 10^4): small colonies
    grow as without a law, the core of a large 2D colony stalls (docs/model.md, "Choosing the
    default's growth law"); the thesis and ``k12-lengths`` presets grow without a law.
    """

    rate: float = Field(2 * math.log(2), gt=0, description="growth rate alpha, dl/dt = alpha l [(g/d)^(1/2)]")
    split_mean: float = Field(6.27, gt=0, description="mean division length <l_split> [d]; fitted to K-12 (thesis: 4)")
    split_std: float = Field(1.35, ge=0,
        description="standard deviation sigma_l of the division length [d]; fitted to K-12 (thesis: 0.3)")
    split_min: float = Field(2.25, gt=0,
        description="lower truncation of the division-length Gaussian [d]; max(split_mean - 3 split_std, 2.25) "
                    "(thesis: 3)")
    split_max: float = Field(10.32, gt=0,
        description="upper truncation of the division-length Gaussian [d]; split_mean + 3 split_std (thesis: 5)")
    fraction_min: float = Field(0.45, gt=0, lt=1, description="lower bound of the daughter fraction p")
    fraction_max: float = Field(0.55, gt=0, lt=1, description="upper bound of the daughter fraction p")
    pressure_law: Literal["none", "linear", "exponential", "hill", "power"] = Field(
        "power", description="pressure-limited growth alpha(p) = alpha f(p / p_stall), p the cell's contact "
                            "pressure: 'none' (f = 1), 'linear' (1 - x, clipped at 0), 'exponential' (exp(-x)), "
                            "'hill' (1 / (1 + x^n)), 'power' (1 - x^n, clipped at 0; the default, n = 4); docs/model.md, 'Pressure-limited growth'")
    p_stall: float = Field(
        1.0e4, gt=0, description="stall pressure p_stall of the pressure law [rho d^2 g in 2D, rho d g in 3D]; "
                                 "the default stalls a 2D colony's core and lets it grow to 10^6 cells; it is above "
                                 "a 3D colony's own pressures; unused with pressure_law = 'none'")
    hill_n: float = Field(4.0, gt=0, le=64, description="exponent n of the 'hill' and 'power' pressure laws")

    @model_validator(mode="after")
    def _ranges(self):
        if self.split_min > self.split_max:
            raise ValueError(f"split_min ({self.split_min}) must not exceed split_max ({self.split_max})")
        if not self.split_min <= self.split_mean <= self.split_max:
            raise ValueError(f"split_mean ({self.split_mean}) must lie in [split_min, split_max]")
        if self.fraction_min > self.fraction_max:
            raise ValueError(f"fraction_min ({self.fraction_min}) must not exceed fraction_max ({self.fraction_max})")
        return self


class NutrientConfig(ConfigSection):
    """A diffusing nutrient with Monod growth (docs/model.md, "Nutrient-limited growth"); off
    by default and in every preset.

    Concentrations are in units of the reservoir's c0. The field c lives on a square grid in
    the plane of the colony (3D: the substrate plane, each cell taking up from the column
    below it), centred on the origin, with c = c0 on its edge (the reservoir), and obeys
    dc/dt = D lap c - q phi c / (K + c), phi the cells' area fraction at a node (3D: their
    volume per area [d]). Each cell grows at alpha c / (K + c), times the pressure law's factor.
    The penetration depth of the nutrient into a packed layer is lambda = sqrt(D c0 / q) [d].
    """

    kind: Literal["none", "monod"] = Field(
        "none", description="'none': growth is not nutrient-limited; 'monod': alpha(c) = alpha c / (K + c) with "
                            "c the nutrient field at the cell's centre")
    half_saturation: float = Field(0.1, gt=0, description="half-saturation concentration K [c0] of the Monod law")
    diffusion: float = Field(
        1000.0, gt=0, description="diffusion coefficient D [d^2 / sqrt(d/g)] (a reduced value: docs/model.md)")
    uptake: float = Field(
        20.0, gt=0, description="uptake rate q [c0 / sqrt(d/g)] per unit area fraction of cells (3D: per d of "
                                "cell volume per area) at saturation")
    spacing: float = Field(1.0, gt=0, description="grid spacing h [d]; at most half the penetration depth "
                                                  "sqrt(D / q)")
    box: float = Field(256.0, gt=0, description="side L [d] of the square grid centred on the origin, whose edge "
                                                "is the reservoir c = c0 (rounded up to whole spacings)")
    every: int = Field(10, ge=1, description="the field is advanced (and each cell's Monod factor updated) every "
                                             "this many steps of run.dt")
    substeps: int | Literal["auto"] = Field(
        "auto", description="explicit diffusion steps per update, each of every * run.dt / substeps; 'auto': the "
                            "fewest with every * run.dt / substeps <= h^2 / (4 D) (the FTCS stability limit)")

    @model_validator(mode="after")
    def _resolution(self):
        if isinstance(self.substeps, int) and self.substeps < 1:
            raise ValueError(f"substeps must be >= 1 or 'auto', got {self.substeps}")
        depth = math.sqrt(self.diffusion / self.uptake)
        if self.kind != "none" and self.spacing > 0.5 * depth:
            raise ValueError(f"spacing = {self.spacing:g} d is too coarse for the penetration depth sqrt(diffusion / "
                             f"uptake) = {depth:.3g} d: the growing rim needs at least two grid points across it "
                             f"(spacing <= {0.5 * depth:.3g})")
        if self.kind != "none" and self.box < 4.0 * self.spacing:
            raise ValueError(f"box = {self.box:g} d must span at least 4 grid spacings (spacing = {self.spacing:g})")
        return self


class SeedConfig(ConfigSection):
    """Initial configuration (thesis §3.2)."""

    kind: Literal["two", "one", "file"] = Field("two", description="two random cells, one cell, or from a file")
    length: float = Field(3.0, gt=0, description="seed cell length l_initial [d]")
    separation_min: float = Field(1.5, ge=0, description="minimum centre distance of the two seeds [d]")
    separation_max: float = Field(3.0, gt=0, description="maximum centre distance of the two seeds [d]")
    file: str | None = Field(None, description="sessile HDF5 file to start from (kind = 'file'); its last frame")

    @model_validator(mode="after")
    def _ranges(self):
        if self.separation_min > self.separation_max:
            raise ValueError(
                f"separation_min ({self.separation_min}) must not exceed separation_max ({self.separation_max})")
        if self.kind == "file" and not self.file:
            raise ValueError("kind = 'file' needs 'file' set to a sessile trajectory")
        return self


class RunConfig(ConfigSection):
    """Integration, neighbour list, stopping and output."""

    dt: float = Field(1e-3, gt=0, description="time step tau [(d/g)^(1/2)]")
    substeps: int | Literal["auto"] = Field(
        "auto", description="integration sub-steps per step: an integer >= 1 (1 = the thesis's literal scheme), "
                            "or 'auto': split a step when dt * omega_max exceeds 1.5 (docs/model.md)")
    seed: int = Field(0, ge=0, le=MAX_SEED, description="seed of the random number generator (a 64-bit integer)")
    until_time: float | None = Field(None, gt=0, description="stop at this simulated time")
    until_cells: int | None = Field(4096, gt=0, description="stop when the colony has at least this many cells")
    max_steps: int | None = Field(None, gt=0, description="stop after this many steps")
    frame_interval: float = Field(0.25, gt=0, description="simulated time between trajectory frames")
    skin: float = Field(0.8, gt=0, description="Verlet-list skin [d]")
    max_overlap: float = Field(0.5, gt=0, description="overlap (in d) above which the run is stopped as a blow-up")
    threads: int | None = Field(None, ge=1, description="numba threads; default: all cores")
    backend: Literal["cpu", "cuda", "auto"] = Field("cpu", description="compute backend")
    dimensions: Literal[2, 3] = Field(
        2, description="2: rods in the plane; 3: rods in space, on [walls] kind = 'substrate', 'channel' or "
                       "'well' (docs/model.md, '3D dynamics'; CPU backend, inertial dynamics)")

    @model_validator(mode="after")
    def _substeps(self):
        if isinstance(self.substeps, int) and self.substeps < 1:
            raise ValueError(f"substeps must be >= 1 or 'auto', got {self.substeps}")
        return self


class AnalysisConfig(ConfigSection):
    """Microdomain analysis (thesis chapter 4, MODEL-NOTES "Analysis definitions")."""

    contact_distance: float = Field(1.2, gt=0, description="contact threshold delta_t on the axis distance [d]")
    mappings: list[str] = Field(["heaviside", "signum", "linear"], description="contact-angle mappings to run")
    ct: list[float] = Field([0.96], description="threshold contact angles c_t in [0, 1]")
    repeats: int = Field(10, ge=1, description="community-detection repeats with distinct seeds")
    algorithm: Literal["leiden", "louvain"] = Field("leiden", description="optimiser for the signed objective")
    linear_exponent: float = Field(1.0, gt=0, description="exponent n of the polynomial mapping (eq 4.5)")
    sigmoid_steepness: float = Field(50.0, gt=0, description="steepness a of the sigmoid mapping (eq A.2)")
    bulk_margin: float | None = Field(
        None, ge=0, description="bulk particles lie this far inside the colony edge [d]; default 2 <l_split>")
    seed: int = Field(0, ge=0, le=MAX_SEED, description="base seed; repeat r uses seed + r (a 64-bit integer)")
    resamples: int = Field(
        0, ge=0, description="resampled-network test (thesis §5.6): number of angle permutations per mapping "
                             "and c_t, compared with a one-way ANOVA on domain sizes; 0 = off")

    @model_validator(mode="after")
    def _ct(self):
        if self.seed + self.repeats - 1 > MAX_SEED:
            raise ValueError(f"seed + repeats - 1 must be at most {MAX_SEED} (64-bit seeds), got seed = {self.seed} "
                             f"with repeats = {self.repeats}")
        for c in self.ct:
            if not 0.0 <= c <= 1.0:
                raise ValueError(f"ct values must lie in [0, 1], got {c}")
        return self


class Config(ConfigSection):
    """The whole configuration of a sessile run, as read from TOML."""

    physics: PhysicsConfig = PhysicsConfig()
    growth: GrowthConfig = GrowthConfig()
    seed: SeedConfig = SeedConfig()
    run: RunConfig = RunConfig()
    analysis: AnalysisConfig = AnalysisConfig()
    walls: WallsConfig = WallsConfig()
    nutrient: NutrientConfig = NutrientConfig()

    def engine_physics(self):
        """What a backend is configured with (its ``physics`` argument): the fields of
        :class:`PhysicsConfig` as attributes (``dynamics`` and ``gravity`` among them) plus
        ``walls``, this config's :class:`WallsConfig`. A backend that cannot honour the walls or the
        dynamics refuses them with one :class:`~sessile.errors.InputError` line."""
        from types import SimpleNamespace

        from .physics.growth import PRESSURE_LAWS

        g = self.growth
        growth_law = (PRESSURE_LAWS[g.pressure_law], float(g.p_stall), float(g.hill_n))
        return SimpleNamespace(**self.physics.model_dump(), walls=self.walls.model_copy(), growth_law=growth_law)

    @classmethod
    def preset(cls, name: str = "default", overrides: dict | None = None) -> "Config":
        """The configuration of preset ``name`` (see :func:`preset_config`)."""
        return preset_config(name, overrides)

    def to_json(self) -> str:
        return self.model_dump_json()

    @classmethod
    def from_json(cls, text: str) -> "Config":
        return cls.model_validate(json.loads(text))


def format_validation_error(err: ValidationError, source: str = "config") -> str:
    """One line naming each offending field, e.g. ``physics.stiffness: Input should be greater than 0 (got -1)``."""
    parts = []
    errors = err.errors()
    for e in errors[:3]:
        loc = ".".join(str(p) for p in e["loc"]) or "(top level)"
        msg = e["msg"]
        if e["type"] == "extra_forbidden":
            msg = "unknown key"
        elif e["type"] == "value_error" and msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        got = e.get("input")
        got_s = "" if isinstance(got, dict) else f" (got {clip_value(repr(got))})"
        parts.append(f"{loc}: {msg}{got_s}")
    more = f" (and {len(errors) - 3} more)" if len(errors) > 3 else ""
    return f"{source}: invalid configuration: " + "; ".join(parts) + more


#: Longest value (characters) an error message quotes; longer ones are cut with "...".
MESSAGE_VALUE_LIMIT = 80


def clip_value(value, limit: int = MESSAGE_VALUE_LIMIT) -> str:
    """``value`` as one line of at most ``limit`` characters (a 10 MB string is never echoed)."""
    text = " ".join(str(value).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def preset_overrides(name: str, source: str = "preset") -> dict:
    """A deep copy of the nested overrides of preset ``name``; :class:`ConfigError` if unknown."""
    if not isinstance(name, str) or name.strip().lower() not in PRESETS:
        raise ConfigError(f"{source}: unknown preset {clip_value(repr(name))}; valid presets: {', '.join(sorted(PRESETS))}")
    return {k: dict(v) for k, v in PRESETS[name.strip().lower()].items()}


def preset_config(name: str = "default", overrides: dict | None = None) -> Config:
    """The :class:`Config` of preset ``name`` (``"default"`` or ``"thesis"``), plus nested ``overrides``.

    ``preset_config("thesis")`` gives the literal §2.3 model; tests of §2.3 physics use it.
    """
    return load_config(None, overrides, preset=name)


def _merge(data: dict, overrides: dict, source: str) -> None:
    for section, values in overrides.items():
        if isinstance(values, dict) and isinstance(data.get(section, {}), dict):
            data.setdefault(section, {}).update(values)
        elif section in data and isinstance(values, dict):
            raise ConfigError(f"{source}: '{section}' must be a table")
        else:  # not a table: the validator names the field
            data[section] = values


def read_toml(path, what: str = "config", error=None) -> dict:
    """The table of a TOML file; every problem (missing, a folder, not UTF-8, unreadable,
    not TOML) raises ``error`` (default :class:`ConfigError`) with one line naming the
    file and saying it should be a sessile ``what`` file."""
    error = ConfigError if error is None else error
    p = Path(path)
    try:
        text = p.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise error(f"{p}: {what} file not found") from None
    except IsADirectoryError:
        raise error(f"{p}: is a folder, not a TOML {what} file") from None
    except UnicodeDecodeError as exc:
        raise error(f"{p}: not a UTF-8 text (TOML) file (byte {exc.start}); give a sessile TOML {what}") from None
    except OSError as exc:
        raise error(f"{p}: cannot read the {what} file ({exc.strerror or exc})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{p}: not valid TOML: {clip_value(exc)}") from None


def load_config(path: str | Path | None = None, overrides: dict | None = None,
                preset: str | None = None) -> Config:
    """Load a TOML config (or the defaults when ``path`` is None) and apply nested ``overrides``.

    ``preset`` (``"default"`` or ``"thesis"``, :data:`PRESETS`) is applied first, under
    the file and the overrides. None means the file's top-level ``preset = "..."`` if it
    has one, else ``"default"``; a given ``preset`` wins over the file's.

    Raises :class:`ConfigError` with a one-line message naming the file or field.
    """
    file_data: dict = {}
    source = "config"
    if path is not None:
        source = str(Path(path))
        file_data = read_toml(path, "config", ConfigError)
    file_preset = file_data.pop("preset", None)
    if file_preset is not None and not isinstance(file_preset, str):
        raise ConfigError(f"{source}: preset: expected a preset name, got {clip_value(repr(file_preset))}")
    name = preset if preset is not None else (file_preset if file_preset is not None else "default")
    data = preset_overrides(name, "preset" if preset is not None else f"{source}: preset")
    _merge(data, file_data, source)
    _merge(data, overrides or {}, source)
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, source)) from None


def dump_toml(config: Config) -> str:
    """The configuration as TOML text (None values are left out, meaning 'not set')."""
    def clean(d):
        return {k: clean(v) if isinstance(v, dict) else v for k, v in d.items() if v is not None}
    return tomli_w.dumps(clean(config.model_dump()))
