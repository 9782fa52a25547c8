"""Chapter 5 from one call: grow an ensemble, analyse it over time and over c_t, compare
it with real colonies, and write tables, figures, a claims table and a report.

::

    from sessile.study import Study
    from sessile.study.executor import open_executor

    study = Study.from_toml(None, quick=True)        # or Study.from_toml("study.toml")
    with open_executor(workers=2) as ex:             # or open_executor(scheduler="tcp://host:8786")
        study.run("study-out", executor=ex)
    study.results["partitions"]                      # tidy pandas tables

Every task's result is stored under ``DIR/tasks`` keyed by a hash of what determines
it, so running the same study again recomputes nothing, a killed run loses only the
tasks that were running, and changing one setting recomputes only what depends on it
(:mod:`sessile.study.graph`, :mod:`sessile.study.store`).
"""
from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

from .. import __version__
from ..config import dump_toml
from ..errors import InputError
from .spec import StudySpec, load_study
from .store import Store, atomic_write_text, task_key

__all__ = ["Study", "StudyRun"]

log = logging.getLogger(__name__)


@dataclass
class StudyRun:
    """The outcome of :meth:`Study.run`: computed and cached task names, failures
    ({task: one-line error}), task keys ({task: key}), timings [s] and the paths written."""

    computed: list = field(default_factory=list)
    cached: list = field(default_factory=list)
    failed: dict = field(default_factory=dict)
    keys: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    products_cached: bool = False
    paths: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.failed


class Study:
    """A chapter-5 study (:class:`~sessile.study.spec.StudySpec`) and its results."""

    def __init__(self, spec: StudySpec, source_toml: str | None = None):
        self.spec = spec
        self.results: dict = {}
        self.consensus: dict = {}

    @classmethod
    def from_toml(cls, path=None, *, quick: bool = False) -> "Study":
        """The study of a TOML file (None: the embedded default; ``quick``: the quick preset)."""
        return cls(load_study(path, quick=quick))

    # ------------------------------------------------------------------ run
    def run(self, out_dir, *, executor=None, workers: int | None = None, scheduler: str | None = None,
            progress: bool | None = None, pdf: bool = True) -> StudyRun:
        """Run every task not yet stored in ``out_dir``, then aggregate, draw and report.

        ``executor``: a :class:`concurrent.futures.Executor` (e.g. from
        :func:`sessile.study.executor.open_executor`); when None, one is opened from
        ``workers`` / ``scheduler`` for this run.
        """
        from .aggregate import collect_tables, write_tables
        from .graph import build_graph, run_graph

        out = _check_out_dir(out_dir)
        store = Store(out)
        result = StudyRun()
        wall = time.perf_counter()
        with store.lock():
            removed = store.clean_temporaries()
            if removed:
                log.info("removed %d partial task file(s) of an earlier run", removed)
            cfg = self.spec.model_config_for(getattr(self.spec, "_base_dir", None))
            atomic_write_text(out / "study.toml", self.spec.to_toml())
            atomic_write_text(out / "config.toml", dump_toml(cfg))
            nodes = build_graph(self.spec)
            t0 = time.perf_counter()
            if executor is None:
                from .executor import open_executor

                with open_executor(workers, scheduler) as ex:
                    outcome = run_graph(nodes, store, ex, progress=progress)
            else:
                outcome = run_graph(nodes, store, executor, progress=progress)
            result.timings["tasks_wall"] = time.perf_counter() - t0
            result.computed, result.cached, result.failed = outcome.computed, outcome.cached, outcome.failed
            result.keys = outcome.keys
            _task_timings(nodes, outcome, result.timings)

            products_key = task_key("products", {"tasks": sorted(outcome.keys.values()),
                                                 "failed": sorted(outcome.failed), "settings": self.spec.to_toml(),
                                                 "pdf": pdf})
            marker = out / "products.json"
            if _products_current(marker, products_key, out):
                from .aggregate import read_tables

                self.results, self.consensus = read_tables(out)
                result.products_cached = True
            else:
                t0 = time.perf_counter()
                self.results, self.consensus = collect_tables(nodes, outcome, store)
                write_tables(out, self.results, self.consensus)
                result.timings["aggregate"] = time.perf_counter() - t0
                self._products(out, result, pdf=pdf)
                atomic_write_text(marker, json.dumps({"key": products_key, "version": __version__,
                                                      "failed": outcome.failed}, indent=1))
        result.timings["wall"] = time.perf_counter() - wall
        result.paths = {"report": out / "report.html", "claims": out / "claims.csv", "tables": out / "tables",
                        "figures": out / "figures"}
        if not result.products_cached:
            atomic_write_text(out / "timings.json", json.dumps(result.timings, indent=1))
        return result

    def redraw(self, out_dir, *, pdf: bool = True) -> StudyRun:
        """Redraw the figures, claims and report of ``out_dir`` from its tables alone."""
        from .aggregate import read_tables

        out = Path(out_dir)
        self.results, self.consensus = read_tables(out)
        result = StudyRun()
        timings = out / "timings.json"
        if timings.is_file():
            result.timings.update(json.loads(timings.read_text()))
        self._products(out, result, pdf=pdf)
        return result

    def _products(self, out: Path, result: StudyRun, *, pdf: bool) -> None:
        from .claims import evaluate_claims
        from .figures import draw_figures
        from .report import write_report

        settings = self.spec.settings()
        t0 = time.perf_counter()
        claims = evaluate_claims(self.results, settings)
        atomic_write_text(out / "claims.csv", claims.to_csv(index=False))
        self.results["claims"] = claims
        t1 = time.perf_counter()
        trajectories, reals = self._colony_files(out)
        figures = draw_figures(self.results, out, settings, trajectories=trajectories, real_colonies=reals,
                               consensus=self.consensus, pdf=pdf)
        t2 = time.perf_counter()
        result.timings["claims"] = t1 - t0
        result.timings["figures"] = t2 - t1
        write_report(out, self.results, claims, figures, settings, study_toml=self.spec.to_toml(),
                     timings=result.timings)
        result.timings["report"] = time.perf_counter() - t2

    def _colony_files(self, out: Path) -> tuple[dict, dict]:
        store = Store(out)
        trajectories, reals = {}, {}
        col = self.results.get("colonies")
        if col is not None and len(col):
            for s, key in zip(col["colony"], col["key"]):
                trajectories[int(s)] = store.payload_path("grow", key, ".h5")
        rl = self.results.get("reals")
        if rl is not None and len(rl):
            for label, key in zip(rl["real"], rl["key"]):
                reals[str(label)] = store.payload_path("real", key, ".h5")
        return trajectories, reals


def _check_out_dir(out_dir) -> Path:
    out = Path(out_dir)
    if str(out_dir) == "":
        raise InputError("--out: empty path; give a folder for the study")
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: {out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / "study.toml").is_file():
        raise InputError(f"--out: {out} is a folder that holds something other than a sessile study; "
                         "choose an empty or new folder")
    out.mkdir(parents=True, exist_ok=True)
    return out


def _products_current(marker: Path, key: str, out: Path) -> bool:
    if not marker.is_file():
        return False
    try:
        if json.loads(marker.read_text()).get("key") != key:
            return False
    except (ValueError, OSError):
        return False
    return all((out / p).exists() for p in ("report.html", "claims.csv", "tables", "figures"))


def _task_timings(nodes, outcome, timings: dict) -> None:
    """Worker seconds summed by stage (tasks run now and cached ones alike)."""
    sim = det = meas = 0.0
    seen = set()
    for name, rec in outcome.records.items():
        if rec["key"] in seen:
            continue
        seen.add(rec["key"])
        if nodes[name].kind == "grow":
            sim += rec.get("seconds", 0.0)
        else:
            t = rec.get("timings", {})
            det += t.get("detection", 0.0)
            meas += t.get("network", 0.0) + t.get("colony_measures", 0.0) + t.get("partition_measures", 0.0)
            rest = rec.get("seconds", 0.0) - sum(t.values())
            meas += max(rest, 0.0)  # resampling, NMI pairs, consensus and table rows
    timings.update({"simulation_worker_s": sim, "detection_worker_s": det, "measures_worker_s": meas})
