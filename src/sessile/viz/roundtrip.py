"""The round-trip figure: the synthetic image with the true and the segmented outlines, and
the microdomains of the simulated and of the recovered colony side by side."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
from matplotlib.figure import Figure

from ..errors import InputError
from .colony import plot_colony

__all__ = ["roundtrip_figure", "outline_overlay"]


def outline_overlay(image, true_mask, pred_mask) -> np.ndarray:
    """(Y, X, 3) float RGB: ``image`` (Y, X) scaled to [0, 1] in grey, the outlines of
    ``true_mask`` in green and of ``pred_mask`` in magenta (both (Y, X) labels)."""
    from skimage.segmentation import find_boundaries

    img = np.asarray(image, dtype=np.float64)
    if img.ndim != 2 or np.shape(true_mask) != img.shape or np.shape(pred_mask) != img.shape:
        raise InputError(f"image: expected (Y, X) image and masks of one shape, got {img.shape}, "
                         f"{np.shape(true_mask)} and {np.shape(pred_mask)}")
    lo, hi = np.percentile(img, [0.5, 99.5])
    grey = np.clip((img - lo) / (hi - lo if hi > lo else 1.0), 0.0, 1.0)
    rgb = np.repeat(grey[..., None], 3, axis=2)
    rgb[find_boundaries(np.asarray(true_mask), mode="inner")] = (0.1, 0.9, 0.2)
    rgb[find_boundaries(np.asarray(pred_mask), mode="inner")] = (0.95, 0.1, 0.8)
    return rgb


def roundtrip_figure(rt, mapping: str = "linear", ct: float | None = None, source: str | None = None) -> Figure:
    """Three panels of a :class:`sessile.imaging.roundtrip.Roundtrip`: the image with the true
    (green) and segmented (magenta) outlines; the domains of the simulated colony; the domains
    of the colony recovered from ``source`` (default the segmenter's), drawn in the
    simulation's coordinates [d]. ``mapping``, ``ct``: the partition shown (default c_t: the
    analysis' representative one)."""
    from ..analysis.network.contacts import contact_network

    sources = [s for s in rt.recovered if s != "truth_masks"]
    source = source if source is not None else (sources[0] if sources else "truth_masks")
    if source not in rt.recovered:
        raise InputError(f"source: expected one of {', '.join(rt.recovered)}, got {source!r}")
    ct = rt.truth_result.representative_ct if ct is None else ct
    if (mapping, ct) not in rt.truth_result.partitions:
        raise InputError(f"mapping: ({mapping}, {ct}) was not analysed (have: "
                         f"{', '.join(f'{m} {c:g}' for m, c in rt.truth_result.partitions)})")
    colony, _, result = rt.recovered[source]
    fig = Figure(figsize=(15, 5.2), layout="constrained")
    ax_img, ax_true, ax_rec = fig.subplots(1, 3)
    ax_img.imshow(outline_overlay(rt.image, rt.true_mask, rt.masks[source]), interpolation="nearest")
    ax_img.set_title(f"image; outlines: true (green), {source} (magenta)")
    ax_img.set_axis_off()
    truth = rt.truth
    net = rt.truth_result.network
    plot_colony(truth, color_by="domain", labels=rt.truth_result.best_partition(mapping, ct).membership,
                edges=(net.i, net.j), ax=ax_true)
    row = rt.table[(rt.table["source"] == source) & (rt.table["mapping"] == mapping) & (rt.table["ct"] == ct)]
    n_true = int(row["domains_true"].iloc[0]) if len(row) else 0
    ax_true.set_title(f"simulated: {truth.n} cells, {n_true} domains ({mapping}, c_t = {ct:g})")
    shifted = replace(colony, x=colony.x + np.array(rt.origin)[None, :colony.x.shape[1]])
    rnet = contact_network(shifted, result.network.contact_distance)
    plot_colony(shifted, color_by="domain", labels=result.best_partition(mapping, ct).membership,
                edges=(rnet.i, rnet.j), ax=ax_rec)
    nmi = float(row["domain_nmi"].iloc[0]) if len(row) else float("nan")
    n_rec = int(row["domains_recovered"].iloc[0]) if len(row) else 0
    ax_rec.set_title(f"{source}: {colony.n} cells, {n_rec} domains; NMI {nmi:.3f}")
    for ax in (ax_true, ax_rec):
        ax.set_xlim(ax_true.get_xlim())
        ax.set_ylim(ax_true.get_ylim())
    return fig
