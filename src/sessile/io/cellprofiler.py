"""Import one frame of CellProfiler per-object output as a :class:`~sessile.colony.Colony`.

CellProfiler's ``MeasureObjectSizeShape`` and ``TrackObjects`` write one row per segmented
cell and frame. The importer turns a frame into a colony in reduced units (lengths in cell
diameters d). Three decisions matter, each checked on the K-12 example data
(``tests/test_experimental.py``):

**Orientation.** ``AreaShape_Orientation`` (degrees, in [-90, 90]) comes from
scikit-image's ``regionprops``: the angle between the *row* axis of the image (pointing
down) and the major axis, positive towards +x (the column axis). In image coordinates
(X right, Y down) the axis is therefore ``(sin theta, cos theta)``. Of the four candidate
readings (from the x or the y axis, either sense) only this one leaves neighbouring masks
side by side: on the K-12 frames it gives 0 crossing axis pairs, the other three give
hundreds of pairs closer than a cell width.

**No mirror image.** The image Y axis points down; sessile's y axis points up. The colony is
imported as ``x = X / d``, ``y = -Y / d`` (pixel origin at the origin), so that a plot with y
up looks like the micrograph and handedness is kept. The axis becomes
``u = (sin theta, -cos theta)``.

**Length scale.** Segmentation masks of crowded cells are thinner than the cells: on the
K-12 frames the median mask width is 5.6 px, but neighbouring axes sit ~7.6 px apart. A
mask that is the cell shrunk by a uniform margin is a spherocylinder with the *same axis
segment*, of length ``MaxFeret - MinFeret`` (Feret caliper length minus caliper width).
So the axes are taken from the masks, and the cell diameter d (px) is estimated as the
median over cells of the closest-approach distance between a cell's axis segment and the
nearest other axis (:func:`estimate_diameter_px`): in a packed colony nearly every cell
touches its nearest neighbour, at axis distance d. The user may set ``diameter_px``
instead. The end-to-end length puts caps of diameter d on the mask's axis:
``length = (MaxFeret - MinFeret + d_px) / d_px``.

**Ids and lineage.** Each (ImageNumber, ObjectNumber) gets the global id
``ImageNumber * 1_000_000 + ObjectNumber`` (89000012 is object 12 of frame 89), unique over
the whole file. The parent is the id of the record that
``TrackObjects_ParentImageNumber_*``/``ParentObjectNumber_*`` points to when that is in the
previous frame (the same cell one frame earlier, or the mother just after a division);
0/0 (no parent found), a missing tracking column, or a link to another frame give -1.
"""
from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

from ..checks import check_magnitudes, check_spread
from ..colony import Colony
from ..errors import InputError
from ..physics.geometry import segment_distance_2d
from .tables import integer_column, numeric_column, read_table, require_columns, select_frame

__all__ = [
    "ID_STRIDE", "CellProfilerFrame", "read_cellprofiler", "read_cellprofiler_frame",
    "estimate_diameter_px", "nearest_axis_distances", "read_cellprofiler_timelapse",
]

logger = logging.getLogger(__name__)

#: Global id of a CellProfiler object: ImageNumber * ID_STRIDE + ObjectNumber.
ID_STRIDE = 1_000_000

FRAME_COLUMN = "ImageNumber"
OBJECT_COLUMN = "ObjectNumber"
ORIENTATION_COLUMN = "AreaShape_Orientation"
FERET_COLUMN = "AreaShape_MaxFeretDiameter"
WIDTH_COLUMN = "AreaShape_MinFeretDiameter"
CENTRE_COLUMNS = (("AreaShape_Center_X", "AreaShape_Center_Y"), ("Location_Center_X", "Location_Center_Y"))
PARENT_PREFIXES = ("TrackObjects_ParentImageNumber", "TrackObjects_ParentObjectNumber")

#: The cell diameter d [px] must lie within this factor of the median mask width
#: (MinFeret); outside it the value is in another unit (docs/model.md, "Robustness").
DIAMETER_RATIO_BOUND = 100.0


# --------------------------------------------------------------------------- geometry
def nearest_axis_distances(centre: np.ndarray, axis: np.ndarray, half_length: np.ndarray) -> np.ndarray:
    """Closest-approach distance from each axis segment to the nearest other one.

    Parameters
    ----------
    centre : (N, 2) float
        Segment midpoints, any length unit.
    axis : (N, 2) float
        Unit axis vectors.
    half_length : (N,) float
        Segment half-lengths (>= 0), same unit as ``centre``.

    Returns
    -------
    (N,) float64, same unit; +inf when N < 2.

    Exact, without all N^2 pairs: the nearest centre at distance r_i bounds the answer
    (each centre lies on its segment), and a segment j can only be nearer when
    ``|c_i - c_j| - h_i - h_j <= r_i``. Those candidates come from a k-d tree; each is
    measured with :func:`sessile.physics.geometry.segment_distance_2d`.
    """
    n = centre.shape[0]
    best = np.full(n, np.inf)
    if n < 2:
        return best
    tree = cKDTree(centre)
    r_nearest = tree.query(centre, k=2)[0][:, 1]
    reach = r_nearest + half_length + half_length.max()
    lists = tree.query_ball_point(centre, reach)
    counts = np.fromiter((len(c) for c in lists), dtype=np.int64, count=n)
    pair_i = np.repeat(np.arange(n), counts)
    pair_j = np.fromiter((j for c in lists for j in c), dtype=np.int64, count=int(counts.sum()))
    gap = np.linalg.norm(centre[pair_i] - centre[pair_j], axis=1) - half_length[pair_i] - half_length[pair_j]
    # a pair is a candidate for the cell whose search found it (gap within that cell's
    # bound); the same pair may be found from both ends, so deduplicate unordered pairs
    keep = (pair_i != pair_j) & (gap <= r_nearest[pair_i])
    lo = np.minimum(pair_i[keep], pair_j[keep])
    hi = np.maximum(pair_i[keep], pair_j[keep])
    unique = np.unique(lo * n + hi)
    # A plain loop over the few surviving pairs (~10 per cell): experimental frames hold
    # 10^2..10^4 cells, so this is milliseconds to a fraction of a second.
    for a, b in zip((unique // n).tolist(), (unique % n).tolist()):
        dist = segment_distance_2d(
            centre[a, 0], centre[a, 1], axis[a, 0], axis[a, 1], half_length[a],
            centre[b, 0], centre[b, 1], axis[b, 0], axis[b, 1], half_length[b],
        )
        if dist < best[a]:
            best[a] = dist
        if dist < best[b]:
            best[b] = dist
    return best


def estimate_diameter_px(centre: np.ndarray, axis: np.ndarray, half_length: np.ndarray) -> float:
    """Cell diameter d from the spacing of neighbouring axes: the median over cells of
    :func:`nearest_axis_distances` (same unit as the inputs, e.g. pixels).

    Robust to the few cells without a touching neighbour (colony edge, segmentation gaps),
    which have a larger nearest distance, and to the few over-segmented ones. Needs N >= 2.
    """
    if centre.shape[0] < 2:
        raise InputError(
            f"diameter_px: cannot estimate the cell diameter from {centre.shape[0]} cell(s); "
            "pass diameter_px (--diameter-px)"
        )
    return float(np.median(nearest_axis_distances(centre, axis, half_length)))


# --------------------------------------------------------------------------- frame
@dataclass(frozen=True, eq=False)
class CellProfilerFrame:
    """One frame of a CellProfiler table, in pixels and image coordinates (X right, Y down).

    Attributes
    ----------
    path : str
        The CSV file.
    frame : int
        Its ImageNumber.
    available_frames : tuple of int
        Every ImageNumber in the file, sorted.
    object_number : (N,) int64
        ObjectNumber of each cell.
    centre_px : (N, 2) float64
        Centroid (X, Y) [px].
    axis_px : (N, 2) float64
        Unit major-axis vector in image coordinates, ``(sin theta, cos theta)``.
    feret_px, width_px : (N,) float64
        Max and min Feret (caliper) diameters of the mask [px].
    parent_image, parent_object : (N,) int64
        Tracking link of each cell (0 where there is none).
    """

    path: str
    frame: int
    available_frames: tuple
    object_number: np.ndarray
    centre_px: np.ndarray
    axis_px: np.ndarray
    feret_px: np.ndarray
    width_px: np.ndarray
    parent_image: np.ndarray
    parent_object: np.ndarray
    previous_objects: np.ndarray | None = None

    @property
    def n(self) -> int:
        """Number of cells N."""
        return int(self.object_number.shape[0])

    @property
    def half_length_px(self) -> np.ndarray:
        """(N,) half-length of each mask's axis segment, (MaxFeret - MinFeret)/2 [px]."""
        return 0.5 * np.maximum(self.feret_px - self.width_px, 0.0)

    @cached_property
    def nearest_axis_distance_px(self) -> np.ndarray:
        """(N,) axis distance from each cell to its nearest neighbour [px] (computed once)."""
        return nearest_axis_distances(self.centre_px, self.axis_px, self.half_length_px)

    def estimate_diameter_px(self) -> float:
        """Cell diameter d [px] from neighbour spacing (see :func:`estimate_diameter_px`)."""
        if self.n < 2:
            estimate_diameter_px(self.centre_px, self.axis_px, self.half_length_px)  # raises
        return float(np.median(self.nearest_axis_distance_px))

    def to_colony(self, diameter_px: float | None = None) -> Colony:
        """The frame as a Colony in cell diameters (see the module docstring).

        ``diameter_px`` is the cell diameter d [px]; None estimates it from the data.
        """
        if diameter_px is None:
            d = self.estimate_diameter_px()
            logger.info("%s frame %d: cell diameter estimated as %.3f px", self.path, self.frame, d)
        else:
            d = _check_diameter(diameter_px)
        self._check_scale(d, given=diameter_px is not None)
        self._warn_if_crossing(self.nearest_axis_distance_px)
        with np.errstate(all="ignore"):
            x = np.column_stack([self.centre_px[:, 0], -self.centre_px[:, 1]]) / d
            length = (2.0 * self.half_length_px + d) / d
        option = "--diameter-px" if diameter_px is not None else "the estimated diameter"
        check_magnitudes(x, length, f"{self.path} ImageNumber {self.frame}",
                         hint=f" with {option} {d:.3g} px; give the cell diameter in pixels")
        check_spread(x, length, f"{self.path} ImageNumber {self.frame}")
        u = np.column_stack([self.axis_px[:, 0], -self.axis_px[:, 1]])
        ids = self.frame * ID_STRIDE + self.object_number
        linked = (self.parent_image == self.frame - 1) & (self.parent_object > 0)
        other = (self.parent_image != self.frame - 1) & (self.parent_object > 0)
        if np.any(other):
            logger.warning("%s frame %d: %d parent links point to a frame other than %d; set to -1",
                           self.path, self.frame, int(other.sum()), self.frame - 1)
        if self.previous_objects is not None:
            dangling = linked & ~np.isin(self.parent_object, self.previous_objects)
            if np.any(dangling):
                k = int(np.flatnonzero(dangling)[0])
                logger.warning("%s frame %d: %d parent link(s) point to objects missing from ImageNumber %d "
                               "(e.g. ObjectNumber %d -> parent %d); set to -1", self.path, self.frame,
                               int(dangling.sum()), self.frame - 1, int(self.object_number[k]),
                               int(self.parent_object[k]))
                linked = linked & ~dangling
        elif np.any(linked):
            logger.info("%s frame %d: ImageNumber %d is not in the file; %d parent link(s) to it kept unchecked",
                        self.path, self.frame, self.frame - 1, int(linked.sum()))
        parent = np.where(linked, self.parent_image * ID_STRIDE + self.parent_object, -1)
        return Colony(x=x, u=u, length=length, id=ids, parent=parent, t=0.0, step=0, diameter=1.0)

    def _check_scale(self, d: float, given: bool) -> None:
        """The diameter must be within a factor :data:`DIAMETER_RATIO_BOUND` of the median
        mask width (MinFeret): masks are a little thinner than the cells (d is ~1.4 widths
        on the K-12 frames), never a hundred times thinner or wider."""
        if self.n == 0:
            return
        width = float(np.median(self.width_px))
        ratio = d / width
        if not (1.0 / DIAMETER_RATIO_BOUND <= ratio <= DIAMETER_RATIO_BOUND):
            what = f"--diameter-px {d:.3g}" if given else f"the estimated cell diameter {d:.3g} px"
            raise InputError(f"{self.path} ImageNumber {self.frame}: {what} is {ratio:.3g} times the median mask "
                             f"width ({width:.3g} px, {WIDTH_COLUMN}); it must lie within a factor of "
                             f"{DIAMETER_RATIO_BOUND:g} of it (give the cell diameter in pixels)")

    def _warn_if_crossing(self, nearest: np.ndarray) -> None:
        # Segmentation masks never overlap, so axes closer than half a mask width mean
        # the orientation column follows another convention than the one hard-coded here.
        close = nearest < 0.5 * np.median(self.width_px)
        if self.n >= 10 and close.mean() > 0.05:
            logger.warning(
                "%s frame %d: %d of %d cells have an axis crossing or nearly touching another; "
                "is '%s' in scikit-image's convention (from the image row axis)?",
                self.path, self.frame, int(close.sum()), self.n, ORIENTATION_COLUMN)


def _check_diameter(diameter_px) -> float:
    try:
        d = float(diameter_px)
    except (TypeError, ValueError):
        raise InputError(f"diameter_px: expected a number of pixels, got {diameter_px!r}") from None
    if not (np.isfinite(d) and d > 0):
        raise InputError(f"diameter_px: must be a positive number of pixels, got {diameter_px!r}")
    return d


def _parent_columns(columns, path) -> tuple[str, str] | None:
    images = sorted(c for c in columns if c.startswith(PARENT_PREFIXES[0]))
    for image_col in images:
        object_col = PARENT_PREFIXES[1] + image_col[len(PARENT_PREFIXES[0]):]
        if object_col in columns:
            if len(images) > 1:
                logger.warning("%s: several tracking settings (%s); using '%s'", path, ", ".join(images), image_col)
            return image_col, object_col
    return None


def read_cellprofiler_frame(path, frame: int | None = None) -> CellProfilerFrame:
    """Read one frame (``ImageNumber``) of a CellProfiler per-object CSV, in pixels.

    ``frame=None`` (or -1) takes the last frame. A frame that is not in the file, a missing
    column, or a NaN or non-numeric value in a needed column raises InputError naming it.
    """
    path = os.fspath(path)
    table = read_table(path)
    centre_cols = next((pair for pair in CENTRE_COLUMNS if set(pair) <= set(table.columns)), CENTRE_COLUMNS[0])
    require_columns(table, [FRAME_COLUMN, OBJECT_COLUMN, *centre_cols, ORIENTATION_COLUMN, FERET_COLUMN,
                            WIDTH_COLUMN], path, "CellProfiler per-object output")
    image = integer_column(table, FRAME_COLUMN, path)
    chosen = select_frame(image, frame, FRAME_COLUMN, path)
    rows = table.iloc[np.flatnonzero(image == chosen)]
    objects = integer_column(rows, OBJECT_COLUMN, path, where=lambda k: f"ImageNumber {chosen}")
    where = lambda k: f"ImageNumber {chosen}, ObjectNumber {objects[k]}"  # noqa: E731
    if np.any((objects < 1) | (objects >= ID_STRIDE)):
        k = int(np.flatnonzero((objects < 1) | (objects >= ID_STRIDE))[0])
        raise InputError(f"{path}: column '{OBJECT_COLUMN}' must lie in [1, {ID_STRIDE}), got {objects[k]} "
                         f"(ImageNumber {chosen})")
    if np.unique(objects).size != objects.size:
        raise InputError(f"{path}: column '{OBJECT_COLUMN}' repeats a value within ImageNumber {chosen}")
    centre = np.column_stack([numeric_column(rows, c, path, where=where) for c in centre_cols])
    theta = np.deg2rad(numeric_column(rows, ORIENTATION_COLUMN, path, where=where))
    # scikit-image convention: angle from the row (Y, down) axis towards +X. See module docstring.
    axis = np.column_stack([np.sin(theta), np.cos(theta)])
    feret = numeric_column(rows, FERET_COLUMN, path, where=where)
    width = numeric_column(rows, WIDTH_COLUMN, path, where=where)
    for name, values in ((FERET_COLUMN, feret), (WIDTH_COLUMN, width)):
        if np.any(values <= 0):
            k = int(np.flatnonzero(values <= 0)[0])
            raise InputError(f"{path}: column '{name}' must be positive, got {values[k]} ({where(k)})")
    parent_cols = _parent_columns(table.columns, path)
    if parent_cols is None:
        logger.info("%s: no TrackObjects parent columns; every parent is -1", path)
        parent_image = parent_object = np.zeros(len(rows), dtype=np.int64)
    else:
        parent_image = integer_column(rows, parent_cols[0], path, missing=0, where=where)
        parent_object = integer_column(rows, parent_cols[1], path, missing=0, where=where)
    previous = None
    if parent_cols is not None and np.any(image == chosen - 1):
        before = table.iloc[np.flatnonzero(image == chosen - 1)]
        previous = integer_column(before, OBJECT_COLUMN, path, where=lambda k: f"ImageNumber {chosen - 1}")
    return CellProfilerFrame(
        path=path, frame=chosen, available_frames=tuple(int(f) for f in np.unique(image)),
        object_number=objects, centre_px=centre, axis_px=axis, feret_px=feret, width_px=width,
        parent_image=parent_image, parent_object=parent_object, previous_objects=previous,
    )


def read_cellprofiler(path, frame: int | None = None, diameter_px: float | None = None) -> Colony:
    """One frame of a CellProfiler per-object CSV as a Colony in cell diameters d.

    Parameters
    ----------
    path : path-like
        CellProfiler per-object table (one row per cell and frame; columns
        ``ImageNumber, ObjectNumber, AreaShape_Center_X/Y, AreaShape_Orientation,
        AreaShape_MaxFeretDiameter, AreaShape_MinFeretDiameter``, optionally
        ``TrackObjects_Parent{Image,Object}Number_*``).
    frame : int, optional
        The ImageNumber to import; default the last one (-1, -2, ... count from the end).
    diameter_px : float, optional
        Cell diameter d [px]. Default: estimated from the spacing of neighbouring axes.

    Returns
    -------
    Colony
        2D, positions and lengths in d (``x = X/d``, ``y = -Y/d``), ``t = 0``, ``step = 0``;
        ids ``ImageNumber * 1_000_000 + ObjectNumber``, parents in the previous frame or -1.
    """
    if diameter_px is not None:
        _check_diameter(diameter_px)
    return read_cellprofiler_frame(path, frame).to_colony(diameter_px)


def read_cellprofiler_timelapse(path, diameter_px: float | None = None, frame_interval: float | None = None):
    """Every frame of a CellProfiler per-object CSV as a tracked time-lapse, lineage from
    its ``TrackObjects_Parent*`` columns.

    Parameters
    ----------
    path : path-like
        CellProfiler per-object table (see :func:`read_cellprofiler`).
    diameter_px : float, optional
        Cell diameter d [px]; default estimated on the last frame (the most cells, the most
        tightly packed) from the spacing of neighbouring axes, and used for every frame.
    frame_interval : float, optional
        Minutes between consecutive ImageNumbers; default: t counts ImageNumbers from the first.

    Returns
    -------
    (Timelapse, d, frames)
        :class:`sessile.io.tracking.Timelapse` with ids, parents and divisions as a
        simulation writes them: a record linked to the previous frame by a parent that has
        only this child continues the parent's track (same id); a parent with two or more
        children divided, and its children start new tracks. A new track's id is its first
        record's global id (``ImageNumber * 1_000_000 + ObjectNumber``). The first frame's
        cells have parent -1 (their mothers are not in the file), as do records whose link
        points to a frame other than the previous one. ``d`` [px], ``frames`` the
        :class:`CellProfilerFrame` of every ImageNumber.
    """
    from dataclasses import replace

    from .tracking import LineageBuilder, Links, Timelapse

    if diameter_px is not None:
        diameter_px = _check_diameter(diameter_px)
    if frame_interval is not None:
        frame_interval = _check_interval(frame_interval)
    first = read_cellprofiler_frame(path, None)
    frames = [read_cellprofiler_frame(path, f) for f in first.available_frames[:-1]] + [first]
    d = frames[-1].estimate_diameter_px() if diameter_px is None else diameter_px
    step = 1.0 if frame_interval is None else frame_interval
    builder = LineageBuilder()
    colonies, lineage, divisions = [], [], []
    for k, frame in enumerate(frames):
        colony = frame.to_colony(d)
        t = (frame.frame - frames[0].frame) * step
        if k == 0:
            builder.first(colony.n, ids=colony.id)
        else:
            prev = frames[k - 1]
            pred = np.full(frame.n, -1, dtype=np.int64)
            if prev.frame == frame.frame - 1:
                order = np.argsort(prev.object_number)
                pos = np.searchsorted(prev.object_number[order], frame.parent_object)
                pos = np.minimum(pos, prev.n - 1)
                found = ((frame.parent_image == prev.frame) & (frame.parent_object > 0)
                         & (prev.object_number[order][pos] == frame.parent_object))
                pred[found] = order[pos[found]]
            builder.add(Links(pred), t, track_ids=colony.id)
        colonies.append(replace(colony, id=builder.ids, parent=builder.parents, birth_time=builder.birth,
                                t=t, step=k))
        lineage.append(builder.lineage_rows)
        divisions.append(builder.division_rows)
    return Timelapse(colonies=colonies, lineage=lineage, divisions=divisions), float(d), frames


def _check_interval(frame_interval) -> float:
    try:
        v = float(frame_interval)
    except (TypeError, ValueError):
        raise InputError(f"frame_interval: expected a number of minutes, got {frame_interval!r}") from None
    if not (np.isfinite(v) and v > 0):
        raise InputError(f"frame_interval: must be a positive number of minutes, got {frame_interval!r}")
    return v
