"""The study as a graph of tasks, and the driver that runs it on an executor.

Nodes (one per task of the issue): ``grow[s]`` grows colony s; ``series[s,g]`` and
``sweep[s,g]`` analyse the frame of generation g of colony s; ``real[r]`` imports and
analyses real colony r; ``match[s,r]`` analyses the frame of colony s closest in N to
real colony r; with a ``[temporal]`` section, ``temporal[s]`` follows the domains of
colony s through the frames of the temporal generations. With an ``[imaging]`` section the
analyse and temporal nodes get ``params["imaging"]`` and analyse the imaged colony
(:func:`sessile.study.tasks.image_colonies`); without the optional sections no node and no
parameter differs from a study that predates them, so every key stays the same. A node's
parameters are made from the records of the nodes it depends
on (for example the frame index from the grown trajectory), and its key is the hash of
those parameters (:func:`sessile.study.store.task_key`): a node whose key is stored is
not run again, a node whose inputs or settings changed gets a new key and runs.

The driver (:func:`run_graph`) keeps every node whose inputs are ready submitted to the
executor, writes nothing itself (the tasks write their results), and collects failures:
a failed task is reported with its key and its one-line error, the nodes that need it
are skipped, the rest go on.

A worker has no terminal of its own: the warnings a task logs (``sessile.*`` loggers) and
the Python warnings it raises are collected by :func:`run_task` and returned with its
record; the driver logs each distinct note once per run (the first of its kind), so
that a note common to every frame is one ``sessile: WARNING: ...`` line.
"""
from __future__ import annotations

import logging
import warnings
from collections import Counter
from concurrent.futures import FIRST_COMPLETED, wait
from dataclasses import dataclass, field
from typing import Callable

from .spec import BUNDLED_K12, StudySpec
from .store import Store, task_key
from .tasks import C2_RMAX, file_digest, run_analyse, run_grow, run_real, run_temporal

__all__ = ["Node", "build_graph", "run_graph", "run_task", "GraphOutcome"]

log = logging.getLogger(__name__)

#: Colour-by-domain c_t of Fig 5.7 (thesis: 0.56, 0.86, 0.96).
MEMBERSHIP_CT = (0.56, 0.86, 0.96)


@dataclass
class Node:
    """One task: ``make(records of deps) -> params`` and the worker function ``fn``."""

    name: str
    kind: str
    deps: tuple[str, ...]
    make: Callable[[dict], dict]
    fn: Callable
    rate: float | None = None  # growth rate alpha of a grow node [(g/d)^(1/2)]


@dataclass
class GraphOutcome:
    """What a run of the graph did.

    records : {node name: record}; keys : {node name: key}; failed : {node name: message};
    computed / cached : node names run now / found in the store.
    """

    records: dict = field(default_factory=dict)
    keys: dict = field(default_factory=dict)
    failed: dict = field(default_factory=dict)
    computed: list = field(default_factory=list)
    cached: list = field(default_factory=list)


def _frame_near(record: dict, generation: float) -> int:
    frames = record["frames"]
    best = min(frames, key=lambda f: abs(f["generation"] - generation))
    if abs(best["generation"] - generation) > 0.26:
        raise ValueError(f"colony {record['colony']} has no frame near generation {generation:g}")
    return int(best["frame"])


def build_graph(spec: StudySpec) -> dict[str, Node]:
    """The study's nodes by name, in a topological order."""
    cfg = spec.model_config_for(getattr(spec, "_base_dir", None))
    rate = cfg.growth.rate
    a = spec.analysis
    common = {"contact_distance": a.contact_distance, "algorithm": a.algorithm, "bulk_margin": a.bulk_margin,
              "seed": a.seed, "edge_width": a.edge_width}
    sw, se, fr = spec.sweep, spec.series, spec.frames
    rep_ct = min(sw.ct, key=lambda c: abs(c - 0.96))
    drawn_ct = sorted({min(se.ct, key=lambda c, m=m: abs(c - m)) for m in MEMBERSHIP_CT})
    sweep_ct = sorted(set(sw.ct) | {sw.consensus_ct} | set(sw.resample_ct))
    nodes: dict[str, Node] = {}
    # only a study with the section has the key in its parameters (module docstring)
    imaging = {"imaging": spec.imaging.task_params()} if spec.imaging is not None else {}

    for s in range(spec.ensemble.colonies):
        run = cfg.run.model_copy(update={"seed": spec.ensemble.seed + s})
        grow_params = {"colony": s, "config": cfg.model_copy(update={"run": run}).to_json(), "schema": 2}
        nodes[f"grow[{s}]"] = Node(f"grow[{s}]", "grow", (), lambda recs, p=grow_params: p, run_grow, rate=rate)

        def analyse_params(recs, s=s, g=None, opts=None):
            grow = recs[f"grow[{s}]"]
            return {"grow": grow["key"], "colony": s, "frame": _frame_near(grow, g), "rate": rate,
                    "common": common, "opts": opts, **imaging}

        for g in spec.series_generations:
            opts = {"analysis": "series", "mappings": se.mappings, "ct": se.ct, "repeats": se.repeats,
                    "colony_level": True, "c2_rmax": C2_RMAX,
                    "domain_size_ct": [min(se.ct, key=lambda c: abs(c - 0.96))],
                    "memberships_ct": (drawn_ct if s == 0 and g in fr.snapshots else [])}
            name = f"series[{s},{g:g}]"
            nodes[name] = Node(name, "analyse", (f"grow[{s}]",),
                               lambda recs, s=s, g=g, o=opts: analyse_params(recs, s, g, o), run_analyse)
        for g in fr.generations:
            opts = {"analysis": "sweep", "mappings": sw.mappings, "ct": sweep_ct, "repeats": sw.repeats,
                    "colony_level": False, "domain_size_ct": [rep_ct],
                    "resample_n": sw.resamples, "resample_ct": sw.resample_ct if sw.resamples else [],
                    "nmi": g == fr.nmi_generation, "consensus_ct": sw.consensus_ct if s == 0 else None}
            name = f"sweep[{s},{g:g}]"
            nodes[name] = Node(name, "analyse", (f"grow[{s}]",),
                               lambda recs, s=s, g=g, o=opts: analyse_params(recs, s, g, o), run_analyse)
        if spec.temporal is not None:
            t = spec.temporal

            def temporal_params(recs, s=s):
                grow = recs[f"grow[{s}]"]
                frames = list(dict.fromkeys(_frame_near(grow, g) for g in spec.temporal_generations))
                if len(frames) < 2:
                    raise ValueError(f"colony {s} has {len(frames)} frame(s) at the temporal generations; "
                                     "the temporal analysis needs at least two")
                return {"grow": grow["key"], "colony": s, "frames": frames, "rate": rate,
                        "contact_distance": a.contact_distance, "mapping": t.mapping, "ct": t.ct,
                        "omega": list(t.omega), "threshold": t.threshold, "seed": a.seed, **imaging}
            nodes[f"temporal[{s}]"] = Node(f"temporal[{s}]", "temporal", (f"grow[{s}]",), temporal_params,
                                           run_temporal)

    # Figs 5.15-5.16 compare linear domains; the real colonies get every sweep mapping
    match_opts = {"analysis": "match", "mappings": ["linear"], "ct": sw.ct, "repeats": sw.repeats,
                  "colony_level": False, "domain_size_ct": sw.ct}
    base = getattr(spec, "_base_dir", None)
    for r in spec.real:
        label = r.resolved_label()
        if r.file == BUNDLED_K12:
            file, digest = BUNDLED_K12, file_digest(_bundled())
        else:
            from pathlib import Path

            p = Path(r.file)
            p = p if p.is_absolute() or base is None else base / p
            file, digest = str(p.resolve()), file_digest(p)
        params = {"label": label, "file": file, "digest": digest, "frame": r.frame, "importer": r.importer,
                  "diameter_px": r.diameter_px, "common": common,
                  "opts": {**match_opts, "mappings": sw.mappings, "colony_level": True, "c2_rmax": C2_RMAX,
                           "domain_size_mappings": ["linear"]}}
        nodes[f"real[{label}]"] = Node(f"real[{label}]", "real", (), lambda recs, p=params: p, run_real)
        for s in range(spec.ensemble.colonies):
            def match_params(recs, s=s, label=label):
                grow, real = recs[f"grow[{s}]"], recs[f"real[{label}]"]
                best = min(grow["frames"], key=lambda f: (abs(f["N"] - real["N"]), f["frame"]))
                return {"grow": grow["key"], "colony": s, "frame": int(best["frame"]), "rate": rate,
                        "common": common, "opts": match_opts, **imaging}
            name = f"match[{s},{label}]"
            nodes[name] = Node(name, "analyse", (f"grow[{s}]", f"real[{label}]"), match_params, run_analyse)
    return nodes


def _bundled():
    from .tasks import bundled_k12

    return bundled_k12()


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    if len(text) > 300:
        text = text[:297] + "..."
    return f"{type(exc).__name__}: {text}"


class _Notes(logging.Handler):
    """The log records emitted while a task runs (from any thread of the worker: the
    kernels' "compiling ..." notice comes from a watcher thread)."""

    def __init__(self):
        super().__init__()
        self.notes: list[tuple[str, int, str, str]] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.notes.append((record.name, record.levelno, str(record.msg), record.getMessage()))


def run_task(fn: Callable, root: str, key: str, params: dict) -> tuple[dict, list]:
    """``fn(root, key, params)`` in a worker: (its record, its notes). A note is (logger
    name, level, message template, message) of each ``sessile.*`` log record the task
    emitted and of each Python warning it raised (as ``Category: text (file:line)``)."""
    logger = logging.getLogger("sessile")
    handler = _Notes()
    logger.addHandler(handler)
    try:
        with warnings.catch_warnings(record=True) as caught:
            record = fn(root, key, params)
    finally:
        logger.removeHandler(handler)
    for w in caught:
        where = f"{w.filename.rsplit('/', 1)[-1]}:{w.lineno}"
        handler.notes.append(("sessile.study", logging.WARNING, f"{w.category.__name__} {where}",
                              f"{w.category.__name__}: {w.message} ({where})"))
    return record, handler.notes


def _log_notes(notes: list, seen: set) -> None:
    """Log each note whose (logger, level, template) is new in this run, once."""
    for name, level, template, message in notes:
        if (name, level, template) not in seen:
            seen.add((name, level, template))
            logging.getLogger(name).log(level, "%s", message)


def run_graph(nodes: dict[str, Node], store: Store, executor, *, progress: bool | None = None) -> GraphOutcome:
    """Run every node not already stored; see the module docstring."""
    from tqdm.auto import tqdm

    out = GraphOutcome()
    waiting = list(nodes)
    inflight: dict = {}   # future -> (kind, key, [names])
    by_key: dict = {}     # key -> future (two nodes with one key share a run)
    seen_notes: set = set()
    bar = tqdm(total=len(nodes), unit="task", desc="study", disable=None if progress is None else not progress,
               dynamic_ncols=True)

    def postfix():
        running = Counter(kind for kind, _, _ in inflight.values())
        bar.set_postfix_str(" ".join(f"{k}:{n}" for k, n in sorted(running.items())) or "-", refresh=True)

    try:
        while waiting or inflight:
            still = []
            for name in waiting:
                node = nodes[name]
                bad = [d for d in node.deps if d in out.failed]
                if bad:
                    out.failed[name] = f"skipped: needs {bad[0]}, which failed"
                    bar.update()
                    continue
                if not all(d in out.records for d in node.deps):
                    still.append(name)
                    continue
                try:
                    params = node.make({d: out.records[d] for d in node.deps})
                except Exception as exc:  # a bad frame choice etc.: this node fails, the rest go on
                    out.failed[name] = _one_line(exc)
                    log.error("%s: %s", name, out.failed[name])
                    bar.update()
                    continue
                key = task_key(node.kind, params)
                out.keys[name] = key
                if store.done(node.kind, key):
                    out.records[name] = store.record(node.kind, key)
                    out.cached.append(name)
                    bar.update()
                elif key in by_key:
                    inflight[by_key[key]][2].append(name)
                else:
                    fut = executor.submit(run_task, node.fn, str(store.root), key, params)
                    by_key[key] = fut
                    inflight[fut] = (node.kind, key, [name])
            waiting = still
            postfix()
            if not inflight:
                if waiting:  # pragma: no cover - a dependency cycle; build_graph makes none
                    raise RuntimeError(f"study graph stuck at {waiting[:3]}")
                break
            done, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
            for fut in done:
                kind, key, names = inflight.pop(fut)
                by_key.pop(key, None)
                try:
                    record, notes = fut.result()
                except Exception as exc:
                    msg = _one_line(exc)
                    for name in names:
                        out.failed[name] = msg
                        log.error("task %s (%s %s) failed: %s", name, kind, key, msg)
                else:
                    _log_notes(notes, seen_notes)
                    for name in names:
                        out.records[name] = record
                        out.computed.append(name)
                bar.update(len(names))
            postfix()
    finally:
        bar.close()
    return out
