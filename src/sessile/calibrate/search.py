"""The calibration search: fitted parameters and their ranges, candidate configs, the
per-seed simulation task, the trial store, and the optuna TPE loop.

**Budget.** ``budget`` counts simulations (:func:`plan`): ``predictive`` of them are
posterior-predictive draws of one seed each (after the search; :mod:`.inference`), and
the search runs ``(budget - predictive) // seeds`` trials (candidates), each an
ensemble of ``seeds`` colonies with seeds ``run.seed + k`` (the same seeds for every
candidate: common random numbers). One simulation grows one
colony through every real colony's N in turn (a snapshot is taken at each), so fitting
several real colonies costs no more simulations. Trials already in the store count
towards the budget, so re-running a finished calibration simulates nothing.

**Output folder.** ``DIR/calibration.json`` marks a folder as a calibration: an
existing folder is used only when it is empty or holds that marker (or the
``trials/`` and ``trials.csv`` of a calibration written before the marker existed),
so a calibration never writes into a folder of something else. One driver at a time
holds the folder (:class:`~sessile.io.safe.WriterLock` on the marker). Every input is
checked before anything is written: a refusal leaves ``DIR`` as it was.

**Trial store.** Each finished trial is one JSON file ``DIR/trials/<key>.json``,
written to a temporary name and moved into place with :func:`os.replace` (atomic).
The key is a hash of the candidate's full config, the target N, the seeds, the
statistic settings and the package version. On start, every stored trial whose key
the current settings reproduce from its parameters is added to the optuna study
(``study.add_trial``, in the order of the trial numbers) and its distance recomputed
against the current real colonies; a candidate whose key is already stored is not
simulated again, and no key is counted twice (a candidate the sampler proposes again
is told to optuna but takes no budget). A record that is not valid JSON, or valid JSON
of the wrong shape (missing statistics, seeds, targets, a config that does not
reproduce its key), is reported on the log, moved aside to ``<key>.damaged`` and
recomputed: its candidate is asked again first when its parameters are readable.

**Resume.** The sampler of trial number i is a fresh TPE sampler seeded from
(``sampler_seed``, i), so a proposal depends only on the seed, its number and the
trials before it. With one candidate in flight at a time (``workers == seeds``; see
"Parallelism"), a run that is killed and run again proposes exactly the candidates of
an uninterrupted run (the same trial keys in the same order). With several in flight the history depends on which
ensemble finishes first, so a resumed run (like a second uninterrupted one) may take
other candidates; it still ends with ``budget // seeds`` distinct trials.

**Parallelism.** Each (candidate, seed) is one task on the study executor
(:func:`sessile.study.executor.open_executor`: a local process pool or dask). With W
workers and K seeds, ceil(W/K) candidates are kept in flight (one more when K does
not divide W), asked from and told to optuna as their ensembles finish. TPE uses
``constant_liar`` so that candidates in flight repel new ones. With one candidate in
flight at a time the sequence is reproducible from the sampler seed.

**Failures.** A candidate whose config is invalid, or one whose simulation blows up
(:class:`~sessile.errors.BlowUpError`) or does not reach N within a step cap, is a
failed trial: state FAIL, distance inf, recorded in the store and trials.csv.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import math
import os
import time
import warnings
from concurrent.futures import FIRST_COMPLETED, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict

from .. import __version__
from ..config import Config, ConfigError, GrowthConfig, PhysicsConfig
from ..errors import BlowUpError, InputError, SessileError
from .statistics import DEFAULT_CTS, HIST_BINS, colony_statistics, distance, statistic_names

__all__ = [
    "FitParameter", "DEFAULT_RANGES", "SPLIT_MIN_FLOOR", "parse_fit", "candidate_config", "trial_key", "plan",
    "plan_line", "check_prior", "select_statistics",
    "simulate_statistics", "TrialStore", "record_shape_problem", "record_problem", "Calibration", "calibrate",
    "read_real",
]

log = logging.getLogger(__name__)

#: Default search ranges (low, high, log scale) of the commonly fitted fields.
DEFAULT_RANGES: dict[str, tuple[float, float, bool]] = {
    "physics.drag": (0.05, 20.0, True),
    "physics.friction_cell": (0.0, 1.0, False),
    "physics.damping_normal": (10.0, 2e4, True),
    "physics.damping_tangential": (10.0, 2e4, True),
    "physics.stiffness": (2e5, 2e7, True),
    "growth.rate": (0.5, 3.0, False),
    "growth.split_mean": (3.0, 7.5, False),
    "growth.split_std": (0.05, 1.5, False),
    "growth.split_min": (2.2, 5.0, False),
    "growth.split_max": (4.0, 10.0, False),
    "growth.fraction_min": (0.3, 0.5, False),
    "growth.fraction_max": (0.5, 0.7, False),
}
#: When split_mean or split_std is fitted (and split_min/split_max are not), the
#: truncation follows: [max(mean - 3 std, SPLIT_MIN_FLOOR), mean + 3 std]. 2.25 d keeps
#: a daughter (fraction >= 0.45) at least one diameter long (sessile.checks refuses less).
SPLIT_MIN_FLOOR = 2.25

_SECTIONS = {"physics": PhysicsConfig, "growth": GrowthConfig}
_NOT_FITTABLE = {"physics.diameter", "physics.density"}


@dataclass(frozen=True)
class FitParameter:
    """One fitted config field ``section.name`` searched over [low, high] (log scale if ``log``)."""

    section: str
    name: str
    low: float
    high: float
    log: bool = False

    @property
    def key(self) -> str:
        return f"{self.section}.{self.name}"


def _resolve_field(name: str) -> str:
    name = name.strip()
    if not name:
        raise InputError("--fit: empty field name")
    if "." in name:
        section, _, short = name.partition(".")
        if section not in _SECTIONS or short not in _SECTIONS[section].model_fields:
            raise InputError(f"--fit: unknown field {name!r}; fit a numeric physics or growth field")
        full = name
    else:
        found = [s for s, model in _SECTIONS.items() if name in model.model_fields]
        if not found:
            raise InputError(f"--fit: unknown field {name!r}; fit a numeric physics or growth field "
                             f"(e.g. drag, split_mean, split_std, friction_cell)")
        full = f"{found[0]}.{name}"
    section, _, short = full.partition(".")
    ann = _SECTIONS[section].model_fields[short].annotation
    if ann not in (float, int) or full in _NOT_FITTABLE:
        raise InputError(f"--fit: field {full!r} cannot be fitted (not a free numeric model parameter)")
    return full


def _number(text: str, what: str) -> float:
    from ..checks import finite_number

    return finite_number(text, "--range", what)


_BOUND_WORDS = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}


def _field_limit_problem(key: str, value: float) -> str | None:
    """Why ``value`` breaks the pydantic constraints (gt, ge, lt, le) of config field ``key``
    (e.g. "must be < 1"), or None. The value is validated against the field itself, so the
    limits are the config's own."""
    from typing import Annotated

    from pydantic import TypeAdapter, ValidationError

    section, _, name = key.partition(".")
    info = _SECTIONS[section].model_fields[name]
    if not info.metadata:
        return None
    try:
        TypeAdapter(Annotated[(info.annotation, *info.metadata)]).validate_python(value)
    except ValidationError as exc:
        err = exc.errors()[0]
        ctx = err.get("ctx") or {}
        for word, symbol in _BOUND_WORDS.items():
            if err["type"] == word:
                bound = next(iter(ctx.values()))
                return f"must be {symbol} {bound:g} (the config field's limit)"
        return f"is not a valid {key}: {err['msg']}"
    return None


def _division_floor(key: str, keys: list[str], diameter: float) -> tuple[float, str] | None:
    """The least physical value of a division length (growth.split_*) [d], and why, or None.

    A mother of length L splits into daughters of at least min(fraction_min, 1 - fraction_max) L
    <= L/2, and sessile.checks refuses a daughter shorter than one diameter, so no run
    divides below 2 d. When the truncation follows a fitted split_mean (split_min and
    split_max not fitted), SPLIT_MIN_FLOOR <= split_min <= split_mean, so SPLIT_MIN_FLOOR
    is the floor of split_mean.
    """
    if key not in ("growth.split_mean", "growth.split_min", "growth.split_max"):
        return None
    follows = not {"growth.split_min", "growth.split_max"} & set(keys)
    if key == "growth.split_mean" and follows:
        return SPLIT_MIN_FLOOR, (f"the fitted truncation puts growth.split_min at >= {SPLIT_MIN_FLOOR:g} d "
                                 "(SPLIT_MIN_FLOOR), which split_mean may not be below")
    return 2.0 * diameter, (f"a cell dividing shorter than 2 physics.diameter ({2.0 * diameter:g} d) "
                            "has a daughter shorter than one diameter")


def parse_fit(fit, ranges=(), *, diameter: float = 1.0) -> list[FitParameter]:
    """Fitted parameters from ``--fit drag,split_mean`` and ``--range drag=0.1:20`` items.

    A range ``low:high`` may end in ``:log`` (or ``:lin``) to choose the scale; the
    default scale is the default range's (log for drag and the dampings). Both ends of
    every range must satisfy the config field's own limits (its pydantic constraints,
    e.g. 0 < fraction_min < 1) and, for the division lengths, the physical floor of
    :func:`_division_floor` (``diameter``: physics.diameter [d]); a field may be given
    one range only. Breaking any of these raises :class:`InputError`.
    """
    names = fit.split(",") if isinstance(fit, str) else list(fit)
    keys = [_resolve_field(n) for n in names]
    if len(set(keys)) != len(keys):
        raise InputError(f"--fit: a field is named twice in {fit!r}")
    given: dict[str, tuple[float, float, bool | None]] = {}
    given_text: dict[str, str] = {}
    for item in ranges or ():
        for part in str(item).split(","):
            if not part.strip():
                continue
            if "=" not in part:
                raise InputError(f"--range: expected field=low:high, got {part!r}")
            name, _, spec = part.partition("=")
            key = _resolve_field(name)
            if key not in keys:
                raise InputError(f"--range: {name.strip()!r} is not among the fitted fields ({', '.join(keys)})")
            bits = spec.strip().split(":")
            scale = None
            if len(bits) == 3 and bits[2] in ("log", "lin"):
                scale = bits[2] == "log"
                bits = bits[:2]
            if len(bits) != 2:
                raise InputError(f"--range: expected {name.strip()}=low:high, got {part.strip()!r}")
            lo, hi = _number(bits[0], f"{key} low"), _number(bits[1], f"{key} high")
            if not lo < hi:
                raise InputError(f"--range: {key} low {lo:g} must be below high {hi:g}")
            if key in given:
                raise InputError(f"--range: {key} is given twice ({given_text[key]!r} and {part.strip()!r}); "
                                 "give one range per field")
            given[key] = (lo, hi, scale)
            given_text[key] = part.strip()
    out = []
    for key in keys:
        d_lo, d_hi, d_log = DEFAULT_RANGES.get(key, (None, None, False))
        lo, hi, scale = given.get(key, (d_lo, d_hi, None))
        if lo is None:
            raise InputError(f"--range: {key} has no default range; give --range {key.split('.')[1]}=low:high")
        use_log = d_log if scale is None else scale
        for end, value in (("low", lo), ("high", hi)):
            problem = _field_limit_problem(key, value)
            if problem is not None:
                raise InputError(f"--range: {key} {end} {value:g} {problem}")
        floor = _division_floor(key, keys, diameter)
        if floor is not None and lo < floor[0]:
            raise InputError(f"--range: {key} low {lo:g} must be >= {floor[0]:g}: {floor[1]}")
        if use_log and lo <= 0:
            raise InputError(f"--range: {key} low {lo:g} must be > 0 on a log scale")
        section, _, name = key.partition(".")
        out.append(FitParameter(section, name, float(lo), float(hi), bool(use_log)))
    return out


def candidate_config(base: Config, params: dict[str, float]) -> Config:
    """``base`` with the fitted ``params`` (``"section.name"`` -> value) set.

    If split_mean or split_std is fitted and split_min/split_max are not, the
    truncation becomes [max(mean - 3 std, SPLIT_MIN_FLOOR), mean + 3 std].
    Raises :class:`ConfigError` if the result is not a valid config.
    """
    data = base.model_dump()
    for key, value in params.items():
        section, _, name = key.partition(".")
        data[section][name] = value
    if ({"growth.split_mean", "growth.split_std"} & set(params)
            and not {"growth.split_min", "growth.split_max"} & set(params)):
        g = data["growth"]
        g["split_min"] = max(g["split_mean"] - 3.0 * g["split_std"], SPLIT_MIN_FLOOR)
        g["split_max"] = g["split_mean"] + 3.0 * g["split_std"]
    from pydantic import ValidationError

    from ..config import format_validation_error
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, "candidate")) from None


def _config_identity(cfg: Config) -> dict:
    d = json.loads(cfg.model_dump_json())
    d["run"].pop("threads", None)
    d["run"].pop("seed", None)  # the seeds are part of the key separately
    d.pop("analysis", None)
    return d


def trial_key(cfg: Config, targets, seeds, settings: dict) -> str:
    """Hash (16 hex digits) of the candidate config, target N, seeds, statistic settings, package version."""
    payload = json.dumps({"config": _config_identity(cfg), "targets": sorted(int(n) for n in targets),
                          "seeds": [int(s) for s in seeds], "settings": settings, "version": __version__},
                         sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def _step_cap(cfg: Config, n: int) -> int:
    """Steps allowed to grow from the seeds to N: three times the exponential-growth time."""
    doubling = math.log(2) / cfg.growth.rate
    t = max(math.log2(max(n, 2) / 2.0), 1.0) * doubling
    return int(3.0 * t / cfg.run.dt) + 2000


def simulate_statistics(config_json: str, targets: list[int], seed: int, settings: dict) -> dict:
    """Task run on a worker: grow one colony (``run.seed = seed``) through each target N
    and return its statistics and histograms at each, or a failure record.

    Returns ``{"state": "ok", "seed", "results": {str(N): {"n", "t", "stats", "hist"}},
    "substeps", "wall"}`` or ``{"state": "fail", "seed", "error"}``.
    """
    from ..simulation import Simulation

    start = time.perf_counter()
    logging.getLogger("sessile").setLevel(logging.ERROR)  # a worker's stability notes would flood the terminal
    try:
        cfg = Config.from_json(config_json)
        cfg.run.seed = int(seed)
        cfg.run.threads = 1
        sim = Simulation(cfg)
        results = {}
        for n in sorted(set(int(v) for v in targets)):
            sim.run(until_cells=n, steps=max(1, _step_cap(cfg, n) - sim.step), progress=False)
            if sim.n < n:
                return {"state": "fail", "seed": int(seed),
                        "error": f"did not reach N = {n} within {_step_cap(cfg, n)} steps (N = {sim.n})"}
            col = sim.colony()
            stats, hist = colony_statistics(col, settings["cts"], linear_repeats=settings["linear_repeats"],
                                            seed=int(seed), contact_distance=settings["contact_distance"],
                                            with_histograms=True)
            results[str(n)] = {"n": int(col.n), "t": float(col.t), "stats": stats, "hist": hist}
        return {"state": "ok", "seed": int(seed), "results": results, "substeps": float(sim.mean_substeps),
                "wall": time.perf_counter() - start}
    except (BlowUpError, SessileError, ValueError) as exc:
        return {"state": "fail", "seed": int(seed), "error": f"{type(exc).__name__}: {exc}"}


class _Shape(BaseModel):
    model_config = ConfigDict(strict=True, extra="allow")


class _Snapshot(_Shape):
    """One seed's colony at one target N: cells, time [sqrt(d/g)], statistics, histogram counts."""

    n: int
    t: float
    stats: dict[str, float]
    hist: dict[str, list[int]]


class _SeedResult(_Shape):
    seed: int
    results: dict[str, _Snapshot]
    substeps: float
    wall: float


class _Record(_Shape):
    """The shape of ``trials/<key>.json`` (what :func:`calibrate` writes)."""

    key: str
    state: Literal["ok", "fail"]
    params: dict[str, float]
    number: int | None = None
    created: float = 0.0
    seeds_results: list[_SeedResult] = []
    config: dict | None = None
    error: str = ""


def record_shape_problem(record) -> str | None:
    """Why ``record`` (a parsed trial JSON) does not have the shape of a trial record, or None.

    Checked strictly (a statistic must be a number, not a string); the content against a
    calibration's targets and seeds is checked by :func:`record_problem`.
    """
    from pydantic import ValidationError

    try:
        _Record.model_validate(record)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"]) or "the record"
        return f"{where}: {err['msg']}"
    return None


def record_problem(record: dict, targets, names, seeds, settings) -> str | None:
    """Why a trial record (of the shape :func:`record_shape_problem` checks) whose parameters
    reproduce its key cannot be used by the calibration of ``targets`` (N), statistic
    ``names``, ``seeds`` and statistic ``settings``, or None."""
    if record["state"] != "ok":
        return None
    results = record.get("seeds_results", [])
    if sorted(r["seed"] for r in results) != sorted(int(s) for s in seeds):
        return f"seeds {[r['seed'] for r in results]} where {list(seeds)} were run"
    for r in results:
        for n in targets:
            snap = r["results"].get(str(n))
            if snap is None:
                return f"seed {r['seed']} has no result at N = {n}"
            missing = [name for name in names if name not in snap["stats"]]
            if missing:
                return f"seed {r['seed']} at N = {n} lacks statistic {missing[0]!r}"
            for h, edges in HIST_BINS.items():
                if len(snap["hist"].get(h, ())) != len(edges) - 1:
                    return f"seed {r['seed']} at N = {n} lacks the {h!r} histogram"
    if not isinstance(record.get("config"), dict):
        return "a finished trial without its config"
    try:
        cfg = Config.model_validate(record["config"])
    except Exception as exc:  # any validation failure of a stored config means a damaged record
        return f"its config is not valid ({type(exc).__name__})"
    if trial_key(cfg, targets, seeds, settings) != record["key"]:
        return "its config does not reproduce its key"
    return None


class TrialStore:
    """Finished trials as JSON files under ``root/<folder>/`` (``trials/``; the
    posterior-predictive simulations use ``predictive/``), each written atomically.

    A file that is not JSON, or JSON that is not a trial record (:func:`record_shape_problem`),
    is *damaged*: :meth:`get` and :meth:`all` report it on the log, move it aside to
    ``<key>.damaged`` and keep what could be read of it in :attr:`damaged` ((key, parsed JSON
    or None) pairs), so that the caller can recompute its candidate.
    """

    def __init__(self, root, folder: str = "trials"):
        self.dir = Path(root) / folder
        self.dir.mkdir(parents=True, exist_ok=True)
        self.damaged: list[tuple[str, object]] = []

    def path(self, key: str) -> Path:
        return self.dir / f"{key}.json"

    def clean_temporaries(self) -> int:
        """Remove the ``.<key>.json.<pid>.tmp`` files of writers that were killed; returns how many."""
        n = 0
        for p in self.dir.glob(".*.tmp"):
            with contextlib.suppress(OSError):
                p.unlink()
                n += 1
        return n

    def discard(self, key: str, problem: str, data=None) -> None:
        """Report the record of ``key`` as damaged and move it aside (it is recomputed)."""
        p = self.path(key)
        aside = p.with_suffix(".damaged")
        log.warning("%s: damaged trial record (%s); moved to %s and recomputed", p, problem, aside.name)
        with contextlib.suppress(OSError):
            os.replace(p, aside)
        self.damaged.append((key, data))

    def get(self, key: str) -> dict | None:
        p = self.path(key)
        if not p.exists():
            return None
        try:
            record = json.loads(p.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            self.discard(key, f"not JSON: {type(exc).__name__}")
            return None
        problem = record_shape_problem(record)
        if problem is None and record["key"] != key:
            problem = f"its key {record['key']!r} is not its file name's"
        if problem is not None:
            self.discard(key, problem, record)
            return None
        return record

    def put(self, record: dict) -> None:
        p = self.path(record["key"])
        tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(record, sort_keys=True))
        os.replace(tmp, p)

    def all(self) -> list[dict]:
        """Every readable record, in the order of their trial numbers (then creation time)."""
        out = []
        for p in sorted(self.dir.glob("*.json")):
            rec = self.get(p.stem)
            if rec is not None:
                out.append(rec)

        def order(r):
            number = r.get("number")
            return (number if number is not None else math.inf, r.get("created", 0.0), r["key"])

        return sorted(out, key=order)


def read_real(path) -> tuple[str, object]:
    """(label, colony) of a one-frame colony file written by ``sessile import`` (its last frame)."""
    from ..io.trajectory import read_colony

    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: real colony file not found")
    try:
        col = read_colony(p)
    except InputError as exc:
        raise InputError(str(exc) if str(p) in str(exc) else f"{p}: {exc}") from None
    if col.dim != 2:
        raise InputError(f"{p}: a {col.dim}D colony; calibration is 2D")
    if col.n < MIN_CELLS:
        raise InputError(f"{p}: {col.n} cells; calibration needs a colony of at least {MIN_CELLS} cells")
    return p.stem, col


@dataclass
class Calibration:
    """What a calibration found. ``trials``: every trial record (with ``distance``);
    ``best``: the record of least distance, or None if every trial failed."""

    parameters: list[FitParameter]
    reals: list[tuple[str, int, dict]]  # (label, N, statistics)
    names: list[str]
    seeds: list[int]
    trials: list[dict]
    best: dict | None
    best_config: Config | None
    budget: int
    simulated: int
    reused: int
    wall: float
    settings: dict = field(default_factory=dict)
    base: Config | None = None
    real_histograms: dict = field(default_factory=dict)
    #: the posterior (:class:`~sessile.calibrate.inference.Posterior`), or None with too few trials
    posterior: object = None
    level: float = 0.9
    #: posterior-predictive simulations asked for, their records (one seed each), and how many ran now
    n_predictive: int = 0
    predictive: list = field(default_factory=list)
    predictive_simulated: int = 0
    #: held-out colonies: (label, N, statistics), not used in the fit
    holdouts: list = field(default_factory=list)
    holdout_histograms: dict = field(default_factory=dict)

    @property
    def n_trials(self) -> int:
        return (self.budget - self.n_predictive) // len(self.seeds)


def _distribution(p: FitParameter):
    import optuna

    return optuna.distributions.FloatDistribution(p.low, p.high, log=p.log)


def _trial_distance(record: dict, reals, names) -> float:
    if record["state"] != "ok":
        return math.inf
    ensembles = [[seed_res["results"][str(n)]["stats"] for seed_res in record["seeds_results"]]
                 for _, n, _ in reals]
    return distance(ensembles, [s for _, _, s in reals], names)


#: The file that marks a folder as a calibration (``--out``), and its "kind".
MARKER = "calibration.json"
MARKER_KIND = "sessile calibration"
#: TPE (numpy RandomState) seeds are 32-bit: --sampler-seed lies in [0, SAMPLER_SEED_LIMIT).
SAMPLER_SEED_LIMIT = 2 ** 32
#: Fewest cells of a real colony: the domain and quantile statistics of fewer say little.
MIN_CELLS = 20
#: Posterior-predictive simulation i uses seed run.seed + PREDICTIVE_SEED_OFFSET + i,
#: none of the calibration seeds (run.seed + k, k < --seeds).
PREDICTIVE_SEED_OFFSET = 100_000
#: Fewest posterior-predictive simulations of the default share (a budget // 10 below it runs none).
MIN_PREDICTIVE = 10
#: Probe points of the prior box checked for at least one valid configuration.
PRIOR_PROBES = 64


def is_calibration_folder(folder) -> bool:
    """True when ``folder`` holds a calibration: its marker file, or the ``trials/`` and
    ``trials.csv`` of a calibration written before the marker existed."""
    folder = Path(folder)
    marker = folder / MARKER
    if marker.is_file():
        try:
            return json.loads(marker.read_text()).get("kind") == MARKER_KIND
        except (OSError, UnicodeDecodeError, ValueError, AttributeError):
            return False
    return (folder / "trials").is_dir() and (folder / "trials.csv").is_file()


def check_out_dir(out_dir) -> Path:
    """The calibration folder ``out_dir``, checked but not created.

    Refused (:class:`InputError`, naming --out and the path): an empty path, a path that
    is not a folder, and a folder that holds something but is not a calibration
    (:func:`is_calibration_folder`). An empty folder, a new path or a calibration pass.
    """
    text = os.fspath(out_dir) if out_dir is not None else ""
    if not str(text).strip():
        raise InputError("--out: empty path; give a folder for the calibration")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: {out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not is_calibration_folder(out):
        raise InputError(f"--out: {out} is a folder that holds something other than a sessile calibration "
                         f"(it has no {MARKER}); choose an empty or new folder")
    return out


def _check_sampler_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < SAMPLER_SEED_LIMIT:
        raise InputError(f"--sampler-seed: {seed!r} is outside [0, 2^32); give an integer from 0 to "
                         f"{SAMPLER_SEED_LIMIT - 1}")
    return int(seed)


def _sampler(sampler_seed: int, number: int, n_startup: int, multivariate: bool):
    """The TPE sampler that proposes trial ``number``: seeded from (sampler_seed, number) so
    that a proposal depends on its number and the trials before it, not on how many
    proposals this process has made (which makes a resumed run repeat an uninterrupted one)."""
    import optuna

    seed = int(np.random.SeedSequence([int(sampler_seed), int(number)]).generate_state(1)[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.samplers.TPESampler(seed=seed, n_startup_trials=n_startup, multivariate=multivariate,
                                          constant_liar=True)


def plan(budget: int, seeds: int, predictive: int | None = None) -> tuple[int, int]:
    """(trials, posterior-predictive simulations) of a budget of ``budget`` simulations:
    ``predictive`` of them (default: budget // 10, or none when that is below
    MIN_PREDICTIVE) are posterior-predictive draws of one seed each, the rest
    (budget - predictive) // seeds trials of ``seeds`` seeds. Raises :class:`InputError`
    when no trial fits."""
    if isinstance(seeds, bool) or not isinstance(seeds, (int, np.integer)) or seeds < 1:
        raise InputError(f"--seeds: expected a positive number of seeds per candidate, got {seeds!r}")
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < seeds:
        raise InputError(f"--budget: {budget!r} simulations is less than one candidate of {seeds} seeds")
    if predictive is None:
        predictive = budget // 10 if budget // 10 >= MIN_PREDICTIVE else 0
    if isinstance(predictive, bool) or not isinstance(predictive, (int, np.integer)) or predictive < 0:
        raise InputError(f"--predictive: expected a number of simulations >= 0, got {predictive!r}")
    if predictive == 1:
        raise InputError("--predictive: 1 simulation gives no predictive spread; give 0 or at least 2")
    if budget - predictive < seeds:
        raise InputError(f"--predictive: {predictive} of --budget {budget} simulations leaves less than one "
                         f"candidate of {seeds} seeds")
    return int((budget - predictive) // seeds), int(predictive)


def plan_line(budget: int, seeds: int, predictive: int | None = None) -> str:
    """The first output line of a calibration: how many trials and seeds the budget makes."""
    n_trials, n_pred = plan(budget, seeds, predictive)
    return (f"calibrate: budget {budget} simulations = {n_trials} trials x {seeds} seeds"
            f" + {n_pred} posterior-predictive simulations x 1 seed"
            + (f" ({budget - n_trials * seeds - n_pred} left unused)" if budget - n_trials * seeds - n_pred else ""))


def check_prior(base: Config, params) -> None:
    """Refuse (:class:`InputError`) a prior box in which no probe point is a valid config:
    its corners (up to 2^8), its centre and PRIOR_PROBES scrambled Sobol points."""
    from itertools import product

    from scipy.stats import qmc

    from .inference import from_unit

    p = len(params)
    probes = [np.full(p, 0.5)]
    if p <= 8:
        probes += [np.array(c, dtype=float) for c in product((0.0, 1.0), repeat=p)]
    probes += list(qmc.Sobol(p, scramble=True, seed=0).random(PRIOR_PROBES))
    first = None
    for u in probes:
        values = dict(zip((q.key for q in params), from_unit(params, u[None])[0].tolist()))
        try:
            candidate_config(base, values)
            return
        except ConfigError as exc:
            first = first or str(exc).splitlines()[0]
    ranges = ", ".join(f"{q.key}={q.low:g}:{q.high:g}" for q in params)
    raise InputError(f"--range: no valid configuration in {ranges} ({len(probes)} points tried; "
                     f"at the centre: {first})")


def select_statistics(names: list[str], patterns) -> list[str]:
    """The statistics of ``names`` matched by ``patterns`` (names or fnmatch patterns such as
    ``linear_*_mean_size``; a list or comma-separated text; None: all), in ``names``' order.
    A pattern that matches nothing raises :class:`InputError`."""
    from fnmatch import fnmatchcase

    if patterns is None:
        return list(names)
    items = [p.strip() for p in (patterns.split(",") if isinstance(patterns, str) else patterns)]
    items = [p for p in items if p]
    if not items:
        raise InputError("--statistics: empty; give statistic names or patterns, e.g. contacts_mean,*_mean_size")
    for p in items:
        if not any(fnmatchcase(n, p) for n in names):
            raise InputError(f"--statistics: {p!r} matches none of the statistics ({', '.join(names)})")
    return [n for n in names if any(fnmatchcase(n, p) for p in items)]


def _same_colony(path_a, path_b, stats_a, stats_b) -> bool:
    with contextlib.suppress(OSError):
        if Path(path_a).resolve() == Path(path_b).resolve() or os.path.samefile(path_a, path_b):
            return True
    return stats_a == stats_b


def calibrate(reals, fit, out_dir, *, base: Config | None = None, budget: int = 60, seeds: int = 3,
              workers: int | None = None, scheduler: str | None = None, sampler_seed: int = 0,
              cts=DEFAULT_CTS, linear_repeats: int = 1, progress: bool | None = None,
              write: bool = True, ranges=(), level: float = 0.9, predictive: int | None = None,
              holdout=(), announce=None, statistics=None) -> Calibration:
    """Fit ``fit`` (a list of :class:`FitParameter`, or ``--fit`` text) to the real colony
    files ``reals`` and write the outputs under ``out_dir`` (module docstring).

    ``base`` is the config the fitted fields are set on (default: the default preset).
    ``level`` in (0, 1) is the probability of the intervals; ``predictive`` the number of
    the ``budget``'s simulations spent on posterior-predictive draws (:func:`plan`);
    ``holdout`` colony files are set against the predictive distribution, not fitted.
    ``announce`` (a callable taking one line) is told the plan (:func:`plan_line`) once
    the input is checked. ``statistics`` (names or fnmatch patterns, or comma-separated
    text; default all) selects the statistics of the distance and the inference; every
    trial stores all of them, so a folder can be re-read with another selection.
    Returns a :class:`Calibration`; bad input raises :class:`InputError` before anything
    is written under ``out_dir``.
    """
    import optuna
    from tqdm import tqdm

    from ..io.safe import WriterLock, atomic_path
    from ..study.executor import default_workers, open_executor

    t_start = time.perf_counter()
    base = base if base is not None else Config()
    params = parse_fit(fit, ranges, diameter=base.physics.diameter) if isinstance(fit, str) else list(fit)
    if not params:
        raise InputError("--fit: give at least one field to fit")
    n_trials, n_predictive = plan(budget, seeds, predictive)
    if isinstance(level, bool) or not isinstance(level, (int, float)) or not 0.0 < level < 1.0:
        raise InputError(f"--level: {level!r} is outside (0, 1); give the interval's probability, e.g. 0.9")
    sampler_seed = _check_sampler_seed(sampler_seed)
    cts = tuple(float(c) for c in cts)
    for c in cts:
        if not 0.0 <= c <= 1.0:
            raise InputError(f"--ct: threshold contact angle {c:g} is outside [0, 1]")
    if not reals:
        raise InputError("calibrate: give at least one real colony file")
    out = check_out_dir(out_dir)
    settings = {"cts": list(cts), "linear_repeats": int(linear_repeats),
                "contact_distance": float(base.analysis.contact_distance)}
    names = select_statistics(statistic_names(cts), statistics)
    real_data = []
    for path in reals:
        label, col = read_real(path)
        stats = colony_statistics(col, cts, linear_repeats=max(linear_repeats, 2), seed=0,
                                  contact_distance=settings["contact_distance"], with_histograms=True)
        real_data.append((label, int(col.n), stats[0], stats[1]))
    holdouts = []
    for path in holdout or ():
        label, col = read_real(path)
        stats = colony_statistics(col, cts, linear_repeats=max(linear_repeats, 2), seed=0,
                                  contact_distance=settings["contact_distance"], with_histograms=True)
        for real_path, (_, n_real, real_stats, _) in zip(reals, real_data):
            if _same_colony(path, real_path, stats[0], real_stats):
                raise InputError(f"--holdout: {path} is also a fit target ({real_path}); a held-out colony "
                                 "must not be fitted")
        holdouts.append((label, int(col.n), stats[0], stats[1]))
    check_prior(base, params)
    if announce is not None:
        announce(plan_line(budget, seeds, n_predictive))
    reals_t = [(label, n, s) for label, n, s, _ in real_data]
    targets = sorted({n for _, n, _ in reals_t})
    seed_list = [base.run.seed + k for k in range(seeds)]
    n_startup = max(4, min(10, n_trials // 4))
    multivariate = len(params) > 1

    with contextlib.ExitStack() as stack:
        # the executor opens first: a bad --workers or --scheduler is refused before the folder is touched
        ex = stack.enter_context(open_executor(workers, scheduler))
        from threadpoolctl import threadpool_limits

        # the driver's matrices (TPE, the emulator) are small: BLAS threads would only contend
        # with the workers for the cores
        stack.enter_context(threadpool_limits(1))
        out.mkdir(parents=True, exist_ok=True)
        if not (out / MARKER).is_file():
            with atomic_path(out / MARKER) as tmp:
                tmp.write_text(json.dumps({"kind": MARKER_KIND, "version": __version__}, indent=1) + "\n")
        stack.enter_context(WriterLock(out / MARKER))
        store = TrialStore(out)
        removed = store.clean_temporaries()
        if removed:
            log.info("removed %d partial trial file(s) of an earlier, killed run", removed)
        calibration = _search(store, ex, params=params, base=base, reals_t=reals_t, names=names,
                              targets=targets, seed_list=seed_list, settings=settings, n_trials=n_trials,
                              sampler=lambda number: _sampler(sampler_seed, number, n_startup, multivariate),
                              workers=default_workers() if workers is None else workers, progress=progress,
                              optuna=optuna, tqdm=tqdm)
        done, simulated, reused = calibration
        ok = [r for r in done if r["state"] == "ok" and math.isfinite(r["distance"])]
        best = min(ok, key=lambda r: r["distance"]) if ok else None
        best_cfg = None
        if best is not None:
            best_cfg = Config.model_validate(best["config"])
            best_cfg.run.seed = base.run.seed
            best_cfg.run.threads = base.run.threads
            best_cfg.run.until_cells = max(targets)
        from .inference import infer

        posterior = infer(done, params, reals_t, names, level=level, seed=sampler_seed)
        pred_records, pred_simulated = [], 0
        if posterior is not None and n_predictive:
            ppc_targets = sorted(set(targets) | {n for _, n, _, _ in holdouts})
            fingerprint = hashlib.sha256(json.dumps(
                {"trials": sorted(r["key"] for r in done), "count": n_predictive, "level": float(level),
                 "sampler_seed": sampler_seed, "targets": ppc_targets}, sort_keys=True).encode()).hexdigest()[:16]
            pred_records, pred_simulated = _predictive(
                TrialStore(out, "predictive"), ex, posterior, base=base, count=n_predictive,
                targets=ppc_targets, names=names, settings=settings,
                rng=np.random.default_rng([sampler_seed, 7]), progress=progress, tqdm=tqdm,
                fingerprint=fingerprint)
        result = Calibration(parameters=params, reals=reals_t, names=names, seeds=seed_list, trials=done,
                             best=best, best_config=best_cfg, budget=budget, simulated=simulated, reused=reused,
                             wall=time.perf_counter() - t_start, settings=settings, base=base,
                             real_histograms={label: h for label, _, _, h in real_data},
                             posterior=posterior, level=float(level), n_predictive=n_predictive,
                             predictive=pred_records, predictive_simulated=pred_simulated,
                             holdouts=[(label, n, s) for label, n, s, _ in holdouts],
                             holdout_histograms={label: h for label, _, _, h in holdouts})
        if write:
            from .report import write_outputs

            write_outputs(result, out)
    return result


def _predictive(store: TrialStore, ex, posterior, *, base, count, targets, names, settings, rng, progress,
                tqdm, fingerprint: str) -> tuple[list[dict], int]:
    """Grow one colony (seed run.seed + PREDICTIVE_SEED_OFFSET + i) at each of ``count``
    posterior draws i through every N of ``targets``; stored in ``store`` like trials.

    The draws are kept in ``predictive_draws.json`` beside ``store.dir`` with ``fingerprint`` (a hash of the
    trial keys and the settings): a re-run on the same trials takes the same draws from
    there, not from a new posterior whose last digits may differ (another BLAS, another
    thread count), and so reuses the stored simulations. Returns (records, simulated now)."""
    from ..io.safe import atomic_path

    draws_file = store.dir.parent / "predictive_draws.json"
    draws = None
    with contextlib.suppress(OSError, ValueError, KeyError, TypeError):
        kept = json.loads(draws_file.read_text())
        if kept["fingerprint"] == fingerprint and len(kept["draws"]) == count:
            draws = np.array(kept["draws"], dtype=np.float64).reshape(count, len(posterior.params))
    if draws is None:
        draws = posterior.draws(count, rng)
        with atomic_path(draws_file) as tmp:
            tmp.write_text(json.dumps({"fingerprint": fingerprint, "draws": draws.tolist()}))
    keys = [p.key for p in posterior.params]
    records: list[dict | None] = [None] * count
    pending = {}
    for i, row in enumerate(draws):
        values = dict(zip(keys, (float(v) for v in row)))
        seed = base.run.seed + PREDICTIVE_SEED_OFFSET + i
        record = {"number": i, "params": values, "created": time.time(), "targets": list(targets),
                  "seeds": [seed], "settings": settings, "version": __version__}
        try:
            cfg = candidate_config(base, values)
        except ConfigError as exc:
            record.update(key=trial_key(base, targets, [seed], {**settings, "invalid": values}), state="fail",
                          error=str(exc), config=None, seeds_results=[])
            records[i] = record
            continue
        record["key"] = trial_key(cfg, targets, [seed], settings)
        stored = store.get(record["key"])
        if stored is not None:
            problem = record_problem(stored, targets, names, [seed], settings)
            if problem is None:
                records[i] = stored
                continue
            store.discard(record["key"], problem, stored)
        record["config"] = json.loads(cfg.to_json())
        pending[ex.submit(simulate_statistics, cfg.to_json(), targets, seed, settings)] = (i, record)
    bar = tqdm(total=len(pending), unit="sim", desc="predictive",
               disable=(None if progress is None else not progress) or not pending, dynamic_ncols=True,
               leave=False)
    simulated = 0
    try:
        while pending:
            finished, _ = wait(list(pending), return_when=FIRST_COMPLETED)
            for fut in finished:
                i, record = pending.pop(fut)
                simulated += 1
                try:
                    res = fut.result()
                except Exception as exc:  # a worker died: this draw is missing, not stored
                    records[i] = {**record, "state": "fail", "error": f"{type(exc).__name__}: {exc}",
                                  "seeds_results": []}
                    bar.update(1)
                    continue
                if res["state"] == "ok":
                    record.update(state="ok", seeds_results=[res], substeps=res["substeps"], wall=res["wall"])
                else:
                    record.update(state="fail", error=res["error"], seeds_results=[])
                store.put(record)
                records[i] = record
                bar.update(1)
    finally:
        bar.close()
    return [r for r in records if r is not None], simulated


def _search(store: TrialStore, ex, *, params, base, reals_t, names, targets, seed_list, settings, n_trials,
            sampler, workers, progress, optuna, tqdm) -> tuple[list[dict], int, int]:
    """The optuna loop of :func:`calibrate` on an open store and executor: returns
    (every trial record, simulations run now, stored trials reused)."""
    seeds = len(seed_list)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize", sampler=sampler(0))
    dists = {p.key: _distribution(p) for p in params}
    bounds = {p.key: (p.low, p.high) for p in params}

    def key_of(values: dict) -> tuple[str, Config | None, str | None]:
        try:
            cfg = candidate_config(base, values)
        except ConfigError as exc:
            return trial_key(base, targets, seed_list, {**settings, "invalid": values}), None, str(exc)
        return trial_key(cfg, targets, seed_list, settings), cfg, None

    def in_range(values) -> bool:
        return (isinstance(values, dict) and set(values) == set(dists)
                and all(isinstance(v, (int, float)) and bounds[k][0] <= v <= bounds[k][1]
                        for k, v in values.items()))

    def n_study_trials() -> int:
        return len(study.get_trials(deepcopy=False))

    done: list[dict] = []
    done_keys: dict[str, dict] = {}
    for rec in store.all():  # resume: stored trials this calibration would reproduce, in trial order
        values = rec["params"]
        if not in_range(values) or rec["key"] in done_keys or len(done) >= n_trials:
            continue
        if key_of(values)[0] != rec["key"]:
            continue  # a trial of other settings (another base, seeds or real colony) sharing the folder
        problem = record_problem(rec, targets, names, seed_list, settings)
        if problem is not None:
            store.discard(rec["key"], problem, rec)
            continue
        rec["distance"] = _trial_distance(rec, reals_t, names)
        ok = rec["state"] == "ok" and math.isfinite(rec["distance"])
        study.add_trial(optuna.trial.create_trial(
            params=values, distributions=dists, value=rec["distance"] if ok else None,
            state=optuna.trial.TrialState.COMPLETE if ok else optuna.trial.TrialState.FAIL))
        rec["number"] = n_study_trials() - 1  # trials.csv numbers this run's study, one row per trial
        done.append(rec)
        done_keys[rec["key"]] = rec
    reused = len(done)
    # a damaged record's candidate is asked again first, when its parameters survived
    redo = 0
    for key, data in store.damaged:
        values = data.get("params") if isinstance(data, dict) else None
        if (in_range(values) and key not in done_keys and reused + redo < n_trials
                and key_of(values)[0] == key):
            study.enqueue_trial(dict(values))
            redo += 1
    remaining = n_trials - reused
    simulated = 0
    if remaining <= 0:
        return done, simulated, reused
    in_flight_max = max(1, -(-workers // seeds)) + (1 if workers % seeds else 0)
    # A continuous TPE proposal repeats a known candidate almost never; this only bounds the loop.
    repeat_limit = max(100, 10 * n_trials)
    repeats = 0
    bar = tqdm(total=remaining * seeds, unit="sim", desc="calibrate",
               disable=(None if progress is None else not progress), dynamic_ncols=True, leave=False)
    pending: dict = {}  # future -> trial number
    flights: dict = {}  # trial number -> state
    asked = 0

    def finish(number: int, record: dict) -> None:
        record["distance"] = _trial_distance(record, reals_t, names)
        if record.get("transient"):
            # not the candidate's fault (a worker died or the code raised): not
            # stored, so that running the command again retries it
            log.error("trial %d: %s (not stored; it is retried on the next run)", number, record["error"])
        else:
            store.put(record)
        ok = record["state"] == "ok" and math.isfinite(record["distance"])
        if ok:
            study.tell(number, record["distance"])
        else:
            study.tell(number, state=optuna.trial.TrialState.FAIL)
        done.append(record)
        done_keys[record["key"]] = record

    try:
        while asked < remaining or flights:
            while asked < remaining and len(flights) < in_flight_max:
                study.sampler = sampler(n_study_trials())
                trial = study.ask(dists)
                values = dict(trial.params)
                key, cfg, error = key_of(values)
                if key in done_keys or any(fl["record"]["key"] == key for fl in flights.values()):
                    # proposed again: optuna hears the known outcome, the budget is not spent twice
                    prior = done_keys.get(key)
                    if prior is not None and prior["state"] == "ok" and math.isfinite(prior["distance"]):
                        study.tell(trial.number, prior["distance"])
                    else:
                        study.tell(trial.number, state=optuna.trial.TrialState.FAIL)
                    repeats += 1
                    if repeats >= repeat_limit:
                        log.warning("the sampler proposed known candidates %d times; stopping at %d of %d trials",
                                    repeats, len(done) + len(flights), n_trials)
                        remaining = asked
                    continue
                asked += 1
                record = {"key": key, "number": trial.number, "params": values, "created": time.time(),
                          "targets": targets, "seeds": seed_list, "settings": settings,
                          "version": __version__}
                stored = store.get(key)
                if stored is not None:
                    problem = record_problem(stored, targets, names, seed_list, settings)
                    if problem is None:
                        stored["number"] = trial.number
                        finish(trial.number, stored)
                        continue
                    store.discard(key, problem, stored)
                if cfg is None:
                    record.update(state="fail", error=error, config=None, seeds_results=[])
                    finish(trial.number, record)
                    bar.update(seeds)
                    continue
                record["config"] = json.loads(cfg.to_json())
                flights[trial.number] = {"record": record, "results": []}
                for s in seed_list:
                    fut = ex.submit(simulate_statistics, cfg.to_json(), targets, s, settings)
                    pending[fut] = trial.number
            if not pending:
                continue
            finished, _ = wait(list(pending), return_when=FIRST_COMPLETED)
            for fut in finished:
                number = pending.pop(fut)
                try:
                    res = fut.result()
                except Exception as exc:  # a worker died: a failed simulation, not a crash
                    res = {"state": "fail", "seed": -1, "error": f"{type(exc).__name__}: {exc}",
                           "transient": True}
                simulated += 1
                bar.update(1)
                fl = flights[number]
                fl["results"].append(res)
                if len(fl["results"]) == seeds:
                    rec = fl["record"]
                    results = sorted(fl["results"], key=lambda r: r["seed"])
                    failed = [r for r in results if r["state"] != "ok"]
                    rec["seeds_results"] = [r for r in results if r["state"] == "ok"]
                    rec["state"] = "fail" if failed else "ok"
                    if failed:
                        rec["error"] = failed[0]["error"]
                        rec["transient"] = any(r.get("transient") for r in failed)
                        rec["seeds_results"] = []
                    else:
                        rec["substeps"] = float(np.mean([r["substeps"] for r in results]))
                        rec["wall"] = float(sum(r["wall"] for r in results))
                    del flights[number]
                    finish(number, rec)
    finally:
        bar.close()
    return done, simulated, reused
