"""The calibration search: fitted parameters and their ranges, candidate configs, the
per-seed simulation task, the trial store, and the optuna TPE loop.

**Budget.** ``budget`` counts simulations: the search runs ``budget // seeds`` trials
(candidates), each an ensemble of ``seeds`` colonies with seeds ``run.seed + k``
(the same seeds for every candidate: common random numbers). One simulation grows one
colony through every real colony's N in turn (a snapshot is taken at each), so fitting
several real colonies costs no more simulations. Trials already in the store count
towards the budget, so re-running a finished calibration simulates nothing.

**Trial store.** Each finished trial is one JSON file ``DIR/trials/<key>.json``,
written to a temporary name and moved into place with :func:`os.replace` (atomic).
The key is a hash of the candidate's full config, the target N, the seeds, the
statistic settings and the package version. On start, every stored trial whose key
the current settings reproduce from its parameters is added to the optuna study
(``study.add_trial``) and its distance recomputed against the current real colonies;
a candidate whose key is already stored is not simulated again.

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

import numpy as np

from .. import __version__
from ..config import Config, ConfigError, GrowthConfig, PhysicsConfig
from ..errors import BlowUpError, InputError, SessileError
from .statistics import DEFAULT_CTS, colony_statistics, distance, statistic_names

__all__ = [
    "FitParameter", "DEFAULT_RANGES", "SPLIT_MIN_FLOOR", "parse_fit", "candidate_config", "trial_key",
    "simulate_statistics", "TrialStore", "Calibration", "calibrate", "read_real",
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


def parse_fit(fit, ranges=()) -> list[FitParameter]:
    """Fitted parameters from ``--fit drag,split_mean`` and ``--range drag=0.1:20`` items.

    A range ``low:high`` may end in ``:log`` (or ``:lin``) to choose the scale; the
    default scale is the default range's (log for drag and the dampings).
    """
    names = fit.split(",") if isinstance(fit, str) else list(fit)
    keys = [_resolve_field(n) for n in names]
    if len(set(keys)) != len(keys):
        raise InputError(f"--fit: a field is named twice in {fit!r}")
    given: dict[str, tuple[float, float, bool | None]] = {}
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
            given[key] = (lo, hi, scale)
    out = []
    for key in keys:
        d_lo, d_hi, d_log = DEFAULT_RANGES.get(key, (None, None, False))
        lo, hi, scale = given.get(key, (d_lo, d_hi, None))
        if lo is None:
            raise InputError(f"--range: {key} has no default range; give --range {key.split('.')[1]}=low:high")
        use_log = d_log if scale is None else scale
        if use_log and lo <= 0:
            raise InputError(f"--range: {key} low {lo:g} must be > 0 on a log scale")
        section, _, name = key.partition(".")
        field_info = _SECTIONS[section].model_fields[name]
        for meta in field_info.metadata:  # gt/ge bounds of the field
            if getattr(meta, "gt", None) is not None and lo <= meta.gt:
                raise InputError(f"--range: {key} low {lo:g} must be > {meta.gt:g}")
            if getattr(meta, "ge", None) is not None and lo < meta.ge:
                raise InputError(f"--range: {key} low {lo:g} must be >= {meta.ge:g}")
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


class TrialStore:
    """Finished trials as JSON files under ``root/trials/``, each written atomically."""

    def __init__(self, root):
        self.dir = Path(root) / "trials"
        self.dir.mkdir(parents=True, exist_ok=True)

    def path(self, key: str) -> Path:
        return self.dir / f"{key}.json"

    def get(self, key: str) -> dict | None:
        p = self.path(key)
        if not p.exists():
            return None
        try:
            return json.loads(p.read_text())
        except (OSError, json.JSONDecodeError):
            log.warning("%s: unreadable trial record, ignored", p)
            return None

    def put(self, record: dict) -> None:
        p = self.path(record["key"])
        tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(record, sort_keys=True))
        os.replace(tmp, p)

    def all(self) -> list[dict]:
        out = []
        for p in sorted(self.dir.glob("*.json")):
            rec = self.get(p.stem)
            if rec is not None:
                out.append(rec)
        return sorted(out, key=lambda r: (r.get("created", 0.0), r["key"]))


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


def _distribution(p: FitParameter):
    import optuna

    return optuna.distributions.FloatDistribution(p.low, p.high, log=p.log)


def _trial_distance(record: dict, reals, names) -> float:
    if record["state"] != "ok":
        return math.inf
    ensembles = [[seed_res["results"][str(n)]["stats"] for seed_res in record["seeds_results"]]
                 for _, n, _ in reals]
    return distance(ensembles, [s for _, _, s in reals], names)


def calibrate(reals, fit, out_dir, *, base: Config | None = None, budget: int = 60, seeds: int = 3,
              workers: int | None = None, scheduler: str | None = None, sampler_seed: int = 0,
              cts=DEFAULT_CTS, linear_repeats: int = 1, progress: bool | None = None,
              write: bool = True, ranges=()) -> Calibration:
    """Fit ``fit`` (a list of :class:`FitParameter`, or ``--fit`` text) to the real colony
    files ``reals`` and write the outputs under ``out_dir`` (module docstring).

    ``base`` is the config the fitted fields are set on (default: the default preset).
    Returns a :class:`Calibration`; bad input raises :class:`InputError`.
    """
    import optuna
    from tqdm import tqdm

    from ..study.executor import default_workers, open_executor

    t_start = time.perf_counter()
    params = parse_fit(fit, ranges) if isinstance(fit, str) else list(fit)
    if not params:
        raise InputError("--fit: give at least one field to fit")
    base = base if base is not None else Config()
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise InputError(f"--seeds: expected a positive number of seeds per candidate, got {seeds!r}")
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < seeds:
        raise InputError(f"--budget: {budget!r} simulations is less than one candidate of {seeds} seeds")
    cts = tuple(float(c) for c in cts)
    for c in cts:
        if not 0.0 <= c <= 1.0:
            raise InputError(f"--ct: threshold contact angle {c:g} is outside [0, 1]")
    if not reals:
        raise InputError("calibrate: give at least one real colony file")
    settings = {"cts": list(cts), "linear_repeats": int(linear_repeats),
                "contact_distance": float(base.analysis.contact_distance)}
    names = statistic_names(cts)
    real_data = []
    for path in reals:
        label, col = read_real(path)
        stats = colony_statistics(col, cts, linear_repeats=max(linear_repeats, 2), seed=0,
                                  contact_distance=settings["contact_distance"], with_histograms=True)
        real_data.append((label, int(col.n), stats[0], stats[1]))
    reals_t = [(label, n, s) for label, n, s, _ in real_data]
    targets = sorted({n for _, n, _ in reals_t})
    seed_list = [base.run.seed + k for k in range(seeds)]
    n_trials = budget // seeds
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: {out} exists and is not a folder")
    store = TrialStore(out)

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        sampler = optuna.samplers.TPESampler(seed=sampler_seed, n_startup_trials=max(4, min(10, n_trials // 4)),
                                             multivariate=len(params) > 1, constant_liar=True)
    study = optuna.create_study(direction="minimize", sampler=sampler)
    dists = {p.key: _distribution(p) for p in params}

    def key_of(values: dict) -> tuple[str, Config | None, str | None]:
        try:
            cfg = candidate_config(base, values)
        except ConfigError as exc:
            return trial_key(base, targets, seed_list, {**settings, "invalid": values}), None, str(exc)
        return trial_key(cfg, targets, seed_list, settings), cfg, None

    done: list[dict] = []
    for rec in store.all():  # resume: stored trials this calibration would reproduce
        values = rec.get("params", {})
        bounds = {p.key: (p.low, p.high) for p in params}
        if set(values) != set(dists) or any(not bounds[k][0] <= v <= bounds[k][1] for k, v in values.items()):
            continue
        if key_of(values)[0] != rec["key"] or len(done) >= n_trials:
            continue
        rec["distance"] = _trial_distance(rec, reals_t, names)
        ok = rec["state"] == "ok" and math.isfinite(rec["distance"])
        study.add_trial(optuna.trial.create_trial(
            params=values, distributions=dists, value=rec["distance"] if ok else None,
            state=optuna.trial.TrialState.COMPLETE if ok else optuna.trial.TrialState.FAIL))
        done.append(rec)
    reused = len(done)
    remaining = n_trials - reused
    simulated = 0
    if remaining > 0:
        n_workers = default_workers() if workers is None else workers
        in_flight_max = max(1, -(-n_workers // seeds)) + (1 if n_workers % seeds else 0)
        bar = tqdm(total=remaining * seeds, unit="sim", desc="calibrate", disable=(None if progress is None
                                                                                    else not progress),
                   dynamic_ncols=True, leave=False)
        with open_executor(workers, scheduler) as ex:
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

            try:
                while asked < remaining or flights:
                    while asked < remaining and len(flights) < in_flight_max:
                        trial = study.ask(dists)
                        asked += 1
                        values = dict(trial.params)
                        key, cfg, error = key_of(values)
                        record = {"key": key, "number": trial.number, "params": values, "created": time.time(),
                                  "targets": targets, "seeds": seed_list, "settings": settings,
                                  "version": __version__}
                        stored = store.get(key)
                        if stored is not None:
                            finish(trial.number, stored)
                            continue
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
    ok = [r for r in done if r["state"] == "ok" and math.isfinite(r["distance"])]
    best = min(ok, key=lambda r: r["distance"]) if ok else None
    best_cfg = None
    if best is not None:
        best_cfg = Config.model_validate(best["config"])
        best_cfg.run.seed = base.run.seed
        best_cfg.run.threads = base.run.threads
        best_cfg.run.until_cells = max(targets)
    result = Calibration(parameters=params, reals=reals_t, names=names, seeds=seed_list, trials=done, best=best,
                         best_config=best_cfg, budget=budget, simulated=simulated, reused=reused,
                         wall=time.perf_counter() - t_start, settings=settings, base=base,
                         real_histograms={label: h for label, _, _, h in real_data})
    if write:
        from .report import write_outputs

        write_outputs(result, out)
    return result
