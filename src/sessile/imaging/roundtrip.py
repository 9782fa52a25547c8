"""The round trip: what segmentation does to cells, contacts and microdomains.

A simulated colony is rendered (:mod:`.render`), segmented (:mod:`.segment`) and imported
back as a colony (:func:`sessile.io.masks.import_masks`); the ground-truth masks are imported
the same way, without segmentation. Each recovered colony is scored against the simulation:

- **detection** (:func:`match_labels`): a segmented label matches a true one when their
  intersection over union is at least 0.5 (such a match is unique: two labels cannot both
  overlap one label by more than half of their union). Precision = matches / segmented
  labels, recall = matches / true labels, F1 their harmonic mean;
- **geometry** of the matched cells that survive the import (whole cells, off the border):
  the median centre error [d], axis-angle error [deg] and end-to-end length error [d] (3D:
  against the projected axis and length);
- **contact network** among the matched cells: edge precision = recovered edges that are true
  edges / recovered edges, recall = true edges recovered / true edges (both networks built
  with the analysis' contact distance, on the matched cells only, so that detection errors
  are not counted twice);
- **domains**, for every mapping and c_t: the NMI of the best partition (highest quality over
  the repeats) of the simulated colony and of the recovered colony, over the matched cells,
  and the number of domains of each (all cells).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

__all__ = ["Matching", "match_labels", "detection_scores", "edge_scores", "angle_error_deg",
           "geometry_errors", "domain_rows", "score_colony"]


@dataclass(frozen=True)
class Matching:
    """Matched labels of a true and a predicted mask.

    true, pred : (M,) int64 matched label values (true[k] matches pred[k]), ordered by true label;
    iou : (M,) float64 their intersection over union (>= the threshold);
    n_true, n_pred : numbers of labels in each mask (values > 0 present).
    """

    true: np.ndarray
    pred: np.ndarray
    iou: np.ndarray
    n_true: int
    n_pred: int


def _labels(name: str, a) -> np.ndarray:
    a = np.asarray(a)
    if a.ndim != 2 or not np.issubdtype(a.dtype, np.integer) or a.dtype == np.bool_:
        raise InputError(f"{name}: expected a 2D integer label image, got {a.dtype} of shape {a.shape}")
    if a.size and int(a.min()) < 0:
        raise InputError(f"{name}: labels must be >= 0, got {int(a.min())}")
    return a.astype(np.int64, copy=False)


def match_labels(true, pred, threshold: float = 0.5) -> Matching:
    """One-to-one matching of the labels of two (Y, X) masks with IoU >= ``threshold``.

    ``threshold`` must be at least 0.5, where a match is unique; every overlapping pair is
    counted in one pass over the pixels.
    """
    t, p = _labels("true", true), _labels("pred", pred)
    if t.shape != p.shape:
        raise InputError(f"pred: mask of shape {p.shape} differs from the true mask's {t.shape}")
    if not (0.5 <= float(threshold) <= 1.0):
        raise InputError(f"threshold: must lie in [0.5, 1] for a one-to-one matching, got {threshold!r}")
    area_t = np.bincount(t.ravel())
    area_p = np.bincount(p.ravel())
    n_true = int(np.count_nonzero(area_t[1:]))
    n_pred = int(np.count_nonzero(area_p[1:]))
    both = (t > 0) & (p > 0)
    tv, pv = t[both], p[both]
    key = tv * (int(p.max()) + 1) + pv
    pairs, inter = np.unique(key, return_counts=True)
    pt, pp = pairs // (int(p.max()) + 1), pairs % (int(p.max()) + 1)
    iou = inter / (area_t[pt] + area_p[pp] - inter)
    ok = iou >= threshold
    if float(threshold) == 0.5:
        # IoU exactly 0.5 can tie between two pairs; keep the larger IoU of each label
        order = np.lexsort((-iou[ok], pt[ok]))
        mt, mp, mi = pt[ok][order], pp[ok][order], iou[ok][order]
        first = np.concatenate([[True], mt[1:] != mt[:-1]]) if mt.size else np.zeros(0, bool)
        mt, mp, mi = mt[first], mp[first], mi[first]
        _, keep = np.unique(mp, return_index=True)
        keep = np.sort(keep)
        mt, mp, mi = mt[keep], mp[keep], mi[keep]
    else:
        mt, mp, mi = pt[ok], pp[ok], iou[ok]
    return Matching(true=mt.astype(np.int64), pred=mp.astype(np.int64), iou=mi.astype(np.float64),
                    n_true=n_true, n_pred=n_pred)


def _ratio(a: float, b: float) -> float:
    return a / b if b else math.nan


def detection_scores(m: Matching) -> dict:
    """precision, recall, F1 and counts of a :class:`Matching`."""
    k = int(m.true.size)
    precision, recall = _ratio(k, m.n_pred), _ratio(k, m.n_true)
    f1 = _ratio(2 * k, m.n_pred + m.n_true)
    return {"n_true": m.n_true, "n_segmented": m.n_pred, "n_matched": k,
            "precision": precision, "recall": recall, "f1": f1}


def edge_scores(true_edges, pred_edges) -> dict:
    """Edge precision and recall of two undirected edge lists over the same nodes.

    ``true_edges``, ``pred_edges``: (E, 2) integer arrays (either order within a pair).
    """
    def canon(e):
        e = np.asarray(e, dtype=np.int64).reshape(-1, 2)
        return {(int(a), int(b)) for a, b in np.sort(e, axis=1)}

    t, p = canon(true_edges), canon(pred_edges)
    common = len(t & p)
    return {"edges_true": len(t), "edges_recovered": len(p), "edge_precision": _ratio(common, len(p)),
            "edge_recall": _ratio(common, len(t))}


def angle_error_deg(u_true, u_pred) -> np.ndarray:
    """(N,) angle [deg, 0..90] between rod axes (N, 2) (a rod's axis has no sign)."""
    a = np.asarray(u_true, dtype=np.float64)
    b = np.asarray(u_pred, dtype=np.float64)
    c = np.abs(np.einsum("ij,ij->i", a, b)) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    return np.degrees(np.arccos(np.clip(c, 0.0, 1.0)))


def _projected_truth(colony):
    """(N, 2) unit axis and (N,) end-to-end length [d] of each cell's projection on the image
    plane (the cell itself in 2D)."""
    u = colony.u[:, :2]
    planar = np.linalg.norm(u, axis=1)
    flat = planar > 1e-9
    axis = np.where(flat[:, None], u / np.where(flat, planar, 1.0)[:, None], np.array([1.0, 0.0]))
    length = colony.diameter + np.maximum(colony.length - colony.diameter, 0.0) * planar
    return axis, length


def geometry_errors(truth, recovered, true_index, rec_index, origin) -> dict:
    """Median centre [d], angle [deg] and length [d] errors of matched cells.

    ``truth``: the simulated Colony; ``recovered``: the imported Colony (x = X/d, y = -Y/d);
    ``true_index``, ``rec_index``: (M,) matched cell indices into each; ``origin``: (x0, y0)
    [d] of the image (:attr:`sessile.imaging.render.Frame.origin`).
    """
    ti = np.asarray(true_index, dtype=np.int64)
    ri = np.asarray(rec_index, dtype=np.int64)
    if ti.size == 0:
        return {"centre_error_median": math.nan, "angle_error_median_deg": math.nan,
                "length_error_median": math.nan, "length_bias_median": math.nan}
    x0, y0 = origin
    shifted = recovered.x[ri, :2] + np.array([x0, y0])
    centre = np.linalg.norm(shifted - truth.x[ti, :2], axis=1)
    axis, length = _projected_truth(truth)
    angle = angle_error_deg(axis[ti], recovered.u[ri, :2])
    dl = recovered.length[ri] - length[ti]
    return {"centre_error_median": float(np.median(centre)), "angle_error_median_deg": float(np.median(angle)),
            "length_error_median": float(np.median(np.abs(dl))), "length_bias_median": float(np.median(dl))}


def domain_rows(truth_result, rec_result, true_index, rec_index) -> list[dict]:
    """One dict per (mapping, c_t) of two :class:`~sessile.reporting.pipeline.AnalysisResult`:
    the NMI of their best partitions on the matched cells and each one's number of domains."""
    from ..analysis.detection.similarity import nmi

    rows = []
    ti = np.asarray(true_index, dtype=np.int64)
    ri = np.asarray(rec_index, dtype=np.int64)
    for (mapping, ct) in truth_result.partitions:
        a = truth_result.best_partition(mapping, ct).membership
        b = rec_result.best_partition(mapping, ct).membership
        rows.append({
            "mapping": mapping, "ct": ct,
            "domain_nmi": nmi(a[ti], b[ri]) if ti.size else math.nan,
            "domains_true": int(np.unique(a).size), "domains_recovered": int(np.unique(b).size),
            "mean_domain_size_true": float(a.size / np.unique(a).size),
            "mean_domain_size_recovered": float(b.size / np.unique(b).size),
        })
    return rows


def recovered_colony(mask_path, diameter_px: float):
    """Import the label mask at ``mask_path`` with :func:`sessile.io.masks.import_masks` (d
    given) and return (the Colony, (N,) the label of each of its cells, the MaskImport).

    The importer keeps the cells of :func:`sessile.io.masks.measure_labels` in its order, so
    measuring the same mask with the same rules gives each colony cell's label."""
    from ..io.masks import import_masks, iter_mask_frames, measure_labels

    result = import_masks([mask_path], diameter_px=diameter_px)
    colony = result.timelapse.colonies[-1]
    (_, labels), = list(iter_mask_frames([mask_path]))
    cells = measure_labels(labels)
    if cells.n != colony.n:  # the two paths apply the same rules; a mismatch is a bug
        raise RuntimeError(f"{mask_path}: {cells.n} measured cells but {colony.n} imported")
    return colony, cells.label.astype(np.int64), result


def score_colony(truth, truth_result, true_mask, pred_mask, recovered, rec_labels, origin, config):
    """Every score of one recovered colony against the simulation (module docstring): (one
    dict per (mapping, c_t) with the detection, geometry, edge and domain columns, the
    recovered colony's AnalysisResult).

    ``truth``: simulated Colony; ``truth_result``: its AnalysisResult; ``true_mask``,
    ``pred_mask``: (Y, X) labels (truth: cell index + 1); ``recovered``: the imported Colony
    and ``rec_labels`` (N_rec,) its cells' labels in ``pred_mask``; ``origin``: (x0, y0) [d];
    ``config``: the AnalysisConfig of ``truth_result``.
    """
    from ..analysis.network.contacts import contact_network
    from ..reporting.pipeline import analyze_colony

    matching = match_labels(true_mask, pred_mask)
    row = detection_scores(matching)
    lookup = np.full(int(max(pred_mask.max(), rec_labels.max(initial=0))) + 1, -1, dtype=np.int64)
    lookup[rec_labels] = np.arange(rec_labels.size)
    rec_index = lookup[matching.pred]
    kept = rec_index >= 0
    true_index = matching.true[kept] - 1
    rec_index = rec_index[kept]
    row["n_imported"] = int(recovered.n)
    row["n_compared"] = int(true_index.size)
    row.update(geometry_errors(truth, recovered, true_index, rec_index, origin))
    if true_index.size >= 2:
        nt = contact_network(truth.subset(true_index), config.contact_distance)
        nr = contact_network(recovered.subset(rec_index), config.contact_distance)
        row.update(edge_scores(np.column_stack([nt.i, nt.j]), np.column_stack([nr.i, nr.j])))
    else:
        row.update({"edges_true": 0, "edges_recovered": 0, "edge_precision": math.nan, "edge_recall": math.nan})
    rec_result = analyze_colony(recovered, config)
    return [{**d, **row} for d in domain_rows(truth_result, rec_result, true_index, rec_index)], rec_result


@dataclass
class Roundtrip:
    """What :func:`run_roundtrip` found: ``table`` (pandas, one row per source x mapping x c_t),
    the truth and recovered colonies and analyses, the rendered image and the masks."""

    table: object
    truth: object
    truth_result: object
    recovered: dict
    image: np.ndarray
    true_mask: np.ndarray
    masks: dict
    origin: tuple
    record: dict


def run_roundtrip(path, out_dir, params=None, *, frame: int | None = None, seed: int = 0,
                  method: str = "classical", config=None, gpu: bool = False) -> Roundtrip:
    """Render frame ``frame`` of the trajectory ``path``, segment it with ``method``, import the
    segmented and the ground-truth masks, analyse everything with ``config`` (an
    AnalysisConfig), score it, and write into ``out_dir``: the synth files, ``segmented.tif``,
    ``truth_masks.h5`` and ``recovered.h5`` (the imports), ``roundtrip.csv``."""
    from pathlib import Path

    import pandas as pd
    import tifffile

    from ..config import AnalysisConfig
    from ..io.safe import atomic_path
    from ..io.trajectory import read_colony
    from ..io.tracking import write_timelapse
    from ..reporting.pipeline import analyze_colony
    from .render import ImagingParams, synthesise, write_tiff
    from .segment import check_method, segment_image

    method = check_method(method)  # before rendering: a missing extra fails at once
    params = ImagingParams() if params is None else params
    config = AnalysisConfig() if config is None else config
    out = Path(out_dir)
    record = synthesise(path, out, params, frame=frame, seed=seed)
    k = record["frames"][0]
    truth = read_colony(path, k)
    image = tifffile.imread(out / "image.tif")
    true_mask = tifffile.imread(out / "masks.tif")
    d_px = record["diameter_px"]
    origin = tuple(record["origin_d"])
    segmented = segment_image(image, d_px, method=method, modality=params.modality, gpu=gpu)
    if not segmented.any():
        raise InputError(f"--method {method}: the segmenter found no cell in the image")
    write_tiff(out / "segmented.tif", segmented.astype(np.uint32 if segmented.max() >= 65535 else np.uint16))
    truth_result = analyze_colony(truth, config)
    rows, recovered, masks = [], {}, {"truth_masks": true_mask, method: segmented}
    for source, mask_file, h5 in (("truth_masks", "masks.tif", "truth_masks.h5"), (method, "segmented.tif", "recovered.h5")):
        colony, labels, imported = recovered_colony(out / mask_file, d_px)
        write_timelapse(out / h5, imported.timelapse, source={
            "importer": "masks", "files": [str(out / mask_file)], "diameter_px": d_px,
            "diameter_from": "sessile synth", "pixel_size_um": params.pixel_size_um,
            "y_axis": "up (y = -row / d)", "origin_d": list(origin), "labels": imported.report.line()}, overwrite=True)
        scored, result = score_colony(truth, truth_result, true_mask, masks[source], colony, labels, origin, config)
        rows += [{"source": source, **r} for r in scored]
        recovered[source] = (colony, labels, result)
    table = pd.DataFrame(rows)
    with atomic_path(out / "roundtrip.csv") as tmp:
        table.to_csv(tmp, index=False)
    return Roundtrip(table=table, truth=truth, truth_result=truth_result, recovered=recovered, image=image,
                     true_mask=true_mask, masks=masks, origin=origin, record=record)
