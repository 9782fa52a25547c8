"""The study's task functions, run in the workers: grow a colony, analyse a frame,
import and analyse a real colony, follow a colony's domains through its frames
(``[temporal]``).

With an ``[imaging]`` section the simulated frames an analysis or temporal task reads are
first seen through a microscope (:func:`image_colonies`): rendered, segmented and imported
back as label masks; the task then analyses the imported colony. Real colonies are already
imaged (CellProfiler tables, label masks, or a sessile file of their import) and are
analysed as imported.

Each is a top-level function ``run_<kind>(root, key, params) -> record`` (picklable for
a process pool and for dask) that writes its payload atomically into the
:class:`~sessile.study.store.Store` at ``root``, then its JSON record, and returns the
record. ``params`` is the JSON-able dict that the key was computed from.

The rows of the tables (:mod:`sessile.study.tables`) that one analysis contributes are
built here by :func:`analyse_snapshot`, from the
:class:`~sessile.reporting.pipeline.AnalysisResult` of
:func:`~sessile.reporting.pipeline.analyze_colony`.
"""
from __future__ import annotations

import hashlib
import math
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import sparse

from ..colony import Colony
from ..config import AnalysisConfig, Config
from .store import Store, atomic_path

__all__ = ["run_grow", "run_analyse", "run_real", "run_temporal", "analyse_snapshot", "downsample_consensus",
           "file_digest", "bundled_k12", "image_colonies", "image_seed", "temporal_tables", "CONSENSUS_SIZE"]

#: Consensus matrices are stored averaged down to at most this many rows and columns.
CONSENSUS_SIZE = 400

#: C2(r) of the study reaches out to min(R - margin, C2_RMAX) [d] (R: the colony's
#: enclosing radius), beyond the pipeline's default (the margin, 2 <l_split>), so that
#: the first zero crossing stays inside the range as the features grow (Fig 5.12).
C2_RMAX = 30.0
C2_WIDTH = 0.5

#: Generations between the samples of N(t) in the growth table (Fig 5.2).
GROWTH_STEP = 0.05

#: Contacts with c = |u_i . u_j| above this are "more parallel than perpendicular".
PARALLEL = 1.0 / math.sqrt(2.0)


def bundled_k12() -> Path:
    from ..io.experimental import example_k12_path

    return example_k12_path()


def file_digest(path) -> str:
    """blake2b of a file's bytes (a real colony's result changes when its file does)."""
    h = hashlib.blake2b(digest_size=16)
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# ----------------------------------------------------------------------------- grow
def run_grow(root: str, key: str, params: dict) -> dict:
    """Grow colony ``params["colony"]`` with ``params["config"]`` (JSON of a Config whose
    run.until_time and run.frame_interval the study set) into ``tasks/grow/<key>.h5``."""
    from ..io.trajectory import Trajectory
    from ..simulation import Simulation
    from ..writers import TrajectoryOutput

    store = Store(root)
    cfg = Config.from_json(params["config"])
    final = store.payload_path("grow", key, ".h5")
    start = time.perf_counter()
    with atomic_path(final, create=False) as tmp:
        sim = Simulation(cfg)
        sim.attach(TrajectoryOutput(tmp, interval=cfg.run.frame_interval))
        sim.run(until_time=cfg.run.until_time, progress=False)
    with Trajectory(final) as traj:
        info = traj.frames_info()
        lineage = traj.lineage()
    rate = cfg.growth.rate
    # N(t) between frames (Fig 5.2) from the lineage: cells born by t minus cells divided
    # by t, on a grid of whole steps (t = step * dt, as the simulation computes it, so a
    # division at a grid time is counted exactly)
    every = max(1, round(GROWTH_STEP * math.log(2) / rate / cfg.run.dt))
    steps = np.arange(0, sim.step + 1, every)
    t = steps * cfg.run.dt
    born = np.sort(lineage["birth_time"].to_numpy(float))
    died = np.sort(lineage["division_time"].to_numpy(float))
    died = died[np.isfinite(died)]
    n_t = np.searchsorted(born, t, side="right") - np.searchsorted(died, t, side="right")
    record = {
        "kind": "grow", "key": key, "colony": params["colony"], "seed": cfg.run.seed,
        "frames": [{"frame": f["index"], "t": f["t"], "generation": f["t"] * rate / math.log(2), "N": f["n"]}
                   for f in info],
        "growth": {"t": t.tolist(), "N": n_t.astype(int).tolist()},
        "seconds": time.perf_counter() - start, "mean_substeps": sim.mean_substeps,
    }
    store.write_record("grow", key, record)
    return record


# ----------------------------------------------------------------------------- analyse
def analysis_config(common: dict, opts: dict) -> AnalysisConfig:
    return AnalysisConfig(mappings=list(opts["mappings"]), ct=list(opts["ct"]), repeats=int(opts["repeats"]),
                          algorithm=common["algorithm"], contact_distance=common["contact_distance"],
                          bulk_margin=common["bulk_margin"], seed=common["seed"], resamples=0)


def downsample_consensus(matrix, order: np.ndarray, size: int = CONSENSUS_SIZE) -> np.ndarray:
    """The consensus matrix in ``order`` (RCM), averaged in blocks down to at most
    ``size`` x ``size`` (dense float32); exact when N <= size."""
    m = sparse.csr_array(matrix)
    n = m.shape[0]
    m = m[order][:, order]
    if n <= size:
        return m.toarray().astype(np.float32)
    block = np.minimum((np.arange(n) * size) // n, size - 1)
    s = sparse.csr_array((np.ones(n), (np.arange(n), block)), shape=(n, size))
    counts = np.bincount(block, minlength=size).astype(np.float64)
    small = (s.T @ m @ s).toarray() / np.outer(counts, counts)
    return small.astype(np.float32)


def _generation(colony: Colony, meta: dict) -> float:
    if meta["source"] == "real":
        return math.log2(max(colony.n, 1) / 2.0)
    return colony.t * meta["rate"] / math.log(2)


def analyse_snapshot(colony: Colony, meta: dict, common: dict, opts: dict) -> dict:
    """Table rows (DataFrames keyed by table name) and consensus arrays for one snapshot.

    ``meta``: source ("sim"/"real"), colony (index or label), frame, rate alpha (sim);
    ``common``: contact_distance, algorithm, bulk_margin, seed, edge_width;
    ``opts``: analysis ("series"/"sweep"/"match"), mappings, ct, repeats, and the
    optional products: colony_level (frames, profiles, distributions; C2 out to
    ``c2_rmax`` [d] when given), domain_size_ct
    (and domain_size_mappings, default all),
    resample_n and resample_ct, nmi, consensus_ct, memberships_ct. The consensus at
    consensus_ct is built on the cells of ``AnalysisResult.consensus_cells`` (all cells up
    to :data:`~sessile.analysis.detection.similarity.CONSENSUS_CELLS`, else the central
    window), then averaged down to :data:`CONSENSUS_SIZE`.
    """
    from ..analysis.geometry import smallest_enclosing_circle
    from ..analysis.measures.domains import enclosing_radius
    from ..reporting.pipeline import analyze_colony
    from ..analysis.detection.resampling import resampled_network_test
    from ..analysis.detection.similarity import consensus_matrix, consensus_order, nmi
    from ..analysis.geometry import cell_area, centre_of_mass
    from ..analysis.measures.correlation import polar_pair_correlation

    cfg = analysis_config(common, opts)
    result = analyze_colony(colony, cfg)
    gen = _generation(colony, meta)
    keys = {"source": meta["source"], "colony": meta["colony"], "frame": meta["frame"], "t": float(colony.t),
            "generation": gen, "N": colony.n}
    pkeys = {**keys, "analysis": opts["analysis"]}
    out: dict = {}

    # partitions (summary over repeats) and repeats
    summ = result.summary.copy()
    keep = [c for c in summ.columns if c.endswith(("_mean", "_std")) and c not in
            ("contact_number_mean", "bulk_contact_number_mean", "contact_angle_mean", "packing_fraction_mean",
             "bulk_packing_fraction_mean")] + ["mapping", "ct", "repeats", "algorithm"]
    summ = summ[[c for c in summ.columns if c in keep]]
    if opts.get("resample_n"):
        res = []
        for name in dict.fromkeys(m for m, _ in result.partitions):
            for ct in opts.get("resample_ct", []):
                if (name, ct) not in result.partitions:
                    continue
                test = resampled_network_test(result.network, name, ct, n_resamples=opts["resample_n"], repeats=1,
                                              seed=common["seed"], algorithm=common["algorithm"],
                                              **_mapping_params(name, cfg))
                res.append({"mapping": name, "ct": ct, "resamples": opts["resample_n"],
                            "resample_observed_size_mean": test.observed_mean,
                            "resample_permuted_size_mean": test.resampled_mean,
                            "resample_F": test.statistic, "resample_p": test.pvalue})
        if res:
            summ = summ.merge(pd.DataFrame(res), on=["mapping", "ct"], how="left")
    out["partitions"] = _with_keys(summ, pkeys)
    rep = result.repeats.drop(columns=["algorithm"])
    out["repeats"] = _with_keys(rep, pkeys)

    # colony-level measures
    if opts.get("colony_level"):
        m = result.measures
        row = m.row(colony, result.network)
        angles = m.contacts.angle
        circle = smallest_enclosing_circle(colony.x[:, :2])
        c = centre_of_mass(colony)
        rel = colony.x[:, :2] - c
        r = np.hypot(rel[:, 0], rel[:, 1])
        u = colony.u[:, :2] / np.linalg.norm(colony.u[:, :2], axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            sr = np.abs(np.einsum("ij,ij->i", u, rel)) / r
        to_edge = circle.radius - np.hypot(colony.x[:, 0] - circle.x, colony.x[:, 1] - circle.y)
        valid = r > 0
        bulk = m.contacts.bulk & valid
        edge = (to_edge < common["edge_width"]) & valid
        rmax = opts.get("c2_rmax")
        p = m.pair_correlation
        if rmax:
            reach = max(m.margin, min(circle.radius - m.margin, float(rmax)))
            p = polar_pair_correlation(colony, bins=np.arange(0.0, reach + C2_WIDTH / 2, C2_WIDTH), margin=m.margin)
        row["C2_zero_crossing"] = p.zero_crossing
        frame_row = {**keys, **{k: row[k] for k in ("n_contacts", "contact_number_mean", "n_bulk",
                                                    "bulk_contact_number_mean", "contact_angle_mean", "S",
                                                    "C2_zero_crossing", "packing_fraction_mean",
                                                    "bulk_packing_fraction_mean", "bulk_margin")},
                     "parallel_fraction": float(np.mean(angles > PARALLEL)) if angles.size else math.nan,
                     "bulk_S_r": float(sr[bulk].mean()) if bulk.any() else math.nan,
                     "edge_S_r": float(sr[edge].mean()) if edge.any() else math.nan,
                     "colony_radius": float(circle.radius)}
        out["frames"] = pd.DataFrame([frame_row])
        prof = []
        g = m.radial_distribution
        prof.append(_profile(keys, "g", g.r, g.g, np.full(g.r.shape, np.nan)))
        prof.append(_profile(keys, "C2", p.r, p.c2, p.count))
        prof.append(_profile(keys, "S_r", m.radial_order.r, m.radial_order.value, m.radial_order.count))
        prof.append(_profile(keys, "eta", m.radial_packing.r, m.radial_packing.value, m.radial_packing.count))
        out["profiles"] = pd.concat(prof, ignore_index=True)
        nc = m.contacts.contact_number.astype(np.int64)
        counts = np.bincount(nc, minlength=1) if nc.size else np.zeros(1, np.int64)
        k = np.arange(counts.size)
        hist_c, edges = np.histogram(np.clip(angles, 0, 1), bins=50, range=(0.0, 1.0))
        out["distributions"] = pd.concat([
            pd.DataFrame({**keys, "quantity": "contact_number", "lo": k - 0.5, "hi": k + 0.5, "count": counts}),
            pd.DataFrame({**keys, "quantity": "contact_angle", "lo": edges[:-1], "hi": edges[1:], "count": hist_c}),
        ], ignore_index=True)

    # domains of the best repeat
    area = cell_area(colony.length, colony.diameter)
    ds_rows = []
    for (name, ct), parts in result.partitions.items():
        if ct not in opts.get("domain_size_ct", []) or name not in opts.get("domain_size_mappings", [name]):
            continue
        best = result.best_partition(name, ct)
        lab = best.membership
        radii = enclosing_radius(colony, lab)
        sizes = np.bincount(lab)
        areas = np.bincount(lab, weights=area)
        ds_rows.append(pd.DataFrame({**pkeys, "mapping": name, "ct": ct, "domain": radii.labels,
                                     "size": sizes[radii.labels], "area": areas[radii.labels],
                                     "radius": radii.radius}))
    if ds_rows:
        out["domain_sizes"] = pd.concat(ds_rows, ignore_index=True)

    # NMI between repeats and between mappings (Fig 5.8)
    if opts.get("nmi"):
        names = list(dict.fromkeys(m for m, _ in result.partitions))
        rows = []
        for ct in cfg.ct:
            for ia, a in enumerate(names):
                for b in names[ia:]:
                    pa, pb = result.partitions[(a, ct)], result.partitions[(b, ct)]
                    pairs = ([(x, y) for i, x in enumerate(pa) for y in pa[i + 1:]] if a == b
                             else [(x, y) for x in pa for y in pb])
                    memo: dict = {}
                    for x, y in pairs:
                        kk = (x.membership.tobytes(), y.membership.tobytes())
                        if kk not in memo:
                            memo[kk] = 1.0 if kk[0] == kk[1] else nmi(x.membership, y.membership)
                        rows.append((ct, a, b, memo[kk]))
        out["nmi"] = pd.DataFrame({**{k: keys[k] for k in ("source", "colony", "frame", "generation", "N")},
                                   "ct": [r[0] for r in rows], "mapping_a": [r[1] for r in rows],
                                   "mapping_b": [r[2] for r in rows], "value": [r[3] for r in rows]})

    # memberships for the colony drawings (Fig 5.7)
    mem = []
    for (name, ct), parts in result.partitions.items():
        if ct in opts.get("memberships_ct", []) and name == "linear":
            mem.append(pd.DataFrame({"colony": meta["colony"], "frame": meta["frame"], "generation": gen,
                                     "mapping": name, "ct": ct, "id": colony.id,
                                     "domain": result.best_partition(name, ct).membership}))
    if mem:
        out["memberships"] = pd.concat(mem, ignore_index=True)

    consensus = {}
    cct = opts.get("consensus_ct")
    if cct is not None:
        for name in dict.fromkeys(m for m, _ in result.partitions):
            if (name, cct) in result.partitions:
                # the analysis' bounded window: all cells up to CONSENSUS_CELLS, else the central ones
                cells = result.consensus_cells if result.consensus_cells.size < result.colony.n else None
                mat = consensus_matrix(result.partitions[(name, cct)], cells=cells)
                consensus[f"{name}_g{gen:g}_ct{cct:g}"] = downsample_consensus(mat, consensus_order(mat))
    return {"tables": out, "consensus": consensus, "timings": dict(result.timings)}


def _mapping_params(name: str, cfg: AnalysisConfig) -> dict:
    return {"linear": {"exponent": cfg.linear_exponent},
            "sigmoid": {"steepness": cfg.sigmoid_steepness}}.get(name, {})


def _with_keys(df: pd.DataFrame, keys: dict) -> pd.DataFrame:
    df = df.reset_index(drop=True)
    head = pd.DataFrame({k: [v] * len(df) for k, v in keys.items()})
    return pd.concat([head, df], axis=1)


def _profile(keys: dict, quantity: str, r, value, count) -> pd.DataFrame:
    return pd.DataFrame({**keys, "quantity": quantity, "r": np.asarray(r, float), "value": np.asarray(value, float),
                         "count": np.asarray(count, float)})


# ----------------------------------------------------------------------------- imaging
def image_seed(base: int, colony: int, frame: int) -> int:
    """Seed of the camera noise of frame ``frame`` of colony ``colony`` (numpy SeedSequence of
    the three, so that every frame of every colony has its own noise)."""
    return int(np.random.SeedSequence([int(base), int(colony), int(frame)]).generate_state(1, np.uint64)[0])


def image_colonies(colonies: list, imaging: dict, seeds) -> tuple[list, pd.DataFrame]:
    """The colonies as a microscope and a segmenter see them, and the lineage of the import.

    ``colonies``: T simulated snapshots (lengths in d); ``imaging``: ``{"optics": ImagingParams
    fields, "method": segmentation method}``; ``seeds``: T camera-noise seeds. All frames are
    rendered in one image frame (:func:`sessile.imaging.render.image_geometry`), so that a
    time-lapse's masks overlap from frame to frame; each is segmented
    (:func:`sessile.imaging.segment.segment_image`), and the (T, Y, X) label stack goes through
    :func:`sessile.io.masks.import_masks` at d = diameter_um / pixel_size_um px, which measures
    the cells as rods and tracks them. Returns (T imported Colony, each with its simulated
    time t [sqrt(d/g)] and step; a DataFrame ``id, parent`` of the import's lineage)."""
    import dataclasses
    import tempfile

    from ..imaging.render import ImagingParams, image_geometry, render_frame, write_tiff
    from ..imaging.segment import segment_image
    from ..io.masks import import_masks

    params = ImagingParams(**imaging["optics"])
    d_px = params.diameter_px
    origin, shape = image_geometry(colonies, d_px)
    masks = []
    for colony, seed in zip(colonies, seeds):
        frame = render_frame(colony, params, seed=int(seed), origin=origin, shape=shape)
        masks.append(segment_image(frame.image, d_px, method=imaging["method"], modality=params.modality))
    stack = np.stack(masks).astype(np.uint32)
    with tempfile.TemporaryDirectory(prefix="sessile-imaging-") as tmp:
        path = Path(tmp) / "masks.tif"
        write_tiff(path, stack)
        imported = import_masks(path, diameter_px=d_px)
    out = [dataclasses.replace(c, t=float(src.t), step=int(src.step))
           for c, src in zip(imported.timelapse.colonies, colonies)]
    rows = imported.timelapse.lineage
    lineage = pd.DataFrame({"id": np.concatenate([np.asarray(r[0], np.int64) for r in rows]),
                            "parent": np.concatenate([np.asarray(r[1], np.int64) for r in rows])})
    return out, lineage


def run_analyse(root: str, key: str, params: dict) -> dict:
    """Analyse frame ``params["frame"]`` of the colony grown by task ``params["grow"]`` (its
    micrograph's segmentation when ``params["imaging"]`` is given)."""
    from ..io.trajectory import read_colony

    store = Store(root)
    start = time.perf_counter()
    path = store.payload_path("grow", params["grow"], ".h5")
    colony = read_colony(path, params["frame"])
    imaging = params.get("imaging")
    if imaging is not None:
        n_sim = colony.n
        (colony,), _ = image_colonies([colony], imaging,
                                      [image_seed(imaging["seed"], params["colony"], params["frame"])])
    meta = {"source": "sim", "colony": params["colony"], "frame": params["frame"], "rate": params["rate"]}
    payload = analyse_snapshot(colony, meta, params["common"], params["opts"])
    store.write_pickle("analyse", key, payload)
    record = {"kind": "analyse", "key": key, "colony": params["colony"], "frame": params["frame"],
              "analysis": params["opts"]["analysis"], "N": colony.n,
              "seconds": time.perf_counter() - start, "timings": payload["timings"]}
    if imaging is not None:
        record["N_simulated"] = n_sim
    store.write_record("analyse", key, record)
    return record


# ----------------------------------------------------------------------------- temporal
def temporal_tables(result, sweep: pd.DataFrame, colony, rate: float, threshold: float) -> dict:
    """The study's temporal table rows (:mod:`sessile.study.tables`) of one colony.

    ``result``: the :class:`~sessile.analysis.temporal.TemporalDomains` at the chosen omega;
    ``sweep``: :func:`~sessile.analysis.temporal.omega_sweep`'s table; ``rate``: alpha, which
    turns times t [sqrt(d/g)] into generations g = t alpha / ln 2.
    """
    from ..reporting.temporal import frames_table

    data = result.data
    per_gen = rate / math.log(2)
    gen_of = dict(zip(data.frames.tolist(), (data.times * per_gen).tolist()))
    head = {"colony": colony, "mapping": data.mapping, "ct": data.ct}
    sw = sweep.copy()
    sw["mean_lifetime"] = sw["mean_lifetime"] * per_gen  # [generations]
    sw["recommended"] = sw["omega"].to_numpy(float) == result.omega
    fr = frames_table(result)
    fr.insert(1, "generation", fr["t"] * per_gen)
    ev = result.events(threshold).copy()
    ev.insert(2, "generation", ev["frame"].map(gen_of).astype(float))
    life = result.lifetimes(threshold).copy()
    life["generation_first"] = life["t_first"] * per_gen
    life["generation_last"] = life["t_last"] * per_gen
    life["lifetime"] = life["lifetime"] * per_gen  # [generations]
    omega = {"omega": result.omega}
    return {"temporal_sweep": _with_keys(sw, head), "temporal_frames": _with_keys(fr, {**head, **omega}),
            "temporal_events": _with_keys(ev, {**head, **omega}),
            "temporal_lifetimes": _with_keys(life, {**head, **omega})}


def run_temporal(root: str, key: str, params: dict) -> dict:
    """Temporal domains of frames ``params["frames"]`` of the colony grown by task
    ``params["grow"]`` (their micrographs' segmentations, tracked, with ``params["imaging"]``):
    the omega sweep over ``params["omega"]``, then the recommended omega's (a single omega:
    that one) events and lifetimes at the Jaccard ``params["threshold"]``."""
    from ..analysis.temporal import omega_sweep, prepare_frames, recommend_omega, temporal_domains
    from ..io.trajectory import Trajectory
    from ..reporting.pipeline import build_mappings

    store = Store(root)
    start = time.perf_counter()
    frames = [int(f) for f in params["frames"]]
    with Trajectory(store.payload_path("grow", params["grow"], ".h5")) as traj:
        colonies = [traj.frame(k) for k in frames]
        lineage = traj.lineage()
    imaging = params.get("imaging")
    if imaging is not None:
        colonies, lineage = image_colonies(colonies, imaging,
                                           [image_seed(imaging["seed"], params["colony"], f) for f in frames])
    cfg = AnalysisConfig(mappings=[params["mapping"]], ct=[params["ct"]], contact_distance=params["contact_distance"])
    mapping = next(iter(build_mappings(cfg).values()))
    data = prepare_frames(colonies, frames=frames, lineage=lineage, mapping=mapping, ct=params["ct"],
                          contact_distance=params["contact_distance"])
    omegas = list(params["omega"])
    sweep = omega_sweep(data, omegas, seed=params["seed"], threshold=params["threshold"])
    chosen = recommend_omega(sweep) if len(omegas) > 1 else float(omegas[0])
    result = temporal_domains(data, omega=chosen, seed=params["seed"])
    tables = temporal_tables(result, sweep, params["colony"], params["rate"], params["threshold"])
    store.write_pickle("temporal", key, {"tables": tables, "consensus": {}})
    record = {"kind": "temporal", "key": key, "colony": params["colony"], "frames": frames, "omega": chosen,
              "N": [int(n) for n in data.sizes], "seconds": time.perf_counter() - start}
    store.write_record("temporal", key, record)
    return record


def import_real(params: dict) -> Colony:
    file = bundled_k12() if params["file"] == "bundled:k12" else Path(params["file"])
    importer = params["importer"]
    if importer == "auto":
        from .spec import auto_importer

        importer = auto_importer(file)
    if importer == "masks":
        from ..io.masks import import_masks

        colonies = import_masks(file, diameter_px=params["diameter_px"]).timelapse.colonies
        k = -1 if params["frame"] is None else params["frame"]
        if not -len(colonies) <= k < len(colonies):
            from ..errors import InputError

            raise InputError(f"{file}: frame {k} is not in the mask time-lapse (frames 0 to {len(colonies) - 1})")
        return colonies[k]
    if importer == "sessile":
        from ..io.trajectory import read_colony

        return read_colony(file, -1 if params["frame"] is None else params["frame"])
    from ..io.cellprofiler import read_cellprofiler_frame

    data = read_cellprofiler_frame(file, params["frame"])
    return data.to_colony(params["diameter_px"])


def run_real(root: str, key: str, params: dict) -> dict:
    """Import real colony ``params["label"]`` (its one-frame file goes to
    ``tasks/real/<key>.h5``) and analyse it: colony-level measures and every sweep
    mapping at every sweep c_t, domain sizes kept at each."""
    import json

    from ..io.trajectory import write_colony

    store = Store(root)
    start = time.perf_counter()
    colony = import_real(params)
    final = store.payload_path("real", key, ".h5")
    with atomic_path(final, create=False) as tmp:
        write_colony(tmp, colony, source=json.dumps({"study_real": params["label"], "file": params["file"],
                                                     "frame": params["frame"]}))
    meta = {"source": "real", "colony": params["label"], "frame": 0, "rate": None}
    payload = analyse_snapshot(colony, meta, params["common"], params["opts"])
    store.write_pickle("real", key, payload)
    record = {"kind": "real", "key": key, "label": params["label"], "N": colony.n,
              "seconds": time.perf_counter() - start, "timings": payload["timings"], "pid": os.getpid()}
    store.write_record("real", key, record)
    return record
