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

import hashlib
import json
import logging
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from .. import __version__
from ..config import dump_toml
from ..errors import InputError
from .spec import StudySpec, load_study
from .store import Store, atomic_write_text, file_stamp, stamp_problem, task_key
from .tables import read_tables, table_files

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
        from .aggregate import collect_tables
        from .graph import build_graph, run_graph
        from .tables import write_tables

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
                                                 "failed": sorted(outcome.failed), "settings": self.spec.to_toml()})
            damage = _products_problem(out, products_key, pdf)
            if damage is None:
                try:
                    self.results, self.consensus = read_tables(out, self.spec.optional_tables())
                    self.results["claims"] = _read_claims(out / "claims.csv")
                    result.products_cached = True
                except InputError as exc:  # stamps hold but the content does not: rebuild all the same
                    damage = str(exc).split("; run the study again")[0]
            if not result.products_cached:
                if damage:
                    log.warning("%s; rebuilding the tables, claims, figures and report", damage)
                t0 = time.perf_counter()
                tables, consensus = collect_tables(nodes, outcome, store)
                write_tables(out, tables, consensus)
                # claims and figures are drawn from the tables as written, so that --redraw,
                # which reads them back, gives the same claims.csv byte for byte
                self.results, self.consensus = read_tables(out, self.spec.optional_tables())
                result.timings["aggregate"] = time.perf_counter() - t0
                figures = self._products(out, result, pdf=pdf)
                result.timings["wall"] = time.perf_counter() - wall
                atomic_write_text(out / "timings.json", json.dumps(result.timings, indent=1))
                _write_marker(out, {"key": products_key, "version": __version__, "failed": outcome.failed,
                                    "pdf": pdf, "study": _digest(self.spec.to_toml())}, figures,
                              self.spec.optional_tables())
        result.timings["wall"] = time.perf_counter() - wall
        result.paths = {"report": out / "report.html", "claims": out / "claims.csv", "tables": out / "tables",
                        "figures": out / "figures"}
        return result

    def redraw(self, out_dir, *, pdf: bool = True) -> StudyRun:
        """Redraw the figures, claims and report of ``out_dir`` from its tables alone.

        Holds the study's lock, as :meth:`run` does. Nothing is written unless every input
        is intact: ``products.json`` must be the one the run wrote for this ``study.toml``,
        each table, ``tables/consensus.npz`` and ``timings.json`` must keep the size and hash
        it lists and pass :func:`sessile.study.tables.read_tables`, and the colony files
        the figures draw must match their task records. Otherwise
        :class:`~sessile.errors.InputError` names the first damaged file and the old
        claims, figures and report stay as they were.
        """
        out = Path(out_dir)
        if not out.is_dir():
            raise InputError(f"--redraw: {out} is not a study folder")
        store = Store(out)
        with store.lock():
            marker = _read_marker(out)
            if "study" in marker and marker["study"] != _digest(self.spec.to_toml()):
                raise InputError(f"{out / 'products.json'}: does not match {out / 'study.toml'} (the study file "
                                 f"was edited after the run); {_RUN_AGAIN}")
            files = marker.get("files") or {}
            for rel in (*table_files(self.spec.optional_tables()), "timings.json"):
                if rel in files:
                    problem = stamp_problem(out / rel, files[rel])
                    if problem is not None:
                        raise InputError(f"{out / rel}: {problem} since the study wrote it; {_RUN_AGAIN}")
            self.results, self.consensus = read_tables(out, self.spec.optional_tables())
            timings = _read_timings(out / "timings.json")
            trajectories, reals = self._colony_files(out)
            for kind, paths in (("grow", trajectories), ("real", reals)):
                for path in paths.values():
                    problem = store.verify(kind, path.stem)
                    if problem is not None:
                        raise InputError(f"{problem}; {_RUN_AGAIN}")
            result = StudyRun()
            result.timings.update(timings)
            figures = self._products(out, result, pdf=pdf)
            _write_marker(out, {**marker, "pdf": pdf}, figures, self.spec.optional_tables())
        return result

    def _products(self, out: Path, result: StudyRun, *, pdf: bool) -> list[Path]:
        """Write claims.csv, the figures and report.html from ``self.results``; returns the
        figure paths. A numpy or matplotlib warning raised meanwhile is logged once per
        place, as one ``sessile:`` line, instead of printed with its source line."""
        with warnings.catch_warnings(record=True) as caught:
            try:
                return self._draw_products(out, result, pdf=pdf)
            finally:
                seen = set()
                for w in caught:
                    where = f"{Path(w.filename).name}:{w.lineno}"
                    if (w.category, where) not in seen:
                        seen.add((w.category, where))
                        log.warning("%s: %s (%s)", w.category.__name__, w.message, where)

    def _draw_products(self, out: Path, result: StudyRun, *, pdf: bool) -> list[Path]:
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
        return list(figures)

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


_RUN_AGAIN = "run the study again (without --redraw) to rebuild it"


def _digest(text: str) -> str:
    return hashlib.blake2b(text.encode("utf-8"), digest_size=16).hexdigest()


def _write_marker(out: Path, marker: dict, figures, optional: tuple = ()) -> None:
    """``products.json``, written last: the products' key and the size and hash of every
    product file (tables, consensus, timings, claims, figures, report)."""
    rels = [*table_files(optional), "timings.json", "claims.csv", "report.html",
            *(str(Path(p).relative_to(out)) for p in figures)]
    files = {rel: file_stamp(out / rel) for rel in rels if (out / rel).is_file()}
    atomic_write_text(out / "products.json", json.dumps({**marker, "files": files}, indent=1))


def _read_marker(out: Path) -> dict:
    path = out / "products.json"
    try:
        marker = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: missing (the study has not finished); {_RUN_AGAIN}") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{path}: not a readable products record ({type(exc).__name__}); {_RUN_AGAIN}") from None
    if not isinstance(marker, dict) or not isinstance(marker.get("key"), str) or not isinstance(
            marker.get("files", {}), dict):
        raise InputError(f"{path}: not a products record of a sessile study; {_RUN_AGAIN}")
    return marker


def _read_claims(path) -> "pd.DataFrame":
    """The claims table of ``claims.csv`` (columns of :data:`sessile.study.claims.CLAIM_COLUMNS`)."""
    import pandas as pd

    from .claims import CLAIM_COLUMNS

    try:
        claims = pd.read_csv(path)
    except (OSError, UnicodeDecodeError, ValueError, pd.errors.ParserError) as exc:
        raise InputError(f"{path}: not a readable claims table ({type(exc).__name__})") from None
    if list(claims.columns) != list(CLAIM_COLUMNS):
        raise InputError(f"{path}: not a claims table (columns {', '.join(map(str, claims.columns))})")
    return claims


def _read_timings(path: Path) -> dict:
    """{step: seconds} of ``timings.json``."""
    try:
        timings = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: missing; {_RUN_AGAIN}") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{path}: not readable JSON ({type(exc).__name__}); {_RUN_AGAIN}") from None
    if not isinstance(timings, dict) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in timings.values()):
        raise InputError(f"{path}: not a table of seconds by step; {_RUN_AGAIN}")
    return timings


def _products_problem(out: Path, key: str, pdf: bool) -> str | None:
    """None when the products in ``out`` are those of ``key`` (and ``pdf``) and every file
    keeps the size and hash that products.json lists; "" when they are of other settings
    (or absent); else one line naming the damaged file."""
    try:
        marker = json.loads((out / "products.json").read_text(encoding="utf-8"))
    except FileNotFoundError:
        return ""
    except (OSError, UnicodeDecodeError, ValueError):
        return f"{out / 'products.json'}: not readable"
    if not isinstance(marker, dict) or marker.get("key") != key or marker.get("pdf") != pdf:
        return ""
    files = marker.get("files")
    if not isinstance(files, dict) or not {*table_files(), "claims.csv", "report.html"} <= set(files):
        return ""  # written before products.json listed its files
    for rel, stamp in files.items():
        problem = stamp_problem(out / rel, stamp)
        if problem is not None:
            return f"{out / rel}: {problem} since the study wrote it"
    return None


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
