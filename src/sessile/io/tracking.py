"""Link the cells of consecutive frames of a time-lapse, and turn the links into a lineage.

Segmenters number their labels afresh in every frame, so a cell is followed by how its pixels
overlap between frames (:func:`overlap_matrix`, :func:`link_frames`):

1. **Same cell.** A one-to-one assignment between the cells of frame k-1 and frame k that
   maximises the summed intersection-over-union (IoU), solved exactly with SciPy's
   ``linear_sum_assignment``. A pair is allowed when its IoU is at least ``min_iou``.
2. **Division.** One cell becomes two cells that overlap it. A cell of frame k left without a
   partner in step 1 is a daughter of the frame-(k-1) cell i when at least ``min_inside`` of
   its area lies on i and i's partner from step 1 also lies at least ``min_inside`` on i.
   Each mother takes at most one such extra daughter: a second ``linear_sum_assignment``,
   between the unmatched cells and the matched mothers, maximising the overlapped fraction.
3. Any other cell of frame k starts a new track (it came into view, or was missed before).

:class:`LineageBuilder` turns each frame's links into ids and a division table exactly as a
simulation writes them (:mod:`sessile.simulation`): a cell keeps its id while it lives; at a
division the mother's id ends and both daughters get new ids, with the mother as parent.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

__all__ = ["overlap_matrix", "link_frames", "Links", "LineageBuilder", "Timelapse", "write_timelapse", "MIN_IOU",
           "MIN_INSIDE"]

#: Smallest IoU of a cell with itself one frame later (a mother and one of its daughters
#: have an IoU near 0.5, a cell with itself 0.6-0.9 at usual frame rates).
MIN_IOU = 0.2
#: Smallest fraction of a daughter's area that lies on its mother (the daughters at a colony's
#: edge are pushed outwards while they form: 0.45-0.5 of them lies on the mother at 12 % growth per frame).
MIN_INSIDE = 0.3


def overlap_matrix(prev: np.ndarray, cur: np.ndarray, n_prev: int, n_cur: int):
    """Pixel overlap of every pair of cells of two frames.

    ``prev`` and ``cur`` are (Y, X) integer images of cell indices (-1 = no cell), of
    ``n_prev`` and ``n_cur`` cells. Returns a SciPy CSR matrix (n_prev, n_cur) of pixel counts.
    """
    both = (prev >= 0) & (cur >= 0)
    a = prev[both].astype(np.int64)
    b = cur[both].astype(np.int64)
    data = np.ones(a.size, dtype=np.int64)
    return coo_matrix((data, (a, b)), shape=(n_prev, n_cur)).tocsr()


@dataclass
class Links:
    """How the cells of frame k continue those of frame k-1.

    Attributes
    ----------
    predecessor : (n_cur,) int64
        For each cell of frame k, the frame-(k-1) cell it continues or divided from; -1
        for a cell that starts a new track.
    """

    predecessor: np.ndarray


def link_frames(overlap, area_prev: np.ndarray, area_cur: np.ndarray, *, min_iou: float = MIN_IOU,
                min_inside: float = MIN_INSIDE) -> Links:
    """Link frame k to frame k-1 from their overlap matrix (see the module docstring).

    Parameters
    ----------
    overlap : (n_prev, n_cur) sparse matrix
        Pixel overlaps, e.g. from :func:`overlap_matrix`.
    area_prev, area_cur : (n_prev,), (n_cur,) int
        Cell areas [px].
    """
    n_prev, n_cur = overlap.shape
    pred = np.full(n_cur, -1, dtype=np.int64)
    coo = overlap.tocoo()
    i, j, o = coo.row.astype(np.int64), coo.col.astype(np.int64), coo.data.astype(np.float64)
    if o.size == 0:
        return Links(pred)
    iou = o / (area_prev[i] + area_cur[j] - o)
    ok = iou >= min_iou
    partner = np.full(n_prev, -1, dtype=np.int64)
    if ok.any():
        mi, mj = _assign(i[ok], j[ok], iou[ok])
        pred[mj] = mi
        partner[mi] = mj
    # a second daughter: unmatched cur cells mostly on a matched prev cell whose partner is too
    inside = o / area_cur[j]
    partner_inside = np.zeros(n_prev)
    has = partner >= 0
    if has.any():
        rows = np.flatnonzero(has)
        partner_inside[rows] = np.asarray(overlap[rows, partner[rows]]).ravel() / area_cur[partner[rows]]
    cand = (pred[j] < 0) & (partner[i] >= 0) & (inside >= min_inside) & (partner_inside[i] >= min_inside)
    if cand.any():
        mi, mj = _assign(i[cand], j[cand], inside[cand])
        pred[mj] = mi
    return Links(pred)


def _assign(rows: np.ndarray, cols: np.ndarray, score: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The one-to-one matching of maximal total ``score`` among the allowed (row, col) pairs.

    Cells overlap only their neighbours, so the graph of allowed pairs falls apart into
    small connected components; each is solved exactly with ``linear_sum_assignment``
    (a component of one pair needs no solver), which is the same optimum as one assignment
    over the whole frame at a fraction of the cost.
    """
    ur, ri = np.unique(rows, return_inverse=True)
    uc, ci = np.unique(cols, return_inverse=True)
    nr, nc = ur.size, uc.size
    graph = coo_matrix((np.ones(ri.size), (ri, nr + ci)), shape=(nr + nc, nr + nc))
    _, comp = connected_components(graph, directed=False)
    pair_comp = comp[ri]
    sizes = np.bincount(pair_comp, minlength=comp.max() + 1)
    single = sizes[pair_comp] == 1
    out_r, out_c = [ri[single]], [ci[single]]
    multi = np.flatnonzero(~single)
    if multi.size:
        order = multi[np.argsort(pair_comp[multi], kind="stable")]
        bounds = np.flatnonzero(np.diff(pair_comp[order])) + 1
        for group in np.split(order, bounds):
            gr, gri = np.unique(ri[group], return_inverse=True)
            gc, gci = np.unique(ci[group], return_inverse=True)
            # a pair that is not allowed costs 0, as leaving both cells unmatched does, so the
            # solver's optimum is the maximum-weight matching; those pairs are dropped below
            cost = np.zeros((gr.size, gc.size))
            cost[gri, gci] = -score[group]
            r, c = linear_sum_assignment(cost)
            keep = cost[r, c] < 0
            out_r.append(gr[r[keep]])
            out_c.append(gc[c[keep]])
    return ur[np.concatenate(out_r)], uc[np.concatenate(out_c)]


@dataclass
class LineageBuilder:
    """Ids, parents and the lineage/division tables of a tracked time-lapse.

    Call :meth:`first` with the first frame's cell count, then :meth:`add` with each later
    frame's :class:`Links` and time. After each call ``ids``/``parents``/``birth`` hold the
    current frame's (N,) id, parent id and birth time, and ``lineage_rows`` /
    ``division_rows`` the table rows that frame adds, as ``TrajectoryWriter.add_lineage`` and
    ``add_divisions`` take them. ``new_id(n)`` returns n fresh ids (default: 0, 1, 2, ...).
    """

    next_id: int = 0
    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    parents: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    birth: np.ndarray = field(default_factory=lambda: np.zeros(0))
    lineage_rows: tuple = ()
    division_rows: tuple = ()
    divisions: int = 0
    new_tracks: int = 0

    def _fresh(self, n: int, given=None) -> np.ndarray:
        if given is not None:
            return np.asarray(given, dtype=np.int64)
        out = np.arange(self.next_id, self.next_id + n, dtype=np.int64)
        self.next_id += n
        return out

    def first(self, n: int, ids=None) -> None:
        """The first frame: n cells with unknown parents (-1) and birth times (NaN)."""
        self.ids = self._fresh(n, ids)
        self.parents = np.full(n, -1, dtype=np.int64)
        self.birth = np.full(n, np.nan)
        self.lineage_rows = (self.ids, self.parents, self.birth)
        self.division_rows = (np.zeros(0, dtype=np.int64), np.zeros(0))

    def add(self, links: Links, t: float, track_ids=None) -> None:
        """The next frame, at time t, from its links to the previous one.

        ``track_ids`` (optional, (n_cur,)) are the ids cells get when they start a track (new
        cells and daughters); by default fresh ones from ``next_id``.
        """
        pred = np.asarray(links.predecessor, dtype=np.int64)
        n = pred.size
        linked = pred >= 0
        children = np.bincount(pred[linked], minlength=self.ids.size) if self.ids.size else np.zeros(0, dtype=int)
        # a frame-(k-1) cell followed by one cell continues; by two or more, it divided
        divided = linked & (children[np.where(linked, pred, 0)] >= 2) if n else linked
        same = linked & ~divided
        ids = np.empty(n, dtype=np.int64)
        parents = np.empty(n, dtype=np.int64)
        birth = np.empty(n)
        ids[same] = self.ids[pred[same]]
        parents[same] = self.parents[pred[same]]
        birth[same] = self.birth[pred[same]]
        start = ~same
        new = self._fresh(int(start.sum()), None if track_ids is None else np.asarray(track_ids)[start])
        ids[start] = new
        parents[start] = np.where(divided[start], self.ids[np.where(divided, pred, 0)[start]], -1)
        birth[start] = np.where(divided[start], t, np.nan)
        mothers = np.unique(pred[divided])
        self.lineage_rows = (ids[start], parents[start], birth[start])
        self.division_rows = (self.ids[mothers], np.full(mothers.size, float(t)))
        self.divisions += int(mothers.size)
        self.new_tracks += int((start & ~divided).sum())
        self.ids, self.parents, self.birth = ids, parents, birth


@dataclass
class Timelapse:
    """A tracked time-lapse in reduced units, ready to be written as a sessile trajectory.

    Attributes
    ----------
    colonies : list of Colony
        One per frame (x, length in d; t in the time unit of ``time_unit``).
    lineage : list of (ids, parents, birth_time)
        The lineage rows each frame adds (its first frame: every cell).
    divisions : list of (ids, division_time)
        The division rows each frame adds (mother ids).
    growth_rate : float or None
        Rate alpha fitted to ln N(t) [1 / time unit], written as the file attribute
        ``growth_rate``; the importers leave it None, and ``sessile import`` fits it with
        :func:`sessile.analysis.growth.fitted_growth_rate` (io sits below analysis).
    """

    colonies: list
    lineage: list
    divisions: list
    growth_rate: float | None = None

    @property
    def n_divisions(self) -> int:
        return int(sum(len(d[0]) for d in self.divisions))


def write_timelapse(out, timelapse: Timelapse, *, source: dict, overwrite: bool) -> None:
    """Write ``timelapse`` as a sessile trajectory at ``out``, as a simulation writes one.

    Lineage and division rows go in with their frame (``TrajectoryWriter.add_lineage``,
    ``add_divisions``), ``source`` (JSON) and the fitted ``growth_rate`` become file
    attributes. The file is published only once every frame is written, so a failure
    leaves nothing at ``out`` (or the old file there).
    """
    import json

    from .trajectory import TrajectoryWriter

    attrs = {"source": json.dumps(source)}
    if timelapse.growth_rate is not None:
        attrs["growth_rate"] = float(timelapse.growth_rate)
    n = len(timelapse.colonies)
    with TrajectoryWriter(out, config_json="{}", dim=2, attrs=attrs, overwrite=overwrite,
                          publish_after=n + 1) as writer:
        for colony, lineage, divisions in zip(timelapse.colonies, timelapse.lineage, timelapse.divisions):
            if len(lineage[0]):
                writer.add_lineage(*lineage)
            if len(divisions[0]):
                writer.add_divisions(*divisions)
            writer.append_frame(colony)
